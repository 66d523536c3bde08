"""What a run shows in the terminal: a progress bar per training phase, a one-screen summary."""

from __future__ import annotations

import sys
from typing import Callable, Sequence

__all__ = ["epoch_progress", "progress_bar", "format_rows", "outcome_text", "collection_footer"]

SHOWN = ("bc_loss", "adv_loss", "disc_accuracy")


def epoch_progress(desc: str, enabled: bool = True) -> Callable[[dict], None]:
    """A callback for xrobot.methods.latent's training loops (called with each epoch's row, which holds
    ``epoch`` and ``epochs``): on a terminal one tqdm bar with the main losses, in a log (stderr
    not a terminal) one line per epoch."""
    state: dict = {"bar": None}
    live = enabled and sys.stderr.isatty()

    def line(row: dict) -> None:
        losses = " ".join(f"{k} {row[k]:.3g}" for k in SHOWN if k in row)
        print(f"{desc}: epoch {row['epoch']}/{row['epochs']} {losses}".rstrip(), file=sys.stderr, flush=True)

    def bar(row: dict) -> None:
        from tqdm import tqdm

        if state["bar"] is None:
            # a resumed alignment's first row is a later epoch: the bar starts where it left off
            state["bar"] = tqdm(total=row["epochs"], initial=row["epoch"] - 1, desc=desc, unit="epoch",
                                file=sys.stderr)
        state["bar"].update(1)
        state["bar"].set_postfix({k: f"{row[k]:.3g}" for k in SHOWN if k in row})
        if row["epoch"] >= row["epochs"]:
            state["bar"].close()

    if not enabled:
        return lambda row: None
    return bar if live else line


class _LogProgress:
    """``tqdm``'s ``update`` / ``set_postfix`` / ``close`` for a log: a line at every tenth of the
    total instead of a redrawn bar."""

    def __init__(self, total: int, desc: str, unit: str):
        self.total, self.desc, self.unit, self.n, self.postfix = total, desc, unit, 0, ""
        self._next = 1

    def update(self, n: int = 1) -> None:
        self.n += n
        if self.total and self.n * 10 >= self._next * self.total:
            self._next = self.n * 10 // self.total + 1
            print(f"{self.desc}: {self.n}/{self.total} {self.unit}{self.postfix}", file=sys.stderr, flush=True)

    def set_postfix(self, values: dict | None = None, **kwargs) -> None:
        items = {**(values or {}), **kwargs}
        self.postfix = "".join(f", {k} {v}" for k, v in items.items())

    def close(self) -> None:
        pass


def progress_bar(total: int, desc: str, unit: str, enabled: bool = True):
    """A progress display of ``total`` steps: a tqdm bar on a terminal, a line per tenth in a log,
    nothing when not ``enabled``. Answers ``update(n)``, ``set_postfix(dict)``, ``close()``."""
    if enabled and sys.stderr.isatty():
        from tqdm import tqdm

        return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr)
    if enabled:
        return _LogProgress(total, desc, unit)
    from tqdm import tqdm

    return tqdm(total=total, disable=True)


def format_rows(rows: Sequence[tuple[str, object]]) -> str:
    """``key  value`` lines, keys padded to one column."""
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def outcome_text(outcomes: dict[str, int]) -> str:
    """``"17 success, 3 missed, 8 no_grasp"``: the non-zero counts of an evaluation's outcomes
    (the robot's :data:`xrobot.arm.evaluate.OUTCOMES` or the maze's :data:`maze.evaluate.OUTCOMES`),
    in their order."""
    return ", ".join(f"{n} {name}" for name, n in outcomes.items() if n) or "none"


def collection_footer(path: object, demos: int, steps: int, seconds: float, interrupted: bool,
                      of: str = "") -> list[str]:
    """The last lines of a collection's summary (robot or maze): the file, its ``demos`` (``of``
    what, e.g. " of these goals"), this run's steps and speed, and the resume hint if interrupted."""
    sps = steps / seconds if seconds > 0 else 0.0
    lines = [f"{path}: {demos} demos{of}; this run {steps} steps in {seconds:.1f} s ({sps:.0f} steps/s)"]
    if interrupted:
        lines.append("interrupted: every complete demo is kept; rerun the same command to resume")
    return lines
