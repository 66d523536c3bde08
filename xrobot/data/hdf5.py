"""Reading and writing demonstration files (layout in :mod:`xrobot.data.schema`)."""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import h5py
import numpy as np

from xrobot.data import schema as S
from xrobot.errors import XRobotError

__all__ = ["Episode", "DemoWriter", "DemoFile", "TaskStats", "check_demo_file_for_writing"]


def _open_error(path: Path, verb: str, e: OSError) -> XRobotError:
    if "unable to lock file" in str(e):
        return XRobotError(f"cannot {verb} {str(path)!r}: another process has it open "
                           f"(an `xrobot collect` still running?)")
    return XRobotError(f"cannot {verb} demo file {str(path)!r}: {e.strerror or e}")


@dataclass
class Episode:
    """One expert episode as produced by a collection worker."""

    task_id: int
    seed: int
    attempt: int
    actions: np.ndarray
    states: np.ndarray
    rewards: np.ndarray
    obs: dict[str, np.ndarray]
    success: bool
    unstable: bool
    model_file: str = ""
    block_xy: tuple[float, float] = (0.0, 0.0)
    frames: list | None = None
    next_obs: dict[str, np.ndarray] | None = None
    """The observations after each action (``xrobot collect`` records them); None: the demo gets
    no ``next_obs`` group (a collection that does not observe past its last action)."""

    @property
    def length(self) -> int:
        return len(self.actions)


@dataclass
class TaskStats:
    attempts: int = 0
    failures: int = 0
    unstable: int = 0
    last_attempt: int = -1

    def record(self, ep: Episode) -> None:
        self.attempts += 1
        self.failures += (not ep.success) and (not ep.unstable)
        self.unstable += ep.unstable
        self.last_attempt = max(self.last_attempt, ep.attempt)


def _is_empty_file(path: Path) -> bool:
    """0 bytes (a file ``touch`` or ``mktemp`` made), or an HDF5 file with nothing in it."""
    if path.stat().st_size == 0:
        return True
    try:
        with h5py.File(path, "r") as f:
            return len(f.keys()) == 0 and len(f.attrs) == 0
    except OSError:
        return False


def _file_header(path: Path) -> dict:
    """The ``data/`` attributes of an existing file that may receive demos; raises where it is
    not an xrobot demo file. Reads only."""
    if path.is_dir():
        raise XRobotError(f"--out {str(path)!r} is a directory, not a demo file")
    if not h5py.is_hdf5(path):
        raise XRobotError(f"{str(path)!r} is not an HDF5 file (nor empty); collect into a new file, an empty "
                          f"one or an xrobot demo file")
    try:
        with h5py.File(path, "r") as f:
            data = f.get(S.DATA)
            if not isinstance(data, h5py.Group) or S.FILE_ROBOT not in data.attrs:
                demos = [n for n in data if n.startswith(S.DEMO_PREFIX)] if isinstance(data, h5py.Group) else []
                what = (f"it holds {len(demos)} demos in robomimic's layout without xrobot's header"
                        if demos else f"it has no {S.DATA}/ group with a {S.FILE_ROBOT!r} attribute")
                raise XRobotError(f"{str(path)!r} is an HDF5 file but not an xrobot demo file ({what}); collect "
                                  f"into another --out")
            return {k: data.attrs[k] for k in data.attrs}
    except OSError as e:
        raise _open_error(path, "read", e) from None


def _header_mismatch(path: Path, have: dict, want: dict) -> XRobotError | None:
    """Why a file with header ``have`` may not receive demos with header ``want``, or None."""
    for key in (S.FILE_ROBOT, S.FILE_CONTROLLER):
        if key in want and have.get(key) != want[key]:
            return XRobotError(f"{str(path)!r} holds {key} {have.get(key)!r}, not {want[key]!r}; "
                               f"choose another --out or the matching --{key}")
    if S.FILE_MODEL_VERSION in want:
        version = int(have.get(S.FILE_MODEL_VERSION, 1))
        if version != want[S.FILE_MODEL_VERSION]:
            return XRobotError(f"{str(path)!r} was collected on simulation model version {version}, this xrobot "
                               f"simulates version {want[S.FILE_MODEL_VERSION]}; collect into another --out")
    return None


def _format_mismatch(path: Path, have: dict) -> XRobotError | None:
    file_format = int(have.get(S.FILE_FORMAT, 1))
    if file_format != S.FORMAT_VERSION:
        return XRobotError(f"{str(path)!r} is in xrobot demo format {file_format}, this xrobot writes format "
                           f"{S.FORMAT_VERSION} (float64 actions, next_obs); collect into another --out")
    return None


def check_demo_file_for_writing(path: str | os.PathLike, robot: str, controller: str, model_version: int) -> None:
    """Refuse (XRobotError, one line naming the file and why) unless ``path`` may receive demos of
    ``robot``, ``controller`` and simulation model ``model_version``: it does not exist, is empty,
    or is an xrobot demo file of the same robot, controller, model version and format (so that a
    file's demos all replay the same way and all have ``next_obs``). Reads only, so a refused file
    is left byte for byte as it was; what the writer checks besides (the state layout) needs a
    simulator and is checked when it opens the file."""
    path = Path(path)
    if not path.exists() or (path.is_file() and _is_empty_file(path)):
        return
    have = _file_header(path)
    problem = (_header_mismatch(path, have, {S.FILE_ROBOT: robot, S.FILE_CONTROLLER: controller,
                                             S.FILE_MODEL_VERSION: model_version})
               or _format_mismatch(path, have))
    if problem is not None:
        raise problem


class DemoWriter:
    """Appends complete demonstrations to one robot's file; reopening resumes it.

    The demos already in the file are never at risk: the writer works on a copy beside it
    (``.<name>.writing``) and :meth:`commit` swaps the copy in with ``os.replace`` (every
    :data:`COMMIT_EVERY_S` seconds or more while demos come in, and at :meth:`close`), so the file
    is always one whole commit. A fault during a batch (a full disk, a kill, a crash inside HDF5)
    leaves the file as it was after the last commit; a full disk or another write error ends the
    batch with a one-line :class:`XRobotError` and the copy removed (:meth:`add` and :meth:`commit`).
    Within the copy, a demo group gets its ``complete`` attribute only after all its datasets are
    written, so a commit cut short by Ctrl-C holds at most one incomplete group, which the next open
    deletes. One writer per file: a lock file beside it (``.<name>.lock``, removed at close) makes a
    second writer's open a one-line refusal naming the first one's process.
    """

    #: The shortest time between two commits (seconds); a commit copies the whole file, so the
    #: time between commits is also at least :data:`COMMIT_COST_FACTOR` times what the last one took.
    COMMIT_EVERY_S = 1.0
    COMMIT_COST_FACTOR = 20.0

    def __init__(self, path: str | os.PathLike, header: dict):
        from xrobot.safeio import RunLock

        self.path = Path(path)
        if self.path.exists():
            # refused before anything is written, so a refused file stays as it was
            if not _is_empty_file(self.path):
                problem = _header_mismatch(self.path, _file_header(self.path), header)
                if problem is not None:
                    raise problem
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise _open_error(self.path, "write", e) from None
        self.work = self.path.with_name(f".{self.path.name}.writing")
        self._lock = RunLock(self.path.parent, "demo file", name=f".{self.path.name}.lock", target=self.path,
                             remove_on_release=True)
        self._lock.acquire()
        self._h5: h5py.File | None = None
        self._failed = self._dirty = False
        self._interval, self._last_commit, self._copy_s = self.COMMIT_EVERY_S, time.monotonic(), 0.0
        try:
            self._check_or_write_header(header)
            self._drop_incomplete()
            self.stats = self._read_stats()
        except OSError as e:
            self._abandon()
            raise self._write_error(e) from None
        except BaseException:
            self._abandon()
            raise

    # ---- the working copy ------------------------------------------------------------------
    @property
    def f(self) -> h5py.File:
        """The working copy, open (made from the file on first use after a commit)."""
        self._open()
        return self._h5

    @property
    def data(self) -> h5py.Group:
        return self.f[S.DATA]

    def _open(self) -> None:
        if self._h5 is not None:
            return
        if self._failed:
            raise XRobotError(f"demo file {str(self.path)!r}: this writer stopped after a write error; reopen it")
        t = time.monotonic()
        with contextlib.suppress(FileNotFoundError):
            self.work.unlink()  # a killed writer's copy (we hold the file's lock: no one else's)
        try:
            if self.path.exists() and self.path.stat().st_size > 0:  # 0 bytes is not yet an HDF5 file
                shutil.copyfile(self.path, self.work)
            self._h5 = h5py.File(self.work, "a")
            self._h5.require_group(S.DATA)
        except OSError as e:
            self._abandon()
            raise self._write_error(e) from None
        self._copy_s = time.monotonic() - t

    def _write_error(self, e: OSError) -> XRobotError:
        from xrobot.safeio import disk_error

        if isinstance(e, XRobotError):
            return e
        if e.errno == errno.ENOSPC or "No space left" in str(e) or "errno = 28" in str(e):
            return disk_error(f"demo file {str(self.path)!r} (the demos of this batch are lost; those "
                              f"before it are kept)", OSError(errno.ENOSPC, "No space left on device"))
        return XRobotError(f"cannot write demo file {str(self.path)!r}: {e.strerror or e}; it was left as it "
                           f"was before this batch")

    def _drop_working_copy(self) -> None:
        """Close and delete the working copy; the file keeps its last commit."""
        if self._h5 is not None:
            with contextlib.suppress(Exception):
                self._h5.close()
            self._h5 = None
        with contextlib.suppress(OSError):
            self.work.unlink()

    def _abandon(self) -> None:
        """After a write error: drop the working copy (the file keeps its last commit) and the lock."""
        self._failed = True
        self._drop_working_copy()
        self._lock.release()

    def _written(self) -> None:
        self._dirty = True
        if time.monotonic() - self._last_commit >= self._interval:
            self.commit()

    def commit(self) -> None:
        """Swap the working copy in as the file (fsync, ``os.replace``): every demo written so far is
        in the file. On a write error the file keeps its last commit (:class:`XRobotError`)."""
        from xrobot.safeio import _fsync_dir

        if self._failed or self._h5 is None or not self._dirty:
            return
        t = time.monotonic()
        try:
            self._h5.flush()
            self._h5.close()
            self._h5 = None
            fd = os.open(self.work, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
            os.replace(self.work, self.path)
        except OSError as e:
            self._abandon()
            raise self._write_error(e) from None
        _fsync_dir(self.path.parent)
        self._dirty = False
        self._last_commit = time.monotonic()
        self._interval = max(self.COMMIT_EVERY_S, self.COMMIT_COST_FACTOR * (self._last_commit - t + self._copy_s))

    # ---- header --------------------------------------------------------------------------
    def _check_or_write_header(self, header: dict) -> None:
        if S.FILE_ROBOT in self.data.attrs:
            # robot, controller, model version and format were checked before opening
            have, want = self.data.attrs.get(S.FILE_STATE_LAYOUT), header[S.FILE_STATE_LAYOUT]
            if have != want:
                raise XRobotError(f"{str(self.path)!r} holds {S.FILE_STATE_LAYOUT} {have!r}, not {want!r}; "
                                  f"choose another --out or the matching --robot")
            return
        for key, value in header.items():
            self.data.attrs[key] = value
        self.data.attrs[S.TOTAL] = 0
        self.data.attrs[S.FILE_FORMAT] = S.FORMAT_VERSION
        self._dirty = True

    def _drop_incomplete(self) -> None:
        for name in list(self.data.keys()):
            if not self.data[name].attrs.get(S.DEMO_COMPLETE, False):
                del self.data[name]
                self._dirty = True
        self._rebuild_masks()

    def _read_stats(self) -> dict[int, TaskStats]:
        out = {}
        for key, value in self.data.attrs.items():
            if key.startswith(S.STATS_PREFIX):
                out[int(key[len(S.STATS_PREFIX):])] = TaskStats(**json.loads(value))
        return out

    # ---- demos ---------------------------------------------------------------------------
    def demo_names(self) -> list[str]:
        return sorted(self.data.keys(), key=lambda n: int(n[len(S.DEMO_PREFIX):]))

    def count_by_task(self) -> dict[int, int]:
        counts: dict[int, int] = {}
        data = self.data
        for name in data:
            k = int(data[name].attrs[S.DEMO_TASK])
            counts[k] = counts.get(k, 0) + 1
        return counts

    def record_attempt(self, ep: Episode) -> None:
        stats = self.stats.setdefault(ep.task_id, TaskStats())
        stats.record(ep)
        try:
            self.data.attrs[S.STATS_PREFIX + str(ep.task_id)] = json.dumps(stats.__dict__)
        except OSError as e:
            self._abandon()
            raise self._write_error(e) from None
        # no commit here: an attempt committed without the demo that :meth:`add` writes next
        # would be skipped by a resumed collection, which continues after the last attempt
        self._dirty = True

    def describe_env(self, attrs: dict[str, str]) -> None:
        """Set the ``data/`` attributes that describe the file's environment to other tools
        (``env_args`` for robomimic, ``env`` / ``env_info`` for robosuite's scripts); rewritten as
        the file's set of tasks grows, so they name the tasks it holds."""
        for key, value in attrs.items():
            if self.data.attrs.get(key) != value:
                self.data.attrs[key] = value
        self.f.flush()

    def add(self, ep: Episode) -> str:
        """Write one successful episode (into the working copy; in the file from the next commit)
        and return its group name."""
        try:
            name = self._add(ep)
        except OSError as e:
            self._abandon()
            raise self._write_error(e) from None
        self._written()
        return name

    def _add(self, ep: Episode) -> str:
        data = self.data
        names = self.demo_names()
        index = int(names[-1][len(S.DEMO_PREFIX):]) + 1 if names else 0
        name = S.demo_key(index)
        g = data.create_group(name)
        g.create_dataset(S.ACTIONS, data=np.asarray(ep.actions, dtype=np.float64))
        g.create_dataset(S.STATES, data=ep.states.astype(np.float64))
        g.create_dataset(S.REWARDS, data=ep.rewards.astype(np.float32))
        dones = np.zeros(ep.length, dtype=np.int64)
        dones[-1] = 1
        g.create_dataset(S.DONES, data=dones)
        obs = g.create_group(S.OBS)
        for key, value in ep.obs.items():
            obs.create_dataset(key, data=value)
        if ep.next_obs is not None:
            next_obs = g.create_group(S.NEXT_OBS)
            for key in ep.obs:
                next_obs.create_dataset(key, data=ep.next_obs[key])
        g.attrs[S.NUM_SAMPLES] = ep.length
        g.attrs[S.MODEL_FILE] = ep.model_file
        g.attrs[S.DEMO_TASK] = ep.task_id
        g.attrs[S.DEMO_BLOCK_XY] = np.asarray(ep.block_xy)
        g.attrs[S.DEMO_SEED] = ep.seed
        g.attrs[S.DEMO_ATTEMPT] = ep.attempt
        data.attrs[S.TOTAL] = int(data.attrs[S.TOTAL]) + ep.length
        self._append_mask(ep.task_id, name)
        g.attrs[S.DEMO_COMPLETE] = True
        return name

    def _append_mask(self, task_id: int, name: str) -> None:
        mask = self.f.require_group(S.MASK)
        key = S.task_mask(task_id)
        old = [n.decode() if isinstance(n, bytes) else n for n in mask[key][()]] if key in mask else []
        if key in mask:
            del mask[key]
        mask.create_dataset(key, data=np.array(old + [name], dtype="S"))

    def _rebuild_masks(self) -> None:
        f, data = self.f, self.data
        if S.MASK in f:
            del f[S.MASK]
        mask = f.create_group(S.MASK)
        by_task: dict[int, list[str]] = {}
        total = 0
        for name in self.demo_names():
            g = data[name]
            by_task.setdefault(int(g.attrs[S.DEMO_TASK]), []).append(name)
            total += int(g.attrs[S.NUM_SAMPLES])
        for k, names in by_task.items():
            mask.create_dataset(S.task_mask(k), data=np.array(names, dtype="S"))
        data.attrs[S.TOTAL] = total

    def close(self) -> None:
        """Commit what was written (nothing changes the file when nothing was), release the file."""
        if self._failed:
            return
        try:
            self.commit()
        finally:
            if self._h5 is not None:  # nothing to commit: the copy goes
                self._drop_working_copy()
            self._lock.release()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class DemoFile:
    """Read-only view of a demonstration file."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        if not self.path.exists():
            raise XRobotError(f"demo file {str(self.path)!r} does not exist; create it with `xrobot collect`")
        try:
            self.f = h5py.File(self.path, "r")
        except OSError as e:
            raise _open_error(self.path, "read", e) from None
        if S.DATA not in self.f or S.FILE_ROBOT not in self.f[S.DATA].attrs:
            self.f.close()
            raise XRobotError(f"{str(self.path)!r} is not an xrobot demo file (no data/ robot attribute)")
        self.data = self.f[S.DATA]

    @property
    def attrs(self) -> dict:
        return dict(self.data.attrs)

    @property
    def robot(self) -> str:
        return str(self.data.attrs[S.FILE_ROBOT])

    @property
    def controller(self) -> str:
        return str(self.data.attrs[S.FILE_CONTROLLER])

    @property
    def model_version(self) -> int:
        return int(self.data.attrs.get(S.FILE_MODEL_VERSION, 1))

    @property
    def env_args(self) -> dict:
        return json.loads(self.data.attrs[S.ENV_ARGS])

    def demos(self, tasks: list[int] | None = None) -> list[str]:
        names = [n for n in self.data if self.data[n].attrs.get(S.DEMO_COMPLETE, False)]
        if tasks is not None:
            wanted = set(tasks)
            names = [n for n in names if int(self.data[n].attrs[S.DEMO_TASK]) in wanted]
        return sorted(names, key=lambda n: int(n[len(S.DEMO_PREFIX):]))

    def count_by_task(self) -> dict[int, int]:
        counts: dict[int, int] = {}
        for n in self.demos():
            k = int(self.data[n].attrs[S.DEMO_TASK])
            counts[k] = counts.get(k, 0) + 1
        return counts

    def stats(self) -> dict[int, TaskStats]:
        return {int(k[len(S.STATS_PREFIX):]): TaskStats(**json.loads(v))
                for k, v in self.data.attrs.items() if k.startswith(S.STATS_PREFIX)}

    def __getitem__(self, name: str) -> h5py.Group:
        return self.data[name]

    def iter_demos(self, tasks: list[int] | None = None) -> Iterator[tuple[str, h5py.Group]]:
        for n in self.demos(tasks):
            yield n, self.data[n]

    def close(self) -> None:
        if self.f.id.valid:
            self.f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
