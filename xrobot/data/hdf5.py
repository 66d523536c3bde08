"""Reading and writing demonstration files (layout in :mod:`xrobot.data.schema`)."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import h5py
import numpy as np

from xrobot.data import schema as S
from xrobot.errors import XRobotError

__all__ = ["Episode", "DemoWriter", "DemoFile", "TaskStats"]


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


class DemoWriter:
    """Appends complete demonstrations to one robot's file; reopening resumes it.

    A demo group gets its ``complete`` attribute only after all its datasets are written and the
    file is flushed, so a run killed mid-write leaves at most one incomplete group, which the next
    open deletes.
    """

    def __init__(self, path: str | os.PathLike, header: dict):
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.f = h5py.File(self.path, "a")
        except OSError as e:
            raise _open_error(self.path, "write", e) from None
        self.data = self.f.require_group(S.DATA)
        self._check_or_write_header(header)
        self._drop_incomplete()
        self.stats = self._read_stats()

    # ---- header --------------------------------------------------------------------------
    def _check_or_write_header(self, header: dict) -> None:
        if S.FILE_ROBOT in self.data.attrs:
            keys = [S.FILE_ROBOT, S.FILE_CONTROLLER, S.FILE_STATE_LAYOUT]
            if S.FILE_MODEL_VERSION in header:
                keys.append(S.FILE_MODEL_VERSION)
            for key in keys:
                have, want = self.data.attrs.get(key, 1), header[key]
                if have != want:
                    self.close()
                    if key == S.FILE_MODEL_VERSION:
                        raise XRobotError(
                            f"{str(self.path)!r} was collected on simulation model version {have}, "
                            f"this xrobot simulates version {want}; collect into another --out")
                    raise XRobotError(
                        f"{str(self.path)!r} holds {key} {have!r}, not {want!r}; "
                        f"choose another --out or the matching --{key.replace('state_layout', 'robot')}")
            return
        for key, value in header.items():
            self.data.attrs[key] = value
        self.data.attrs[S.TOTAL] = 0
        self.data.attrs[S.FILE_FORMAT] = S.FORMAT_VERSION
        self.f.flush()

    def _drop_incomplete(self) -> None:
        for name in list(self.data.keys()):
            if not self.data[name].attrs.get(S.DEMO_COMPLETE, False):
                del self.data[name]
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
        for name in self.data:
            k = int(self.data[name].attrs[S.DEMO_TASK])
            counts[k] = counts.get(k, 0) + 1
        return counts

    def record_attempt(self, ep: Episode) -> None:
        stats = self.stats.setdefault(ep.task_id, TaskStats())
        stats.record(ep)
        self.data.attrs[S.STATS_PREFIX + str(ep.task_id)] = json.dumps(stats.__dict__)

    def add(self, ep: Episode) -> str:
        """Write one successful episode and return its group name."""
        names = self.demo_names()
        index = int(names[-1][len(S.DEMO_PREFIX):]) + 1 if names else 0
        name = S.demo_key(index)
        g = self.data.create_group(name)
        g.create_dataset(S.ACTIONS, data=ep.actions.astype(np.float32))
        g.create_dataset(S.STATES, data=ep.states.astype(np.float64))
        g.create_dataset(S.REWARDS, data=ep.rewards.astype(np.float32))
        dones = np.zeros(ep.length, dtype=np.int64)
        dones[-1] = 1
        g.create_dataset(S.DONES, data=dones)
        obs = g.create_group(S.OBS)
        for key, value in ep.obs.items():
            obs.create_dataset(key, data=value)
        g.attrs[S.NUM_SAMPLES] = ep.length
        g.attrs[S.MODEL_FILE] = ep.model_file
        g.attrs[S.DEMO_TASK] = ep.task_id
        g.attrs[S.DEMO_BLOCK_XY] = np.asarray(ep.block_xy)
        g.attrs[S.DEMO_SEED] = ep.seed
        g.attrs[S.DEMO_ATTEMPT] = ep.attempt
        self.data.attrs[S.TOTAL] = int(self.data.attrs[S.TOTAL]) + ep.length
        self._append_mask(ep.task_id, name)
        self.f.flush()
        g.attrs[S.DEMO_COMPLETE] = True
        self.f.flush()
        return name

    def _append_mask(self, task_id: int, name: str) -> None:
        mask = self.f.require_group(S.MASK)
        key = S.task_mask(task_id)
        old = [n.decode() if isinstance(n, bytes) else n for n in mask[key][()]] if key in mask else []
        if key in mask:
            del mask[key]
        mask.create_dataset(key, data=np.array(old + [name], dtype="S"))

    def _rebuild_masks(self) -> None:
        if S.MASK in self.f:
            del self.f[S.MASK]
        mask = self.f.create_group(S.MASK)
        by_task: dict[int, list[str]] = {}
        total = 0
        for name in self.demo_names():
            g = self.data[name]
            by_task.setdefault(int(g.attrs[S.DEMO_TASK]), []).append(name)
            total += int(g.attrs[S.NUM_SAMPLES])
        for k, names in by_task.items():
            mask.create_dataset(S.task_mask(k), data=np.array(names, dtype="S"))
        self.data.attrs[S.TOTAL] = total
        self.f.flush()

    def close(self) -> None:
        if self.f.id.valid:
            self.f.flush()
            self.f.close()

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
