"""Check an ``xrobot export --format lerobot`` dataset with LeRobot itself, against its HDF5 file.

Checked against LeRobot 0.6.1 (with its ``dataset`` extra; torch 2.11.0, numpy 2.2.6, PyAV
15.1.0, datasets 4.8.5, h5py 3.16.0) on Python 3.12.1. LeRobot 0.6 needs Python >= 3.12 and
numpy >= 2, so it cannot live in xrobot's environment (numpy < 2, robosuite's pin); run this
script with a Python that has ``lerobot`` and ``h5py`` (it imports nothing of xrobot)::

    python3.12 -m venv ~/venvs/lerobot      # e.g. ~/.pyenv/versions/3.12.1/bin/python -m venv ...
    ~/venvs/lerobot/bin/pip install 'lerobot[dataset]==0.6.*' h5py
    xrobot export data/UR5e_osc.hdf5 --format lerobot --out /tmp/ur5e_lerobot
    ~/venvs/lerobot/bin/python scripts/check_lerobot_export.py /tmp/ur5e_lerobot data/UR5e_osc.hdf5

It loads the directory with ``lerobot.datasets.lerobot_dataset.LeRobotDataset`` (from the local
root, no hub) and fails on any warning LeRobot logs or raises while loading (0.6 warns, for
example, about unknown fields of ``meta/info.json``: xrobot's own metadata lies in
``meta/xrobot.json``), and compares every frame's ``observation.state``,
``observation.environment_state``, ``action``, ``next.reward`` / ``next.done``, task text, indices
and timestamp with the demo it came from (the episode's ``xrobot/demo``), every camera frame with
the demo's own mp4 (mean absolute difference of the re-encoded image, in [0, 1] units, at most
``--video-tolerance``, and no episode whose frames sit closer, on the pixels that move, to the
mp4's frames one before or after than to their own), then runs a ``torch.utils.data.DataLoader``
batch and a ``delta_timestamps`` query. Prints the versions it ran with and what it checked; exit
status 1 on the first mismatch or warning.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import sys
import warnings
from fractions import Fraction
from pathlib import Path


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("dataset", help="the exported dataset's directory (xrobot export ... --out DIR)")
    p.add_argument("demo_file", help="the HDF5 demo file it was exported from")
    p.add_argument("--backend", default="pyav", help="LeRobot's video backend: pyav or torchcodec (default pyav)")
    p.add_argument("--video-tolerance", type=float, default=0.03,
                   help="largest mean absolute pixel difference in [0, 1] between a LeRobot frame and the "
                        "demo's own mp4 frame (default 0.03; both are lossy H.264)")
    p.add_argument("--video-frames", type=int, default=None, metavar="N",
                   help="compare only N evenly spaced frames per episode (default all)")
    return p.parse_args(argv)


def _source_frames(path: Path):
    import av

    with av.open(str(path)) as c:
        stream = c.streams.video[0]
        rate = Fraction(stream.average_rate or stream.guessed_rate)
        return [f.to_ndarray(format="rgb24") for f in c.decode(stream)], rate


def _field(info, key: str):
    """A field of ``meta.info``: a dict up to LeRobot 0.5, a ``DatasetInfo`` dataclass from 0.6 on
    (whose dict-style access is deprecated and warns)."""
    return info[key] if isinstance(info, dict) else getattr(info, key)


@contextlib.contextmanager
def _warnings_caught():
    """Every Python warning and every logged record of level WARNING or above inside the block, as
    text (LeRobot reports format problems through ``logging``)."""
    caught: list[str] = []

    class Collect(logging.Handler):
        def emit(self, record):
            caught.append(f"[{record.name}] {record.getMessage()}")

    handler = Collect(level=logging.WARNING)
    root = logging.getLogger()
    root.addHandler(handler)
    try:
        with warnings.catch_warnings(record=True) as raised:
            warnings.simplefilter("always")
            yield caught
    finally:
        root.removeHandler(handler)
    caught.extend(f"{w.category.__name__}: {w.message} ({w.filename}:{w.lineno})" for w in raised)


def main(argv=None) -> int:
    args = parse_args(argv)
    import h5py
    import numpy as np
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    import lerobot

    root = Path(args.dataset)
    print(f"Python {sys.version.split()[0]}, lerobot {lerobot.__version__}, torch {torch.__version__}, "
          f"numpy {np.__version__}, h5py {h5py.__version__}")
    ours = root / "meta" / "xrobot.json"
    if not ours.is_file():
        print(f"FAILED: {ours} is missing (exports before it kept xrobot's metadata in info.json; export again)")
        return 1
    x = json.loads(ours.read_text())
    with _warnings_caught() as caught:
        ds = LeRobotDataset("xrobot/export-check", root=root, video_backend=args.backend)
        ds[0]
    if caught:
        for w in caught:
            print(f"WARNING while loading: {w}")
        print(f"FAILED: LeRobot warned {len(caught)} times while loading {root}")
        return 1
    print("loaded without warnings")
    meta = ds.meta
    info = meta.info
    print(f"LeRobotDataset {root}: codebase_version {_field(info, 'codebase_version')}, fps {meta.fps}, "
          f"robot_type {meta.robot_type!r}, {meta.total_episodes} episodes, {meta.total_frames} frames, "
          f"{meta.total_tasks} tasks, video keys {meta.video_keys}")
    print("features: " + ", ".join(f"{k} {tuple(v['shape'])}" for k, v in meta.features.items()))
    failures: list[str] = []

    def check(ok, what):
        if not ok:
            failures.append(what)
            print(f"MISMATCH: {what}")
        return ok

    state_layout = x["state_layout"]
    env_layout = x.get("environment_state_layout")
    video_dir = Path(args.demo_file).with_name(Path(args.demo_file).stem + "_videos")
    checked_frames = checked_images = misplaced = data_failures = 0
    worst_image = 0.0
    with h5py.File(args.demo_file, "r") as f:
        data = f["data"]
        for e in range(meta.total_episodes):
            ep = meta.episodes[e]
            name = ep["xrobot/demo"]
            g = data[name]
            obs = g["obs"]
            state = np.concatenate([obs[k][()].astype(np.float32) for k in state_layout["keys"]], axis=-1)
            env_state = (np.concatenate([obs[k][()].astype(np.float32) for k in env_layout["keys"]], axis=-1)
                         if env_layout else None)
            actions = g["actions"][()].astype(np.float32)
            rewards = g["rewards"][()].astype(np.float32)
            dones = g["dones"][()].astype(bool)
            k = int(g.attrs["task_id"])
            n = len(actions)
            data_failures += not check(ep["length"] == n and ep["dataset_to_index"] - ep["dataset_from_index"] == n,
                                       f"episode {e} ({name}) length {ep['length']} != {n}")
            data_failures += not check(x["task_ids"][ds[ep["dataset_from_index"]]["task_index"].item()] == k,
                                       f"episode {e} ({name}): task_index does not map to the demo's task id {k}")
            picks = range(n) if args.video_frames is None else \
                sorted({int(round(i)) for i in np.linspace(0, n - 1, min(n, args.video_frames))})
            src_frames = None
            offsets = {-1: 0.0, 0: 0.0, 1: 0.0}  # summed distance to the mp4 frame before / at / after
            for t in range(n):
                item = ds[ep["dataset_from_index"] + t]
                ok = (np.array_equal(item["observation.state"].numpy(), state[t])
                      and np.array_equal(item["action"].numpy(), actions[t])
                      and float(item["next.reward"]) == float(rewards[t]) and bool(item["next.done"]) == bool(dones[t])
                      and item["episode_index"].item() == e and item["frame_index"].item() == t
                      and abs(item["timestamp"].item() - t / meta.fps) < 1e-4
                      and item["task"] == ep["tasks"][0] and f"{k})" in item["task"])
                if env_state is not None:
                    ok = ok and np.array_equal(item["observation.environment_state"].numpy(), env_state[t])
                if not check(ok, f"episode {e} ({name}) frame {t}: data differ from the HDF5 file"):
                    data_failures += 1
                    break
                checked_frames += 1
                for key in meta.video_keys:
                    if t not in picks:
                        continue
                    if src_frames is None:
                        src_frames, rate = _source_frames(video_dir / f"{name}.mp4")
                        src_frames = np.stack(src_frames).astype(np.float32) / 255.0  # (T, H, W, 3)
                        stride = int(Fraction(meta.fps) / rate)
                        moving = src_frames.std(0).max(-1) > 0.05  # pixels the demo's motion changes
                    img = item[key].numpy().transpose(1, 2, 0)  # (H, W, 3) float in [0, 1]
                    j0 = t // stride
                    diff = float(np.abs(img - src_frames[j0]).mean())
                    worst_image = max(worst_image, diff)
                    checked_images += 1
                    check(diff <= args.video_tolerance,
                          f"episode {e} ({name}) frame {t} {key}: mean |diff| {diff:.4f} > {args.video_tolerance}")
                    # the right frame, not a neighbour: on the pixels that move, no adjacent frame of
                    # the demo's mp4 is closer than the one frame t stands for
                    if moving.any() and 0 < j0 < len(src_frames) - 1:
                        for shift in (-1, 0, 1):
                            offsets[shift] += float(np.abs(img - src_frames[j0 + shift])[moving].mean())
            if meta.video_keys and offsets[0] > 0:
                # a frame misplaced by one would sit closer to a neighbour of the mp4 frame it stands for
                misplaced += not check(offsets[0] <= min(offsets[-1], offsets[1]),
                                   f"episode {e} ({name}): its camera frames match the mp4 frames one before "
                                   f"or after better ({offsets}) than their own")
            if failures:
                break
    print(f"compared {checked_frames} frames with {args.demo_file} (state, action, reward, done, task, indices, "
          f"timestamp): {'all equal' if not data_failures else 'MISMATCHES'}")
    if meta.video_keys:
        print(f"compared {checked_images} camera frames with the demos' own mp4s: largest mean |diff| "
              f"{worst_image:.4f} (tolerance {args.video_tolerance}); episodes whose frames match the mp4's "
              f"frames one before or after better than their own: {misplaced}")
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=8, shuffle=True)))
    print("DataLoader batch: " + ", ".join(f"{k} {tuple(v.shape)}" for k, v in batch.items() if hasattr(v, "shape")))
    dt = 1.0 / meta.fps
    seq = LeRobotDataset("xrobot/export-check", root=root, video_backend=args.backend,
                         delta_timestamps={"action": [0.0, dt, 2 * dt]})
    item = seq[0]
    ok = np.array_equal(item["action"][0].numpy(), ds[0]["action"].numpy()) and \
        np.array_equal(item["action"][1].numpy(), ds[1]["action"].numpy())
    check(ok, "delta_timestamps query of actions 0, 1")
    print(f"delta_timestamps {{'action': [0, 1/fps, 2/fps]}}: action {tuple(item['action'].shape)}, "
          f"{'consistent with the frames' if ok else 'INCONSISTENT'}")
    print("OK" if not failures else f"FAILED: {len(failures)} mismatches")
    return 0 if not failures else 1


if __name__ == "__main__":
    sys.exit(main())
