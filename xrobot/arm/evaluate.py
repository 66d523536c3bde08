"""Zero-shot evaluation: roll a policy out on a robot's Lift task, with off-screen video.

Success is robosuite's own ``Lift._check_success`` (cube centre 4 cm above the table top); an
episode ends at the first success or at the horizon (``xrobot.arm.envs.spec.HORIZONS``: 150 control
steps at 20 Hz for OSC, about twice the expert's episode length). Episodes in which MuJoCo reset
the state for instability are reported as ``unstable`` and left out of the success rate (they are
counted, and ``success_rate_all`` counts them as failures).

Every episode also records how far it got, so a failed transfer says *where* it fails:
``closest_approach`` (m, grip site to cube centre) with the offset there (``closest_offset``:
above or beside the cube), ``touched`` (the gripper touched the cube),
``grasped`` (robosuite's own grasp test, both finger pads on the cube) at any step, and
``max_cube_height`` (m, the cube centre's highest point above the table top over the steps; it
rests at ~0.02, success is robosuite's 0.04), and the ``outcome`` they imply (:data:`OUTCOMES`):
``success``; ``missed`` (the gripper never touched the cube nor brought its grip site within
:data:`REACH_RADIUS` of the cube centre); ``no_grasp`` (it reached the cube, the fingers never held
it); ``not_lifted`` (held, never lifted to the success height: dropped or too slow); ``unstable``.
Both reach tests count because the grip site sits differently on each hand: a UR5e policy can
hold the cube by its top with the grip site 3-5 cm from the centre, and open fingers can straddle
the cube without touching it.

Video: software EGL rendering costs far more per frame than simulating a control step, so by
default frames are 192x192 and every second control step is drawn (10 fps of a 20 Hz episode);
rendering is then most of a recorded episode's time.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from xrobot.arm.envs.layout import StateLayout
from xrobot.arm.envs.spec import EnvSpec
from xrobot.errors import XRobotError
from xrobot.options import option
from xrobot.pipeline.options import EvaluationOptions
from xrobot.report.rundir import RunDirArgument

__all__ = ["EvalConfig", "EvaluateRunConfig", "EpisodeResult", "EvalResult", "evaluate_policy", "eval_seed", "OUTCOMES",
           "REACH_RADIUS"]

#: Grip site to cube centre (m) within which the gripper has reached the cube: the cube's half
#: width (robosuite's Lift samples 2.0-2.2 cm). The scripted experts grasp at 1-6 mm.
REACH_RADIUS = 0.02

#: How an episode ended, in the order it is decided (see the module docstring).
OUTCOMES = ("success", "missed", "no_grasp", "not_lifted", "unstable")

PolicyFn = Callable[[np.ndarray], np.ndarray]  # flat state [S] -> action [A]


@dataclass
class EvalConfig(EvaluationOptions):
    """How to evaluate: :class:`~xrobot.pipeline.options.EvaluationOptions` (the initial arm poses
    are the episodes' seeded states) and how the videos are drawn."""

    video_size: int = option(192, cli=False)
    """Video frame width and height (pixels)."""
    frame_skip: int = option(2, cli=False)
    """Draw every k-th control step."""
    horizon: int | None = option(None, cli=False)
    """Step limit; None: the controller's default."""

    def validate(self) -> "EvalConfig":
        if self.episodes < 1:
            raise XRobotError(f"--episodes must be >= 1, got {self.episodes}")
        if self.frame_skip < 1:
            raise XRobotError(f"frame_skip must be >= 1, got {self.frame_skip}")
        if self.video is not None and self.video < 0:
            raise XRobotError(f"--video must be >= 0, got {self.video}")
        return self


@dataclass(kw_only=True)
class EvaluateRunConfig(RunDirArgument, EvalConfig):
    """Options of ``xrobot evaluate``: a run directory, where to evaluate it, and how
    (:class:`EvalConfig`)."""

    robot: str | None = None
    """Robot to run on (default: the run's target robot)."""
    task: int | None = None
    """Task id (default: the run's target task)."""


@dataclass
class EpisodeResult:
    index: int
    seed: int
    success: bool
    unstable: bool
    length: int
    video: str | None = None
    closest_approach: float = float("nan")
    """Smallest grip-site to cube-centre distance (m) over the episode."""
    closest_offset: list[float] | None = None
    """Grip site minus cube centre (m, world x, y, z; z up) at that closest approach: a near miss
    above the cube has a large z, one beside it a large x or y."""
    touched: bool = False
    """The gripper touched the cube at some step."""
    grasped: bool = False
    """robosuite's grasp test held at some step."""
    max_cube_height: float = float("nan")
    """Highest cube centre above the table top over the steps (m): ~0.02 at rest (the cube is
    dropped from 0.03 at reset, so the reset pose is not counted), 0.04 is robosuite's success."""

    @property
    def outcome(self) -> str:
        """One of :data:`OUTCOMES`."""
        if self.unstable:
            return "unstable"
        if self.success:
            return "success"
        if not (self.touched or self.closest_approach <= REACH_RADIUS):  # nan: not measured
            return "missed"
        return "not_lifted" if self.grasped else "no_grasp"

    def to_dict(self) -> dict:
        return {**asdict(self), "outcome": self.outcome}


@dataclass
class EvalResult:
    robot: str
    task_id: int
    episodes: list[EpisodeResult] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def stable(self) -> list[EpisodeResult]:
        return [e for e in self.episodes if not e.unstable]

    @property
    def success_rate(self) -> float:
        """Successes over the episodes that stayed physically stable."""
        stable = self.stable
        return float(np.mean([e.success for e in stable])) if stable else float("nan")

    @property
    def success_rate_all(self) -> float:
        return float(np.mean([e.success and not e.unstable for e in self.episodes]))

    @property
    def num_unstable(self) -> int:
        return sum(e.unstable for e in self.episodes)

    @property
    def outcomes(self) -> dict[str, int]:
        """Episodes per :data:`OUTCOMES` entry."""
        return {o: sum(e.outcome == o for e in self.episodes) for o in OUTCOMES}

    def to_dict(self) -> dict:
        return {"robot": self.robot, "task_id": self.task_id, "success_rate": self.success_rate,
                "success_rate_all": self.success_rate_all, "num_episodes": len(self.episodes),
                "num_unstable": self.num_unstable, "outcomes": self.outcomes, "seconds": self.seconds,
                "episodes": [e.to_dict() for e in self.episodes]}


def eval_seed(seed: int, task_id: int, index: int) -> int:
    """Initial-pose seed of evaluation episode ``index``; spawn key 1 keeps it apart from the
    demonstration seeds of ``xrobot.arm.collect.episode_seed``."""
    return int(np.random.SeedSequence([seed, task_id, index], spawn_key=(1,)).generate_state(1)[0])


def evaluate_policy(policy: PolicyFn, spec: EnvSpec, layout: StateLayout, cfg: EvalConfig,
                    video_dir: str | Path | None = None, label: str = "") -> EvalResult:
    """Roll ``policy`` out ``cfg.episodes`` times on ``spec``'s robot and task."""
    from xrobot.arm.progress import Progress

    cfg.validate()
    n_video = cfg.episodes if cfg.video is None else min(cfg.video, cfg.episodes)
    render = n_video > 0 and video_dir is not None
    spec = EnvSpec(**{**asdict(spec), "render": render, "image_size": cfg.video_size,
                      "horizon": cfg.horizon or spec.horizon}).validate()
    from xrobot.arm.envs.lift import make_env  # robosuite loads only where it simulates
    env = make_env(spec)
    result = EvalResult(spec.robot, spec.task_id)
    t0 = time.time()
    bar = Progress(cfg.episodes, f"evaluate {spec.robot} task {spec.task_id}", "episodes", cfg.progress)
    for i in range(cfg.episodes):
        seed = eval_seed(cfg.seed, spec.task_id, i)
        obs = env.reset(seed=seed)
        got = StateLayout.of_keys(obs, layout.keys) if all(k in obs for k in layout.keys) else None
        if got != layout:
            mine = got.sizes if got is not None else sorted(set(layout.keys) - set(obs))
            raise XRobotError(f"{spec.robot}'s state layout {mine} does not match the policy's "
                              f"{layout.sizes}; was the policy trained for another robot?")
        record = render and i < n_video
        frames, success, steps = [], False, 0
        offset = env.eef_pos() - env.cube_pos()
        closest, closest_offset, touched, grasped = float(np.linalg.norm(offset)), offset, False, False
        height = -np.inf
        diverged = False  # a non-finite action: never fed to MuJoCo, the episode is unstable
        for t in range(spec.horizon):
            if record and t % cfg.frame_skip == 0:
                frames.append(env.render_frame())
            action = np.asarray(policy(layout.flatten(obs)), dtype=np.float64)
            if not np.isfinite(action).all():
                diverged = True
                break
            obs, _, _, info = env.step(np.clip(action, -1.0, 1.0))
            steps = t + 1
            offset = env.eef_pos() - env.cube_pos()
            distance = float(np.linalg.norm(offset))
            if distance < closest:
                closest, closest_offset = distance, offset
            touched = touched or env.touching()
            grasped = grasped or env.grasping()
            height = max(height, float(env.cube_pos()[2] - env.table_offset[2]))
            if info["unstable"]:
                break
            if info["success"]:
                success = True
                break
        unstable = env.unstable or diverged
        ep = EpisodeResult(i, seed, success and not unstable, unstable, steps,
                           closest_approach=closest, closest_offset=[float(v) for v in closest_offset],
                           touched=touched, grasped=grasped,
                           max_cube_height=height)
        if record:
            from xrobot.video import caption, write_mp4

            frames.append(env.render_frame())
            verdict = "UNSTABLE" if ep.unstable else ("SUCCESS" if ep.success else "fail")
            color = (255, 200, 0) if ep.unstable else ((80, 255, 80) if ep.success else (255, 90, 90))
            head = f"{label}{spec.robot} task {spec.task_id} ep {i}"
            # the verdict shows on the last 15 frames (1.5 s at the default 10 fps)
            marked = [caption(f, f"{head} {verdict}", color) if j >= len(frames) - 15 else caption(f, head)
                      for j, f in enumerate(frames)]
            path = write_mp4(Path(video_dir) / f"{spec.robot}_task{spec.task_id}_ep{i:03d}.mp4", marked,
                             fps=spec.control_freq / cfg.frame_skip)
            ep.video = str(path)
        result.episodes.append(ep)
        bar.note(f"success {result.success_rate:.2f}")
        bar.update(1)
    bar.close()
    env.close()
    result.seconds = time.time() - t0
    return result
