"""IfO's alignment (App. C.4): random same-task demo pairs (one per domain) matched step by step
by dynamic time warping (dtaidistance), then the translation model trained on the matched states."""

from __future__ import annotations

import time

import numpy as np
import torch

from xrobot.core.runtime import record_epoch
from xrobot.errors import XRobotError

__all__ = ["dtw_pairs", "matched_states", "train_translation"]


def dtw_pairs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``[P, 2]`` indices ``(i, j)`` of the DTW warping path between sequences ``a [N, F]`` and
    ``b [M, F]`` (Euclidean cost; dtaidistance's C implementation)."""
    from xrobot.methods.rl.training_rl import require

    dtw_ndim = require("dtaidistance.dtw_ndim", "ifo")
    path = dtw_ndim.warping_path(np.ascontiguousarray(a, np.float64), np.ascontiguousarray(b, np.float64),
                                 use_c=True)
    return np.asarray(path, dtype=np.int64).reshape(-1, 2)


def matched_states(src: list[tuple[np.ndarray, int]], tgt: list[tuple[np.ndarray, int]], rng: np.random.Generator,
                   pairs_per_task: int | None, compare=None) -> tuple[np.ndarray, np.ndarray, dict]:
    """Matched states ``(x [P, Sx], y [P, Sy])`` over random same-task demo pairs. DTW needs the
    two sequences in one space: ``compare(states, domain)`` gives it (default: the states
    themselves, which needs equal sizes; a setting with different sizes must pass one)."""
    xs, ys, n_pairs = [], [], 0
    for task in sorted({k for _, k in src} & {k for _, k in tgt}):
        a = [s for s, k in src if k == task]
        b = [s for s, k in tgt if k == task]
        n = min(len(a), len(b)) if pairs_per_task is None else pairs_per_task
        for _ in range(n):
            sa, sb = a[rng.integers(len(a))], b[rng.integers(len(b))]
            ca, cb = (sa, sb) if compare is None else (compare(sa, 0), compare(sb, 1))
            if ca.shape[1] != cb.shape[1]:
                raise XRobotError(f"DTW compares states of one size; the domains' are {ca.shape[1]} and {cb.shape[1]}")
            path = dtw_pairs(ca, cb)
            xs.append(sa[path[:, 0]])
            ys.append(sb[path[:, 1]])
            n_pairs += 1
    if not xs:
        raise XRobotError("IfO needs demos of at least one task that both domains share")
    return np.concatenate(xs), np.concatenate(ys), {"demo_pairs": n_pairs}


def train_translation(model, x: np.ndarray, y: np.ndarray, cfg, progress=None) -> dict:
    """Adam on ``feature_weight * feature + translation_weight * translation + reconstruction_weight
    * reconstruction`` (:meth:`IfOModel.losses`) over the matched pairs; per-epoch history."""
    from xrobot.core.sampling import IndexStream, steps_per_epoch

    device = model.device
    tx, ty = (torch.as_tensor(a, dtype=torch.float32, device=device) for a in (x, y))
    params = [p for n, p in model.named_parameters() if not n.startswith("actor.")]
    opt = torch.optim.Adam(params, lr=cfg.lr)
    batch = min(cfg.batch_size, len(x))
    stream = IndexStream(len(x), batch, np.random.default_rng([cfg.seed, 2]))
    steps = steps_per_epoch(len(x), batch, cfg.max_steps_per_epoch, cfg.min_steps_per_epoch)
    weights = {"feature_loss": cfg.feature_weight, "translation_loss": cfg.translation_weight,
               "reconstruction_loss": cfg.reconstruction_weight}
    history: dict[str, list] = {}
    model.train()
    for epoch in range(1, cfg.epochs + 1):
        start, sums = time.perf_counter(), None
        for _ in range(steps):
            i = torch.from_numpy(stream.next()).to(device)
            terms = model.losses(tx[i], ty[i])
            loss = sum(weights[k] * v for k, v in terms.items())
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            values = torch.stack([loss.detach()] + [v.detach() for v in terms.values()])
            sums = values if sums is None else sums + values
        row = dict(zip(("loss", *weights), (sums / steps).tolist()))
        row.update(epoch=epoch, epochs=cfg.epochs, steps=steps, wall_s=time.perf_counter() - start)
        record_epoch(history, row, progress)
    model.eval()
    return history
