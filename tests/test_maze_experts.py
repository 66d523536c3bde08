"""maze.experts: BFS paths and the scripted experts reaching their goals."""

from __future__ import annotations

import numpy as np
import pytest

from maze.envs import MazeDomainEnv, free_cells
from maze.experts import bfs_path, cell_distances, run_expert_episode


def test_bfs_path_is_shortest_and_connected():
    path = bfs_path("umaze", (1, 1), (3, 1))
    assert path == [(1, 1), (1, 2), (1, 3), (2, 3), (3, 3), (3, 2), (3, 1)]
    for a, b in zip(path, path[1:]):
        assert abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1


@pytest.mark.parametrize("maze", ["umaze", "medium"])
def test_cell_distances_are_bfs_path_lengths(maze):
    cells = free_cells(maze)
    for goal in cells[::5]:
        dist = cell_distances(maze, goal)
        assert set(dist) == set(cells) and dist[goal] == 0
        for c in cells:
            assert dist[c] == len(bfs_path(maze, c, goal)) - 1
    with pytest.raises(TypeError):  # cached, so read-only
        dist[goal] = 5


@pytest.mark.parametrize("maze", ["umaze", "medium"])
@pytest.mark.parametrize("domain", ["point", "point-noinertia", "point-swap-neg"])
def test_expert_reaches_goals(maze, domain):
    env = MazeDomainEnv(maze, domain)
    n = len(free_cells(maze))
    rng = np.random.default_rng(3)
    for _ in range(4):
        ep = run_expert_episode(env, int(rng.integers(n)), int(rng.integers(1 << 30)))
        assert ep.success, (maze, domain, ep.length)
        assert ep.length < env.horizon
        assert np.abs(ep.actions).max() <= 1.0
        np.testing.assert_allclose(env.domain.obs_from_native(ep.native), ep.obs)
    env.close()


def test_expert_worst_case_umaze():
    """The longest umaze trip (one end of the U to the other), from every corner of the start cell."""
    env = MazeDomainEnv("umaze", "point")
    for seed in range(5):
        ep = run_expert_episode(env, 4, seed, start_cell=(1, 1))
        assert ep.success
    env.close()
