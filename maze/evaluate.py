"""Zero-shot evaluation on a maze domain: batched rollouts of a policy to a goal, with video.

Each episode also records how far it got, in cells of the maze's shortest paths
(:func:`maze.experts.cell_distances`): from the goal at the start, at the closest approach and
at the end, and the cell it ended in. From these, an ``outcome`` (:data:`OUTCOMES`), the maze's
counterpart of the robot's: ``success``; ``near`` (came within one cell of the goal: the
policy found the way and missed the last step); ``partway`` (got closer than it started, never
within one cell: a wrong turn or a wall on the way); ``no_progress`` (never closer than its
start cell: lost from the first step); ``fell`` (the ant flipped over before the horizon).

:func:`evaluate_policy_on` rolls any ``act(obs) -> action`` out (the transfer run, the BC
reference, a reloaded checkpoint); :func:`evaluate_maze_run` re-evaluates a run from its directory
alone (``xrobot maze evaluate``); :func:`proxy_check` rolls the aligned model out on a few proxy
goals in every domain (a transfer run's ``proxy_check`` phase). Episode seeds come from
:func:`eval_seed`, apart from the demo seeds, so no evaluation start is a training start.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from maze.envs import MazeDomainEnv, cell_of, parse_goal
from maze.experts import cell_distances
from maze.settings import TARGET
from xrobot.errors import XRobotError, bad_choice
from xrobot.options import option
from xrobot.pipeline.options import EvaluationOptions
from xrobot.report import RunDir
from xrobot.report.rundir import RunDirArgument

__all__ = ["MazeEvaluateConfig", "eval_seed", "policy_act", "evaluate_policy_on", "evaluate_maze_run", "episode_outcome", "OUTCOMES", "proxy_check",
           "spread_goals"]

OUTCOMES = ("success", "near", "partway", "no_progress", "fell")


def episode_outcome(success: bool, fell: bool, start_cells: int, closest_cells: int) -> str:
    """One of :data:`OUTCOMES` from an episode's result and its distances to the goal in cells."""
    if success:
        return "success"
    if fell:
        return "fell"
    if closest_cells <= 1:
        return "near"
    return "partway" if closest_cells < start_cells else "no_progress"


def eval_seed(seed: int, domain: str, goal: int, index: int) -> int:
    """Evaluation episode seed; spawn key 1 keeps it apart from the demo seeds (maze.collect)."""
    import zlib

    return int(np.random.SeedSequence([seed, zlib.crc32(domain.encode()), goal, index],
                                      spawn_key=(1,)).generate_state(1)[0])


def policy_act(policy, domain: int, task: int):
    """``policy``'s ``act(obs) -> actions`` on ``domain`` and ``task`` for :func:`evaluate_policy_on`;
    a policy with a history (``policy.episodic``: Cond) gives its episodic ``act(obs, slots)`` with
    ``reset(slot)``, which the rollout calls at each episode's start."""
    if hasattr(policy, "episodic"):
        return policy.episodic(domain, task)
    return lambda o: policy.act(o, domain=domain, task=task)


def evaluate_policy_on(act, maze: str, domain: str, goal: int, episodes: int, seed: int = 0,
                       video: int | None = 0, video_dir: str | Path | None = None, label: str = "",
                       progress: bool = False, image_size: int = 192, frame_skip: int = 2,
                       batch: int = 12) -> dict:
    """Roll ``act(obs [N, n]) -> actions [N, a]`` out on ``domain`` for ``episodes`` random starts
    to ``goal``.

    Episodes run ``batch`` at a time in lockstep, one env each, and an env that finishes starts the
    next episode at once, so the policy is called once per step on a batch (one episode at a time
    spends ~3 ms per step in the network's Python overhead alone; an env costs ~0.1 s to build, so
    the pool is not one env per episode). Each episode's outcome depends only on its seed (reset
    calls ``mj_resetData``), not on which env or batch ran it.

    An ``act`` with a ``reset(slot)`` method keeps a history: it is called as ``act(obs, slots)``
    with each row's env slot, and ``reset(slot)`` when that slot starts an episode (:func:`policy_act`).

    Returns the robot case's evaluation dict (success_rate, episodes with index/seed/success/
    length/video, seconds); ``num_unstable`` is 0 (the maze has no physics failures)."""
    from xrobot.report import progress_bar

    n_video = episodes if video is None else min(video, episodes)
    render = n_video > 0 and video_dir is not None
    n_video = n_video if render else 0
    t0 = time.time()
    pool = max(1, min(episodes, max(batch, n_video)))
    envs = [MazeDomainEnv(maze, domain, render=i < n_video, image_size=image_size) for i in range(pool)]
    seeds = [eval_seed(seed, domain, goal, i) for i in range(episodes)]
    success = np.zeros(episodes, bool)
    length = np.zeros(episodes, int)
    frames: dict[int, list] = {i: [] for i in range(n_video)}
    start_cells: dict[int, list] = {}
    # cells from the goal along the maze's shortest paths: at the start, closest, now
    dist = cell_distances(maze, cell_of(maze, goal))
    start_d = np.zeros(episodes, int)
    closest_d = np.zeros(episodes, int)
    now_d = np.zeros(episodes, int)
    end_cell: dict[int, list] = {}
    fell = np.zeros(episodes, bool)
    running: dict[int, int] = {}  # env slot -> episode index
    obs = np.zeros((pool, envs[0].domain.agent_def.obs_dim))
    next_ep = 0
    stateful = hasattr(act, "reset")

    def start(slot: int) -> None:
        nonlocal next_ep
        if next_ep < episodes:
            obs[slot], _ = envs[slot].reset(seed=seeds[next_ep], options={"goal": goal})
            if stateful:
                act.reset(slot)
            start_cells[next_ep] = list(envs[slot].start_cell)
            start_d[next_ep] = closest_d[next_ep] = now_d[next_ep] = dist[envs[slot].start_cell]
            running[slot] = next_ep
            next_ep += 1

    for slot in range(pool):
        start(slot)
    bar = progress_bar(episodes, f"evaluate {maze}/{domain} goal {goal}", "ep", progress)
    while running:
        slots = sorted(running)
        for slot in slots:
            ep = running[slot]
            if ep in frames and envs[slot].t % frame_skip == 0:
                frames[ep].append(envs[slot].render_frame())
        actions = np.asarray(act(obs[slots], slots) if stateful else act(obs[slots]),
                             dtype=np.float64).reshape(len(slots), -1)
        for slot, a in zip(slots, actions):
            ep = running[slot]
            obs[slot], _, terminated, truncated, info = envs[slot].step(a)
            success[ep], done = info["success"], terminated or truncated
            length[ep] = envs[slot].t
            d = dist.get(envs[slot].cell)  # None for a wall cell, touched by rounding at a wall
            if d is not None:
                now_d[ep] = d
                closest_d[ep] = min(closest_d[ep], d)
            if done:
                end_cell[ep] = list(envs[slot].cell)
                fell[ep] = envs[slot].fell
                if ep in frames:
                    frames[ep].append(envs[slot].render_frame())
                del running[slot]
                bar.update(1)
                bar.set_postfix(success=f"{success[:next_ep].mean():.2f}")
                start(slot)
    bar.close()
    for env in envs:
        env.close()
    eps = []
    for i in range(episodes):
        ep = {"index": i, "seed": seeds[i], "start_cell": start_cells[i], "success": bool(success[i]),
              "unstable": False, "length": int(length[i]), "video": None, "end_cell": end_cell[i],
              "start_cells_to_goal": int(start_d[i]), "closest_cells_to_goal": int(closest_d[i]),
              "end_cells_to_goal": int(now_d[i]),
              "outcome": episode_outcome(bool(success[i]), bool(fell[i]), int(start_d[i]), int(closest_d[i]))}
        if i in frames:
            from xrobot.video import caption, write_mp4

            verdict = "SUCCESS" if success[i] else "fail"
            color = (80, 255, 80) if success[i] else (255, 90, 90)
            text = f"{label}{domain} goal {goal} ep {i}"
            n = len(frames[i])
            marked = [caption(f, f"{text} {verdict}" if j >= n - 8 else text,
                              color if j >= n - 8 else (255, 255, 255)) for j, f in enumerate(frames[i])]
            ep["video"] = str(write_mp4(Path(video_dir) / f"{maze}_{domain}_goal{goal}_ep{i:03d}.mp4",
                                        marked, fps=min(25.0, 1.0 / (envs[0].dt * frame_skip))))
        eps.append(ep)
    rate = float(success.mean())
    return {"robot": domain, "domain": domain, "maze": maze, "task_id": goal, "goal_cell": list(cell_of(maze, goal)),
            "success_rate": rate, "success_rate_all": rate, "num_episodes": episodes, "num_unstable": 0,
            "outcomes": {o: sum(e["outcome"] == o for e in eps) for o in OUTCOMES},
            "mean_length": float(length.mean()), "seconds": time.time() - t0, "episodes": eps}


def spread_goals(goals: list[int], k: int) -> list[int]:
    """``k`` of ``goals`` spread evenly over the list (its first and last among them when k > 1)."""
    if not 1 <= k <= len(goals):
        raise XRobotError(f"need 1 to {len(goals)} goals to spread, got {k}")
    if k == 1:
        return [goals[len(goals) // 2]]
    return [goals[round(i * (len(goals) - 1) / (k - 1))] for i in range(k)]


def proxy_check(act, maze: str, domains: dict[str, int], goals: list[int], episodes: int,
                seed: int = 0) -> dict:
    """Success of ``act(obs, domain_index, goal)`` on proxy ``goals`` in each domain.

    Run on the model as alignment left it, this asks whether the alignment phase's behavioural
    cloning learnt the proxy tasks at all, in each domain, before anything is transferred: the
    target task cannot cross better than the proxies it is aligned on were learnt (on Maze-D
    medium at the CPU budget they were not, docs/results-maze.md, "The proxy check"). Returns per domain the
    mean success rate and, per goal, its success rate and outcome counts."""
    out: dict = {"goals": list(goals), "episodes": episodes, "domains": {}}
    for name, d in domains.items():
        per_goal = {}
        for g in goals:
            r = evaluate_policy_on(lambda o, d=d, g=g: act(o, d, g), maze, name, g, episodes, seed)
            per_goal[str(g)] = {"success_rate": r["success_rate"], "outcomes": r["outcomes"]}
        out["domains"][name] = {"success_rate": float(np.mean([v["success_rate"] for v in per_goal.values()])),
                                "goals": per_goal}
    return out


@dataclass(kw_only=True)
class MazeEvaluateConfig(RunDirArgument, EvaluationOptions):
    """Options of ``xrobot maze evaluate`` (:func:`evaluate_maze_run`): a run directory, where to
    evaluate it, and how (:class:`~xrobot.pipeline.options.EvaluationOptions`)."""

    domain: str | None = None
    """Domain to run on (default: the run's target)."""
    goal: str | None = None
    """Goal id or cell (default: the run's target goal)."""
    aligned: bool = False
    """The model as alignment left it (aligned.pt, before adaptation), e.g. on a proxy ``--goal``."""
    video: int | None = option(0, metavar="N")
    """Videos of the first N episodes (None: every episode)."""


def evaluate_maze_run(run_dir: str | os.PathLike, domain: str | None = None, goal=None,
                      episodes: int = 50, video: int | None = 0, seed: int = 0,
                      progress: bool = True, write: bool = True, device: str = "cpu",
                      aligned: bool = False) -> dict:
    """Evaluate a maze run's checkpoint on ``domain`` (default its target) and ``goal`` (default
    its target goal) from the run directory alone. ``aligned``: the model as alignment left it
    (``aligned.pt``, before adaptation) instead, e.g. on a proxy goal, to see whether the
    alignment learnt it (the run's proxy check, on any goal and as many episodes as wanted)."""
    from xrobot.methods.latent import load_checkpoint
    from xrobot.core.runtime import torch_threads
    from xrobot.methods import policy_from_run
    from xrobot.pipeline import check_evaluation_options

    check_evaluation_options(episodes, video, seed)
    run = RunDir(run_dir)
    run.check_kind("maze", "xrobot maze evaluate")
    policy = policy_from_run(run.path, device)
    meta = policy.meta
    if aligned:
        if not run.aligned.exists():
            raise XRobotError(f"{str(run.path)!r} has no {run.aligned.name} (GAMA runs have none)")
        policy = load_checkpoint(run.aligned, device)
    if meta.get("kind") != "maze":
        raise XRobotError(f"{str(run.path)!r} is not a maze run (use `xrobot evaluate`)")
    domain = domain or meta["target"]
    if domain not in meta["domains"]:
        raise bad_choice("domain for this run", domain, list(meta["domains"]))
    goal = meta["target_goal"] if goal is None else parse_goal(meta["maze"], goal)
    d = meta["domains"][domain]
    name = f"{'aligned_' if aligned else ''}{domain}_goal{goal}_seed{seed}"
    vdir = (run.videos if not write else run.path / "evaluations" / name)
    label = f"{meta['setting']} {meta['method']} " if d == TARGET else f"{meta['setting']} source "
    with torch_threads(1):  # a batch of a few states per simulator step
        result = evaluate_policy_on(policy_act(policy, d, goal), meta["maze"], domain, goal,
                                    episodes, seed, video, vdir, label=label, progress=progress)
    result["model"] = "aligned" if aligned else "checkpoint"
    if write:
        run.write_evaluation(name, result)
    return result
