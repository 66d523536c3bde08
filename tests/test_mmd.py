"""The MMD alignment term (``AlignConfig.align_loss="mmd"``): the estimator's maths, then training.

Maths: the vectorised estimator of ``xrobot.methods.latent.losses.latent_mmd`` against a direct double-loop
reference; ~0 for one distribution, growing with a mean shift; the biased form non-negative; both
symmetric; invariant to rescaling; per task when asked. Training: on test_align's synthetic
two-domain problem, MMD alignment brings corresponding states together in z, as the adversarial
term does; the discriminator keeps learning but no longer shapes the encoder.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from test_align import PROXY, Problem, correspondence_error, small_cfg, tiny_cfg, tiny_problem
from xrobot.methods.latent import AlignConfig, LatentPolicyModel, align
from xrobot.core.data import fit_normalizers
from xrobot.core.runtime import seed_everything
from xrobot.methods.latent.losses import MMD_BANDWIDTHS, latent_mmd, mmd2
from xrobot.errors import XRobotError


# tiny networks train fastest on one thread (fixture in conftest.py)
pytestmark = pytest.mark.usefixtures("one_torch_thread")


def reference_mmd(z: np.ndarray, dom: np.ndarray, task: np.ndarray, unbiased: bool) -> float:
    """The definition, with loops: per task, bandwidth s2 = mean squared distance over distinct
    pairs of that task, k = mean over m of exp(-d^2 / (m s2)); MMD^2 per domain pair; averaged."""
    z = z.astype(np.float64)
    values = []
    for t in np.unique(task):
        zt, dt = z[task == t], dom[task == t]
        n = len(zt)
        d2 = np.array([[np.sum((a - b) ** 2) for b in zt] for a in zt])
        s2 = d2.sum() / (n * (n - 1))
        k = np.mean([np.exp(-d2 / (m * s2)) for m in MMD_BANDWIDTHS], axis=0)
        doms = np.unique(dt)
        for i, di in enumerate(doms):
            for dj in doms[i + 1:]:
                a, b = np.flatnonzero(dt == di), np.flatnonzero(dt == dj)
                if unbiased and (len(a) < 2 or len(b) < 2):
                    continue
                if unbiased:
                    kaa = np.mean([k[p, q] for p in a for q in a if p != q])
                    kbb = np.mean([k[p, q] for p in b for q in b if p != q])
                else:
                    kaa, kbb = k[np.ix_(a, a)].mean(), k[np.ix_(b, b)].mean()
                values.append(kaa + kbb - 2 * k[np.ix_(a, b)].mean())
    return float(np.mean(values)) if values else 0.0


# -- the estimator ----------------------------------------------------------------------------------

@pytest.mark.parametrize("unbiased", [True, False])
def test_vectorised_estimator_matches_the_definition(unbiased):
    rng = np.random.default_rng(0)
    z = rng.normal(size=(70, 3))
    dom = rng.integers(0, 3, 70)  # three domains: averaged over the domain pairs
    task = rng.integers(0, 4, 70)
    task[:2], dom[:2] = 5, [0, 1]  # task 5: one sample per domain, skipped by the U-statistic
    got = latent_mmd(torch.tensor(z, dtype=torch.float32), torch.tensor(dom), torch.tensor(task),
                     3, 6, unbiased=unbiased).item()
    assert got == pytest.approx(reference_mmd(z, dom, task, unbiased), abs=2e-6)
    # whole domains (no tasks): one group per domain
    got = latent_mmd(torch.tensor(z, dtype=torch.float32), torch.tensor(dom), None, 3,
                     unbiased=unbiased).item()
    assert got == pytest.approx(reference_mmd(z, dom, np.zeros(70), unbiased), abs=2e-6)


def test_one_distribution_gives_about_zero_and_a_mean_shift_grows_it():
    gen = torch.Generator().manual_seed(0)
    sample = lambda shift=0.0: torch.randn(100, 8, generator=gen) + shift
    same_u = [mmd2(sample(), sample()).item() for _ in range(30)]
    same_b = [mmd2(sample(), sample(), unbiased=False).item() for _ in range(30)]
    # U-statistic: unbiased, so ~0 on average (either sign on one draw); measured mean 4e-4,
    # std 1.5e-3. V-statistic: >= 0 always, biased up by ~(1 - mean k)/n per sample set.
    assert abs(np.mean(same_u)) < 3 * np.std(same_u) / np.sqrt(30) + 1e-4
    assert min(same_b) >= 0 and np.mean(same_b) > np.mean(same_u) + 5e-3
    # growing with the shift (measured 0.0004, 0.040, 0.15, 0.41, 0.84 for shifts 0 .. 4)
    for unbiased in (True, False):
        means = [np.mean([mmd2(sample(), sample(s), unbiased=unbiased).item() for _ in range(5)])
                 for s in (0.0, 0.5, 1.0, 2.0, 4.0)]
        assert all(a < b for a, b in zip(means, means[1:])), means
        assert means[0] < 0.02 and means[-1] > 0.5


def test_symmetric_nonnegative_and_scale_invariant():
    gen = torch.Generator().manual_seed(1)
    for _ in range(10):
        x = torch.randn(40, 5, generator=gen)
        y = torch.randn(30, 5, generator=gen) * 1.5 + 0.3
        for unbiased in (True, False):
            assert mmd2(x, y, unbiased).item() == pytest.approx(mmd2(y, x, unbiased).item(),
                                                                abs=1e-6)
        assert mmd2(x, y, unbiased=False).item() >= 0
        # the bandwidth follows the data: rescaling all latents changes nothing
        assert mmd2(3 * x, 3 * y).item() == pytest.approx(mmd2(x, y).item(), rel=1e-4)


def test_task_conditioning_compares_like_with_like():
    gen = torch.Generator().manual_seed(2)
    n = 60
    tasks = torch.arange(2 * n) % 2
    centre = torch.tensor([[0.0, 0.0], [3.0, 0.0]])
    z0 = centre[tasks[:n]] + 0.3 * torch.randn(n, 2, generator=gen)
    # domain 1 has the same overall distribution, but each task where the other task is in domain 0
    z1 = centre[1 - tasks[n:]] + 0.3 * torch.randn(n, 2, generator=gen)
    z, dom = torch.cat([z0, z1]), torch.cat([torch.zeros(n), torch.ones(n)]).long()
    whole = latent_mmd(z, dom, None, 2).item()
    per_task = latent_mmd(z, dom, tasks, 2, 2).item()
    assert abs(whole) < 0.02 and per_task > 0.5  # measured 0.001 and 1.2
    aligned = torch.cat([z0, centre[tasks[n:]] + 0.3 * torch.randn(n, 2, generator=gen)])
    assert abs(latent_mmd(aligned, dom, tasks, 2, 2).item()) < 0.03
    # no task with >= 2 samples in both domains: nothing to compare, 0 (not NaN)
    assert latent_mmd(z[:3], torch.tensor([0, 1, 1]), torch.tensor([0, 0, 1]), 2, 2).item() == 0


def test_gradient_pulls_the_domains_together():
    gen = torch.Generator().manual_seed(3)
    x = torch.randn(50, 4, generator=gen)
    y = (torch.randn(50, 4, generator=gen) + 1.0).requires_grad_(True)
    loss = mmd2(x, y)
    loss.backward()
    with torch.no_grad():
        assert mmd2(x, y - 0.1 * y.grad / y.grad.norm()).item() < loss.item()
        assert (y.grad.mean(0)[0] > 0) and torch.isfinite(y.grad).all()  # downhill = toward x


# -- training with align_loss="mmd" ----------------------------------------------------------------

def test_config_accepts_mmd_and_still_names_bad_losses():
    assert AlignConfig(align_loss="mmd").validate().align_loss == "mmd"
    with pytest.raises(XRobotError, match="'wasserstein'.*adversarial, mmd"):
        AlignConfig(align_loss="wasserstein").validate()


def weights(model):
    return {k: v.detach().clone() for k, v in model.state_dict().items()}


def trained(cfg, domains=None):
    seed_everything(cfg.seed)
    model = LatentPolicyModel([4, 5], [2, 3], 4, cfg)
    return model, align(model, domains or tiny_problem(), cfg)


def test_discriminator_still_learns_but_gives_the_encoder_no_gradient():
    # With MMD the encoder's trajectory must not depend on the discriminator at all: a run with a
    # bigger discriminator gives bit-identical encoder, policy and decoder.
    a, hist = trained(tiny_cfg(align_loss="mmd", lam=1.0))
    b, _ = trained(tiny_cfg(align_loss="mmd", lam=1.0, disc_hidden=32, disc_layers=3))
    wa, wb = weights(a), weights(b)
    for name in wa:
        if not name.startswith("discriminator."):
            assert torch.equal(wa[name], wb[name]), name
    # ... while the MMD term does shape the encoder (vs lam=0), and the discriminator trains
    c, _ = trained(tiny_cfg(align_loss="mmd", lam=0.0))
    assert not torch.equal(wa["encoder.inputs.0.weight"], weights(c)["encoder.inputs.0.weight"])
    seed_everything(0)  # the initial weights of run a
    fresh = LatentPolicyModel([4, 5], [2, 3], 4, tiny_cfg(align_loss="mmd"))
    assert not torch.equal(weights(fresh)["discriminator.net.0.weight"],
                           wa["discriminator.net.0.weight"])
    assert set(hist) >= {"bc_loss", "adv_loss", "mmd_loss", "disc_loss", "disc_accuracy"}
    # the switch of the discriminator's task conditioning also conditions the MMD
    d, _ = trained(tiny_cfg(align_loss="mmd", lam=1.0, task_conditioned_disc=False))
    assert not torch.equal(wa["encoder.inputs.0.weight"], weights(d)["encoder.inputs.0.weight"])


def test_mmd_alignment_brings_corresponding_states_together():
    prob = Problem(seed=0)
    raw = [prob.data(0, PROXY), prob.data(1, PROXY)]
    norms = fit_normalizers(raw)
    data = [n.apply(d) for n, d in zip(norms, raw)]
    runs = {}
    for lam in (0.5, 0.0):
        cfg = small_cfg(lam=lam, align_loss="mmd", align_epochs=10, seed=0)
        seed_everything(cfg.seed)
        model = LatentPolicyModel([4, 5], [2, 2], 9, cfg)
        hist = align(model, data, cfg)
        runs[lam] = dict(hist=hist, corr=correspondence_error(model, norms, prob))
    aligned, plain = runs[0.5], runs[0.0]
    # Relative correspondence error (test_align's metric), 10 epochs, problem seeds 0-5:
    # MMD lam=0.5 0.014-0.021; lam=0 0.29-2.1; the adversarial term (lam=0.5) 0.15-0.23 at 10
    # epochs (0.06 on seed 0 at 20, test_align). MMD lowers it like the adversarial form does.
    assert aligned["corr"] < 0.7 * plain["corr"]
    assert aligned["corr"] < 0.1
    # per-task MMD of the latents: 0.0005-0.0055 aligned vs 0.20-0.30 at lam=0, and the
    # (non-training) discriminator is pushed to chance: 0.51-0.52 vs 1.00
    assert aligned["hist"]["mmd_loss"][-1] < 0.2 * plain["hist"]["mmd_loss"][-1]
    assert aligned["hist"]["disc_accuracy"][-1] < 0.75 < plain["hist"]["disc_accuracy"][-1]
    assert aligned["hist"]["bc_loss"][-1] < 0.01
