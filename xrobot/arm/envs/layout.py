"""The flat state layout, re-exported: it lives in :mod:`xrobot.data.layout`.

The layout is pure data (observation keys and block sizes), so the data layer owns it and reading a
demonstration file loads no simulator; the Lift domain's importers keep this path.
"""

from xrobot.data.layout import ANCHOR_KEY, OBJECT_KEYS, PROPRIO_KEYS, StateLayout

__all__ = ["PROPRIO_KEYS", "OBJECT_KEYS", "ANCHOR_KEY", "StateLayout"]
