"""The terms of eq. (2): behavioural cloning, the encoder's adversarial term, the discriminator's loss.

Which adversarial term the encoder minimises
--------------------------------------------
The paper's goal is eq. (1): make ``z`` carry no domain information, i.e. *maximise H(D | z)*.
Eq. (2) writes the encoder's term GAN-style as ``L_adv = E[log q(d | z)]`` (minimised by the
encoder, maximised by q). Taken literally that minimax form has two known problems:

* it is **unbounded below**: the encoder can keep lowering ``log q(true d | z)`` by making q
  confidently *wrong* (source latents that look like target and vice versa). A discriminator that
  is confidently wrong is still fully informative about the domain (flip its answer), so this
  drives the encoder away from eq. (1)'s optimum, and the two players oscillate;
* it **saturates when the discriminator wins**: d log q_d / d logit_d = 1 - q_d -> 0 as q_d -> 1,
  so early in training, when q separates the domains easily, the encoder gets almost no signal
  (the classic reason GANs use the non-saturating loss).

We therefore use, by default (``adv_form="confusion"``), the *domain-confusion* loss of Tzeng et
al. (2015) -- the cross-entropy from q(. | z) to the uniform distribution over domains, written as
``KL(U || q(. | z)) = CE(U, q) - log D``:

* its minimum (0) is attained exactly at ``q(. | z) = U``, the maximum-entropy point of eq. (1),
  so the optimum coincides with the paper's objective (the ``- log D`` only makes 0 the optimum;
  it has no gradient);
* it is bounded below, so there is nothing to gain from fooling q in the wrong direction;
* its gradient w.r.t. the logits, ``q - 1/D``, does not vanish when q is confident, unlike the
  minimax form above and unlike ``-H(q)`` directly (whose gradient ``-q_i (log q_i + H)`` is ~0
  at one-hot q).

``adv_form="minimax"`` keeps eq. (2) verbatim, and ``adv_form="probability"`` App. A's last line
literally, ``E[q(d | z)]`` (the probability, no log: bounded, but its gradient per unit of logit
margin m, ``sigma(m) sigma(-m) <= 1/4``, vanishes both when q wins and when it loses). In every
form the discriminator is trained the same way, by cross-entropy on the true domain (the "max_q" of
eq. (2), which App. A reads as minimising KL(p || q)).

The MMD alternative (``align_loss="mmd"``)
--------------------------------------------
The paper names unstable adversarial training as its main limitation. :func:`latent_mmd` replaces
the discriminator's game by a closed-form distance between the domains' latent distributions, the
squared maximum mean discrepancy (Gretton et al. 2012) -- no second player, so nothing to balance:

    MMD^2(P, Q) = E k(z, z') + E k(w, w') - 2 E k(z, w),    z, z' ~ P (domain i),  w, w' ~ Q (j),

zero exactly when P = Q for a characteristic kernel (a Gaussian, or a mixture of Gaussians).

* **Kernel**: a mixture of Gaussians ``k(a, b) = mean_m exp(-||a - b||^2 / (m * s2))`` over
  :data:`MMD_BANDWIDTHS` ``m = 4, 2, ..., 1/16`` (seven octaves), ``s2`` the mean pairwise squared
  distance of the pooled samples being compared. A bandwidth *relative to the data* rather than a
  fixed set, because the latent space has no fixed scale (no tanh in the default ``ours``): with a
  fixed bandwidth the encoder could drive MMD to ~0 by shrinking or blowing up all latents instead
  of aligning them. ``s2`` is *not* detached, so the penalty is exactly invariant to rescaling the
  latents and its gradient has no component along that direction. The mean (not the median) of
  the pairwise distances: smooth, one matmul, no sort; the octaves cover a factor 64 in bandwidth,
  so which central statistic anchors them matters little.
* **Per task** (``task_conditioned_disc``, the same switch as the discriminator's conditioning):
  MMD^2 between the domains' latents of each task present in the batch, averaged over tasks (and
  over domain pairs when there are more than two domains). Each task gets its *own* ``s2``; with one
  batch-wide bandwidth the encoder could lower every per-task MMD by pushing the tasks apart from
  each other (which BC does not resist: the policy sees the task id), making each task's cluster
  small relative to the bandwidth.
* **Estimator**: the *unbiased* U-statistic for training (self-pairs excluded). The biased
  V-statistic is ``>= 0`` but exceeds MMD^2 by ``(1 - mean off-diagonal k) / n`` per domain, a term
  that rewards *within*-domain concentration -- a pull toward collapse, strong at the ~10-30
  samples a task gets in a batch. The U-statistic's expectation is MMD^2 itself (it can be slightly
  negative on one batch; that is noise, not a bug). ``unbiased=False`` gives the V-statistic.

All of it is computed with one kernel matrix and group-indicator matmuls: no Python loop over tasks
and no host sync, like the rest of the training step.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from xrobot.errors import bad_choice
from xrobot.methods.latent.configuration_latent import ADV_FORMS, BC_REDUCTIONS

__all__ = ["ADV_FORMS", "BC_REDUCTIONS", "bc_loss", "adversarial_loss", "discriminator_loss", "input_gradient_penalty", "discriminator_accuracy",
           "latent_mmd", "mmd2", "MMD_BANDWIDTHS"]

#: Gaussian bandwidths of the MMD kernel, as multiples of the mean pairwise squared distance:
#: seven octaves, widest first (the kernel is computed from the widest by repeated squaring).
MMD_BANDWIDTHS = tuple(4.0 / 2**i for i in range(7))


def bc_loss(pred: torch.Tensor, target: torch.Tensor, reduction: str = "mean") -> torch.Tensor:
    """L_BC of eq. (2): the squared error between decoded and demonstrated actions, averaged over
    samples and, over action dimensions, averaged (``"mean"``: domains with different action sizes
    contribute on one scale) or summed (``"sum"``: eq. (2)'s ``(.)^2`` of an action vector read as
    its squared norm, ``A`` times the mean).
    """
    if reduction == "mean":
        return F.mse_loss(pred, target)
    if reduction == "sum":
        return (pred - target).square().sum(-1).mean()
    raise bad_choice("bc_reduction", reduction, BC_REDUCTIONS)


def adversarial_loss(logits: torch.Tensor, domains: torch.Tensor,
                     form: str = "confusion") -> torch.Tensor:
    """The encoder's adversarial term (minimised by encoder, policy and decoder).

    Args:
        logits: discriminator logits ``[N, D]`` on latents that still carry the encoder's graph.
        domains: true domain ids ``[N]`` (used by the minimax form only).
        form: ``"confusion"`` (default; KL(uniform || q), 0 at perfect confusion),
            ``"minimax"`` (eq. (2) verbatim, E[log q(d | z)]; <= 0, unbounded below) or
            ``"probability"`` (App. A's last line, E[q(d | z)]; in [0, 1]).
    """
    log_q = F.log_softmax(logits, dim=-1)
    if form == "confusion":
        return -log_q.mean(dim=-1).mean() - math.log(logits.shape[-1])
    if form == "minimax":
        return log_q.gather(1, domains.long().unsqueeze(1)).mean()
    if form == "probability":
        return log_q.gather(1, domains.long().unsqueeze(1)).exp().mean()
    raise bad_choice("adv_form", form, ADV_FORMS)


def discriminator_loss(logits: torch.Tensor, domains: torch.Tensor) -> torch.Tensor:
    """Cross-entropy of q(d | z) on the true domains (the discriminator's side of eq. (2))."""
    return F.cross_entropy(logits, domains.long())


def input_gradient_penalty(per_sample_loss: torch.Tensor, inputs: torch.Tensor) -> torch.Tensor:
    """``E_i ||d loss_i / d inputs_i||^2`` with a graph, so it can be minimised (R1-style penalty).

    ``inputs`` must require grad and ``per_sample_loss[i]`` depend on ``inputs[i]`` only (true of a
    discriminator applied row by row), so the gradient of the sum is each sample's own gradient."""
    (grad,) = torch.autograd.grad(per_sample_loss.sum(), inputs, create_graph=True)
    return grad.pow(2).sum(dim=-1).mean()


def discriminator_accuracy(logits: torch.Tensor, domains: torch.Tensor) -> torch.Tensor:
    """Fraction of latents whose domain q gets right (1/D is chance); a tensor, to avoid a sync."""
    return (logits.argmax(dim=-1) == domains).float().mean()


def latent_mmd(z: torch.Tensor, domains: torch.Tensor, tasks: torch.Tensor | None = None,
               num_domains: int | None = None, num_tasks: int | None = None,
               unbiased: bool = True) -> torch.Tensor:
    """Squared MMD between the domains' latents, per task when ``tasks`` is given, averaged.

    Args:
        z: latents ``[N, L]`` of all domains (with the encoder's graph, to train through it).
        domains: domain id of each row ``[N]``.
        tasks: task id of each row ``[N]``; ``None`` compares whole domains (one group).
        num_domains, num_tasks: the id ranges (default: ``max + 1``, which reads the ids back to
            the host; the training loop passes them to stay sync-free).
        unbiased: U-statistic (default) or the biased, non-negative V-statistic.

    Returns the mean of ``MMD^2`` over every (domain pair, task) in which both domains have at
    least 2 samples (1 for the biased form); 0 when there is none. See the module docstring for
    the kernel and its bandwidths.
    """
    domains = domains.long()
    if num_domains is None:
        num_domains = int(domains.max()) + 1
    if tasks is None:
        tasks, num_tasks = torch.zeros_like(domains), 1
    else:
        tasks = tasks.long()
        if num_tasks is None:
            num_tasks = int(tasks.max()) + 1
    z = z.float()
    sq = (z * z).sum(1)
    d2 = (sq[:, None] + sq[None, :] - 2.0 * z @ z.T).clamp_min(0.0)  # [N, N]

    # Per-task bandwidth: mean squared distance over distinct pairs of that task (both domains).
    task_1h = _indicator(tasks, num_tasks, z)                          # [N, T]
    n_t = task_1h.sum(0)
    d2_sum = ((task_1h.T @ d2) * task_1h.T).sum(1)                     # [T], diagonal of d2 is 0
    pairs = n_t * (n_t - 1)
    s2 = torch.where(pairs > 0, d2_sum / pairs.clamp_min(1.0), torch.ones_like(d2_sum))
    s2 = s2.clamp_min(1e-12)[tasks]                                    # row i: its task's s2
    # exp(-u / m) for octave-spaced m: one exp at the widest, then squaring halves m each time
    # (cheaper than an exp per bandwidth, forward and backward).
    k = torch.exp(d2 / s2[:, None] * (-1.0 / MMD_BANDWIDTHS[0]))
    kernel = k
    for _ in MMD_BANDWIDTHS[1:]:
        k = k * k
        kernel = kernel + k
    kernel = kernel / len(MMD_BANDWIDTHS)

    # Sums of the kernel over each pair of (domain, task) groups.
    groups = _indicator(domains * num_tasks + tasks, num_domains * num_tasks, z)  # [N, D*T]
    block = groups.T @ kernel @ groups                                 # [G, G]
    count = groups.sum(0)                                              # [G]
    if unbiased:
        self_k = groups.T @ kernel.diagonal()                          # k(z_i, z_i) of each group
        within = (block.diagonal() - self_k) / (count * (count - 1)).clamp_min(1.0)
        enough = count >= 2
    else:
        within = block.diagonal() / (count * count).clamp_min(1.0)
        enough = count >= 1
    cross = block / torch.outer(count, count).clamp_min(1.0)
    D, T = num_domains, num_tasks
    within, enough = within.view(D, T), enough.view(D, T)
    cross = torch.diagonal(cross.view(D, T, D, T), dim1=1, dim2=3)    # [D, D, T]: same task
    mmd = within[:, None, :] + within[None, :, :] - 2.0 * cross       # [D, D, T]
    upper = torch.ones(D, D, dtype=torch.bool, device=z.device).triu(1)
    valid = (enough[:, None, :] & enough[None, :, :] & upper[:, :, None]).to(mmd.dtype)
    return (mmd * valid).sum() / valid.sum().clamp_min(1.0)


def mmd2(x: torch.Tensor, y: torch.Tensor, unbiased: bool = True) -> torch.Tensor:
    """Squared MMD between samples ``x [n, L]`` and ``y [m, L]`` (the kernel of :func:`latent_mmd`)."""
    domains = torch.cat([torch.zeros(len(x), dtype=torch.long, device=x.device),
                         torch.ones(len(y), dtype=torch.long, device=x.device)])
    return latent_mmd(torch.cat([x, y]), domains, None, 2, None, unbiased)


def _indicator(ids: torch.Tensor, n: int, like: torch.Tensor) -> torch.Tensor:
    """One-hot ``[N, n]`` of ``ids`` in ``like``'s dtype (scatter: no read-back to the host)."""
    return torch.zeros(ids.shape[0], n, dtype=like.dtype, device=like.device).scatter_(
        1, ids.unsqueeze(1), 1.0)
