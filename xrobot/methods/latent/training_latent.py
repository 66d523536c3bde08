"""The method's two training phases (paper Fig. 3), as plain, readable loops.

``align``: on proxy-task data of every domain, minimise ``L_BC + lam * L_adv`` over encoder, policy
and decoder while the discriminator learns to tell the domains apart (eq. 2).
``adapt``: with encoder, decoder and discriminator frozen, train only the common policy by BC on
the source domain's target-task data (Sec. 4.2).

Both take *normalised* :class:`~xrobot.core.data.DomainData` (see ``Normalizer.apply``) and return
a history: a dict of per-epoch lists. ``progress``, if given, is called after every epoch with that
epoch's row (a dict with ``phase``, ``epoch``, ``epochs`` and the metrics).
"""

from __future__ import annotations

import math
import os
import time
from typing import Callable

import numpy as np
import torch
import torch.nn.functional as F

from xrobot.methods.latent.configuration_latent import AlignConfig
from xrobot.core.data import DomainData, check_domain_data
from xrobot.methods.latent.losses import (adversarial_loss, bc_loss, discriminator_accuracy, input_gradient_penalty,
                                          discriminator_loss, latent_mmd)
from xrobot.methods.latent.modeling_latent import LatentPolicyModel
from xrobot.core.runtime import frozen, resolve_device, seed_everything
from xrobot.core.sampling import IndexStream, epoch_batches, steps_per_epoch
from xrobot.methods.latent.state import data_fingerprint, read_align_state, restore_align_state, save_align_state
from xrobot.errors import XRobotError

__all__ = ["align", "adapt", "scheduled_lr", "Progress", "History"]

Progress = Callable[[dict], None]
History = dict[str, list[float]]

ALIGN_METRICS = ("bc_loss", "adv_loss", "disc_loss", "disc_accuracy", "mmd_loss")


class _Tensors:
    """One domain's arrays as tensors on the training device (uploaded once, indexed per step)."""

    def __init__(self, data: DomainData, device: torch.device):
        self.domain = data.domain
        self.n = len(data)
        self.states = torch.from_numpy(data.states).to(device)
        self.actions = torch.from_numpy(data.actions).to(device)
        self.tasks = torch.from_numpy(data.tasks).to(device)
        self.anchors = None if data.anchors is None else torch.from_numpy(data.anchors).to(device)
        # the latent action's anchor targets: the data's own, else the actions (the OSC command)
        self.action_anchors = (self.actions if data.action_anchors is None
                               else torch.from_numpy(data.action_anchors).to(device))


def _check_data(model: LatentPolicyModel, data: DomainData) -> None:
    d = data.domain
    if not 0 <= d < model.num_domains:
        raise XRobotError(f"data of domain {d} but the model has domains 0..{model.num_domains - 1}")
    check_domain_data(data, f"domain {d}", model.state_dims[d], model.action_dims[d], model.num_tasks)


def _check_anchors(model: LatentPolicyModel, domains: list[DomainData], cfg: AlignConfig) -> int:
    """The anchor size K every domain must share when ``cfg.anchor_weight > 0`` (else 0)."""
    if cfg.anchor_weight == 0:
        return 0
    sizes = {d.domain: None if d.anchors is None else d.anchors.shape[1] for d in domains}
    if None in sizes.values() or len(set(sizes.values())) != 1:
        raise XRobotError(f"anchor_weight={cfg.anchor_weight} needs anchors of one size K in every "
                          f"domain; got K per domain {sizes}")
    k = next(iter(sizes.values()))
    if k > model.cfg.latent_dim:
        raise XRobotError(f"{k} anchor features do not fit in latent_dim={model.cfg.latent_dim}")
    return k


def _check_action_anchor(model: LatentPolicyModel, domains: list[DomainData], cfg: AlignConfig) -> int:
    """The size K of the latent action's anchor targets, which every domain must share, when
    ``cfg.action_anchor_weight > 0`` (else 0): each domain's ``action_anchors``, or its actions."""
    if cfg.action_anchor_weight == 0:
        return 0
    sizes = {d.domain: (d.actions if d.action_anchors is None else d.action_anchors).shape[1] for d in domains}
    if len(set(sizes.values())) != 1:
        raise XRobotError(f"action_anchor_weight={cfg.action_anchor_weight} needs latent-action anchor targets of "
                          f"one size in every domain (the same command, or action_anchors); got sizes per domain "
                          f"{sizes}")
    k = next(iter(sizes.values()))
    if k > model.cfg.latent_action_size:
        raise XRobotError(f"{k} action-anchor components do not fit in the latent action (its size "
                          f"{model.cfg.latent_action_size})")
    return k


def _action_anchor_loss(az: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """``||a_z[:, :K] - targets||^2`` averaged: the latent action's first components are the targets."""
    return F.mse_loss(az[:, :targets.shape[1]], targets)


#: A term a step does not train on (the adversarial term at lam = 0 or beside MMD, MMD beside the
#: adversarial term) is still measured, for the record, on every this-many-th step of an epoch, its
#: first included: its epoch mean is estimated from those steps. Measured at every step, the MMD's
#: N x N kernel and the extra pass through the discriminator cost about a tenth of a step.
UNTRAINED_TERM_EVERY = 8


def _adam(params, lr: float) -> torch.optim.Adam:
    """The optimiser of both phases: Adam as torch's fused kernel (one pass over each parameter's
    weights, gradient and moments, on CPU and CUDA), not its per-tensor loop of seven elementwise
    passes over memory; the same update, in another floating-point order. An alignment state saved
    with the loop (``fused`` unset in its ``param_groups``) resumes on the loop."""
    return torch.optim.Adam(params, lr=lr, fused=True)


def scheduled_lr(base: float, step: int, total: int, schedule: str) -> float:
    """The learning rate of a phase's ``step``-th step (from 0) of ``total``: ``base`` throughout
    (``constant``) or ``base * (1 + cos(pi * step / total)) / 2`` (``cosine``: ``base`` at the first
    step, half of it midway, near zero at the last)."""
    if schedule == "constant":
        return base
    return 0.5 * base * (1.0 + math.cos(math.pi * step / total))


def _set_lr(optimizers, lr: float) -> None:
    for opt in optimizers:
        for group in opt.param_groups:
            group["lr"] = lr


def _check_finite(row: dict) -> None:
    """Stop training, in one line naming the phase, epoch and loss, when an epoch's mean loss is
    not finite (a diverged run would train on NaN and evaluate as plain failures). Called before
    the epoch is kept, so a saved alignment state holds the last good epoch."""
    bad = {k: v for k, v in row.items() if k.endswith(("_loss", "_accuracy")) or k.startswith("bc_loss")
           if isinstance(v, float) and not math.isfinite(v)}
    if bad:
        name, value = next(iter(bad.items()))
        raise XRobotError(f"{row['phase']} epoch {row['epoch']}: {name} is {value}: training diverged; the last "
                          f"good epoch is kept (lower --lr or the loss weights)")


def _finish_epoch(history: History, row: dict, progress: Progress | None) -> None:
    for key, value in row.items():
        if key != "phase":
            history.setdefault(key, []).append(value)
    if progress is not None:
        progress(row)


def encoder_gradients(model: LatentPolicyModel, states: list[torch.Tensor], tasks: torch.Tensor,
                      actions: list[torch.Tensor], dom_ids: torch.Tensor, cfg: AlignConfig) -> dict[str, float]:
    """What pulls on the encoder, measured on one batch (the epoch's last) after the epoch's
    updates, without touching any weight, gradient or random stream: the norm of the encoder's
    gradient from L_BC and from ``lam * L_align`` (the adversarial term in ``cfg.adv_form``, or
    MMD^2), each alone, and the latent states' mean norm. Returns ``encoder_grad_bc,
    encoder_grad_align, latent_norm``."""
    params = [p for p in model.encoder.parameters() if p.requires_grad]
    with torch.enable_grad():
        z = model.encode_domains(states)
        az = model.policy(z, tasks).split([len(s) for s in states])
        bc = torch.stack([bc_loss(pred, act, cfg.bc_reduction)
                          for pred, act in zip(model.decode_domains(list(az), states), actions)]).mean()
        if cfg.align_loss == "adversarial":
            with frozen(model.discriminator):
                term = adversarial_loss(model.discriminate(z, tasks), dom_ids, cfg.adv_form)
        else:
            term = latent_mmd(z, dom_ids, tasks if cfg.task_conditioned_disc else None, model.num_domains,
                              model.num_tasks)
        norms = []
        for loss in (bc, cfg.lam * term):
            grads = torch.autograd.grad(loss, params, retain_graph=True, allow_unused=True)
            norms.append(torch.sqrt(sum((g.square().sum() for g in grads if g is not None),
                                        torch.zeros((), device=z.device))))
        latent = z.detach().norm(dim=-1).mean()
    return dict(zip(("encoder_grad_bc", "encoder_grad_align", "latent_norm"),
                    torch.stack([*norms, latent]).tolist()))


def align(model: LatentPolicyModel, domains: list[DomainData], cfg: AlignConfig | None = None,
          progress: Progress | None = None, state_file: str | os.PathLike | None = None) -> History:
    """Alignment phase (paper Sec. 4.1): learn the shared latent space from proxy-task data.

    Each step draws ``batch_size // D`` samples from *every* domain (balanced, because the domains'
    datasets may differ in size and the discriminator must not learn the prior). One epoch is one
    pass over the largest domain's data: ``ceil(N_max / (batch_size // D))`` steps (capped by
    ``cfg.max_steps_per_epoch``, raised to ``cfg.min_steps_per_epoch``); smaller domains cycle
    through their data more often.

    One step, in order:
      1. encode each domain's batch: ``z = phi(s, d)``;
      2. discriminator step: cross-entropy of ``q(d | z.detach(), k)`` on the true domains;
      3. model step on encoder + policy + decoder: ``L_BC + lam * L_align``. With
         ``align_loss="adversarial"``, ``L_align`` is the encoder's adversarial term
         (``cfg.adv_form``, see :mod:`xrobot.methods.latent.losses`) through the *updated* discriminator,
         whose weights are frozen for this step; with ``"mmd"`` it is the squared MMD between the
         domains' latents (per task with ``task_conditioned_disc``), and the discriminator, still
         trained in 2., only measures.

    With ``cfg.anchor_weight > 0`` the step's model loss also has ``anchor_weight * mean_d
    ||z_d[:, :K] - anchors_d||^2`` (every domain's data must carry anchors of one size K; see
    ``AlignConfig.anchor_weight``), reported as ``anchor_loss``; with ``cfg.action_anchor_weight
    > 0``, ``action_anchor_weight * mean_d ||a_z_d[:, :K] - c_d||^2``, where ``c_d`` is the domain's
    ``action_anchors`` or else its actions (of one size K in every domain;
    ``AlignConfig.action_anchor_weight``), reported as ``action_anchor_loss``.

    Returns per-epoch ``bc_loss, adv_loss, disc_loss, disc_accuracy, mmd_loss``, what pulls on
    the encoder (``encoder_grad_bc, encoder_grad_align, latent_norm``: :func:`encoder_gradients`) and
    ``bc_loss_domain<d>`` for each domain (``bc_loss`` is their mean), all means over the
    epoch's steps; accuracy is on each step's batch before the discriminator's update; the term
    not trained on is measured all the same, without a graph, on every
    :data:`UNTRAINED_TERM_EVERY`-th step, so runs of either kind report both), ``steps,
    samples, wall_s, samples_per_s`` (samples = state-action pairs through the model, all domains
    together).

    With ``state_file``, the training state is written there after every epoch and, if the file
    exists at the start, training continues after its last epoch, bit-identical to an
    uninterrupted run (refused, naming the field, for other options or data: see
    :mod:`xrobot.methods.latent.state`). The file is left in place; the caller removes it when done.
    """
    cfg = (cfg or model.cfg).validate()
    cfg.check_architecture(model.cfg)
    if not domains:
        raise XRobotError("align needs the data of at least one domain")
    ids = sorted(d.domain for d in domains)
    if ids != list(range(model.num_domains)):
        raise XRobotError(f"align needs exactly one DomainData per model domain "
                          f"0..{model.num_domains - 1}, got domains {ids}")
    for data in domains:
        _check_data(model, data)
    anchor_dim = _check_anchors(model, domains, cfg)
    action_anchored = _check_action_anchor(model, domains, cfg) > 0
    metric_names = (ALIGN_METRICS + (("anchor_loss",) if anchor_dim else ())
                    + (("action_anchor_loss",) if action_anchored else ()))

    device = resolve_device(cfg.device)
    seed_everything(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    model.to(device).train()
    tensors = [_Tensors(d, device) for d in sorted(domains, key=lambda d: d.domain)]
    per_domain = max(1, cfg.batch_size // len(tensors))
    streams = [IndexStream(t.n, per_domain, rng) for t in tensors]
    steps = steps_per_epoch(max(t.n for t in tensors), per_domain, cfg.max_steps_per_epoch,
                            cfg.min_steps_per_epoch)
    dom_ids = torch.cat([torch.full((per_domain,), t.domain, dtype=torch.long, device=device)
                         for t in tensors])

    # Separate optimisers: the model's must never step the discriminator, and vice versa.
    model_params = [p for name in ("encoder", "policy", "decoder")
                    for p in model.component(name).parameters()]
    opt = _adam(model_params, cfg.lr)
    disc_opt = _adam(model.discriminator.parameters(), cfg.lr)
    optimizers = {"model": opt, "discriminator": disc_opt}
    history: History = {}
    done = 0
    fingerprint = data_fingerprint(domains) if state_file is not None else None
    if state_file is not None and os.path.exists(state_file):
        saved = read_align_state(state_file, cfg, fingerprint)
        done, history = restore_align_state(saved, model, optimizers, rng, streams)

    # What each step trains on and measures (the term not trained on is still measured, without a
    # graph, so lam=0 runs report how separable their latents are, and either kind of run reports both).
    train_adv = cfg.lam > 0 and cfg.align_loss == "adversarial"
    train_mmd = cfg.lam > 0 and cfg.align_loss == "mmd"
    penalty = cfg.disc_grad_penalty > 0
    mmd_tasks = cfg.task_conditioned_disc

    # epoch means: the untrained terms are summed over their measuring steps only
    counts = torch.full((len(metric_names) + len(tensors),), float(steps), device=device)
    measuring_steps = float(len(range(0, steps, UNTRAINED_TERM_EVERY)))
    for name, trained in (("adv_loss", train_adv), ("mmd_loss", train_mmd)):
        if not trained:
            counts[metric_names.index(name)] = measuring_steps
    not_measured = torch.zeros((), device=device)
    scheduled = cfg.lr_schedule != "constant"

    for epoch in range(done + 1, cfg.align_epochs + 1):
        start = time.perf_counter()
        # summed on device (one sync per epoch): metric_names, then each domain's BC loss
        sums = torch.zeros(len(metric_names) + len(tensors), device=device)
        for step, step_rows in enumerate(epoch_batches(streams, steps, device)):
            if scheduled:  # a function of the step alone: a resumed alignment takes up the same rates
                _set_lr(optimizers.values(), scheduled_lr(cfg.lr, (epoch - 1) * steps + step,
                                                          cfg.align_epochs * steps, cfg.lr_schedule))
            batch = list(zip(tensors, step_rows))
            states = [t.states[i] for t, i in batch]
            tasks = torch.cat([t.tasks[i] for t, i in batch])
            actions = [t.actions[i] for t, i in batch]
            measuring = step % UNTRAINED_TERM_EVERY == 0

            # 1. latent states; the common policy and the discriminator see all domains at once.
            z = model.encode_domains(states)

            # 2. discriminator: learn to classify the domain of (detached) latents.
            z_disc = z.detach().requires_grad_(penalty)
            logits = model.discriminate(z_disc, tasks)
            d_loss = discriminator_loss(logits, dom_ids)
            d_total = d_loss
            if penalty:
                per_sample = F.cross_entropy(logits, dom_ids, reduction="none")
                d_total = d_loss + 0.5 * cfg.disc_grad_penalty * input_gradient_penalty(per_sample, z_disc)
            disc_opt.zero_grad(set_to_none=True)
            d_total.backward()
            disc_opt.step()

            # 3. encoder + policy + decoder: imitate, and fool the discriminator.
            az = model.policy(z, tasks).split(per_domain)
            bc_per_domain = torch.stack([bc_loss(pred, act, cfg.bc_reduction)
                                         for pred, act in zip(model.decode_domains(list(az), states), actions)])
            bc = bc_per_domain.mean()
            loss = bc if cfg.use_bc else 0.0
            adv = mmd = not_measured
            if train_adv or measuring:
                with frozen(model.discriminator), torch.set_grad_enabled(train_adv):
                    adv = adversarial_loss(model.discriminate(z, tasks), dom_ids, cfg.adv_form)
            if train_mmd or measuring:
                with torch.set_grad_enabled(train_mmd):
                    mmd = latent_mmd(z, dom_ids, tasks if mmd_tasks else None, model.num_domains, model.num_tasks)
            if train_adv or train_mmd:
                loss = loss + cfg.lam * (adv if train_adv else mmd)
            extra = []
            if anchor_dim:  # the shared coordinates: z[:, :K] is each domain's anchor features
                anchor = torch.stack([F.mse_loss(zd[:, :anchor_dim], t.anchors[i])
                                      for zd, (t, i) in zip(z.split(per_domain), batch)]).mean()
                loss = loss + cfg.anchor_weight * anchor
                extra.append(anchor.detach())
            if action_anchored:  # the shared command: a_z[:, :K] is each domain's action-anchor target
                action_anchor = torch.stack([_action_anchor_loss(a, t.action_anchors[i])
                                             for a, (t, i) in zip(az, batch)]).mean()
                loss = loss + cfg.action_anchor_weight * action_anchor
                extra.append(action_anchor.detach())
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()

            sums += torch.cat([torch.stack([bc.detach(), adv.detach(), d_loss.detach(),
                                            discriminator_accuracy(logits, dom_ids), mmd.detach(), *extra]),
                               bc_per_domain.detach()])
        means = (sums / counts).tolist()
        per_domain_bc = {f"bc_loss_domain{t.domain}": v for t, v in zip(tensors, means[len(metric_names):])}
        wall = time.perf_counter() - start
        probe = encoder_gradients(model, states, tasks, actions, dom_ids, cfg)
        samples = steps * per_domain * len(tensors)
        row = {"phase": "align", "epoch": epoch, "epochs": cfg.align_epochs,
               **dict(zip(metric_names, means)), **per_domain_bc, **probe, "steps": steps, "samples": samples,
               "wall_s": wall, "samples_per_s": samples / wall}
        _check_finite(row)
        _finish_epoch(history, row, None)
        if state_file is not None:  # before progress: an interrupt there keeps this epoch
            save_align_state(state_file, epoch=epoch, cfg=cfg, fingerprint=fingerprint, model=model,
                             optimizers=optimizers, rng=rng, streams=streams, history=history)
        if progress is not None:
            progress(row)
    return history


def adapt(model: LatentPolicyModel, source: DomainData, cfg: AlignConfig | None = None,
          progress: Progress | None = None, task: int | None = None) -> History:
    """Adaptation phase (paper Sec. 4.2): BC of the common policy alone on source-domain data.

    ``source`` is the source domain's (normalised) data of the target task; with ``task`` given,
    only that task's samples of ``source`` are used. Encoder, decoder and discriminator are frozen
    (``requires_grad=False`` for the duration; their weights come out bit-identical) and the
    policy gets a fresh Adam optimiser. Because the encoder is frozen, ``z = phi(s)`` is computed
    once for the whole dataset instead of at every step.

    One epoch is one pass over the data in batches of ``batch_size`` (capped by
    ``max_steps_per_epoch``, raised to ``min_steps_per_epoch``). With ``cfg.action_anchor_weight
    > 0`` the loss also has alignment's action anchor (the policy keeps writing the command where
    every decoder reads it), reported as ``action_anchor_loss``. Returns per-epoch ``bc_loss,
    [action_anchor_loss,] steps, samples, wall_s, samples_per_s``.
    """
    cfg = (cfg or model.cfg).validate()
    cfg.check_architecture(model.cfg)
    data = source.select_tasks(task) if task is not None else source
    _check_data(model, data)
    action_anchored = _check_action_anchor(model, [data], cfg) > 0

    device = resolve_device(cfg.device)
    seed_everything(cfg.seed)
    rng = np.random.default_rng(cfg.seed + 1)  # a different stream from alignment's
    model.to(device)
    t = _Tensors(data, device)
    batch = min(cfg.batch_size, t.n)
    stream = IndexStream(t.n, batch, rng)
    steps = steps_per_epoch(t.n, batch, cfg.max_steps_per_epoch, cfg.min_steps_per_epoch)
    opt = _adam(model.policy_net.parameters(), cfg.lr)
    history: History = {}

    with frozen(model.encoder, model.decoder, model.discriminator):
        model.eval()
        model.policy_net.train()
        with torch.no_grad():
            z_all = torch.cat([model.encode(s, t.domain) for s in t.states.split(8192)])
        for epoch in range(1, cfg.adapt_epochs + 1):
            start = time.perf_counter()
            total = torch.zeros(2, device=device)  # BC loss, action-anchor loss
            for step, (i,) in enumerate(epoch_batches([stream], steps, device)):
                if cfg.lr_schedule != "constant":
                    _set_lr([opt], scheduled_lr(cfg.lr, (epoch - 1) * steps + step, cfg.adapt_epochs * steps,
                                                cfg.lr_schedule))
                az = model.policy(z_all[i], t.tasks[i])
                bc = bc_loss(model.decode(az, t.domain, t.states[i]), t.actions[i], cfg.bc_reduction)
                loss = bc
                if action_anchored:
                    action_anchor = _action_anchor_loss(az, t.action_anchors[i])
                    loss = bc + cfg.action_anchor_weight * action_anchor
                    total[1] += action_anchor.detach()
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                total[0] += bc.detach()
            wall = time.perf_counter() - start
            means = (total / steps).tolist()
            row = {"phase": "adapt", "epoch": epoch, "epochs": cfg.adapt_epochs, "bc_loss": means[0],
                   **({"action_anchor_loss": means[1]} if action_anchored else {}),
                   "steps": steps, "samples": steps * batch, "wall_s": wall, "samples_per_s": steps * batch / wall}
            _check_finite(row)
            _finish_epoch(history, row, progress)
    model.train()
    return history
