"""``xrobot collect``: parallel, resumable collection of scripted expert demonstrations.

Workers each keep one environment and run whole episodes; the main process is the only writer of
the HDF5 file, so a demonstration lands complete or not at all (see :class:`DemoWriter`).
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
import signal
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from xrobot import __version__
from xrobot.data import schema as S
from xrobot.data.hdf5 import DemoWriter, Episode, TaskStats, check_demo_file_for_writing
from xrobot.arm.envs.layout import StateLayout
from xrobot.arm.envs.spec import EnvSpec, env_args
from xrobot.arm.envs.robots import MODEL_VERSION, NO_EXPERT_ROBOTS, SUPPORTED_ROBOTS, check_controller, check_robot
from xrobot.arm.envs.tasks import NUM_TASKS, block_xy, parse_tasks
from xrobot.options import option
from xrobot.errors import MAX_COUNT, MAX_SEED, MAX_THREADS, XRobotError, check_int

__all__ = ["CollectConfig", "CollectResult", "collect", "run_episode", "episode_seed",
           "default_demo_path"]


@dataclass
class CollectConfig:
    """Options of ``xrobot collect``."""

    robot: str = option("Sawyer", required=True)
    """robosuite robot to collect on, e.g. Sawyer, UR5e, Panda."""
    tasks: list[int] = option(default_factory=lambda: list(range(NUM_TASKS)), metavar="TASKS", parse="str")
    """Task ids (block positions) to collect: ``0-8``, ``0,4,8``."""
    episodes: int = 600
    """Successful demonstrations wanted per task (the paper's scale); failures are dropped."""
    controller: str = "osc"
    """``osc`` or ``joint`` (see ``xrobot.arm.envs.robots.CONTROLLERS``)."""
    workers: int = 1
    """Parallel worker processes."""
    seed: int = 0
    """Base seed; episode seeds derive from (seed, task, attempt) and are robot-independent."""
    out: str | None = None
    """Output HDF5 file; default ``data/<robot>_<controller>.hdf5``."""
    video: int = option(0, metavar="N")
    """Write off-screen videos of the first N kept demonstrations."""
    video_size: int = 256
    """Video frame size in pixels."""
    horizon: int | None = None
    """Episode step limit; None: the controller's default (``xrobot.arm.envs.spec.HORIZONS``)."""
    progress: bool | str = True
    """Show progress: a bar on a terminal, a line every few demos otherwise (``"bar"`` or
    ``"lines"`` forces one; ``XROBOT_PROGRESS`` too, see :mod:`xrobot.arm.progress`)."""

    def validate(self) -> "CollectConfig":
        check_robot(self.robot)
        if self.robot in NO_EXPERT_ROBOTS:
            able = [r for r in SUPPORTED_ROBOTS if r not in NO_EXPERT_ROBOTS]
            raise XRobotError(f"the scripted expert cannot lift the cube with {self.robot}'s gripper; "
                              f"robots it collects on: {', '.join(able)}")
        check_controller(self.controller)
        self.tasks = parse_tasks(self.tasks)
        if self.episodes < 0:
            raise XRobotError(f"--episodes must be >= 0, got {self.episodes}")
        if not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise XRobotError(f"--seed must be an integer >= 0, got {self.seed!r}")
        if self.workers < 1:
            raise XRobotError(f"--workers must be >= 1, got {self.workers}")
        if self.video < 0:
            raise XRobotError(f"--video must be >= 0, got {self.video}")
        for flag, value, high in (("--episodes", self.episodes, MAX_COUNT), ("--seed", self.seed, MAX_SEED),
                                  ("--workers", self.workers, MAX_THREADS), ("--video", self.video, MAX_COUNT)):
            check_int(flag, value, 0, high)
        if self.out is None:
            self.out = str(default_demo_path(self.robot, self.controller))
        return self


def default_demo_path(robot: str, controller: str = "osc", root: str | os.PathLike = "data") -> Path:
    return Path(root) / f"{robot}_{controller}.hdf5"


def episode_seed(seed: int, task_id: int, attempt: int) -> int:
    """The initial-pose seed of one attempt: the same on every robot, so demos stay comparable."""
    return int(np.random.SeedSequence([seed, task_id, attempt]).generate_state(1)[0])


# ---- the worker side ------------------------------------------------------------------------
_ENV = None


def _worker_env(spec: EnvSpec):
    global _ENV
    if _ENV is None or _ENV._xrobot_spec != spec:
        from xrobot.arm.envs.lift import make_env  # robosuite loads only where it simulates
        _ENV = make_env(spec)
    return _ENV


#: Observations stored under robomimic's names, from the env observable each copies: robomimic's
#: ``EnvRobosuite`` calls robosuite's ``object-state`` ``object`` (for Lift, cube_pos, cube_quat and
#: gripper_to_cube_pos concatenated), the key its default low-dim configs ask for.
ROBOMIMIC_OBS = {"object": "object-state"}

#: Keyword arguments that robosuite's ``playback_demonstrations_from_hdf5.py`` passes to
#: ``robosuite.make`` itself, so a file's ``env_info`` must not repeat them.
PLAYBACK_SCRIPT_KWARGS = ("has_renderer", "has_offscreen_renderer", "ignore_done", "use_camera_obs",
                          "reward_shaping", "control_freq")


def file_env_attrs(spec: EnvSpec, task_ids: list[int]) -> dict[str, str]:
    """The ``data/`` attributes that describe a demo file's env, for the tasks it holds: robomimic's
    ``env_args`` (:func:`xrobot.arm.envs.lift.env_args`) and robosuite's ``env`` / ``env_info``, as
    robosuite's ``collect_human_demonstrations.py`` writes them (``env_info``: ``env_name`` and
    the other ``robosuite.make`` arguments)."""
    import json

    args = env_args(spec, task_ids)
    # (the script steps at its own control_freq=20, xrobot's default: files collected at another
    # frequency replay there only from their states, without --use-actions)
    kwargs = {k: v for k, v in args["env_kwargs"].items() if k not in PLAYBACK_SCRIPT_KWARGS}
    return {S.ENV_ARGS: json.dumps(args), S.ROBOSUITE_ENV: args["env_name"],
            S.ROBOSUITE_ENV_INFO: json.dumps({"env_name": args["env_name"], **kwargs})}


def run_episode(spec: EnvSpec, task_id: int, attempt: int, seed: int, render: bool = False,
                env=None) -> Episode:
    """Run the scripted expert once; the episode is a success only if the cube was lifted and held
    without any physics instability."""
    from xrobot.arm.experts import LiftExpert

    env = env or _worker_env(spec)
    env.set_task(task_id)
    obs = env.reset(seed=episode_seed(seed, task_id, attempt))
    expert = LiftExpert(env)
    expert.reset()
    keys = [k for k, v in obs.items() if np.ndim(v) == 1 and not k.endswith("-state")]
    obs_log = {k: [] for k in keys + list(ROBOMIMIC_OBS)}  # before each action, and the last one after

    def observe(obs: dict) -> None:
        for k in keys:
            obs_log[k].append(np.array(obs[k]))
        for k, source in ROBOMIMIC_OBS.items():
            obs_log[k].append(np.array(obs[source]))

    observe(obs)
    actions, states, rewards, frames = [], [], [], []
    for _ in range(env.horizon):
        states.append(env.get_state())
        if render:
            frames.append(env.render_frame())
        action = expert.act()
        obs, reward, done, info = env.step(action)
        observe(obs)
        actions.append(action)
        rewards.append(reward)
        if expert.done or done or env.unstable:
            break
    if render:
        frames.append(env.render_frame())
    observed = {k: np.array(v) for k, v in obs_log.items()}
    return Episode(
        task_id=task_id, seed=seed, attempt=attempt,
        # float64: the actions exactly as applied, so that the stored states replay from them
        actions=np.array(actions, dtype=np.float64), states=np.array(states),
        rewards=np.array(rewards, dtype=np.float32),
        obs={k: v[:-1] for k, v in observed.items()}, next_obs={k: v[1:] for k, v in observed.items()},
        success=bool(expert.done and not env.unstable), unstable=bool(env.unstable),
        model_file=env.model_xml, block_xy=tuple(block_xy(task_id)),
        frames=frames if render else None,
    )


def _worker_init(log_dir: str) -> None:
    # MuJoCo writes MUJOCO_LOG.TXT into the working directory on instability warnings: keep it
    # beside the data file instead of wherever the user happened to start the command.
    os.chdir(log_dir)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the main process handles Ctrl-C


# ---- the main side --------------------------------------------------------------------------
@dataclass
class CollectResult:
    path: Path
    kept: dict[int, int]
    stats: dict[int, TaskStats]
    steps: int
    seconds: float
    interrupted: bool = False
    videos: list[Path] = field(default_factory=list)

    def summary(self) -> str:
        from xrobot.report.console import collection_footer

        lines = [f"{'task':>4} {'block (x, y)':>14} {'kept':>6} {'attempts':>8} {'expert success':>14} {'unstable':>8}"]
        for k in sorted(self.kept):
            st = self.stats.get(k, TaskStats())
            rate = f"{(st.attempts - st.failures - st.unstable) / st.attempts:.1%}" if st.attempts else "-"
            x, y = block_xy(k)
            lines.append(f"{k:>4} {f'({x:+.2f}, {y:+.2f})':>14} {self.kept[k]:>6} {st.attempts:>8} "
                         f"{rate:>14} {st.unstable:>8}")
        lines += collection_footer(self.path, sum(self.kept.values()), self.steps, self.seconds, self.interrupted)
        return "\n".join(lines)


def _header(spec: EnvSpec, cfg: CollectConfig) -> dict:
    from xrobot.arm.envs.lift import make_env  # robosuite loads only where it simulates
    env = make_env(spec)
    obs = env.reset(seed=0)
    header = {
        S.FILE_ROBOT: cfg.robot,
        S.FILE_CONTROLLER: cfg.controller,
        S.FILE_SEED: cfg.seed,
        **file_env_attrs(spec, sorted(cfg.tasks)),
        S.FILE_STATE_LAYOUT: StateLayout.from_obs(obs).to_json(),
        S.FILE_OBJECT_LAYOUT: StateLayout.from_obs(obs, object_state=True).to_json(),
        S.FILE_VERSION: __version__,
        S.FILE_MODEL_VERSION: MODEL_VERSION,
    }
    env.close()
    return header


def collect(cfg: CollectConfig) -> CollectResult:
    """Collect until every task in ``cfg.tasks`` has ``cfg.episodes`` kept demonstrations.

    Every refusal (bad options, an ``--out`` that is not a new, empty or matching xrobot demo
    file, an unwritable place) comes before a simulator is built or anything is written; a
    refused file is left byte for byte as it was."""
    cfg.validate()
    out = Path(cfg.out).resolve()
    spec = EnvSpec(robot=cfg.robot, controller=cfg.controller, horizon=cfg.horizon,
                   render=cfg.video > 0, image_size=cfg.video_size).validate()
    file_spec = EnvSpec(**{**asdict(spec), "render": False})
    check_demo_file_for_writing(out, cfg.robot, cfg.controller, MODEL_VERSION)
    held = _nothing_to_collect(cfg, out)
    if all(n >= cfg.episodes for n in held.kept.values()):
        # nothing to add: the file is only read, so runs reading it meanwhile (a table's cells) do
        # not stop the collection that asks for what it already holds
        return held
    _check_writable(out)

    writer = DemoWriter(out, _header(file_spec, cfg))
    try:
        return _collect_into(writer, cfg, spec, out)
    finally:
        writer.close()


def _check_writable(out: Path) -> None:
    from xrobot.safeio import check_out_path

    check_out_path("--out", out, directory=False)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise XRobotError(f"cannot create directory for --out {str(out)!r}: {e.strerror}") from None
    if not os.access(out.parent, os.W_OK) or (out.exists() and not os.access(out, os.W_OK)):
        raise XRobotError(f"--out {str(out)!r} is not writable")


def _nothing_to_collect(cfg: CollectConfig, out: Path) -> CollectResult:
    """What the file holds of ``cfg.tasks``, read only: nothing built, nothing written."""
    kept, stats = {k: 0 for k in cfg.tasks}, {}
    if out.exists() and out.stat().st_size > 0:
        from xrobot.data.hdf5 import DemoFile

        try:
            with DemoFile(out) as f:
                have, stats = f.count_by_task(), f.stats()
        except XRobotError:  # an empty HDF5 file
            have = {}
        kept = {k: have.get(k, 0) for k in cfg.tasks}
    return CollectResult(out, kept, stats, 0, 0.0)


def _collect_into(writer: DemoWriter, cfg: CollectConfig, spec: EnvSpec, out: Path) -> CollectResult:
    from xrobot.arm.progress import Progress

    held_tasks = set(writer.count_by_task())
    file_spec = EnvSpec(**{**asdict(spec), "render": False})
    if held_tasks:  # the env metadata names the tasks the file holds (a killed run may not have said so)
        writer.describe_env(file_env_attrs(file_spec, sorted(held_tasks)))
    kept = {k: writer.count_by_task().get(k, 0) for k in cfg.tasks}
    need = {k: max(0, cfg.episodes - kept[k]) for k in cfg.tasks}
    next_attempt = {k: writer.stats.get(k, TaskStats()).last_attempt + 1 for k in cfg.tasks}
    # a task whose expert keeps failing must not spin forever
    max_attempts = {k: next_attempt[k] + 3 * need[k] + 20 for k in cfg.tasks}
    video_dir = out.with_name(out.stem + "_videos")
    videos_done = len(list(video_dir.glob("demo_*.mp4"))) if video_dir.exists() else 0
    result = CollectResult(out, kept, writer.stats, 0, 0.0)

    bar = Progress(sum(need.values()), f"collect {cfg.robot}/{cfg.controller}", "demos", cfg.progress)
    ctx = mp.get_context("spawn")
    pool = cf.ProcessPoolExecutor(cfg.workers, mp_context=ctx, initializer=_worker_init,
                                  initargs=(str(out.parent),))
    in_flight: dict[cf.Future, tuple[int, bool]] = {}
    videos_in_flight = 0
    t0 = time.time()

    def submit_more() -> None:
        nonlocal videos_in_flight
        while len(in_flight) < 2 * cfg.workers:
            pending = {k: sum(1 for t, _ in in_flight.values() if t == k) for k in cfg.tasks}
            open_tasks = [k for k in cfg.tasks
                          if need[k] - pending[k] > 0 and next_attempt[k] < max_attempts[k]]
            if not open_tasks:
                return
            # fill tasks evenly, so an interrupted collection has some of every task
            k = min(open_tasks, key=lambda t: (result.kept[t] + pending[t], t))
            render = spec.render and videos_done + videos_in_flight < cfg.video
            videos_in_flight += render
            fut = pool.submit(run_episode, spec, k, next_attempt[k], cfg.seed, render)
            in_flight[fut] = (k, render)
            next_attempt[k] += 1

    try:
        submit_more()
        while in_flight:
            done, _ = cf.wait(in_flight, return_when=cf.FIRST_COMPLETED)
            for fut in done:
                k, rendered = in_flight.pop(fut)
                videos_in_flight -= rendered
                ep = fut.result()
                result.steps += ep.length
                writer.record_attempt(ep)
                attempts = sum(writer.stats[t].attempts for t in cfg.tasks if t in writer.stats)
                failed = sum(writer.stats[t].failures + writer.stats[t].unstable for t in cfg.tasks
                             if t in writer.stats)
                bar.note(f"expert success {1 - failed / max(1, attempts):.0%}")
                if ep.success and need[k] > 0:
                    name = writer.add(ep)
                    if k not in held_tasks:
                        held_tasks.add(k)
                        writer.describe_env(file_env_attrs(file_spec, sorted(held_tasks)))
                    need[k] -= 1
                    result.kept[k] += 1
                    bar.update(1)
                    if ep.frames and videos_done < cfg.video:
                        from xrobot.video import write_mp4

                        # the raw camera frames, no caption: the LeRobot export ships them as
                        # observation.images.*, and text in them would tell a policy the task
                        result.videos.append(write_mp4(video_dir / f"{name}.mp4", ep.frames, fps=20))
                        videos_done += 1
            submit_more()
    except KeyboardInterrupt:
        result.interrupted = True
        for fut in in_flight:
            fut.cancel()
    finally:
        bar.close()
        pool.shutdown(wait=not result.interrupted, cancel_futures=True)
        result.seconds = time.time() - t0
    short = {k: need[k] for k in cfg.tasks if need[k] > 0}
    if short and not result.interrupted:
        print(f"warning: gave up on tasks {short} (missing demos) after {max_attempts} attempts; "
              f"the expert fails there too often", file=sys.stderr)
    return result
