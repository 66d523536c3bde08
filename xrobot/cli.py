"""The ``xrobot`` command: parses, validates, calls the modules that do the work."""

from __future__ import annotations

import argparse
import os
import signal
import sys

from xrobot.errors import XRobotError
from xrobot.interrupt import terminate_as_interrupt

__all__ = ["main", "build_parser", "CommandParser"]


def _setup_runtime() -> None:
    # Headless off-screen rendering; EGL works on CPU with Mesa's software driver.
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")


def _add_collect(sub) -> None:
    p = sub.add_parser("collect", help="collect scripted expert demonstrations for one robot",
                       description="Collect successful scripted-expert Block Lifting demonstrations "
                                   "into one HDF5 file (robomimic layout). Rerun to resume.")
    p.add_argument("--robot", required=True, help="robosuite robot, e.g. Sawyer, UR5e, Panda")
    p.add_argument("--tasks", default="0-8", help="task ids (block positions): '0-8', '0,4,8' (default 0-8)")
    p.add_argument("--episodes", type=int, default=600, help="kept demos per task (default 600)")
    p.add_argument("--controller", default="osc", help="osc (4-D eef delta) or joint (joint deltas)")
    p.add_argument("--workers", type=int, default=1, help="parallel worker processes (default 1)")
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    p.add_argument("--out", default=None, help="output file (default data/<robot>_<controller>.hdf5)")
    p.add_argument("--video", type=int, default=0, metavar="N", help="videos of the first N demos")
    p.add_argument("--horizon", type=int, default=None, help="episode step limit (default per controller)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_collect)


def _cmd_collect(args) -> int:
    from xrobot.demos.collect import CollectConfig, collect

    cfg = CollectConfig(robot=args.robot, tasks=args.tasks, episodes=args.episodes,
                        controller=args.controller, workers=args.workers, seed=args.seed,
                        out=args.out, video=args.video, horizon=args.horizon,
                        progress=not args.no_progress)
    result = collect(cfg)
    print(result.summary())
    return 130 if result.interrupted else 0


#: ``--quick``: small values for a first run (the README's first command), chosen by measurement
#: (scripts/RESULTS.md, "The quick run"); explicit flags override them.
QUICK = {"demos": 30, "align_epochs": 30, "adapt_epochs": 20, "max_steps_per_epoch": 150,
         "min_steps_per_epoch": 30, "episodes": 10, "video": 1}


def add_run_flags(p, quick: dict, recipes: dict) -> None:
    """The flags of a transfer command that are not config fields: ``--recipe``, ``--quick`` and
    ``--no-video``."""
    p.add_argument("--recipe", default="default", metavar="NAME",
                   help="a named bundle of options, overridden by the flags given: "
                        + "; ".join(f"{r.name}: {r.summary}" for r in recipes.values()) + " (default default)")
    p.add_argument("--quick", action="store_true",
                   help="small values for a first run: " + ", ".join(f"{k}={v}" for k, v in quick.items()))
    p.add_argument("--no-video", action="store_true", help="record no video (as --video 0)")


def run_config(args, config_cls, quick: dict, recipes: dict):
    """A transfer command's config: the field defaults, then the recipe's values, then ``--quick``'s,
    then the flags the user typed."""
    from xrobot.options import given_options
    from xrobot.pipeline.recipes import apply_recipe

    given = given_options(args, config_cls)
    if args.no_video:
        given["video"] = 0
    return apply_recipe(config_cls, recipes, args.recipe, given, quick if args.quick else None)


def _add_transfer(sub) -> None:
    from xrobot.options import add_options
    from xrobot.recipes import RECIPES
    from xrobot.transfer import TransferConfig

    p = sub.add_parser("transfer", help="align, adapt and evaluate zero-shot on the target robot",
                       description="Zero-shot transfer of one Block Lifting task from --src to --tgt: "
                                   "collects missing demos, aligns on the eight proxy tasks of both "
                                   "robots, adapts on the source robot's target-task demos, evaluates "
                                   "on the target robot, writes a run directory with a report.")
    add_options(p, TransferConfig)
    add_run_flags(p, QUICK, RECIPES)
    p.set_defaults(func=_cmd_transfer)


def _cmd_transfer(args) -> int:
    from xrobot import transfer
    from xrobot.recipes import RECIPES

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
    from xrobot.transfer import evaluate_run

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
                                   "task (xrobot.evaluate.diagnose). Writes RUN_DIR/diagnosis.json.")
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR")
    p.add_argument("--demos", type=int, default=100, help="demos per task and robot to read (default 100)")
    p.add_argument("--steps", type=int, default=2000, help="probe training steps (default 2000)")
    p.add_argument("--data-dir", default=None, help="demo files' directory (default: the run's)")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_cmd_diagnose)


def _cmd_diagnose(args) -> int:
    from xrobot.evaluate.diagnose import DIAGNOSIS_FILE, NEAR_CUBE, diagnose_run, summary_row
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


class CommandParser(argparse.ArgumentParser):
    """argparse with xrobot's error form: one line naming the command and the bad value, exit 2
    (argparse's own prints the whole usage first). Sub-command parsers inherit it."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _add_outcomes(sub) -> None:
    p = sub.add_parser("outcomes", help="how the evaluated episodes of some runs ended",
                       description="One row per evaluation of the runs (their own and every re-evaluation): "
                                   "outcome counts and how close the failures came (xrobot.report.outcomes).")
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR")
    p.add_argument("--out", default=None, help="also write the table here (markdown)")
    p.set_defaults(func=_cmd_outcomes)


def print_table(text: str, out: str | None) -> None:
    """Print a markdown table, and write it to ``out`` too when given."""
    from pathlib import Path

    from xrobot.safeio import check_out_path, write_text_atomic

    if out:  # checked before the table is printed: a bad --out is refused in one line
        check_out_path("--out", out, directory=False)
    print(text)
    if out:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(out, text.rstrip("\n") + "\n")


def _cmd_outcomes(args) -> int:
    from xrobot.report.outcomes import outcome_tables

    print_table(outcome_tables(args.run_dirs), args.out)
    return 0


def build_parser() -> argparse.ArgumentParser:
    from xrobot import __version__

    parser = CommandParser(prog="xrobot", description="Zero-shot cross-robot policy transfer.")
    parser.add_argument("--version", action="version", version=f"xrobot {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_collect(sub)
    _add_transfer(sub)
    _add_evaluate(sub)
    _add_diagnose(sub)
    _add_outcomes(sub)
    from xrobot.export.cli import add_export_command

    add_export_command(sub)
    # the only place xrobot imports maze (DESIGN.md's dependency rule): its commands, and its
    # tables registered beside the robot's
    import maze.tables  # noqa: F401
    from maze.cli import add_maze_commands
    from xrobot.table.cli import add_table_command

    add_table_command(sub)
    add_maze_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    _setup_runtime()
    # `kill` (SIGTERM) stops as cleanly as Ctrl-C: the current demo or epoch is abandoned, all
    # complete work is kept and the run says it is incomplete.
    signal.signal(signal.SIGTERM, terminate_as_interrupt)
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except XRobotError as e:
        print(f"xrobot {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        name = " ".join(filter(None, (args.command, getattr(args, "maze_command", None))))
        # collection keeps every complete demo; a transfer run continues after its last alignment epoch
        hint = "; rerun the same command to resume" if name.split()[-1] in ("collect", "transfer") else ""
        print(f"xrobot {name}: interrupted{hint}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
