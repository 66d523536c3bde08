"""The nine Block Lifting tasks: fixed cube positions on a 3 x 3 grid around the table centre.

Task ``k`` puts the cube at ``(x, y) = TASK_GRID[k // 3], TASK_GRID[k % 3]`` metres from the table
centre (x towards the robot's front, y to its left), yaw 0. Task 4 is the centre.

    y = -0.10  0.00  +0.10
        0      1     2       x = -0.10
        3      4     5       x =  0.00
        6      7     8       x = +0.10
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from xrobot.errors import XRobotError

__all__ = ["NUM_TASKS", "TASK_GRID", "TASK_IDS", "block_xy", "parse_tasks"]

TASK_GRID = (-0.10, 0.0, 0.10)
NUM_TASKS = len(TASK_GRID) ** 2
TASK_IDS = tuple(range(NUM_TASKS))


def block_xy(task_id: int) -> np.ndarray:
    """Cube (x, y) offset from the table centre for ``task_id``, in metres."""
    check_task(task_id)
    return np.array([TASK_GRID[task_id // 3], TASK_GRID[task_id % 3]])


def check_task(task_id: int) -> int:
    if not isinstance(task_id, (int, np.integer)) or not 0 <= int(task_id) < NUM_TASKS:
        raise XRobotError(f"task id {task_id!r} out of range; valid task ids: 0-{NUM_TASKS - 1}")
    return int(task_id)


def parse_tasks(spec: str | Sequence[int]) -> list[int]:
    """Parse ``"0-8"``, ``"0,4,8"`` or ``"0-2,7"`` (or a sequence of ints) into sorted unique task ids."""
    if not isinstance(spec, str):
        return sorted({check_task(int(t)) for t in spec})
    ids: set[int] = set()
    for part in spec.split(","):
        part = part.strip()
        try:
            if "-" in part:
                lo, hi = (int(p) for p in part.split("-", 1))
                if lo > hi:
                    raise ValueError
                ids.update(range(lo, hi + 1))
            else:
                ids.add(int(part))
        except ValueError:
            raise XRobotError(
                f"bad task list {spec!r}; use ids 0-{NUM_TASKS - 1} as '0-8', '0,4,8' or '0-2,7'"
            ) from None
    return sorted(check_task(t) for t in ids)
