"""A run directory's files and its status, shared by the robot and maze pipelines."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from xrobot.options import config_differences, option  # config_differences re-exported: the tables use it from here
from xrobot.errors import XRobotError
from xrobot.safeio import LOCK_FILE, RunLock, read_json, write_json

__all__ = ["RunDir", "RunDirArgument", "RunDirsArgument", "RunsTableOptions", "config_differences"]


@dataclass(kw_only=True)
class RunDirArgument:
    """The options of a command that reads one run directory: its positional argument."""

    run_dir: str = option(positional=True)
    """The run directory (the transfer command's ``--out``)."""


@dataclass(kw_only=True)
class RunDirsArgument:
    """The options of a command that reads some run directories: its positional arguments."""

    run_dirs: list[str] = option(positional=True, metavar="RUN_DIR")
    """The run directories."""


@dataclass(kw_only=True)
class RunsTableOptions(RunDirsArgument):
    """A command that prints a table of some runs (:func:`xrobot.cli.print_table`)."""

    out: str | None = None
    """Also write the table here (markdown)."""


class RunDir:
    """Paths and status of a run directory."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.config = self.path / "config.json"
        self.status = self.path / "status.json"
        self.checkpoint = self.path / "checkpoint.pt"
        self.aligned = self.path / "aligned.pt"  # xrobot.methods.latent.ALIGNED_FILE: the model as alignment left it
        self.metrics = self.path / "metrics.json"
        self.videos = self.path / "videos"
        self.report = self.path / "report.html"

    #: Every file and folder a run writes into its directory (:meth:`clear` removes just these).
    RUN_FILES = ("config.json", "status.json", "checkpoint.pt", "aligned.pt", "align_state.pt", "metrics.json",
                 "report.html", "latent.svg", "diagnosis.json", "action_transfer.json", "videos", "evaluations",
                 "method_state")

    def _leftover(self, name: str) -> bool:
        """The lock file, or a temporary file of an atomic write cut short (``.status.json.*.tmp``)."""
        return name == LOCK_FILE or (name.startswith(".") and name.endswith(".tmp")
                                     and any(name.startswith(f".{f}.") for f in self.RUN_FILES))

    def is_empty(self) -> bool:
        """Absent, or empty but for its lock file and leftovers of writes cut short (a new run
        killed before its config was written)."""
        return not self.path.exists() or (self.path.is_dir() and
                                          all(self._leftover(p.name) for p in self.path.iterdir()))

    def clear(self) -> None:
        """Remove the run's own files (:data:`RUN_FILES`), nothing else of the directory."""
        import shutil

        for name in self.RUN_FILES:
            target = self.path / name
            if target.is_dir():
                shutil.rmtree(target)
            elif target.exists():
                target.unlink()
        for p in self.path.iterdir():
            if p.name != LOCK_FILE and self._leftover(p.name):  # the lock file stays: it may be held
                p.unlink()

    def create(self) -> "RunDir":
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise XRobotError(f"cannot create run directory {str(self.path)!r}: {e.strerror}") from None
        return self

    # status, config and metrics are written atomically (xrobot.safeio.write_json): a kill or a
    # full disk mid-write leaves the old file whole, never an empty or half one
    def set_status(self, state: str, **extra) -> None:
        write_json(self.status, {"state": state, "time": time.time(), **extra})

    def write_config(self, config: dict) -> None:
        write_json(self.config, config)

    def write_metrics(self, metrics: dict) -> None:
        write_json(self.metrics, metrics, default=_json_default)

    def read_status(self) -> dict:
        """The run's status (``{}`` before it has one); a damaged status.json is a one-line
        :class:`xrobot.safeio.DamagedFileError` naming it."""
        return read_json(self.status, what="status.json") if self.status.exists() else {}

    def read_config(self) -> dict:
        return read_json(self.config, what="config.json")

    def read_metrics(self) -> dict:
        return read_json(self.metrics, what="metrics.json")

    def write_evaluation(self, name: str, result: dict) -> Path:
        """``evaluations/<name>.json``: a re-evaluation's result, beside its videos."""
        out = self.path / "evaluations" / f"{name}.json"
        out.parent.mkdir(parents=True, exist_ok=True)
        return write_json(out, result, default=_json_default)

    def kind(self) -> str | None:
        """``"robot"`` or ``"maze"``: which pipeline wrote this run (its config.json's key); None
        when it has no config.json."""
        if not self.config.is_file():
            return None
        return "maze" if "maze_transfer" in self.read_config() else "robot"

    def check_kind(self, kind: str, command: str) -> None:
        """Refuse (one line) a run of the other pipeline, pointing to ``command``'s counterpart."""
        have = self.kind()
        if have is not None and have != kind:
            other = "xrobot maze evaluate" if have == "maze" else "xrobot evaluate"
            raise XRobotError(f"{str(self.path)!r} is a {have} run, not a {kind} run; `{command}` evaluates "
                              f"{kind} runs; use `{other} {self.path}`")

    def lock(self) -> RunLock:
        """This run directory's lock (:class:`xrobot.safeio.RunLock`), not yet taken."""
        return RunLock(self.path)


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o).__name__)
