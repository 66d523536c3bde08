"""Resumable expert-demo collection for one (maze, domain) into the shared HDF5 layout.

One file per maze and domain, ``<data_dir>/<maze>_<domain>.hdf5`` (default ``data/maze``), written
by :class:`xrobot.data.hdf5.DemoWriter` in the robomimic layout of :mod:`xrobot.data.schema`:

    data/demo_<i>/obs/pos [T, 2], obs/vel [T, 2]   the domain's own observation (e.g. x/y swapped)
    data/demo_<i>/actions [T, 2]                    the domain's own action (e.g. negated)
    data/demo_<i>/states  [T, 4]                    MuJoCo's (qpos, qvel) = world (x, y, vx, vy)
    data/demo_<i>/rewards [T]                       the env's sparse reward (1 once within 0.45)
    data/demo_<i> attrs  task_id = goal id (maze.envs), block_xy = goal-cell centre, seed, attempt
    data attrs           robot = domain name, controller = dynamics[-negated], env_args (JSON with
                         the maze, the domain definition and the env id), state layouts

so ``xrobot.data.dataset.load_demo_arrays`` reads them like the robot files. Files are keyed by
domain rather than by setting because a domain means the same in every setting (``point`` is the
source of O and OA and the target of D): its demos are collected once per maze and shared.

Episode ``attempt`` of goal ``k`` starts from seed ``SeedSequence([seed, crc32(domain), k,
attempt])``: deterministic, resumable (a rerun continues at the next attempt of each goal), and
different per domain, so the two domains of a setting get *unpaired* demonstrations (different
start cells and noise), as the method assumes.

Experts run with DART action noise where the agent needs it (``DEFAULT_ACTION_NOISE``, recorded
in ``env_args["xrobot_maze"]["expert_action_noise"]``): the executed action is the expert's plus
Gaussian noise, the recorded one is the expert's, so cloning sees how the expert recovers. A file
is only resumed with the noise it was started with.

Scales (trajectories per goal; the paper has ~10k over the proxy tasks, App. C.2):
``paper`` 10000 / (goals - 1) per goal (umaze 1667, medium 400; the ant in medium 5000 / 25 =
200, as in the paper's Maze-MR), ``small`` a tenth of that (167 / 40, ant medium 20), ``tiny`` 5
per goal.
"""

from __future__ import annotations

import json
import math
import sys
import time
import zlib
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from maze.envs import MazeDomainEnv, cell_center, free_cells, num_tasks, parse_goals
from maze.experts import run_expert_episode
from maze.settings import VELOCITY_SCALE, get_domain, get_maze, get_setting
from xrobot import __version__
from xrobot.data import schema as S
from xrobot.data.hdf5 import DemoFile, DemoWriter, Episode, TaskStats
from xrobot.data.layout import StateLayout
from xrobot.errors import MAX_COUNT, MAX_SEED, XRobotError, bad_choice, check_int
from xrobot.options import option

__all__ = ["SCALES", "DEFAULT_ACTION_NOISE", "default_action_noise", "demos_per_goal", "MazeCollectConfig",
           "MazeCollectCommand", "MazeCollectResult", "collect", "collect_setting", "default_demo_path", "episode_seed",
           "domain_layout", "env_args", "check_demo_file"]

SCALES = ("paper", "small", "tiny")
#: Default DART action noise of each agent's expert (``maze.experts.run_expert_episode``). The
#: ant's gait clones better from demos that show recoveries (plain BC on a proxy goal 0.35 -> 0.50,
#: maze/README.md); 0.1 per torque keeps the expert at 89 % / 86 % (umaze / medium, 100 episodes;
#: umaze 40 episodes: noise 0 -> 98 %, 0.1 -> 93 %, 0.2 -> 80 %, 0.3 -> 60 %, the rest flip).
#: The point's waypoint expert needs none.
DEFAULT_ACTION_NOISE = {"point": 0.0, "ant": 0.1}


def default_action_noise(domain: str) -> float:
    return DEFAULT_ACTION_NOISE.get(get_domain(domain).agent, 0.0)


PAPER_TRAJECTORIES = 10_000
#: App. C.2: Maze-MR's medium maze had ~5k trajectories (umaze and the point settings ~10k).
PAPER_TRAJECTORIES_ANT = {"umaze": 10_000, "medium": 5_000}


def demos_per_goal(maze: str, scale: str, agent: str = "point") -> int:
    """Demonstrations per goal at ``scale`` (see the module docstring)."""
    proxies = num_tasks(maze) - 1
    total = PAPER_TRAJECTORIES_ANT[maze] if agent == "ant" else PAPER_TRAJECTORIES
    if scale == "paper":
        return math.ceil(total / proxies)
    if scale == "small":
        return math.ceil(total / 10 / proxies)
    if scale == "tiny":
        return 5
    raise bad_choice("scale", scale, SCALES)


def default_demo_path(maze: str, domain: str, data_dir: str = "data/maze", action_noise: float | None = None) -> Path:
    """``<data_dir>/<maze>_<domain>.hdf5``; demos of an expert noise other than the domain's
    default get a file of their own (``..._noise0.3.hdf5``), so that settings sharing a domain
    never mix noise levels nor refuse each other's files."""
    if action_noise is None or math.isclose(float(action_noise), default_action_noise(domain)):
        return Path(data_dir) / f"{maze}_{domain}.hdf5"
    return Path(data_dir) / f"{maze}_{domain}_noise{float(action_noise):g}.hdf5"


def episode_seed(seed: int, domain: str, task: int, attempt: int) -> int:
    return int(np.random.SeedSequence([seed, zlib.crc32(domain.encode()), task, attempt]).generate_state(1)[0])


def domain_layout(domain: str) -> StateLayout:
    a = get_domain(domain).agent_def
    return StateLayout(a.obs_keys, a.obs_sizes)


def env_args(maze: str, domain: str, action_noise: float | None = None) -> dict:
    """What rebuilds the env (stored as the file's ``env_args`` and in checkpoints), and how its
    expert was run (``expert_action_noise``; None: the domain's default)."""
    m, d = get_maze(maze), get_domain(domain)
    a = m.for_agent(d.agent)
    return {"env_name": a.env_id, "type": "gymnasium-robotics",
            "env_kwargs": {"continuing_task": False, "max_episode_steps": a.horizon,
                           # the ant's 29-D observation (see maze.envs)
                           **({"include_cfrc_ext_in_observation": False} if d.agent == "ant" else {})},
            "xrobot_maze": {"maze": m.name, "domain": d.to_dict(), "horizon": a.horizon, "cell_size": a.scale,
                            "velocity_scale": VELOCITY_SCALE if d.dynamics == "velocity" else None,
                            "cells": [list(c) for c in free_cells(m.name)],
                            "expert_action_noise": (default_action_noise(domain) if action_noise is None
                                                    else float(action_noise))}}


def file_action_noise(info: dict) -> float:
    """A file's expert action noise (files written before it was recorded had none)."""
    return float(info.get("expert_action_noise", 0.0))


def check_demo_file(path: Path, maze: str, domain: str, action_noise: float | None = None) -> None:
    """Raise if an existing file holds another maze's or domain's demos, or demos collected with
    another expert action noise (``None``: the domain's default), which must not be mixed."""
    if not Path(path).exists():
        return
    with DemoFile(path) as f:
        info = f.env_args.get("xrobot_maze", {})
        have = (info.get("maze"), f.robot)
    if have != (maze, domain):
        raise XRobotError(f"{str(path)!r} holds maze {have[0]!r} / domain {have[1]!r} demos, not "
                          f"{maze!r} / {domain!r}; choose another --out")
    want = default_action_noise(domain) if action_noise is None else float(action_noise)
    if not math.isclose(file_action_noise(info), want):
        raise XRobotError(f"{str(path)!r} holds demos collected with expert action noise "
                          f"{file_action_noise(info):g}, not {want:g}: pass --expert-noise "
                          f"{file_action_noise(info):g} to use them, or another --out / --data-dir "
                          f"(or delete the file) to collect new ones")


@dataclass
class MazeCollectConfig:
    """Options of ``xrobot maze collect`` for one domain."""

    maze: str = "umaze"
    """The maze (umaze or medium)."""
    domain: str = "point"
    """The domain to collect (``xrobot maze collect`` takes it or ``--setting``)."""
    goals: list[int] | str | None = option("all", parse="str")
    """Goal ids to collect (``all``, ``0-5``, ``0,4``)."""
    episodes: int | None = None
    """Kept demos per goal (default: from ``--scale``)."""
    scale: str = "small"
    """Demos per goal when --episodes is not given: ``paper`` (~10k trajectories), ``small`` (a
    tenth), ``tiny`` (5 per goal)."""
    seed: int = 0
    """Base seed of the demo episodes."""
    out: str | None = None
    """Output file (only with --domain; default: the domain's file under --data-dir)."""
    data_dir: str = "data/maze"
    """Directory of the demo files."""
    video: int = option(0, metavar="N")
    """Write videos of the first N kept demos (beside the file, ``<stem>_videos/``)."""
    video_size: int = option(192, cli=False)
    """Video frame size in pixels."""
    action_noise: float | None = option(None, flag="--expert-noise", metavar="STD")
    """DART noise std on the executed expert action, recorded clean (default: the agent's,
    ``DEFAULT_ACTION_NOISE``: ant 0.1, point 0)."""
    progress: bool = True
    """Show progress bars."""

    def validate(self) -> "MazeCollectConfig":
        get_maze(self.maze)
        get_domain(self.domain)
        self.goals = parse_goals(self.maze, self.goals)
        if self.episodes is None:
            self.episodes = demos_per_goal(self.maze, self.scale, get_domain(self.domain).agent)
        elif self.scale not in SCALES:
            raise bad_choice("scale", self.scale, SCALES)
        if not isinstance(self.episodes, int) or self.episodes < 0:
            raise XRobotError(f"--episodes must be a non-negative integer, got {self.episodes!r}")
        if self.video < 0:
            raise XRobotError(f"--video must be >= 0, got {self.video}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise XRobotError(f"--seed must be an integer >= 0, got {self.seed!r}")
        for flag, value, high in (("--episodes", self.episodes, MAX_COUNT), ("--seed", self.seed, MAX_SEED),
                                  ("--video", self.video, MAX_COUNT)):
            check_int(flag, value, 0, high)
        if self.action_noise is None:
            self.action_noise = default_action_noise(self.domain)
        if not (isinstance(self.action_noise, (int, float)) and 0 <= self.action_noise <= 1):
            raise XRobotError(f"--expert-noise must be a number in [0, 1], got {self.action_noise!r}")
        self.action_noise = float(self.action_noise)
        from xrobot.safeio import check_out_path

        if self.out is None:
            check_out_path("--data-dir", self.data_dir)
            self.out = str(default_demo_path(self.maze, self.domain, self.data_dir, self.action_noise))
        check_out_path("--out", self.out, directory=False)
        return self


@dataclass
class MazeCollectCommand(MazeCollectConfig):
    """Options of ``xrobot maze collect``: one domain (:class:`MazeCollectConfig`), or both of a
    setting (:func:`collect_setting`)."""

    setting: str | None = None
    """Collect both domains of this setting (every goal); give it or --domain."""
    domain: str | None = None  # the command names one of --setting or --domain

    def domain_config(self) -> MazeCollectConfig:
        """The one domain's :class:`MazeCollectConfig` (``--domain``)."""
        return MazeCollectConfig(**{f.name: getattr(self, f.name) for f in fields(MazeCollectConfig)})


@dataclass
class MazeCollectResult:
    path: Path
    maze: str
    domain: str
    kept: dict[int, int]
    stats: dict[int, TaskStats]
    steps: int = 0
    seconds: float = 0.0
    interrupted: bool = False
    videos: list[Path] = field(default_factory=list)

    def summary(self) -> str:
        from xrobot.report.console import collection_footer

        cells = free_cells(self.maze)
        lines = [f"{self.maze}/{self.domain}",
                 f"{'goal':>4} {'cell':>7} {'kept':>6} {'attempts':>8} {'expert success':>14}"]
        for k in sorted(self.kept):
            st = self.stats.get(k, TaskStats())
            rate = (st.attempts - st.failures) / st.attempts if st.attempts else float("nan")
            lines.append(f"{k:>4} {str(cells[k]):>7} {self.kept[k]:>6} {st.attempts:>8} {rate:>14.1%}")
        lines += collection_footer(self.path, sum(self.kept.values()), self.steps, self.seconds, self.interrupted,
                                   of=" of these goals")
        return "\n".join(lines)


def _header(cfg: MazeCollectConfig) -> dict:
    layout = domain_layout(cfg.domain).to_json()
    return {S.FILE_ROBOT: cfg.domain, S.FILE_CONTROLLER: get_domain(cfg.domain).controller,
            S.FILE_SEED: cfg.seed, S.ENV_ARGS: json.dumps(env_args(cfg.maze, cfg.domain, cfg.action_noise)),
            S.FILE_STATE_LAYOUT: layout, S.FILE_OBJECT_LAYOUT: layout, S.FILE_VERSION: __version__}


def collect(cfg: MazeCollectConfig) -> MazeCollectResult:
    """Collect until every goal of ``cfg.goals`` has ``cfg.episodes`` kept demos (resumes a file)."""
    from xrobot.report import progress_bar

    cfg.validate()
    out = Path(cfg.out)
    check_demo_file(out, cfg.maze, cfg.domain, cfg.action_noise)
    if out.exists():
        # a file that already holds enough demos is only read: opening it to append takes HDF5's
        # exclusive lock, so two transfers starting together on one maze's data would refuse each other
        with DemoFile(out) as f:
            counts, stats = f.count_by_task(), f.stats()
        if all(counts.get(k, 0) >= cfg.episodes for k in cfg.goals):
            return MazeCollectResult(out, cfg.maze, cfg.domain, {k: counts[k] for k in cfg.goals}, stats)
    env = MazeDomainEnv(cfg.maze, cfg.domain, render=cfg.video > 0, image_size=cfg.video_size)
    try:
        writer = DemoWriter(out, _header(cfg))
    except BaseException:
        env.close()
        raise
    counts = writer.count_by_task()
    kept = {k: counts.get(k, 0) for k in cfg.goals}
    need = {k: max(0, cfg.episodes - kept[k]) for k in cfg.goals}
    result = MazeCollectResult(out, cfg.maze, cfg.domain, kept, writer.stats)
    video_dir = out.with_name(out.stem + "_videos")
    videos_done = len(list(video_dir.glob("demo_*.mp4"))) if video_dir.exists() else 0
    bar = progress_bar(sum(need.values()), f"collect {cfg.maze}/{cfg.domain}", "demo", cfg.progress)
    t0 = time.time()
    try:
        for k in cfg.goals:
            attempt = writer.stats.get(k, TaskStats()).last_attempt + 1
            limit = attempt + 2 * need[k] + 20  # a goal whose expert keeps failing must not spin
            while need[k] > 0 and attempt < limit:
                render = videos_done < cfg.video
                ep = run_expert_episode(env, k, episode_seed(cfg.seed, cfg.domain, k, attempt),
                                        render=render, action_noise=cfg.action_noise)
                result.steps += ep.length
                rewards = np.zeros(ep.length, np.float32)
                rewards[-1] = float(ep.success)
                record = Episode(task_id=k, seed=cfg.seed, attempt=attempt, actions=ep.actions,
                                 states=ep.native, rewards=rewards, obs=env.obs_dict(ep.obs),
                                 success=ep.success, unstable=False,
                                 model_file=f"gymnasium-robotics:{env.agent.env_id}",
                                 block_xy=tuple(cell_center(cfg.maze, env.cells[k], env.scale)))
                writer.record_attempt(record)
                attempt += 1
                if not ep.success:
                    continue
                name = writer.add(record)
                need[k] -= 1
                kept[k] += 1
                bar.update(1)
                if render and ep.frames:
                    from xrobot.video import write_mp4

                    # the raw camera frames, no caption: they are exported as a data set's images
                    result.videos.append(write_mp4(video_dir / f"{name}.mp4", ep.frames[::2], fps=50))
                    videos_done += 1
    except KeyboardInterrupt:
        result.interrupted = True
    finally:
        bar.close()
        env.close()
        writer.close()
        result.seconds = time.time() - t0
    short = {k: n for k, n in need.items() if n > 0}
    if short and not result.interrupted:
        print(f"warning: goals {short} are missing demos: the expert failed too often", file=sys.stderr)
    return result


def collect_setting(setting: str, maze: str, episodes: int | None = None, scale: str = "small",
                    seed: int = 0, data_dir: str = "data/maze", target_goal: int | None = None,
                    domains: list[str] | None = None, progress: bool = True,
                    video: int = 0, action_noise: float | None = None) -> list[MazeCollectResult]:
    """Collect both domains of ``setting``: the source on every goal, the target on every goal
    but ``target_goal`` (all goals when None, so one file serves every choice of target)."""
    s = get_setting(setting)
    get_maze(maze)
    configs = []
    for role, d in (("source", s.source), ("target", s.target)):
        if domains is not None and d not in domains:
            continue
        goals = [k for k in range(num_tasks(maze)) if role == "source" or k != target_goal]
        cfg = MazeCollectConfig(maze=maze, domain=d, goals=goals, episodes=episodes, scale=scale, seed=seed,
                                data_dir=data_dir, progress=progress, video=video, action_noise=action_noise)
        configs.append(cfg.validate())  # both domains' options checked before either is collected
        check_demo_file(Path(cfg.out), maze, d, cfg.action_noise)
    results = []
    for cfg in configs:
        results.append(collect(cfg))
        if results[-1].interrupted:
            break
    return results
