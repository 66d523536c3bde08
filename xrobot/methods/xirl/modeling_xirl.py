"""XIRL's model: one embedding network ``phi`` for both domains' (normalised) states, the TCC
loss it is trained with, and the RL actor of the target domain."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from xrobot.methods.rl.modeling_rl import LoadedTracking, TrackingModel, mlp

__all__ = ["XIRLModel", "LoadedXIRL", "XIRL_KIND", "tcc_loss"]

XIRL_KIND = "xrobot.methods.xirl"


def _cycle(u: torch.Tensor, v: torch.Tensor, temperature: float) -> torch.Tensor:
    """Cycle-back classification from ``u [P, T, E]`` through ``v [P, T, E]``: each frame's soft
    nearest neighbour in ``v``, then cross-entropy of which frame of ``u`` that lands on."""
    alpha = torch.softmax(-torch.cdist(u, v).pow(2) / temperature, dim=-1)  # [P, T, T]
    nearest = alpha @ v                                                     # [P, T, E]
    logits = -torch.cdist(nearest, u).pow(2) / temperature                  # [P, T, T]
    labels = torch.arange(u.shape[1], device=u.device).expand(u.shape[0], -1)
    return F.cross_entropy(logits.reshape(-1, u.shape[1]), labels.reshape(-1))


def tcc_loss(u: torch.Tensor, v: torch.Tensor, temperature: float = 0.1) -> torch.Tensor:
    """TCC's classification loss (Dwibedi et al. 2019) of embedded frame sequences ``u``, ``v``
    ``[P, T, E]`` (pairs of demos of one task, frames in time order), both cycle directions."""
    return 0.5 * (_cycle(u, v, temperature) + _cycle(v, u, temperature))


class XIRLModel(TrackingModel):
    """``encode(s, d) = phi(s)`` for either domain (one network: the states must have one size)."""

    def __init__(self, state_dims: list[int], action_dims: list[int], num_tasks: int, cfg):
        super().__init__(state_dims, action_dims, num_tasks, cfg)
        self.phi = mlp(state_dims[0], tuple(cfg.hidden), cfg.embedding_dim)

    def encode(self, s: torch.Tensor, domain: int) -> torch.Tensor:
        return self.phi(s)


class LoadedXIRL(LoadedTracking):
    kind = XIRL_KIND
