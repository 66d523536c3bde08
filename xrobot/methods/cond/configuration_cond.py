"""Cond's configuration (Fig. 5, App. C.4): the Transformer demonstration-conditioned policy and
its training on the proxy tasks. Plain data, saved in checkpoints."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from xrobot.core.sampling import check_epoch_bounds
from xrobot.errors import XRobotError, bad_choice
from xrobot.options import config_from_dict

__all__ = ["CondConfig", "AGENT_DOMAINS", "ARCHITECTURE_FIELDS"]

AGENT_DOMAINS = ("both", "target")
ARCHITECTURE_FIELDS = ("width", "heads", "encoder_layers", "decoder_layers", "feedforward", "max_len")


@dataclass
class CondConfig:
    """A Transformer that reads a source-domain demonstration (states and actions; the encoder) and
    the agent's observation history (the decoder, causal) and outputs the agent's next action.
    Trained by BC on the proxy tasks only: it has no adaptation phase (Sec. 4.2)."""

    width: int = 256
    """Units of every layer (App. C.4: 256), the model size."""
    heads: int = 8
    """Attention heads per layer (App. C.4: 8)."""
    encoder_layers: int = 3
    """Encoder layers, over the demonstration (App. C.4: 3)."""
    decoder_layers: int = 3
    """Decoder layers, over the observation history (App. C.4: 3)."""
    feedforward: int = 256
    """Units of each layer's feed-forward block (App. C.4's "256 units" for every layer)."""
    dropout: float = 0.2
    """Dropout rate (App. C.4: 0.2)."""
    max_len: int = 250
    """Longest demonstration and observation history read (App. C.4: 250 on umaze, 400 on medium);
    longer ones are cut to their first (demo) or last (history) max_len steps."""
    epochs: int = 100
    """Passes over the agent's proxy-task trajectories (App. C.4: 100)."""
    lr: float = 1e-3
    """Adam learning rate (App. C.4: 1e-3)."""
    batch_size: int = 32
    """(demonstration, trajectory) pairs per gradient step (App. C.4: 32)."""
    agent_domains: str = "both"
    """Whose trajectories the policy imitates given a source demo of their task: ``both`` domains
    (source and target, alternate steps) or the ``target`` only."""
    max_steps_per_epoch: int | None = None
    """Cap on gradient steps per epoch (quick runs)."""
    min_steps_per_epoch: int | None = None
    """Floor on gradient steps per epoch."""
    seed: int = 0
    """Seed of the weights, the pair draw and the stored demonstrations."""
    device: str = "auto"
    """Training device: ``auto``, ``cpu`` or ``cuda``."""

    def validate(self) -> "CondConfig":
        for name in ("width", "heads", "encoder_layers", "decoder_layers", "feedforward", "max_len", "epochs",
                     "batch_size"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise XRobotError(f"{name} must be a positive integer, got {v!r}")
        if self.width % self.heads:
            raise XRobotError(f"width ({self.width}) must be a multiple of heads ({self.heads})")
        if not 0 <= self.dropout < 1:
            raise XRobotError(f"dropout must be in [0, 1), got {self.dropout!r}")
        if not self.lr > 0:
            raise XRobotError(f"lr must be > 0, got {self.lr!r}")
        if self.agent_domains not in AGENT_DOMAINS:
            raise bad_choice("agent_domains", self.agent_domains, AGENT_DOMAINS)
        check_epoch_bounds(self.min_steps_per_epoch, self.max_steps_per_epoch)
        return self

    def check_architecture(self, other: "CondConfig") -> None:
        diff = [f for f in ARCHITECTURE_FIELDS if getattr(self, f) != getattr(other, f)]
        if diff:
            raise XRobotError(f"config does not match the model's architecture ({', '.join(diff)})")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "CondConfig":
        return config_from_dict(cls, data)
