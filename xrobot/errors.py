"""The one error type users see: a bad value, named, with the valid choices."""

from __future__ import annotations

from typing import Iterable

__all__ = ["MAX_COUNT", "MAX_SEED", "MAX_THREADS", "XRobotError", "bad_choice", "check_int"]


class XRobotError(ValueError):
    """A user-facing error; the CLI prints its message on one line and exits non-zero."""


#: The largest values taken: a seed must fit numpy's and torch's generators (32 bits); counts
#: (episodes, demos, videos) and processes or threads past these are typing mistakes, not runs.
MAX_SEED = 2**32 - 1
MAX_COUNT = 10**6
MAX_THREADS = 1024


def check_int(flag: str, value: object, low: int, high: int) -> None:
    """``value`` an integer in ``[low, high]``, or a one-line error naming ``flag`` and the range."""
    if not isinstance(value, int) or isinstance(value, bool):
        try:
            import numpy as np

            if isinstance(value, np.integer):
                value = int(value)
        except ImportError:  # pragma: no cover
            pass
    if not isinstance(value, int) or isinstance(value, bool):
        raise XRobotError(f"{flag} must be an integer, got {value!r}")
    if value < low:
        raise XRobotError(f"{flag} must be >= {low}, got {value}")
    if value > high:
        raise XRobotError(f"{flag} must be <= {high}, got {value}")


def bad_choice(what: str, value: object, choices: Iterable[object]) -> XRobotError:
    """An error naming ``value`` as an invalid ``what`` and listing the valid ``choices``."""
    listed = ", ".join(str(c) for c in choices)
    return XRobotError(f"unknown {what} {value!r}; valid choices: {listed}")
