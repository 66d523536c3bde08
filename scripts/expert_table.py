#!/usr/bin/env python
"""Per-position success table of the scripted Lift expert, as a markdown table.

Runs ``--episodes`` expert episodes per task in one process with :func:`xrobot.arm.collect.run_episode`
(the very function collection uses, with the same episode seeds), e.g.

    python scripts/expert_table.py --robot UR5e --controller joint --tasks 0-8 --episodes 20

An episode is a success only if the cube was lifted and held without a physics instability
(MuJoCo state reset or thrown cube); ``unstable`` counts those instabilities separately.
Lengths are in control steps (20 Hz), over all episodes; the horizon is ``HORIZONS[controller]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="Sawyer")
    ap.add_argument("--controller", default="osc", help="osc or joint")
    ap.add_argument("--tasks", default="0-8", help="task ids, e.g. '0-8' or '0,4,8'")
    ap.add_argument("--episodes", type=int, default=20, help="episodes per task")
    ap.add_argument("--seed", type=int, default=0, help="base seed (as xrobot collect --seed)")
    a = ap.parse_args(argv)

    from xrobot.arm.collect import run_episode
    from xrobot.arm.envs.lift import EnvSpec, make_env
    from xrobot.arm.envs.tasks import block_xy, parse_tasks
    from xrobot.errors import XRobotError

    try:
        tasks = parse_tasks(a.tasks)
        spec = EnvSpec(robot=a.robot, controller=a.controller).validate()
        if a.episodes < 1:
            raise XRobotError(f"--episodes must be >= 1, got {a.episodes}")
    except XRobotError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2

    t0 = time.time()
    env = make_env(spec)
    rows, all_len, all_ok, all_unstable, steps = [], [], 0, 0, 0
    t_run = time.time()
    for k in tasks:
        lens, ok, unstable = [], 0, 0
        for attempt in range(a.episodes):
            ep = run_episode(spec, k, attempt, a.seed, env=env)
            lens.append(ep.length)
            ok += ep.success
            unstable += ep.unstable
        x, y = block_xy(k)
        rows.append((k, x, y, ok, a.episodes, unstable, float(np.mean(lens)), max(lens)))
        all_len += lens
        all_ok += ok
        all_unstable += unstable
        steps += sum(lens)
        print(f"task {k}: {ok}/{a.episodes}", file=sys.stderr, flush=True)
    wall = time.time() - t_run

    n = len(tasks) * a.episodes
    print(f"\n{a.robot} / {a.controller}, {a.episodes} episodes per task, seed {a.seed}, "
          f"horizon {spec.horizon}\n")
    print("| task | block x (m) | block y (m) | success | rate | unstable | mean length | max length |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    for k, x, y, ok, m, uns, mean_len, max_len in rows:
        print(f"| {k} | {x:+.2f} | {y:+.2f} | {ok}/{m} | {ok / m:.0%} | {uns} | {mean_len:.1f} | {max_len} |")
    print(f"| **all** | | | **{all_ok}/{n}** | **{all_ok / n:.1%}** | **{all_unstable}** | "
          f"**{np.mean(all_len):.1f}** | **{max(all_len)}** |")
    worst = min(rows, key=lambda r: r[3])
    print(f"\nworst task {worst[0]}: {worst[3] / worst[4]:.0%}; {steps} steps in {wall:.0f} s "
          f"({steps / wall:.0f} steps/s, env build {t_run - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
