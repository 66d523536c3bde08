"""The ``xrobot`` command: parses, validates, calls the modules that do the work.

The commands of each domain come from the domain (:mod:`xrobot.domains`); this module holds the
dispatch and what every domain's commands share: the error form, ``--recipe`` / ``--quick`` /
``--no-video`` and the order in which a run's options are resolved."""

from __future__ import annotations

import argparse
import os
import signal
import sys

from xrobot.errors import XRobotError
from xrobot.interrupt import terminate_as_interrupt

__all__ = ["main", "build_parser", "CommandParser", "add_no_video_flag", "command_config", "add_run_flags",
           "run_config", "print_table"]


def _setup_runtime() -> None:
    # Headless off-screen rendering; EGL works on CPU with Mesa's software driver.
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")


def add_no_video_flag(p) -> None:
    """``--no-video``: as ``--video 0`` (read back by :func:`command_config`)."""
    p.add_argument("--no-video", action="store_true", help="record no video (as --video 0)")


def command_config(args, config_cls: type) -> dict:
    """The fields of ``config_cls`` the user typed (:func:`xrobot.options.given_options`), with
    ``--no-video`` as ``video=0``."""
    from xrobot.options import given_options

    given = given_options(args, config_cls)
    if getattr(args, "no_video", False):
        given["video"] = 0
    return given


def add_run_flags(p, quick: dict, recipes: dict) -> None:
    """The flags of a transfer command that are not config fields: ``--recipe``, ``--quick`` and
    ``--no-video``."""
    p.add_argument("--recipe", default="default", metavar="NAME",
                   help="a named bundle of options, overridden by the flags given: "
                        + "; ".join(f"{r.name}: {r.summary}" for r in recipes.values()) + " (default default)")
    p.add_argument("--quick", action="store_true",
                   help="small values for a first run: " + ", ".join(f"{k}={v}" for k, v in quick.items()))
    add_no_video_flag(p)


def run_config(args, config_cls, quick: dict, recipes: dict):
    """A transfer command's config: the field defaults, then the recipe's values, then ``--quick``'s,
    then the flags the user typed."""
    from xrobot.pipeline.recipes import apply_recipe

    return apply_recipe(config_cls, recipes, args.recipe, command_config(args, config_cls),
                        quick if args.quick else None)


class CommandParser(argparse.ArgumentParser):
    """argparse with xrobot's error form: one line naming the command and the bad value, exit 2
    (argparse's own prints the whole usage first). Sub-command parsers inherit it."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


#: The first line of a table file a command writes (a markdown comment, invisible when rendered): a
#: rerun replaces a file that ends with it, and refuses to replace any other.
TABLE_FILE_MARK = "<!-- written by xrobot; a rerun with this --out replaces this file -->"


def print_table(text: str, out: str | None) -> None:
    """Print a markdown table, and write it to ``out`` too when given: a new file, or one an
    earlier xrobot command wrote (:data:`TABLE_FILE_MARK`); any other file is refused in one line."""
    from pathlib import Path

    from xrobot.safeio import check_out_path, write_text_atomic

    if out:  # checked before the table is printed: a bad --out is refused in one line
        check_out_path("--out", out, directory=False)
        path = Path(out)
        if path.is_file():
            try:
                ours = path.read_text().startswith(TABLE_FILE_MARK)
            except (OSError, UnicodeDecodeError):
                ours = False
            if not ours:
                raise XRobotError(f"--out {out!r} exists and was not written by xrobot; give a new file")
    print(text)
    if out:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(out, TABLE_FILE_MARK + "\n\n" + text.rstrip("\n") + "\n")


def build_parser() -> argparse.ArgumentParser:
    from xrobot import __version__
    from xrobot.domains import load_domains
    from xrobot.export.cli import add_export_command
    from xrobot.table.cli import add_table_command

    parser = CommandParser(prog="xrobot", description="Zero-shot cross-robot policy transfer.")
    parser.add_argument("--version", action="version", version=f"xrobot {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    # each domain adds its commands and registers its tables (the robot's: collect, transfer, ...;
    # the maze's: `xrobot maze ...`); xrobot imports none of them by name
    for domain in load_domains():
        domain.add_commands(sub)
    add_export_command(sub)
    add_table_command(sub)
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
