#!/usr/bin/env python
"""How fast one collection worker runs, next to the raw MuJoCo physics it is built on.

In one process, for one robot and controller:

1. builds the environment and runs one expert episode (timed separately: the first episode pays
   for robosuite's numba JIT compilation, up to ~30 s on a cold cache);
2. runs ``--episodes`` more expert episodes, tasks 0-8 in turn, with
   :func:`xrobot.demos.collect.run_episode` exactly as a collection worker does (no rendering);
   the time spent in the expert's ``act`` (IK) is measured on the side, and
   the time spent in ``env.step`` and ``env.reset`` likewise;
3. runs raw ``mujoco.mj_step`` on the same compiled model with a copy of its data, 25 substeps
   (control_freq 20 Hz, timestep 0.002 s) per control step, from the episodes' recorded states
   with the controls robosuite applied at those steps;

and extrapolates the wall time of a full collection (600 kept demos x 9 tasks).

    python scripts/bench_collect.py --robot UR5e --controller joint --episodes 18
    python scripts/bench_collect.py --robot UR5e --controller joint --episodes 2 --cold-cache

Timings are wall-clock in this process; anything else running on the machine slows them down.
"""

from __future__ import annotations

import argparse
import copy
import os
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np

DEMOS_PER_TASK, TASKS = 600, 9


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="Sawyer")
    ap.add_argument("--controller", default="osc", help="osc or joint")
    ap.add_argument("--episodes", type=int, default=18, help="timed expert episodes (after the first)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cold-cache", action="store_true",
                    help="compile robosuite's numba functions into an empty cache (a first run)")
    a = ap.parse_args(argv)
    if a.episodes < 1:
        print("error: --episodes must be >= 1", file=sys.stderr)
        return 2

    if a.cold_cache:
        import atexit
        import shutil
        import tempfile

        cache = tempfile.mkdtemp(prefix="numba_cold_")
        atexit.register(shutil.rmtree, cache, ignore_errors=True)
        os.environ["NUMBA_CACHE_DIR"] = cache
    t_import = time.perf_counter()
    import mujoco

    import xrobot.demos.expert as expert_mod
    from xrobot.demos.collect import run_episode
    from xrobot.envs.lift import EnvSpec, make_env
    from xrobot.errors import XRobotError

    try:
        spec = EnvSpec(robot=a.robot, controller=a.controller).validate()
    except XRobotError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2

    # time spent inside the expert (waypoints + IK), measured on the side
    act_time = [0.0]
    orig_act = expert_mod.LiftExpert.act

    def timed_act(self):
        t = time.perf_counter()
        out = orig_act(self)
        act_time[0] += time.perf_counter() - t
        return out

    expert_mod.LiftExpert.act = timed_act

    t0 = time.perf_counter()
    env = make_env(spec)
    t_build = time.perf_counter() - t0
    t_import = t0 - t_import

    # env.step / env.reset timed on the side; the controls robosuite applied at each control step
    # (last substep) recorded for the raw-physics replay
    ctrls: list[np.ndarray] = []
    env_time = {"step": 0.0, "reset": 0.0}
    env_step, env_reset = env.step, env.reset

    def timed_step(action):
        t = time.perf_counter()
        out = env_step(action)
        env_time["step"] += time.perf_counter() - t
        ctrls.append(np.array(env.sim.data.ctrl))
        return out

    def timed_reset(*args, **kwargs):
        t = time.perf_counter()
        out = env_reset(*args, **kwargs)
        env_time["reset"] += time.perf_counter() - t
        return out

    env.step, env.reset = timed_step, timed_reset

    t0 = time.perf_counter()
    first = run_episode(spec, 0, 10_000, a.seed, env=env)
    t_first = time.perf_counter() - t0

    ctrls.clear()
    act_time[0] = env_time["step"] = env_time["reset"] = 0.0
    episodes = []
    t0 = time.perf_counter()
    for i in range(a.episodes):
        episodes.append(run_episode(spec, i % TASKS, 10_001 + i, a.seed, env=env))
    t_collect = time.perf_counter() - t0
    t_expert, t_step, t_reset = act_time[0], env_time["step"], env_time["reset"]
    del env.step, env.reset  # back to the class's methods
    steps = sum(ep.length for ep in episodes)
    success = sum(ep.success for ep in episodes) / len(episodes)
    mean_len = steps / len(episodes)

    # raw physics: the same compiled model, a copy of its data, 25 substeps per control step
    model = env.sim.model._model
    data = copy.copy(env.sim.data._data)
    substeps = int(round(env.control_timestep / model.opt.timestep))
    nq, nv = model.nq, model.nv
    states = np.concatenate([ep.states for ep in episodes])
    assert len(states) == len(ctrls) == steps, (len(states), len(ctrls), steps)
    t0 = time.perf_counter()
    for s, c in zip(states, ctrls):
        data.qpos[:] = s[1:1 + nq]
        data.qvel[:] = s[1 + nq:1 + nq + nv]
        data.ctrl[:] = c
        for _ in range(substeps):
            mujoco.mj_step(model, data)
    t_raw = time.perf_counter() - t0

    def row(name, seconds, note=""):
        sps = steps / seconds
        print(f"| {name} | {1000 * seconds / steps:.2f} | {seconds / t_collect:.0%} | {sps:,.0f} | {note} |")

    print(f"\n{a.robot} / {a.controller}: {len(episodes)} timed episodes, {steps} control steps "
          f"({substeps} substeps of {model.opt.timestep} s each), expert success {success:.0%}, "
          f"mean length {mean_len:.1f}\n")
    print("| what | ms per control step | share of collection time | steps/s at this cost alone | note |")
    print("|---|---:|---:|---:|---|")
    row("collection worker: `run_episode`, all of it", t_collect)
    row("  `env.step` (robosuite controllers, observables, physics)", t_step)
    row(f"    raw `mj_step` x {substeps}, same model, states and controls", t_raw,
        f"{steps * substeps / t_raw:,.0f} substeps/s, measured separately")
    row("    robosuite's own overhead (difference)", max(t_step - t_raw, 1e-9))
    row("  the expert's `act` (waypoints, IK)", t_expert)
    row("  `env.reset` (IK-sampled start pose)", t_reset, "per episode")
    row("  the rest: state and observation logging", max(t_collect - t_step - t_expert - t_reset, 1e-9))
    print(f"\none-off: imports {t_import:.1f} s, env build (robosuite import, model) {t_build:.1f} s, first episode "
          f"{t_first:.1f} s ({first.length} steps, {first.length / t_first:.0f} steps/s; "
          f"numba cache {'cold' if a.cold_cache else 'as found'})")

    kept = DEMOS_PER_TASK * TASKS
    attempts = kept / max(success, 1e-9)
    total_steps = attempts * mean_len
    per_worker = steps / t_collect
    print(f"\nExtrapolation: {DEMOS_PER_TASK} demos x {TASKS} tasks = {kept} kept demos; at "
          f"{success:.0%} expert success that is {attempts:,.0f} attempts x {mean_len:.0f} steps = "
          f"{total_steps / 1e6:.2f} M control steps.\n")
    print("| workers | wall time | assumption |")
    print("|---:|---:|---|")
    for w, note in ((1, "one worker at the rate measured here"),
                    (2, "two workers on this machine's 2 cores, linear scaling (both cores idle "
                        "otherwise; MuJoCo is single-threaded); the main process only writes HDF5")):
        hours = total_steps / (per_worker * w) / 3600 + (t_build + t_first) / 3600
        print(f"| {w} | {hours:.1f} h | {note} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
