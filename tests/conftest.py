"""Shared fixtures: tiny synthetic episodes and one small real collection per session."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np
import pytest

from xrobot.data import schema as S
from xrobot.data.hdf5 import Episode
from xrobot.arm.envs.layout import StateLayout
from xrobot.arm.envs.robots import MODEL_VERSION

SYNTH_SIZES = {"robot0_joint_pos_cos": 3, "robot0_joint_pos_sin": 3, "robot0_joint_vel": 3,
               "robot0_eef_pos": 3, "robot0_eef_quat": 4, "robot0_gripper_qpos": 2,
               "robot0_gripper_qvel": 2, "cube_pos": 3, "cube_quat": 4, "gripper_to_cube_pos": 3}


def synthetic_episode(task_id: int, attempt: int, length: int = 7, success: bool = True,
                      rng=None) -> Episode:
    rng = rng or np.random.default_rng(attempt)
    obs = {k: rng.normal(size=(length, n)) for k, n in SYNTH_SIZES.items()}
    return Episode(task_id=task_id, seed=0, attempt=attempt,
                   actions=rng.uniform(-1, 1, size=(length, 4)).astype(np.float32),
                   states=rng.normal(size=(length, 20)), rewards=np.zeros(length, np.float32),
                   obs=obs, success=success, unstable=False, model_file="<mujoco/>",
                   block_xy=(0.0, 0.0))


def synthetic_header(robot: str = "Sawyer", controller: str = "osc") -> dict:
    one = {k: np.zeros(n) for k, n in SYNTH_SIZES.items()}
    return {S.FILE_ROBOT: robot, S.FILE_CONTROLLER: controller, S.FILE_SEED: 0,
            S.ENV_ARGS: "{}", S.FILE_STATE_LAYOUT: StateLayout.from_obs(one).to_json(),
            S.FILE_OBJECT_LAYOUT: StateLayout.from_obs(one, True).to_json(), S.FILE_VERSION: "test",
            S.FILE_MODEL_VERSION: MODEL_VERSION}


@pytest.fixture(scope="module")
def one_torch_thread():
    """Tiny networks train fastest on one thread; restored so other test modules are unaffected."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def small_collection(tmp_path_factory):
    """A real UR5e OSC collection: 2 demos on each of tasks 0 and 4, with one video."""
    from xrobot.arm.collect import CollectConfig, collect

    out = tmp_path_factory.mktemp("demos") / "UR5e_osc.hdf5"
    result = collect(CollectConfig(robot="UR5e", tasks=[0, 4], episodes=2, workers=1, seed=3,
                                   out=str(out), video=1, video_size=128, progress=False))
    return result


class TrainingProgress:
    """Stand-ins for ``xrobot.report.epoch_progress`` (patched into a pipeline module): one that
    raises KeyboardInterrupt after an epoch of a phase, as Ctrl-C would, and one that records the
    ``(phase, epoch)`` of every finished epoch in ``self.seen``."""

    def __init__(self):
        self.seen: list[tuple[str, int]] = []

    @staticmethod
    def interrupt_after(phase: str, epoch: int):
        def factory(desc, enabled=True):
            def callback(row):
                if desc == phase and row["epoch"] == epoch:
                    raise KeyboardInterrupt
            return callback
        return factory

    def record(self, desc, enabled=True):
        return lambda row: self.seen.append((desc, row["epoch"]))


@pytest.fixture
def training_progress() -> TrainingProgress:
    return TrainingProgress()


def load_script(name: str):
    """``scripts/<name>.py`` as a module (scripts are not a package)."""
    import importlib.util
    import sys
    from pathlib import Path

    spec = importlib.util.spec_from_file_location(name, Path(__file__).resolve().parents[1] / "scripts" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # a dataclass in the script looks its module up there
    spec.loader.exec_module(mod)
    return mod


def weights(model) -> dict:
    """A copy of a torch module's parameters and buffers, by name."""
    return {k: v.detach().clone() for k, v in model.state_dict().items()}


def assert_exact_round_trip(live, loaded, model, cfg, meta, states_per_domain, task: int, dims: tuple):
    """A reloaded checkpoint is the live policy: the same config, meta and sizes ``(state_dims,
    action_dims, num_tasks)``, the weights bit for bit, and the same actions on every domain's
    states, batched and one at a time. Returns the last domain's (scaled) states."""
    import torch

    assert loaded.config == cfg and loaded.meta == meta
    assert (loaded.state_dims, loaded.action_dims, loaded.num_tasks) == dims
    w0, w1 = weights(model), weights(loaded.model)
    assert w0.keys() == w1.keys() and all(torch.equal(w0[k], w1[k]) for k in w0)
    for d, states in enumerate(states_per_domain):
        raw = states[:7] * 3 + 1
        out = loaded.act(raw, d, task)
        assert np.array_equal(out, live.act(raw, d, task))
        single = loaded.act(raw[0], d, task)
        assert single.shape == (out.shape[1],) and single.dtype == np.float32
        assert np.array_equal(single, loaded.act(raw[:1], d, task)[0])  # same batch size: same bits
    return raw
