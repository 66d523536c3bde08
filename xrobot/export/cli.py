"""``xrobot export``: the argparse sub-command (wired into ``xrobot.cli.build_parser``)."""

from __future__ import annotations

__all__ = ["add_export_command"]


def add_export_command(subparsers) -> None:
    """Add ``export DEMO_FILE --format lerobot --out DIR`` to ``subparsers``."""
    from xrobot.export import CODEBASE_VERSION, ExportConfig
    from xrobot.options import add_command

    add_command(subparsers, "export", ExportConfig, _cmd_export,
                help="write a demo file as a dataset of another tool (LeRobot)",
                description=f"Write one demo file (robot or maze) as one LeRobot dataset, LeRobot's format "
                            f"{CODEBASE_VERSION}: parquet data, meta/info.json, episodes and tasks tables, xrobot's "
                            f"own meta/xrobot.json, and an mp4 per camera where the file has videos. The HDF5 file "
                            f"is not changed.")


def _cmd_export(args) -> int:
    from xrobot.export import ExportConfig
    from xrobot.options import given_options

    print(ExportConfig(**given_options(args, ExportConfig)).run().summary())
    return 0
