"""IfO's configuration (App. C.4): the context translation model trained on DTW-matched state
pairs of same-task demos, and the DDPG adaptation with the tracking reward. Plain data."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from xrobot.errors import XRobotError
from xrobot.methods.rl.configuration_rl import LearnedMapOptions, RLOptions

__all__ = ["IfOConfig"]


@dataclass
class IfOConfig(RLOptions, LearnedMapOptions):
    """IfO + DDPG: encoders ``f`` (source) and ``g`` (target) into one feature space and decoders
    back, trained so that DTW-matched states of two same-task demos get the same feature and each
    translates into the other; then RL tracking the target task's source demos in that space."""

    ARCHITECTURE = ("feature_dim", "hidden", "actor_hidden")

    METHOD: ClassVar[str] = "ifo"

    pairs_per_task: int | None = None
    """Random demo pairs (one per domain, same task) matched by DTW per proxy task (default: as many
    as the domain with fewer demos of the task has)."""
    feature_dim: int = 64
    """Size of the shared feature space."""
    hidden: tuple[int, ...] = (256, 256)
    """Hidden layers of each encoder and decoder."""
    feature_weight: float = 1.0
    """Weight of ``||f(s_x) - g(s_y)||^2`` on matched pairs (the invariance term)."""
    translation_weight: float = 1.0
    """Weight of the translation terms ``||dec_y(f(s_x)) - s_y||^2`` and its mirror."""
    reconstruction_weight: float = 1.0
    """Weight of each domain's autoencoder term ``||dec_x(f(s_x)) - s_x||^2`` (keeps f, g from collapsing)."""
    epochs: int = 20
    """Passes over the matched pairs."""
    lr: float = 1e-3
    """Adam learning rate of the translation model."""
    batch_size: int = 256
    """Matched pairs per gradient step."""

    def validate(self) -> "IfOConfig":
        from xrobot.core.sampling import check_epoch_bounds

        self.validate_rl()
        for name in ("feature_dim", "epochs", "batch_size"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise XRobotError(f"{name} must be a positive integer, got {v!r}")
        if self.pairs_per_task is not None and (not isinstance(self.pairs_per_task, int) or self.pairs_per_task < 1):
            raise XRobotError(f"pairs_per_task must be None or a positive integer, got {self.pairs_per_task!r}")
        if not all(isinstance(v, int) and v >= 1 for v in self.hidden):
            raise XRobotError(f"hidden must be a tuple of positive integers, got {self.hidden!r}")
        for name in ("feature_weight", "translation_weight", "reconstruction_weight"):
            if not getattr(self, name) >= 0:
                raise XRobotError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if not self.lr > 0:
            raise XRobotError(f"lr must be > 0, got {self.lr!r}")
        check_epoch_bounds(self.min_steps_per_epoch, self.max_steps_per_epoch)
        return self

