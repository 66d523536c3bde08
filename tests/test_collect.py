"""End to end on a small real collection: layout, replay, resume, video, bad input."""

import json

import numpy as np
import pytest

from xrobot.data import schema as S
from xrobot.data.hdf5 import DemoFile
from xrobot.arm.collect import CollectConfig, collect
from xrobot.arm.envs.lift import make_env_from_args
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


def test_object_is_robosuites_object_state(small_collection):
    """robomimic's ``object`` key (its default low-dim configs ask for it) is the env's own
    ``object-state``: cube_pos, cube_quat, gripper_to_cube_pos, before and after every action."""
    with DemoFile(small_collection.path) as f:
        env = make_env_from_args(f.env_args)
        for name, g in f.iter_demos():
            for group in (S.OBS, S.NEXT_OBS):
                o = g[group]
                parts = np.concatenate([o["cube_pos"][()], o["cube_quat"][()], o["gripper_to_cube_pos"][()]], axis=1)
                np.testing.assert_array_equal(o["object"][()], parts, err_msg=f"{name} {group}")
            env.set_task(int(g.attrs[S.DEMO_TASK]))
            env.reset()
            t = len(g[S.STATES]) // 2
            obs = env.set_state(g[S.STATES][t])
            np.testing.assert_allclose(obs["object-state"], g[S.OBS]["object"][t], atol=1e-8)
        env.close()


def test_env_args_name_every_task_of_the_file_and_nothing_else(small_collection):
    """A file of tasks 0 and 4: its env_args name both, and an env rebuilt from them as robomimic
    rebuilds it (``robosuite.make(env_name, **env_kwargs)``) resets the cube at those two blocks
    only, each of them over 16 resets."""
    import robosuite

    import xrobot.arm.envs.lift  # noqa: F401  registers XLift
    from xrobot.arm.envs.tasks import block_xy

    with DemoFile(small_collection.path) as f:
        args = f.env_args
        info = json.loads(f.attrs[S.ROBOSUITE_ENV_INFO])
    kwargs = args["env_kwargs"]
    assert kwargs["task_ids"] == [0, 4] and kwargs["task_id"] in (0, 4) and args["xrobot"]["task_id"] in (0, 4)
    assert info["task_ids"] == [0, 4]
    env = robosuite.make(args["env_name"], **kwargs)
    seen = []
    for _ in range(16):
        env.reset()
        xy = env.cube_pos()[:2] - env.table_offset[:2]
        near = [k for k in range(9) if np.allclose(xy, block_xy(k), atol=0.01)]
        assert near in ([0], [4]), (xy, near)
        seen.append(near[0])
    assert set(seen) == {0, 4}
    env.set_task(8)  # told a task, it stays there
    for _ in range(3):
        env.reset()
        np.testing.assert_allclose(env.cube_pos()[:2] - env.table_offset[:2], block_xy(8), atol=0.01)
    env.close()


def test_env_args_rebuild_with_robosuite_make(small_collection):
    import robosuite

    from xrobot.arm.envs.lift import register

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


def _decoded(path) -> np.ndarray:
    import av

    with av.open(str(path)) as c:
        return np.stack([fr.to_ndarray(format="rgb24") for fr in c.decode(video=0)])


def rendered_first_frame(path, demo: str, size: int) -> np.ndarray:
    """The camera image of ``demo``'s first stored state, rendered afresh from the file."""
    with DemoFile(path) as f:
        env = make_env_from_args(f.env_args, render=True, image_size=size)
        env.set_task(int(f[demo].attrs[S.DEMO_TASK]))
        env.reset()
        env.set_state(f[demo][S.STATES][0])
        frame = env.render_frame()
    env.close()
    return frame


def test_demo_video_frames_are_the_raw_render(small_collection):
    """A demo video is the camera image and nothing else: frame 0 is the render of the demo's first
    state up to H.264's loss, no caption drawn on it (a caption darkened the top rows to 0.35 and
    wrote the task id there, which a vision policy trained on the export could read)."""
    video = small_collection.videos[0]
    frames = _decoded(video)
    raw = rendered_first_frame(small_collection.path, video.stem, 128).astype(float)
    assert frames.shape[1:] == raw.shape == (128, 128, 3)
    with DemoFile(small_collection.path) as f:
        assert len(frames) == f[video.stem].attrs[S.NUM_SAMPLES] + 1  # one before every action, one after
    diff = np.abs(frames[0].astype(float) - raw)
    band = 128 // 12
    # crf 23 leaves a mean error of 2-4 levels on these 128 px frames; the old caption's band moved its
    # rows by ~95 levels (the whole frame's mean by ~10)
    for rows in (slice(None), slice(0, band), slice(128 - band, None)):
        assert diff[rows].mean() < 6.0, (rows, diff[rows].mean())


def test_lerobot_export_images_are_the_raw_render(small_collection, tmp_path):
    """The exported ``observation.images.*`` frame 0 is the same raw render (no text in the pixels)."""
    pytest.importorskip("pyarrow")
    from xrobot.export import export_lerobot

    video = small_collection.videos[0]
    res = export_lerobot(small_collection.path, tmp_path / "ds", videos="only")
    assert res.episodes == 1 and res.video_keys == ["observation.images.frontview"]
    frames = _decoded(tmp_path / "ds" / "videos" / res.video_keys[0] / "chunk-000" / "file-000.mp4")
    raw = rendered_first_frame(small_collection.path, video.stem, 128).astype(float)
    diff = np.abs(frames[0].astype(float) - raw)
    band = 128 // 12
    for rows in (slice(None), slice(0, band), slice(128 - band, None)):
        assert diff[rows].mean() < 6.0, (rows, diff[rows].mean())


def test_a_caption_is_a_strip_below_the_untouched_image():
    """Report videos' captions: the camera image comes through pixel for pixel, the text lies in an
    added strip of even height (H.264 in yuv420p) below it."""
    from xrobot.video import caption

    frame = np.random.default_rng(0).integers(0, 256, (64, 96, 3), dtype=np.uint8)
    out = caption(frame, "UR5e task 4 ep 0 SUCCESS", (80, 255, 80))
    assert out.shape[0] > 64 and out.shape[0] % 2 == 0 and out.shape[1:] == frame.shape[1:]
    np.testing.assert_array_equal(out[:64], frame)
    strip = out[64:]
    assert (strip[..., 1] > 200).any()  # the green text is drawn, in the strip only


def test_resume_collects_only_what_is_missing(small_collection, tmp_path):
    import shutil

    path = tmp_path / "resume.hdf5"
    shutil.copy(small_collection.path, path)
    again = collect(CollectConfig(robot="UR5e", tasks=[0, 4], episodes=2, seed=3, out=str(path),
                                  progress=False))
    assert again.steps == 0 and again.kept == {0: 2, 4: 2}
    import h5py

    with h5py.File(path, "a") as f:  # as a run killed before it described its new task leaves it
        args = json.loads(f[S.DATA].attrs[S.ENV_ARGS])
        args["env_kwargs"]["task_ids"] = [4]
        f[S.DATA].attrs[S.ENV_ARGS] = json.dumps(args)
    more = collect(CollectConfig(robot="UR5e", tasks=[4], episodes=3, seed=3, out=str(path),
                                 progress=False))
    assert more.kept == {4: 3}
    with DemoFile(path) as f:
        assert f.count_by_task() == {0: 2, 4: 3}
        assert f.env_args["env_kwargs"]["task_ids"] == [0, 4]  # the resumed run names every task held
        attempts = sorted(int(g.attrs[S.DEMO_ATTEMPT]) for _, g in f.iter_demos([4]))
        assert len(set(attempts)) == 3  # the resumed run continued with fresh attempts


def test_a_file_that_holds_enough_is_only_read(small_collection, tmp_path):
    """Asking for what a file already holds reads it and writes nothing, so it works while other
    processes read the file (a table's cells training from it)."""
    import hashlib
    import shutil

    import h5py

    path = tmp_path / "held.hdf5"
    shutil.copy(small_collection.path, path)
    before = hashlib.sha256(path.read_bytes()).hexdigest()
    with h5py.File(path, "r"):  # another reader holds it open
        res = collect(CollectConfig(robot="UR5e", tasks=[0, 4], episodes=2, seed=3, out=str(path), progress=False))
    assert res.steps == 0 and res.kept == {0: 2, 4: 2}
    assert hashlib.sha256(path.read_bytes()).hexdigest() == before


def test_existing_file_of_another_robot_is_refused(small_collection):
    with pytest.raises(XRobotError, match="robot 'UR5e', not 'Sawyer'"):
        collect(CollectConfig(robot="Sawyer", tasks=[0], episodes=1, out=str(small_collection.path),
                              progress=False))
    with DemoFile(small_collection.path) as f:  # and nothing was lost
        assert f.count_by_task() == {0: 2, 4: 2}


@pytest.mark.parametrize("kwargs,match", [
    ({"robot": "Robby"}, "unknown robot 'Robby'; valid choices: Sawyer, UR5e"),
    ({"tasks": "0,9"}, "task id 9 out of range"),
    ({"controller": "torque"}, "unknown controller 'torque'; valid choices: osc, joint"),
    ({"episodes": -1}, "--episodes must be >= 0"),
    ({"out": "/proc/nope/demos.hdf5"}, "cannot create directory|not writable"),
])
def test_bad_input(kwargs, match):
    cfg = CollectConfig(**{"robot": "UR5e", "tasks": [0], "episodes": 1, **kwargs})
    with pytest.raises(XRobotError, match=match):
        collect(cfg)


def test_a_robot_the_expert_cannot_lift_with_is_refused(monkeypatch):
    """No robot is one today (Jaco was until its gripper fix); the refusal stays for the next."""
    import xrobot.arm.collect

    monkeypatch.setattr(xrobot.arm.collect, "NO_EXPERT_ROBOTS", ("Jaco",))
    with pytest.raises(XRobotError, match="cannot lift the cube with Jaco's gripper; robots it collects on: "
                                          "Sawyer, UR5e, Panda, IIWA, Kinova3$"):
        collect(CollectConfig(robot="Jaco", tasks=[0], episodes=1))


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
    deadline = time.time() + 600  # a loaded machine collects a demo in tens of seconds
    while time.time() < deadline and (not out.exists() or out.stat().st_size < 200_000):
        time.sleep(0.5)  # wait until a few demos have landed (the file is committed every few seconds)
    assert out.exists(), "no demo was committed in time"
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


# ---- bad --out files and options: refused before a simulator is built or a byte is written --
@pytest.fixture
def no_simulator(monkeypatch):
    """Fail the test if collection builds an environment."""
    import xrobot.arm.envs.lift as lift  # collection builds its envs through lift.make_env

    def refuse(*args, **kwargs):
        raise AssertionError("a simulator was built before the refusal")

    monkeypatch.setattr(lift, "make_env", refuse)


def _robomimic_file(path):
    import h5py

    with h5py.File(path, "w") as f:
        f.create_dataset("data/demo_0/actions", data=np.zeros((3, 7)))
        f["data"].attrs["env_args"] = "{}"


def _other_hdf5(path):
    import h5py

    with h5py.File(path, "w") as f:
        f.create_dataset("weights", data=np.arange(5.0))


def _demo_file_of_model_version_2(path):
    from conftest import synthetic_header
    from xrobot.data.hdf5 import DemoWriter

    header = {**synthetic_header("UR5e", "osc"), S.FILE_MODEL_VERSION: 2}
    DemoWriter(path, header).close()


@pytest.mark.parametrize("make,match", [
    (_robomimic_file, "is an HDF5 file but not an xrobot demo file \\(it holds 1 demos in robomimic's layout"),
    (_other_hdf5, "is an HDF5 file but not an xrobot demo file \\(it has no data/ group"),
    (lambda p: p.write_text("hello"), "is not an HDF5 file"),
    (_demo_file_of_model_version_2, "collected on simulation model version 2, this xrobot simulates version"),
])
def test_out_file_that_is_not_a_matching_demo_file_is_refused_untouched(tmp_path, no_simulator, make, match):
    out = tmp_path / "file.hdf5"
    make(out)
    before = out.read_bytes()
    with pytest.raises(XRobotError, match=match) as err:
        collect(CollectConfig(robot="UR5e", tasks=[0], episodes=1, out=str(out), progress=False))
    assert str(out) in str(err.value) and "\n" not in str(err.value)
    assert out.read_bytes() == before


def test_bad_seed_is_refused_before_any_file_exists(tmp_path, no_simulator):
    out = tmp_path / "seed.hdf5"
    with pytest.raises(XRobotError, match="--seed must be an integer >= 0, got -1"):
        collect(CollectConfig(robot="UR5e", tasks=[0], episodes=1, seed=-1, out=str(out), progress=False))
    assert not out.exists()


def test_zero_episodes_is_a_no_op_with_a_sane_summary(tmp_path, no_simulator):
    out = tmp_path / "none" / "zero.hdf5"
    res = collect(CollectConfig(robot="UR5e", tasks=[0, 4], episodes=0, out=str(out), progress=False))
    assert res.kept == {0: 0, 4: 0} and res.steps == 0
    text = res.summary()
    assert "nan" not in text and "0 demos" in text
    assert not out.exists() and not out.parent.exists()


def test_cli_refusals_are_one_line_with_exit_2(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "robomimic.hdf5"
    _robomimic_file(out)
    before = out.read_bytes()
    fresh = tmp_path / "fresh.hdf5"
    for args, named in ((["--out", str(out)], str(out)), (["--out", str(fresh), "--seed", "-1"], "--seed")):
        run = subprocess.run([sys.executable, "-m", "xrobot.cli", "collect", "--robot", "UR5e", "--tasks", "0",
                              "--episodes", "1", *args], capture_output=True, text=True, timeout=120)
        assert run.returncode == 2, run.stderr
        lines = [line for line in run.stderr.splitlines() if line.strip()]
        assert len(lines) == 1 and lines[0].startswith("xrobot collect: error:") and named in lines[0]
    assert out.read_bytes() == before and not fresh.exists()


def test_progress_in_a_log_is_lines_not_carriage_returns(monkeypatch):
    import io

    from xrobot.arm.progress import Progress

    monkeypatch.delenv("XROBOT_PROGRESS", raising=False)
    log = io.StringIO()  # not a terminal
    bar = Progress(40, "collect UR5e/osc", "demos", True, stream=log)
    for _ in range(40):
        bar.note("expert success 100%")
        bar.update(1)
    bar.close()
    lines = log.getvalue().splitlines()
    assert "\r" not in log.getvalue() and len(lines) == 20
    assert lines[-1].startswith("collect UR5e/osc: 40/40 demos, expert success 100%")
    monkeypatch.setenv("XROBOT_PROGRESS", "off")
    quiet = io.StringIO()
    Progress(5, "x", "demos", True, stream=quiet).update(5)
    assert quiet.getvalue() == ""
