"""The paper's other baselines (CCA, IfO, XIRL, Cond): the maths of each, and each end to end
through ``xrobot maze transfer`` on a tiny budget (two demos per goal, a few hundred environment
steps), its checkpoint back through ``xrobot maze evaluate``, an interrupted RL run resumed, and
the one-line refusals."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

pytest.importorskip("stable_baselines3")
pytest.importorskip("sklearn")
pytest.importorskip("dtaidistance")

from xrobot.errors import XRobotError  # noqa: E402

pytestmark = pytest.mark.usefixtures("one_torch_thread")


# -- maths ---------------------------------------------------------------------------------------
def test_a_learning_curves_rise_is_its_last_quarter_over_the_quarter_before():
    """A rising curve's rise is its last quarter's mean success minus the quarter before's; a flat
    one's is zero; a zero-shot cell (no curve) has none, in the maze tables' column too."""
    from maze.tables import _rl_rise
    from xrobot.methods.rl.training_rl import curve_rise

    pts = lambda ys: [{"env_steps": 2000 * (i + 1), "success_rate": y} for i, y in enumerate(ys)]
    assert curve_rise(pts([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7])) == pytest.approx(0.2)  # 0.65 - 0.45
    assert curve_rise(pts([0.1, 0.6, 0.6, 0.6, 0.6])) == pytest.approx(0.0)
    assert curve_rise(pts([0.2, 0.5])) == pytest.approx(0.3)
    assert curve_rise(pts([0.5])) is None and curve_rise([]) is None
    assert _rl_rise({"phases": {"adapt": {"learning_curve": pts([0.0, 0.0, 1.0, 1.0])}}}) == pytest.approx(0.0)
    assert _rl_rise({"phases": {"align": {}}}) is None and _rl_rise({}) is None


def _walks(rng, n: int, length: int, dim: int = 4) -> list[np.ndarray]:
    return [np.cumsum(rng.normal(size=(length + int(rng.integers(5)), dim)), 0).astype(np.float32)
            for _ in range(n)]


def test_cca_recovers_a_linear_correspondence():
    """Target states that are an invertible linear map of the source's, step for step (one
    trajectory per task, so the pairing by task and time is the true one): the canonical maps
    send both to the same features (correlations ~1, feature gap ~0)."""
    from xrobot.methods.cca.training_cca import fit_cca, paired_sequences

    rng = np.random.default_rng(0)
    a = rng.normal(size=(4, 4)) + 2 * np.eye(4)
    src = [(w, k) for k in range(8) for w in _walks(rng, 1, 30)]
    tgt = [(w @ a + 1.5, k) for w, k in src]
    x, y = paired_sequences(src, tgt, np.random.default_rng(1))
    np.testing.assert_allclose(y, x @ a + 1.5, rtol=1e-4, atol=1e-3)
    maps, rec = fit_cca(x, y, 4, 10_000, 500, np.random.default_rng(2))
    assert min(rec["canonical_correlations"]) > 0.999
    (wx, bx), (wy, by) = maps
    probe = rng.normal(size=(50, 4)).astype(np.float32) * 10
    np.testing.assert_allclose(probe @ wx + bx, (probe @ a + 1.5) @ wy + by, atol=1e-2 * np.abs(probe @ wx).max())
    assert rec["paired_feature_mse"] < 1e-3
    # unrelated target trajectories: no such correspondence
    _, rec0 = fit_cca(x, np.random.default_rng(3).normal(size=y.shape), 4, 10_000, 500, np.random.default_rng(2))
    assert max(rec0["canonical_correlations"]) < 0.2


def test_paired_sequences_pad_with_the_last_state_and_sort_by_task():
    from xrobot.methods.cca.training_cca import paired_sequences

    src = [(np.full((3, 1), 1.0), 1), (np.full((2, 1), 0.0), 0), (np.full((2, 1), 5.0), 0)]
    tgt = [(np.array([[0.0], [1.0], [2.0], [3.0]]), 1), (np.full((1, 1), 9.0), 0)]
    x, y = paired_sequences(src, tgt, np.random.default_rng(0))
    assert x.shape == y.shape == (8, 1)  # one pair per task (the target has one of each), length 4
    assert x[:4, 0].tolist() in ([0, 0, 0, 0], [5, 5, 5, 5]) and y[:4, 0].tolist() == [9, 9, 9, 9]
    assert x[4:, 0].tolist() == [1, 1, 1, 1] and y[4:, 0].tolist() == [0, 1, 2, 3]


def test_tracking_reward_is_the_mean_feature_distance_at_each_step():
    from xrobot.methods.rl.training_rl import tracking_reward

    f1 = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    f2 = np.array([[0.0, 2.0], [1.0, 2.0]])  # shorter: padded with its last feature
    r = tracking_reward([f1, f2], lambda s: s)
    g = np.array([1.0, 1.0])
    assert r(g, 1) == pytest.approx(-(1.0 + 1.0) / 2)
    assert r(g, 2) == pytest.approx(-((1 + 1) + (0 + 1)) / 2)
    assert r(g, 50) == r(g, 2)  # past the longest demo: its end
    assert r(np.array([1.0, 0.0]), 1) == pytest.approx(-(0 + 4) / 2)


def test_dtw_pairs_align_a_time_warped_copy():
    from xrobot.methods.ifo.training_ifo import dtw_pairs, matched_states

    rng = np.random.default_rng(0)
    a = np.cumsum(rng.normal(size=(40, 3)), 0)
    warp = np.sort(np.concatenate([np.arange(40), rng.choice(40, 25)]))  # some steps held longer
    b = a[warp]
    path = dtw_pairs(a, b)
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (39, len(b) - 1)
    assert np.all(np.diff(path, axis=0) >= 0)
    np.testing.assert_allclose(a[path[:, 0]], b[path[:, 1]])  # every matched pair is the same state
    x, y, rec = matched_states([(a, 0)], [(b, 0)], np.random.default_rng(1), None)
    assert rec["demo_pairs"] == 1 and np.allclose(x, y)


def test_tcc_loss_is_lower_for_aligned_sequences():
    from xrobot.methods.xirl.method_xirl import tcc_loss

    """Cycle-back classification from u through v comes back to each frame when v passes through
    u's states (a time-warped copy); through an unrelated sequence it does not."""
    g = torch.Generator().manual_seed(0)
    u = torch.cumsum(torch.randn(4, 16, 8, generator=g), 1)
    warp = torch.sort(torch.cat([torch.arange(16), torch.randint(16, (16,), generator=g)]))[0][::2]
    aligned = tcc_loss(u, u[:, warp] + 0.01 * torch.randn(4, 16, 8, generator=g))
    unrelated = tcc_loss(u, torch.cumsum(torch.randn(4, 16, 8, generator=g), 1))
    assert aligned < 0.5 * unrelated


def test_xirl_reward_is_zero_at_the_goal_and_minus_one_over_the_fraction_at_the_start():
    from xrobot.methods.xirl.training_xirl import goal_reward

    demo = np.array([[3.0, 4.0], [1.0, 1.0], [0.0, 0.0]])
    r = goal_reward(lambda s: s, [demo], kappa_fraction=0.1)
    assert r(np.zeros(2), 0) == 0.0 and r(demo[0], 0) == pytest.approx(-10.0)
    assert r.kappa == pytest.approx(0.5)


def _tiny_cond_config(**kw):
    from xrobot.methods.cond.method_cond import CondConfig

    return CondConfig(width=32, heads=2, encoder_layers=1, decoder_layers=1, feedforward=32, dropout=0.0,
                      max_len=12, **kw).validate()


def test_cond_is_causal_in_the_history():
    from xrobot.methods.cond.method_cond import CondModel

    torch.manual_seed(0)
    model = CondModel([3, 3], [2, 2], 2, _tiny_cond_config()).eval()
    demo_s, demo_a, obs = torch.randn(1, 5, 3), torch.randn(1, 5, 2), torch.randn(1, 6, 3)
    pad5, pad6 = torch.zeros(1, 5, dtype=torch.bool), torch.zeros(1, 6, dtype=torch.bool)
    out = model.forward_seq(demo_s, demo_a, pad5, obs, pad6, 1)
    later = obs.clone()
    later[:, 4:] += 5.0  # change the future
    out2 = model.forward_seq(demo_s, demo_a, pad5, later, pad6, 1)
    torch.testing.assert_close(out[:, :4], out2[:, :4])
    assert not torch.allclose(out[:, 4:], out2[:, 4:])


def test_cond_attends_to_the_demo():
    """The agent's observations carry nothing of its task; the action is the demo's (+0.8 on
    task 0, -0.8 on task 1): trained, the policy's action follows the demo it is given."""
    from xrobot.methods.cond.method_cond import CondModel
    from xrobot.methods.cond.training_cond import train_cond

    rng = np.random.default_rng(0)
    sign = {0: 0.8, 1: -0.8}
    traj = lambda k: (rng.normal(size=(8, 3)).astype(np.float32), np.full((8, 2), sign[k], np.float32), k)
    demos = [traj(k) for k in (0, 1) for _ in range(4)]
    agents = [[], [traj(k) for k in (0, 1) for _ in range(8)]]
    cfg = _tiny_cond_config(epochs=60, batch_size=16, lr=3e-3, agent_domains="target")
    torch.manual_seed(0)
    model = CondModel([3, 3], [2, 2], 2, cfg)
    hist = train_cond(model, demos, agents, cfg)
    assert hist["bc_loss"][-1] < 0.05 < hist["bc_loss"][0]
    obs = torch.randn(1, 8, 3)
    pad = torch.zeros(1, 8, dtype=torch.bool)
    with torch.no_grad():
        for k in (0, 1):
            s, a, _ = traj(k)
            out = model.forward_seq(torch.from_numpy(s)[None], torch.from_numpy(a)[None], pad, obs, pad, 1)
            assert torch.all(torch.sign(out) == np.sign(sign[k]))


def test_cond_training_resumes_bit_for_bit(tmp_path):
    """Two epochs, interrupted, then the third from the saved state: the weights of three epochs
    in one go (weights, optimiser and the pair draw's generator are all in the state file)."""
    from xrobot.methods.cond.method_cond import CondModel
    from xrobot.methods.cond.training_cond import train_cond

    rng = np.random.default_rng(0)
    traj = lambda k: (rng.normal(size=(6, 3)).astype(np.float32), rng.uniform(-1, 1, (6, 2)).astype(np.float32), k)
    demos = [traj(k) for k in (0, 1) for _ in range(2)]
    agents = [demos, [traj(k) for k in (0, 1) for _ in range(3)]]
    finals = []
    for split in (False, True):
        torch.manual_seed(0)
        model = CondModel([3, 3], [2, 2], 2, _tiny_cond_config(epochs=3, batch_size=2))
        state = tmp_path / f"state{split}.pt"
        if split:
            train_cond(model, demos, agents, _tiny_cond_config(epochs=2, batch_size=2), state)
        hist = train_cond(model, demos, agents, _tiny_cond_config(epochs=3, batch_size=2), state)
        assert hist["epoch"] == [1, 2, 3]
        finals.append({k: v.clone() for k, v in model.state_dict().items()})
    for k in finals[0]:
        torch.testing.assert_close(finals[0][k], finals[1][k], rtol=0, atol=0)


@pytest.mark.parametrize("algorithm", ["ddpg", "sac"])
def test_the_checkpointed_actor_is_stable_baselines3s(algorithm):
    import gymnasium as gym
    from stable_baselines3 import DDPG, SAC

    from xrobot.methods.rl import Actor

    env = gym.make("Pendulum-v1")
    hidden = (16, 8)
    sb3 = (DDPG if algorithm == "ddpg" else SAC)("MlpPolicy", env, policy_kwargs={"net_arch": list(hidden)},
                                                 learning_starts=0, buffer_size=100, seed=0, device="cpu")
    actor = Actor(3, 1, hidden)
    actor.copy_from(sb3)
    obs = np.random.default_rng(0).uniform(-1, 1, size=(5, 3)).astype(np.float32)
    want, _ = sb3.predict(obs, deterministic=True)
    with torch.no_grad():
        got = actor(torch.from_numpy(obs)).numpy() * 2.0  # Pendulum's actions are in [-2, 2]
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)


# -- end to end ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("maze_data")


def _cfg(data_dir, out, method, setting="O", **kw):
    from maze.transfer import MazeTransferConfig

    budget = {"env_steps": 200} if method in ("cca", "ifo", "xirl") else {}
    if method in ("ifo", "xirl", "cond"):
        budget.update(align_epochs=1, max_steps_per_epoch=2)
    if method == "cond":
        budget.update(width=32)
    return MazeTransferConfig(setting=setting, maze="umaze", method=method, target_goal=4, demos=2, seed=0,
                              episodes=1, video=0, out=str(out), data_dir=str(data_dir), device="cpu",
                              score_steps=10, picture=False, threads=1, progress=False, **{**budget, **kw})


@pytest.mark.parametrize("method,setting", [("cca", "O"), ("ifo", "OA"), ("xirl", "O"), ("cond", "O")])
def test_each_baseline_end_to_end_and_reevaluated(data_dir, tmp_path, method, setting):
    from maze.evaluate import evaluate_maze_run
    from maze.transfer import run_maze_transfer
    from xrobot.methods import get_method, load_policy

    cfg = _cfg(data_dir, tmp_path / "run", method, setting)
    m = run_maze_transfer(cfg)
    run = tmp_path / "run"
    assert json.loads((run / "status.json").read_text())["state"] == "complete"
    assert m["evaluation"]["num_episodes"] == 1 and np.isfinite(m["alignment"]["alignment_mse"])
    policy = load_policy(run / "checkpoint.pt")
    assert policy.kind == get_method(method).checkpoint_kind and policy.meta["method"] == method
    if method == "cond":  # zero-shot: no adaptation; the source demo of every goal is in the checkpoint
        assert "adapt" not in m["phases"] and "source_evaluation" in m
        assert set(m["phases"]["align"]["demo_lengths"]) == {str(k) for k in range(7)}
    else:
        curve = m["phases"]["adapt"]["learning_curve"]
        assert curve[-1]["env_steps"] == 200 and m["phases"]["adapt"]["env_steps"] == 200
        assert "source_evaluation" not in m  # no source-domain policy to evaluate
        assert "adaptation (RL): success rate" in (run / "report.html").read_text()
    res = evaluate_maze_run(run, episodes=1, progress=False)
    assert res["domain"] == "point-swap" or res["domain"] == "point-swap-neg"
    # the reloaded policy acts as the trained one did: the same first episode
    assert res["episodes"][0]["success"] == m["evaluation"]["episodes"][0]["success"]
    assert res["episodes"][0]["length"] == m["evaluation"]["episodes"][0]["length"]


def test_an_interrupted_rl_run_resumes_where_it_stopped(data_dir, tmp_path, monkeypatch):
    from maze.transfer import run_maze_transfer
    from xrobot.methods.rl import training_rl

    cfg = _cfg(data_dir, tmp_path / "run", "cca", env_steps=300)
    real_step, calls = training_rl.RewardEnv.step, {"n": 0}

    def interrupted(self, action):
        calls["n"] += 1
        if calls["n"] == 120:
            raise KeyboardInterrupt
        return real_step(self, action)

    monkeypatch.setattr(training_rl.RewardEnv, "step", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_maze_transfer(cfg)
    run = tmp_path / "run"
    assert json.loads((run / "status.json").read_text())["state"] == "interrupted"
    assert (run / "method_state" / "rl_model.zip").is_file()
    monkeypatch.setattr(training_rl.RewardEnv, "step", real_step)
    m = run_maze_transfer(dataclasses.replace(cfg))
    adapt = m["phases"]["adapt"]
    assert m["phases"]["align"]["resumed"] is True
    assert adapt["resumed_at"] == 119 and adapt["env_steps"] == 300


def test_refusals_write_nothing(data_dir, tmp_path):
    out = tmp_path / "never"
    for method, options, match in (
            ("cca", {"lam": 0.3}, r"--lam \(lam=0.3\) is not an option of method 'cca'; its options: --env-steps"),
            ("cond", {"env_steps": 10}, "--env-steps .* is not an option of method 'cond'"),
            ("cond", {"min_steps_per_epoch": 5}, "--min-steps-per-epoch .* is not an option of method 'cond'"),
            ("ours", {"env_steps": 10}, "--env-steps .* is not an option of method 'ours'"),
            ("ifo", {"compare_no_adv": True}, "--compare-no-adv .* is not an option of method 'ifo'"),
            ("xirl", {"setting": "OA"}, "runs on setting O only.*valid settings: O"),
            ("cca", {"env_steps": 0}, "env_steps must be a positive integer, got 0"),
            ("cond", {"width": 30}, r"width \(30\) must be a multiple of heads \(8\)")):
        cfg = _cfg(data_dir, out, method, **options)
        if method == "ours":
            cfg = dataclasses.replace(cfg, align_epochs=None, max_steps_per_epoch=None)
        with pytest.raises(XRobotError, match=match):
            cfg.validate()
    assert not out.exists()


def test_the_baselines_refuse_the_robot_domain():
    from xrobot.arm.transfer import TransferConfig

    for method in ("cca", "cond"):
        with pytest.raises(XRobotError, match=f"--method {method} .*maze transfer"):
            TransferConfig(method=method).validate()


def test_quick_and_the_default_recipe_give_each_baseline_the_options_it_takes():
    from maze.cli import QUICK
    from maze.recipes import RECIPES
    from maze.transfer import MazeTransferConfig
    from xrobot.pipeline.recipes import apply_recipe

    resolve = lambda method: apply_recipe(MazeTransferConfig, RECIPES, "default", {"method": method, "setting": "O"},
                                          QUICK).validate()
    cca, cond, ours = resolve("cca"), resolve("cond"), resolve("ours")
    assert (cca.env_steps, cca.align_epochs, cca.max_steps_per_epoch, cca.scale) == (2000, None, None, "tiny")
    assert (cond.env_steps, cond.align_epochs, cond.max_steps_per_epoch) == (None, 3, 100)
    assert (ours.env_steps, ours.align_epochs, ours.align_loss) == (None, 3, "mmd")
