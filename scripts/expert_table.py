#!/usr/bin/env python
"""Per-position success table of the scripted Lift expert, per robot and controller, as markdown.

Runs ``--episodes`` expert episodes per task with :func:`xrobot.arm.collect.run_episode` (the very
function collection uses, with the same episode seeds), one environment per robot and controller, e.g.

    python scripts/expert_table.py --robots UR5e --controllers joint --tasks 0-8 --episodes 20
    python scripts/expert_table.py --robots all --controllers osc,joint --tasks 0,4,8 --episodes 5 \
        --results runs/experts.jsonl

An episode is a success only if the cube was lifted and held without a physics instability
(MuJoCo state reset or thrown cube); ``unstable`` counts those instabilities separately.
Lengths are in control steps (20 Hz), over all episodes; the horizon is ``HORIZONS[controller]``.
With ``--results FILE`` every finished (robot, controller, task) is appended to FILE as one JSON line
and skipped when the command is run again (resumable); the table is printed from the file.

With ``--from-demos DIR`` nothing is simulated: the table is read from the demo files
``DIR/<robot>_<controller>.hdf5`` that ``xrobot collect`` wrote, whose every attempt (kept or not)
ran the same expert with the same episode seeds; a task's episodes are its attempts, its lengths
those of the kept demos, e.g.

    python scripts/expert_table.py --robots all --controllers osc,joint --from-demos data
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np


def _list(text: str, every: tuple[str, ...]) -> list[str]:
    return list(every) if text == "all" else [t.strip() for t in text.split(",") if t.strip()]


def measure(robot: str, controller: str, task: int, episodes: int, seed: int, env) -> dict:
    """``episodes`` expert episodes of one robot, controller and task: success, instabilities, lengths."""
    from xrobot.arm.collect import run_episode

    spec = env._xrobot_spec
    lens, ok, unstable = [], 0, 0
    t0 = time.time()
    for attempt in range(episodes):
        ep = run_episode(spec, task, attempt, seed, env=env)
        lens.append(ep.length)
        ok += ep.success
        unstable += ep.unstable
    return {"robot": robot, "controller": controller, "task": task, "episodes": episodes, "seed": seed,
            "success": int(ok), "unstable": int(unstable), "mean_length": float(np.mean(lens)),
            "max_length": int(max(lens)), "steps": int(sum(lens)), "seconds": time.time() - t0}


def from_demos(path: Path, tasks: list[int]) -> list[dict]:
    """The expert's record in one demo file: per task, its attempts, successes and instabilities
    (the file's collection statistics) and the kept demos' lengths."""
    from xrobot.data import schema as S
    from xrobot.data.hdf5 import DemoFile

    with DemoFile(path) as f:
        stats, lengths = f.stats(), {}
        for _, g in f.iter_demos(tasks):
            lengths.setdefault(int(g.attrs[S.DEMO_TASK]), []).append(int(g.attrs[S.NUM_SAMPLES]))
        out = []
        for k in tasks:
            st = stats.get(k)
            if st is None or not st.attempts:
                continue
            lens = lengths.get(k, [0])
            out.append({"robot": f.robot, "controller": f.controller, "task": k, "episodes": st.attempts,
                        "seed": int(f.attrs.get(S.FILE_SEED, 0)), "success": st.attempts - st.failures - st.unstable,
                        "unstable": st.unstable, "mean_length": float(np.mean(lens)), "max_length": int(max(lens)),
                        "steps": int(sum(lens)) * st.attempts // max(len(lens), 1), "seconds": None})
        return out


def markdown(results: list[dict]) -> str:
    """One row per robot and controller: success per task and over all its tasks."""
    from xrobot.arm.envs.tasks import block_xy

    tasks = sorted({r["task"] for r in results})
    head = " | ".join(f"task {k} ({block_xy(k)[0]:+.1f}, {block_xy(k)[1]:+.1f})" for k in tasks)
    lines = [f"| robot | controller | {head} | all | unstable | mean length | steps/s |",
             "|---|---|" + "---:|" * (len(tasks) + 4)]
    groups = list(dict.fromkeys((r["robot"], r["controller"]) for r in results))
    for robot, controller in groups:
        rows = {r["task"]: r for r in results if (r["robot"], r["controller"]) == (robot, controller)}
        cells = [f"{rows[k]['success']}/{rows[k]['episodes']}" if k in rows else "—" for k in tasks]
        ok, n = sum(r["success"] for r in rows.values()), sum(r["episodes"] for r in rows.values())
        steps = sum(r["steps"] for r in rows.values())
        timed = all(r["seconds"] is not None for r in rows.values())
        rate = f"{steps / max(sum(r['seconds'] for r in rows.values()), 1e-9):.0f}" if timed else "—"
        lines.append(f"| {robot} | {controller} | {' | '.join(cells)} | {ok}/{n} ({ok / n:.0%}) | "
                     f"{sum(r['unstable'] for r in rows.values())} | {steps / n:.1f} | {rate} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from xrobot.arm.envs.robots import CONTROLLERS, SUPPORTED_ROBOTS

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", "--robot", default="Sawyer", help="comma-separated robots, or 'all'")
    ap.add_argument("--controllers", "--controller", default="osc", help="osc, joint, 'osc,joint' or 'all'")
    ap.add_argument("--tasks", default="0-8", help="task ids, e.g. '0-8' or '0,4,8'")
    ap.add_argument("--episodes", type=int, default=20, help="episodes per task")
    ap.add_argument("--seed", type=int, default=0, help="base seed (as xrobot collect --seed)")
    ap.add_argument("--results", default=None, help="JSON-lines file: append each finished task, skip those in it")
    ap.add_argument("--from-demos", default=None, metavar="DIR",
                    help="simulate nothing: read the table from the demo files DIR/<robot>_<controller>.hdf5")
    a = ap.parse_args(argv)

    from xrobot.arm.envs.lift import EnvSpec, make_env
    from xrobot.arm.envs.tasks import parse_tasks
    from xrobot.errors import XRobotError

    try:
        tasks = parse_tasks(a.tasks)
        robots, controllers = _list(a.robots, SUPPORTED_ROBOTS), _list(a.controllers, tuple(CONTROLLERS))
        specs = [EnvSpec(robot=r, controller=c).validate() for r in robots for c in controllers]
        if a.episodes < 1:
            raise XRobotError(f"--episodes must be >= 1, got {a.episodes}")
    except XRobotError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2

    if a.from_demos is not None:
        from xrobot.arm.collect import default_demo_path

        try:
            shown = [r for s in specs for r in from_demos(default_demo_path(s.robot, s.controller, a.from_demos), tasks)]
        except XRobotError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        print(f"\nscripted expert, every attempt of the collections in {a.from_demos}, tasks {a.tasks}\n")
        print(markdown(shown))
        return 0

    results: list[dict] = []
    path = Path(a.results) if a.results else None
    if path is not None and path.exists():
        results = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    done = {(r["robot"], r["controller"], r["task"], r["episodes"], r["seed"]) for r in results}
    for spec in specs:
        todo = [k for k in tasks if (spec.robot, spec.controller, k, a.episodes, a.seed) not in done]
        if not todo:
            continue
        env = make_env(spec)
        for k in todo:
            r = measure(spec.robot, spec.controller, k, a.episodes, a.seed, env)
            results.append(r)
            print(f"{spec.robot}/{spec.controller} task {k}: {r['success']}/{r['episodes']} "
                  f"({r['unstable']} unstable, {r['seconds']:.0f} s)", file=sys.stderr, flush=True)
            if path is not None:
                path.parent.mkdir(parents=True, exist_ok=True)
                with path.open("a") as fh:
                    fh.write(json.dumps(r) + "\n")
        env.close()
    wanted = {(s.robot, s.controller) for s in specs}
    shown = [r for r in results if (r["robot"], r["controller"]) in wanted and r["task"] in tasks
             and r["episodes"] == a.episodes and r["seed"] == a.seed]
    print(f"\nscripted expert, {a.episodes} episodes per task, seed {a.seed}, tasks {a.tasks}\n")
    print(markdown(shown))
    return 0


if __name__ == "__main__":
    sys.exit(main())
