"""``xrobot transfer``: the robosuite Block Lifting domain of the run pipeline (:mod:`xrobot.pipeline`).

A run directory holds everything about one run:

    config.json        the resolved TransferConfig and the method's training config
    status.json        "running" / "complete" / "interrupted" / "failed", with the phases done
    checkpoint.pt      self-contained: weights, configs, normalisation, env metadata
    aligned.pt         the model as alignment left it (before adaptation), for --align-from
    align_state.pt     while aligning: the training state after the last epoch (removed once
                       aligned.pt is written); rerunning an interrupted run continues from it, or
                       from aligned.pt, bit-identically
    metrics.json       success rate with its episodes, losses per epoch, discriminator accuracy,
                       wall time per phase, training throughput
    videos/            one mp4 per evaluated rollout
    report.html        summary table, loss curves, videos
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import xrobot.arm.retarget.method_retarget  # noqa: F401  (the robot domain's own method registers: retarget)
from xrobot.arm.envs.layout import CUBE_STATES
from xrobot.arm.envs.robots import MODEL_VERSION, NO_EXPERT_ROBOTS, SUPPORTED_ROBOTS, check_controller, check_robot
from xrobot.arm.envs.tasks import NUM_TASKS, check_task
from xrobot.errors import XRobotError, bad_choice
from xrobot.methods.latent.configuration_latent import METHODS, AnchorOptions, LatentOptions
from xrobot.options import option
from xrobot.pipeline import (Domain, DomainArrays, RunOptions, TrainingOptions, check_run_options, run_name,
                             run_pipeline)
from xrobot.pipeline.summary import method_label, recipe_rows, summary_text as _rows_text, training_rows
from xrobot.report import RunDir, outcome_text

__all__ = ["TransferConfig", "RobotDomain", "run_transfer", "target_robot_tasks", "evaluate_run", "RunDir", "summary_rows",
           "summary_text"]

SOURCE, TARGET = 0, 1  # domain ids


@dataclass
class TransferConfig(TrainingOptions, LatentOptions, AnchorOptions, RunOptions):
    """Options of ``xrobot transfer``: the robot domain's own, and those it inherits from where they
    are declared (every method's training options, the latent method's objective and anchors, the
    run's data, evaluation and output)."""

    src: str = "Sawyer"
    """Source robot: the one with demonstrations of the target task."""
    tgt: str = "UR5e"
    """Target robot: zero-shot, never sees the target task."""
    target_task: int = 4
    """Task id (0-8) to transfer; the other eight are the proxy tasks used for alignment."""
    controller: str = "osc"
    """Arm controller of both robots' demos: ``osc`` (a 4-D end-effector delta, the same command on
    both robots) or ``joint`` (joint-position deltas, one size per robot)."""
    proxy_tasks_used: list[int] | None = option(None, flag="--proxy-tasks", metavar="TASKS", parse="str")
    """Proxy tasks used for alignment, e.g. ``0,8`` (default: all eight other tasks; fewer: paper
    Fig. 9-11)."""
    motion_anchor_weight: float = option(0.0, metavar="W", methods=METHODS)
    """Weight of the grip-site motion anchor (not in the paper; 0 is the paper's objective), the
    latent-action anchor for any controller: in both phases the first four latent-action
    components are pulled to what every robot measures alike, the grip site's world-frame
    displacement over the step (standardised by one map pooled over both robots' proxy-task
    demos) and whether the gripper is closing (+1, else -1). Under joint control, where the
    robots share no command, each decoder learns on its proxy tasks to turn that motion into its
    own joints. Not with --action-anchor-weight (one anchor for the latent action)."""
    align_on_source_target: bool = option(False, methods=METHODS)
    """The source robot's target-task demos join the alignment's behavioural cloning beside both
    robots' proxy tasks (not in the paper, which aligns on proxy tasks only), so the source robot's
    encoder, the common policy and its decoder learn the target task together; the target robot
    still never sees it (zero-shot). Needs --lam 0: the alignment term compares the robots task
    by task, and the target robot has no demos of this one."""
    cube_state: str = option("none", metavar="|".join(CUBE_STATES))
    """What both robots' states add to their own joints, grip site and fingers (not in the paper,
    whose state is the robot's alone, App. C.1): ``none``; ``relative``, the cube's position
    relative to the grip site (3 numbers each robot measures alike, world frame); ``full``, the
    cube's position, orientation and that offset."""
    workers: int = 1
    """Collection worker processes when demos are missing."""

    def validate(self) -> "TransferConfig":
        check_robot(self.src)
        check_robot(self.tgt)
        if self.src == self.tgt:
            raise XRobotError(f"--src and --tgt are both {self.src!r}; transfer needs two different robots")
        for flag, robot in (("--src", self.src), ("--tgt", self.tgt)):
            if robot in NO_EXPERT_ROBOTS:  # its demos could never be collected: refused before the run is written
                able = [r for r in SUPPORTED_ROBOTS if r not in NO_EXPERT_ROBOTS]
                raise XRobotError(f"{flag} {robot}: the scripted expert cannot lift the cube with {robot}'s gripper, "
                                  f"so a transfer has no demos of it; robots with demos: {', '.join(able)}")
        check_task(self.target_task)
        check_controller(self.controller)
        if self.cube_state not in CUBE_STATES:
            raise bad_choice("cube-state", self.cube_state, tuple(CUBE_STATES))
        if self.recipe is not None:
            from xrobot.arm.recipes import RECIPES

            if self.recipe not in RECIPES:
                raise bad_choice("recipe", self.recipe, tuple(RECIPES))
        if self.action_anchor_weight > 0 and self.controller != "osc":
            # joint-position deltas differ in size and meaning per robot (7 Sawyer, 6 UR5e joints);
            # checked before the method's options: no method or recipe makes it apply
            raise XRobotError(f"--action-anchor-weight needs one command for both robots: --controller osc "
                              f"(its position delta and gripper command), got --controller {self.controller}")
        method = check_run_options(self, RobotDomain)
        if self.demos is None:
            raise XRobotError("--demos must be given (demos per task per robot)")
        if self.workers < 1:
            raise XRobotError(f"--workers must be >= 1, got {self.workers}")
        if self.proxy_tasks_used is not None:
            from xrobot.arm.envs.tasks import parse_tasks

            self.proxy_tasks_used = parse_tasks(self.proxy_tasks_used)
            if self.target_task in self.proxy_tasks_used or not self.proxy_tasks_used:
                raise XRobotError(f"--proxy-tasks {self.proxy_tasks_used} must be a non-empty subset of "
                                  f"the tasks other than the target task {self.target_task}")
        if not self.motion_anchor_weight >= 0:  # the other weights: the method's config checks them
            raise XRobotError(f"--motion-anchor-weight must be >= 0, got {self.motion_anchor_weight}")
        if self.action_anchor_weight > 0 and self.motion_anchor_weight > 0:
            raise XRobotError(f"--action-anchor-weight {self.action_anchor_weight} and --motion-anchor-weight "
                              f"{self.motion_anchor_weight}: both anchor the latent action; give one of them")
        if self.align_on_source_target and self.lam != 0:
            raise XRobotError(f"--align-on-source-target needs --lam 0, got --lam {self.lam:g}: the alignment term "
                              f"compares the robots task by task and the target robot has no demos of target task "
                              f"{self.target_task}")
        method.training_config(self, RobotDomain(self))  # its own checks (learning rate, epochs, ...)
        if self.align_from is not None:
            self._adopt_alignment_tasks()
        if self.out is None:
            self.out = str(Path("runs") / self._run_name())
        return self

    def _run_name(self) -> str:
        """``<src>-<tgt>_<recipe>_task<k>_seed<s>`` (or ``_<method>_lam<lam>`` for a run of no
        recipe) and a hash of the options that differ from the recipe's (or the defaults)."""
        from xrobot.arm.recipes import RECIPES

        where = f"{self.src}-{self.tgt}"
        if self.recipe is not None:
            return run_name(self, f"{where}_{self.recipe}_task{self.target_task}_seed{self.seed}",
                            ("src", "tgt", "target_task", "seed"), RECIPES[self.recipe].values(self))
        return run_name(self, f"{where}_{self.method}_lam{self.lam:g}_task{self.target_task}_seed{self.seed}",
                        ("src", "tgt", "method", "lam", "target_task", "seed"))

    @classmethod
    def from_recipe(cls, name: str = "default", **options) -> "TransferConfig":
        """The config of recipe ``name`` (:mod:`xrobot.arm.recipes`) with ``options`` overriding its values."""
        from xrobot.pipeline.recipes import apply_recipe
        from xrobot.arm.recipes import RECIPES

        return apply_recipe(cls, RECIPES, name, options)

    def _adopt_alignment_tasks(self) -> None:
        """With ``align_from``: its proxy tasks are this run's; refuse a target task among them."""
        from xrobot.methods.latent import check_alignment

        path, meta = check_alignment(self.align_from, {k: getattr(self, k) for k in ("src", "tgt", "controller",
                                                                                     "method")})
        tasks = meta["proxy_tasks"]
        source_tasks = meta.get("source_tasks", tasks)
        if source_tasks != tasks:  # aligned on its source's target task: reusable for that target only
            aligned_target = next(k for k in source_tasks if k not in tasks)
            if (self.target_task, self.align_on_source_target) != (aligned_target, True):
                raise XRobotError(f"--align-from {str(path)!r} aligned on the source robot's demos of target task "
                                  f"{aligned_target} (--align-on-source-target): reuse it with --target-task "
                                  f"{aligned_target} --align-on-source-target")
        elif self.align_on_source_target:
            raise XRobotError(f"--align-on-source-target: the alignment of {str(path)!r} did not align on the "
                              f"target task; omit --align-from to align anew")
        if self.proxy_tasks_used is not None and list(self.proxy_tasks_used) != tasks:
            raise XRobotError(f"--proxy-tasks {self.proxy_tasks_used}: the alignment of {str(path)!r} used "
                              f"{tasks} (omit --proxy-tasks with --align-from)")
        if self.target_task in tasks:
            raise XRobotError(f"--align-from {str(path)!r} aligned on tasks {tasks}, target task "
                              f"{self.target_task} among them: the target robot has shown it, not zero-shot; "
                              f"valid target tasks: {[k for k in range(NUM_TASKS) if k not in tasks]}")
        self.proxy_tasks_used = list(tasks)

    @property
    def proxy_tasks(self) -> list[int]:
        if self.proxy_tasks_used is not None:
            return list(self.proxy_tasks_used)
        return [k for k in range(NUM_TASKS) if k != self.target_task]

    @property
    def source_alignment_tasks(self) -> list[int]:
        """The source robot's tasks in the alignment: the proxy tasks, and with
        ``align_on_source_target`` the target task."""
        return sorted(self.proxy_tasks + ([self.target_task] if self.align_on_source_target else []))

    def align_config(self):
        """The method's training config of the run (``AlignConfig``, or ``GamaConfig`` for ``gama``)."""
        from xrobot.methods import get_method

        return get_method(self.method).training_config(self, RobotDomain(self))


class RobotDomain(Domain):
    """Two robosuite robots lifting a block at one of nine positions (:mod:`xrobot.arm.envs`)."""

    config_key = "transfer"
    offers_target_demos = True

    @property
    def num_tasks(self) -> int:
        return NUM_TASKS

    def method_settings(self) -> dict:
        """The grip-site motion anchor is the latent method's latent-action anchor (its targets, the
        motion, are the data's ``action_anchors``)."""
        weight = self.cfg.motion_anchor_weight
        return {"action_anchor_weight": weight} if weight > 0 else {}

    def alignment_key(self) -> dict:
        c = self.cfg
        key = {"src": c.src, "tgt": c.tgt, "controller": c.controller, "method": c.method,
               "proxy_tasks": c.proxy_tasks, "demos": c.demos, "seed": c.seed}
        if c.align_on_source_target:  # absent otherwise: earlier alignments' keys stay as they were
            key["source_tasks"] = c.source_alignment_tasks
        if c.cube_state != "none":  # likewise
            key["cube_state"] = c.cube_state
        return key

    def alignment_meta(self, layouts: dict) -> dict:
        return {**self.alignment_key(), "state_layouts": self._layouts_json(layouts)}

    def _layouts_json(self, layouts: dict) -> dict:
        return {self.cfg.src: layouts["src"].to_json(), self.cfg.tgt: layouts["tgt"].to_json()}

    def check_alignment(self, path: Path, alignment: dict, layouts: dict) -> None:
        if alignment.get("state_layouts") != self._layouts_json(layouts):
            raise XRobotError(f"{str(path)!r}: its robots' state layouts differ from this run's demo files "
                              f"(collected by another xrobot version?)")

    def check_data(self) -> None:
        from xrobot.arm.collect import default_demo_path

        for robot in (self.cfg.src, self.cfg.tgt):
            path = default_demo_path(robot, self.cfg.controller, self.cfg.data_dir)
            if path.exists():
                _check_demo_file(path, robot, self.cfg.controller)

    def ensure_data(self) -> dict[str, Path]:
        return _ensure_demos(self.cfg)

    def load_data(self, paths: dict[str, Path]) -> DomainArrays:
        return DomainArrays(*_load_domains(self.cfg, paths))

    def checkpoint_meta(self, layouts: dict) -> dict:
        from dataclasses import asdict

        from xrobot import __version__
        from xrobot.arm.envs.spec import EnvSpec, env_args

        c = self.cfg
        spec = {r: EnvSpec(robot=r, controller=c.controller, task_id=c.target_task).validate() for r in (c.src, c.tgt)}
        return {"xrobot_version": __version__, "src": c.src, "tgt": c.tgt, "domains": {c.src: SOURCE, c.tgt: TARGET},
                "target_task": c.target_task, "proxy_tasks": c.proxy_tasks, "controller": c.controller,
                "state_layouts": self._layouts_json(layouts), "env_args": {r: env_args(spec[r]) for r in spec},
                "transfer_config": asdict(c)}

    def evaluate(self, training, policy) -> None:
        # from the checkpoint just written, on CPU: the run evaluates what `xrobot evaluate` loads
        c, m = self.cfg, training.metrics
        result = evaluate_run(training.run.path, robot=c.tgt, task=c.target_task, episodes=c.episodes,
                              video=c.video, seed=c.seed, progress=c.progress, write=False)
        m["evaluation"] = result.to_dict()
        m["success_rate"] = result.success_rate
        if c.source_episodes:
            src = evaluate_run(training.run.path, robot=c.src, task=c.target_task, episodes=c.source_episodes,
                               video=0, seed=c.seed, progress=c.progress, write=False)
            m["source_evaluation"] = {k: v for k, v in src.to_dict().items() if k != "episodes"}
            m["source_success_rate"] = src.success_rate

    def summary_rows(self, metrics: dict) -> list[tuple[str, object]]:
        return summary_rows(metrics)


def run_transfer(cfg: TransferConfig) -> dict:
    """Run one transfer end to end; returns the metrics written to ``metrics.json``."""
    cfg.validate()
    return run_pipeline(cfg, RobotDomain(cfg))


def _ensure_demos(cfg: TransferConfig) -> dict[str, Path]:
    """Each robot's demo file, collecting whatever of ``cfg.demos`` per task is missing."""
    from xrobot.data.hdf5 import DemoFile
    from xrobot.arm.collect import CollectConfig, collect, default_demo_path

    paths = {}
    for robot in (cfg.src, cfg.tgt):
        path = default_demo_path(robot, cfg.controller, cfg.data_dir)
        have = {}
        if path.exists():
            _check_demo_file(path, robot, cfg.controller)
            with DemoFile(path) as f:
                have = f.count_by_task()
        # the target robot never needs (and never gets) demos of the target task, but for the oracle
        tasks = range(NUM_TASKS) if robot == cfg.src else target_robot_tasks(cfg)
        missing = [k for k in tasks if have.get(k, 0) < cfg.demos]
        if missing:
            print(f"collecting {robot} demos for tasks {missing} into {path}", file=sys.stderr)
            res = collect(CollectConfig(robot=robot, tasks=missing, episodes=cfg.demos,
                                        controller=cfg.controller, workers=cfg.workers,
                                        seed=cfg.seed, out=str(path), progress=cfg.progress))
            if res.interrupted:
                raise KeyboardInterrupt
        paths[robot] = path
    return paths


def _check_demo_file(path: Path, robot: str, controller: str) -> None:
    """Refuse a demo file this run cannot add to or train on: not an xrobot demo file, or another
    robot's, controller's or simulation model version's."""
    from xrobot.data.hdf5 import DemoFile

    with DemoFile(path) as f:
        if f.robot != robot:
            raise XRobotError(f"{str(path)!r} holds {f.robot!r} demos, not {robot!r}")
        if f.controller != controller:
            raise XRobotError(f"{str(path)!r} holds {f.controller!r} demos, not {controller!r}")
        if f.model_version != MODEL_VERSION:
            raise XRobotError(
                f"{str(path)!r} was collected on simulation model version {f.model_version}, "
                f"this xrobot simulates version {MODEL_VERSION}; move it aside or use another "
                f"--data-dir to collect anew")


def _load_domains(cfg: TransferConfig, paths: dict[str, Path]):
    from xrobot.core.data import DomainData
    from xrobot.data.dataset import load_demo_arrays

    extra = CUBE_STATES[cfg.cube_state]
    src = load_demo_arrays(paths[cfg.src], tasks=list(range(NUM_TASKS)), max_demos_per_task=cfg.demos, extra_keys=extra)
    tgt = load_demo_arrays(paths[cfg.tgt], tasks=target_robot_tasks(cfg), max_demos_per_task=cfg.demos,
                           extra_keys=extra)
    for arr, robot in ((src, cfg.src), (tgt, cfg.tgt)):
        if arr.robot != robot or arr.controller != cfg.controller:
            raise XRobotError(f"demo file for {robot} holds {arr.robot}/{arr.controller} demos")
    if cfg.target_task not in set(src.tasks.tolist()):
        raise XRobotError(f"{paths[cfg.src]} has no demos of target task {cfg.target_task}")
    src_proxy, src_target = src.select_tasks(cfg.source_alignment_tasks), src.select_tasks([cfg.target_task])
    anchor = _shared_anchor(src_proxy, tgt) if cfg.anchor_weight > 0 else (lambda a: None)
    motion = _shared_motion(src_proxy, tgt) if cfg.motion_anchor_weight > 0 else (lambda a: None)
    tgt_target = None
    if _reads_target_demos(cfg):  # the target oracle: the target robot's own target-task demos
        if cfg.target_task not in set(tgt.tasks.tolist()):
            raise XRobotError(f"{paths[cfg.tgt]} has no demos of target task {cfg.target_task}")
        tgt, tgt_target = tgt.select_tasks(cfg.proxy_tasks), tgt.select_tasks([cfg.target_task])
    as_domain = lambda a, d: DomainData(a.states, a.actions, a.tasks, d, a.episode_starts, anchor(a), motion(a))
    return (as_domain(src_proxy, SOURCE), as_domain(tgt, TARGET), as_domain(src_target, SOURCE),
            {"src": src.layout, "tgt": tgt.layout}, None if tgt_target is None else as_domain(tgt_target, TARGET))


def _reads_target_demos(cfg: TransferConfig) -> bool:
    from xrobot.methods import get_method

    return get_method(cfg.method).reads_target_demos


def target_robot_tasks(cfg: TransferConfig) -> list[int]:
    """The target robot's demos a run reads: the proxy tasks, and for the target oracle the target task."""
    return sorted(cfg.proxy_tasks + ([cfg.target_task] if _reads_target_demos(cfg) else []))


def _shared_anchor(*alignment_arrays):
    """``anchor(arrays)``: a demo array's gripper positions, standardised by one map for every
    robot, fitted on the alignment's data (both robots' proxy-task demos)."""
    from xrobot.arm.envs.layout import ANCHOR_KEY

    position = lambda a: a.states[:, a.layout.slices()[ANCHOR_KEY]].astype(np.float64)
    pooled = np.concatenate([position(a) for a in alignment_arrays])
    mean, std = pooled.mean(0), pooled.std(0)
    return lambda a: ((position(a) - mean) / std).astype(np.float32)


def _grip_motion(a) -> np.ndarray:
    """The grip site's world-frame displacement over each step of a demo array, ``[N, 3]``."""
    from xrobot.arm.envs.layout import ANCHOR_KEY

    where = a.layout.slices()[ANCHOR_KEY]
    return (a.next_states[:, where] - a.states[:, where]).astype(np.float64)


def _shared_motion(*alignment_arrays):
    """``motion(arrays)``: the targets of ``--motion-anchor-weight`` for a demo array, ``[N, 4]``:
    its grip-site displacements, standardised by one map for every robot fitted on the
    alignment's data (both robots' proxy-task demos), and +1 where the gripper command closes,
    else -1 (robosuite's gripper actions close above 0 on every robot; an action of 0, which
    holds the gripper where it is, counts as not closing)."""
    pooled = np.concatenate([_grip_motion(a) for a in alignment_arrays])
    mean, std = pooled.mean(0), pooled.std(0)

    def motion(a) -> np.ndarray:
        closing = np.where(a.actions[:, -1:] > 0, 1.0, -1.0)
        return np.concatenate([(_grip_motion(a) - mean) / std, closing], axis=1).astype(np.float32)
    return motion


def summary_rows(metrics: dict) -> list[tuple[str, object]]:
    cfg = metrics.get("config", {})
    ev = metrics.get("evaluation") or {}
    rows = [("transfer", f"{cfg.get('src')} -> {cfg.get('tgt')}"), *recipe_rows(cfg), ("method", method_label(cfg)),
            ("lambda", cfg.get("lam")), ("target task", cfg.get("target_task")),
            ("seed", cfg.get("seed")), ("demos per task", cfg.get("demos"))]
    if ev:
        rows.append(("zero-shot success rate", f"{ev['success_rate']:.3f} "
                     f"({sum(e['success'] for e in ev['episodes'])}/{ev['num_episodes'] - ev['num_unstable']} stable episodes)"))
        rows.append(("unstable episodes", ev["num_unstable"]))
        if "outcomes" in ev:  # runs evaluated before the outcome measures existed lack them
            rows.append(("zero-shot outcomes", outcome_text(ev["outcomes"])))
    if "source_success_rate" in metrics:
        se = metrics["source_evaluation"]
        rows.append((f"success on the source robot ({cfg.get('src')})",
                     f"{se['success_rate']:.3f} ({se['num_episodes']} episodes, {se['num_unstable']} unstable)"))
        if "outcomes" in se:
            rows.append(("source outcomes", outcome_text(se["outcomes"])))
    return rows + training_rows(metrics)


def summary_text(metrics: dict) -> str:
    return _rows_text(summary_rows(metrics))


def evaluate_run(run_dir: str | os.PathLike, robot: str | None = None, task: int | None = None,
                 episodes: int = 50, video: int | None = None, seed: int = 0,
                 progress: bool = True, write: bool = True, device: str = "cpu"):
    """Evaluate a run's checkpoint on ``robot`` (default: the target robot) and ``task``
    (default: the target task), from the run directory alone."""
    from xrobot.core.runtime import torch_threads
    from xrobot.arm.envs.layout import StateLayout
    from xrobot.arm.envs.spec import EnvSpec
    from xrobot.arm.evaluate import EvalConfig, evaluate_policy

    from xrobot.methods import policy_from_run
    from xrobot.pipeline import check_evaluation_options

    check_evaluation_options(episodes, video, seed)
    run = RunDir(run_dir)
    run.check_kind("robot", "xrobot evaluate")
    policy = policy_from_run(run.path, device)
    meta = policy.meta
    robot = robot or meta["tgt"]
    if robot not in meta["domains"]:
        raise bad_choice("robot for this run", robot, list(meta["domains"]))
    task = meta["target_task"] if task is None else check_task(task)
    domain = meta["domains"][robot]
    layout = StateLayout.from_json(meta["state_layouts"][robot])
    spec = EnvSpec(**{**meta["env_args"][robot]["xrobot"], "task_id": task}).validate()
    trained_on = meta["env_args"][robot].get("model_version", 1)
    if trained_on != MODEL_VERSION:
        print(f"warning: {run.path} was trained on simulation model version {trained_on}; "
              f"evaluating on version {MODEL_VERSION}", file=sys.stderr)
    act = lambda state: policy.act(state, domain=domain, task=task)
    label = "zero-shot " if robot == meta["tgt"] else ""
    vdir = run.videos if write is False else run.path / "evaluations" / f"{robot}_task{task}_seed{seed}"
    with torch_threads(1):  # one state per simulator step
        result = evaluate_policy(act, spec, layout, EvalConfig(episodes=episodes, seed=seed, video=video,
                                                               progress=progress), vdir, label=label)
    if write:
        run.write_evaluation(f"{robot}_task{task}_seed{seed}", result.to_dict())
    return result
