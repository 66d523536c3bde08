"""The robosuite Block Lifting domain: robots, nine tasks, controllers, state layout."""

import logging as _logging
import os as _os

# robosuite logs several WARNINGs/INFOs on every import and env creation (no private macro file,
# optional robot models, controller config paths) that say nothing about xrobot's use of it.
# A logger-level filter survives robosuite's own handler set-up; XROBOT_VERBOSE=1 shows them.
if not _os.environ.get("XROBOT_VERBOSE"):
    _logging.getLogger("robosuite_logs").addFilter(lambda record: record.levelno >= _logging.ERROR)

from xrobot.envs.layout import OBJECT_KEYS, PROPRIO_KEYS, StateLayout
from xrobot.envs.lift import (DEFAULT_HORIZON, HORIZONS, EnvSpec, env_args, make_env,
                              make_env_from_args, register)
from xrobot.envs.robots import CONTROLLERS, SUPPORTED_ROBOTS
from xrobot.envs.tasks import NUM_TASKS, TASK_IDS, block_xy, parse_tasks

__all__ = [
    "CONTROLLERS", "DEFAULT_HORIZON", "HORIZONS", "EnvSpec", "NUM_TASKS", "OBJECT_KEYS", "PROPRIO_KEYS",
    "SUPPORTED_ROBOTS", "StateLayout", "TASK_IDS", "block_xy", "env_args", "make_env",
    "make_env_from_args", "parse_tasks", "register",
]
