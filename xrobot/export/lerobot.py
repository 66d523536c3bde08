"""A demonstration file as a LeRobot dataset, in LeRobot's dataset format v3.0.

One dataset per demo file (robot or maze), written with pyarrow (the ``export`` extra) and PyAV::

    DIR/meta/info.json                            codebase_version "v3.0", fps, robot_type, features
                                                  (LeRobot's fields only)
    DIR/meta/xrobot.json                          ours: source file, task ids, layouts, env_args
    DIR/meta/tasks.parquet                        one row per task: its text (the index) and task_index
    DIR/meta/stats.json                           min / max / mean / std / count / q01-q99 per feature
    DIR/meta/episodes/chunk-000/file-000.parquet  one row per demo: length, tasks, where its rows and
                                                  video frames lie, its own stats, the xrobot demo name
    DIR/data/chunk-000/file-000.parquet           one row per step (more files past ~100 MB)
    DIR/videos/<camera key>/chunk-000/file-000.mp4  every demo's video, one after the other (H.264)

Features: ``observation.state`` (the flat state of the file's ``state_layout``, float32; its
``names`` spell the layout, one ``<key>.<i>`` per dimension), ``observation.environment_state``
(the cube's state of robot files: the keys that ``state_layout_with_object`` adds), ``action``,
``next.reward``, ``next.done``, LeRobot's own ``timestamp`` / ``frame_index`` / ``episode_index``
/ ``index`` / ``task_index``, and ``observation.images.<camera>`` where the file has videos. A
demo's task is its block position (robot) or goal cell (maze) as text, with the xrobot task id in
it; ``task_index`` numbers the file's tasks in id order and ``meta/xrobot.json`` maps it back
(``task_ids``), with the source file's layout and ``env_args`` (a file of our own: LeRobot 0.6
drops unknown top-level fields of ``info.json`` with a warning on every load).

fps is the control frequency: robot files record robosuite's ``control_freq``; the maze files'
gymnasium-robotics envs step 0.01 s (PointMaze) and 5 x 0.01 s (AntMaze). Videos are decoded and
re-encoded at that fps so that frame ``i`` of a demo is the camera image before its action ``i``
(the collectors render one frame before every action and one after the last; the maze's are
recorded at every other step, so each of its frames stands for two steps).

Collections write videos of their first N demos only, and a LeRobot camera feature needs a video
for every episode: ``videos="auto"`` keeps videos when every exported demo has one and otherwise
leaves them out (and says so), ``"only"`` exports just the demos that have one, ``"none"`` none.
"""

from __future__ import annotations

import contextlib
import json
import os
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import numpy as np

from xrobot.data import schema as S
from xrobot.data.hdf5 import DemoFile
from xrobot.data.layout import StateLayout
from xrobot.errors import XRobotError, bad_choice
from xrobot.safeio import disk_error

__all__ = ["CODEBASE_VERSION", "VIDEO_MODES", "XROBOT_META_PATH", "ExportResult", "export_lerobot"]

#: The LeRobot dataset format written (LeRobot's ``CODEBASE_VERSION``).
CODEBASE_VERSION = "v3.0"
VIDEO_MODES = ("auto", "only", "none")
#: LeRobot's defaults for the chunk layout (files per chunk folder, MB per data / video file).
CHUNKS_SIZE = 1000
DATA_FILE_MB = 100
VIDEO_FILE_MB = 200
#: Control steps per second of the maze files' gymnasium-robotics envs, by env-name prefix
#: (tests/test_export.py checks them against the envs).
MAZE_CONTROL_FREQ = {"PointMaze": 100, "AntMaze": 20}
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"
#: xrobot's own metadata (source file, task ids, layouts, env_args), beside LeRobot's info.json.
XROBOT_META_PATH = "meta/xrobot.json"
_QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)


def _pyarrow():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise XRobotError("LeRobot export writes parquet with pyarrow, which is not installed; "
                          "pip install 'xrobot[export]'") from None
    return pa, pq


@dataclass
class ExportResult:
    out: Path
    episodes: int
    frames: int
    tasks: int
    fps: int
    robot_type: str
    video_keys: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def summary(self) -> str:
        videos = ", ".join(self.video_keys) or "none"
        lines = [f"wrote LeRobot dataset (format {CODEBASE_VERSION}) {self.out}: {self.episodes} episodes, "
                 f"{self.frames} frames, {self.tasks} tasks, {self.fps} fps, robot_type {self.robot_type!r}, "
                 f"videos: {videos}"]
        return "\n".join(lines + [f"note: {n}" for n in self.notes])


# ---- what the file holds ---------------------------------------------------------------------------

def _names(layout: StateLayout, keys=None) -> list[str]:
    return [key if size == 1 else f"{key}.{i}" for key, size in zip(layout.keys, layout.sizes)
            if keys is None or key in keys for i in range(size)]


def _action_names(controller: str, dim: int) -> list[str]:
    """Per-dimension action names: the OSC and joint commands of robot files, the point's force or
    velocity and the ant's torques of maze files (in the domain's frame)."""
    base = controller.split("-")[0]
    if controller == "osc" and dim == 4:
        return ["dx", "dy", "dz", "gripper"]
    if controller == "joint":
        return [f"dq_{i + 1}" for i in range(dim - 1)] + ["gripper"]
    if base == "force" and dim == 2:
        return ["force_x", "force_y"]
    if base == "velocity" and dim == 2:
        return ["velocity_x", "velocity_y"]
    if base == "torque":
        return [f"torque_{i}" for i in range(dim)]
    return [f"action_{i}" for i in range(dim)]


@dataclass
class _Source:
    """What the export needs from a demo file, read once."""

    kind: str  # "robot" or "maze"
    robot_type: str
    controller: str
    fps: int | None
    camera: str
    env_args: dict
    layout: StateLayout
    object_layout: StateLayout
    maze: dict


def _source(f: DemoFile) -> _Source:
    try:
        env_args = f.env_args
    except (KeyError, ValueError):
        env_args = {}
    attrs = f.attrs
    layout = StateLayout.from_json(attrs[S.FILE_STATE_LAYOUT])
    obj = StateLayout.from_json(attrs[S.FILE_OBJECT_LAYOUT]) if S.FILE_OBJECT_LAYOUT in attrs else layout
    maze = env_args.get("xrobot_maze") or {}
    if maze:
        name = str(env_args.get("env_name", ""))
        fps = next((v for k, v in MAZE_CONTROL_FREQ.items() if name.startswith(k)), None)
        return _Source("maze", f.robot, f.controller, fps, "top", env_args, layout, obj, maze)
    spec = env_args.get("xrobot") or {}
    fps = spec.get("control_freq", (env_args.get("env_kwargs") or {}).get("control_freq"))
    return _Source("robot", f.robot, f.controller, None if fps is None else int(fps),
                   str(spec.get("camera", "frontview")), env_args, layout, obj, {})


def _task_text(src: _Source, task: int, block_xy) -> str:
    if src.kind == "maze":
        cells = src.maze.get("cells") or []
        where = f"goal cell ({cells[task][0]}, {cells[task][1]})" if task < len(cells) else f"goal {task}"
        return f"reach {where} of the {src.maze.get('maze', '?')} maze (goal {task})"
    x, y = (float(v) for v in np.asarray(block_xy).reshape(-1)[:2])
    return f"lift the cube at ({x:+.2f}, {y:+.2f}) m from the table centre (task {task})"


def _features(src: _Source, action_dim: int, video: tuple[int, int] | None, fps: int) -> dict:
    """LeRobot's ``features`` of ``info.json`` for ``src`` (``video``: the frames' height, width)."""
    feats = {"observation.state": {"dtype": "float32", "shape": [src.layout.dim], "names": _names(src.layout)}}
    extra = [k for k in src.object_layout.keys if k not in src.layout.keys]
    if extra:
        names = _names(src.object_layout, extra)
        feats["observation.environment_state"] = {"dtype": "float32", "shape": [len(names)], "names": names}
    feats["action"] = {"dtype": "float32", "shape": [action_dim], "names": _action_names(src.controller, action_dim)}
    feats["next.reward"] = {"dtype": "float32", "shape": [1], "names": None}
    feats["next.done"] = {"dtype": "bool", "shape": [1], "names": None}
    if video is not None:
        h, w = video
        feats[f"observation.images.{src.camera}"] = {
            "dtype": "video", "shape": [h, w, 3], "names": ["height", "width", "channels"],
            "info": {"video.height": h, "video.width": w, "video.codec": "h264", "video.pix_fmt": "yuv420p",
                     "video.is_depth_map": False, "video.fps": fps, "video.channels": 3, "has_audio": False}}
    for key, dtype in (("timestamp", "float32"), ("frame_index", "int64"), ("episode_index", "int64"),
                       ("index", "int64"), ("task_index", "int64")):
        feats[key] = {"dtype": dtype, "shape": [1], "names": None}
    return feats


# ---- statistics (LeRobot's stats.json entries) ------------------------------------------------------

def _stats(x: np.ndarray) -> dict:
    """min / max / mean / std / count / quantiles over the rows of ``x`` [N, ...] (axis 0)."""
    x = np.asarray(x, dtype=np.float64)
    out = {"min": x.min(0), "max": x.max(0), "mean": x.mean(0), "std": x.std(0), "count": np.array([len(x)])}
    for q in _QUANTILES:
        out[f"q{round(q * 100):02d}"] = np.quantile(x, q, axis=0)
    return out


def _histogram(frames: np.ndarray) -> np.ndarray:
    """Per-channel counts of the 256 levels of RGB uint8 frames [N, H, W, 3]: (3, 256)."""
    return np.stack([np.bincount(frames[..., c].ravel(), minlength=256) for c in range(3)])


def _image_stats(hist: np.ndarray, frames: int) -> dict:
    """Exact per-channel statistics, scaled to [0, 1], of pixels counted in ``hist`` (3, 256),
    shaped (3, 1, 1) as LeRobot's; ``count`` is the number of frames."""
    levels = np.arange(256) / 255.0
    total = hist.sum(1, keepdims=True).astype(np.float64)
    mean = (hist * levels).sum(1) / total[:, 0]
    std = np.sqrt(np.maximum((hist * levels ** 2).sum(1) / total[:, 0] - mean ** 2, 0.0))
    cdf = np.cumsum(hist, 1) / total
    col = lambda v: np.asarray(v, dtype=np.float64).reshape(3, 1, 1)
    out = {"min": col([levels[np.flatnonzero(h)[0]] for h in hist]),
           "max": col([levels[np.flatnonzero(h)[-1]] for h in hist]),
           "mean": col(mean), "std": col(std), "count": np.array([frames])}
    for q in _QUANTILES:
        out[f"q{round(q * 100):02d}"] = col([levels[np.searchsorted(c, q - 1e-12)] for c in cdf])
    return out


def _merge_stats(parts: list[dict], weights: list[int]) -> dict:
    """Whole-dataset statistics from per-episode ones (exact min / max / mean / std; the quantiles
    are frame-weighted means of the episodes', as LeRobot's ``aggregate_stats`` does)."""
    w = np.asarray(weights, dtype=np.float64)
    total = w.sum()
    stack = lambda k: np.stack([p[k] for p in parts])
    wmean = lambda a: np.tensordot(w, a, axes=1) / total
    mean = wmean(stack("mean"))
    var = wmean(stack("std") ** 2 + (stack("mean") - mean) ** 2)
    out = {"min": stack("min").min(0), "max": stack("max").max(0), "mean": mean, "std": np.sqrt(var),
           "count": np.array([int(total)])}
    for k in parts[0]:
        if k.startswith("q"):
            out[k] = wmean(stack(k))
    return out


def _jsonable(stats: dict) -> dict:
    return {f: {k: np.asarray(v).tolist() for k, v in s.items()} for f, s in stats.items()}


# ---- videos -------------------------------------------------------------------------------------

def _video_path(path: Path, demo: str) -> Path:
    return path.with_name(path.stem + "_videos") / f"{demo}.mp4"


def _read_video(path: Path) -> tuple[list[np.ndarray], Fraction]:
    """The frames and frame rate of ``path``; a truncated or damaged video is a one-line error."""
    import av

    try:
        with av.open(str(path)) as c:
            if not c.streams.video:
                raise XRobotError(f"video {str(path)!r} has no video stream; remove it or use --videos none")
            stream = c.streams.video[0]
            rate = stream.average_rate or stream.guessed_rate
            frames = [fr.to_ndarray(format="rgb24") for fr in c.decode(stream)]
    except (av.error.FFmpegError, OSError, ValueError) as e:
        if isinstance(e, XRobotError):
            raise
        raise XRobotError(f"video {str(path)!r} is damaged or truncated ({type(e).__name__}: {e}); "
                          f"remove it or use --videos none") from None
    if not frames or not rate:
        raise XRobotError(f"video {str(path)!r} holds no frames (truncated?); remove it or use --videos none")
    return frames, Fraction(rate)


def _episode_frames(path: Path, length: int, fps: int) -> np.ndarray:
    """The demo video's frames on the dataset's clock: frame ``i`` is the image before action ``i``."""
    frames, rate = _read_video(path)
    stride = Fraction(fps) / rate
    if stride.denominator != 1 or stride < 1:
        raise XRobotError(f"video {str(path)!r} runs at {float(rate):g} fps, not the dataset's {fps} fps "
                          f"divided by a whole number")
    stride = int(stride)
    need = -(-length // stride)
    if len(frames) < need:
        raise XRobotError(f"video {str(path)!r} has {len(frames)} frames at {float(rate):g} fps, too few for "
                          f"its demo's {length} steps at {fps} fps (needs {need})")
    return np.stack([frames[i // stride] for i in range(length)])


class _VideoWriter:
    """One H.264 mp4 of a camera key: every episode's frames in order, at the dataset's fps, with a
    key frame every 2 frames (LeRobot's own encoder setting, for fast random access)."""

    def __init__(self, path: Path, fps: int, height: int, width: int):
        import av

        path.parent.mkdir(parents=True, exist_ok=True)
        # the index (moov) before the frames, so that a browser streams it
        self.container = av.open(str(path), mode="w", format="mp4",
                                 container_options={"movflags": "+faststart"})
        self.stream = self.container.add_stream("libx264", rate=fps)
        self.stream.width, self.stream.height = width, height
        self.stream.pix_fmt = "yuv420p"
        self.stream.options = {"crf": "18", "preset": "veryfast", "g": "2"}
        self.frames = 0
        self._av = av

    def add(self, frames: np.ndarray) -> None:
        for img in frames:
            frame = self._av.VideoFrame.from_ndarray(np.ascontiguousarray(img[..., :3]), format="rgb24")
            frame.pts = self.frames
            self.container.mux(self.stream.encode(frame))
            self.frames += 1

    def close(self) -> None:
        self.container.mux(self.stream.encode())
        self.container.close()


# ---- writing ------------------------------------------------------------------------------------

def _fixed(pa, values: np.ndarray):
    values = np.ascontiguousarray(values)
    return pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1)), values.shape[1])


def _tasks_table(pa, texts: list[str]):
    """``meta/tasks.parquet`` as pandas writes a DataFrame indexed by task text (LeRobot reads it
    with ``pandas.read_parquet`` and looks tasks up by position)."""
    meta = {"index_columns": ["__index_level_0__"],
            "column_indexes": [{"name": None, "field_name": None, "pandas_type": "unicode",
                                "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
            "columns": [{"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
                         "numpy_type": "int64", "metadata": None},
                        {"name": None, "field_name": "__index_level_0__", "pandas_type": "unicode",
                         "numpy_type": "object", "metadata": None}],
            "attributes": {}, "creator": {"library": "pyarrow", "version": pa.__version__},
            "pandas_version": "2.2.3"}
    table = pa.table({"task_index": pa.array(range(len(texts)), pa.int64()),
                      "__index_level_0__": pa.array(texts, pa.string())})
    return table.replace_schema_metadata({"pandas": json.dumps(meta)})


#: The export's own manifest in its directory: what it wrote (``files``), from which demo file.
#: A directory holding it is an export; ``--overwrite`` removes the files it lists and no other.
MANIFEST = ".xrobot-export.json"
#: The highest ``--fps`` taken (the maze's PointMaze, the fastest control clock, runs at 100).
MAX_FPS = 1000


def _manifest(out: Path) -> dict | None:
    """``out``'s export manifest, or None if ``out`` holds none (a directory that is not ours)."""
    from xrobot.safeio import read_json

    if not (out / MANIFEST).is_file():
        return None
    return read_json(out / MANIFEST, what="export manifest",
                     hint="what the export wrote there is unknown; choose another --out")


def _own_files(out: Path, manifest: dict) -> set[Path]:
    """The files an export's manifest lists (and the manifest), each checked to lie inside ``out``."""
    root = out.resolve()
    files = {root / MANIFEST}
    for rel in manifest.get("files", []):
        target = (root / str(rel)).resolve()
        if root not in target.parents:
            raise XRobotError(f"export manifest {str(out / MANIFEST)!r} names {rel!r}, outside {str(out)!r}; "
                              f"it is not an export's own; choose another --out")
        files.add(target)
    return files


def _foreign_files(out: Path, manifest: dict | None) -> list[Path]:
    """The files under ``out`` that no export wrote (all of them when ``out`` has no manifest)."""
    own = _own_files(out, manifest) if manifest is not None else set()
    return [p for p in sorted(out.resolve().rglob("*")) if not p.is_dir() and p not in own]


def _check_out(out: Path, overwrite: bool, source: Path) -> None:
    """Refuse an ``out`` that is not ours to write: a file, a path below a file, a directory
    holding the demo file itself or any file an export did not write; an earlier export needs
    ``overwrite``. The sibling ``OUT.partial`` must be absent, empty, or an export's own leftover."""
    from xrobot.safeio import check_out_path

    check_out_path("--out", out)
    src = source.resolve()
    if out.exists() and (out.resolve() == src.parent or out.resolve() in src.parents):
        raise XRobotError(f"--out {str(out)!r} holds the demo file being exported ({str(source)!r}); "
                          f"choose another --out")
    if out.is_dir() and any(out.iterdir()):
        manifest = _manifest(out)
        foreign = _foreign_files(out, manifest)
        if foreign:
            rel = foreign[0].relative_to(out.resolve())
            more = f" and {len(foreign) - 1} more" if len(foreign) > 1 else ""
            raise XRobotError(f"--out {str(out)!r} holds files that xrobot export did not write ({str(rel)!r}{more}); "
                              f"choose another --out (--overwrite replaces only an earlier export)")
        if not overwrite:
            raise XRobotError(f"--out {str(out)!r} is not empty (an earlier export); choose another --out or "
                              f"pass --overwrite to replace it")
    tmp = out.with_name(out.name + ".partial")
    if tmp.exists() or tmp.is_symlink():
        if not tmp.is_dir() or tmp.is_symlink():
            raise XRobotError(f"{str(tmp)!r}, where the export is written before it is moved to --out, exists "
                              f"and is not a directory; move it away or choose another --out")
        if not (tmp / MANIFEST).is_file() and any(not _manifest_temp(p.name) for p in tmp.iterdir()):
            raise XRobotError(f"{str(tmp)!r}, where the export is written before it is moved to --out, holds "
                              f"files that xrobot export did not write; move them away or choose another --out")


def _manifest_temp(name: str) -> bool:
    """The temporary file of a manifest being written (:func:`xrobot.safeio.write_json`)."""
    return name.startswith(f".{MANIFEST}.") and name.endswith(".tmp")


def _remove_own(out: Path) -> None:
    """Remove an earlier export's files from ``out`` (those its manifest lists), then the folders
    they leave empty; anything else stays (:func:`_check_out` refused a directory holding more)."""
    root = out.resolve()
    files = _own_files(out, _manifest(out) or {})
    for f in sorted(files - {root / MANIFEST}):  # the manifest last: a kill midway leaves it
        with contextlib.suppress(FileNotFoundError):
            f.unlink()
    (root / MANIFEST).unlink(missing_ok=True)
    for d in sorted((p for p in root.rglob("*") if p.is_dir()), key=lambda p: len(p.parts), reverse=True):
        with contextlib.suppress(OSError):
            d.rmdir()  # only an empty one


def _remove_partial(tmp: Path) -> None:
    """Remove an export's working folder with its manifest last, so that a kill midway leaves a
    folder still marked as an export's own (which the next export clears)."""
    if not tmp.exists():
        return
    manifest = tmp / MANIFEST
    for p in sorted(tmp.rglob("*"), key=lambda q: len(q.parts), reverse=True):
        with contextlib.suppress(OSError):
            if p == manifest:
                continue
            p.rmdir() if p.is_dir() and not p.is_symlink() else p.unlink()
    with contextlib.suppress(OSError):
        manifest.unlink()
    with contextlib.suppress(OSError):
        tmp.rmdir()


def _exchange(a: Path, b: Path) -> bool:
    """Swap two directories in one step (Linux ``renameat2(RENAME_EXCHANGE)``), so a kill leaves
    one export or the other in place, never a half-removed one; False where it is not supported."""
    import ctypes

    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    return renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0


def _write_manifest(tmp: Path, source: Path, complete: bool) -> None:
    from xrobot import __version__
    from xrobot.safeio import write_json

    files = sorted(str(p.relative_to(tmp)) for p in tmp.rglob("*") if p.is_file() and p.name != MANIFEST)
    write_json(tmp / MANIFEST, {"writer": "xrobot export", "format": f"lerobot {CODEBASE_VERSION}",
                                "xrobot_version": __version__, "source_file": str(source.resolve()),
                                "complete": complete, "files": files})


def export_lerobot(demo_file: str | os.PathLike, out: str | os.PathLike, videos: str = "auto",
                   max_episodes: int | None = None, fps: int | None = None, overwrite: bool = False,
                   progress: bool = False) -> ExportResult:
    """Write ``demo_file`` as a LeRobot dataset (format v3.0) into the directory ``out``.

    ``videos``: see the module docstring; ``max_episodes``: the first N demos (file order) only;
    ``fps``: overrides the file's control frequency. ``out`` must be empty or absent unless
    ``overwrite``; the dataset is written beside it and moved into place when complete."""
    from xrobot.report import progress_bar

    if videos not in VIDEO_MODES:
        raise bad_choice("video mode", videos, VIDEO_MODES)
    if max_episodes is not None and (not isinstance(max_episodes, int) or max_episodes < 1):
        raise XRobotError(f"--max-episodes must be a positive integer, got {max_episodes!r}")
    if fps is not None and (not isinstance(fps, int) or isinstance(fps, bool) or not 1 <= fps <= MAX_FPS):
        raise XRobotError(f"--fps must be an integer from 1 to {MAX_FPS} (frames per second), got {fps!r}")
    pa, pq = _pyarrow()
    path, out = Path(demo_file), Path(out)
    if not path.is_file():
        raise XRobotError(f"demo file {str(path)!r} does not exist"
                          f"{' (it is a directory)' if path.is_dir() else ''}; create it with `xrobot collect`")
    _check_out(out, overwrite, path)
    notes: list[str] = []
    with DemoFile(path) as f:
        src = _source(f)
        fps = fps or src.fps
        if not fps:
            raise XRobotError(f"{str(path)!r} records no control frequency (env_args "
                              f"{src.env_args.get('env_name', 'missing')!r}); pass --fps")
        if not 1 <= fps <= MAX_FPS:
            raise XRobotError(f"{str(path)!r} records a control frequency of {fps} Hz, outside 1 to {MAX_FPS}; "
                              f"pass --fps")
        demos = f.demos()
        with_video = [d for d in demos if _video_path(path, d).is_file()]
        if videos == "only":
            if not with_video:
                raise XRobotError(f"no demo of {str(path)!r} has a video (none in "
                                  f"{str(path.with_name(path.stem + '_videos'))!r}); use --videos auto or none")
            demos = with_video
        if max_episodes is not None:
            demos = demos[:max_episodes]
        if not demos:
            raise XRobotError(f"{str(path)!r} has no complete demos to export")
        use_video = videos == "only" or (videos == "auto" and all(d in set(with_video) for d in demos))
        if videos == "auto" and not use_video and with_video:
            notes.append(f"videos left out: {len(set(with_video) & set(demos))} of the {len(demos)} exported "
                         f"demos have one, and a LeRobot camera feature needs every episode's; "
                         f"--videos only exports just the demos with videos")
        tasks = sorted({int(f[d].attrs[S.DEMO_TASK]) for d in demos})
        task_index = {k: i for i, k in enumerate(tasks)}
        texts = {int(f[d].attrs[S.DEMO_TASK]): _task_text(src, int(f[d].attrs[S.DEMO_TASK]),
                                                           f[d].attrs.get(S.DEMO_BLOCK_XY, (0.0, 0.0)))
                 for d in demos}
        action_dim = int(f[demos[0]][S.ACTIONS].shape[1])
        extra = [k for k in src.object_layout.keys if k not in src.layout.keys]
        env_layout = StateLayout(tuple(extra), tuple(s for k, s in zip(src.object_layout.keys,
                                                                       src.object_layout.sizes) if k in extra))
        first_video = _episode_frames(_video_path(path, demos[0]), 1, fps) if use_video else None
        video_shape = first_video.shape[1:3] if use_video else None
        video_key = f"observation.images.{src.camera}" if use_video else None
        features = _features(src, action_dim, video_shape, fps)

        tmp = out.with_name(out.name + ".partial")
        if tmp.exists():
            _remove_partial(tmp)  # empty, or an export's leftover (_check_out refused anything else)
        try:
            tmp.mkdir()
            _write_manifest(tmp, path, complete=False)  # marks the folder ours before any other file
            (tmp / "meta").mkdir()
        except OSError as e:
            _remove_partial(tmp)
            raise disk_error(f"the export {str(tmp)!r}", e) from None
        writer = _VideoWriter(tmp / VIDEO_PATH.format(video_key=video_key, chunk_index=0, file_index=0),
                              fps, *video_shape) if use_video else None
        data_file, data_rows, data_bytes, pending = 0, 0, 0, []
        episodes: list[dict] = []
        all_stats: list[dict] = []
        video_hist = None
        bar = progress_bar(len(demos), f"export {path.name}", "demo", progress)

        def flush_data() -> None:
            nonlocal data_file, data_bytes
            if not pending:
                return
            target = tmp / DATA_PATH.format(chunk_index=data_file // CHUNKS_SIZE, file_index=data_file % CHUNKS_SIZE)
            target.parent.mkdir(parents=True, exist_ok=True)
            pq.write_table(pa.concat_tables(pending), target, compression="snappy")
            pending.clear()
            data_file, data_bytes = data_file + 1, 0

        try:
            for e, name in enumerate(demos):
                g = f[name]
                obs = {k: g[S.OBS][k][()] for k in src.object_layout.keys}
                state = src.layout.flatten(obs)
                actions = g[S.ACTIONS][()].astype(np.float32)
                n = len(actions)
                if len(state) != n:
                    raise XRobotError(f"{str(path)!r} {name}: {len(state)} observations for {n} actions")
                k = int(g.attrs[S.DEMO_TASK])
                rewards = (g[S.REWARDS][()].astype(np.float32).reshape(n, 1) if S.REWARDS in g
                           else np.zeros((n, 1), np.float32))
                dones = (g[S.DONES][()].astype(bool).reshape(n, 1) if S.DONES in g
                         else np.arange(n).reshape(n, 1) == n - 1)
                frame_index = np.arange(n, dtype=np.int64)
                cols = {"observation.state": state}
                if extra:
                    cols["observation.environment_state"] = env_layout.flatten(obs)
                cols.update({"action": actions, "next.reward": rewards, "next.done": dones,
                             "timestamp": (frame_index / fps).astype(np.float32).reshape(n, 1),
                             "frame_index": frame_index.reshape(n, 1),
                             "episode_index": np.full((n, 1), e, np.int64),
                             "index": (data_rows + frame_index).reshape(n, 1),
                             "task_index": np.full((n, 1), task_index[k], np.int64)})
                table = pa.table({key: (_fixed(pa, v) if features[key]["shape"] != [1] else pa.array(v.reshape(-1)))
                                  for key, v in cols.items()})
                row_bytes = table.nbytes
                if pending and data_bytes + row_bytes > DATA_FILE_MB * 1024 ** 2:
                    flush_data()
                ep = {"episode_index": e, "tasks": [texts[k]], "length": n,
                      "data/chunk_index": data_file // CHUNKS_SIZE, "data/file_index": data_file % CHUNKS_SIZE,
                      "dataset_from_index": data_rows, "dataset_to_index": data_rows + n}
                pending.append(table)
                data_bytes += row_bytes
                stats = {key: _stats(v) for key, v in cols.items()}
                if writer is not None:
                    frames = _episode_frames(_video_path(path, name), n, fps)
                    if frames.shape[1:3] != tuple(video_shape):
                        raise XRobotError(f"video of {name} is {frames.shape[2]}x{frames.shape[1]}, the first "
                                          f"demo's {video_shape[1]}x{video_shape[0]}: one camera feature needs "
                                          f"one size")
                    ep.update({f"videos/{video_key}/chunk_index": 0, f"videos/{video_key}/file_index": 0,
                               f"videos/{video_key}/from_timestamp": writer.frames / fps,
                               f"videos/{video_key}/to_timestamp": (writer.frames + n) / fps})
                    writer.add(frames)
                    hist = _histogram(frames)
                    video_hist = hist if video_hist is None else video_hist + hist
                    stats[video_key] = _image_stats(hist, n)
                ep.update({f"stats/{key}/{s}": np.asarray(v).tolist()
                           for key, st in stats.items() for s, v in st.items()})
                ep.update({"meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0,
                           "xrobot/demo": name, "xrobot/task_id": k})
                episodes.append(ep)
                all_stats.append(stats)
                data_rows += n
                bar.update(1)
            flush_data()
            if writer is not None:
                writer.close()
                writer = None
        except BaseException as e:
            if writer is not None:
                with contextlib.suppress(Exception):
                    writer.container.close()
            _remove_partial(tmp)
            if isinstance(e, OSError) and not isinstance(e, XRobotError):
                raise disk_error(f"the export {str(tmp)!r}", e) from None
            raise
        finally:
            bar.close()

    try:
        (tmp / EPISODES_PATH).parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.Table.from_pylist(episodes), tmp / EPISODES_PATH, compression="snappy")
        pq.write_table(_tasks_table(pa, [texts[k] for k in tasks]), tmp / "meta" / "tasks.parquet")
        lengths = [ep["length"] for ep in episodes]
        stats = {key: _merge_stats([s[key] for s in all_stats], lengths) for key in all_stats[0] if key != video_key}
        if video_key is not None:
            stats[video_key] = _image_stats(video_hist, data_rows)
        (tmp / "meta" / "stats.json").write_text(json.dumps(_jsonable(stats), indent=2))
        info = {"codebase_version": CODEBASE_VERSION, "robot_type": src.robot_type,
                "total_episodes": len(episodes), "total_frames": data_rows, "total_tasks": len(tasks),
                "chunks_size": CHUNKS_SIZE, "data_files_size_in_mb": DATA_FILE_MB,
                "video_files_size_in_mb": VIDEO_FILE_MB, "fps": fps, "splits": {"train": f"0:{len(episodes)}"},
                "data_path": DATA_PATH, "video_path": VIDEO_PATH if use_video else None, "features": features}
        (tmp / "meta" / "info.json").write_text(json.dumps(info, indent=4))
        # our own metadata in a file of its own: LeRobot >= 0.6 drops (and warns about) unknown
        # top-level fields of info.json, and never reads meta/xrobot.json
        ours = {"source_file": path.name, "kind": src.kind, "controller": src.controller,
                "task_ids": tasks, "state_layout": json.loads(src.layout.to_json()),
                "environment_state_layout": json.loads(env_layout.to_json()) if extra else None,
                "env_args": src.env_args}
        (tmp / XROBOT_META_PATH).write_text(json.dumps(ours, indent=4))
        _write_manifest(tmp, path, complete=True)
    except OSError as e:
        _remove_partial(tmp)
        raise disk_error(f"the export {str(tmp)!r}", e) from None
    if out.exists() and any(out.iterdir()) and _exchange(tmp, out):
        # the new export is in place in one step; the earlier one (all ours) is now in OUT.partial
        _remove_partial(tmp)
        return ExportResult(out, len(episodes), data_rows, len(tasks), fps, src.robot_type,
                            [video_key] if use_video else [], notes)
    if out.exists():
        _remove_own(out)  # an earlier export's files only (_check_out refused any other)
    try:
        os.replace(tmp, out)  # onto an absent or empty directory
    except OSError:
        raise XRobotError(f"--out {str(out)!r} gained files while the export ran; the export is left in "
                          f"{str(tmp)!r}") from None
    return ExportResult(out, len(episodes), data_rows, len(tasks), fps, src.robot_type,
                        [video_key] if use_video else [], notes)
