"""GAMA's configuration: :class:`GamaConfig`, the hyper-parameters of its four phases (plain data,
saved in every checkpoint), and the constants its fields and the phases are checked against --
the domain ids, the phase names, the valid choices and the fields that shape the networks.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from xrobot.core.sampling import check_epoch_bounds
from xrobot.errors import XRobotError, bad_choice
from xrobot.options import config_from_dict

__all__ = ["GamaConfig", "SOURCE", "TARGET", "PHASES", "GEN_LOSSES", "ACTIVATIONS", "DEVICES",
           "ARCHITECTURE_FIELDS"]

#: Domain ids: GAMA maps between exactly two domains, source 0 and target 1 (as xrobot.arm.transfer).
SOURCE, TARGET = 0, 1
PHASES = ("dynamics", "policy", "align", "adapt")
GEN_LOSSES = ("nonsaturating", "minimax")
ACTIVATIONS = ("relu", "leaky_relu", "mish")
DEVICES = ("auto", "cpu", "cuda")
#: Fields that shape the networks; a checkpoint rebuilds the model from them.
ARCHITECTURE_FIELDS = ("map_hidden", "disc_hidden", "dyn_hidden", "policy_hidden", "activation",
                       "policy_activation", "task_conditioned_disc")


@dataclass
class GamaConfig:
    """Hyper-parameters of GAMA's four phases. Plain data: saved in every checkpoint."""

    lam: float = 0.5
    """Weight of the generator (adversarial) term: f and g minimise ``L_BC + lam * L_gen``.
    App. C.4: swept 0.01-10, 0.5 used. 0 = BC-only maps (the discriminator still trains, so its
    accuracy shows how far the fake transitions are from the source domain's)."""

    lr: float = 1e-4
    """Adam learning rate of every optimiser (dynamics, policy, maps, discriminator). App. C.4."""

    batch_size: int = 256
    """Samples per step; in the align phase split evenly between source and target."""

    dynamics_epochs: int = 20
    """Passes over the target transitions to fit T_y (before alignment, as in GAMA)."""

    policy_epochs: int = 20
    """Passes over the source proxy-task demos to fit pi_x by BC (before alignment)."""

    align_epochs: int = 20
    """Passes of the alignment phase (over the larger of source transitions / target samples)."""

    adapt_epochs: int = 20
    """Passes over the source domain's target-task demos to fine-tune pi_x."""

    map_hidden: tuple[int, ...] = (200, 200)
    """Hidden layers of the state map f and of the action map g (dail: [200, 200]); () = affine."""

    disc_hidden: tuple[int, ...] = (64, 64)
    """Hidden layers of the discriminator on (s, a, s') (dail: [64, 64])."""

    dyn_hidden: tuple[int, ...] = (64, 64, 64)
    """Hidden layers of the target dynamics model T_y (dail: [64, 64, 64])."""

    policy_hidden: tuple[int, ...] = (256, 256, 256, 256, 256)
    """Hidden layers of the source policy pi_x: the method's common policy (5 x 256, App. C.3)."""

    activation: str = "leaky_relu"
    """Non-linearity of maps, discriminator and dynamics model (dail: leaky ReLU, slope 0.2)."""

    policy_activation: str = "relu"
    """Non-linearity of the source policy (the method's Maze2D choice)."""

    task_conditioned_disc: bool = True
    """Append the task one-hot to the discriminator's input (paper B.3 / Table 5)."""

    gen_loss: str = "nonsaturating"
    """``"nonsaturating"``: f, g minimise ``-log D(fake)`` (dail code, default); ``"minimax"``:
    ``log(1 - D(fake))``, the GAMA paper's objective verbatim (saturates while D wins)."""

    seed: int = 0
    """Seed of weight initialisation and batch sampling; a fixed seed is bit-identical on CPU."""

    device: str = "auto"
    """``"auto"`` (cuda when available, else cpu), ``"cpu"`` or ``"cuda"``."""

    max_steps_per_epoch: int | None = None
    """Cap on optimisation steps per epoch in every phase (smoke runs); ``None`` = full epochs."""

    min_steps_per_epoch: int | None = None
    """Floor on optimisation steps per epoch in every phase (``xrobot.methods.latent.AlignConfig``'s)."""

    def __post_init__(self) -> None:
        # JSON turns tuples into lists; keep tuples so configs compare equal after a round trip.
        for name in ("map_hidden", "disc_hidden", "dyn_hidden", "policy_hidden"):
            value = getattr(self, name)
            if isinstance(value, list):
                setattr(self, name, tuple(value))

    def validate(self) -> "GamaConfig":
        """Raise :class:`XRobotError` naming the first bad field; return ``self`` when valid."""
        for name, value, choices in (("activation", self.activation, ACTIVATIONS),
                                     ("policy_activation", self.policy_activation, ACTIVATIONS),
                                     ("gen_loss", self.gen_loss, GEN_LOSSES),
                                     ("device", self.device, DEVICES)):
            if value not in choices:
                raise bad_choice(name, value, choices)
        for name in ("map_hidden", "disc_hidden", "dyn_hidden", "policy_hidden"):
            value = getattr(self, name)
            if not isinstance(value, tuple) or not all(
                    isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in value):
                raise XRobotError(f"{name} must be a tuple of positive integers, got {value!r}")
        if not isinstance(self.batch_size, int) or isinstance(self.batch_size, bool) \
                or self.batch_size < 2:
            raise XRobotError(f"batch_size must be an integer >= 2 (it is split over the two "
                              f"domains), got {self.batch_size!r}")
        for name in ("dynamics_epochs", "policy_epochs", "align_epochs", "adapt_epochs"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise XRobotError(f"{name} must be a non-negative integer, got {value!r}")
        check_epoch_bounds(self.min_steps_per_epoch, self.max_steps_per_epoch)
        if not self.lam >= 0:  # also rejects NaN
            raise XRobotError(f"lam must be >= 0, got {self.lam!r}")
        if not self.lr > 0:
            raise XRobotError(f"lr must be > 0, got {self.lr!r}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool):
            raise XRobotError(f"seed must be an integer, got {self.seed!r}")
        return self

    def check_architecture(self, model_cfg: "GamaConfig") -> None:
        """Raise if ``self`` describes a different network than ``model_cfg`` (the model's)."""
        diff = [f"{f}={getattr(self, f)!r} (model: {getattr(model_cfg, f)!r})"
                for f in ARCHITECTURE_FIELDS if getattr(self, f) != getattr(model_cfg, f)]
        if diff:
            raise XRobotError("config does not match the model's architecture: " + ", ".join(diff))

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict of every field (tuples as lists)."""
        return {k: list(v) if isinstance(v, tuple) else v
                for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "GamaConfig":
        """Inverse of :meth:`to_dict`; unknown keys are an error (a typo must not pass silently)."""
        return config_from_dict(cls, data)
