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
