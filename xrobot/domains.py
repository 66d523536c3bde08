"""The experiment domains, found by their entry points: each is a module with ``add_commands(sub)``
that adds its commands to the ``xrobot`` command and registers its tables.

A domain declares itself in its package's metadata (``pyproject.toml``)::

    [project.entry-points."xrobot.domains"]
    arm = "xrobot.arm.cli"
    maze = "maze.cli"

so xrobot never imports a domain by name (no import circle between a domain's commands and the
``xrobot`` command they extend), and a domain in another package plugs in the same way.
"""

from __future__ import annotations

import importlib
from functools import lru_cache
from importlib.metadata import entry_points
from types import ModuleType

__all__ = ["ENTRY_POINT_GROUP", "load_domains"]

#: The entry-point group under which a package declares its domains.
ENTRY_POINT_GROUP = "xrobot.domains"


@lru_cache(maxsize=None)
def load_domains() -> tuple[ModuleType, ...]:
    """Every declared domain's module, imported (which registers its tables), in name order."""
    found = sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda ep: ep.name)
    return tuple(importlib.import_module(ep.value) for ep in found)
