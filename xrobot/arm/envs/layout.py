"""The flat state layout, re-exported: it lives in :mod:`xrobot.data.layout`.

The layout is pure data (observation keys and block sizes), so the data layer owns it and reading a
demonstration file loads no simulator; the Lift domain's importers keep this path.
"""

from xrobot.data.layout import ANCHOR_KEY, OBJECT_KEYS, PROPRIO_KEYS, StateLayout

__all__ = ["PROPRIO_KEYS", "OBJECT_KEYS", "ANCHOR_KEY", "CUBE_STATES", "StateLayout"]

#: ``--cube-state``: the blocks of the cube's state appended to both robots' proprioceptive state.
#: ``relative`` is the cube's position relative to the grip site, in the world frame: the same
#: quantity on every robot, what multi-task joint imitation lacks (docs/results-joint-imitation.md).
CUBE_STATES = {"none": (), "relative": ("gripper_to_cube_pos",), "full": OBJECT_KEYS}
