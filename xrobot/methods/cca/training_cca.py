"""CCA's alignment (App. C.4): each domain's proxy-task trajectories padded to one length and
concatenated into one sequence sorted by task id (shuffled within a task), the two sequences
paired step by step, and sklearn's CCA fitted on the pairs."""

from __future__ import annotations

import numpy as np

from xrobot.errors import XRobotError

__all__ = ["paired_sequences", "fit_cca", "affine_of"]


def _pad(states: np.ndarray, length: int) -> np.ndarray:
    """``states`` padded to ``length`` steps with its last state (the trajectory stays at its end)."""
    return np.concatenate([states, np.repeat(states[-1:], length - len(states), 0)])


def paired_sequences(src: list[tuple[np.ndarray, int]], tgt: list[tuple[np.ndarray, int]],
                     rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Both domains' trajectories ``(states, task)`` as two row-aligned sequences: per task (in id
    order) as many trajectories of each domain as the domain with fewer has, in a random order
    within the task, each padded to the longest trajectory of both domains, then concatenated.
    Row ``i`` of one is paired with row ``i`` of the other."""
    length = max(len(s) for s, _ in src + tgt)
    xs, ys = [], []
    for task in sorted({k for _, k in src} & {k for _, k in tgt}):
        a = [s for s, k in src if k == task]
        b = [s for s, k in tgt if k == task]
        n = min(len(a), len(b))
        for i, j in zip(rng.permutation(len(a))[:n], rng.permutation(len(b))[:n]):
            xs.append(_pad(a[i], length))
            ys.append(_pad(b[j], length))
    if not xs:
        raise XRobotError("CCA needs trajectories of at least one task that both domains share")
    return np.concatenate(xs), np.concatenate(ys)


def affine_of(transform, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """``(W, b)`` with ``transform(x) = x W + b`` for an affine ``transform`` of ``dim`` features
    (read off at 0 and the unit vectors: sklearn's transform is centring, scaling, rotation)."""
    b = transform(np.zeros((1, dim)))[0]
    w = transform(np.eye(dim)) - b
    return w.astype(np.float32), b.astype(np.float32)


def fit_cca(x: np.ndarray, y: np.ndarray, components: int, max_rows: int, max_iter: int,
            rng: np.random.Generator) -> tuple[list[tuple[np.ndarray, np.ndarray]], dict]:
    """sklearn CCA on the paired rows (at most ``max_rows``, drawn with their pairs); returns each
    domain's affine map into the canonical space and a record with the canonical correlations."""
    from xrobot.methods.rl.training_rl import require

    cross = require("sklearn.cross_decomposition", "cca")
    if len(x) > max_rows:
        keep = np.sort(rng.choice(len(x), max_rows, replace=False))
        x, y = x[keep], y[keep]
    # constant features (a padded-still velocity column is not one, but a sensor always 0 is) carry
    # nothing and make sklearn's scaling divide by zero: a tiny jitter keeps them harmless
    x = x + 1e-6 * rng.standard_normal(x.shape)
    y = y + 1e-6 * rng.standard_normal(y.shape)
    cca = cross.CCA(n_components=components, max_iter=max_iter)
    cca.fit(x, y)
    maps = [affine_of(lambda a: cca.transform(a), x.shape[1]),
            affine_of(lambda b: cca.transform(np.zeros((len(b), x.shape[1])), b)[1], y.shape[1])]
    # sklearn's scores have unit-norm weights, not unit variance: standardise each canonical
    # variate on the fitted rows (classical CCA's), so that f(s_x) and g(s_y) share one scale and
    # the tracking reward's distance means the same in both
    for d, rows in enumerate((x, y)):
        w, b = maps[d]
        scores = rows @ w + b
        mu, sd = scores.mean(0), scores.std(0) + 1e-8
        maps[d] = ((w / sd).astype(np.float32), ((b - mu) / sd).astype(np.float32))
    u, v = x @ maps[0][0] + maps[0][1], y @ maps[1][0] + maps[1][1]
    corr = [float(np.corrcoef(u[:, i], v[:, i])[0, 1]) for i in range(components)]
    return maps, {"rows": int(len(x)), "components": components, "canonical_correlations": corr,
                  "paired_feature_mse": float(np.mean((u - v) ** 2))}
