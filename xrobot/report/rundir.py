"""A run directory's files and its status, shared by the robot and maze pipelines."""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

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


def config_differences(want: Mapping, have: Mapping, defaults: Mapping | None = None,
                       ignore: Iterable[str] = ()) -> list[str]:
    """``"key: run X, wanted Y"`` for every key of ``want`` (but ``ignore``) whose value in a saved
    run's config ``have`` differs: how a table tells a finished run it may reuse from one made with
    other options. A key ``have`` lacks takes ``defaults``' value (the run predates the field, which
    had its default then). Values compare as JSON sees them: a tuple equals the list it was saved as."""
    have = {**(defaults or {}), **have}
    skip = set(ignore)
    return [f"{k}: run {have.get(k)!r}, wanted {w!r}" for k, w in want.items()
            if k not in skip and _plain(have.get(k)) != _plain(w)]


def _plain(value):
    return json.loads(json.dumps(value, default=_json_default))


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o).__name__)
