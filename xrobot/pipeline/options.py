"""The options every transfer run has, whatever its domain, each declared once.

A domain's run config (``xrobot.arm.transfer.TransferConfig``, ``maze.transfer.MazeTransferConfig``)
inherits :class:`TrainingOptions` and :class:`RunOptions`, the option classes of the methods it
offers (a method's objective is declared in its own configuration, e.g.
:class:`xrobot.methods.latent.configuration_latent.LatentOptions`) and adds its own fields; where its
default differs (the maze's method is ``ours``), it redeclares the field with the new default and
keeps the docstring written here. The CLI is generated from the fields (:mod:`xrobot.options`).
:class:`EvaluationOptions` are those of an evaluation, which each domain's evaluation config and
re-evaluation command (``xrobot evaluate``, ``xrobot maze evaluate``) inherit.
"""

from __future__ import annotations

from dataclasses import dataclass

from xrobot.options import option

__all__ = ["TrainingOptions", "RunOptions", "EvaluationOptions", "TRAINING_OPTIONS"]


@dataclass
class TrainingOptions:
    """What every method trains with: its name, the alignment term's weight and its budget (each
    method's own objective is declared in its configuration)."""

    method: str = "ours-s"
    """``ours`` (the decoder sees the latent action), ``ours-s`` (the decoder also sees the state) or
    ``gama`` (the GAMA baseline: direct state and action maps between the domains) or, on the robot,
    ``shared-features`` (a calibration baseline: BC on the grip site's position and the gripper's
    opening, run on the target robot with no alignment) or ``retarget`` (kinematic retargeting under
    joint control, a calibration row: the source robot's BC drives a shadow of it kept in step
    with the target robot by IK) or, on the maze, the paper's other
    baselines: ``cca``, ``ifo`` (adapted by DDPG in the target domain), ``xirl`` (SAC; setting O)
    and ``cond`` (a Transformer conditioned on the target task's source demo; zero-shot)."""
    lam: float = 0.5
    """Weight lambda of the alignment term (the adversarial one, or MMD^2 with ``--align-loss mmd``;
    paper: 0.5)."""
    tanh_latents: bool = False
    """End the encoder and the common policy in tanh, so latent states and actions are bounded
    (the paper's Maze-D/MR architecture; those presets have it already)."""
    task_conditioned_disc: bool = option(True, flag="--no-task-conditioning")
    """Condition the discriminator (or the MMD) on the task id (paper B.3); ``--no-task-conditioning``
    is Table 5's "w/o task" column."""
    preset: str | None = "paper"
    """Model and optimiser preset of :meth:`xrobot.methods.latent.AlignConfig.preset`: ``paper`` (Maze2D),
    ``maze-d`` or ``maze-mr``."""
    align_epochs: int | None = None
    """Alignment epochs (default: the preset's)."""
    adapt_epochs: int | None = None
    """Adaptation epochs (default: the preset's)."""
    max_steps_per_epoch: int | None = option(None, metavar="N")
    """At most N gradient steps per epoch, both phases (quick runs)."""
    min_steps_per_epoch: int | None = option(None, metavar="N")
    """At least N gradient steps per epoch, both phases: an epoch over small data becomes several
    passes (default one pass, the paper's epoch)."""
    lr: float | None = None
    """Learning rate of every optimiser (default: the preset's; GAMA's own for ``gama``)."""
    batch_size: int | None = None
    """Samples per gradient step (default: the preset's; GAMA's own for ``gama``)."""
    width: int | None = None
    """Hidden width and latent size of the networks (default: the preset's)."""
    latent_action_dim: int | None = option(None, metavar="K")
    """Size of the latent action, the common policy's output (default: the latent size). A small
    one (such as 4, a latent-action anchor's size) keeps the decoder from reading the task out of a
    wide latent action."""


#: The fields of :class:`TrainingOptions`: what a method may accept or refuse.
TRAINING_OPTIONS = tuple(TrainingOptions.__dataclass_fields__)



@dataclass
class EvaluationOptions:
    """How a policy is evaluated, in any domain: episodes, their seed, videos, progress."""

    episodes: int = 50
    """Rollouts to run (episodes)."""
    seed: int = 0
    """Seed of the episodes' initial states (a stream separate from the demonstrations')."""
    video: int | None = option(None, metavar="N")
    """Videos of the first N episodes (default: every episode; 0: none)."""
    progress: bool | str = True
    """Show progress: a bar on a terminal, a line every few episodes otherwise."""

@dataclass
class RunOptions:
    """What a run does around training: its data, its evaluation, where it writes."""

    seed: int = 0
    """Seed of training and of the evaluation episodes."""
    demos: int | None = 600
    """Demonstrations per task per domain used for training (collected when the files have fewer)."""
    episodes: int = 50
    """Zero-shot evaluation episodes on the target domain."""
    source_episodes: int | None = option(0, metavar="N")
    """Also evaluate the adapted policy on the source domain's target task for N episodes, as a
    reference that tells imitation quality from transfer quality (0: skip)."""
    video: int | None = option(None, metavar="N")
    """Record the first N zero-shot evaluation episodes (default all; 0 none)."""
    out: str | None = option(None, metavar="RUN_DIR")
    """Run directory (default: under ``runs/``, named by the run's options)."""
    device: str = "auto"
    """Training device: ``auto`` (CUDA when present), ``cpu`` or ``cuda``."""
    data_dir: str = "data"
    """Where the demo files live (and are collected into)."""
    threads: int | None = 1
    """torch CPU threads: one, where the simulator shares the cores with training."""
    align_from: str | None = option(None, metavar="RUN_DIR")
    """Reuse this run directory's alignment (its ``aligned.pt``) instead of aligning: only adapt,
    evaluate and report. The domains, method, model and data must be the alignment's, and the
    target task one it did not align on."""
    recipe: str | None = option(None, cli=False)
    """The recipe whose values this run took (``--recipe``; None: the field defaults and the options
    given). The CLI always names one: ``default`` unless told otherwise."""
    recipe_overrides: list[str] | None = option(None, cli=False)
    """The recipe's options that this run was given other values for (a record, set by the CLI)."""
    overwrite: bool = False
    """Replace the run in ``--out`` if it was made with other options, or rerun it if it is complete
    (without it such a run is refused, or, if complete with these options, reported as it is)."""
    progress: bool = True
    """Show progress: bars on a terminal, a line per epoch in a log."""
