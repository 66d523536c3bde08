"""The robosuite Block Lifting environments: robots and their fixes, nine tasks, controllers, the state
layout, and the ``XLift`` env itself (:mod:`xrobot.arm.envs.lift`).

This package's ``__init__`` imports no robosuite, so that task ids, robots and the state layout cost
nothing to import. ``import xrobot.arm.envs.lift`` registers ``XLift`` with robosuite (as defining a
robosuite env class does), so that ``robosuite.make("XLift", **env_kwargs)`` rebuilds a demo file's
env from its ``env_args``, as robomimic's and robosuite's own tools do.
"""

import logging as _logging
import os as _os

# robosuite logs several WARNINGs/INFOs on every import and env creation (no private macro file,
# optional robot models, controller config paths) that say nothing about xrobot's use of it.
# A logger-level filter survives robosuite's own handler set-up; XROBOT_VERBOSE=1 shows them.
if not _os.environ.get("XROBOT_VERBOSE"):
    _logging.getLogger("robosuite_logs").addFilter(lambda record: record.levelno >= _logging.ERROR)

from xrobot.arm.envs.layout import OBJECT_KEYS, PROPRIO_KEYS, StateLayout  # noqa: E402
from xrobot.arm.envs.robots import CONTROLLERS, SUPPORTED_ROBOTS  # noqa: E402
from xrobot.arm.envs.spec import DEFAULT_HORIZON, HORIZONS, EnvSpec, env_args  # noqa: E402
from xrobot.arm.envs.tasks import NUM_TASKS, TASK_IDS, block_xy, parse_tasks  # noqa: E402

__all__ = [
    "CONTROLLERS", "DEFAULT_HORIZON", "HORIZONS", "EnvSpec", "NUM_TASKS", "OBJECT_KEYS", "PROPRIO_KEYS",
    "SUPPORTED_ROBOTS", "StateLayout", "TASK_IDS", "block_xy", "env_args", "parse_tasks",
]
