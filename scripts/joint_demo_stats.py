#!/usr/bin/env python
"""How consistent a robot's scripted demos are, per task: episode lengths, where the gripper is
when the expert starts to close it, and how much the expert's action varies between demos at
nearby states (a BC network fitting a mean squared error averages what varies there).

Per task it prints:

* ``len``: demo length (steps; mean, min, max) against the evaluation horizon;
* ``close_at``: the step the gripper command first turns to "close", and the grip site minus the
  cube centre there (mm, mean and std over demos): a grasp taken at scattered offsets, or at a
  varying step, is a target the policy must hit from proprioception and the task id alone;
* ``nn_action_spread``: for every sample, the mean absolute difference between its action and that
  of its nearest neighbour in normalised state space *in another demo of the same task*, split by
  phase (before the grasp: ``approach``; within 10 steps of closing: ``grasp``; after: ``lift``),
  beside the action's own scale; a spread near the scale means the demos disagree at equal states
  (a multimodal or history-dependent expert), a small one that the state determines the action.

    python scripts/joint_demo_stats.py --data data/Sawyer_joint.hdf5 --demos 100 --tasks 0,4,8
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _task_list(spec: str) -> list[int]:
    out: set[int] = set()
    for part in spec.split(","):
        lo, _, hi = part.strip().partition("-")
        out.update(range(int(lo), int(hi or lo) + 1))
    return sorted(out)


def nearest_other_episode(x, episode):
    """For each row of ``x``, the index of its nearest row (Euclidean) with another ``episode`` id."""
    import numpy as np

    sq = (x * x).sum(1)
    d = sq[:, None] + sq[None, :] - 2 * x @ x.T
    d[episode[:, None] == episode[None, :]] = np.inf
    return d.argmin(1)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", required=True, help="a demo file (xrobot collect)")
    p.add_argument("--tasks", default="0-8")
    p.add_argument("--demos", type=int, default=100)
    p.add_argument("--out", default=None, help="write the numbers as JSON here")
    a = p.parse_args(argv)

    import numpy as np

    from xrobot.data.dataset import load_demo_arrays

    arr = load_demo_arrays(a.data, tasks=_task_list(a.tasks), max_demos_per_task=a.demos, object_state=True)
    cols = arr.layout.slices()
    proprio = sum(s for k, s in zip(arr.layout.keys, arr.layout.sizes) if not k.startswith(("cube", "gripper_to")))
    ends = np.append(arr.episode_starts[1:], len(arr.states))
    episode = np.repeat(np.arange(len(ends)), ends - arr.episode_starts)
    # the step of each row within its episode, and the step the expert first commands "close"
    step = np.arange(len(arr.states)) - np.repeat(arr.episode_starts, ends - arr.episode_starts)
    close_step = np.array([int(np.argmax(arr.actions[lo:hi, -1] > 0.5)) for lo, hi in zip(arr.episode_starts, ends)])
    since_close = step - close_step[episode]
    phase = np.where(since_close < 0, "approach", np.where(since_close < 10, "grasp", "lift"))
    mean, std = arr.states[:, :proprio].mean(0), arr.states[:, :proprio].std(0) + 1e-2
    result = {}
    print(f"{arr.robot} {arr.controller}: {len(ends)} demos, {len(arr.states)} steps")
    for k in np.unique(arr.tasks):
        rows = np.flatnonzero(arr.tasks == k)
        eps = np.unique(episode[rows])
        lengths = ends[eps] - arr.episode_starts[eps]
        at_close = arr.episode_starts[eps] + close_step[eps]
        offset_mm = 1000 * arr.states[at_close][:, cols["gripper_to_cube_pos"]]
        x = (arr.states[rows, :proprio] - mean) / std
        nn = rows[nearest_other_episode(x, episode[rows])]
        diff = np.abs(arr.actions[rows] - arr.actions[nn])
        scale = np.abs(arr.actions[rows]).mean(0)
        row = {"demos": int(len(eps)), "length": [float(lengths.mean()), int(lengths.min()), int(lengths.max())],
               "close_step": [float(close_step[eps].mean()), float(close_step[eps].std())],
               # gripper_to_cube_pos is the cube minus the grip site in robosuite: flip to site - cube
               "site_minus_cube_mm_mean": (-offset_mm.mean(0)).round(2).tolist(),
               "site_minus_cube_mm_std": offset_mm.std(0).round(2).tolist()}
        for ph in ("approach", "grasp", "lift"):
            m = phase[rows] == ph
            row[f"nn_spread_{ph}_arm"] = float(diff[m, :-1].mean())
            row[f"nn_spread_{ph}_grip"] = float(diff[m, -1].mean())
            row[f"action_scale_{ph}_arm"] = float(np.abs(arr.actions[rows][m, :-1]).mean())
        row["nn_state_dist"] = float(np.linalg.norm(x - (arr.states[nn, :proprio] - mean) / std, axis=1).mean())
        result[int(k)] = row
        print(f"task {k}: len {lengths.mean():.0f} [{lengths.min()}-{lengths.max()}], close at step "
              f"{close_step[eps].mean():.0f}+-{close_step[eps].std():.0f}, site-cube mm "
              f"{row['site_minus_cube_mm_mean']} +- {row['site_minus_cube_mm_std']}; nn action spread arm "
              + " ".join(f"{ph} {row[f'nn_spread_{ph}_arm']:.3f}/{row[f'action_scale_{ph}_arm']:.3f}"
                         for ph in ("approach", "grasp", "lift"))
              + f"; grip grasp {row['nn_spread_grasp_grip']:.3f}; nn dist {row['nn_state_dist']:.2f}")
    if a.out:
        Path(a.out).write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
