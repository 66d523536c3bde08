"""The method registry: one entry per method name, filled by each method's own module.

Kept apart from the factory (:mod:`xrobot.methods`) so that a method's module imports the registry
and the factory imports the methods, with no import circle between them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from xrobot.methods.base import Method

__all__ = ["REGISTRY", "register_method"]

#: name -> method, in registration order (``--method`` lists them in this order).
REGISTRY: dict[str, "Method"] = {}


def register_method(method: "Method") -> "Method":
    """Add ``method`` to the registry under each of its :attr:`Method.names`."""
    for name in method.names:
        if name in REGISTRY:
            raise ValueError(f"method {name!r} is registered twice")
        REGISTRY[name] = method
    return method
