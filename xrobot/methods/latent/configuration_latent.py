"""Hyper-parameters of the alignment method, with the paper's presets (App. C.3)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar

from xrobot.core.sampling import check_epoch_bounds
from xrobot.errors import XRobotError, bad_choice
from xrobot.options import config_from_dict, option, option_flag
from xrobot.options import config_differences  # re-exported: configs are compared where they are saved

__all__ = ["AlignConfig", "LatentOptions", "AnchorOptions", "config_differences", "ARCHITECTURE_FIELDS", "METHODS",
           "ACTIVATIONS", "ALIGN_LOSSES", "ADV_FORMS", "BC_REDUCTIONS", "LR_SCHEDULES", "DEVICES", "PRESETS"]

METHODS = ("ours", "ours-s")
ACTIVATIONS = ("relu", "mish")
ALIGN_LOSSES = ("adversarial", "mmd")
#: The encoder's adversarial terms (see :func:`~xrobot.methods.latent.losses.adversarial_loss`).
ADV_FORMS = ("confusion", "minimax", "probability")
#: How L_BC reduces an action's squared error over its dimensions (:func:`~xrobot.methods.latent.losses.bc_loss`).
BC_REDUCTIONS = ("mean", "sum")
#: The learning rate over a training phase (:func:`~xrobot.methods.latent.training_latent.scheduled_lr`).
LR_SCHEDULES = ("constant", "cosine")
DEVICES = ("auto", "cpu", "cuda")
PRESETS = ("paper", "maze-d", "maze-mr")
#: Fields that shape the networks: a model and the config it is trained and saved with must agree.
ARCHITECTURE_FIELDS = ("method", "hidden", "enc_layers", "policy_layers", "dec_layers",
                       "latent_dim", "latent_action_dim", "activation", "tanh_components", "disc_hidden", "disc_layers",
                       "task_conditioned_disc")


@dataclass
class LatentOptions:
    """The latent method's objective: the options of ``ours`` and ``ours-s`` that a run of any domain
    takes (flags of ``xrobot transfer`` and ``xrobot maze transfer``). Declared here once: the run
    configs inherit them and :class:`AlignConfig` trains with them."""

    align_loss: str = "adversarial"
    """The distribution-matching term: ``"adversarial"`` (eq. 2, the paper) or ``"mmd"`` (squared
    MMD between the domains' latents, multi-scale Gaussian kernel; see :mod:`xrobot.methods.latent.losses`).
    With ``"mmd"`` the discriminator is still trained on detached latents, so ``disc_accuracy``
    stays a diagnostic of alignment, but it gives the encoder no gradient."""

    adv_form: str = "confusion"
    """How the encoder fools the discriminator. ``"confusion"``: cross-entropy of q(.|z) to the
    uniform distribution, minimal exactly when H(D|z) is maximal (eq. 1); ``"minimax"``: eq. (2)
    literally, minimise E[log q(d|z)]; ``"probability"``: App. A's last line literally, minimise
    E[q(d|z)]. See :mod:`xrobot.methods.latent.losses` for why confusion is the default."""

    bc_reduction: str = "mean"
    """How L_BC reduces an action's squared error over its dimensions: ``"mean"`` or ``"sum"``
    (eq. (2)'s square of the action vector read as its squared norm; lambda then weighs the
    adversarial term against A times the mean)."""

    disc_grad_penalty: float = option(0.0, metavar="GAMMA")
    """Weight gamma of a zero-centred gradient penalty on the discriminator, gamma/2 *
    E||grad_z CE(q(.|z), d)||^2 (R1, Mescheder et al. 2018, for a domain classifier). 0 is the
    paper's objective. A positive value keeps q smooth, so the encoder's adversarial gradient
    cannot spike when q briefly separates the domains (docs/results-maze.md, "The adversarial game
    jumps; the R1 penalty steadies it")."""

    use_bc: bool = option(True, flag="--no-bc")
    """Train with the BC term; ``False`` is the adversarial-only ablation (paper Table 4)."""

    lr_schedule: str = option("constant", metavar="constant|cosine")
    """The learning rate over each training phase: ``constant`` (the paper's) or ``cosine`` (not in
    the paper), annealed from the learning rate towards zero over the phase's steps, so that the
    phase ends on a settled iterate rather than wherever its last full-rate steps left it. With
    ``--align-from`` only the adaptation trains, and only it follows the schedule."""


@dataclass
class AnchorOptions:
    """The latent method's anchors (not in the paper): options for a domain whose data carries
    anchor targets, features every domain measures alike (the robot domain's gripper position and
    its command or motion). Declared here once: the robot's run config inherits them."""

    anchor_weight: float = option(0.0, metavar="W")
    """Weight of the shared-coordinates anchor (not in the paper; 0 is the paper's objective). With
    ``w > 0``, every domain's data carries *anchor features*, measured alike in every domain (the
    robots' gripper position in the world frame, normalised by one shared map), and alignment adds
    ``w * mean_d ||z_d[:, :K] - anchor_d||^2``: the first ``K`` latent components are those
    features in every domain. Distribution matching alone leaves near-symmetries of the state
    distributions unresolved (``xrobot diagnose`` finds the target gripper's position read out of
    its latents off by centimetres); the anchor pins the coordinates they share. With
    ``tanh_components`` the latents lie in (-1, 1), so anchors should too."""

    action_anchor_weight: float = option(0.0, metavar="W")
    """Weight of the shared-action anchor (not in the paper; 0 is the paper's objective). With
    ``w > 0`` both phases add ``w * mean_d ||a_z_d[:, :K] - c_d||^2``: the first ``K``
    latent-action components are each sample's anchor target ``c_d``, so every decoder reads it
    where the common policy writes it. The targets are the data's ``action_anchors`` (a quantity
    every domain measures alike, on one shared scale: the robot's grip-site motion), or, without
    them, the actions themselves, which must then be the same kind of command, of one size, in
    every domain (the robots' OSC position deltas, in the world frame both controllers share,
    and the gripper command). The state anchor fixes where the target robot's
    latent *state* lies; what it leaves is each decoder's own reading of the latent action, learnt
    on its proxy tasks only (docs/results-osc.md, "The action anchor: a trade for ours-s")."""


@dataclass
class AlignConfig(LatentOptions, AnchorOptions):
    """Everything that defines a model and its two training phases.

    The defaults are the paper's Maze2D settings (App. C.3). A config is plain data: it is saved
    inside every checkpoint (:meth:`to_dict`) and rebuilt from it (:meth:`from_dict`). Its
    objective's options are declared in :class:`LatentOptions` and :class:`AnchorOptions`.
    """

    method: str = "ours"
    """``"ours"``: the decoder sees only the latent action; ``"ours-s"``: it also sees the raw
    (normalised) state of its domain, so domain-specific detail need not pass through ``z``."""

    lam: float = 0.5
    """Weight lambda of the alignment term in eq. (2) (the adversarial term, or MMD^2 with
    ``align_loss="mmd"``); 0 turns alignment into plain multi-domain BC."""

    hidden: int = 256
    """Units in every hidden layer of encoder, policy and decoder."""

    enc_layers: int = 3
    """Hidden layers of the state encoder phi (the first one is per-domain, see models.py)."""

    policy_layers: int = 5
    """Hidden layers of the common policy pi."""

    dec_layers: int = 3
    """Hidden layers of the action decoder psi^-1 (the first one is per-domain)."""

    latent_dim: int = 256
    """Size of the latent state z, and of the latent action a_z unless ``latent_action_dim`` is set."""

    latent_action_dim: int | None = None
    """Size of the latent action a_z, the common policy's output and the decoder's input (None: the
    latent state's size). A small one is a bottleneck: the decoder cannot read the task out of a
    wide latent action and must decode a compact command, such as the one a latent-action anchor
    writes into its first components."""

    activation: str = "relu"
    """Hidden-layer non-linearity: ``"relu"`` (Maze2D) or ``"mish"`` (Maze-D, Maze-MR)."""

    tanh_components: bool = False
    """Tanh on the last layer of encoder and policy too (the paper's Maze-D/MR variant). The
    decoder always ends in tanh, because actions live in [-1, 1]."""

    lr: float = 1e-4
    """Adam learning rate, used by all optimisers (model, discriminator, adaptation)."""

    batch_size: int = 256
    """Samples per optimisation step; in alignment split evenly over the domains."""

    align_epochs: int = 20
    """Epochs of the alignment phase (an epoch is one pass over the largest domain's data)."""

    adapt_epochs: int = 20
    """Epochs of the adaptation phase (passes over the source domain's target-task data)."""

    disc_hidden: int = 256
    """Units in each hidden layer of the domain discriminator q."""

    disc_layers: int = 2
    """Hidden layers of the discriminator. The paper does not give them; two layers of 256 units
    separate unaligned latents (its accuracy in a lam = 0 run) without overpowering the encoder."""

    task_conditioned_disc: bool = True
    """Align per task (paper B.3): feed the task id (one-hot) to the discriminator, and with
    ``align_loss="mmd"`` compute the MMD per task present in the batch and average."""

    seed: int = 0
    """Seed of weight initialisation (via seed_everything) and of batch sampling."""

    device: str = "auto"
    """``"auto"`` (cuda when available, else cpu), ``"cpu"`` or ``"cuda"``."""

    max_steps_per_epoch: int | None = None
    """Cap on optimisation steps per epoch (for smoke runs); ``None`` runs full epochs."""

    min_steps_per_epoch: int | None = None
    """Floor on optimisation steps per epoch, in both phases: an epoch over less data becomes
    several passes. ``None``: one pass, the paper's epoch. The paper's epochs run over several times
    the data of a CPU-scale run, so at that scale its epoch counts are far fewer gradient steps, and
    adaptation can sit on a loss plateau it leaves later (docs/results-maze.md, "The adaptation was stuck,
    not the alignment"). With ``max_steps_per_epoch`` equal, every epoch is that long."""

    _PRESETS: ClassVar[dict[str, dict[str, Any]]] = {
        "paper": {},
        # App. C.3: Maze-D keeps the Maze2D layer counts but widens to 512, Mish + Tanh components.
        "maze-d": dict(activation="mish", hidden=512, latent_dim=512, lr=2e-4, batch_size=512,
                       align_epochs=40, adapt_epochs=40, tanh_components=True),
        "maze-mr": dict(activation="mish", hidden=512, latent_dim=512, lr=2e-4, batch_size=512,
                        align_epochs=40, adapt_epochs=40, tanh_components=True,
                        enc_layers=4, policy_layers=6, dec_layers=4),
    }

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> "AlignConfig":
        """The named preset (``"paper"``, ``"maze-d"``, ``"maze-mr"``), with ``overrides`` applied."""
        if name not in cls._PRESETS:
            raise bad_choice("preset", name, PRESETS)
        return cls.from_dict({**cls._PRESETS[name], **overrides})

    @property
    def latent_action_size(self) -> int:
        """The latent action's size: ``latent_action_dim``, or ``latent_dim`` when that is None."""
        return self.latent_dim if self.latent_action_dim is None else self.latent_action_dim

    def validate(self) -> "AlignConfig":
        """Raise :class:`XRobotError` naming the first bad field; return ``self`` when all are valid."""
        for name, value, choices in (("method", self.method, METHODS),
                                     ("activation", self.activation, ACTIVATIONS),
                                     ("align_loss", self.align_loss, ALIGN_LOSSES),
                                     ("adv_form", self.adv_form, ADV_FORMS),
                                     ("bc_reduction", self.bc_reduction, BC_REDUCTIONS),
                                     ("lr_schedule", self.lr_schedule, LR_SCHEDULES),
                                     ("device", self.device, DEVICES)):
            if value not in choices:
                raise bad_choice(name, value, choices)
        for name in ("hidden", "enc_layers", "policy_layers", "dec_layers", "latent_dim",
                     "batch_size", "disc_hidden", "disc_layers"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise XRobotError(f"{name} must be a positive integer, got {value!r}")
        if self.latent_action_dim is not None and (not isinstance(self.latent_action_dim, int)
                                                   or isinstance(self.latent_action_dim, bool)
                                                   or self.latent_action_dim < 1):
            raise XRobotError(f"latent_action_dim must be a positive integer or None, got {self.latent_action_dim!r}")
        for name in ("align_epochs", "adapt_epochs"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise XRobotError(f"{name} must be a non-negative integer, got {value!r}")
        check_epoch_bounds(self.min_steps_per_epoch, self.max_steps_per_epoch)
        if not self.lam >= 0:  # also rejects NaN
            raise XRobotError(f"lam must be >= 0, got {self.lam!r}")
        if not (isinstance(self.disc_grad_penalty, (int, float)) and self.disc_grad_penalty >= 0):
            raise XRobotError(f"disc_grad_penalty must be a number >= 0, got {self.disc_grad_penalty!r}")
        for f in dataclasses.fields(AnchorOptions):  # named by their flags: the run configs share them
            weight = getattr(self, f.name)
            if not (isinstance(weight, (int, float)) and weight >= 0):
                raise XRobotError(f"{option_flag(f)} must be >= 0, got {weight!r} (AlignConfig.{f.name})")
        if not self.lr > 0:
            raise XRobotError(f"lr must be > 0, got {self.lr!r}")
        if not self.use_bc and self.lam == 0:
            raise XRobotError("use_bc=False with lam=0 leaves nothing to train; set lam > 0")
        return self

    def check_architecture(self, model_cfg: "AlignConfig") -> None:
        """Raise if ``self`` would describe a different network than ``model_cfg`` (the model's).

        Training fields (lr, epochs, lam, ...) may differ between phases; architecture fields may
        not: the checkpoint rebuilds the network from the config it stores.
        """
        diff = [f"{f}={getattr(self, f)!r} (model: {getattr(model_cfg, f)!r})"
                for f in ARCHITECTURE_FIELDS if getattr(self, f) != getattr(model_cfg, f)]
        if diff:
            raise XRobotError("config does not match the model's architecture: " + ", ".join(diff))

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict of every field."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "AlignConfig":
        """Inverse of :meth:`to_dict`; unknown keys are an error (a typo must not pass silently)."""
        return config_from_dict(cls, data)
