"""maze.evaluate: how far each evaluated episode got, and the outcome that implies."""

from __future__ import annotations

import numpy as np
import pytest

from maze.envs import MazeDomainEnv, cell_at, cell_center, cell_of
from maze.evaluate import OUTCOMES, episode_outcome, evaluate_policy_on
from maze.experts import bfs_path, cell_distances
from xrobot.errors import XRobotError


@pytest.mark.parametrize("args,outcome", [
    ((True, False, 5, 0), "success"),
    ((False, True, 5, 3), "fell"),
    ((False, False, 5, 1), "near"),
    ((False, False, 1, 1), "near"),
    ((False, False, 5, 3), "partway"),
    ((False, False, 3, 3), "no_progress"),
])
def test_episode_outcome(args, outcome):
    assert episode_outcome(*args) == outcome


def _expert_act(maze: str, goal: int):
    """A stateless batch expert: PD towards the centre of the next cell on the shortest path from
    the cell the point is in (the evaluation's episodes come and go in the batch)."""
    goal_cell = cell_of(maze, goal)

    def act(obs):
        out = []
        for o in obs:
            path = bfs_path(maze, cell_at(maze, o[:2]), goal_cell)
            target = cell_center(maze, path[1] if len(path) > 1 else goal_cell)
            out.append(np.clip(10.0 * (target - o[:2]) - 1.0 * o[2:], -1.0, 1.0))
        return np.array(out)
    return act


def test_expert_episodes_succeed_and_idle_ones_make_no_progress():
    res = evaluate_policy_on(_expert_act("umaze", 4), "umaze", "point", 4, episodes=6, seed=0)
    assert res["outcomes"]["success"] == 6 and set(res["outcomes"]) == set(OUTCOMES)
    for ep in res["episodes"]:
        # the goal point is noisy, so success can come from the next cell
        assert ep["outcome"] == "success" and ep["closest_cells_to_goal"] <= 1
        assert ep["end_cells_to_goal"] == ep["closest_cells_to_goal"]
        assert ep["start_cells_to_goal"] > 0 and ep["length"] < 300

    idle = evaluate_policy_on(lambda o: np.zeros((len(o), 2)), "umaze", "point", 4, episodes=6, seed=0)
    dist = cell_distances("umaze", cell_of("umaze", 4))
    assert sum(idle["outcomes"].values()) == 6 and idle["outcomes"]["success"] == 0
    for ep in idle["episodes"]:
        d = dist[tuple(ep["start_cell"])]
        assert ep["start_cells_to_goal"] == ep["closest_cells_to_goal"] == ep["end_cells_to_goal"] == d
        assert tuple(ep["end_cell"]) == tuple(ep["start_cell"])
        assert ep["outcome"] == ("near" if d <= 1 else "no_progress")
        assert ep["length"] == MazeDomainEnv("umaze", "point").horizon


def test_spread_goals_takes_both_ends_and_even_steps():
    from maze.evaluate import spread_goals

    medium_proxies = [k for k in range(26) if k != 25]
    assert spread_goals(medium_proxies, 3) == [0, 12, 24]
    assert spread_goals([0, 1, 2, 3, 5, 6], 2) == [0, 6]
    assert spread_goals([0, 1, 2, 3, 5, 6], 6) == [0, 1, 2, 3, 5, 6]
    assert spread_goals([0, 1, 2, 3, 5, 6], 1) == [3]
    with pytest.raises(XRobotError, match="need 1 to 6 goals to spread, got 0"):
        spread_goals([0, 1, 2, 3, 5, 6], 0)
