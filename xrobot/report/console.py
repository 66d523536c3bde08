"""What a run shows in the terminal: a progress bar per training phase, a one-screen summary."""

from __future__ import annotations

import sys
from typing import Callable, Sequence

__all__ = ["epoch_progress", "format_rows", "outcome_text"]

SHOWN = ("bc_loss", "adv_loss", "disc_accuracy")


def epoch_progress(desc: str, enabled: bool = True) -> Callable[[dict], None]:
    """A callback for xrobot.align's training loops (called with each epoch's row, which holds
    ``epoch`` and ``epochs``): one tqdm bar with the main losses."""
    from tqdm import tqdm

    state: dict = {"bar": None}

    def callback(row: dict) -> None:
        if state["bar"] is None:
            # a resumed alignment's first row is a later epoch: the bar starts where it left off
            state["bar"] = tqdm(total=row["epochs"], initial=row["epoch"] - 1, desc=desc, unit="epoch",
                                disable=not enabled, file=sys.stderr)
        state["bar"].update(1)
        state["bar"].set_postfix({k: f"{row[k]:.3g}" for k in SHOWN if k in row})
        if row["epoch"] >= row["epochs"]:
            state["bar"].close()

    return callback


def format_rows(rows: Sequence[tuple[str, object]]) -> str:
    """``key  value`` lines, keys padded to one column."""
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def outcome_text(outcomes: dict[str, int]) -> str:
    """``"17 success, 3 missed, 8 no_grasp"``: the non-zero counts of an evaluation's outcomes
    (the robot's :data:`xrobot.evaluate.OUTCOMES` or the maze's :data:`maze.evaluate.OUTCOMES`),
    in their order."""
    return ", ".join(f"{n} {name}" for name, n in outcomes.items() if n) or "none"
