"""End to end on a small real collection: layout, replay, resume, video, bad input."""

import json

import numpy as np
import pytest

from xrobot.data import schema as S
from xrobot.data.hdf5 import DemoFile
from xrobot.demos.collect import CollectConfig, collect
from xrobot.envs.lift import make_env_from_args
from xrobot.errors import XRobotError

pytestmark = pytest.mark.sim


def test_collection_layout_and_summary(small_collection):
    res = small_collection
    assert res.kept == {0: 2, 4: 2}
    with DemoFile(res.path) as f:
        assert f.robot == "UR5e" and f.controller == "osc"
        assert f.count_by_task() == {0: 2, 4: 2}
        attrs = f.attrs
        assert json.loads(attrs[S.FILE_STATE_LAYOUT])["sizes"] == [6, 6, 6, 3, 4, 6, 6]
        for name, g in f.iter_demos():
            n = g.attrs[S.NUM_SAMPLES]
            assert g[S.ACTIONS].shape == (n, 4) and np.all(np.abs(g[S.ACTIONS][()]) <= 1)
            assert g[S.STATES].shape[0] == n and g[S.DONES][-1] == 1
            assert g.attrs[S.MODEL_FILE].startswith("<mujoco")
            assert 30 < n < 150
    assert "expert success" in res.summary()


def test_stored_states_replay_to_stored_observations(small_collection):
    with DemoFile(small_collection.path) as f:
        env = make_env_from_args(f.env_args)
        for name, g in f.iter_demos():
            env.set_task(int(g.attrs[S.DEMO_TASK]))
            env.reset()
            states = g[S.STATES][()]
            for t in (0, len(states) // 2, len(states) - 1):
                obs = env.set_state(states[t])
                for key in ("robot0_eef_pos", "robot0_joint_pos_cos", "robot0_gripper_qpos", "cube_pos"):
                    np.testing.assert_allclose(obs[key], g[S.OBS][key][t], atol=1e-8, err_msg=f"{name} {key} t={t}")


def test_env_args_rebuild_with_robosuite_make(small_collection):
    import robosuite

    from xrobot.envs import register

    register()
    with DemoFile(small_collection.path) as f:
        args = f.env_args
    env = robosuite.make(args["env_name"], **args["env_kwargs"])
    assert type(env).__name__ == "XLift" and env.robots[0].name == "UR5e"


def test_video_is_h264(small_collection):
    import av

    assert len(small_collection.videos) == 1
    with av.open(str(small_collection.videos[0])) as c:
        stream = c.streams.video[0]
        assert stream.codec_context.name == "h264" and stream.width == 128
        assert sum(1 for _ in c.decode(video=0)) > 30


def test_resume_collects_only_what_is_missing(small_collection, tmp_path):
    import shutil

    path = tmp_path / "resume.hdf5"
    shutil.copy(small_collection.path, path)
    again = collect(CollectConfig(robot="UR5e", tasks=[0, 4], episodes=2, seed=3, out=str(path),
                                  progress=False))
    assert again.steps == 0 and again.kept == {0: 2, 4: 2}
    more = collect(CollectConfig(robot="UR5e", tasks=[4], episodes=3, seed=3, out=str(path),
                                 progress=False))
    assert more.kept == {4: 3}
    with DemoFile(path) as f:
        assert f.count_by_task() == {0: 2, 4: 3}
        attempts = sorted(int(g.attrs[S.DEMO_ATTEMPT]) for _, g in f.iter_demos([4]))
        assert len(set(attempts)) == 3  # the resumed run continued with fresh attempts


def test_existing_file_of_another_robot_is_refused(small_collection):
    with pytest.raises(XRobotError, match="robot 'UR5e', not 'Sawyer'"):
        collect(CollectConfig(robot="Sawyer", tasks=[0], episodes=1, out=str(small_collection.path),
                              progress=False))
    with DemoFile(small_collection.path) as f:  # and nothing was lost
        assert f.count_by_task() == {0: 2, 4: 2}


@pytest.mark.parametrize("kwargs,match", [
    ({"robot": "Robby"}, "unknown robot 'Robby'; valid choices: Sawyer, UR5e"),
    ({"robot": "Jaco"}, "cannot lift the cube with Jaco's gripper; robots it collects on: Sawyer, UR5e, Panda"),
    ({"tasks": "0,9"}, "task id 9 out of range"),
    ({"controller": "torque"}, "unknown controller 'torque'; valid choices: osc, joint"),
    ({"episodes": -1}, "--episodes must be >= 0"),
    ({"out": "/proc/nope/demos.hdf5"}, "cannot create directory|not writable"),
])
def test_bad_input(kwargs, match):
    cfg = CollectConfig(**{"robot": "UR5e", "tasks": [0], "episodes": 1, **kwargs})
    with pytest.raises(XRobotError, match=match):
        collect(cfg)


def test_killed_collection_resumes(tmp_path):
    """SIGTERM mid-collection: exit 130, every complete demo kept, the rerun completes the rest."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "killed.hdf5"
    cmd = [sys.executable, "-m", "xrobot.cli", "collect", "--robot", "UR5e", "--tasks", "0,4",
           "--episodes", "6", "--out", str(out), "--no-progress", "--seed", "7"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and (not out.exists() or out.stat().st_size < 200_000):
        time.sleep(0.5)  # wait until a few demos have landed
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "rerun the same command to resume" in stdout
    with DemoFile(out) as f:
        partial = f.count_by_task()
    assert 0 < sum(partial.values()) < 12
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    with DemoFile(out) as f:
        assert f.count_by_task() == {0: 6, 4: 6}
