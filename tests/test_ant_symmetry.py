"""maze.ant: the quarter-turn symmetry is exact against MuJoCo, and its maps are group actions."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from maze.ant import (ACTION_DIM, OBS_DIM, quarter_turns_to, rotate_action, rotate_obs, rotate_qpos,
                      rotate_qvel)

mujoco = pytest.importorskip("mujoco")


@pytest.fixture(scope="module")
def ant_model():
    from maze.ant import ant_xml_path

    return mujoco.MjModel.from_xml_path(str(ant_xml_path()))


def _random_state(model, rng):
    q = model.qpos0.copy()
    q[:2] = rng.uniform(-1, 1, 2)
    q[2] = 0.5  # low enough that the feet reach the floor within the test's 50 steps
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angle = rng.uniform(-0.4, 0.4)  # a tilted torso, not only a heading
    q[3:7] = np.r_[np.cos(angle / 2), np.sin(angle / 2) * axis]
    q[7:] = np.array([0, 1, 0, -1, 0, -1, 0, 1]) * 0.8 + rng.normal(0, 0.1, 8)
    return q, rng.normal(0, 0.5, model.nv)


@pytest.mark.parametrize("k", [1, 2, 3])
def test_turned_trajectory_is_the_trajectory_of_turned_states_and_actions(ant_model, k):
    rng = np.random.default_rng(k)
    d0, d1 = mujoco.MjData(ant_model), mujoco.MjData(ant_model)
    q, v = _random_state(ant_model, rng)
    d0.qpos[:], d0.qvel[:] = q, v
    d1.qpos[:], d1.qvel[:] = rotate_qpos(q, k), rotate_qvel(v, k)
    touched = 0
    for _ in range(10):  # 10 control steps of 5 physics steps (AntMaze's frame skip)
        a = rng.uniform(-1, 1, ACTION_DIM)
        d0.ctrl[:], d1.ctrl[:] = a, rotate_action(a, k)
        for _ in range(5):
            mujoco.mj_step(ant_model, d0)
            mujoco.mj_step(ant_model, d1)
            touched += d0.ncon > 0
        np.testing.assert_allclose(d1.qpos, rotate_qpos(d0.qpos, k), atol=1e-9)
        np.testing.assert_allclose(d1.qvel, rotate_qvel(d0.qvel, k), atol=1e-9)
    assert touched  # the feet met the floor: contacts are part of what was checked


def test_maps_are_a_group_action_and_agree_with_each_other():
    rng = np.random.default_rng(0)
    obs, act = rng.normal(size=(5, OBS_DIM)), rng.uniform(-1, 1, (5, ACTION_DIM))
    obs[:, 1:5] /= np.linalg.norm(obs[:, 1:5], axis=1, keepdims=True)
    qpos, qvel = np.c_[rng.normal(size=(5, 2)), obs[:, :13]], obs[:, 13:]
    for k in range(4):
        for j in range(4):
            np.testing.assert_allclose(rotate_obs(rotate_obs(obs, k), j), rotate_obs(obs, k + j), atol=1e-12)
            np.testing.assert_allclose(rotate_action(rotate_action(act, k), j), rotate_action(act, k + j),
                                       atol=1e-12)
        np.testing.assert_allclose(rotate_obs(obs, k), np.c_[rotate_qpos(qpos, k)[:, 2:], rotate_qvel(qvel, k)],
                                   atol=1e-12)
    np.testing.assert_allclose(rotate_obs(obs, 4), obs, atol=1e-12)
    np.testing.assert_array_equal(rotate_action(act, 0), act)
    # a quarter turn permutes actuators (with signs): norms are kept, nothing is mixed
    np.testing.assert_allclose(np.abs(rotate_action(act, 1)).sum(1), np.abs(act).sum(1))
    # the initial pose of the XML is a fixed point of the joint map
    init = np.r_[0.55, 1, 0, 0, 0, [0, 1, 0, -1, 0, -1, 0, 1], np.zeros(14)]
    np.testing.assert_allclose(rotate_obs(init, 1), init, atol=1e-12)


def test_directions_and_bad_shapes():
    assert [quarter_turns_to(d) for d in ([1, 0.2], [0.1, 2], [-3, 0], [0.5, -1])] == [0, 1, 2, 3]
    with pytest.raises(ValueError, match="27 components, got 29"):
        rotate_obs(np.zeros(29), 1)
    with pytest.raises(ValueError, match="8 components, got 2"):
        rotate_action(np.zeros(2), 1)


def test_cached_matrices_equal_the_explicit_maps():
    from maze.ant import _rotate_action_explicit, _rotate_obs_explicit

    rng = np.random.default_rng(1)
    obs, act = rng.normal(size=(3, OBS_DIM)), rng.normal(size=(3, ACTION_DIM))
    for k in range(4):
        np.testing.assert_allclose(rotate_obs(obs, k), _rotate_obs_explicit(obs, k), atol=1e-12)
        np.testing.assert_allclose(rotate_action(act, k), _rotate_action_explicit(act, k), atol=1e-12)


def test_exported_walker_matches_the_trained_actor(tmp_path):
    """The PPO script's export runs in numpy exactly as the torch actor's mean, and the walker is
    equivariant: turn the ant and its heading by a quarter turn and its action turns with them."""
    import importlib.util

    import torch

    from maze.ant import WALKER_OBS_DIM, AntWalkEnv, AntWalker, learner_input

    spec = importlib.util.spec_from_file_location(
        "train_ant_walker", Path(__file__).resolve().parents[1] / "scripts" / "train_ant_walker.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # its dataclass looks its module up there
    spec.loader.exec_module(mod)
    torch.manual_seed(0)
    agent, rms = mod.Agent(hidden=16), mod.RunningMeanStd((WALKER_OBS_DIM,))
    env = AntWalkEnv(seed=0)
    x = np.stack([env.reset() for _ in range(6)])
    rms.update(x)
    mod.export(agent, rms, tmp_path / "w.npz", {"steps": 0})
    walker = AntWalker(tmp_path / "w.npz")
    with torch.no_grad():
        expected = agent.actor_mean(torch.as_tensor(rms.normalize(x), dtype=torch.float32)).numpy()
    np.testing.assert_allclose(walker.learner_action(x), np.clip(expected, -1, 1), atol=1e-5)

    rng = np.random.default_rng(1)
    quarter = np.array([[0.0, -1.0], [1.0, 0.0]])
    for _ in range(5):
        raw = rng.normal(size=OBS_DIM)
        angle = rng.uniform(-np.pi, np.pi)
        heading = np.array([np.cos(angle), np.sin(angle)])
        walker.reset()
        a = walker.act(raw, 3.0 * heading)  # any length: only the direction counts
        k = quarter_turns_to(heading)
        np.testing.assert_allclose(a, rotate_action(walker.learner_action(learner_input(raw, k, heading)), k),
                                   atol=1e-12)
        for j in range(4):
            walker.reset()
            turned = walker.act(rotate_obs(raw, j), heading @ np.linalg.matrix_power(quarter, j).T)
            np.testing.assert_allclose(turned, rotate_action(a, j), atol=1e-9)


def test_walker_keeps_its_turn_within_the_steering_range(tmp_path):
    """Hysteresis: on a diagonal heading the walker does not relabel the legs back and forth."""
    from maze.ant import MAX_STEER, WALKER_OBS_DIM, AntWalker

    np.savez(tmp_path / "w.npz", obs_mean=np.zeros(WALKER_OBS_DIM), obs_var=np.ones(WALKER_OBS_DIM),
             W0=np.zeros((ACTION_DIM, WALKER_OBS_DIM)), b0=np.zeros(ACTION_DIM), info=np.array("{}"))
    walker = AntWalker(tmp_path / "w.npz")
    assert walker.turn_for(np.array([1.0, 0.9])) == 0  # nearest is +x
    assert walker.turn_for(np.array([0.9, 1.0])) == 0  # past the diagonal, still within MAX_STEER
    steep = np.pi / 2 - (np.pi / 2 - MAX_STEER) / 2 + 0.2
    assert walker.turn_for(np.array([np.cos(steep), np.sin(steep)])) == 1
    walker.reset()
    assert walker.turn_for(np.array([0.9, 1.0])) == 1
    with pytest.raises(ValueError, match="not an ant walker"):
        np.savez(tmp_path / "bad.npz", obs_mean=np.zeros(27), obs_var=np.ones(27), W0=np.zeros((8, 27)),
                 b0=np.zeros(8), info=np.array("{}"))
        AntWalker(tmp_path / "bad.npz")
