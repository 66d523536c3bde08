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

``adv_form="minimax"`` keeps eq. (2) verbatim for ablations. In both forms the discriminator is
trained the same way, by cross-entropy on the true domain (the "max_q" of eq. (2), which App. A
reads as minimising KL(p || q)).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from xrobot.errors import bad_choice

__all__ = ["bc_loss", "adversarial_loss", "discriminator_loss", "discriminator_accuracy"]


def bc_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """L_BC of eq. (2): mean squared error between decoded and demonstrated actions.

    Averaged over action dimensions as well as samples, so domains with different action sizes
    contribute on the same scale when the per-domain losses are averaged.
    """
    return F.mse_loss(pred, target)


def adversarial_loss(logits: torch.Tensor, domains: torch.Tensor,
                     form: str = "confusion") -> torch.Tensor:
    """The encoder's adversarial term (minimised by encoder, policy and decoder).

    Args:
        logits: discriminator logits ``[N, D]`` on latents that still carry the encoder's graph.
        domains: true domain ids ``[N]`` (used by the minimax form only).
        form: ``"confusion"`` (default; KL(uniform || q), 0 at perfect confusion) or
            ``"minimax"`` (eq. (2) verbatim, E[log q(d | z)]; <= 0, unbounded below).
    """
    log_q = F.log_softmax(logits, dim=-1)
    if form == "confusion":
        return -log_q.mean(dim=-1).mean() - math.log(logits.shape[-1])
    if form == "minimax":
        return log_q.gather(1, domains.long().unsqueeze(1)).mean()
    raise bad_choice("adv_form", form, ("confusion", "minimax"))


def discriminator_loss(logits: torch.Tensor, domains: torch.Tensor) -> torch.Tensor:
    """Cross-entropy of q(d | z) on the true domains (the discriminator's side of eq. (2))."""
    return F.cross_entropy(logits, domains.long())


def discriminator_accuracy(logits: torch.Tensor, domains: torch.Tensor) -> torch.Tensor:
    """Fraction of latents whose domain q gets right (1/D is chance); a tensor, to avoid a sync."""
    return (logits.argmax(dim=-1) == domains).float().mean()
