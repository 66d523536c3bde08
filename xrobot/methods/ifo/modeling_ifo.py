"""IfO's context translation model: encoders ``f`` (source) and ``g`` (target) into a shared
feature space, decoders back to each domain, and the RL actor of the target domain."""

from __future__ import annotations

import torch
from torch import nn

from xrobot.methods.rl.modeling_rl import LoadedTracking, TrackingModel, mlp

__all__ = ["IfOModel", "LoadedIfO", "IFO_KIND"]

IFO_KIND = "xrobot.methods.ifo"


class IfOModel(TrackingModel):
    """``encode(s, d)``: ``f`` or ``g``; ``decode(z, d)``: back to domain ``d``'s (normalised) states;
    ``translate(s_x)`` = ``decode(f(s_x), target)``: a source demo as the target would show it."""

    def __init__(self, state_dims: list[int], action_dims: list[int], num_tasks: int, cfg):
        super().__init__(state_dims, action_dims, num_tasks, cfg)
        hidden = tuple(cfg.hidden)
        self.encoders = nn.ModuleList([mlp(d, hidden, cfg.feature_dim) for d in state_dims])
        self.decoders = nn.ModuleList([mlp(cfg.feature_dim, hidden[::-1], d) for d in state_dims])

    def encode(self, s: torch.Tensor, domain: int) -> torch.Tensor:
        return self.encoders[int(domain)](s)

    def decode(self, z: torch.Tensor, domain: int) -> torch.Tensor:
        return self.decoders[int(domain)](z)

    def translate(self, s_x: torch.Tensor) -> torch.Tensor:
        return self.decode(self.encode(s_x, 0), 1)

    def losses(self, x: torch.Tensor, y: torch.Tensor) -> dict[str, torch.Tensor]:
        """The terms on matched pairs ``(x, y)``: feature, translation (both ways), reconstruction."""
        zx, zy = self.encode(x, 0), self.encode(y, 1)
        mse = lambda a, b: (a - b).pow(2).sum(-1).mean()
        return {"feature_loss": mse(zx, zy),
                "translation_loss": mse(self.decode(zx, 1), y) + mse(self.decode(zy, 0), x),
                "reconstruction_loss": mse(self.decode(zx, 0), x) + mse(self.decode(zy, 1), y)}


class LoadedIfO(LoadedTracking):
    kind = IFO_KIND
