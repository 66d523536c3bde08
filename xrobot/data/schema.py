"""Every HDF5 key and attribute name of an xrobot demonstration file, in one place.

The layout is robomimic's, so robomimic and robosuite tools read the files as they are:

    data/                      attrs: env_args (JSON), env + env_info (robosuite's), total,
                               + the FILE_* attributes below
      demo_<i>/                attrs: num_samples, model_file, + the DEMO_* attributes below
        actions   [T, A]       the expert's actions, float64: exactly what was applied, so the
                               stored states replay from them (float32 rounding made a replayed
                               contact-rich trajectory drift)
        states    [T, S]       flat MuJoCo states (robosuite's sim.get_state().flatten())
        rewards   [T]          robosuite's sparse Lift reward
        dones     [T]          1 at the last step
        obs/<key> [T, ...]     robosuite observations before each action; ``object`` is
                               robomimic's name for the env's ``object-state`` (cube_pos,
                               cube_quat, gripper_to_cube_pos)
        next_obs/<key> [T, ...]  the observations after each action (robomimic's offline-RL
                               algorithms read them: SequenceDataset(load_next_obs=True))
    mask/task_<k>              names of the demos of task k (robomimic filter keys)
"""

DATA = "data"
MASK = "mask"
OBS = "obs"
NEXT_OBS = "next_obs"
DEMO_PREFIX = "demo_"

ACTIONS = "actions"
STATES = "states"
REWARDS = "rewards"
DONES = "dones"

# data/ attributes
ENV_ARGS = "env_args"
# robosuite's own demo attributes (its collect_human_demonstrations.py writes them, its
# playback_demonstrations_from_hdf5.py reads them): the env's name, and JSON keyword arguments for
# robosuite.make (``env_name`` included) without those the playback script passes itself
ROBOSUITE_ENV = "env"
ROBOSUITE_ENV_INFO = "env_info"
TOTAL = "total"
FILE_ROBOT = "robot"
FILE_CONTROLLER = "controller"
FILE_SEED = "seed"
FILE_STATE_LAYOUT = "state_layout"
FILE_OBJECT_LAYOUT = "state_layout_with_object"
FILE_VERSION = "xrobot_version"
FILE_MODEL_VERSION = "model_version"  # xrobot.arm.envs.robots.MODEL_VERSION; absent = 1
FILE_FORMAT = "xrobot_format"  # absent = 1
# 1: float32 actions, no next_obs
# 2: float64 actions, next_obs
FORMAT_VERSION = 2
# per-task collection statistics, so a resumed run reports the whole collection
STATS_PREFIX = "stats_task_"  # JSON {"attempts", "failures", "unstable", "last_attempt"}

# demo_<i> attributes
NUM_SAMPLES = "num_samples"
MODEL_FILE = "model_file"
DEMO_TASK = "task_id"
DEMO_BLOCK_XY = "block_xy"
DEMO_SEED = "seed"
DEMO_ATTEMPT = "attempt"
DEMO_COMPLETE = "complete"  # written last: a demo without it was cut off and is discarded


def demo_key(index: int) -> str:
    return f"{DEMO_PREFIX}{index}"


def task_mask(task_id: int) -> str:
    return f"task_{task_id}"
