"""A run directory's files and its status, shared by the robot and maze pipelines."""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from xrobot.options import config_differences  # re-exported: the tables use it from here
from xrobot.errors import XRobotError

__all__ = ["RunDir", "config_differences"]


class RunDir:
    """Paths and status of a run directory."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.config = self.path / "config.json"
        self.status = self.path / "status.json"
        self.checkpoint = self.path / "checkpoint.pt"
        self.aligned = self.path / "aligned.pt"  # xrobot.align.ALIGNED_FILE: the model as alignment left it
        self.metrics = self.path / "metrics.json"
        self.videos = self.path / "videos"
        self.report = self.path / "report.html"

    #: Every file and folder a run writes into its directory (:meth:`clear` removes just these).
    RUN_FILES = ("config.json", "status.json", "checkpoint.pt", "aligned.pt", "align_state.pt", "metrics.json",
                 "report.html", "latent.svg", "diagnosis.json", "action_transfer.json", "videos", "evaluations",
                 "method_state")

    def is_empty(self) -> bool:
        return not self.path.exists() or (self.path.is_dir() and not any(self.path.iterdir()))

    def clear(self) -> None:
        """Remove the run's own files (:data:`RUN_FILES`), nothing else of the directory."""
        import shutil

        for name in self.RUN_FILES:
            target = self.path / name
            if target.is_dir():
                shutil.rmtree(target)
            elif target.exists():
                target.unlink()

    def create(self) -> "RunDir":
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise XRobotError(f"cannot create run directory {str(self.path)!r}: {e.strerror}") from None
        return self

    def set_status(self, state: str, **extra) -> None:
        self.status.write_text(json.dumps({"state": state, "time": time.time(), **extra}, indent=2))

    def write_metrics(self, metrics: dict) -> None:
        self.metrics.write_text(json.dumps(metrics, indent=2, default=_json_default))

    def read_status(self) -> dict:
        return json.loads(self.status.read_text()) if self.status.exists() else {}

    def write_evaluation(self, name: str, result: dict) -> Path:
        """``evaluations/<name>.json``: a re-evaluation's result, beside its videos."""
        out = self.path / "evaluations" / f"{name}.json"
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result, indent=2, default=_json_default))
        return out

    def unfinished_alignment(self, align_cfg, alignment: dict, announce: bool = False):
        """For a rerun into this directory: if it holds an unfinished run (interrupted, killed, or
        failed after alignment), its finished alignment to continue from (``aligned.pt``, loaded),
        or None with its interrupted alignment (``align_state.pt``) left for ``align`` to continue;
        either refused, naming the fields, if made with other options than ``align_cfg`` and
        ``alignment`` (:func:`xrobot.align.resumable_alignment`). None for a new or finished run."""
        from xrobot.align import ALIGN_STATE_FILE, resumable_alignment

        if self.read_status().get("state") in (None, "complete"):
            return None
        aligned = resumable_alignment(self.path, align_cfg, alignment)
        what = ("its finished alignment (aligned.pt)" if aligned is not None else
                "its interrupted alignment (align_state.pt)" if (self.path / ALIGN_STATE_FILE).exists() else None)
        if announce and what:
            print(f"continuing the unfinished run {self.path} from {what}", file=sys.stderr)
        return aligned


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o).__name__)
