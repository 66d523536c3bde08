import h5py
import numpy as np
import pytest

from conftest import synthetic_episode, synthetic_header
from xrobot.data import schema as S
from xrobot.data.dataset import load_demo_arrays
from xrobot.data.hdf5 import DemoFile, DemoWriter
from xrobot.arm.envs.robots import MODEL_VERSION
from xrobot.errors import XRobotError


def test_layout_is_robomimic(tmp_path):
    path = tmp_path / "d.hdf5"
    with DemoWriter(path, synthetic_header()) as w:
        for i, k in enumerate([0, 0, 3]):
            w.add(synthetic_episode(k, i, length=5 + i))
    with h5py.File(path, "r") as f:
        assert f["data"].attrs["total"] == 5 + 6 + 7
        assert set(f["data"].keys()) == {"demo_0", "demo_1", "demo_2"}
        g = f["data/demo_2"]
        assert g.attrs["num_samples"] == 7 and g["actions"].shape == (7, 4)
        assert g["dones"][()].tolist() == [0] * 6 + [1]
        assert "model_file" in g.attrs and g.attrs["task_id"] == 3
        assert [n.decode() for n in f["mask/task_0"][()]] == ["demo_0", "demo_1"]
        assert [n.decode() for n in f["mask/task_3"][()]] == ["demo_2"]
        assert g["obs/robot0_eef_pos"].shape == (7, 3)


def test_reopen_with_other_robot_or_controller_is_refused(tmp_path):
    path = tmp_path / "d.hdf5"
    DemoWriter(path, synthetic_header("Sawyer", "osc")).close()
    with pytest.raises(XRobotError, match="robot 'Sawyer', not 'UR5e'"):
        DemoWriter(path, synthetic_header("UR5e", "osc"))
    with pytest.raises(XRobotError, match="controller 'osc', not 'joint'"):
        DemoWriter(path, synthetic_header("Sawyer", "joint"))


def test_incomplete_demo_is_dropped_on_reopen(tmp_path):
    path = tmp_path / "d.hdf5"
    with DemoWriter(path, synthetic_header()) as w:
        w.add(synthetic_episode(0, 0))
        w.add(synthetic_episode(1, 1))
    # simulate a kill after the datasets were written but before the demo was marked complete
    with h5py.File(path, "a") as f:
        del f["data/demo_1"].attrs[S.DEMO_COMPLETE]
    with DemoWriter(path, synthetic_header()) as w:
        assert w.demo_names() == ["demo_0"]
        assert w.count_by_task() == {0: 1}
        assert w.data.attrs["total"] == 7
        assert "task_1" not in w.f["mask"]
        assert w.add(synthetic_episode(1, 2)) == "demo_1"


def test_stats_survive_reopen(tmp_path):
    path = tmp_path / "d.hdf5"
    with DemoWriter(path, synthetic_header()) as w:
        w.record_attempt(synthetic_episode(2, 0, success=False))
        ep = synthetic_episode(2, 1)
        w.record_attempt(ep)
        w.add(ep)
    with DemoFile(path) as f:
        st = f.stats()[2]
        assert (st.attempts, st.failures, st.last_attempt) == (2, 1, 1)


def test_load_demo_arrays(tmp_path):
    path = tmp_path / "d.hdf5"
    eps = [synthetic_episode(k, i, length=4 + i) for i, k in enumerate([0, 1, 0, 2])]
    with DemoWriter(path, synthetic_header()) as w:
        for ep in eps:
            w.add(ep)
    arr = load_demo_arrays(path, tasks=[0, 2])
    assert arr.num_episodes == 3 and len(arr) == 4 + 6 + 7
    assert arr.states.shape[1] == arr.layout.dim == 20
    np.testing.assert_array_equal(arr.actions[:4], eps[0].actions)
    np.testing.assert_array_equal(arr.next_states[:3], arr.states[1:4])
    assert arr.tasks.tolist() == [0] * 4 + [0] * 6 + [2] * 7
    one = load_demo_arrays(path, tasks=[0], max_demos_per_task=1)
    assert one.num_episodes == 1 and len(one) == 4
    sub = arr.select_tasks([2])
    assert sub.episode_starts.tolist() == [0] and len(sub) == 7
    full = load_demo_arrays(path, tasks=[0, 2], object_state=True)
    assert full.states.shape[1] == 30
    # only the blocks asked for, appended after the robot's own state, values those of the full layout
    rel = load_demo_arrays(path, tasks=[0, 2], extra_keys=("gripper_to_cube_pos",))
    assert rel.layout.keys == arr.layout.keys + ("gripper_to_cube_pos",) and rel.states.shape[1] == 23
    np.testing.assert_array_equal(rel.states[:, :20], arr.states)
    np.testing.assert_array_equal(rel.states[:, 20:], full.states[:, full.layout.slices()["gripper_to_cube_pos"]])
    with pytest.raises(XRobotError, match="no extra state block 'robot0_eef_pos'"):
        load_demo_arrays(path, extra_keys=("robot0_eef_pos",))
    with pytest.raises(XRobotError, match="no demos of tasks"):
        load_demo_arrays(path, tasks=[5])


def test_not_a_demo_file(tmp_path):
    with pytest.raises(XRobotError, match="does not exist"):
        DemoFile(tmp_path / "missing.hdf5")
    (tmp_path / "junk.hdf5").write_text("not hdf5")
    with pytest.raises(XRobotError, match="cannot read"):
        DemoFile(tmp_path / "junk.hdf5")


def test_file_of_another_model_version_is_refused(tmp_path):
    path = tmp_path / "d.hdf5"
    old = synthetic_header()
    old.pop(S.FILE_MODEL_VERSION)  # files written before versioning count as version 1
    DemoWriter(path, old).close()
    with pytest.raises(XRobotError, match=f"simulation model version 1, this xrobot simulates version {MODEL_VERSION}"):
        DemoWriter(path, synthetic_header())
    with DemoFile(path) as f:
        assert f.model_version == 1


def test_empty_files_may_receive_demos(tmp_path):
    from xrobot.data.hdf5 import check_demo_file_for_writing

    zero = tmp_path / "zero.hdf5"
    zero.write_bytes(b"")  # as `touch` or `mktemp` leave it
    blank = tmp_path / "blank.hdf5"
    h5py.File(blank, "w").close()
    for path in (zero, blank, tmp_path / "new.hdf5"):
        check_demo_file_for_writing(path, "Sawyer", "osc", MODEL_VERSION)
    for path in (zero, blank):
        with DemoWriter(path, synthetic_header()) as w:
            w.add(synthetic_episode(0, 0))
        with DemoFile(path) as f:
            assert f.count_by_task() == {0: 1}


def test_files_that_may_not_receive_demos(tmp_path):
    from xrobot.data.hdf5 import check_demo_file_for_writing

    old = tmp_path / "format1.hdf5"
    DemoWriter(old, synthetic_header()).close()
    with h5py.File(old, "a") as f:
        del f["data"].attrs[S.FILE_FORMAT]  # written before the format was versioned: format 1
    before = old.read_bytes()
    with pytest.raises(XRobotError, match="is in xrobot demo format 1, this xrobot writes format 2"):
        check_demo_file_for_writing(old, "Sawyer", "osc", MODEL_VERSION)
    assert old.read_bytes() == before
    with pytest.raises(XRobotError, match="is a directory"):
        check_demo_file_for_writing(tmp_path, "Sawyer", "osc", MODEL_VERSION)
    with pytest.raises(XRobotError, match="holds controller 'osc', not 'joint'"):
        check_demo_file_for_writing(_written(tmp_path), "Sawyer", "joint", MODEL_VERSION)


def _written(tmp_path):
    path = tmp_path / "written.hdf5"
    DemoWriter(path, synthetic_header()).close()
    return path


def test_next_obs_and_float64_actions(tmp_path):
    path = tmp_path / "d.hdf5"
    ep = synthetic_episode(0, 0, length=5)
    ep.actions = ep.actions.astype(np.float64) + 1e-12  # not representable in float32
    ep.next_obs = {k: v + 1.0 for k, v in ep.obs.items()}
    with DemoWriter(path, synthetic_header()) as w:
        w.add(ep)
        w.add(synthetic_episode(0, 1))  # without next_obs: no next_obs group
    with h5py.File(path, "r") as f:
        g = f["data/demo_0"]
        assert f["data"].attrs[S.FILE_FORMAT] == S.FORMAT_VERSION
        np.testing.assert_array_equal(g["actions"][()], ep.actions)
        np.testing.assert_array_equal(g["next_obs/robot0_eef_pos"][()], ep.next_obs["robot0_eef_pos"])
        assert "next_obs" not in f["data/demo_1"]


def test_demos_load_in_task_and_attempt_order_whatever_order_they_were_written(tmp_path):
    """Collection workers write demos in the order they finish; training must not depend on it."""
    from conftest import synthetic_episode, synthetic_header

    order = [(0, 0), (1, 0), (0, 1), (1, 1), (0, 2)]
    files = []
    for name, written in (("a", order), ("b", list(reversed(order)))):
        path = tmp_path / f"{name}.hdf5"
        with DemoWriter(path, synthetic_header()) as w:
            for task, attempt in written:
                w.add(synthetic_episode(task, attempt, length=3 + attempt, rng=np.random.default_rng(10 * task + attempt)))
        files.append(load_demo_arrays(path))
    a, b = files
    assert np.array_equal(a.states, b.states) and np.array_equal(a.actions, b.actions)
    assert a.tasks.tolist() == [0] * (3 + 4 + 5) + [1] * (3 + 4)
