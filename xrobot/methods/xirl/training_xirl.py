"""XIRL's embedding training (TCC on same-task demo pairs across the domains) and its reward
(App. C.4): ``r(s) = -||phi(s) - mean_i phi(s_{T_i})|| / kappa`` over the source's target-task
demos ``i``, with kappa a fraction of the mean distance of their first states from that goal."""

from __future__ import annotations

import time

import numpy as np
import torch

from xrobot.core.runtime import gradient_step, record_epoch
from xrobot.errors import XRobotError
from xrobot.methods.xirl.modeling_xirl import tcc_loss

__all__ = ["train_tcc", "goal_reward", "sample_frames"]


def sample_frames(length: int, frames: int, rng: np.random.Generator) -> np.ndarray:
    """``frames`` time indices of a demo of ``length`` steps, sorted (with repeats if it is shorter)."""
    return np.sort(rng.choice(length, frames, replace=length < frames))


def train_tcc(model, src: list[tuple[np.ndarray, int]], tgt: list[tuple[np.ndarray, int]], cfg,
              progress=None) -> dict:
    """Adam on :func:`tcc_loss` of ``cfg.pairs`` same-task pairs (a source and a target demo) per
    step, ``cfg.frames`` frames each; an epoch is as many steps as the demos make pairs."""
    from xrobot.core.sampling import steps_per_epoch

    tasks = sorted({k for _, k in src} & {k for _, k in tgt})
    if not tasks:
        raise XRobotError("XIRL needs demos of at least one task that both domains share")
    by_task = {k: ([s for s, j in src if j == k], [s for s, j in tgt if j == k]) for k in tasks}
    rng = np.random.default_rng([cfg.seed, 3])
    device = model.device
    opt = torch.optim.Adam(model.phi.parameters(), lr=cfg.lr)
    steps = steps_per_epoch(min(len(src), len(tgt)), cfg.pairs, cfg.max_steps_per_epoch, cfg.min_steps_per_epoch)
    history: dict[str, list] = {}
    model.train()
    for epoch in range(1, cfg.epochs + 1):
        start, total = time.perf_counter(), 0.0
        for _ in range(steps):
            u, v = [], []
            for k in rng.choice(tasks, cfg.pairs):
                a, b = by_task[k]
                sa, sb = a[rng.integers(len(a))], b[rng.integers(len(b))]
                u.append(sa[sample_frames(len(sa), cfg.frames, rng)])
                v.append(sb[sample_frames(len(sb), cfg.frames, rng)])
            eu = model.encode(torch.as_tensor(np.stack(u), device=device), 0)
            ev = model.encode(torch.as_tensor(np.stack(v), device=device), 1)
            loss = tcc_loss(eu, ev, cfg.temperature)
            total += gradient_step(opt, loss)
        row = {"tcc_loss": total / steps, "epoch": epoch, "epochs": cfg.epochs, "steps": steps,
               "wall_s": time.perf_counter() - start}
        record_epoch(history, row, progress)
    model.eval()
    return history


def goal_reward(encode, demos: list[np.ndarray], kappa_fraction: float):
    """The reward ``r(s, t)`` (``t`` unused) from the source's target-task demos' states, with
    ``encode`` the embedding on numpy states; ``.goal`` and ``.kappa`` are attached."""
    goal = np.mean([encode(s[-1]) for s in demos], axis=0)
    start = np.mean([np.linalg.norm(encode(s[0]) - goal) for s in demos])
    kappa = max(float(kappa_fraction * start), 1e-8)

    def reward(s: np.ndarray, t: int) -> float:
        return float(-np.linalg.norm(encode(s) - goal) / kappa)

    reward.goal, reward.kappa = goal, kappa  # type: ignore[attr-defined]
    return reward
