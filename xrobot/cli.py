"""The ``xrobot`` command: parses, validates, calls the modules that do the work."""

from __future__ import annotations

import argparse
import os
import signal
import sys

from xrobot.errors import XRobotError

__all__ = ["main", "build_parser"]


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


QUICK = {"demos": 10, "align_epochs": 3, "adapt_epochs": 3, "max_steps_per_epoch": 150,
         "episodes": 5, "video": 2}


def _add_transfer(sub) -> None:
    from xrobot.transfer import METHODS

    p = sub.add_parser("transfer", help="align, adapt and evaluate zero-shot on the target robot",
                       description="Zero-shot transfer of one Block Lifting task from --src to --tgt: "
                                   "collects missing demos, aligns on the eight proxy tasks of both "
                                   "robots, adapts on the source robot's target-task demos, evaluates "
                                   "on the target robot, writes a run directory with a report.")
    p.add_argument("--src", default="Sawyer", help="source robot (default Sawyer)")
    p.add_argument("--tgt", default="UR5e", help="target robot (default UR5e)")
    p.add_argument("--target-task", type=int, default=4, help="task id 0-8 to transfer (default 4)")
    p.add_argument("--method", default="ours-s", help=f"one of {', '.join(METHODS)} (default ours-s)")
    p.add_argument("--lam", type=float, default=0.5, help="adversarial weight lambda (default 0.5)")
    p.add_argument("--demos", type=int, default=None, help="demos per task per robot (default 600)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--episodes", type=int, default=None, help="evaluation episodes (default 50)")
    p.add_argument("--video", type=int, default=None, metavar="N", help="videos of the first N episodes (default all)")
    p.add_argument("--no-video", action="store_true", help="record no video")
    p.add_argument("--source-episodes", type=int, default=0, metavar="N",
                   help="also evaluate on the source robot for N episodes, as a reference (default 0)")
    p.add_argument("--out", default=None, help="run directory (default runs/<name>)")
    p.add_argument("--device", default="auto", help="auto, cpu or cuda")
    p.add_argument("--controller", default="osc", help="osc or joint")
    p.add_argument("--data-dir", default="data", help="where demo files live (default data/)")
    p.add_argument("--workers", type=int, default=1, help="collection workers for missing demos")
    p.add_argument("--preset", default="paper", help="model/optimiser preset (default paper)")
    p.add_argument("--align-epochs", type=int, default=None)
    p.add_argument("--adapt-epochs", type=int, default=None)
    p.add_argument("--max-steps-per-epoch", type=int, default=None)
    p.add_argument("--min-steps-per-epoch", type=int, default=None, metavar="N",
                   help="at least N gradient steps per epoch, in both phases (several passes over "
                        "small data; default one pass, the paper's epoch)")
    p.add_argument("--lr", type=float, default=None, help="learning rate (default: the preset's, 1e-4)")
    p.add_argument("--no-task-conditioning", action="store_true", help="discriminator ignores the task id")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    p.add_argument("--align-loss", default="adversarial", help="adversarial (paper) or mmd")
    p.add_argument("--adv-form", default="confusion",
                   help="encoder's adversarial term: confusion (default) or minimax (eq. 2 verbatim)")
    p.add_argument("--disc-grad-penalty", type=float, default=0.0, metavar="GAMMA",
                   help="weight of an R1 gradient penalty on the discriminator (default 0, the paper's objective)")
    p.add_argument("--anchor-weight", type=float, default=0.0, metavar="W",
                   help="pull the first latent components to the gripper's world position in both robots "
                        "(not in the paper; default 0)")
    p.add_argument("--action-anchor-weight", type=float, default=0.0, metavar="W",
                   help="pull the first latent-action components to the robot's own command in both robots "
                        "(not in the paper; default 0)")
    p.add_argument("--no-bc", action="store_true", help="alignment without BC (adversarial only)")
    p.add_argument("--proxy-tasks", default=None, help="proxy tasks for alignment (default: all others)")
    p.add_argument("--align-from", default=None, metavar="RUN_DIR",
                   help="reuse RUN_DIR's alignment (its aligned.pt): only adapt, evaluate, report")
    p.add_argument("--quick", action="store_true",
                   help="small defaults for a first run: " + ", ".join(f"{k}={v}" for k, v in QUICK.items()))
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_cmd_transfer)


def _cmd_transfer(args) -> int:
    from xrobot.transfer import TransferConfig, run_transfer, summary_text

    base = dict(QUICK) if args.quick else {}
    given = {"demos": args.demos, "align_epochs": args.align_epochs, "adapt_epochs": args.adapt_epochs,
             "max_steps_per_epoch": args.max_steps_per_epoch,
             "min_steps_per_epoch": args.min_steps_per_epoch, "episodes": args.episodes, "lr": args.lr,
             "video": 0 if args.no_video else args.video}
    base.update({k: v for k, v in given.items() if v is not None})
    cfg = TransferConfig(src=args.src, tgt=args.tgt, target_task=args.target_task, method=args.method,
                         lam=args.lam, seed=args.seed, out=args.out, device=args.device,
                         controller=args.controller, data_dir=args.data_dir, workers=args.workers,
                         preset=args.preset, task_conditioned_disc=not args.no_task_conditioning,
                         threads=args.threads, align_loss=args.align_loss, adv_form=args.adv_form,
                         disc_grad_penalty=args.disc_grad_penalty, anchor_weight=args.anchor_weight,
                         action_anchor_weight=args.action_anchor_weight, use_bc=not args.no_bc,
                         proxy_tasks_used=args.proxy_tasks, align_from=args.align_from,
                         source_episodes=args.source_episodes,
                         progress=not args.no_progress, **base)
    if args.quick and args.out is None:  # keep quick runs apart from full runs of the same name
        cfg.validate()
        cfg.out = os.path.join(os.path.dirname(cfg.out), "quick_" + os.path.basename(cfg.out))
    metrics = run_transfer(cfg)
    print(summary_text(metrics))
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
    import json

    from xrobot.evaluate.diagnose import DIAGNOSIS_FILE, NEAR_CUBE, diagnose_run, summary_row
    from xrobot.report import RunDir

    fmt = lambda v, sign="+": "-" if v is None else " ".join(f"{x:{sign}.1f}" for x in v)
    print("| run | zero-shot success | target belief bias x y z (cm) | its RMSE (cm) | source floor RMSE "
          "(cm) | target action bias x y z |")
    print("|---|---|---|---|---|---|")
    for run_dir in args.run_dirs:
        diag = diagnose_run(run_dir, demos=args.demos, seed=args.seed, steps=args.steps,
                            data_dir=args.data_dir)
        metrics = RunDir(run_dir).metrics
        rate = json.loads(metrics.read_text()).get("success_rate") if metrics.exists() else None
        row = summary_row(diag, rate)
        act = row["target_action_bias"]
        print(f"| {run_dir} | {'-' if rate is None else f'{rate:.2f}'} | {fmt(row['target_belief_bias_cm'])} | "
              f"{fmt(row['target_belief_rmse_cm'], '')} | {fmt(row['source_belief_rmse_cm'], '')} | "
              f"{'-' if act is None else ' '.join(f'{x:+.3f}' for x in act)} |", flush=True)
    print(f"near the cube (< {100 * NEAR_CUBE:.0f} cm) on the target task; each run's {DIAGNOSIS_FILE} has all tasks")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from xrobot import __version__

    parser = argparse.ArgumentParser(prog="xrobot", description="Zero-shot cross-robot policy transfer.")
    parser.add_argument("--version", action="version", version=f"xrobot {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_collect(sub)
    _add_transfer(sub)
    _add_evaluate(sub)
    _add_diagnose(sub)
    # the only place xrobot imports maze (DESIGN.md's dependency rule)
    from maze.cli import add_maze_commands

    add_maze_commands(sub)
    return parser


def _terminate_as_interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    _setup_runtime()
    # `kill` (SIGTERM) stops as cleanly as Ctrl-C: the current demo or epoch is abandoned, all
    # complete work is kept and the run says it is incomplete.
    signal.signal(signal.SIGTERM, _terminate_as_interrupt)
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
