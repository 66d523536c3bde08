"""XIRL's configuration (App. B.5 / C.4): the TCC state embedding and the SAC adaptation with the
embedding's goal-distance reward. Plain data, saved in checkpoints."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from xrobot.errors import XRobotError
from xrobot.methods.rl.configuration_rl import LearnedMapOptions, RLOptions

__all__ = ["XIRLConfig"]


@dataclass
class XIRLConfig(RLOptions, LearnedMapOptions):
    """XIRL: one embedding ``phi`` of both domains' states, learnt with temporal cycle consistency
    (TCC, classification loss) on same-task demo pairs; RL with ``r(s) = -||phi(s) - goal|| / kappa``."""

    ARCHITECTURE = ("embedding_dim", "hidden", "actor_hidden")

    METHOD: ClassVar[str] = "xirl"

    rl_algorithm: str = "sac"
    """SAC, as in XIRL's paper and App. C.4."""
    env_steps: int = 800_000
    """App. C.4: 800k environment steps."""
    rl_lr: float = 3e-4
    """App. C.4: learning rate 3e-4."""
    actor_hidden: tuple[int, ...] = (256, 256)
    """stable-baselines3's SAC default."""
    embedding_dim: int = 32
    """Size of the TCC embedding."""
    hidden: tuple[int, ...] = (256, 256)
    """Hidden layers of the embedding network (shared by both domains)."""
    frames: int = 32
    """Frames drawn (in time order) from each demo of a pair for one TCC term."""
    pairs: int = 8
    """Demo pairs per gradient step (one demo of each domain, same proxy task)."""
    temperature: float = 0.1
    """Softmax temperature of TCC's soft nearest neighbour and its cycle-back classification."""
    kappa_fraction: float = 0.1
    """kappa = this fraction of the mean embedding distance of the demos' first state from the goal
    (App. C.4: 10 %, of 1 / 10 / 100 % tried)."""
    epochs: int = 20
    """TCC epochs, each as many steps as the proxy demos make pairs (at least one)."""
    lr: float = 1e-4
    """Adam learning rate of the embedding."""

    def validate(self) -> "XIRLConfig":
        from xrobot.core.sampling import check_epoch_bounds

        self.validate_rl()
        for name in ("embedding_dim", "frames", "pairs", "epochs"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise XRobotError(f"{name} must be a positive integer, got {v!r}")
        if self.frames < 2:
            raise XRobotError(f"frames must be >= 2 (a cycle needs two frames to tell apart), got {self.frames}")
        for name in ("temperature", "kappa_fraction", "lr"):
            if not getattr(self, name) > 0:
                raise XRobotError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if not all(isinstance(v, int) and v >= 1 for v in self.hidden):
            raise XRobotError(f"hidden must be a tuple of positive integers, got {self.hidden!r}")
        check_epoch_bounds(self.min_steps_per_epoch, self.max_steps_per_epoch)
        return self

