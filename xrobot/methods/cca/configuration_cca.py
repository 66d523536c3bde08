"""CCA's configuration (App. C.4): the canonical correlation analysis of the proxy tasks'
trajectories and the DDPG adaptation with the tracking reward. Plain data, saved in checkpoints."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from xrobot.core.runtime import resolve_device
from xrobot.errors import XRobotError
from xrobot.methods.rl.configuration_rl import RLOptions

__all__ = ["CCAConfig"]


@dataclass
class CCAConfig(RLOptions):
    """CCA + DDPG: linear maps of both domains' states into one space where the proxy tasks'
    trajectories are maximally correlated, then RL tracking the target task's source demos there."""

    ARCHITECTURE = ("components", "actor_hidden")

    METHOD: ClassVar[str] = "cca"

    components: int | None = None
    """Canonical components (default: the smaller state size, the most CCA can find)."""
    max_rows: int = 200_000
    """At most this many paired time steps (rows) are fitted, drawn at random with their pairs kept
    (sklearn's CCA is iterative over all rows; 10k paper trajectories padded are ~3M)."""
    max_iter: int = 500
    """sklearn CCA's iterations per component."""
    seed: int = 0
    """Seed of the shuffle within each task, the row sample and the RL."""
    device: str = "auto"
    """Where the maps are evaluated (RL runs on the CPU)."""

    def validate(self) -> "CCAConfig":
        self.validate_rl()
        if self.components is not None and (not isinstance(self.components, int) or self.components < 1):
            raise XRobotError(f"components must be None or a positive integer, got {self.components!r}")
        for name in ("max_rows", "max_iter"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise XRobotError(f"{name} must be a positive integer, got {getattr(self, name)!r}")
        resolve_device(self.device) if self.device != "auto" else None
        return self

