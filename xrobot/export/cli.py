"""``xrobot export``: the argparse sub-command (wired into ``xrobot.cli.build_parser``)."""

from __future__ import annotations

__all__ = ["add_export_command"]


def add_export_command(subparsers) -> None:
    """Add ``export DEMO_FILE --format lerobot --out DIR`` to ``subparsers``."""
    from xrobot.export import FORMATS, VIDEO_MODES
    from xrobot.export.lerobot import CODEBASE_VERSION

    p = subparsers.add_parser(
        "export", help="write a demo file as a dataset of another tool (LeRobot)",
        description=f"Write one demo file (robot or maze) as one LeRobot dataset, LeRobot's format "
                    f"{CODEBASE_VERSION}: parquet data, meta/info.json, episodes and tasks tables, xrobot's own "
                    f"meta/xrobot.json, and an "
                    f"mp4 per camera where the file has videos. The HDF5 file is not changed.")
    p.add_argument("demo_file", metavar="DEMO_FILE", help="an xrobot demo file (xrobot collect / xrobot maze collect)")
    p.add_argument("--format", default="lerobot", help=f"output format: {', '.join(FORMATS)} (default lerobot)")
    p.add_argument("--out", required=True, metavar="DIR", help="the dataset's directory (absent or empty)")
    p.add_argument("--videos", default="auto", metavar="MODE",
                   help="auto: the demo videos when every exported demo has one (collections film only their "
                        "first N); only: just the demos that have a video; none: no video "
                        f"({', '.join(VIDEO_MODES)}; default auto)")
    p.add_argument("--max-episodes", type=int, default=None, metavar="N", help="export the first N demos only")
    p.add_argument("--fps", type=int, default=None, help="frames per second (default: the file's control frequency)")
    p.add_argument("--overwrite", action="store_true", help="replace a non-empty --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_export)


def _cmd_export(args) -> int:
    from xrobot.export import export

    result = export(args.demo_file, args.out, format=args.format, videos=args.videos,
                    max_episodes=args.max_episodes, fps=args.fps, overwrite=args.overwrite,
                    progress=not args.no_progress)
    print(result.summary())
    return 0
