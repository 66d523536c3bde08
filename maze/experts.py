"""Scripted maze experts: BFS over cells, then steer through the cell centres to the goal cell.

- Force point (inertia): D4RL's waypoint controller,
  ``a = clip(10 * (waypoint - pos) - 1 * vel, -1, 1)``, moving on to the next waypoint once within
  0.1 of the current one (D4RL's ``solve_thresh``; D4RL also waits for the speed to drop below 0.1
  there, which only slows the expert down: ~93 instead of ~68 steps per umaze episode).
- No-inertia point (action = velocity): P-control ``a = clip(10 * (waypoint - pos), -1, 1)``; with
  ``dt * VELOCITY_SCALE * 10 = 0.3`` it closes 30% of the remaining distance per step near a
  waypoint, so it never overshoots.
- Ant: the learned walker (:class:`maze.ant.AntWalker`, PPO, shipped as ``assets/ant_walker.npz``)
  walks the heading ``waypoint - pos`` at its trained speed; it moves on to the next waypoint
  ``ANT_SWITCH_AHEAD`` (m) before reaching a cell centre along the path (see :class:`AntExpert`).
  This is the paper's "PPO agent that moves one square up, down, left or right, composed with
  BFS" (App. C.2).

Waypoints are the centres of the BFS path's cells after the start cell, ending in the goal cell's
centre. The experts aim at the goal *cell* (the task), not at the episode's noisy goal point,
which the policies never observe either; reaching the centre is always a success since the goal
noise is at most 0.25 per axis (0.35 < 0.45 away). Experts see the world-frame state and produce
world-frame actions; :func:`run_expert_episode` maps them into the domain.
"""

from __future__ import annotations

import functools
import os
import time
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np

from maze.envs import MazeDomainEnv, cell_center, free_cells, maze_map
from xrobot.errors import XRobotError
from xrobot.options import option

__all__ = ["bfs_path", "cell_distances", "WaypointExpert", "AntExpert", "expert_for", "run_expert_episode", "ExpertEpisode",
           "measure_expert", "ExpertCheckConfig", "default_walker", "DEFAULT_WALKER"]

SWITCH_DIST = 0.1
P_GAIN, D_GAIN = 10.0, -1.0
ANT_SWITCH_AHEAD = 0.3
#: The shipped ant walker (``scripts/train_ant_walker.py``'s export); ``XROBOT_ANT_WALKER`` overrides.
DEFAULT_WALKER = Path(__file__).resolve().parents[1] / "assets" / "ant_walker.npz"


def _free_neighbours(m: list[list], c: tuple[int, int]) -> list[tuple[int, int]]:
    """The free cells 4-connected to ``c`` in map ``m``, in a fixed order (down, up, right, left)."""
    out = []
    for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        n = (c[0] + di, c[1] + dj)
        if 0 <= n[0] < len(m) and 0 <= n[1] < len(m[0]) and m[n[0]][n[1]] != 1:
            out.append(n)
    return out


def bfs_path(maze: str, start: tuple[int, int], goal: tuple[int, int]) -> list[tuple[int, int]]:
    """Shortest 4-connected cell path from ``start`` to ``goal``, both included."""
    m = maze_map(maze)
    start, goal = tuple(start), tuple(goal)
    prev: dict = {start: None}
    queue = deque([start])
    while queue:
        c = queue.popleft()
        if c == goal:
            break
        for n in _free_neighbours(m, c):
            if n not in prev:
                prev[n] = c
                queue.append(n)
    if goal not in prev:
        raise ValueError(f"no path from {start} to {goal} in {maze}")
    path = [goal]
    while prev[path[-1]] is not None:
        path.append(prev[path[-1]])
    return path[::-1]


@functools.lru_cache(maxsize=64)
def cell_distances(maze: str, goal: tuple[int, int]) -> Mapping[tuple[int, int], int]:
    """Steps of the shortest 4-connected cell path from every free cell to ``goal`` (0 at it);
    read-only, since it is cached."""
    m = maze_map(maze)
    goal = (int(goal[0]), int(goal[1]))
    dist = {goal: 0}
    queue = deque([goal])
    while queue:
        c = queue.popleft()
        for n in _free_neighbours(m, c):
            if n not in dist:
                dist[n] = dist[c] + 1
                queue.append(n)
    return MappingProxyType(dist)


class WaypointExpert:
    """Waypoint follower for one episode; ``inertia`` picks PD (force point) or P (no inertia)."""

    def __init__(self, maze: str, start_cell, goal_cell, inertia: bool = True):
        path = bfs_path(maze, start_cell, goal_cell)
        self.waypoints = [cell_center(maze, c) for c in path[1:]] or [cell_center(maze, goal_cell)]
        self.k = 0
        self.inertia = inertia

    def act(self, native_obs: np.ndarray) -> np.ndarray:
        pos, vel = native_obs[:2], native_obs[2:4]
        if self.k < len(self.waypoints) - 1 and np.linalg.norm(self.waypoints[self.k] - pos) < SWITCH_DIST:
            self.k += 1
        err = self.waypoints[self.k] - pos
        a = P_GAIN * err + (D_GAIN * vel if self.inertia else 0.0)
        return np.clip(a, -1.0, 1.0)


@functools.lru_cache(maxsize=4)
def default_walker(path: str | None = None):
    """The ant walker at ``path`` (default ``$XROBOT_ANT_WALKER`` or ``DEFAULT_WALKER``), loaded once."""
    from maze.ant import AntWalker

    path = Path(path or os.environ.get("XROBOT_ANT_WALKER") or DEFAULT_WALKER)
    if not path.exists():
        raise XRobotError(f"no ant walker at {str(path)!r}: the ant's expert needs one; train it with "
                          f"'python scripts/train_ant_walker.py --out {path}' (see maze/README.md)")
    return AntWalker(path)


class AntExpert:
    """BFS over cells, then the walker along the heading to the next cell centre (ant's native obs).

    It moves on to the next waypoint once it is within ``ANT_SWITCH_AHEAD`` m of the current one
    *along the path* (whatever its sideways offset), so it turns near the corner's centre, away
    from the walls (turning 1 m early put its legs on the outer wall, and wall contact is what
    flips it), and never circles a waypoint it passed off-centre. The last waypoint is the
    episode's goal point when ``goal`` is given (the expert is privileged; the learned policies
    are not given it): a four-direction walker at 1.4 m/s circles a point at ~0.5 m, and the cell
    centre can be 0.35 m from the goal, against a 0.45 m success radius."""

    def __init__(self, maze: str, start_cell, goal_cell, scale: float, walker=None, goal=None):
        path = bfs_path(maze, start_cell, goal_cell)
        centres = [cell_center(maze, c, scale) for c in path]
        self.waypoints = centres[1:] or [centres[0]]
        self.directions = [b - a for a, b in zip(centres, centres[1:])] or [np.zeros(2)]
        self.directions = [d / max(np.linalg.norm(d), 1e-9) for d in self.directions]
        if goal is not None:
            self.waypoints[-1] = np.asarray(goal, dtype=np.float64)
        self.k = 0
        self.walker = walker or default_walker()
        self.walker.reset()

    def act(self, native_obs: np.ndarray) -> np.ndarray:
        pos = native_obs[:2]
        while self.k < len(self.waypoints) - 1 and \
                (self.waypoints[self.k] - pos) @ self.directions[self.k] < ANT_SWITCH_AHEAD:
            self.k += 1
        return self.walker.act(native_obs[2:], self.waypoints[self.k] - pos)


def expert_for(env: MazeDomainEnv):
    """The expert of ``env``'s current episode (call after ``env.reset``)."""
    if env.is_ant:
        return AntExpert(env.maze.name, env.start_cell, env.goal_cell, env.scale, goal=env.goal)
    return WaypointExpert(env.maze.name, env.start_cell, env.goal_cell,
                          inertia=env.domain.dynamics == "force")


@dataclass
class ExpertEpisode:
    obs: np.ndarray  # [T, n] domain observations before each action
    actions: np.ndarray  # [T, a] domain actions
    native: np.ndarray  # [T, n] world-frame native observation before each action
    success: bool
    frames: list | None = None
    fell: bool = False  # the ant flipped over (the episode ended there, a failure)

    @property
    def length(self) -> int:
        return len(self.actions)


def run_expert_episode(env: MazeDomainEnv, task: int, seed: int, start_cell=None,
                       render: bool = False, action_noise: float = 0.0) -> ExpertEpisode:
    """One expert episode in ``env``'s domain (domain-frame obs and actions are recorded).

    ``action_noise`` > 0 runs DART-style noise injection (Laskey et al. 2017): the env executes
    the expert's action plus N(0, action_noise^2) per dimension, clipped to [-1, 1], while the
    *clean* expert action is recorded. Cloning then sees states a little off the expert's path
    labelled with the expert's correction, which behavioural cloning of a gait needs: without it
    the cloned ant drifts off the narrow set of states its demos cover and stops or flips. The
    noise is drawn from ``seed``, so an episode stays a function of its seed."""
    obs, _ = env.reset(seed=seed, options={"goal": task, "start_cell": start_cell})
    expert = expert_for(env)
    noise_rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(7,)))
    observations, actions, native, frames = [], [], [], []
    success = False
    for _ in range(env.horizon):
        w = env.native_obs()
        observations.append(obs)
        native.append(w)
        if render:
            frames.append(env.render_frame())
        a = env.domain.action_from_native(expert.act(w))
        actions.append(a)
        if action_noise > 0:
            a = np.clip(a + noise_rng.normal(0.0, action_noise, np.shape(a)), -1.0, 1.0)
        obs, _, terminated, truncated, info = env.step(a)
        success = info["success"]
        if terminated or truncated:
            break
    if render:
        frames.append(env.render_frame())
    return ExpertEpisode(np.array(observations), np.array(actions, dtype=np.float32), np.array(native),
                         success, frames if render else None, fell=env.fell)


@dataclass(kw_only=True)
class ExpertCheckConfig:
    """Options of ``xrobot maze expert`` (:func:`measure_expert` on every maze and domain named)."""

    maze: str = "umaze,medium"
    """The mazes, comma-separated."""
    domain: str = "point,point-noinertia"
    """The domains, comma-separated."""
    episodes: int = 100
    """Episodes per maze and domain, each a random goal and start."""
    seed: int = 0
    """Seed of the goals and starts."""
    expert_noise: float = option(0.0, metavar="STD")
    """DART noise on the executed action."""


def measure_expert(maze: str, domain: str, episodes: int = 100, seed: int = 0,
                   action_noise: float = 0.0) -> dict:
    """Success rate, steps per episode and simulation speed of the expert on random goal/start
    pairs (with ``action_noise`` as in :func:`run_expert_episode`)."""
    env = MazeDomainEnv(maze, domain)
    rng = np.random.default_rng(seed)
    n = len(free_cells(maze))
    lengths, successes, fell, t0, steps = [], 0, 0, time.perf_counter(), 0
    for _ in range(episodes):
        ep = run_expert_episode(env, int(rng.integers(n)), int(rng.integers(2**31 - 1)),
                                action_noise=action_noise)
        successes += ep.success
        fell += ep.fell
        steps += ep.length
        if ep.success:
            lengths.append(ep.length)
    wall = time.perf_counter() - t0
    env.close()
    return {"maze": maze, "domain": domain, "episodes": episodes, "action_noise": action_noise,
            "success_rate": successes / episodes, "fell": fell,
            "mean_steps": float(np.mean(lengths)) if lengths else float("nan"),
            "max_steps": int(np.max(lengths)) if lengths else 0, "steps_per_s": steps / wall,
            "seconds": wall}
