"""2-D embeddings of latent states (exact t-SNE and PCA in numpy) and SVG scatter plots.

scikit-learn is not a dependency: for the few hundred points of the paper's Fig. 4 / 7 pictures an
exact O(N^2) t-SNE (van der Maaten & Hinton 2008: perplexity calibration by bisection, early
exaggeration 12 for 250 iterations, momentum 0.5 -> 0.8, delta-bar-delta gains) takes a second
or two, so we carry our own. ``embed(..., method="pca")`` is the cheap, deterministic alternative.
"""

from __future__ import annotations

import html
from typing import Sequence

import numpy as np

from xrobot.errors import bad_choice

__all__ = ["pca", "tsne", "embed", "svg_scatter", "EMBEDDINGS"]

EMBEDDINGS = ("tsne", "pca")


def pca(x: np.ndarray, dim: int = 2) -> np.ndarray:
    """Projection of the centred rows of ``x`` on their ``dim`` leading principal axes."""
    x = np.asarray(x, dtype=np.float64)
    x = x - x.mean(0)
    _, _, vt = np.linalg.svd(x, full_matrices=False)
    return x @ vt[:dim].T


def _sq_dists(x: np.ndarray) -> np.ndarray:
    s = (x * x).sum(1)
    return np.maximum(s[:, None] + s[None, :] - 2 * x @ x.T, 0.0)


def _affinities(d2: np.ndarray, perplexity: float, tol: float = 1e-5, steps: int = 60) -> np.ndarray:
    """Row-conditional Gaussian affinities with entropy log(perplexity), by bisection on beta."""
    n = len(d2)
    target = np.log(perplexity)
    p = np.zeros((n, n))
    for i in range(n):
        d = np.delete(d2[i], i)
        lo, hi, beta = 0.0, np.inf, 1.0
        for _ in range(steps):
            e = np.exp(-(d - d.min()) * beta)
            s = e.sum()
            h = np.log(s) + beta * ((d - d.min()) * e).sum() / s
            if abs(h - target) < tol:
                break
            if h > target:
                lo, beta = beta, beta * 2 if hi == np.inf else (beta + hi) / 2
            else:
                hi, beta = beta, (beta + lo) / 2
        p[i, np.arange(n) != i] = e / s
    return p


def tsne(x: np.ndarray, dim: int = 2, perplexity: float = 30.0, iters: int = 750,
         seed: int = 0, learning_rate: float = 200.0) -> np.ndarray:
    """Exact t-SNE of the rows of ``x`` (inputs are first reduced to 50 PCA dims)."""
    x = np.asarray(x, dtype=np.float64)
    n = len(x)
    if n < 4:
        return pca(x, dim) if n > 1 else np.zeros((n, dim))
    if x.shape[1] > 50:
        x = pca(x, 50)
    perplexity = min(perplexity, (n - 1) / 3)
    p = _affinities(_sq_dists(x), perplexity)
    p = np.maximum((p + p.T) / (2 * n), 1e-12)
    rng = np.random.default_rng(seed)
    y = rng.normal(0, 1e-4, size=(n, dim))
    vel, gains = np.zeros_like(y), np.ones_like(y)
    for it in range(iters):
        exag = 12.0 if it < 250 else 1.0
        num = 1.0 / (1.0 + _sq_dists(y))
        np.fill_diagonal(num, 0.0)
        q = np.maximum(num / num.sum(), 1e-12)
        pq = (exag * p - q) * num
        grad = 4.0 * ((np.diag(pq.sum(1)) - pq) @ y)
        momentum = 0.5 if it < 250 else 0.8
        gains = np.where(np.sign(grad) != np.sign(vel), gains + 0.2, gains * 0.8)
        gains = np.maximum(gains, 0.01)
        vel = momentum * vel - learning_rate * gains * grad
        y = y + vel
        y = y - y.mean(0)
    return y


def embed(x: np.ndarray, method: str = "tsne", seed: int = 0) -> np.ndarray:
    if method == "tsne":
        return tsne(x, seed=seed)
    if method == "pca":
        return pca(x)
    raise bad_choice("embedding", method, EMBEDDINGS)


def svg_scatter(panels: Sequence[dict], width: int = 360, height: int = 360) -> str:
    """Side-by-side scatter panels as one SVG.

    Each panel: ``{"title": str, "groups": [(label, color, points [N, 2])], "pairs": [(i, j)]}``
    where ``pairs`` index the concatenation of the groups' points and are drawn as black lines.
    """
    pad = 20
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width * len(panels)}" '
             f'height="{height + 30}" style="background:#fff">']
    for p_i, panel in enumerate(panels):
        x0 = p_i * width
        pts = np.concatenate([np.asarray(g[2], float).reshape(-1, 2) for g in panel["groups"]])
        lo, hi = pts.min(0), pts.max(0)
        span = np.maximum(hi - lo, 1e-9)
        scale = lambda q: (x0 + pad + (width - 2 * pad) * (q[0] - lo[0]) / span[0],
                           30 + pad + (height - 2 * pad) * (1 - (q[1] - lo[1]) / span[1]))
        parts.append(f'<rect x="{x0 + 2}" y="24" width="{width - 4}" height="{height + 4}" '
                     f'fill="none" stroke="#ddd"/>')
        parts.append(f'<text x="{x0 + width / 2}" y="16" text-anchor="middle" font-size="13">'
                     f'{html.escape(panel["title"])}</text>')
        for i, j in panel.get("pairs", ()):
            (ax, ay), (bx, by) = scale(pts[i]), scale(pts[j])
            parts.append(f'<line x1="{ax:.1f}" y1="{ay:.1f}" x2="{bx:.1f}" y2="{by:.1f}" '
                         f'stroke="#000" stroke-width="1"/>')
        for g_i, (label, color, gpts) in enumerate(panel["groups"]):
            for q in np.asarray(gpts, float).reshape(-1, 2):
                cx, cy = scale(q)
                parts.append(f'<circle cx="{cx:.1f}" cy="{cy:.1f}" r="2.5" fill="{color}" '
                             f'fill-opacity="0.6"/>')
            parts.append(f'<text x="{x0 + 8}" y="{44 + 14 * g_i}" font-size="11" fill="{color}">'
                         f'{html.escape(label)}</text>')
    parts.append("</svg>")
    return "".join(parts)
