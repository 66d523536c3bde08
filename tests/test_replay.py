"""Demo files replayed and read the ecosystem's way: robosuite's replay idiom (an env rebuilt from
``env_args`` by ``robosuite.make``, ``reset()``, ``reset_from_xml_string(model_file)``,
``sim.set_state_from_flattened(states[0])``, then the stored actions) and robomimic 0.3's
``SequenceDataset`` with ``next_obs``."""

import json
import subprocess
import sys

import h5py
import numpy as np
import pytest

from xrobot.data import schema as S

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def sawyer_collection(tmp_path_factory):
    from xrobot.arm.collect import CollectConfig, collect

    out = tmp_path_factory.mktemp("replay") / "Sawyer_osc.hdf5"
    return collect(CollectConfig(robot="Sawyer", tasks=[2, 6, 8], episodes=2, seed=11, out=str(out),
                                 progress=False))


def _replay(path):
    """Every demo of ``path`` replayed as a robosuite user would: (name, lifted, largest state
    deviation from the stored states, steps)."""
    import robosuite

    import xrobot.arm.envs.lift  # noqa: F401  registers XLift with robosuite, nothing else

    results = []
    with h5py.File(path, "r") as f:
        args = json.loads(f[S.DATA].attrs[S.ENV_ARGS])
        env = robosuite.make(args["env_name"], **args["env_kwargs"])
        for name in f[S.DATA]:
            demo = f[S.DATA][name]
            states, actions = demo[S.STATES][()], demo[S.ACTIONS][()]
            env.reset()
            env.reset_from_xml_string(demo.attrs[S.MODEL_FILE])
            env.sim.set_state_from_flattened(states[0])
            deviation = 0.0
            for t, action in enumerate(actions):
                deviation = max(deviation, float(np.abs(env.sim.get_state().flatten() - states[t]).max()))
                env.step(action)
            results.append((name, bool(env._check_success()), deviation, len(actions)))
        env.close()
    return results


def test_robosuite_replay_idiom_reproduces_every_demo(small_collection, sawyer_collection):
    """Ten demos of two robots (UR5e tasks 0 and 4, Sawyer tasks 2, 6, 8): each replay lifts the
    cube and passes through the stored states bit for bit (tolerance 0)."""
    replays = _replay(small_collection.path) + _replay(sawyer_collection.path)
    assert len(replays) == 10
    for name, lifted, deviation, steps in replays:
        assert lifted, f"{name}: the replay did not lift the cube"
        assert deviation == 0.0, f"{name}: replayed states left the stored ones by {deviation:g} over {steps} steps"


def test_import_xrobot_envs_alone_registers_the_env():
    """robomimic's and robosuite's own code paths call robosuite.make(env_name) after importing
    what the user imported: ``import xrobot.arm.envs.lift`` must be enough, whichever of the two comes first."""
    for order in ("import xrobot.arm.envs.lift, robosuite", "import robosuite, xrobot.arm.envs.lift"):
        code = f"{order}; from robosuite.environments.base import REGISTERED_ENVS; print('XLift' in REGISTERED_ENVS)"
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
        assert out.stdout.strip().splitlines()[-1] == "True", out.stderr


def test_demo_files_store_float64_actions_and_next_obs(small_collection):
    with h5py.File(small_collection.path, "r") as f:
        assert f[S.DATA].attrs[S.FILE_FORMAT] == S.FORMAT_VERSION
        for name in f[S.DATA]:
            demo = f[S.DATA][name]
            assert demo[S.ACTIONS].dtype == np.float64
            for key in demo[S.OBS]:
                obs, following = demo[S.OBS][key][()], demo[S.NEXT_OBS][key][()]
                assert following.shape == obs.shape
                np.testing.assert_array_equal(following[:-1], obs[1:])  # next_obs[t] is obs[t + 1]


def test_robomimic_sequence_dataset_loads_next_obs(small_collection):
    """robomimic 0.3's own reader (installed from its source without its dependencies), with the
    filter keys ``task_<k>``, as its offline-RL configs load it."""
    ObsUtils = pytest.importorskip("robomimic.utils.obs_utils")
    from robomimic.utils.dataset import SequenceDataset

    keys = ["robot0_eef_pos", "robot0_gripper_qpos", "robot0_joint_pos_cos"]
    ObsUtils.initialize_obs_modality_mapping_from_dict({"low_dim": keys})
    with h5py.File(small_collection.path, "r") as f:
        task0 = sorted((n.decode() for n in f[S.MASK]["task_0"][()]), key=lambda n: int(n[len(S.DEMO_PREFIX):]))
        lengths = {n: int(f[S.DATA][n].attrs[S.NUM_SAMPLES]) for n in task0}
        stored = f[S.DATA][task0[0]]
        first = {k: stored[S.OBS][k][0] for k in keys}
        first_next = {k: stored[S.NEXT_OBS][k][0] for k in keys}
        first_action = stored[S.ACTIONS][0]
    dataset = SequenceDataset(hdf5_path=str(small_collection.path), obs_keys=keys,
                              dataset_keys=["actions", "rewards", "dones"], load_next_obs=True,
                              hdf5_cache_mode="low_dim", filter_by_attribute="task_0", hdf5_use_swmr=False)
    assert sorted(dataset.demos) == sorted(task0) and len(dataset) == sum(lengths.values())
    item = dataset[0]
    for k in keys:
        np.testing.assert_array_equal(item["obs"][k][0], first[k])
        np.testing.assert_array_equal(item["next_obs"][k][0], first_next[k])
    np.testing.assert_array_equal(item["actions"][0], first_action.astype(np.float32))  # robomimic reads float32


def test_robomimic_default_bc_config_reads_our_files(small_collection):
    """robomimic 0.3's default BC config asks for the low-dim keys robot0_eef_pos, robot0_eef_quat,
    robot0_gripper_qpos and object: our files hold every one, and its SequenceDataset reads them
    (``object`` is the env's object-state, 10 numbers for Lift)."""
    pytest.importorskip("robomimic.utils.obs_utils")
    import robomimic.utils.obs_utils as ObsUtils
    from robomimic.config import config_factory
    from robomimic.utils.dataset import SequenceDataset

    config = config_factory("bc")
    keys = list(config.observation.modalities.obs.low_dim)
    assert "object" in keys
    # (initialize_obs_utils_with_config would also build image encoders: torchvision, not installed)
    ObsUtils.initialize_obs_modality_mapping_from_dict({"low_dim": keys})
    dataset = SequenceDataset(hdf5_path=str(small_collection.path), obs_keys=keys,
                              dataset_keys=list(config.train.dataset_keys), load_next_obs=False,
                              seq_length=config.train.seq_length, hdf5_cache_mode="low_dim",
                              hdf5_use_swmr=False)
    item = dataset[0]
    assert item["obs"]["object"].shape == (config.train.seq_length, 10)
    with h5py.File(small_collection.path, "r") as f:
        first = sorted(f[S.DATA], key=lambda n: int(n[len(S.DEMO_PREFIX):]))[0]
        np.testing.assert_array_equal(item["obs"]["object"][0], f[S.DATA][first][S.OBS]["object"][0])


class _NoWindow:
    """What ``mujoco.viewer.launch_passive`` returns, without a window (no display here)."""

    def __init__(self, *args, **kwargs):
        self.opt = type("Option", (), {"geomgroup": [1] * 6})()
        self.cam = type("Camera", (), {})()

    def sync(self):
        pass

    def close(self):
        pass


def _run_playback_script(folder, use_actions: bool, demos: list[str], monkeypatch) -> str:
    """robosuite 1.5's own ``scripts/playback_demonstrations_from_hdf5.py``, run unmodified as its
    ``__main__`` on ``folder/demo.hdf5`` (on-screen renderer and all), with two stand-ins: the
    viewer's window (none can open here) and ``random.choice``, which hands it ``demos`` in turn
    and then ends its endless loop. Returns what it printed."""
    import contextlib
    import io
    import random
    import runpy

    import mujoco.viewer
    import robosuite

    import xrobot.arm.envs.lift  # noqa: F401  registers XLift, as a user's `import xrobot.arm.envs.lift` does

    script = __import__("pathlib").Path(robosuite.__file__).parent / "scripts" / "playback_demonstrations_from_hdf5.py"
    order = iter(demos)
    monkeypatch.setattr(mujoco.viewer, "launch_passive", _NoWindow)
    monkeypatch.setattr(random, "choice", lambda seq: next(order))
    monkeypatch.setattr(sys, "argv", [str(script), "--folder", str(folder)] + (["--use-actions"] if use_actions else []))
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(StopIteration):
        runpy.run_path(str(script), run_name="__main__")
    return out.getvalue()


def test_robosuites_own_playback_script_replays_our_files(small_collection, tmp_path, monkeypatch):
    """The file carries what the script reads (data.attrs env and env_info as robosuite's
    collect_human_demonstrations.py writes them, each demo's model_file): it builds the env with
    its own robosuite.make arguments, and with --use-actions replays every demo's actions with no
    state leaving the stored one (it prints a warning for any step whose state differs at all)."""
    (tmp_path / "demo.hdf5").symlink_to(small_collection.path)  # the script reads FOLDER/demo.hdf5
    with h5py.File(small_collection.path, "r") as f:
        assert f[S.DATA].attrs[S.ROBOSUITE_ENV] == "XLift"
        demos = list(f[S.DATA].keys())
    printed = _run_playback_script(tmp_path, True, demos, monkeypatch)
    assert printed.count("Playing back random episode") == len(demos) + 1  # every demo, then the stop
    assert "diverged" not in printed, printed[:2000]
    printed = _run_playback_script(tmp_path, False, demos[:1], monkeypatch)  # states set one by one
    assert printed.count("Playing back random episode") == 2
