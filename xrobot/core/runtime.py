"""The process-wide choices, each made in exactly one place (the seed, the device, torch's threads), and
the one way to freeze modules during a step, to take an optimiser step and to turn a task id into
a batch of them."""

from __future__ import annotations

import contextlib
import random
from typing import Iterator

import numpy as np
import torch
from torch import nn

from xrobot.errors import XRobotError, bad_choice

__all__ = ["seed_everything", "resolve_device", "torch_threads", "frozen", "record_epoch", "gradient_step",
           "optimizer_step", "task_batch"]


def seed_everything(seed: int) -> None:
    """Seed Python's, NumPy's and torch's (CPU and all CUDA devices) global generators.

    On CPU, seeding before building a model and calling :func:`~xrobot.methods.latent.training_latent.align` /
    :func:`~xrobot.methods.latent.training_latent.adapt` (which seed themselves from ``cfg.seed``) makes a run
    bit-identical for a fixed thread count. On CUDA runs are close but not bit-identical unless
    the caller also enables ``torch.use_deterministic_algorithms`` (we do not flip that global
    switch here: it slows or breaks unrelated code in the same process).
    """
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool):
        raise XRobotError(f"seed must be an integer, got {seed!r}")
    random.seed(int(seed))
    np.random.seed(int(seed) % 2**32)
    torch.manual_seed(int(seed))  # also seeds every CUDA device


def resolve_device(device: str | torch.device = "auto") -> torch.device:
    """``"auto"`` -> cuda when available else cpu; ``"cuda"`` without a GPU is an error."""
    if isinstance(device, torch.device):
        device = str(device)
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device == "cpu":
        return torch.device("cpu")
    if device == "cuda" or device.startswith("cuda:"):
        if not torch.cuda.is_available():
            raise XRobotError(f"device {device!r} requested but no CUDA GPU is available; "
                              f"use 'cpu' or 'auto'")
        return torch.device(device)
    raise bad_choice("device", device, ("auto", "cpu", "cuda"))


@contextlib.contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """torch's CPU thread count set to ``n`` inside the block (None or 0: left as it is), restored
    after. Rollouts call the policy on one state (or a small batch) per simulator step: there more
    threads only spin against the simulator and, on a shared CPU, against the other jobs."""
    before = torch.get_num_threads()
    if n:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


@contextlib.contextmanager
def frozen(*modules: nn.Module) -> Iterator[None]:
    """``requires_grad=False`` on every parameter of ``modules`` inside the block, restored after.

    Gradients still flow *through* frozen modules to their inputs (what the encoder needs from the
    discriminator, and the policy from the decoder); only their own weights get no gradient.
    """
    params = [p for m in modules for p in m.parameters()]
    before = [p.requires_grad for p in params]
    for p in params:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p, flag in zip(params, before):
            p.requires_grad_(flag)


def record_epoch(history: dict[str, list], row: dict, progress=None) -> None:
    """Append an epoch's ``row`` (metric -> value) to a training ``history`` (metric -> per-epoch
    list) and hand it to ``progress`` (the pipeline's per-epoch callback), if given."""
    for key, value in row.items():
        history.setdefault(key, []).append(value)
    if progress is not None:
        progress(row)


def optimizer_step(optimizer, loss) -> None:
    """One optimiser step on ``loss`` (gradients cleared first), without reading the loss back
    (no device synchronisation)."""
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()


def gradient_step(optimizer, loss) -> float:
    """One optimiser step on ``loss`` (gradients cleared first); returns the loss as a float."""
    optimizer_step(optimizer, loss)
    return float(loss.detach())


def task_batch(k: int | torch.Tensor, n: int, num_tasks: int, device: torch.device) -> torch.Tensor:
    """Task ids of a batch of ``n``: tensor ``k`` as it is (moved to ``device``), or ``n`` copies of
    task ``k``, which must be one of ``range(num_tasks)``."""
    if isinstance(k, torch.Tensor):
        return k.to(device)
    if not 0 <= int(k) < num_tasks:
        raise bad_choice("task", k, range(num_tasks))
    return torch.full((n,), int(k), dtype=torch.long, device=device)
