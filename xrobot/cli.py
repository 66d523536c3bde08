"""The ``xrobot`` command: parses, validates, calls the modules that do the work."""

from __future__ import annotations

import argparse
import os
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


def build_parser() -> argparse.ArgumentParser:
    from xrobot import __version__

    parser = argparse.ArgumentParser(prog="xrobot", description="Zero-shot cross-robot policy transfer.")
    parser.add_argument("--version", action="version", version=f"xrobot {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_collect(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    _setup_runtime()
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except XRobotError as e:
        print(f"xrobot {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"xrobot {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
