"""``xrobot export --format lerobot``: the files of a LeRobot v3.0 dataset, checked without LeRobot.

LeRobot itself (0.6: Python >= 3.12, numpy >= 2) cannot be installed beside robosuite's numpy < 2,
so loading the exported datasets with ``LeRobotDataset`` is ``scripts/check_lerobot_export.py``'s
job, run in a venv of its own; here: info.json (LeRobot's fields only) and meta/xrobot.json, the
parquet tables' columns and values against the HDF5 file,
the tasks and episodes tables, the statistics, and the video's frames on the dataset's clock.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow", reason="the export extra (pyarrow) is not installed")
import pyarrow.parquet as pq  # noqa: E402

from conftest import synthetic_episode, synthetic_header  # noqa: E402
from xrobot.data import schema as S  # noqa: E402
from xrobot.data.hdf5 import DemoWriter  # noqa: E402
from xrobot.data.layout import StateLayout  # noqa: E402
from xrobot.errors import XRobotError  # noqa: E402
from xrobot.export import export, export_lerobot  # noqa: E402
from xrobot.export.cli import add_export_command  # noqa: E402
from xrobot.export.lerobot import MAZE_CONTROL_FREQ  # noqa: E402
from xrobot.video import write_mp4  # noqa: E402

H, W = 48, 64


def _gray(value: int) -> np.ndarray:
    """A flat frame whose brightness names it (H.264 keeps a flat grey within a few levels)."""
    return np.full((H, W, 3), value % 256, np.uint8)


def _robot_file(tmp_path, lengths=(5, 7, 6), tasks=(4, 0, 4), videos=(0, 1, 2)):
    """A synthetic robot demo file at 20 Hz whose demo ``i``'s video frame ``t`` has brightness
    ``40 i + 5 t`` (T + 1 frames, as the collector renders them)."""
    path = tmp_path / "Sawyer_osc.hdf5"
    header = synthetic_header()
    header[S.ENV_ARGS] = json.dumps({"env_name": "XLift", "env_kwargs": {"control_freq": 20},
                                     "xrobot": {"control_freq": 20, "camera": "frontview"}})
    with DemoWriter(path, header) as w:
        for i, (n, k) in enumerate(zip(lengths, tasks)):
            ep = synthetic_episode(k, i, length=n)
            ep.block_xy = (0.1 * (k // 3 - 1), 0.1 * (k % 3 - 1))
            ep.rewards = np.linspace(0, 1, n).astype(np.float32)
            w.add(ep)
    for i in videos:
        write_mp4(path.with_name(path.stem + "_videos") / f"demo_{i}.mp4",
                  [_gray(40 * i + 5 * t) for t in range(lengths[i] + 1)], fps=20)
    return path


def _maze_file(tmp_path, lengths=(6, 9)):
    """A synthetic maze file (PointMaze, 100 Hz) whose videos are recorded at every other step, at
    50 fps, as ``maze.collect`` writes them: video frame ``j`` is step ``2 j``."""
    path = tmp_path / "umaze_point.hdf5"
    layout = StateLayout(("pos", "vel"), (2, 2)).to_json()
    cells = [[1, 1], [1, 2], [1, 3], [2, 3], [3, 1], [3, 2], [3, 3]]
    header = {S.FILE_ROBOT: "point", S.FILE_CONTROLLER: "force", S.FILE_SEED: 0,
              S.ENV_ARGS: json.dumps({"env_name": "PointMaze_UMaze-v3", "type": "gymnasium-robotics",
                                      "xrobot_maze": {"maze": "umaze", "cells": cells}}),
              S.FILE_STATE_LAYOUT: layout, S.FILE_OBJECT_LAYOUT: layout, S.FILE_VERSION: "test"}
    rng = np.random.default_rng(0)
    from xrobot.data.hdf5 import Episode

    with DemoWriter(path, header) as w:
        for i, n in enumerate(lengths):
            w.add(Episode(task_id=4 - 4 * i, seed=0, attempt=i, actions=rng.uniform(-1, 1, (n, 2)).astype(np.float32),
                          states=rng.normal(size=(n, 4)), rewards=np.zeros(n, np.float32),
                          obs={"pos": rng.normal(size=(n, 2)), "vel": rng.normal(size=(n, 2))},
                          success=True, unstable=False, block_xy=(0.0, 0.0)))
    for i, n in enumerate(lengths):
        frames = [_gray(100 * i + 6 * t) for t in range(n + 1)][::2]
        write_mp4(path.with_name(path.stem + "_videos") / f"demo_{i}.mp4", frames, fps=50)
    return path


def _video(path):
    import av

    with av.open(str(path)) as c:
        s = c.streams.video[0]
        frames = [f.to_ndarray(format="rgb24") for f in c.decode(s)]
        return np.array([f.mean() for f in frames]), float(s.average_rate), frames[0].shape


def test_robot_file_exports_lerobot_v3_layout_with_the_hdf5_values(tmp_path):
    src = _robot_file(tmp_path)
    out = tmp_path / "ds"
    res = export_lerobot(src, out)
    assert (res.episodes, res.frames, res.tasks, res.fps) == (3, 18, 2, 20) and res.video_keys
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 20 and info["robot_type"] == "Sawyer"
    assert (info["total_episodes"], info["total_frames"], info["total_tasks"]) == (3, 18, 2)
    assert info["splits"] == {"train": "0:3"} and info["chunks_size"] == 1000
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert info["video_path"] == "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    feats = info["features"]
    layout = StateLayout.from_json(synthetic_header()[S.FILE_STATE_LAYOUT])
    names = feats["observation.state"]["names"]
    assert feats["observation.state"]["shape"] == [layout.dim] == [len(names)]
    assert names[:4] == ["robot0_joint_pos_cos.0", "robot0_joint_pos_cos.1", "robot0_joint_pos_cos.2",
                         "robot0_joint_pos_sin.0"] and "robot0_eef_quat.3" in names
    assert feats["observation.environment_state"]["names"][:3] == ["cube_pos.0", "cube_pos.1", "cube_pos.2"]
    assert feats["action"]["names"] == ["dx", "dy", "dz", "gripper"]
    cam = feats["observation.images.frontview"]
    assert cam["dtype"] == "video" and cam["shape"] == [H, W, 3] and cam["info"]["video.fps"] == 20
    assert cam["info"]["video.codec"] == "h264" and cam["info"]["video.height"] == H
    for key in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
        assert feats[key]["shape"] == [1]
    # LeRobot's fields only (0.6 warns about and drops any other); ours lie in meta/xrobot.json
    assert set(info) == {"codebase_version", "robot_type", "total_episodes", "total_frames", "total_tasks",
                         "chunks_size", "data_files_size_in_mb", "video_files_size_in_mb", "fps", "splits",
                         "data_path", "video_path", "features"}
    ours = json.loads((out / "meta" / "xrobot.json").read_text())
    assert ours["task_ids"] == [0, 4] and ours["state_layout"]["keys"] == list(layout.keys)
    assert ours["source_file"] == "Sawyer_osc.hdf5" and ours["env_args"]["env_name"] == "XLift"

    data = pq.read_table(out / "data" / "chunk-000" / "file-000.parquet")
    assert data.column_names == ["observation.state", "observation.environment_state", "action", "next.reward",
                                 "next.done", "timestamp", "frame_index", "episode_index", "index", "task_index"]
    assert data.schema.field("observation.state").type == pa.list_(pa.float32(), layout.dim)
    assert data.schema.field("timestamp").type == pa.float32()
    assert data.schema.field("next.done").type == pa.bool_()
    d = data.to_pydict()
    assert d["index"] == list(range(18)) and d["episode_index"] == [0] * 5 + [1] * 7 + [2] * 6
    assert d["frame_index"] == list(range(5)) + list(range(7)) + list(range(6))
    np.testing.assert_allclose(d["timestamp"], np.array(d["frame_index"]) / 20, atol=1e-6)
    assert d["task_index"] == [1] * 5 + [0] * 7 + [1] * 6  # task ids 0, 4 -> task_index 0, 1
    assert [i for i, v in enumerate(d["next.done"]) if v] == [4, 11, 17]
    from xrobot.data.hdf5 import DemoFile

    with DemoFile(src) as f:
        obj = StateLayout.from_json(f.attrs[S.FILE_OBJECT_LAYOUT])
        rows = 0
        for name in f.demos():
            g = f[name]
            obs = {k: g[S.OBS][k][()] for k in obj.keys}
            n = len(g[S.ACTIONS])
            np.testing.assert_array_equal(np.array(d["observation.state"][rows:rows + n], np.float32), layout.flatten(obs))
            np.testing.assert_array_equal(np.array(d["action"][rows:rows + n], np.float32), g[S.ACTIONS][()])
            np.testing.assert_array_equal(np.array(d["observation.environment_state"][rows:rows + n], np.float32),
                                          np.concatenate([obs[k] for k in ("cube_pos", "cube_quat", "gripper_to_cube_pos")],
                                                         axis=1).astype(np.float32))
            np.testing.assert_array_equal(np.array(d["next.reward"][rows:rows + n], np.float32), g[S.REWARDS][()])
            rows += n

    eps = pq.read_table(out / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist()
    assert [e["episode_index"] for e in eps] == [0, 1, 2] and [e["xrobot/demo"] for e in eps] == ["demo_0", "demo_1", "demo_2"]
    assert [(e["dataset_from_index"], e["dataset_to_index"], e["length"]) for e in eps] == [(0, 5, 5), (5, 12, 7), (12, 18, 6)]
    assert all(e["data/chunk_index"] == e["data/file_index"] == 0 for e in eps)
    key = "videos/observation.images.frontview"
    assert [(e[f"{key}/from_timestamp"], e[f"{key}/to_timestamp"]) for e in eps] == [(0.0, 0.25), (0.25, 0.6), (0.6, 0.9)]
    assert eps[0]["tasks"] == ["lift the cube at (+0.00, +0.00) m from the table centre (task 4)"]
    assert eps[1]["tasks"] == ["lift the cube at (-0.10, -0.10) m from the table centre (task 0)"]
    assert eps[0]["stats/action/count"] == [5]

    tasks = pq.read_table(out / "meta" / "tasks.parquet")
    assert tasks.column("task_index").to_pylist() == [0, 1]
    assert tasks.column("__index_level_0__").to_pylist() == [eps[1]["tasks"][0], eps[0]["tasks"][0]]
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["__index_level_0__"]

    stats = json.loads((out / "meta" / "stats.json").read_text())
    actions = np.array(d["action"], np.float64)
    np.testing.assert_allclose(stats["action"]["mean"], actions.mean(0), atol=1e-9)
    np.testing.assert_allclose(stats["action"]["std"], actions.std(0), atol=1e-9)
    np.testing.assert_allclose(stats["action"]["min"], actions.min(0))
    assert stats["action"]["count"] == [18] and set(stats["action"]) >= {"q01", "q50", "q99"}
    assert np.array(stats["observation.images.frontview"]["mean"]).shape == (3, 1, 1)

    # the camera: every demo's frames in order, one per step, frame t before action t
    means, rate, shape = _video(out / "videos" / "observation.images.frontview" / "chunk-000" / "file-000.mp4")
    assert rate == 20 and shape == (H, W, 3) and len(means) == 18
    want = [40 * i + 5 * t for i, n in enumerate((5, 7, 6)) for t in range(n)]
    np.testing.assert_allclose(means, want, atol=3)
    cam_stats = stats["observation.images.frontview"]  # over the frames as exported, in [0, 1]
    assert cam_stats["count"] == [18]
    np.testing.assert_allclose(np.ravel(cam_stats["mean"]), np.mean(want) / 255, atol=3 / 255)
    np.testing.assert_allclose(np.ravel(cam_stats["max"]), max(want) / 255, atol=4 / 255)
    np.testing.assert_allclose(np.ravel(cam_stats["q50"]), np.median(want) / 255, atol=6 / 255)


def test_maze_file_videos_land_on_the_control_clock(tmp_path):
    """A maze file: 100 fps (PointMaze), goal-cell tasks, and its every-other-step videos stretched
    so that dataset frame t shows step t // 2 * 2."""
    src = _maze_file(tmp_path)
    out = tmp_path / "ds"
    res = export_lerobot(src, out)
    assert res.fps == 100 and res.robot_type == "point" and res.video_keys == ["observation.images.top"]
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["features"]["observation.state"]["names"] == ["pos.0", "pos.1", "vel.0", "vel.1"]
    assert info["features"]["action"]["names"] == ["force_x", "force_y"]
    assert "observation.environment_state" not in info["features"]
    eps = pq.read_table(out / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist()
    assert eps[0]["tasks"] == ["reach goal cell (3, 1) of the umaze maze (goal 4)"]
    assert eps[1]["tasks"] == ["reach goal cell (1, 1) of the umaze maze (goal 0)"]
    means, rate, _ = _video(out / "videos" / "observation.images.top" / "chunk-000" / "file-000.mp4")
    assert rate == 100 and len(means) == 15
    want = [100 * i + 6 * (t // 2 * 2) for i, n in enumerate((6, 9)) for t in range(n)]
    np.testing.assert_allclose(means, want, atol=3)


def test_video_modes_partial_videos_and_selection(tmp_path):
    src = _robot_file(tmp_path, videos=(1,))  # as a collection with --video 1 beyond demo 0
    res = export_lerobot(src, tmp_path / "auto")
    assert res.video_keys == [] and res.episodes == 3 and "1 of the 3 exported demos" in res.notes[0]
    info = json.loads((tmp_path / "auto" / "meta" / "info.json").read_text())
    assert info["video_path"] is None and not any(v["dtype"] == "video" for v in info["features"].values())
    assert not (tmp_path / "auto" / "videos").exists()
    res = export_lerobot(src, tmp_path / "only", videos="only")
    assert res.video_keys == ["observation.images.frontview"] and (res.episodes, res.frames) == (1, 7)
    eps = pq.read_table(tmp_path / "only" / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist()
    assert [e["xrobot/demo"] for e in eps] == ["demo_1"]
    res = export_lerobot(src, tmp_path / "first2", videos="none", max_episodes=2)
    assert (res.episodes, res.frames, res.video_keys) == (2, 12, [])
    assert "frontview" not in res.summary() and "format v3.0" in res.summary()


def test_bad_requests_are_one_line_errors_before_anything_is_written(tmp_path):
    src = _robot_file(tmp_path)
    with pytest.raises(XRobotError, match=r"unknown export format 'rlds'; valid choices: lerobot"):
        export(src, tmp_path / "x", format="rlds")
    with pytest.raises(XRobotError, match=r"unknown video mode 'all'; valid choices: auto, only, none"):
        export(src, tmp_path / "x", videos="all")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "keep.txt").write_text("mine")
    with pytest.raises(XRobotError, match="holds files that xrobot export did not write"):
        export(src, tmp_path / "full")
    with pytest.raises(XRobotError, match="holds files that xrobot export did not write .'keep.txt'."):
        export(src, tmp_path / "full", overwrite=True)  # --overwrite replaces an export, not the user's files
    assert (tmp_path / "full" / "keep.txt").read_text() == "mine"
    export(src, tmp_path / "ours")
    with pytest.raises(XRobotError, match="is not empty .an earlier export.; choose another --out or pass --overwrite"):
        export(src, tmp_path / "ours")
    assert export(src, tmp_path / "ours", overwrite=True, max_episodes=1).episodes == 1
    assert (tmp_path / "ours" / "meta" / "info.json").exists()
    with pytest.raises(XRobotError, match="does not exist"):
        export(tmp_path / "nope.hdf5", tmp_path / "y")
    no_freq = tmp_path / "nofreq" / "Sawyer_osc.hdf5"
    with DemoWriter(no_freq, synthetic_header()) as w:  # env_args "{}": no control frequency recorded
        w.add(synthetic_episode(0, 0))
    with pytest.raises(XRobotError, match="records no control frequency.*pass --fps"):
        export(no_freq, tmp_path / "z")
    assert export(no_freq, tmp_path / "z", fps=10).fps == 10
    assert not any(p.name.endswith(".partial") for p in tmp_path.iterdir())


def test_the_export_command_parses_and_runs(tmp_path, capsys):
    src = _robot_file(tmp_path)
    parser = argparse.ArgumentParser(prog="xrobot")
    add_export_command(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["export", str(src), "--format", "lerobot", "--out", str(tmp_path / "ds"),
                              "--no-progress"])
    assert args.func(args) == 0
    assert "wrote LeRobot dataset (format v3.0)" in capsys.readouterr().out
    bad = parser.parse_args(["export", str(src), "--format", "zarr", "--out", str(tmp_path / "ds2")])
    with pytest.raises(XRobotError, match="unknown export format 'zarr'"):
        bad.func(bad)


def test_maze_control_frequencies_are_the_envs():
    from maze.envs import MazeDomainEnv

    for domain, prefix in (("point", "PointMaze"), ("ant", "AntMaze")):
        env = MazeDomainEnv("umaze", domain)
        assert env.agent.env_id.startswith(prefix)
        assert MAZE_CONTROL_FREQ[prefix] == pytest.approx(1.0 / env.dt)
        env.close()


def test_a_real_maze_collection_exports_frame_for_frame(tmp_path):
    from maze.collect import MazeCollectConfig, collect

    path = tmp_path / "umaze_point-swap.hdf5"
    collect(MazeCollectConfig(maze="umaze", domain="point-swap", goals="6", episodes=1, video=1,
                              video_size=64, out=str(path), progress=False))
    res = export_lerobot(path, tmp_path / "ds")
    assert res.video_keys == ["observation.images.top"] and res.fps == 100
    data = pq.read_table(tmp_path / "ds" / "data" / "chunk-000" / "file-000.parquet").to_pydict()
    with __import__("h5py").File(path, "r") as f:
        g = f["data/demo_0"]
        state = np.concatenate([g["obs/pos"][()], g["obs/vel"][()]], axis=1).astype(np.float32)
        np.testing.assert_array_equal(np.array(data["observation.state"], np.float32), state)
        np.testing.assert_array_equal(np.array(data["action"], np.float32), g["actions"][()])
    means, rate, shape = _video(tmp_path / "ds" / "videos" / "observation.images.top" / "chunk-000" / "file-000.mp4")
    assert len(means) == res.frames and rate == 100 and shape == (64, 64, 3)



def test_data_past_the_file_size_goes_on_in_the_next_file(tmp_path, monkeypatch):
    import xrobot.export.lerobot as L

    monkeypatch.setattr(L, "DATA_FILE_MB", 1e-4)  # ~100 bytes: every demo opens a new file
    src = _robot_file(tmp_path)
    export_lerobot(src, tmp_path / "ds")
    files = sorted((tmp_path / "ds" / "data" / "chunk-000").glob("*.parquet"))
    assert [p.name for p in files] == ["file-000.parquet", "file-001.parquet", "file-002.parquet"]
    eps = pq.read_table(tmp_path / "ds" / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist()
    assert [e["data/file_index"] for e in eps] == [0, 1, 2]
    for e, p in zip(eps, files):
        t = pq.read_table(p).to_pydict()
        assert t["index"] == list(range(e["dataset_from_index"], e["dataset_to_index"]))
