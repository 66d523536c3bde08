"""Progress of a long loop (collection, evaluation): a tqdm bar on a terminal, plain lines in logs.

A tqdm bar redraws itself with carriage returns, which a log file or a CI log keeps as one long
line of frames; where the output is not a terminal, :class:`Progress` prints a line every few
items instead. ``XROBOT_PROGRESS=bar|lines|off`` forces one or the other (or none).
"""

from __future__ import annotations

import math
import os
import sys
import time
from typing import TextIO

__all__ = ["Progress", "progress_mode"]

#: About this many lines over a whole loop, when the output is not a terminal.
LINES_PER_LOOP = 20


def progress_mode(enabled: bool | str, stream: TextIO | None = None) -> str:
    """``"bar"``, ``"lines"`` or ``"off"`` for a loop whose caller asked for ``enabled`` (True:
    whichever suits ``stream``; or one of the three names)."""
    if enabled is False or enabled == "off":
        return "off"
    forced = os.environ.get("XROBOT_PROGRESS", "").strip().lower()
    if forced in ("bar", "lines", "off"):
        return forced
    if enabled in ("bar", "lines"):
        return str(enabled)
    stream = stream or sys.stderr
    return "bar" if getattr(stream, "isatty", lambda: False)() else "lines"


class Progress:
    """``update(n)`` as items finish, ``note(text)`` for the running figure (e.g. the success rate),
    ``close()`` at the end."""

    def __init__(self, total: int, desc: str, unit: str, enabled: bool | str = True,
                 stream: TextIO | None = None):
        self.total, self.desc, self.unit = total, desc, unit
        self.stream = stream or sys.stderr
        self.mode = progress_mode(enabled, self.stream) if total > 0 else "off"
        self.done, self.text, self.t0 = 0, "", time.time()
        self.every = max(1, math.ceil(total / LINES_PER_LOOP))
        self._bar = None
        if self.mode == "bar":
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc=desc, unit=unit, file=self.stream)

    def update(self, n: int = 1) -> None:
        before, self.done = self.done, self.done + n
        if self._bar is not None:
            self._bar.update(n)
        elif self.mode == "lines" and (self.done // self.every > before // self.every or self.done == self.total):
            elapsed = time.time() - self.t0
            note = f", {self.text}" if self.text else ""
            print(f"{self.desc}: {self.done}/{self.total} {self.unit}{note}, {elapsed:.0f} s", file=self.stream,
                  flush=True)

    def note(self, text: str) -> None:
        self.text = text
        if self._bar is not None:
            self._bar.set_postfix_str(text)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
