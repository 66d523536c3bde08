"""The reinforcement-learning options the paper's RL-adapted baselines share (CCA, IfO: DDPG for
200k environment steps; XIRL: SAC for 800k at learning rate 3e-4; App. C.4), declared once and
inherited by each method's config."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

from xrobot.errors import XRobotError, bad_choice
from xrobot.options import config_from_dict

__all__ = ["LearnedMapOptions", "RLOptions", "RL_ALGORITHMS"]

RL_ALGORITHMS = ("ddpg", "sac")


@dataclass
class RLOptions:
    """Adaptation by RL in the target domain (stable-baselines3), with the method's own reward."""

    rl_algorithm: str = "ddpg"
    """``ddpg`` (CCA, IfO; App. C.4) or ``sac`` (XIRL, as in its paper)."""
    env_steps: int = 200_000
    """Environment steps of the RL phase (App. C.4: 200k for DDPG, 800k for XIRL's SAC)."""
    rl_lr: float = 1e-3
    """Learning rate of actor and critic (stable-baselines3's DDPG default; XIRL: 3e-4)."""
    rl_batch_size: int = 256
    """Transitions per gradient step."""
    buffer_size: int = 1_000_000
    """Replay buffer capacity (never more than ``env_steps`` is allocated)."""
    learning_starts: int = 1000
    """Random-action steps before learning starts (at most half of ``env_steps``)."""
    gamma: float = 0.99
    """Discount factor."""
    tau: float = 0.005
    """Polyak coefficient of the target networks."""
    action_noise: float = 0.1
    """Std of DDPG's Gaussian exploration noise on actions in [-1, 1] (SAC explores by its entropy)."""
    actor_hidden: tuple[int, ...] = (400, 300)
    """Hidden layers of actor and critic (stable-baselines3's DDPG default; its SAC's is 256, 256)."""
    log_every: int = 2000
    """Environment steps between two points of the learning curve (and progress lines)."""
    save_every: int = 10_000
    """Environment steps between two saves of the RL state (an interrupted run resumes from it)."""
    curve_window: int = 20
    """Last finished episodes over which a curve point's success rate and return are averaged."""

    ARCHITECTURE: ClassVar[tuple[str, ...]] = ("actor_hidden",)
    """Fields that shape the networks: a model and the config it is saved with must agree."""

    def check_architecture(self, other: "RLOptions") -> None:
        """Raise if ``self`` describes a different network than ``other`` (the model's config)."""
        if any(getattr(self, f) != getattr(other, f) for f in self.ARCHITECTURE):
            raise XRobotError(f"config does not match the model's architecture ({', '.join(self.ARCHITECTURE)})")

    def to_dict(self) -> dict:
        """Plain JSON-able dict of every field (tuples as lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict):
        """Inverse of :meth:`to_dict`; unknown keys are an error naming the valid fields."""
        return config_from_dict(cls, data)

    def __post_init__(self) -> None:
        # tuples of layer sizes come back from JSON as lists
        for name in ("actor_hidden", "hidden"):
            if isinstance(getattr(self, name, None), list):
                setattr(self, name, tuple(getattr(self, name)))

    def validate_rl(self) -> None:
        """Raise :class:`XRobotError` naming the first bad RL field."""
        if self.rl_algorithm not in RL_ALGORITHMS:
            raise bad_choice("rl_algorithm", self.rl_algorithm, RL_ALGORITHMS)
        for name in ("env_steps", "rl_batch_size", "buffer_size", "log_every", "save_every", "curve_window"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise XRobotError(f"{name} must be a positive integer, got {value!r}")
        if not isinstance(self.learning_starts, int) or self.learning_starts < 0:
            raise XRobotError(f"learning_starts must be a non-negative integer, got {self.learning_starts!r}")
        for name, low, high in (("rl_lr", 0.0, None), ("gamma", 0.0, 1.0), ("tau", 0.0, 1.0)):
            value = getattr(self, name)
            if not (value > low and (high is None or value <= high)):
                raise XRobotError(f"{name} must be in ({low}, {high if high is not None else 'inf'}], got {value!r}")
        if not self.action_noise >= 0:
            raise XRobotError(f"action_noise must be >= 0, got {self.action_noise!r}")
        if not self.actor_hidden or not all(isinstance(v, int) and v >= 1 for v in self.actor_hidden):
            raise XRobotError(f"actor_hidden must be a tuple of positive integers, got {self.actor_hidden!r}")


@dataclass
class LearnedMapOptions:
    """The training of a baseline's learned map before its RL (IfO's translation model, XIRL's
    embedding): step bounds per epoch, seed and device."""

    max_steps_per_epoch: int | None = None
    """Cap on the map's gradient steps per epoch (quick runs)."""
    min_steps_per_epoch: int | None = None
    """Floor on the map's gradient steps per epoch."""
    seed: int = 0
    """Seed of the pair draw, the networks and the RL."""
    device: str = "auto"
    """Where the map trains (RL runs on the CPU)."""
