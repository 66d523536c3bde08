"""CCA's model: one affine map per domain into the canonical space (``f`` for the source, ``g``
for the target, App. C.4), stored as buffers, and the RL actor of the target domain."""

from __future__ import annotations

import torch

from xrobot.methods.rl.modeling_rl import LoadedTracking, TrackingModel

__all__ = ["CCAModel", "LoadedCCA", "CCA_KIND", "n_components"]

CCA_KIND = "xrobot.methods.cca"


def n_components(state_dims: list[int], components: int | None) -> int:
    """The canonical space's size: ``components``, at most the smaller state size."""
    return min(min(state_dims), components or min(state_dims))


class CCAModel(TrackingModel):
    """``encode(s, d) = s W_d + b_d`` on normalised states; ``W_d``, ``b_d`` are sklearn CCA's
    centring, scaling and rotation folded into one affine map (set by :meth:`set_maps`)."""

    def __init__(self, state_dims: list[int], action_dims: list[int], num_tasks: int, cfg):
        super().__init__(state_dims, action_dims, num_tasks, cfg)
        n = n_components(state_dims, cfg.components)
        for d, dim in enumerate(state_dims):
            self.register_buffer(f"weight{d}", torch.zeros(dim, n))
            self.register_buffer(f"bias{d}", torch.zeros(n))

    def set_maps(self, maps: list[tuple]) -> None:
        """``[(W_source, b_source), (W_target, b_target)]`` as arrays."""
        for d, (w, b) in enumerate(maps):
            getattr(self, f"weight{d}").copy_(torch.as_tensor(w, dtype=torch.float32))
            getattr(self, f"bias{d}").copy_(torch.as_tensor(b, dtype=torch.float32))

    def encode(self, s: torch.Tensor, domain: int) -> torch.Tensor:
        return s @ getattr(self, f"weight{int(domain)}") + getattr(self, f"bias{int(domain)}")


class LoadedCCA(LoadedTracking):
    kind = CCA_KIND
