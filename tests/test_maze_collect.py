"""maze.collect: a tiny collection round-trips through the shared HDF5 layout and resumes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from maze.collect import MazeCollectConfig, collect, demos_per_goal, episode_seed
from maze.envs import cell_center
from xrobot.data import schema as S
from xrobot.data.dataset import load_demo_arrays
from xrobot.data.hdf5 import DemoFile
from xrobot.errors import XRobotError


def test_tiny_collection_round_trips(tmp_path):
    out = tmp_path / "umaze_point-swap-neg.hdf5"
    res = collect(MazeCollectConfig(maze="umaze", domain="point-swap-neg", goals="0,4", episodes=2,
                                    out=str(out), progress=False))
    assert res.kept == {0: 2, 4: 2} and not res.interrupted
    with DemoFile(out) as f:
        assert f.robot == "point-swap-neg" and f.controller == "force-negated"
        info = f.env_args["xrobot_maze"]
        assert info["maze"] == "umaze" and info["domain"]["action_transform"] == "negate"
        assert f.env_args["env_name"] == "PointMaze_UMaze-v3"
        assert json.loads(f.attrs[S.FILE_STATE_LAYOUT]) == {"keys": ["pos", "vel"], "sizes": [2, 2]}
        for name, g in f.iter_demos():
            world = g[S.STATES][()]
            # the domain's obs is the world state with x and y swapped; rewards end in the success
            np.testing.assert_allclose(g[S.OBS]["pos"][()], world[:, [1, 0]])
            np.testing.assert_allclose(g[S.OBS]["vel"][()], world[:, [3, 2]])
            assert g[S.REWARDS][-1] == 1.0 and g.attrs[S.DEMO_COMPLETE]
            k = int(g.attrs[S.DEMO_TASK])
            np.testing.assert_allclose(g.attrs[S.DEMO_BLOCK_XY], cell_center("umaze", [(1, 1), (3, 1)][k == 4]))
    arr = load_demo_arrays(out, tasks=[4])
    assert arr.robot == "point-swap-neg" and arr.layout.keys == ("pos", "vel")
    assert arr.num_episodes == 2 and set(arr.tasks.tolist()) == {4}
    assert arr.states.shape[1] == 4 and arr.actions.shape[1] == 2
    assert np.abs(arr.actions).max() <= 1.0
    assert len(load_demo_arrays(out)) == len(arr) + len(load_demo_arrays(out, tasks=[0]))

    # resume: two more demos of goal 4 only, continuing its attempts
    res2 = collect(MazeCollectConfig(maze="umaze", domain="point-swap-neg", goals=[4], episodes=4,
                                     out=str(out), progress=False))
    assert res2.kept == {4: 4}
    with DemoFile(out) as f:
        assert f.count_by_task() == {0: 2, 4: 4}
        attempts = sorted(int(g.attrs[S.DEMO_ATTEMPT]) for _, g in f.iter_demos([4]))
        assert attempts == [0, 1, 2, 3]
    # the same domain/maze file is refused for another maze or domain
    with pytest.raises(XRobotError, match=r"holds maze 'umaze' / domain 'point-swap-neg'"):
        collect(MazeCollectConfig(maze="medium", domain="point-swap-neg", episodes=1, out=str(out),
                                  progress=False))
    with pytest.raises(XRobotError, match=r"not 'umaze' / 'point'"):
        collect(MazeCollectConfig(maze="umaze", domain="point", episodes=1, out=str(out), progress=False))


def test_domains_get_unpaired_seeds_and_scales():
    assert episode_seed(0, "point", 3, 0) != episode_seed(0, "point-swap", 3, 0)
    assert episode_seed(0, "point", 3, 0) == episode_seed(0, "point", 3, 0)
    assert demos_per_goal("umaze", "paper") == 1667 and demos_per_goal("medium", "paper") == 400
    assert demos_per_goal("medium", "small") == 40
    with pytest.raises(XRobotError, match=r"unknown scale 'huge'; valid choices: paper, small, tiny"):
        MazeCollectConfig(scale="huge").validate()
    with pytest.raises(XRobotError, match=r"goal id of maze 'umaze' 9"):
        MazeCollectConfig(goals="0,9").validate()
