"""Throughput measurement: training samples/s next to the machine's raw float32 matmul rate.

Scripts print both side by side, so a slow run can be told apart from a slow machine:
``train_gflops / matmul_gflops`` is the fraction of the machine's dense-matmul rate that training
achieves (small MLPs at batch 256 are far from matmul-bound; expect well under 1).
"""

from __future__ import annotations

import time

import numpy as np
import torch
from torch import nn

from xrobot.align.config import AlignConfig
from xrobot.align.data import DomainData
from xrobot.align.models import LatentPolicyModel
from xrobot.align.runtime import resolve_device
from xrobot.align.train import align

__all__ = ["matmul_gflops", "training_flops_per_sample", "measure_throughput"]


def matmul_gflops(device: str | torch.device = "cpu", n: int = 1024, repeats: int = 10) -> float:
    """Measured float32 GFLOP/s of ``n x n`` matmuls on ``device`` (``2 n^3`` FLOPs each)."""
    dev = resolve_device(device)
    gen = torch.Generator(device="cpu").manual_seed(0)  # local generator: global RNG untouched
    a = torch.randn(n, n, generator=gen).to(dev)
    b = torch.randn(n, n, generator=gen).to(dev)
    for _ in range(2):  # warm-up: thread pool, allocator, cuBLAS handles
        a @ b
    _sync(dev)
    start = time.perf_counter()
    for _ in range(repeats):
        a @ b
    _sync(dev)
    return 2 * n**3 * repeats / (time.perf_counter() - start) / 1e9


def _sync(dev: torch.device) -> None:
    if dev.type == "cuda":
        torch.cuda.synchronize(dev)


def _macs(module: nn.Module, skip: tuple[nn.ModuleList, ...] = ()) -> int:
    """Multiply-accumulates per sample of the Linear layers of ``module`` outside ``skip``."""
    skipped = {id(p) for m in skip for p in m.parameters()}
    return sum(m.in_features * m.out_features for m in module.modules()
               if isinstance(m, nn.Linear) and id(m.weight) not in skipped)


def training_flops_per_sample(model: LatentPolicyModel) -> float:
    """Approximate FLOPs one alignment sample costs (Linear layers only, domains averaged).

    Forward + backward of a Linear layer is ~3 matmuls of its size (2 FLOPs per MAC each):
    6 x MACs. A sample passes encoder, policy and decoder once, and the discriminator twice
    (its own update, and the adversarial term of the model update).
    """
    def per_domain(ml: nn.ModuleList) -> float:
        return float(np.mean([m.in_features * m.out_features for m in ml]))

    enc = _macs(model.encoder, (model.encoder.inputs,)) + per_domain(model.encoder.inputs)
    dec = (_macs(model.decoder, (model.decoder.inputs, model.decoder.heads))
           + per_domain(model.decoder.inputs) + per_domain(model.decoder.heads))
    return 6.0 * (enc + _macs(model.policy_net) + dec + 2 * _macs(model.discriminator))


def measure_throughput(cfg: AlignConfig, state_dims: list[int], action_dims: list[int],
                       num_tasks: int, steps: int = 50) -> dict[str, float]:
    """Alignment samples/s of ``cfg``'s networks on random data (``2 x steps`` steps, 2nd timed).

    Returns ``samples_per_s``, ``flops_per_sample``, ``train_gflops`` and, measured on the same
    device right after, ``matmul_gflops``.
    """
    cfg = AlignConfig.from_dict({**cfg.to_dict(), "align_epochs": 2, "max_steps_per_epoch": steps})
    model = LatentPolicyModel(state_dims, action_dims, num_tasks, cfg)
    rng = np.random.default_rng(0)
    n = steps * max(1, cfg.batch_size // len(state_dims))
    domains = [DomainData(rng.normal(size=(n, s)), rng.uniform(-1, 1, size=(n, a)),
                          rng.integers(0, num_tasks, size=n), d)
               for d, (s, a) in enumerate(zip(state_dims, action_dims))]
    history = align(model, domains, cfg)
    rate = history["samples_per_s"][-1]  # the first epoch includes warm-up
    flops = training_flops_per_sample(model)
    return {"samples_per_s": rate, "flops_per_sample": flops, "train_gflops": rate * flops / 1e9,
            "matmul_gflops": matmul_gflops(cfg.device)}
