"""Throughput measurement: training samples/s next to the machine's raw float32 matmul rate.

Scripts print both side by side, so a slow run can be told apart from a slow machine:
``train_gflops / matmul_gflops`` is the fraction of the machine's dense-matmul rate (``n = 1024``
square float32 matmuls, same device, same thread count) that training achieves.

How the FLOPs of a training step are counted
--------------------------------------------
From the model's layer shapes only (``nn.Linear.in_features x out_features`` = multiply-accumulates
per row, 2 FLOPs each), for every *pass* of a batch through a network that the step runs
(:func:`step_passes`, which follows the steps of :func:`~xrobot.methods.latent.training_latent.align` and
:func:`~xrobot.methods.latent.training_latent.adapt`):

* **The convention** (``exact=False``, what ``train_gflops`` and every run's ``metrics.json``
  use): a pass that is back-propagated costs forward + backward = 3 x forward = ``6 x MACs`` per
  layer; a pass run without a graph (a term that is only measured) costs its forward,
  ``2 x MACs``. Alignment runs, per sample: the encoder (its own domain's input layer, the shared
  trunk), the common policy, the decoder (its domain's input layer and head, the shared trunk)
  and the discriminator twice: on the detached latents for its own update, and through the
  updated, frozen discriminator for the encoder's adversarial term (back-propagated only when
  that term is trained: ``lam > 0`` and ``align_loss="adversarial"``; otherwise a forward for the
  metric, on every ``train.UNTRAINED_TERM_EVERY``-th step). Each domain's own layers see its share
  of the batch, the shared trunks all of it in one pass, as the step runs them. The R1 penalty
  (``disc_grad_penalty > 0``) differentiates the discriminator's input gradient: that gradient is
  a second pass through the discriminator's layers, built and back-propagated, ``6 x MACs`` more. Adaptation runs the policy and, back-propagated to its input,
  the frozen decoder; the frozen encoder runs once per adaptation, not per step, and is not counted.
* **Exact** (``exact=True``): the matmuls that actually run. Backward is two matmuls per layer,
  the weight gradient and the input gradient, and autograd skips the weight gradients of frozen
  networks (the discriminator in the model update, the decoder in adaptation) and the input
  gradient of a layer whose input needs none (each pass's first layer over states or detached
  latents). The convention counts those too, so it is the larger of the two.

Not counted by either: the MMD term's ``N x N`` Gram matmul, the optimiser, activations and losses.
:func:`matmul_only_gflops` replays just the step's matmuls, at its shapes and in its order, with
nothing else around them: the rate the step would reach if everything but its matmuls were free.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import torch
from torch import nn

from xrobot.methods.latent.configuration_latent import AlignConfig
from xrobot.core.data import DomainData
from xrobot.methods.latent.modeling_latent import LatentPolicyModel
from xrobot.core.runtime import resolve_device
from xrobot.methods.latent.training_latent import adapt, align
from xrobot.errors import bad_choice

__all__ = ["matmul_gflops", "training_flops_per_sample", "measure_throughput", "step_passes", "Pass",
           "matmul_only_gflops"]

PHASES = ("align", "adapt")


def matmul_gflops(device: str | torch.device = "cpu", n: int = 1024, repeats: int = 10, rounds: int = 3) -> float:
    """Measured float32 GFLOP/s of ``n x n`` matmuls on ``device`` (``2 n^3`` FLOPs each): the
    fastest of ``rounds`` rounds of ``repeats``, so a moment of load on a shared machine lowers
    the reference rate (and flatters a ratio to it) less."""
    dev = resolve_device(device)
    gen = torch.Generator(device="cpu").manual_seed(0)  # local generator: global RNG untouched
    a = torch.randn(n, n, generator=gen).to(dev)
    b = torch.randn(n, n, generator=gen).to(dev)
    for _ in range(2):  # warm-up: thread pool, allocator, cuBLAS handles
        a @ b
    best = float("inf")
    for _ in range(rounds):
        _sync(dev)
        start = time.perf_counter()
        for _ in range(repeats):
            a @ b
        _sync(dev)
        best = min(best, time.perf_counter() - start)
    return 2 * n**3 * repeats / best / 1e9


def _sync(dev: torch.device) -> None:
    if dev.type == "cuda":
        torch.cuda.synchronize(dev)


@dataclasses.dataclass(frozen=True)
class Pass:
    """One trip of part of a step's batch through a network.

    ``layers``: ``(in_features, out_features)`` of each Linear layer, in order; ``share``: the
    fraction of the step's samples that make it (``1/D`` for a domain's own layers); ``backward``:
    gradients flow back through it; ``trains``: its weights get them; ``input_grad``: so does its
    input (else the first layer's input-gradient matmul is skipped); ``every``: it runs on every
    ``every``-th step only (a term measured, not trained: ``train.UNTRAINED_TERM_EVERY``).
    """

    name: str
    layers: tuple[tuple[int, int], ...]
    share: float = 1.0
    backward: bool = True
    trains: bool = True
    input_grad: bool = True
    every: int = 1

    def flops_per_sample(self, exact: bool = False) -> float:
        """FLOPs per sample of the step's batch, averaged over steps."""
        return self.flops_when_run(exact) / self.every

    def flops_when_run(self, exact: bool = False) -> float:
        """FLOPs per sample of the step's batch on a step that runs this pass."""
        macs = [i * o for i, o in self.layers]
        if not self.backward:
            return self.share * 2.0 * sum(macs)
        if not exact:
            return self.share * 6.0 * sum(macs)
        # forward, weight gradient if trained, input gradient where one is needed
        per_layer = [2 + 2 * self.trains + 2 * (k > 0 or self.input_grad) for k in range(len(macs))]
        return self.share * float(sum(c * m for c, m in zip(per_layer, macs)))


def _linears(*modules: nn.Module) -> tuple[tuple[int, int], ...]:
    return tuple((m.in_features, m.out_features) for mod in modules for m in mod.modules()
                 if isinstance(m, nn.Linear))


def step_passes(model: LatentPolicyModel, cfg: AlignConfig | None = None, phase: str = "align") -> list[Pass]:
    """The network passes one training step of ``phase`` runs (see the module docstring), as
    :func:`~xrobot.methods.latent.training_latent.align` and :func:`~xrobot.methods.latent.training_latent.adapt` run them: each
    domain's own layers on its share of the batch, the shared trunks on all of it at once."""
    from xrobot.methods.latent.training_latent import UNTRAINED_TERM_EVERY

    cfg = cfg or model.cfg
    enc, dec, disc = model.encoder, model.decoder, model.discriminator
    policy, D = _linears(model.policy_net), model.num_domains
    if phase == "adapt":  # z = phi(s) precomputed once; the policy trains through the frozen decoder
        return [Pass("policy", policy, input_grad=False),
                Pass("decoder (source domain 0)", _linears(dec.inputs[0], dec.trunk, dec.heads[0]), trains=False)]
    if phase != "align":
        raise bad_choice("phase", phase, PHASES)
    train_adv = cfg.lam > 0 and cfg.align_loss == "adversarial"
    penalty = cfg.disc_grad_penalty > 0
    action_anchored = cfg.action_anchor_weight > 0
    passes = [Pass(f"encoder input[{d}]", _linears(enc.inputs[d]), 1 / D, input_grad=False) for d in range(D)]
    passes.append(Pass("encoder trunk", _linears(enc.trunk)))
    passes.append(Pass("policy", policy, backward=cfg.use_bc or action_anchored))
    passes += [Pass(f"decoder input[{d}]", _linears(dec.inputs[d]), 1 / D, backward=cfg.use_bc) for d in range(D)]
    passes.append(Pass("decoder trunk", _linears(dec.trunk), backward=cfg.use_bc))
    passes += [Pass(f"decoder head[{d}]", _linears(dec.heads[d]), 1 / D, backward=cfg.use_bc) for d in range(D)]
    passes.append(Pass("discriminator (own update)", _linears(disc), input_grad=penalty))
    if penalty:  # the input gradient, built with a graph and differentiated: a second pass
        passes.append(Pass("discriminator (R1 input gradient)", _linears(disc)))
    passes.append(Pass("discriminator (adversarial term)", _linears(disc), backward=train_adv, trains=False,
                       every=1 if train_adv else UNTRAINED_TERM_EVERY))
    return passes


def training_flops_per_sample(model: LatentPolicyModel, cfg: AlignConfig | None = None, phase: str = "align",
                              exact: bool = False) -> float:
    """FLOPs one training sample of ``phase`` costs, from the layer shapes of :func:`step_passes`
    (``cfg``: the training options, default the model's; ``exact``: see the module docstring)."""
    return sum(p.flops_per_sample(exact) for p in step_passes(model, cfg, phase))


def matmul_only_gflops(model: LatentPolicyModel, cfg: AlignConfig | None = None, phase: str = "align",
                       batch: int | None = None, repeats: int = 16, rounds: int = 3) -> float:
    """GFLOP/s (exact FLOPs) of the step's matmuls alone: every forward, weight-gradient and
    input-gradient matmul of :func:`step_passes` at the step's shapes, in order, on fresh random
    operands on the model's device, nothing else in between (no autograd, activation, loss or
    optimiser), the fastest of ``rounds`` rounds of ``repeats`` steps. The ceiling a step of these
    shapes can reach."""
    cfg = cfg or model.cfg
    dev = model.device
    batch = batch or cfg.batch_size
    gen = torch.Generator(device="cpu").manual_seed(0)
    ops = []  # (matmul, FLOPs, every)
    for p in step_passes(model, cfg, phase):
        rows = max(1, round(batch * p.share))
        x = [torch.randn(rows, i, generator=gen).to(dev) for i, _ in p.layers]
        w = [torch.randn(o, i, generator=gen).to(dev) for i, o in p.layers]
        b = [torch.randn(o, generator=gen).to(dev) for _, o in p.layers]
        g = [torch.randn(rows, o, generator=gen).to(dev) for _, o in p.layers]
        for k, (i, o) in enumerate(p.layers):
            ops.append((lambda k=k, x=x, w=w, b=b: torch.addmm(b[k], x[k], w[k].t()), 2.0 * rows * i * o, p.every))
        if p.backward:
            for k in reversed(range(len(p.layers))):
                i, o = p.layers[k]
                if p.trains:
                    ops.append((lambda k=k, g=g, x=x: g[k].t() @ x[k], 2.0 * rows * i * o, p.every))
                if k > 0 or p.input_grad:
                    ops.append((lambda k=k, g=g, w=w: g[k] @ w[k], 2.0 * rows * i * o, p.every))
    for op, _, _ in ops:  # warm-up
        op()
    flops = sum(op_flops for step in range(repeats) for _, op_flops, every in ops if step % every == 0)
    best = float("inf")
    for _ in range(rounds):
        _sync(dev)
        start = time.perf_counter()
        for step in range(repeats):
            for op, _, every in ops:
                if step % every == 0:
                    op()
        _sync(dev)
        best = min(best, time.perf_counter() - start)
    return flops / best / 1e9


def _random_domains(cfg: AlignConfig, state_dims: list[int], action_dims: list[int], num_tasks: int,
                    steps: int) -> list[DomainData]:
    """Random data of the right sizes, ``steps`` batches per domain (with anchors if ``cfg`` needs them)."""
    rng = np.random.default_rng(0)
    n = steps * max(1, cfg.batch_size // len(state_dims))
    k = 3 if cfg.anchor_weight > 0 else None
    return [DomainData(rng.normal(size=(n, s)), rng.uniform(-1, 1, size=(n, a)), rng.integers(0, num_tasks, size=n),
                       d, anchors=None if k is None else rng.normal(size=(n, k)))
            for d, (s, a) in enumerate(zip(state_dims, action_dims))]


def measure_throughput(cfg: AlignConfig, state_dims: list[int], action_dims: list[int],
                       num_tasks: int, steps: int = 50, epochs: int = 3) -> dict[str, float]:
    """Alignment and adaptation samples/s of ``cfg``'s networks on random data.

    ``epochs`` epochs of ``steps`` steps of each phase; the rate is the median over the epochs
    after the first (which includes warm-up). Returns ``samples_per_s``, ``flops_per_sample``,
    ``train_gflops`` (alignment, the convention's FLOPs), ``exact_train_gflops``, the same with an
    ``adapt_`` prefix for adaptation, and, measured on the same device right after,
    ``matmul_gflops`` and the alignment step's ``matmul_only_gflops`` (exact FLOPs).
    """
    cfg = AlignConfig.from_dict({**cfg.to_dict(), "align_epochs": epochs, "adapt_epochs": epochs,
                                 "max_steps_per_epoch": steps, "min_steps_per_epoch": steps})
    model = LatentPolicyModel(state_dims, action_dims, num_tasks, cfg)
    domains = _random_domains(cfg, state_dims, action_dims, num_tasks, steps)
    out: dict[str, float] = {}
    for phase, history in (("align", align(model, domains, cfg)), ("adapt", adapt(model, domains[0], cfg))):
        rate = float(np.median(history["samples_per_s"][1:] or history["samples_per_s"]))
        flops = training_flops_per_sample(model, cfg, phase)
        exact = training_flops_per_sample(model, cfg, phase, exact=True)
        prefix = "" if phase == "align" else "adapt_"
        out.update({f"{prefix}samples_per_s": rate, f"{prefix}flops_per_sample": flops,
                    f"{prefix}exact_flops_per_sample": exact, f"{prefix}train_gflops": rate * flops / 1e9,
                    f"{prefix}exact_train_gflops": rate * exact / 1e9})
    out["matmul_gflops"] = matmul_gflops(cfg.device)
    out["matmul_only_gflops"] = matmul_only_gflops(model, cfg)
    return out


#: top-level ops of the sampling step (gathers of the batch, index uploads)
_INDEXING = {"aten::index", "aten::index_select", "aten::to", "aten::_to_copy", "aten::copy_", "aten::unbind",
             "aten::select", "aten::from_numpy"}
_MATMULS = {"aten::mm", "aten::addmm", "aten::bmm"}


def profile_align_step(cfg: AlignConfig, state_dims: list[int], action_dims: list[int], num_tasks: int,
                       steps: int = 40) -> dict[str, float]:
    """Where an alignment step's time goes, in ms per step, from ``torch.profiler`` over one epoch of
    ``steps`` steps (after one unprofiled epoch of warm-up, also timed: ``unprofiled``).

    Categories: ``matmul (forward)``, ``matmul (backward)``, ``optimizer`` (Adam step and zero_grad),
    ``backward, other`` (activation and loss gradients, gradient accumulation), ``sampling and
    indexing`` (index upload, batch gathers), ``forward, other`` (activations, losses, MMD, metrics)
    and ``python and dispatch`` (wall time outside any op). The profiler adds its own overhead,
    mostly to the last two; ``profiled`` is the total under it.
    """
    from torch.profiler import ProfilerActivity, profile

    cfg = AlignConfig.from_dict({**cfg.to_dict(), "align_epochs": 1, "max_steps_per_epoch": steps,
                                 "min_steps_per_epoch": steps})
    model = LatentPolicyModel(state_dims, action_dims, num_tasks, cfg)
    domains = _random_domains(cfg, state_dims, action_dims, num_tasks, steps)
    unprofiled = align(model, domains, cfg)["wall_s"][0]
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        start = time.perf_counter()
        align(model, domains, cfg)
        wall = time.perf_counter() - start

    def matmul_us(event) -> float:
        own = event.self_cpu_time_total if event.name in _MATMULS else 0.0
        return own + sum(matmul_us(c) for c in event.cpu_children)

    out = dict.fromkeys(("matmul (forward)", "matmul (backward)", "optimizer", "backward, other",
                         "sampling and indexing", "forward, other"), 0.0)
    for event in prof.events():
        if event.cpu_parent is not None:
            continue
        total, mm = event.cpu_time_total, matmul_us(event)
        if event.name.startswith("Optimizer."):
            out["optimizer"] += total
        elif event.name.startswith("autograd::engine"):
            out["matmul (backward)"] += mm
            out["backward, other"] += total - mm
        elif event.name in _INDEXING:
            out["sampling and indexing"] += total
        else:
            out["matmul (forward)"] += mm
            out["forward, other"] += total - mm
    out = {key: us / 1e3 / steps for key, us in out.items()}
    out["python and dispatch"] = wall * 1e3 / steps - sum(out.values())
    out["profiled"] = wall * 1e3 / steps
    out["unprofiled"] = unprofiled * 1e3 / steps
    return out
