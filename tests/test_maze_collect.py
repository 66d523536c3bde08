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


def test_a_complete_file_is_only_read(tmp_path, monkeypatch):
    """Two transfers starting together on one maze's data: the second finds the demos it needs
    while the first holds the file open, and must not ask for the exclusive append lock."""
    import maze.collect as mc

    out = tmp_path / "umaze_point.hdf5"
    first = collect(MazeCollectConfig(maze="umaze", domain="point", goals="0,4", episodes=2, out=str(out),
                                      progress=False))

    def no_writer(*a, **k):
        raise AssertionError("opened for appending")

    monkeypatch.setattr(mc, "DemoWriter", no_writer)
    with DemoFile(out):  # another reader holds the file
        again = collect(MazeCollectConfig(maze="umaze", domain="point", goals=[4], episodes=2, out=str(out),
                                          progress=False))
    assert again.kept == {4: 2} and again.steps == 0 and not again.interrupted
    assert again.stats[4].attempts == first.stats[4].attempts
    with pytest.raises(AssertionError, match="opened for appending"):  # a short goal still collects
        collect(MazeCollectConfig(maze="umaze", domain="point", goals=[4], episodes=3, out=str(out),
                                  progress=False))


def test_domains_get_unpaired_seeds_and_scales():
    assert episode_seed(0, "point", 3, 0) != episode_seed(0, "point-swap", 3, 0)
    assert episode_seed(0, "point", 3, 0) == episode_seed(0, "point", 3, 0)
    assert demos_per_goal("umaze", "paper") == 1667 and demos_per_goal("medium", "paper") == 400
    assert demos_per_goal("medium", "small") == 40
    with pytest.raises(XRobotError, match=r"unknown scale 'huge'; valid choices: paper, small, tiny"):
        MazeCollectConfig(scale="huge").validate()
    with pytest.raises(XRobotError, match=r"goal id of maze 'umaze' 9"):
        MazeCollectConfig(goals="0,9").validate()


def test_expert_noise_is_executed_not_recorded(monkeypatch):
    """DART: the env executes clip(expert + N(0, s^2)), the episode records the clean expert action,
    and the noise is a function of the episode seed."""
    from maze.envs import MazeDomainEnv
    from maze.experts import run_expert_episode

    env = MazeDomainEnv("umaze", "point")
    calls = []
    step = env.step
    monkeypatch.setattr(env, "step", lambda a: (calls.append(np.array(a)), step(a))[1])
    ep = run_expert_episode(env, 4, seed=123, start_cell=(1, 1), action_noise=0.3)
    executed = np.array(calls)
    assert executed.shape == ep.actions.shape and np.abs(executed).max() <= 1.0
    rng = np.random.default_rng(np.random.SeedSequence(123, spawn_key=(7,)))
    noise = rng.normal(0.0, 0.3, ep.actions.shape)
    np.testing.assert_allclose(executed, np.clip(ep.actions + noise, -1, 1), atol=1e-6)
    unclipped = np.abs(ep.actions + noise).max(axis=1) < 1
    assert 0.2 < (executed - ep.actions)[unclipped].std() < 0.4
    # deterministic per seed; without noise the executed action is the recorded one
    again = run_expert_episode(env, 4, seed=123, start_cell=(1, 1), action_noise=0.3)
    np.testing.assert_array_equal(again.actions, ep.actions)
    calls.clear()
    clean = run_expert_episode(env, 4, seed=123, start_cell=(1, 1))
    np.testing.assert_allclose(np.array(calls), clean.actions, atol=1e-6)  # recorded as float32
    env.close()


def test_expert_noise_is_recorded_and_not_mixed(tmp_path):
    from maze.collect import DEFAULT_ACTION_NOISE, default_action_noise

    assert default_action_noise("ant") == DEFAULT_ACTION_NOISE["ant"] > 0
    assert default_action_noise("point-swap") == 0.0
    out = tmp_path / "umaze_point.hdf5"
    collect(MazeCollectConfig(maze="umaze", domain="point", goals=[0], episodes=1, out=str(out),
                              action_noise=0.2, progress=False))
    with DemoFile(out) as f:
        assert f.env_args["xrobot_maze"]["expert_action_noise"] == 0.2
    # resuming with the same noise works; with another (here the default 0) is refused, file intact
    collect(MazeCollectConfig(maze="umaze", domain="point", goals=[0], episodes=2, out=str(out),
                              action_noise=0.2, progress=False))
    with pytest.raises(XRobotError, match=r"expert action noise 0.2, not 0.*--expert-noise 0.2"):
        collect(MazeCollectConfig(maze="umaze", domain="point", goals=[0], episodes=3, out=str(out),
                                  progress=False))
    with DemoFile(out) as f:
        assert f.count_by_task() == {0: 2}
    with pytest.raises(XRobotError, match=r"--expert-noise must be a number in \[0, 1\], got -0.1"):
        MazeCollectConfig(maze="umaze", domain="point", action_noise=-0.1).validate()
