"""The robosuite Block Lifting domain: robots, nine tasks, controllers, state layout."""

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
