"""The one error type users see: a bad value, named, with the valid choices."""

from __future__ import annotations

from typing import Iterable

__all__ = ["XRobotError", "bad_choice"]


class XRobotError(ValueError):
    """A user-facing error; the CLI prints its message on one line and exits non-zero."""


def bad_choice(what: str, value: object, choices: Iterable[object]) -> XRobotError:
    """An error naming ``value`` as an invalid ``what`` and listing the valid ``choices``."""
    listed = ", ".join(str(c) for c in choices)
    return XRobotError(f"unknown {what} {value!r}; valid choices: {listed}")
