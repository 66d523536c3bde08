"""The robot domain's commands: ``xrobot collect``, ``transfer``, ``evaluate``, ``diagnose`` and
``outcomes``. :func:`add_commands` is this domain's entry point (``xrobot.domains`` in
``pyproject.toml``): the ``xrobot`` command calls it, and it registers the domain's tables."""

from __future__ import annotations

import xrobot.arm.tables  # noqa: F401  (the domain's tables register on import)
from xrobot.cli import add_run_flags, print_table, run_config
from xrobot.options import add_options, given_options

__all__ = ["add_commands", "QUICK"]


def add_commands(sub) -> None:
    """Add the robot domain's commands to the ``xrobot`` sub-command parsers ``sub``."""
    _add_collect(sub)
    _add_transfer(sub)
    _add_evaluate(sub)
    _add_diagnose(sub)
    _add_outcomes(sub)


def _add_collect(sub) -> None:
    from xrobot.arm.collect import CollectConfig

    p = sub.add_parser("collect", help="collect scripted expert demonstrations for one robot",
                       description="Collect successful scripted-expert Block Lifting demonstrations "
                                   "into one HDF5 file (robomimic layout). Rerun to resume.")
    add_options(p, CollectConfig)
    p.set_defaults(func=_cmd_collect)


def _cmd_collect(args) -> int:
    from xrobot.arm.collect import CollectConfig, collect

    result = collect(CollectConfig(**given_options(args, CollectConfig)))
    print(result.summary())
    return 130 if result.interrupted else 0


#: ``--quick``: small values for a first run (the README's first command), chosen by measurement
#: (docs/results-performance.md, "The quick run"); explicit flags override them.
QUICK = {"demos": 30, "align_epochs": 30, "adapt_epochs": 20, "max_steps_per_epoch": 150,
         "min_steps_per_epoch": 30, "episodes": 10, "video": 1}


def _add_transfer(sub) -> None:
    from xrobot.arm.recipes import RECIPES
    from xrobot.arm.transfer import TransferConfig

    p = sub.add_parser("transfer", help="align, adapt and evaluate zero-shot on the target robot",
                       description="Zero-shot transfer of one Block Lifting task from --src to --tgt: "
                                   "collects missing demos, aligns on the eight proxy tasks of both "
                                   "robots, adapts on the source robot's target-task demos, evaluates "
                                   "on the target robot, writes a run directory with a report.")
    add_options(p, TransferConfig)
    add_run_flags(p, QUICK, RECIPES)
    p.set_defaults(func=_cmd_transfer)


def _cmd_transfer(args) -> int:
    from xrobot.arm import transfer
    from xrobot.arm.recipes import RECIPES

    cfg = run_config(args, transfer.TransferConfig, QUICK, RECIPES)
    metrics = transfer.run_transfer(cfg)
    print(transfer.summary_text(metrics))
    print(f"run directory: {cfg.out}  (report: {cfg.out}/report.html)")
    return 0


def _add_evaluate(sub) -> None:
    p = sub.add_parser("evaluate", help="re-evaluate a run directory's checkpoint",
                       description="Evaluate a transfer run from its directory alone.")
    p.add_argument("run_dir")
    p.add_argument("--robot", default=None, help="robot to run on (default: the run's target robot)")
    p.add_argument("--task", type=int, default=None, help="task id (default: the run's target task)")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--video", type=int, default=None, metavar="N", help="videos of the first N episodes (default all)")
    p.add_argument("--no-video", action="store_true")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_cmd_evaluate)


def _cmd_evaluate(args) -> int:
    from xrobot.report import outcome_text
    from xrobot.arm.transfer import evaluate_run

    res = evaluate_run(args.run_dir, robot=args.robot, task=args.task, episodes=args.episodes,
                       video=0 if args.no_video else args.video, seed=args.seed,
                       progress=not args.no_progress)
    print(f"{res.robot} task {res.task_id}: success rate {res.success_rate:.3f} over "
          f"{len(res.stable)} stable episodes ({res.num_unstable} unstable) in {res.seconds:.1f} s; "
          f"episodes: {outcome_text(res.outcomes)}")
    return 0


def _add_diagnose(sub) -> None:
    p = sub.add_parser("diagnose", help="offline: where a run's latent space puts the target gripper",
                       description="Fit a probe from the source robot's latent states to its gripper "
                                   "position, read it on the target robot's latents (the gripper belief), "
                                   "and compare the adapted policy's actions with the expert's on the target "
                                   "task (xrobot.arm.diagnose). Writes RUN_DIR/diagnosis.json.")
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR")
    p.add_argument("--demos", type=int, default=100, help="demos per task and robot to read (default 100)")
    p.add_argument("--steps", type=int, default=2000, help="probe training steps (default 2000)")
    p.add_argument("--data-dir", default=None, help="demo files' directory (default: the run's)")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_cmd_diagnose)


def _cmd_diagnose(args) -> int:
    from xrobot.arm.diagnose import DIAGNOSIS_FILE, NEAR_CUBE, diagnose_run, summary_row
    from xrobot.report import RunDir
    from xrobot.safeio import read_json

    fmt = lambda v, sign="+": "-" if v is None else " ".join(f"{x:{sign}.1f}" for x in v)
    print("| run | zero-shot success | target belief bias x y z (cm) | its RMSE (cm) | source floor RMSE "
          "(cm) | target action bias, first 3 components (OSC: x y z; joint: joints 1-3) |")
    print("|---|---|---|---|---|---|")
    for run_dir in args.run_dirs:
        diag = diagnose_run(run_dir, demos=args.demos, seed=args.seed, steps=args.steps,
                            data_dir=args.data_dir)
        metrics = RunDir(run_dir).metrics
        rate = read_json(metrics, what="metrics.json").get("success_rate") if metrics.exists() else None
        row = summary_row(diag, rate)
        act = row["target_action_bias"]
        print(f"| {run_dir} | {'-' if rate is None else f'{rate:.2f}'} | {fmt(row['target_belief_bias_cm'])} | "
              f"{fmt(row['target_belief_rmse_cm'], '')} | {fmt(row['source_belief_rmse_cm'], '')} | "
              f"{'-' if act is None else ' '.join(f'{x:+.3f}' for x in act)} |", flush=True)
    print(f"near the cube (< {100 * NEAR_CUBE:.0f} cm) on the target task; each run's {DIAGNOSIS_FILE} has all tasks")
    return 0


def _add_outcomes(sub) -> None:
    p = sub.add_parser("outcomes", help="how the evaluated episodes of some runs ended",
                       description="One row per evaluation of the runs (their own and every re-evaluation): "
                                   "outcome counts and how close the failures came (xrobot.report.outcomes).")
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR")
    p.add_argument("--out", default=None, help="also write the table here (markdown)")
    p.set_defaults(func=_cmd_outcomes)


def _cmd_outcomes(args) -> int:
    from xrobot.report.outcomes import outcome_tables

    print_table(outcome_tables(args.run_dirs), args.out)
    return 0
