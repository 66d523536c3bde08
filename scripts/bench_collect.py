#!/usr/bin/env python
"""How fast one collection worker runs, next to the raw MuJoCo physics it is built on.

In one process, for one robot and controller:

1. builds the environment and runs one expert episode (timed separately: the first episode pays
   for numba's compilation or cache loading, up to ~30 s on a cold cache);
2. runs ``--episodes`` more expert episodes, tasks 0-8 in turn, with
   :func:`xrobot.arm.collect.run_episode` exactly as a collection worker does (no rendering);
   the time spent in the expert's ``act`` (IK), in ``env.step`` and in ``env.reset`` is measured on
   the side;
3. right after each episode, runs raw ``mujoco.mj_step`` on the same compiled model with a copy of
   its data, 25 substeps (control_freq 20 Hz, timestep 0.002 s) per control step, from the episode's
   recorded states with the controls applied at those steps. Worker and raw physics alternate
   episode by episode, so a change in the machine's load reaches both alike; their ratio is the
   figure of merit (1.0: the worker runs at the physics' own pace);
4. with ``--robosuite``, also runs every episode through robosuite's own control loop (the
   stepping of model version 2: robosuite's controllers at every substep, its observables), on a
   second env, interleaved the same way: the before/after of the compiled loop in one process;

and extrapolates the wall time of a full collection (600 kept demos x 9 tasks).

    python scripts/bench_collect.py --robot UR5e --episodes 18 --robosuite
    python scripts/bench_collect.py --robot UR5e --controller joint --episodes 2 --cold-cache

Timings are wall-clock in this process; anything else running on the machine slows them down
(the ratios less than the absolute times).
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


class _Timed:
    """``env.step`` and ``env.reset`` timed on the side, and the controls of every control step
    (those of its last substep) recorded for the raw-physics replay."""

    def __init__(self, env):
        self.env, self.step_s, self.reset_s, self.ctrls = env, 0.0, 0.0, []
        step, reset = env.step, env.reset

        def timed_step(action):
            t = time.perf_counter()
            out = step(action)
            self.step_s += time.perf_counter() - t
            self.ctrls.append(np.array(env.sim.data.ctrl))
            return out

        def timed_reset(*args, **kwargs):
            t = time.perf_counter()
            out = reset(*args, **kwargs)
            self.reset_s += time.perf_counter() - t
            return out

        env.step, env.reset = timed_step, timed_reset

    def clear(self):
        self.step_s = self.reset_s = 0.0
        self.ctrls = []


def _raw_physics(model, data, states, ctrls, substeps: int) -> float:
    import mujoco

    nq, nv = model.nq, model.nv
    t0 = time.perf_counter()
    for s, c in zip(states, ctrls):
        data.qpos[:] = s[1:1 + nq]
        data.qvel[:] = s[1 + nq:1 + nq + nv]
        data.ctrl[:] = c
        for _ in range(substeps):
            mujoco.mj_step(model, data)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="Sawyer")
    ap.add_argument("--controller", default="osc", help="osc or joint")
    ap.add_argument("--episodes", type=int, default=18, help="timed expert episodes (after the first)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robosuite", action="store_true",
                    help="also time robosuite's own control loop (model version 2's stepping), interleaved")
    ap.add_argument("--cold-cache", action="store_true",
                    help="compile the numba functions (robosuite's and xrobot's) into an empty cache (a first run)")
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
    import xrobot.arm.experts as expert_mod
    from xrobot.arm.collect import run_episode
    from xrobot.arm.envs.lift import EnvSpec, make_env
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
    timed = _Timed(env)
    before = None
    if a.robosuite:
        before = make_env(spec)
        before.compiled_control = False
        before_timed = _Timed(before)

    t0 = time.perf_counter()
    first = run_episode(spec, 0, 10_000, a.seed, env=env)
    t_first = time.perf_counter() - t0
    if before is not None:
        run_episode(spec, 0, 10_000, a.seed, env=before)
        before_timed.clear()

    model = env.sim.model._model
    data = copy.copy(env.sim.data._data)
    substeps = int(round(env.control_timestep / model.opt.timestep))
    timed.clear()
    act_time[0] = 0.0
    t_collect = t_raw = t_before = t_raw_before = t_expert = 0.0
    steps = kept = before_steps = 0
    for i in range(a.episodes):
        task, attempt = i % TASKS, 10_001 + i
        timed.ctrls = []
        act0 = act_time[0]
        t = time.perf_counter()
        ep = run_episode(spec, task, attempt, a.seed, env=env)
        t_collect += time.perf_counter() - t
        t_expert += act_time[0] - act0
        assert len(ep.states) == len(timed.ctrls) == ep.length, (len(ep.states), len(timed.ctrls), ep.length)
        t_raw += _raw_physics(model, data, ep.states, timed.ctrls, substeps)
        steps += ep.length
        kept += ep.success
        if before is not None:
            before_timed.ctrls = []
            t = time.perf_counter()
            old = run_episode(spec, task, attempt, a.seed, env=before)
            t_before += time.perf_counter() - t
            t_raw_before += _raw_physics(model, data, old.states, before_timed.ctrls, substeps)
            before_steps += old.length
    expert_mod.LiftExpert.act = orig_act
    t_step, t_reset = timed.step_s, timed.reset_s
    success = kept / a.episodes
    mean_len = steps / a.episodes

    def row(name, seconds, note=""):
        sps = steps / seconds
        print(f"| {name} | {1000 * seconds / steps:.2f} | {seconds / t_collect:.0%} | {sps:,.0f} | {note} |")

    print(f"\n{a.robot} / {a.controller}: {a.episodes} timed episodes, {steps} control steps "
          f"({substeps} substeps of {model.opt.timestep} s each), expert success {success:.0%}, "
          f"mean length {mean_len:.1f}\n")
    print("| what | ms per control step | share of collection time | steps/s at this cost alone | note |")
    print("|---|---:|---:|---:|---|")
    row("collection worker: `run_episode`, all of it", t_collect)
    row("  `env.step` (controllers, physics, observations)", t_step)
    row(f"    raw `mj_step` x {substeps}, same model, states and controls", t_raw,
        f"{steps * substeps / t_raw:,.0f} substeps/s, measured right after each episode")
    row("    the rest of `env.step` (difference)", max(t_step - t_raw, 1e-9))
    row("  the expert's `act` (waypoints, IK)", t_expert)
    row("  `env.reset` (IK-sampled start pose), spread over the steps", t_reset)
    row("  the rest: state and observation logging", max(t_collect - t_step - t_expert - t_reset, 1e-9))
    print(f"\nworker/raw ratio: {t_raw / t_collect:.2f} (the worker runs at {t_raw / t_collect:.0%} of raw "
          f"MuJoCo's rate on the same states and controls)")
    if before is not None:
        print(f"robosuite's own control loop, same episodes interleaved: {1000 * t_before / before_steps:.2f} ms "
              f"per control step, worker/raw ratio {t_raw_before / t_before:.2f}; the compiled loop is "
              f"{t_before / before_steps / (t_collect / steps):.1f}x faster")
    print(f"\none-off: imports {t_import:.1f} s, env build (robosuite import, model) {t_build:.1f} s, first episode "
          f"{t_first:.1f} s ({first.length} steps; numba cache {'cold' if a.cold_cache else 'as found'})")

    kept_total = DEMOS_PER_TASK * TASKS
    attempts = kept_total / max(success, 1e-9)
    total_steps = attempts * mean_len
    per_worker = steps / t_collect
    print(f"\nExtrapolation: {DEMOS_PER_TASK} demos x {TASKS} tasks = {kept_total} kept demos; at "
          f"{success:.0%} expert success that is {attempts:,.0f} attempts x {mean_len:.0f} steps = "
          f"{total_steps / 1e6:.2f} M control steps.\n")
    print("| workers | wall time | assumption |")
    print("|---:|---:|---|")
    for w, note in ((1, "one worker at the rate measured here"),
                    (2, "two workers on this machine's 2 cores, linear scaling (both cores idle "
                        "otherwise; MuJoCo is single-threaded); the main process only writes HDF5")):
        minutes = total_steps / (per_worker * w) / 60 + (t_build + t_first) / 60
        print(f"| {w} | {minutes:.0f} min | {note} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
