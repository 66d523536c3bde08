"""xrobot.methods.gama on the synthetic two-domain problem of test_align, plus its mechanics.

The problem (``test_align.Problem``): a 2-D latent position x, nine goal-reaching tasks; domain 0
observes ``A0 x + b0`` (4-D), domain 1 ``A1 x + b1`` (5-D), and domain 1's actions are domain 0's
rotated by 90 degrees. The true state map target -> source is therefore known (affine), which is
what GAMA's f should recover; the target task is a corner goal held out of the proxy tasks.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from test_align import HORIZON, PROXY, TARGET, Problem  # the same synthetic construction
from xrobot.methods.latent import AlignConfig, LatentPolicyModel, save_checkpoint
from xrobot.core.data import DomainData, Normalizer, fit_normalizers
from xrobot.core.checkpoint import LoadedPolicy
from xrobot.core.runtime import seed_everything
from xrobot.methods.latent import CHECKPOINT_KIND as ALIGN_KIND
from xrobot.methods.gama import (GAMA_FORMAT_VERSION, PHASES, GamaConfig, GamaModel, LoadedGama,
                                 adapt_policy, align_maps, fit_dynamics, fit_source_policy, load_gama,
                                 per_phase_progress, phase_records, save_gama, train_gama, transitions)
from xrobot.methods import checkpoint_kind, load_policy
from xrobot.errors import XRobotError
from conftest import assert_exact_round_trip, weights


# tiny networks train fastest on one thread (fixture in conftest.py)
pytestmark = pytest.mark.usefixtures("one_torch_thread")


def with_episodes(data: DomainData) -> DomainData:
    """Problem.data concatenates fixed-length rollouts: an episode starts every HORIZON steps."""
    return DomainData(data.states, data.actions, data.tasks, data.domain,
                      np.arange(0, len(data), HORIZON))


def small_cfg(**kw) -> GamaConfig:
    # Smaller nets, fewer epochs and a higher lr than the paper's (200x200 maps, 5x256 policy,
    # 20 epochs, 1e-4) so that the test runs in seconds. With the paper's GamaConfig() (device
    # cpu) problem seed 0 gives a relative state-map error of 0.005 and a zero-shot target action
    # MSE of 0.024 (lam=0: 0.10 and 0.038) in ~17 s.
    base = dict(map_hidden=(64, 64), disc_hidden=(64, 64), dyn_hidden=(64, 64),
                policy_hidden=(64, 64), lr=1e-3, batch_size=128, dynamics_epochs=5,
                policy_epochs=10, align_epochs=10, adapt_epochs=20, device="cpu")
    return GamaConfig(**{**base, **kw})


def relative_state_map_error(model: GamaModel, norms: list[Normalizer], prob: Problem) -> float:
    """Mean ||f(s_1(x)) - s_0(x)||^2 over the same latent x (normalised), relative to Var(s_0).

    0 = f is the true correspondence; 1 = no better than always answering the source mean.
    """
    x = np.random.default_rng(5).uniform(-1, 1, (2000, 2)).astype(np.float32)
    s0 = norms[0].normalize(prob.state(x, 0))
    with torch.no_grad():
        mapped = model.f(torch.from_numpy(norms[1].normalize(prob.state(x, 1)))).numpy()
    return float(((mapped - s0) ** 2).sum(1).mean() / ((s0 - s0.mean(0)) ** 2).sum(1).mean())


def target_action_error(model: GamaModel, norms: list[Normalizer], data: DomainData) -> float:
    with torch.no_grad():
        pred = model(torch.from_numpy(norms[1].normalize(data.states)), 1, TARGET).numpy()
    return float(((pred - data.actions) ** 2).mean())


@pytest.fixture(scope="module")
def gama_run():
    prob = Problem(seed=0)
    raw = [with_episodes(prob.data(0, PROXY)), with_episodes(prob.data(1, PROXY))]
    norms = fit_normalizers(raw)
    src_proxy, tgt_proxy = [n.apply(d) for n, d in zip(norms, raw)]
    src_target = norms[0].apply(prob.data(0, [TARGET]))
    target_eval = with_episodes(prob.data(1, [TARGET], n_traj=40))  # raw, never trained on
    rows = []
    cfg = small_cfg(lam=0.5)
    model, hist = train_gama(src_proxy, tgt_proxy, src_target, 9, cfg, progress=rows.append)
    # Baseline: untrained maps (and dynamics), the source policy trained on the target task alone.
    seed_everything(0)
    untrained = GamaModel([4, 5], [2, 2], 9, cfg)
    adapt_policy(untrained, src_target, cfg)
    return dict(prob=prob, norms=norms, model=model, hist=hist, rows=rows, cfg=cfg,
                untrained=untrained, target_eval=target_eval, tgt_proxy=tgt_proxy)


# -- GAMA's claims on a problem with an exact correspondence ---------------------------------------

def test_dynamics_model_fits(gama_run):
    norms, model = gama_run["norms"], gama_run["model"]
    # held out: target-task transitions of the target domain, which T_y never saw
    tr = transitions(norms[1].apply(gama_run["target_eval"]))
    with torch.no_grad():
        pred = model.predict_next(torch.from_numpy(tr.states), torch.from_numpy(tr.actions)).numpy()
    mse = float(((pred - tr.next_states) ** 2).mean())
    identity = float(((tr.states - tr.next_states) ** 2).mean())
    # Measured on problem seeds 0-5: 0.0022-0.0028 vs 0.028-0.065 for s' = s (ratio <= 0.09);
    # the floor is the problem's transition noise.
    assert mse < 0.2 * identity
    hist = gama_run["hist"]["dynamics"]
    assert hist["dyn_loss"][-1] < 0.2 * hist["identity_loss"][-1]
    assert mse < 3 * hist["dyn_loss"][-1]  # no overfitting to the proxy tasks' transitions


def test_state_map_recovers_the_correspondence(gama_run):
    err = relative_state_map_error(gama_run["model"], gama_run["norms"], gama_run["prob"])
    untrained = relative_state_map_error(gama_run["untrained"], gama_run["norms"], gama_run["prob"])
    # Measured on seeds 0-5 with this config: 0.011-0.033 (untrained f: 0.92-1.05, the
    # source-mean predictor: 1 by construction). With lam=0 (BC-only maps) 0.004-0.28: the
    # adversarial term is what makes the recovery reliable here.
    assert err < 0.2
    assert err < 0.2 * untrained


def test_zero_shot_composed_policy(gama_run):
    err = target_action_error(gama_run["model"], gama_run["norms"], gama_run["target_eval"])
    base = target_action_error(gama_run["untrained"], gama_run["norms"], gama_run["target_eval"])
    zero = float((gama_run["target_eval"].actions ** 2).mean())
    # Target-domain action MSE of g(pi_x(f(s))) on the held-out task. Measured on seeds 0-5:
    # 0.008-0.037; untrained maps with the same adapted pi_x 0.37-0.43; zero action 0.34-0.39.
    assert err < 0.25 * base
    assert err < 0.25 * zero


def test_adversarial_game_and_history(gama_run):
    hist, rows, cfg = gama_run["hist"], gama_run["rows"], gama_run["cfg"]
    assert list(hist) == list(PHASES)
    align = hist["align"]
    assert set(align) >= {"bc_loss", "gen_loss", "disc_loss", "disc_accuracy", "steps", "samples",
                          "wall_s", "samples_per_s"}
    # The maps fool the discriminator (0.50-0.53 measured at lam=0.5, 0.67-1.00 at lam=0) while
    # the BC term on the target's proxy demos still fits.
    assert align["disc_accuracy"][-1] < 0.7
    assert align["bc_loss"][-1] < 0.02
    assert all(r > 0 for h in hist.values() for r in h["samples_per_s"])
    # one progress row per epoch of every phase, in phase order
    expected = [(p, e, n) for p, n in (("dynamics", cfg.dynamics_epochs),
                                       ("policy", cfg.policy_epochs),
                                       ("align", cfg.align_epochs), ("adapt", cfg.adapt_epochs))
                for e in range(1, n + 1)]
    assert [(r["phase"], r["epoch"], r["epochs"]) for r in rows] == expected


def test_per_phase_progress_makes_one_callback_per_phase():
    made, seen = [], []
    progress = per_phase_progress(lambda phase: made.append(phase) or
                                  (lambda row: seen.append((phase, row["epoch"]))))
    train_gama(*tiny_domains(), 4, tiny_cfg(dynamics_epochs=1, adapt_epochs=3), progress=progress)
    assert made == list(PHASES)
    assert seen == [("dynamics", 1), ("policy", 1), ("policy", 2), ("align", 1), ("align", 2),
                    ("adapt", 1), ("adapt", 2), ("adapt", 3)]


def test_phase_records_split_the_wall_time_into_the_run_directory_phases():
    _, hist = train_gama(*tiny_domains(), 4, tiny_cfg(dynamics_epochs=1, adapt_epochs=2))
    records = phase_records(hist, seconds=100.0)
    assert set(records) == {"align", "adapt"}
    assert records["adapt"]["seconds"] == pytest.approx(sum(hist["adapt"]["wall_s"]))
    assert records["align"]["seconds"] + records["adapt"]["seconds"] == pytest.approx(100.0)
    assert records["align"]["history"] is hist["align"]
    assert set(records["align"]["pretraining"]) == {"dynamics", "policy"}


def test_min_steps_per_epoch_applies_to_every_phase():
    _, hist = train_gama(*tiny_domains(), 4, tiny_cfg(dynamics_epochs=1, adapt_epochs=1, min_steps_per_epoch=40))
    assert {phase: h["steps"] for phase, h in hist.items()} == {p: [40] * len(hist[p]["steps"]) for p in PHASES}


# -- data ------------------------------------------------------------------------------------------

def test_transitions_pair_steps_with_their_successor_and_drop_episode_ends():
    states = np.arange(9, dtype=np.float32)[:, None] * np.ones((1, 2), np.float32)
    data = DomainData(states, np.zeros((9, 1)), [0, 0, 0, 1, 2, 2, 2, 3, 3], 0,
                      episode_starts=[0, 3, 4, 7])  # lengths 3, 1, 3, 2
    tr = transitions(data)
    assert tr.states[:, 0].tolist() == [0, 1, 4, 5, 7]  # 2, 6, 8 end an episode; 3 is alone
    assert tr.next_states[:, 0].tolist() == [1, 2, 5, 6, 8]
    assert tr.tasks.tolist() == [0, 0, 2, 2, 3] and len(tr) == 5
    with pytest.raises(XRobotError, match="episode_starts"):
        transitions(DomainData(states, np.zeros((9, 1)), np.zeros(9), 0))
    with pytest.raises(XRobotError, match="strictly increasing"):
        transitions(DomainData(states, np.zeros((9, 1)), np.zeros(9), 0, [0, 4, 4]))
    with pytest.raises(XRobotError, match="task id changes"):
        transitions(DomainData(states, np.zeros((9, 1)), [0, 1, 1, 1, 1, 1, 1, 1, 1], 0, [0]))


def tiny_domains(seed: int = 0):
    rng = np.random.default_rng(seed)
    make = lambda n, s, a, d, tasks: DomainData(
        rng.normal(size=(n, s)), rng.uniform(-1, 1, size=(n, a)),
        np.repeat(rng.choice(tasks, n // 10), 10), d, np.arange(0, n, 10))
    return make(120, 4, 2, 0, [0, 1, 2]), make(80, 5, 3, 1, [0, 1, 2]), make(40, 4, 2, 0, [3])


def tiny_cfg(**kw) -> GamaConfig:
    base = dict(map_hidden=(8,), disc_hidden=(8,), dyn_hidden=(8,), policy_hidden=(8, 8),
                batch_size=32, dynamics_epochs=2, policy_epochs=2, align_epochs=2, adapt_epochs=2,
                lr=1e-3, device="cpu")
    return GamaConfig(**{**base, **kw})


def test_each_phase_trains_only_its_networks():
    src, tgt, src_target = tiny_domains()
    cfg = tiny_cfg()
    seed_everything(0)
    model = GamaModel([4, 5], [2, 3], 4, cfg)
    owners = {"dynamics": ("dynamics.",), "policy": ("policy_net.",),
              "align": ("state_map.", "action_map.", "discriminator."), "adapt": ("policy_net.",)}
    calls = {"dynamics": lambda: fit_dynamics(model, tgt, cfg),
             "policy": lambda: fit_source_policy(model, src, cfg),
             "align": lambda: align_maps(model, src, tgt, cfg),
             "adapt": lambda: adapt_policy(model, src_target, cfg)}
    for phase in PHASES:
        before = weights(model)
        calls[phase]()
        after = weights(model)
        for name in before:
            changed = not torch.equal(before[name], after[name])
            assert changed == name.startswith(owners[phase]), (phase, name)
    assert all(p.requires_grad for p in model.parameters())  # freezing is scoped to each phase


def test_same_seed_is_bit_identical_and_seed_matters():
    strip = lambda h: {p: {k: v for k, v in ph.items() if k not in ("wall_s", "samples_per_s")}
                       for p, ph in h.items()}
    m1, h1 = train_gama(*tiny_domains(), 4, tiny_cfg(seed=3))
    m2, h2 = train_gama(*tiny_domains(), 4, tiny_cfg(seed=3))
    m3, _ = train_gama(*tiny_domains(), 4, tiny_cfg(seed=4))
    w1, w2, w3 = weights(m1), weights(m2), weights(m3)
    assert all(torch.equal(w1[k], w2[k]) for k in w1)
    assert strip(h1) == strip(h2)
    assert not any(torch.equal(w1[k], w3[k]) for k in w1)


def test_bad_inputs_name_the_problem():
    src, tgt, src_target = tiny_domains()
    with pytest.raises(XRobotError, match="tgt_proxy must be domain 1"):
        train_gama(src, src, src_target, 4, tiny_cfg())
    with pytest.raises(XRobotError, match="task id 3 out of range"):
        train_gama(src, tgt, src_target, 3, tiny_cfg())
    loud = DomainData(src.states, src.actions * 2, src.tasks, 0, src.episode_starts)
    with pytest.raises(XRobotError, match=r"\[-1, 1\]"):
        train_gama(loud, tgt, src_target, 4, tiny_cfg())
    with pytest.raises(XRobotError, match="episode_starts"):
        train_gama(src, DomainData(tgt.states, tgt.actions, tgt.tasks, 1), src_target, 4,
                   tiny_cfg())
    model = GamaModel([4, 5], [2, 3], 4, tiny_cfg())
    with pytest.raises(XRobotError, match="map_hidden=\\(16,\\) \\(model: \\(8,\\)\\)"):
        align_maps(model, src, tgt, tiny_cfg(map_hidden=(16,)))


# -- config ----------------------------------------------------------------------------------------

def test_config_defaults_validation_and_round_trip():
    cfg = GamaConfig()
    assert (cfg.lam, cfg.lr, cfg.batch_size) == (0.5, 1e-4, 256)
    assert (cfg.map_hidden, cfg.disc_hidden, cfg.dyn_hidden) == ((200, 200), (64, 64),
                                                                  (64, 64, 64))
    assert cfg.activation == "leaky_relu" and cfg.gen_loss == "nonsaturating"
    assert cfg.validate() is cfg
    again = GamaConfig.from_dict(json.loads(json.dumps(tiny_cfg(seed=7).to_dict())))
    assert again == tiny_cfg(seed=7) and isinstance(again.map_hidden, tuple)
    for field, value, needle in (("gen_loss", "wgan", "nonsaturating"),
                                 ("activation", "gelu", "leaky_relu"), ("lam", -1.0, "lam"),
                                 ("lr", 0.0, "lr"), ("map_hidden", (0,), "map_hidden"),
                                 ("batch_size", 1, "batch_size"),
                                 ("align_epochs", -1, "align_epochs"), ("device", "tpu", "cuda"),
                                 ("max_steps_per_epoch", 0, "max_steps_per_epoch"),
                                 ("min_steps_per_epoch", 0, "min_steps_per_epoch")):
        with pytest.raises(XRobotError) as err:
            GamaConfig(**{field: value}).validate()
        assert needle in str(err.value) and str(value) in str(err.value), field
    with pytest.raises(XRobotError, match="lamda"):
        GamaConfig.from_dict({"lamda": 1.0})


def test_generator_loss_forms():
    model = GamaModel([3, 3], [2, 2], 2, tiny_cfg(gen_loss="minimax"))
    assert model(torch.zeros(4, 3), 0, 1).shape == (4, 2)
    from xrobot.methods.gama import _gen_loss
    logits = torch.tensor([-3.0, 0.0, 3.0])
    d = torch.sigmoid(logits)
    assert torch.allclose(_gen_loss(logits, "nonsaturating"), -torch.log(d).mean())
    assert torch.allclose(_gen_loss(logits, "minimax"), torch.log(1 - d).mean())


# -- checkpoints -------------------------------------------------------------------------------------

def test_save_load_round_trip_is_exact_and_load_policy_dispatches(tmp_path):
    src, tgt, src_target = tiny_domains()
    norms = fit_normalizers([src, tgt])
    cfg = tiny_cfg()
    model, _ = train_gama(norms[0].apply(src), norms[1].apply(tgt), norms[0].apply(src_target),
                          4, cfg)
    meta = {"src": "Sawyer", "tgt": "UR5e", "domains": {"Sawyer": 0, "UR5e": 1}, "target_task": 3}
    live = LoadedGama(model, cfg, norms, meta)
    path = save_gama(tmp_path / "run" / "checkpoint.pt", model, cfg, norms, meta)
    loaded = load_gama(path)
    raw = assert_exact_round_trip(live, loaded, model, cfg, meta, [src.states, tgt.states], 3, ([4, 5], [2, 3], 4))
    for d, data in ((0, src), (1, tgt)):
        out = loaded.act(data.states[:7] * 3 + 1, d, 3)
        assert out.shape == (7, data.action_dim) and np.abs(out).max() <= 1
    # domain 1 is g(pi_x(f(s))), domain 0 is pi_x(s), both after normalisation
    s1 = torch.from_numpy(norms[1].normalize(tgt.states[:5]))
    with torch.no_grad():
        expected = model.g(model.policy(model.f(s1), 3)).numpy()
    assert np.array_equal(loaded.act(tgt.states[:5], 1, 3), expected)
    with pytest.raises(XRobotError, match="domain"):
        loaded.act(raw, 2, 0)
    with pytest.raises(XRobotError, match="expects states"):
        loaded.act(np.zeros(3), 0, 0)

    # one loader for both kinds of checkpoint
    assert checkpoint_kind(path) == "xrobot.baselines.gama"
    assert isinstance(load_policy(path), LoadedGama)
    acfg = AlignConfig(hidden=8, latent_dim=4, enc_layers=1, policy_layers=1, dec_layers=1,
                       disc_hidden=8, device="cpu")
    ours = save_checkpoint(tmp_path / "ours.pt", LatentPolicyModel([4, 5], [2, 3], 4, acfg), acfg,
                           norms, meta)
    assert checkpoint_kind(ours) == ALIGN_KIND
    policy = load_policy(ours)
    assert isinstance(policy, LoadedPolicy) and policy.meta == meta
    assert policy.act(tgt.states[:2], 1, 3).shape == (2, 3)


def test_checkpoint_errors(tmp_path):
    model = GamaModel([4, 5], [2, 3], 4, tiny_cfg())
    norms = [Normalizer(np.zeros(4), np.ones(4)), Normalizer(np.zeros(5), np.ones(5))]
    path = save_gama(tmp_path / "g.pt", model, tiny_cfg(), norms)
    payload = torch.load(path, weights_only=True)
    payload["format_version"] = GAMA_FORMAT_VERSION + 1
    torch.save(payload, path)
    with pytest.raises(XRobotError, match=f"version {GAMA_FORMAT_VERSION + 1}"):
        load_policy(path)
    payload["kind"] = "something.else"
    torch.save(payload, path)
    with pytest.raises(XRobotError, match="valid kinds"):
        load_policy(path)
    (tmp_path / "junk.pt").write_text("not a checkpoint")
    with pytest.raises(XRobotError, match="not a readable"):
        load_policy(tmp_path / "junk.pt")
    with pytest.raises(XRobotError, match="does not exist"):
        load_gama(tmp_path / "missing.pt")
    with pytest.raises(XRobotError, match="JSON"):
        save_gama(tmp_path / "x.pt", model, tiny_cfg(), norms, {"bad": object()})
    with pytest.raises(XRobotError, match="normaliser of domain 1"):
        save_gama(tmp_path / "x.pt", model, tiny_cfg(), [norms[0], norms[0]])


def test_baselines_import_neither_robosuite_nor_maze():
    code = ("import sys, xrobot.methods.gama; "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('robosuite', 'maze', 'mujoco')]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)
