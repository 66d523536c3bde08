"""The shipped ant walker (assets/ant_walker.npz) still walks: on open floor along commanded
headings, and through a maze with the BFS expert."""

from __future__ import annotations

import numpy as np
import pytest

from maze.ant import AntWalkEnv, TARGET_SPEED
from maze.experts import DEFAULT_WALKER, default_walker, run_expert_episode


@pytest.fixture(scope="module")
def walker():
    assert DEFAULT_WALKER.exists(), f"{DEFAULT_WALKER} must ship with the package"
    return default_walker(str(DEFAULT_WALKER))


@pytest.mark.parametrize("angle_deg", [0, 90, 180, 270])  # the grid directions a maze path uses
def test_walker_walks_the_commanded_heading(walker, angle_deg):
    env = AntWalkEnv(switch_every=None, seed=1)
    env.reset()
    theta = np.deg2rad(angle_deg)
    heading = np.array([np.cos(theta), np.sin(theta)])
    walker.reset()
    start = env.data.qpos[:2].copy()
    steps = 200  # 10 s
    for _ in range(steps):
        obs = np.concatenate([env.data.qpos[2:], env.data.qvel])
        # the env's own command is ignored: drive the ant through the world-frame actions directly
        env.data.ctrl[:] = walker.act(obs, heading)
        for _ in range(5):
            env._mj.mj_step(env.model, env.data)
        assert 0.2 <= env.data.qpos[2] <= 1.0, "the ant flipped over"
    moved = env.data.qpos[:2] - start
    along = moved @ heading
    across = abs(moved @ np.array([-heading[1], heading[0]]))
    assert along > 0.5 * TARGET_SPEED * steps * env.dt  # at least half the trained speed on average
    assert across < 0.25 * along


def test_expert_solves_the_umaze_with_the_walker():
    from maze.envs import MazeDomainEnv

    env = MazeDomainEnv("umaze", "ant")
    ep = run_expert_episode(env, 4, seed=0, start_cell=(1, 1))  # end to end of the U: 2 turns
    env.close()
    assert ep.success and not ep.fell and ep.length < env.horizon
    assert ep.native.shape[1] == 29 and ep.actions.shape[1] == 8


def test_maze_mr_runs_end_to_end(tmp_path):
    """Maze-MR through the same command path: the ant's demos come from the shipped walker, the
    model has per-domain 4-D / 29-D inputs and 2-D / 8-D outputs, the ant runs the policy."""
    import json

    from maze.transfer import MazeTransferConfig, run_maze_transfer
    from xrobot.methods.latent import load_checkpoint

    cfg = MazeTransferConfig(setting="MR", maze="umaze", method="ours-s", target_goal=4, demos=2, seed=0,
                             episodes=1, source_episodes=1, video=0, out=str(tmp_path / "run"),
                             data_dir=str(tmp_path / "data"), device="cpu", align_epochs=1, adapt_epochs=1,
                             max_steps_per_epoch=2, width=32, batch_size=64, score_steps=10,
                             embedding="pca", proxy_check_episodes=1, proxy_check_goals=1, threads=1,
                             progress=False)
    metrics = run_maze_transfer(cfg)
    assert metrics["evaluation"]["num_episodes"] == 1 and metrics["evaluation"]["domain"] == "ant"
    assert set(metrics["proxy_check"]["domains"]) == {"point-noinertia-swap", "ant"}
    assert json.loads((tmp_path / "run" / "status.json").read_text())["state"] == "complete"
    policy = load_checkpoint(tmp_path / "run" / "checkpoint.pt")
    assert policy.meta["domains"] == {"point-noinertia-swap": 0, "ant": 1}
    assert policy.act(np.zeros((2, 29), np.float32), domain=1, task=4).shape == (2, 8)
    assert policy.act(np.zeros((2, 4), np.float32), domain=0, task=4).shape == (2, 2)
