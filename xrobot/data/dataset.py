"""Demonstration files as flat training arrays: one row per (state, action) step."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from xrobot.data import schema as S
from xrobot.data.hdf5 import DemoFile
from xrobot.data.layout import StateLayout
from xrobot.errors import XRobotError

__all__ = ["DemoArrays", "load_demo_arrays"]


@dataclass
class DemoArrays:
    """Steps of many demonstrations, concatenated in demo order."""

    states: np.ndarray  # [N, S] float32, the flat state of xrobot.data.layout
    actions: np.ndarray  # [N, A] float32
    tasks: np.ndarray  # [N] int64
    next_states: np.ndarray  # [N, S]: the state after the action (the last step repeats its state)
    episode_starts: np.ndarray  # [E] row index where each demo begins
    layout: StateLayout
    robot: str
    controller: str

    def __len__(self) -> int:
        return len(self.states)

    @property
    def num_episodes(self) -> int:
        return len(self.episode_starts)

    def select_tasks(self, tasks) -> "DemoArrays":
        """The rows of the given tasks, whole episodes only."""
        keep = np.isin(self.tasks, list(tasks))
        starts = self.episode_starts[keep[self.episode_starts]]
        new_starts = np.searchsorted(np.flatnonzero(keep), starts)
        return DemoArrays(self.states[keep], self.actions[keep], self.tasks[keep],
                          self.next_states[keep], new_starts, self.layout, self.robot, self.controller)


def load_demo_arrays(path: str | os.PathLike, tasks=None, max_demos_per_task: int | None = None,
                     object_state: bool = False, extra_keys: tuple[str, ...] = ()) -> DemoArrays:
    """Load the demos of ``tasks`` (all if None), at most ``max_demos_per_task`` of each (in file
    order), with the cube's whole state appended (``object_state``), or only the blocks of it named
    in ``extra_keys`` (in that order), or neither."""
    with DemoFile(path) as f:
        key = S.FILE_OBJECT_LAYOUT if object_state else S.FILE_STATE_LAYOUT
        layout = StateLayout.from_json(f.attrs[key])
        if extra_keys:
            if object_state:
                raise ValueError("load_demo_arrays: give object_state or extra_keys, not both")
            stored = StateLayout.from_json(f.attrs[S.FILE_OBJECT_LAYOUT])
            sizes = dict(zip(stored.keys, stored.sizes))
            unknown = [k for k in extra_keys if k not in sizes or k in layout.keys]
            if unknown:
                raise XRobotError(f"{str(path)!r}: no extra state block {unknown[0]!r}; its blocks beyond the "
                                  f"robot's: {[k for k in stored.keys if k not in layout.keys]}")
            layout = StateLayout(layout.keys + tuple(extra_keys),
                                 layout.sizes + tuple(sizes[k] for k in extra_keys))
        taken: dict[int, int] = {}
        states, actions, task_ids, next_states, starts = [], [], [], [], []
        row = 0
        # by task and attempt, not by the order workers happened to write them in: a file collected
        # by several workers trains exactly as one collected by one
        demos = sorted(f.iter_demos(tasks), key=lambda d: (int(d[1].attrs[S.DEMO_TASK]),
                                                           int(d[1].attrs.get(S.DEMO_ATTEMPT, 0))))
        for name, g in demos:
            k = int(g.attrs[S.DEMO_TASK])
            if max_demos_per_task is not None and taken.get(k, 0) >= max_demos_per_task:
                continue
            taken[k] = taken.get(k, 0) + 1
            obs = {key: g[S.OBS][key][()] for key in layout.keys}
            s = layout.flatten(obs)
            states.append(s)
            next_states.append(np.concatenate([s[1:], s[-1:]], axis=0))
            actions.append(g[S.ACTIONS][()].astype(np.float32))
            task_ids.append(np.full(len(s), k, dtype=np.int64))
            starts.append(row)
            row += len(s)
        if not states:
            have = f.count_by_task()
            raise XRobotError(f"{str(path)!r} has no demos of tasks {tasks}; it has {have or 'none'}")
        return DemoArrays(np.concatenate(states), np.concatenate(actions), np.concatenate(task_ids),
                          np.concatenate(next_states), np.array(starts, dtype=np.int64), layout,
                          f.robot, f.controller)
