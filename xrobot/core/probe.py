"""A latent probe: what a trained model's latent space says about a quantity it was never told.

Both domains' diagnoses (``xrobot diagnose``, ``xrobot maze diagnose``) fit one on the source
domain's latents and read it out of the target domain's: where the probe's reading is off, the two
domains' latents disagree about that quantity.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

__all__ = ["fit_latent_probe"]


def fit_latent_probe(z: np.ndarray, y: np.ndarray, rng: np.random.Generator, seed: int = 0,
                     steps: int = 1000, batch: int = 256, hidden: int = 256,
                     lr: float = 1e-3) -> Callable[[np.ndarray], np.ndarray]:
    """Fit an MLP ``z -> y`` (two hidden ReLU layers, Adam, squared error) and return its
    prediction function (numpy in, numpy out). Batches are drawn from ``rng``, weights seeded by
    ``seed``; ``y`` should be roughly unit-scaled (the caller normalises)."""
    import torch
    from torch import nn

    z_t = torch.as_tensor(np.ascontiguousarray(z, dtype=np.float32))
    y_t = torch.as_tensor(np.ascontiguousarray(y, dtype=np.float32))
    torch.manual_seed(seed)
    net = nn.Sequential(nn.Linear(z_t.shape[1], hidden), nn.ReLU(), nn.Linear(hidden, hidden),
                        nn.ReLU(), nn.Linear(hidden, y_t.shape[1]))
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    for _ in range(steps):
        i = torch.from_numpy(rng.integers(0, len(z_t), batch))
        loss = ((net(z_t[i]) - y_t[i]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()

    def predict(z_new: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return net(torch.as_tensor(np.ascontiguousarray(z_new, dtype=np.float32))).numpy()

    return predict
