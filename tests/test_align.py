"""xrobot.methods.latent on synthetic data: the method's properties, not only that the code runs.

The synthetic problem (``Problem``) has a 2-D latent position x and nine goal-reaching tasks on a
3 x 3 grid of goals (as the Lift block grid): the expert action is ``clip(3 (g_k - x), -1, 1)``.
Domain 0 observes ``A0 x + b0`` (4-D), domain 1 ``A1 x + b1`` (5-D), fixed random affine maps;
domain 1's actions are domain 0's rotated by 90 degrees (axes swapped, one inverted, as Maze2D-OA).
The target task is a *corner* goal: reaching it is an extrapolation from the eight proxy tasks, the
case where BC alone (lam=0) does not transfer on this problem (a centre goal transfers without
alignment too, as the paper's Table 3 reports for Maze2D).
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest
import torch

from xrobot.methods.latent import (FORMAT_VERSION, AlignConfig, LatentPolicyModel, adapt, align, load_checkpoint,
                                   matmul_gflops, measure_throughput, save_checkpoint, training_flops_per_sample)
from xrobot.core.data import DomainData, Normalizer, fit_normalizers
from xrobot.core.checkpoint import LoadedPolicy
from xrobot.core.runtime import resolve_device, seed_everything
from xrobot.methods.latent.losses import adversarial_loss, discriminator_loss
from xrobot.errors import XRobotError
from conftest import assert_exact_round_trip, weights



# tiny networks train fastest on one thread (fixture in conftest.py)
pytestmark = pytest.mark.usefixtures("one_torch_thread")

GOALS = np.array([[x, y] for y in (-0.6, 0.0, 0.6) for x in (-0.6, 0.0, 0.6)], np.float32)
HORIZON = 10  # short episodes: many en-route states, so every region near a goal is visited
TARGET = 0  # a corner of the goal grid
PROXY = [k for k in range(9) if k != TARGET]


class Problem:
    """Two domains observing the same latent goal-reaching process through different linear maps."""

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(1000 + seed)
        self.maps = [(self.rng.normal(size=(4, 2)), self.rng.normal(size=4)),
                     (self.rng.normal(size=(5, 2)), self.rng.normal(size=5))]

    def state(self, x: np.ndarray, d: int) -> np.ndarray:
        a, b = self.maps[d]
        return (x @ a.T + b).astype(np.float32)

    @staticmethod
    def action(a: np.ndarray, d: int) -> np.ndarray:
        return a if d == 0 else np.stack([-a[:, 1], a[:, 0]], axis=1)

    def rollouts(self, task: int, n_traj: int, horizon: int = HORIZON) -> tuple[np.ndarray, np.ndarray]:
        xs, acts = [], []
        for _ in range(n_traj):
            x = self.rng.uniform(-1, 1, 2).astype(np.float32)
            for _ in range(horizon):
                a = np.clip(3.0 * (GOALS[task] - x), -1, 1)
                xs.append(x.copy())
                acts.append(a)
                x = x + 0.15 * a + self.rng.normal(0, 0.02, 2).astype(np.float32)
        return np.array(xs, np.float32), np.array(acts, np.float32)

    def data(self, d: int, tasks: list[int], n_traj: int = 60, anchored: bool = False,
             same_actions: bool = False) -> DomainData:
        """``anchored``: with the latent position x itself as anchor features (what both domains
        measure alike, as the robots' gripper position). ``same_actions``: domain 0's actions in
        every domain (one kind of command, as both robots' OSC deltas)."""
        parts = [(self.rollouts(k, n_traj), k) for k in tasks]
        x = np.concatenate([p[0][0] for p in parts])
        a = np.concatenate([p[0][1] for p in parts])
        k = np.concatenate([np.full(len(p[0][0]), p[1]) for p in parts])
        return DomainData(self.state(x, d), self.action(a, 0 if same_actions else d), k, d,
                          anchors=x if anchored else None)


def small_cfg(**kw) -> AlignConfig:
    base = dict(hidden=64, latent_dim=16, enc_layers=2, policy_layers=2, dec_layers=2,
                disc_hidden=64, lr=3e-4, batch_size=128, align_epochs=20, adapt_epochs=40,
                device="cpu")
    return AlignConfig(**{**base, **kw})


def zero_shot_error(model: LatentPolicyModel, norm: Normalizer, data: DomainData, task: int) -> float:
    with torch.no_grad():
        pred = model(torch.from_numpy(norm.normalize(data.states)), data.domain, task).numpy()
    return float(((pred - data.actions) ** 2).mean())


def correspondence_error(model: LatentPolicyModel, norms: list[Normalizer], prob: Problem) -> float:
    """Mean ||phi_0(s_0(x)) - phi_1(s_1(x))||^2 over the same latent x, relative to Var(z_0).

    0 = corresponding states of both domains are encoded to the same z; ~1 or more = no alignment.
    """
    x = np.random.default_rng(5).uniform(-1, 1, (2000, 2)).astype(np.float32)
    with torch.no_grad():
        z = [model.encode(torch.from_numpy(norms[d].normalize(prob.state(x, d))), d).numpy()
             for d in (0, 1)]
    return float(((z[0] - z[1]) ** 2).sum(1).mean() / ((z[0] - z[0].mean(0)) ** 2).sum(1).mean())


def run_transfer(seed: int = 0) -> dict:
    """Align with lam=0.5 and lam=0 on the proxy tasks, adapt both on the source's target task."""
    prob = Problem(seed=seed)
    raw = [prob.data(0, PROXY), prob.data(1, PROXY)]
    norms = fit_normalizers(raw)
    data = [n.apply(d) for n, d in zip(norms, raw)]
    source_target = norms[0].apply(prob.data(0, [TARGET]))
    target_eval = prob.data(1, [TARGET], n_traj=40)  # raw: zero_shot_error normalises
    runs = {}
    for lam in (0.5, 0.0):
        cfg = small_cfg(lam=lam, seed=0)
        seed_everything(cfg.seed)
        model = LatentPolicyModel([4, 5], [2, 2], 9, cfg)
        hist = align(model, data, cfg)
        corr = correspondence_error(model, norms, prob)
        adapt(model, source_target, cfg)
        runs[lam] = dict(hist=hist, corr=corr, err=zero_shot_error(model, norms[1], target_eval,
                                                                   TARGET))
    # Baseline without alignment at all: random encoder/decoder, only the policy adapted.
    cfg = small_cfg(seed=0)
    seed_everything(cfg.seed)
    untrained = LatentPolicyModel([4, 5], [2, 2], 9, cfg)
    adapt(untrained, source_target, cfg)
    runs["untrained"] = dict(err=zero_shot_error(untrained, norms[1], target_eval, TARGET))
    runs["zero_action"] = dict(err=float((target_eval.actions ** 2).mean()))
    return runs


@pytest.fixture(scope="module")
def transfer_runs():
    return run_transfer(seed=0)


# -- the method's claims -----------------------------------------------------------------------------

def test_adversarial_term_aligns_latents(transfer_runs):
    aligned, plain = transfer_runs[0.5], transfer_runs[0.0]
    # Without the adversarial term the domains' latents are trivially separable ...
    assert plain["hist"]["disc_accuracy"][-1] > 0.95
    # ... with it the discriminator is pushed toward chance (0.5 for two domains). Measured on
    # problem seeds 0-5: 0.55-0.71 (seed 0: 0.61) vs 1.00 at lam=0.
    assert aligned["hist"]["disc_accuracy"][-1] < 0.75
    # Corresponding states land nearer each other in z. Relative correspondence error measured on
    # seeds 0-5: 0.05-0.68 aligned vs 0.25-1.97 at lam=0, ratio 0.11-0.57 (seed 0: 0.06 vs 0.25).
    assert aligned["corr"] < 0.7 * plain["corr"]
    # ... while BC on the proxy tasks still fits (0.0014-0.0067).
    assert aligned["hist"]["bc_loss"][-1] < 0.01


def test_zero_shot_transfer_on_held_out_task(transfer_runs):
    err = transfer_runs[0.5]["err"]
    # Target-domain action MSE on a task the target domain never showed, after source-only
    # adaptation. Measured on seeds 0-5: aligned 0.027-0.113 (seed 0: 0.027); random
    # encoder/decoder with an adapted policy 0.38-0.45 (ratio <= 0.25); zero action 0.34-0.39
    # (ratio <= 0.30). Against lam=0 (0.04-0.41) alignment wins on 5 of 6 seeds (ratio 0.07-0.34)
    # but not on all (seed 5: 0.051 vs 0.042), so that comparison is reported, not asserted.
    assert err < 0.5 * transfer_runs["untrained"]["err"]
    assert err < 0.4 * transfer_runs["zero_action"]["err"]


# -- training mechanics ----------------------------------------------------------------------------

def tiny_problem(state_dims=(4, 5), action_dims=(2, 3), n=(200, 120), tasks=3, seed=0, anchors=0):
    rng = np.random.default_rng(seed)
    return [DomainData(rng.normal(size=(m, s)), rng.uniform(-1, 1, size=(m, a)),
                       rng.integers(0, tasks, size=m), d,
                       anchors=rng.normal(size=(m, anchors)) if anchors else None)
            for d, (s, a, m) in enumerate(zip(state_dims, action_dims, n))]


def tiny_cfg(**kw) -> AlignConfig:
    base = dict(hidden=16, latent_dim=8, enc_layers=2, policy_layers=2, dec_layers=2,
                disc_hidden=16, batch_size=32, align_epochs=2, adapt_epochs=2, lr=1e-3,
                device="cpu")
    return AlignConfig(**{**base, **kw})


def trained_tiny(cfg: AlignConfig, domains=None) -> tuple[LatentPolicyModel, dict]:
    domains = domains or tiny_problem()
    seed_everything(cfg.seed)
    model = LatentPolicyModel([d.state_dim for d in domains], [d.action_dim for d in domains], 4,
                              cfg)
    return model, align(model, domains, cfg)


def test_adapt_trains_only_the_policy():
    cfg = tiny_cfg(method="ours-s")
    model, _ = trained_tiny(cfg)
    before = weights(model)
    source = tiny_problem()[0]
    hist = adapt(model, source, cfg, task=2)
    after = weights(model)
    for name in before:
        same = torch.equal(before[name], after[name])
        assert same == (not name.startswith("policy_net.")), name
    assert len(hist["bc_loss"]) == cfg.adapt_epochs
    # Freezing is scoped to adapt: every parameter is trainable again afterwards.
    assert all(p.requires_grad for p in model.parameters())


def test_adversarial_only_ablation_leaves_policy_and_decoder_untouched():
    cfg = tiny_cfg(use_bc=False, lam=0.5)
    seed_everything(cfg.seed)
    domains = tiny_problem()
    model = LatentPolicyModel([4, 5], [2, 3], 4, cfg)
    before = weights(model)
    align(model, domains, cfg)
    after = weights(model)
    for name in before:
        changed = not torch.equal(before[name], after[name])
        assert changed == name.startswith(("encoder.", "discriminator.")), name


def test_lam_zero_gives_encoder_no_adversarial_gradient():
    # With lam=0 alignment is plain multi-domain BC: the discriminator learns but the encoder's
    # trajectory must not depend on it. Compare against a run whose discriminator is bigger.
    a, _ = trained_tiny(tiny_cfg(lam=0.0))
    b, _ = trained_tiny(tiny_cfg(lam=0.0, disc_hidden=32, disc_layers=3))
    wa, wb = weights(a), weights(b)
    for name in wa:
        if not name.startswith("discriminator."):
            assert torch.equal(wa[name], wb[name]), name


def test_same_seed_is_bit_identical_and_seed_matters():
    strip = lambda h: {k: v for k, v in h.items() if k not in ("wall_s", "samples_per_s")}
    m1, h1 = trained_tiny(tiny_cfg(seed=3))
    m2, h2 = trained_tiny(tiny_cfg(seed=3))
    m3, _ = trained_tiny(tiny_cfg(seed=4))
    w1, w2, w3 = weights(m1), weights(m2), weights(m3)
    assert all(torch.equal(w1[k], w2[k]) for k in w1)
    assert strip(h1) == strip(h2)
    assert not all(torch.equal(w1[k], w3[k]) for k in w1)


def test_balanced_batches_and_epoch_length():
    domains = tiny_problem(n=(200, 50))
    _, hist = trained_tiny(tiny_cfg(batch_size=40), domains)
    # per-domain batch 20; epoch = one pass over the largest domain (200 / 20 = 10 steps)
    assert hist["steps"] == [10, 10]
    assert hist["samples"] == [400, 400]
    assert all(r > 0 for r in hist["samples_per_s"])
    _, capped = trained_tiny(tiny_cfg(batch_size=40, max_steps_per_epoch=3), domains)
    assert capped["steps"] == [3, 3]
    assert set(capped) >= {"bc_loss", "adv_loss", "disc_loss", "disc_accuracy", "wall_s"}
    # bc_loss is the mean of the domains' own BC losses, each logged
    np.testing.assert_allclose(capped["bc_loss"], (np.array(capped["bc_loss_domain0"]) +
                                                   np.array(capped["bc_loss_domain1"])) / 2, rtol=1e-5)
    assert "bc_loss_domain2" not in capped
    # a floor turns an epoch over small data into several passes; the cap still wins
    _, floored = trained_tiny(tiny_cfg(batch_size=40, min_steps_per_epoch=25), domains)
    assert floored["steps"] == [25, 25] and floored["samples"] == [1000, 1000]
    _, both = trained_tiny(tiny_cfg(batch_size=40, min_steps_per_epoch=4, max_steps_per_epoch=4), domains)
    assert both["steps"] == [4, 4]
    model, _ = trained_tiny(tiny_cfg(batch_size=40), domains)
    assert adapt(model, domains[0], tiny_cfg(batch_size=40, min_steps_per_epoch=30))["steps"] == [30, 30]
    assert adapt(model, domains[0], tiny_cfg(batch_size=40))["steps"] == [5, 5]  # 200 / 40


def test_steps_per_epoch_bounds():
    from xrobot.core.sampling import check_epoch_bounds, steps_per_epoch

    assert steps_per_epoch(100, 32) == 4  # the last, partial batch is completed from the next pass
    assert steps_per_epoch(100, 32, cap=3) == 3 and steps_per_epoch(100, 32, floor=10) == 10
    assert steps_per_epoch(100, 32, floor=2) == 4 and steps_per_epoch(100, 32, cap=6, floor=5) == 5
    with pytest.raises(XRobotError, match=r"min_steps_per_epoch \(9\) must not exceed max_steps_per_epoch \(5\)"):
        check_epoch_bounds(9, 5)
    with pytest.raises(XRobotError, match="min_steps_per_epoch must be None or a positive integer, got 0"):
        AlignConfig(min_steps_per_epoch=0).validate()


def test_progress_callback_gets_every_epoch():
    rows = []
    cfg = tiny_cfg()
    model, _ = trained_tiny(cfg)
    adapt(model, tiny_problem()[0], cfg, progress=rows.append)
    assert [(r["phase"], r["epoch"], r["epochs"]) for r in rows] == [("adapt", 1, 2),
                                                                     ("adapt", 2, 2)]


# -- model structure -----------------------------------------------------------------------------------

def test_different_dims_per_domain():
    cfg = tiny_cfg()
    model = LatentPolicyModel([32, 37], [8, 7], 9, cfg)
    for d, (s, a) in enumerate([(32, 8), (37, 7)]):
        x = torch.randn(5, s)
        z = model.encode(x, d)
        assert z.shape == (5, cfg.latent_dim)
        out = model(x, d, 2)
        assert out.shape == (5, a) and out.abs().max() <= 1
    with pytest.raises(XRobotError, match="37 features"):
        model.encode(torch.randn(5, 32), 1)
    with pytest.raises(XRobotError, match="domain"):
        model.encode(torch.randn(5, 32), 2)
    # training runs with these sizes
    domains = tiny_problem(state_dims=(32, 37), action_dims=(8, 7), tasks=9)
    seed_everything(0)
    model = LatentPolicyModel([32, 37], [8, 7], 9, cfg)
    assert len(align(model, domains, cfg)["bc_loss"]) == 2


def test_grouped_domain_batch_matches_per_domain_calls():
    cfg = tiny_cfg()
    model = LatentPolicyModel([6, 6], [3, 3], 2, cfg)
    s = torch.randn(10, 6)
    d = torch.tensor([0, 1, 1, 0, 1, 0, 0, 1, 1, 0])
    z = model.encode(s, d)
    for dom in (0, 1):
        assert torch.allclose(z[d == dom], model.encode(s[d == dom], dom), atol=1e-6)
    k = torch.randint(0, 2, (10,))
    a = model(s, d, k)
    for dom in (0, 1):
        m = d == dom
        assert torch.allclose(a[m], model(s[m], dom, k[m]), atol=1e-6)


@pytest.mark.parametrize("method", ["ours", "ours-s"])
def test_all_domains_through_the_shared_trunks_at_once_is_each_domain_alone(method):
    """encode_domains / decode_domains (training's step: each domain's input layer on its batch,
    the shared trunk once over all the rows) are encode / decode per domain: equal values and
    equal gradients, to rounding, with different state and action sizes and batch sizes."""
    cfg = tiny_cfg(method=method)
    model = LatentPolicyModel([32, 37], [8, 7], 9, cfg)
    states = [torch.randn(5, 32), torch.randn(3, 37)]
    z = model.encode_domains(states)
    alone = torch.cat([model.encode(s, d) for d, s in enumerate(states)])
    assert z.shape == (8, cfg.latent_dim) and torch.allclose(z, alone, atol=1e-6)
    latent_actions = list(model.policy(z, 2).split([5, 3]))
    actions = model.decode_domains(latent_actions, states)
    assert [a.shape for a in actions] == [(5, 8), (3, 7)]
    for d, (a, az, s) in enumerate(zip(actions, latent_actions, states)):
        assert torch.allclose(a, model.decode(az, d, s), atol=1e-6)

    def grads(loss):
        model.zero_grad(set_to_none=True)
        loss.backward()
        return {n: p.grad.clone() for n, p in model.named_parameters() if p.grad is not None}

    together = grads(sum(a.square().sum() for a in model.decode_domains(
        list(model.policy(model.encode_domains(states), 2).split([5, 3])), states)))
    separate = grads(sum(model(s, d, 2).square().sum() for d, s in enumerate(states)))
    assert together.keys() == separate.keys()
    for name in together:
        assert torch.allclose(together[name], separate[name], rtol=1e-5, atol=1e-6), name
    with pytest.raises(XRobotError, match="37 features"):
        model.encode_domains([torch.randn(5, 32), torch.randn(3, 32)])
    with pytest.raises(XRobotError, match="one batch of states per domain"):
        model.encode_domains([torch.randn(5, 32)])


def test_an_untrained_term_is_measured_without_changing_training(monkeypatch):
    """The terms a step does not train on (here both: lam = 0) are measured on every
    UNTRAINED_TERM_EVERY-th step: how often changes what is measured, never what is trained."""
    import xrobot.methods.latent.training_latent as train

    runs = {}
    for every in (1, 3, 1000):
        monkeypatch.setattr(train, "UNTRAINED_TERM_EVERY", every)
        model, history = trained_tiny(tiny_cfg(lam=0.0))
        runs[every] = (weights(model), history)
        assert all(v > 0 and math.isfinite(v) for v in history["mmd_loss"] + history["adv_loss"])
    (w1, h1), (w3, h3), (w1000, _) = runs.values()
    assert all(torch.equal(w1[k], w3[k]) and torch.equal(w1[k], w1000[k]) for k in w1)
    assert h1["bc_loss"] == h3["bc_loss"] and h1["disc_accuracy"] == h3["disc_accuracy"]
    assert h1["mmd_loss"] != h3["mmd_loss"]  # a third of the steps' batches: another estimate


def test_ours_and_ours_s_decoder_inputs():
    ours = LatentPolicyModel([32, 37], [4, 4], 9, tiny_cfg(method="ours"))
    ours_s = LatentPolicyModel([32, 37], [4, 4], 9, tiny_cfg(method="ours-s"))
    assert [m.in_features for m in ours.decoder.inputs] == [8, 8]
    assert [m.in_features for m in ours_s.decoder.inputs] == [8 + 32, 8 + 37]
    az = torch.randn(3, 8)
    assert ours.decode(az, 0).shape == (3, 4)  # no state needed
    with pytest.raises(XRobotError, match="ours-s"):
        ours_s.decode(az, 0)
    assert ours_s.decode(az, 1, torch.randn(3, 37)).shape == (3, 4)


def test_discriminator_task_conditioning():
    cond = LatentPolicyModel([4], [2], 5, tiny_cfg(task_conditioned_disc=True))
    plain = LatentPolicyModel([4], [2], 5, tiny_cfg(task_conditioned_disc=False))
    assert cond.discriminator.net[0].in_features == 8 + 5
    assert plain.discriminator.net[0].in_features == 8
    z = torch.randn(4, 8)
    assert not torch.equal(cond.discriminate(z, 0), cond.discriminate(z, 3))
    assert torch.equal(plain.discriminate(z, 0), plain.discriminate(z, 3))
    with pytest.raises(XRobotError, match="task"):
        cond.discriminate(z)


def test_tanh_components_and_activation():
    m = LatentPolicyModel([4], [2], 3, tiny_cfg(tanh_components=True, activation="mish"))
    assert isinstance(m.encoder.trunk[-1], torch.nn.Tanh)
    assert isinstance(m.policy_net.net[-1], torch.nn.Tanh)
    assert any(isinstance(x, torch.nn.Mish) for x in m.modules())
    m = LatentPolicyModel([4], [2], 3, tiny_cfg())
    assert not isinstance(m.encoder.trunk[-1], torch.nn.Tanh)
    # hidden-layer counts: enc_layers Linear+act blocks before the output layer
    m = LatentPolicyModel([4], [2], 3, AlignConfig.preset("maze-mr"))
    linears = lambda mod: sum(isinstance(x, torch.nn.Linear) for x in mod.modules())
    assert linears(m.encoder) == 4 + 1 and linears(m.policy_net) == 6 + 1
    assert linears(m.decoder) == 4 + 1


def test_adversarial_loss_forms():
    d = torch.tensor([0, 1, 1])
    uniform = torch.zeros(3, 2)
    assert adversarial_loss(uniform, d, "confusion").abs() < 1e-6  # optimum = max entropy
    confident = torch.tensor([[5.0, -5.0], [5.0, -5.0], [-5.0, 5.0]])
    assert adversarial_loss(confident, d, "confusion") > 1.0
    expected = torch.log_softmax(confident, -1)[torch.arange(3), d].mean()
    assert torch.allclose(adversarial_loss(confident, d, "minimax"), expected)
    # the discriminator's loss is ordinary cross-entropy
    assert torch.allclose(discriminator_loss(uniform, d), torch.tensor(np.log(2.0), dtype=torch.float32))
    # App. A's literal form: the probability of the true domain, no log
    assert torch.allclose(adversarial_loss(confident, d, "probability"),
                          torch.softmax(confident, -1)[torch.arange(3), d].mean())
    with pytest.raises(XRobotError, match="adv_form 'wasserstein'; valid choices: confusion, minimax, probability"):
        adversarial_loss(uniform, d, "wasserstein")


@pytest.mark.parametrize("form,gradient", [
    # d L / d margin for two domains, L on the true domain's logit margin m = l_d - l_other
    ("minimax", lambda m: torch.sigmoid(-m)),
    ("probability", lambda m: torch.sigmoid(m) * torch.sigmoid(-m)),
    ("confusion", lambda m: torch.tanh(m / 2) / 2),
])
def test_adversarial_forms_pull_on_the_margin_as_analysed(form, gradient):
    """The encoder's gradient per unit of the discriminator's margin: sigma(-m) for minimax
    (vanishes as q wins), sigma(m) sigma(-m) <= 1/4 for the probability (vanishes both ways),
    tanh(m/2)/2 for confusion (does not vanish as q wins)."""
    m = torch.linspace(-6, 6, 13, requires_grad=True)
    logits = torch.stack([m / 2, -m / 2], 1)  # true domain 0, margin m
    adversarial_loss(logits, torch.zeros(13, dtype=torch.long), form).backward()
    assert torch.allclose(m.grad * 13, gradient(m.detach()), atol=1e-6)


def test_bc_loss_sums_or_averages_over_action_dimensions():
    from xrobot.methods.latent.losses import bc_loss

    pred, target = torch.randn(8, 4), torch.randn(8, 4)
    mean = bc_loss(pred, target)
    assert torch.allclose(mean, ((pred - target) ** 2).mean())
    assert torch.allclose(bc_loss(pred, target, "sum"), 4 * mean)
    with pytest.raises(XRobotError, match="bc_reduction 'max'; valid choices: mean, sum"):
        bc_loss(pred, target, "max")


def test_encoder_gradients_are_measured_without_changing_training():
    """The per-epoch probe of what pulls on the encoder: BC's and lam * L_adv's gradient norms
    (0 for lam = 0) and the latent norm; training with it is bit-identical to the same run's
    weights whatever lam the probe reports, and the probe reads only."""
    from xrobot.methods.latent.training_latent import encoder_gradients

    model, hist = trained_tiny(tiny_cfg(lam=0.0))
    assert len(hist["encoder_grad_bc"]) == 2 and all(g > 0 for g in hist["encoder_grad_bc"])
    assert hist["encoder_grad_align"] == [0.0, 0.0] and all(n > 0 for n in hist["latent_norm"])
    _, adv = trained_tiny(tiny_cfg(lam=0.5))
    assert all(g > 0 for g in adv["encoder_grad_align"])
    domains = tiny_problem()
    before, rng = weights(model), torch.get_rng_state()
    grads = [None if p.grad is None else p.grad.clone() for p in model.parameters()]
    states = [torch.from_numpy(d.states[:8]) for d in domains]
    actions = [torch.from_numpy(d.actions[:8]) for d in domains]
    tasks = torch.cat([torch.from_numpy(d.tasks[:8]) for d in domains])
    ids = torch.cat([torch.full((8,), d.domain) for d in domains])
    probe = encoder_gradients(model, states, tasks, actions, ids, tiny_cfg(lam=0.5))
    assert set(probe) == {"encoder_grad_bc", "encoder_grad_align", "latent_norm"}
    assert all(torch.equal(before[k], v) for k, v in weights(model).items())
    assert all((g is None and p.grad is None) or torch.equal(g, p.grad) for g, p in zip(grads, model.parameters()))
    assert torch.equal(rng, torch.get_rng_state())


# -- config, data, device ------------------------------------------------------------------------------

@pytest.mark.parametrize("field,value,needle", [
    ("method", "gama", "ours-s"), ("activation", "gelu", "mish"), ("device", "tpu", "cuda"),
    ("align_loss", "wasserstein", "mmd"), ("adv_form", "wgan", "probability"), ("bc_reduction", "max", "sum"),
    ("hidden", 0, "hidden"), ("lam", -1.0, "lam"), ("lr", 0.0, "lr"),
    ("max_steps_per_epoch", 0, "max_steps_per_epoch"), ("align_epochs", -1, "align_epochs"),
    ("anchor_weight", -1.0, "anchor_weight"), ("action_anchor_weight", -0.5, "action_anchor_weight"),
    ("latent_action_dim", 0, "latent_action_dim"), ("lr_schedule", "step", "cosine"),
])
def test_config_validation_names_the_field(field, value, needle):
    with pytest.raises(XRobotError) as err:
        AlignConfig(**{field: value}).validate()
    msg = str(err.value)
    assert needle in msg and (repr(value) in msg or str(value) in msg)
    if isinstance(value, str):
        assert field in msg


def test_config_presets_and_round_trip():
    paper = AlignConfig.preset("paper")
    assert paper == AlignConfig()
    assert (paper.hidden, paper.lr, paper.batch_size, paper.lam) == (256, 1e-4, 256, 0.5)
    md = AlignConfig.preset("maze-d")
    assert (md.activation, md.hidden, md.latent_dim, md.lr, md.batch_size, md.align_epochs,
            md.tanh_components) == ("mish", 512, 512, 2e-4, 512, 40, True)
    assert (md.enc_layers, md.policy_layers, md.dec_layers) == (3, 5, 3)
    mr = AlignConfig.preset("maze-mr", seed=7)
    assert (mr.enc_layers, mr.policy_layers, mr.dec_layers, mr.seed) == (4, 6, 4, 7)
    assert AlignConfig.from_dict(json.loads(json.dumps(mr.to_dict()))) == mr
    with pytest.raises(XRobotError, match="maze-mr"):
        AlignConfig.preset("maze-x")
    with pytest.raises(XRobotError, match="hiden"):
        AlignConfig.from_dict({"hiden": 3})
    with pytest.raises(XRobotError, match="use_bc"):
        AlignConfig(use_bc=False, lam=0.0).validate()
    # training fields may change between phases, architecture fields may not
    model = LatentPolicyModel([4], [2], 2, tiny_cfg())
    tiny_cfg(lr=5.0, lam=0.1).check_architecture(model.cfg)
    with pytest.raises(XRobotError, match="hidden=32 \\(model: 16\\)"):
        align(model, tiny_problem(state_dims=(4,), action_dims=(2,), n=(10,), tasks=2),
              tiny_cfg(hidden=32))


def test_normalizer():
    rng = np.random.default_rng(0)
    states = rng.normal(3.0, 2.0, size=(500, 3)).astype(np.float32)
    states[:, 2] = 1.5  # a constant feature: std floored, not divided by zero
    norm = Normalizer.fit(states)
    out = norm.normalize(states)
    assert np.allclose(out[:, :2].mean(0), 0, atol=1e-5) and np.allclose(out[:, :2].std(0), 1, atol=1e-4)
    assert np.all(out[:, 2] == 0) and norm.std[2] == np.float32(1e-2)
    assert np.allclose(norm.denormalize(out), states, atol=1e-5)
    again = Normalizer.from_state_dict(json.loads(json.dumps(norm.state_dict())))
    assert np.array_equal(again.mean, norm.mean) and np.array_equal(again.std, norm.std)
    assert norm.normalize(states[0]).shape == (3,)
    with pytest.raises(XRobotError, match="features"):
        norm.normalize(np.zeros(4))


def test_data_validation_errors():
    with pytest.raises(XRobotError, match="same length"):
        DomainData(np.zeros((3, 2)), np.zeros((2, 1)), np.zeros(3), 0)
    d = DomainData(np.zeros((3, 2)), np.zeros((3, 1)), [0, 0, 1], 0)
    with pytest.raises(XRobotError, match="tasks present: 0, 1"):
        d.select_tasks(5)
    model = LatentPolicyModel([2], [1], 2, tiny_cfg())
    bad = DomainData(np.zeros((3, 2)), np.full((3, 1), 2.0), [0, 0, 1], 0)
    with pytest.raises(XRobotError, match=r"\[-1, 1\]"):
        align(model, [bad], tiny_cfg())
    with pytest.raises(XRobotError, match="model domain 0..0"):
        align(model, [DomainData(np.zeros((3, 2)), np.zeros((3, 1)), [0, 0, 1], 1)], tiny_cfg())
    with pytest.raises(XRobotError, match="task id 3"):
        adapt(model, DomainData(np.zeros((3, 2)), np.zeros((3, 1)), [3, 3, 3], 0), tiny_cfg())


def test_resolve_device():
    if torch.cuda.is_available():
        pytest.skip("this test describes a machine without a GPU")
    assert resolve_device("auto") == torch.device("cpu")
    assert resolve_device("cpu") == torch.device("cpu")
    with pytest.raises(XRobotError, match="no CUDA"):
        resolve_device("cuda")
    with pytest.raises(XRobotError, match="auto"):
        resolve_device("gpu")


def test_throughput_helpers():
    assert matmul_gflops("cpu", n=128, repeats=3) > 0
    model = LatentPolicyModel([32, 37], [4, 4], 9, AlignConfig())
    # MACs per sample of the paper network: the encoder's input layer (32 or 37 -> 256, a domain's
    # own, half the batch each) and trunk, the policy (latent + 9 task one-hot -> 256, 5 hidden),
    # the decoder (256 -> 256, trunk, head 256 -> 4), the discriminator (265 -> 256 -> 256 -> 2)
    enc_in, trunk = 34.5 * 256, 3 * 256 * 256
    policy = 265 * 256 + 5 * 256 * 256
    dec = 256 * 256 + 2 * 256 * 256 + 256 * 4
    disc_first, disc = 265 * 256, 265 * 256 + 256 * 256 + 256 * 2
    # the convention: 6 x MACs per back-propagated pass; the discriminator twice (own update, adversarial)
    assert training_flops_per_sample(model) == pytest.approx(6 * (enc_in + trunk + policy + dec + 2 * disc))
    assert training_flops_per_sample(model) == pytest.approx(6.398e6, rel=1e-3)
    # exact: no input gradient for the encoder's states or the detached latents, no weight
    # gradient for the frozen discriminator of the adversarial term
    assert training_flops_per_sample(model, exact=True) == pytest.approx(
        training_flops_per_sample(model) - 2 * (enc_in + disc_first + disc))
    # the R1 penalty is a second pass through the discriminator, built and back-propagated
    r1 = dataclasses.replace(model.cfg, disc_grad_penalty=1.0)
    assert training_flops_per_sample(model, r1) == pytest.approx(training_flops_per_sample(model) + 6 * disc)
    # a term only measured (lam = 0, or the MMD loss) is a forward of the discriminator, not a pass
    # back, on one step in UNTRAINED_TERM_EVERY
    from xrobot.methods.latent.training_latent import UNTRAINED_TERM_EVERY

    for cfg in (dataclasses.replace(model.cfg, lam=0.0), dataclasses.replace(model.cfg, align_loss="mmd")):
        assert training_flops_per_sample(model, cfg) == pytest.approx(
            training_flops_per_sample(model) - 6 * disc + 2 * disc / UNTRAINED_TERM_EVERY)
    # adaptation: the policy, and back through the frozen source decoder (domain 0's input layer)
    assert training_flops_per_sample(model, phase="adapt") == pytest.approx(6 * (policy + dec))
    assert training_flops_per_sample(model, phase="adapt", exact=True) == pytest.approx(
        6 * policy - 2 * 265 * 256 + 4 * dec)
    ours_s = LatentPolicyModel([32, 37], [4, 4], 9, AlignConfig(method="ours-s"))
    assert training_flops_per_sample(ours_s) == pytest.approx(6.451e6, rel=1e-3)  # the decoder also reads s

    r = measure_throughput(tiny_cfg(), [4, 5], [2, 2], 3, steps=3, epochs=2)
    for key in ("samples_per_s", "train_gflops", "exact_train_gflops", "adapt_samples_per_s", "adapt_train_gflops",
                "matmul_gflops", "matmul_only_gflops"):
        assert r[key] > 0, key
    assert r["exact_train_gflops"] < r["train_gflops"]


def test_epoch_batches_are_the_step_by_step_draws():
    from xrobot.core.sampling import IndexStream, draw_batches, epoch_batches

    def streams(rng):  # unequal sizes: the small stream wraps, and its new permutation interleaves
        return [IndexStream(23, 8, rng), IndexStream(9, 8, rng)]

    rng_a, rng_b = np.random.default_rng(5), np.random.default_rng(5)
    a, b = streams(rng_a), streams(rng_b)
    drawn = draw_batches(a, 7)
    one_by_one = np.stack([np.stack([s.next() for s in b]) for _ in range(7)])
    assert drawn.shape == (7, 2, 8) and drawn.dtype == np.int64
    assert np.array_equal(drawn, one_by_one)
    assert rng_a.bit_generator.state == rng_b.bit_generator.state
    assert all(np.array_equal(x.state_dict()["perm"], y.state_dict()["perm"]) and
               x.state_dict()["pos"] == y.state_dict()["pos"] for x, y in zip(a, b))
    with pytest.raises(XRobotError, match="one batch size"):
        draw_batches([IndexStream(5, 2, rng_a), IndexStream(5, 3, rng_a)], 1)
    # uploaded a few steps at a time: the same batches, one [D, batch] tensor per step
    c = streams(np.random.default_rng(5))
    chunked = list(epoch_batches(c, 7, torch.device("cpu"), chunk=3))
    assert len(chunked) == 7 and np.array_equal(torch.stack(chunked).numpy(), drawn)


def _loop_adam(params, lr):
    """torch's per-tensor Adam loop, the optimiser before the fused kernel."""
    return torch.optim.Adam(params, lr=lr, foreach=False)


def test_fused_adam_is_the_same_update_within_rounding(monkeypatch):
    """Training's fused Adam kernel and torch's per-tensor loop: the same update in another
    floating-point order, so a short alignment agrees closely, not bit for bit."""
    import xrobot.methods.latent.training_latent as train

    fused_model, fused = trained_tiny(tiny_cfg(disc_grad_penalty=1.0))
    monkeypatch.setattr(train, "_adam", _loop_adam)
    loop_model, loop = trained_tiny(tiny_cfg(disc_grad_penalty=1.0))
    w0, w1 = weights(loop_model), weights(fused_model)
    assert max((w0[k] - w1[k]).abs().max().item() for k in w0) < 1e-4
    for key in ("bc_loss", "adv_loss", "disc_loss"):
        assert loop[key] == pytest.approx(fused[key], rel=1e-3, abs=1e-6)


# -- checkpoints -----------------------------------------------------------------------------------------

def test_checkpoint_round_trip_is_exact(tmp_path):
    domains = tiny_problem(state_dims=(4, 5), action_dims=(2, 3))
    norms = fit_normalizers(domains)
    cfg = tiny_cfg(method="ours-s")
    model, _ = trained_tiny(cfg, [n.apply(d) for n, d in zip(norms, domains)])
    meta = {"robots": ["Sawyer", "UR5e"], "target_task": 2, "env": {"horizon": 500}}
    live = LoadedPolicy(model, cfg, norms, meta)
    path = save_checkpoint(tmp_path / "run" / "model.pt", model, cfg, norms, meta)
    loaded = load_checkpoint(path)
    raw = assert_exact_round_trip(live, loaded, model, cfg, meta, [d.states for d in domains], 2, ([4, 5], [2, 3], 4))
    with pytest.raises(XRobotError, match="task"):
        loaded.act(raw, 0, 9)
    with pytest.raises(XRobotError, match="expects states"):
        loaded.act(np.zeros(3), 0, 0)


def test_latent_action_dim_sizes_the_policy_output_and_the_decoder_input(tmp_path):
    """A latent action narrower than the latent state: the policy writes K components, every
    domain's decoder reads them (with the state under ours-s), and the checkpoint rebuilds it."""
    domains = tiny_problem(state_dims=(4, 5), action_dims=(2, 3))
    cfg = tiny_cfg(method="ours-s", latent_action_dim=3)
    assert (cfg.latent_dim, cfg.latent_action_size, tiny_cfg().latent_action_size) == (8, 3, 8)
    model, _ = trained_tiny(cfg, domains)
    z = model.encode(torch.as_tensor(domains[1].states[:5]), 1)
    az = model.policy(z, 2)
    assert z.shape == (5, 8) and az.shape == (5, 3)
    assert model.decode(az, 1, torch.as_tensor(domains[1].states[:5])).shape == (5, 3)
    path = save_checkpoint(tmp_path / "k3.pt", model, cfg, fit_normalizers(domains))
    loaded = load_checkpoint(path)
    assert loaded.config.latent_action_dim == 3
    assert np.array_equal(loaded.act(domains[0].states[:4], 0, 1),
                          LoadedPolicy(model, cfg, fit_normalizers(domains)).act(domains[0].states[:4], 0, 1))
    # the architecture check names the field when a model and a config disagree on it
    with pytest.raises(XRobotError, match="latent_action_dim"):
        adapt(model, domains[0], tiny_cfg(method="ours-s", latent_action_dim=4))


def test_checkpoint_version_mismatch_and_garbage(tmp_path):
    model = LatentPolicyModel([4], [2], 2, tiny_cfg())
    path = save_checkpoint(tmp_path / "m.pt", model, tiny_cfg(), [Normalizer(np.zeros(4), np.ones(4))])
    payload = torch.load(path, weights_only=True)
    payload["format_version"] = FORMAT_VERSION + 1
    torch.save(payload, path)
    with pytest.raises(XRobotError) as err:
        load_checkpoint(path)
    assert f"version {FORMAT_VERSION + 1}" in str(err.value)
    assert f"version {FORMAT_VERSION}" in str(err.value).split("reads")[1]
    (tmp_path / "junk.pt").write_text("not a checkpoint")
    with pytest.raises(XRobotError, match="not a readable"):
        load_checkpoint(tmp_path / "junk.pt")
    with pytest.raises(XRobotError, match="does not exist"):
        load_checkpoint(tmp_path / "missing.pt")
    with pytest.raises(XRobotError, match="JSON"):
        save_checkpoint(tmp_path / "x.pt", model, tiny_cfg(),
                        [Normalizer(np.zeros(4), np.ones(4))], {"bad": object()})


def test_align_imports_neither_robosuite_nor_maze():
    code = ("import sys, xrobot.methods.latent; "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('robosuite', 'maze', 'mujoco')]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_input_gradient_penalty_matches_the_analytic_gradient():
    """For logits = z W^T + b, d CE_i / d z_i = W^T (softmax_i - onehot_i); the penalty is the mean
    squared norm of that, and its own gradient (it must train the discriminator) is finite-difference exact."""
    from xrobot.methods.latent.losses import input_gradient_penalty

    g = torch.Generator().manual_seed(0)
    z = torch.randn(6, 4, generator=g, dtype=torch.float64, requires_grad=True)
    w = torch.randn(3, 4, generator=g, dtype=torch.float64, requires_grad=True)
    d = torch.tensor([0, 1, 2, 0, 1, 2])
    ce = torch.nn.functional.cross_entropy(z @ w.T, d, reduction="none")
    pen = input_gradient_penalty(ce, z)
    p = torch.softmax(z @ w.T, -1) - torch.nn.functional.one_hot(d, 3)
    torch.testing.assert_close(pen, ((p @ w) ** 2).sum(-1).mean())
    assert pen.requires_grad
    torch.autograd.gradcheck(
        lambda w_: input_gradient_penalty(torch.nn.functional.cross_entropy(
            (zz := z.detach().clone().requires_grad_(True)) @ w_.T, d, reduction="none"), zz), (w,))


def test_disc_grad_penalty_trains_deterministically_and_changes_the_discriminator():
    domains = tiny_problem()
    m0, h0 = trained_tiny(tiny_cfg(), domains)
    m1, h1 = trained_tiny(tiny_cfg(disc_grad_penalty=10.0), domains)
    m2, h2 = trained_tiny(tiny_cfg(disc_grad_penalty=10.0), domains)
    assert h1["disc_loss"] == h2["disc_loss"]
    assert h0["disc_loss"] != h1["disc_loss"]
    with pytest.raises(XRobotError, match="disc_grad_penalty must be a number >= 0, got -1"):
        AlignConfig(disc_grad_penalty=-1).validate()


# -- resuming an interrupted alignment ----------------------------------------------------------------

class _Interrupt(Exception):
    pass


def _stop_after(epoch: int):
    def progress(row):
        if row["epoch"] == epoch:
            raise _Interrupt  # as Ctrl-C would, after the epoch's state is written
    return progress


@pytest.mark.parametrize("kw", [dict(), dict(disc_grad_penalty=1.0, method="ours-s"),
                                dict(align_loss="mmd", min_steps_per_epoch=9),
                                dict(anchor_weight=0.5, action_anchor_weight=0.5), dict(lr_schedule="cosine")])
def test_interrupted_alignment_resumes_bit_identically(tmp_path, kw):
    from xrobot.methods.latent.state import ALIGN_STATE_FILE, saved_align_epochs

    strip = lambda h: {k: v for k, v in h.items() if k not in ("wall_s", "samples_per_s")}
    # the action anchor needs one action size in both domains
    action_dims = [2, 2] if kw.get("action_anchor_weight") else [2, 3]
    # unequal domains: the small one's sampler wraps mid-epoch
    domains = tiny_problem(action_dims=action_dims, n=(200, 50), anchors=3 if kw.get("anchor_weight") else 0)
    cfg = tiny_cfg(align_epochs=4, **kw)
    straight, h_straight = trained_tiny(cfg, domains)
    if kw.get("action_anchor_weight"):
        assert len(h_straight["action_anchor_loss"]) == 4

    state = tmp_path / ALIGN_STATE_FILE
    seed_everything(cfg.seed)
    first = LatentPolicyModel([4, 5], action_dims, 4, cfg)
    with pytest.raises(_Interrupt):
        align(first, domains, cfg, progress=_stop_after(2), state_file=state)
    assert state.exists() and saved_align_epochs(state) == 2
    # a fresh process would build a fresh model: its weights are overwritten by the state's
    seed_everything(cfg.seed + 99)
    resumed = LatentPolicyModel([4, 5], action_dims, 4, cfg)
    seen = []
    h_resumed = align(resumed, domains, cfg, progress=lambda r: seen.append(r["epoch"]), state_file=state)
    assert seen == [3, 4]  # epochs 1-2 are not trained again
    w1, w2 = weights(straight), weights(resumed)
    assert all(torch.equal(w1[k], w2[k]) for k in w1)
    assert strip(h_straight) == strip(h_resumed)
    # a finished alignment's state resumes to the same model without training
    again = LatentPolicyModel([4, 5], action_dims, 4, cfg)
    align(again, domains, cfg, progress=lambda r: seen.append(r["epoch"]), state_file=state)
    assert seen == [3, 4] and all(torch.equal(w1[k], v) for k, v in weights(again).items())


def test_a_state_written_by_the_adam_loop_resumes_on_the_loop(tmp_path, monkeypatch):
    """An alignment interrupted under Adam's per-tensor loop (the optimiser before the fused
    kernel) resumes bit-identically on the loop under the fused default: the saved optimiser
    state keeps its own setting."""
    import xrobot.methods.latent.training_latent as train

    domains, cfg, state = tiny_problem(n=(200, 50)), tiny_cfg(align_epochs=4), tmp_path / "align_state.pt"
    fused_adam = train._adam
    monkeypatch.setattr(train, "_adam", _loop_adam)
    straight, h_straight = trained_tiny(cfg, domains)
    seed_everything(cfg.seed)
    with pytest.raises(_Interrupt):
        align(LatentPolicyModel([4, 5], [2, 3], 4, cfg), domains, cfg, progress=_stop_after(2), state_file=state)
    monkeypatch.setattr(train, "_adam", fused_adam)
    resumed = LatentPolicyModel([4, 5], [2, 3], 4, cfg)
    h_resumed = align(resumed, domains, cfg, state_file=state)
    assert all(torch.equal(a, b) for a, b in zip(weights(straight).values(), weights(resumed).values()))
    assert h_straight["bc_loss"] == h_resumed["bc_loss"]


def test_a_resumed_alignment_counts_the_earlier_epochs_time(tmp_path):
    from xrobot.methods.latent.state import alignment_phase, saved_align_epochs

    history = {"epoch": [1, 2, 3], "wall_s": [2.0, 3.0, 5.0]}
    assert alignment_phase(history, 5.5, 0) == {"seconds": 5.5, "history": history}
    resumed = alignment_phase(history, 5.5, 2)  # epochs 1-2 ran before the interruption
    assert resumed["seconds"] == pytest.approx(10.5) and resumed["resumed_after_epoch"] == 2
    assert saved_align_epochs(tmp_path / "missing.pt") == 0
    (tmp_path / "garbage.pt").write_bytes(b"not a state")
    assert saved_align_epochs(tmp_path / "garbage.pt") == 0  # align's own read says why


def test_resuming_with_other_options_or_data_is_refused(tmp_path):
    state = tmp_path / "align_state.pt"
    domains = tiny_problem()
    cfg = tiny_cfg(align_epochs=3)
    seed_everything(0)
    with pytest.raises(_Interrupt):
        align(LatentPolicyModel([4, 5], [2, 3], 4, cfg), domains, cfg, progress=_stop_after(1),
              state_file=state)
    model = LatentPolicyModel([4, 5], [2, 3], 4, tiny_cfg(align_epochs=3, lr=3e-4))
    with pytest.raises(XRobotError, match=r"other options \(lr: saved 0.001, now 0.0003\)"):
        align(model, domains, tiny_cfg(align_epochs=3, lr=3e-4), state_file=state)
    with pytest.raises(XRobotError, match="on other data"):
        align(LatentPolicyModel([4, 5], [2, 3], 4, cfg), tiny_problem(seed=1), cfg, state_file=state)
    # the device is where the arithmetic runs, not what it computes: not a difference
    align(LatentPolicyModel([4, 5], [2, 3], 4, cfg), domains, tiny_cfg(align_epochs=3, device="auto"),
          state_file=state)
    state.write_bytes(b"not a torch file")
    with pytest.raises(XRobotError, match="not a readable alignment state.*delete it"):
        align(LatentPolicyModel([4, 5], [2, 3], 4, cfg), domains, cfg, state_file=state)


def test_torch_threads_sets_and_restores_the_thread_count():
    from xrobot.core.runtime import torch_threads

    before = torch.get_num_threads()
    with torch_threads(1):
        assert torch.get_num_threads() == 1
    with pytest.raises(RuntimeError):
        with torch_threads(1):
            raise RuntimeError  # restored on the way out of a failure too
    assert torch.get_num_threads() == before
    with torch_threads(None):
        assert torch.get_num_threads() == before


# -- the shared-coordinates anchor (AlignConfig.anchor_weight) ------------------------------------

def _first_components_error(model, problem, domains) -> list[float]:
    """Per domain: mean squared distance of z[:, :2] from the latent position x."""
    out = []
    with torch.no_grad():
        for d in domains:
            z = model.encode(torch.from_numpy(d.states), d.domain)[:, :2].numpy()
            out.append(float(((z - d.anchors) ** 2).mean()))
    return out


def test_anchor_puts_the_shared_coordinates_in_the_first_latent_components():
    problem = Problem()
    domains = [problem.data(d, PROXY, n_traj=20, anchored=True) for d in (0, 1)]
    norms = fit_normalizers(domains)
    raw_anchors = [d.anchors for d in domains]
    domains = [n.apply(d) for n, d in zip(norms, domains)]
    assert all(np.array_equal(d.anchors, a) for d, a in zip(domains, raw_anchors))  # not normalised
    errors, hists = {}, {}
    for w in (0.0, 1.0):
        cfg = small_cfg(anchor_weight=w, align_epochs=6)
        seed_everything(0)
        model = LatentPolicyModel([4, 5], [2, 2], 9, cfg)
        hists[w] = align(model, domains, cfg)
        errors[w] = _first_components_error(model, problem, domains)
    assert "anchor_loss" not in hists[0.0] and len(hists[1.0]["anchor_loss"]) == 6
    assert hists[1.0]["anchor_loss"][-1] < 0.1 * hists[1.0]["anchor_loss"][0]
    var = float(np.concatenate([d.anchors for d in domains]).var())
    # in both domains, z[:, :2] is the position: the two encoders agree on it
    assert max(errors[1.0]) < 0.05 * var < min(errors[0.0])


def test_anchor_needs_anchors_of_one_size_that_fit_the_latent():
    cfg = tiny_cfg(anchor_weight=1.0)
    model = LatentPolicyModel([4, 5], [2, 3], 4, cfg)
    with pytest.raises(XRobotError, match=r"needs anchors of one size K in every domain; got K per domain \{0: None, 1: None\}"):
        align(model, tiny_problem(), cfg)
    mixed = tiny_problem(anchors=2)
    mixed[1] = DomainData(mixed[1].states, mixed[1].actions, mixed[1].tasks, 1, anchors=np.zeros((120, 3)))
    with pytest.raises(XRobotError, match=r"\{0: 2, 1: 3\}"):
        align(model, mixed, cfg)
    with pytest.raises(XRobotError, match="9 anchor features do not fit in latent_dim=8"):
        align(model, tiny_problem(anchors=9), cfg)
    with pytest.raises(XRobotError, match=r"anchors must be \[N, K\] with N = 3 samples, got shape \(2, 1\)"):
        DomainData(np.zeros((3, 2)), np.zeros((3, 1)), [0, 0, 1], 0, anchors=np.zeros((2, 1)))
    with pytest.raises(XRobotError, match=r"action_anchors must be \[N, K\] with N = 3 samples, got shape \(3,\)"):
        DomainData(np.zeros((3, 2)), np.zeros((3, 1)), [0, 0, 1], 0, action_anchors=np.zeros(3))
    # anchors of both kinds travel with a task selection, and without their weights they are ignored
    d = tiny_problem(anchors=2)[0]
    d.action_anchors = np.arange(2 * len(d), dtype=np.float32).reshape(-1, 2)
    sel = d.select_tasks(1)
    np.testing.assert_array_equal(sel.anchors, d.anchors[d.tasks == 1])
    np.testing.assert_array_equal(sel.action_anchors, d.action_anchors[d.tasks == 1])
    assert "anchor_loss" not in align(LatentPolicyModel([4, 5], [2, 3], 4, tiny_cfg()), tiny_problem(anchors=2),
                                      tiny_cfg())


# -- the shared-action anchor (AlignConfig.action_anchor_weight) -----------------------------------

def _latent_action_error(model, domains) -> list[float]:
    """Per domain: mean squared distance of a_z[:, :K] from the domain's anchor targets (its
    ``action_anchors``, else its own action)."""
    errors = []
    with torch.no_grad():
        for d in domains:
            targets = d.actions if d.action_anchors is None else d.action_anchors
            az = model.policy(model.encode(torch.from_numpy(d.states), d.domain), torch.from_numpy(d.tasks))
            errors.append(float(((az[:, :targets.shape[1]].numpy() - targets) ** 2).mean()))
    return errors


def test_action_anchor_writes_the_command_in_the_first_latent_action_components():
    problem = Problem()
    domains = [problem.data(d, PROXY, n_traj=20, same_actions=True) for d in (0, 1)]
    norms = fit_normalizers(domains)
    domains = [n.apply(d) for n, d in zip(norms, domains)]
    source_target = norms[0].apply(problem.data(0, [TARGET], n_traj=20))
    errors, hists, adapted = {}, {}, {}
    for w in (0.0, 1.0):
        cfg = small_cfg(method="ours-s", action_anchor_weight=w, align_epochs=10, adapt_epochs=20,
                        min_steps_per_epoch=25)
        seed_everything(0)
        model = LatentPolicyModel([4, 5], [2, 2], 9, cfg)
        hists[w] = align(model, domains, cfg)
        errors[w] = _latent_action_error(model, domains)
        adapted[w] = adapt(model, source_target, cfg)
        errors[w].append(_latent_action_error(model, [source_target])[0])
    assert "action_anchor_loss" not in hists[0.0] and "action_anchor_loss" not in adapted[0.0]
    assert len(hists[1.0]["action_anchor_loss"]) == 10 and len(adapted[1.0]["action_anchor_loss"]) == 20
    var = float(np.concatenate([d.actions for d in domains]).var())
    # both domains' latent actions carry their command, in alignment and after adaptation on the
    # source's target task (measured 0.14-0.15 x var); without the anchor the latent action is in
    # coordinates of its own (4-7 x var)
    assert max(errors[1.0]) < 0.25 * var and min(errors[0.0]) > var


def test_action_anchor_needs_one_action_size_that_fits_the_latent_action():
    cfg = tiny_cfg(action_anchor_weight=1.0)
    model = LatentPolicyModel([4, 5], [2, 3], 4, cfg)
    with pytest.raises(XRobotError, match=r"needs latent-action anchor targets of one size in every domain \(the "
                                          r"same command, or action_anchors\); got sizes per domain \{0: 2, 1: 3\}"):
        align(model, tiny_problem(), cfg)
    wide = tiny_problem(action_dims=(9, 9))
    with pytest.raises(XRobotError, match=r"9 action-anchor components do not fit in the latent action "
                                          r"\(its size 8\)"):
        align(LatentPolicyModel([4, 5], [9, 9], 4, cfg), wide, cfg)
    narrow = tiny_cfg(action_anchor_weight=1.0, latent_action_dim=1)  # latent state 8, latent action 1
    with pytest.raises(XRobotError, match=r"2 action-anchor components do not fit in the latent action \(its size 1\)"):
        align(LatentPolicyModel([4, 5], [2, 2], 4, narrow), tiny_problem(action_dims=(2, 2)), narrow)
    with pytest.raises(XRobotError, match="9 action-anchor components do not fit"):
        adapt(LatentPolicyModel([4, 5], [9, 9], 4, cfg), wide[0], cfg)
    # targets of one size make actions of different sizes anchorable; of two sizes they do not
    targets = [DomainData(d.states, d.actions, d.tasks, d.domain, action_anchors=np.ones((len(d), k)))
               for d, k in zip(tiny_problem(), (2, 2))]
    assert "action_anchor_loss" in align(LatentPolicyModel([4, 5], [2, 3], 4, cfg), targets, cfg)
    targets[1].action_anchors = np.ones((len(targets[1]), 3), np.float32)
    with pytest.raises(XRobotError, match=r"got sizes per domain \{0: 2, 1: 3\}"):
        align(LatentPolicyModel([4, 5], [2, 3], 4, cfg), targets, cfg)


def test_action_anchor_writes_shared_targets_when_the_domains_commands_differ():
    """Domains whose commands differ (domain 1's action is domain 0's turned by 90 degrees, as
    two robots' joint deltas differ) but that both measure the motion of the same process: with
    that motion as ``action_anchors`` both domains' latent actions carry it, after alignment and
    after adaptation on the source's target task."""
    problem = Problem()

    def with_motion(d: DomainData) -> DomainData:
        # the process's motion is 0.15 x domain 0's command: what both domains measure alike
        shared = d.actions if d.domain == 0 else np.stack([d.actions[:, 1], -d.actions[:, 0]], axis=1)
        return DomainData(d.states, d.actions, d.tasks, d.domain, action_anchors=shared)

    raw = [with_motion(problem.data(d, PROXY, n_traj=20)) for d in (0, 1)]
    assert np.abs(raw[1].actions - raw[1].action_anchors).max() > 0.5  # domain 1's command is not the target
    norms = fit_normalizers(raw)
    domains = [n.apply(d) for n, d in zip(norms, raw)]
    source_target = norms[0].apply(with_motion(problem.data(0, [TARGET], n_traj=20)))
    errors = {}
    for w in (0.0, 1.0):
        cfg = small_cfg(method="ours-s", action_anchor_weight=w, align_epochs=10, adapt_epochs=20,
                        min_steps_per_epoch=25)
        seed_everything(0)
        model = LatentPolicyModel([4, 5], [2, 2], 9, cfg)
        align(model, domains, cfg)
        errors[w] = _latent_action_error(model, domains)
        adapt(model, source_target, cfg)
        errors[w].append(_latent_action_error(model, [source_target])[0])
    var = float(np.concatenate([d.action_anchors for d in domains]).var())
    assert max(errors[1.0]) < 0.25 * var and min(errors[0.0]) > var


def test_data_fingerprint_covers_anchors_and_is_unchanged_without_them():
    import hashlib

    from xrobot.methods.latent.state import data_fingerprint

    plain = tiny_problem()
    h = hashlib.sha1()  # the fingerprint as it was before anchors existed
    for d in plain:
        h.update(np.int64(d.domain).tobytes())
        for a in (d.states, d.actions, d.tasks):
            h.update(str((a.dtype.str, a.shape)).encode())
            h.update(a.tobytes())
    assert data_fingerprint(plain) == h.hexdigest()
    anchored = [DomainData(d.states, d.actions, d.tasks, d.domain, anchors=np.zeros((len(d), 2))) for d in plain]
    assert data_fingerprint(anchored) != data_fingerprint(plain)
    targets = [DomainData(d.states, d.actions, d.tasks, d.domain, action_anchors=np.ones((len(d), 2))) for d in plain]
    assert data_fingerprint(targets) not in (data_fingerprint(plain), data_fingerprint(anchored))


def test_a_diverged_loss_stops_training_naming_phase_epoch_and_loss(tmp_path):
    """An infinite weight makes every loss NaN: alignment stops after the first epoch with a
    one-line error, and keeps no state of the diverged epoch."""
    import math

    from xrobot.methods.latent import AlignConfig, LatentPolicyModel, align
    from xrobot.core.data import DomainData
    from xrobot.errors import XRobotError

    rng = np.random.default_rng(0)
    domains = [DomainData(rng.normal(size=(64, 5)).astype(np.float32), rng.uniform(-1, 1, (64, 2)).astype(np.float32),
                          rng.integers(0, 2, 64), d, np.arange(0, 64, 8)) for d in (0, 1)]
    cfg = AlignConfig(hidden=16, latent_dim=8, enc_layers=1, policy_layers=1, dec_layers=1, disc_hidden=8,
                      align_epochs=2, max_steps_per_epoch=2, device="cpu")
    model = LatentPolicyModel([5, 5], [2, 2], 2, cfg)
    with torch.no_grad():
        next(model.parameters()).fill_(math.inf)
    state = tmp_path / "align_state.pt"
    with pytest.raises(XRobotError, match=r"^align epoch 1: \w+ is nan: training diverged"):
        align(model, domains, cfg, state_file=state)
    assert not state.exists()


def test_concatenate_keeps_every_sample_and_shifts_episode_starts():
    from xrobot.core.data import DomainData

    a = DomainData(np.zeros((3, 2)), np.zeros((3, 1)), [0, 0, 1], 1, [0, 2], anchors=np.ones((3, 1)))
    b = DomainData(np.ones((2, 2)), np.ones((2, 1)), [4, 4], 1, [0], anchors=np.zeros((2, 1)))
    joined = DomainData.concatenate([a, b])
    assert joined.tasks.tolist() == [0, 0, 1, 4, 4] and joined.episode_starts.tolist() == [0, 2, 3]
    np.testing.assert_array_equal(joined.states[3:], b.states)
    assert joined.anchors[:, 0].tolist() == [1, 1, 1, 0, 0] and joined.action_anchors is None
    with pytest.raises(XRobotError, match="one domain only"):
        DomainData.concatenate([a, DomainData(np.ones((2, 2)), np.ones((2, 1)), [4, 4], 0)])


def test_target_oracle_aligns_with_and_adapts_on_the_target_domains_target_task():
    from xrobot.core.data import DomainData
    from xrobot.methods import get_method
    from xrobot.pipeline import DomainArrays

    d = lambda task, dom: DomainData(np.full((2, 2), task), np.zeros((2, 1)), [task, task], dom)
    data = DomainArrays(d(1, 0), d(1, 1), d(4, 0), {}, d(4, 1))
    oracle = get_method("target-oracle")
    src, tgt = oracle.alignment_data(data)
    assert src is data.src_proxy and tgt.domain == 1 and sorted(set(tgt.tasks.tolist())) == [1, 4]
    assert oracle.adaptation_data(data) is data.tgt_target
    ours = get_method("ours-s")
    assert ours.adaptation_data(data) is data.src_target and not ours.reads_target_demos


def test_the_cosine_schedule_anneals_from_the_rate_towards_zero():
    from xrobot.methods.latent.training_latent import scheduled_lr

    rates = [scheduled_lr(1e-3, k, 100, "cosine") for k in range(100)]
    assert rates[0] == 1e-3 and rates[50] == pytest.approx(5e-4) and 0 < rates[-1] < 1e-6
    assert all(a > b for a, b in zip(rates, rates[1:]))
    assert {scheduled_lr(1e-3, k, 100, "constant") for k in range(100)} == {1e-3}


def test_each_phase_follows_the_schedule_step_by_step(monkeypatch):
    """Alignment and adaptation set every optimiser's rate to the schedule's at each step (the
    discriminator's too), counted over the phase's own steps; constant never touches it."""
    import xrobot.methods.latent.training_latent as tl

    seen, real = [], tl._set_lr

    def recording(optimizers, lr):
        optimizers = list(optimizers)
        seen.append((len(optimizers), lr))
        real(optimizers, lr)

    monkeypatch.setattr(tl, "_set_lr", recording)
    domains = tiny_problem()
    cfg = tiny_cfg(align_epochs=2, adapt_epochs=3, lr_schedule="cosine", max_steps_per_epoch=4)
    model, _ = trained_tiny(cfg, domains)
    assert [n for n, _ in seen] == [2] * 8 and [lr for _, lr in seen] == [tl.scheduled_lr(cfg.lr, k, 8, "cosine")
                                                                          for k in range(8)]
    seen.clear()
    adapt(model, domains[0], cfg)
    assert [lr for _, lr in seen] == [tl.scheduled_lr(cfg.lr, k, 12, "cosine") for k in range(12)]
    seen.clear()
    trained_tiny(tiny_cfg(align_epochs=2, max_steps_per_epoch=4), domains)
    assert seen == []
