"""``xrobot transfer``: collect what is missing, align, adapt, evaluate zero-shot, report.

A run directory holds everything about one run:

    config.json        the resolved TransferConfig and AlignConfig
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

import json
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from xrobot import __version__
from xrobot.align.config import ALIGN_LOSSES
from xrobot.envs.robots import MODEL_VERSION, check_controller, check_robot
from xrobot.envs.tasks import NUM_TASKS, check_task
from xrobot.errors import XRobotError, bad_choice
from xrobot.report import RunDir, epoch_progress, format_rows, outcome_text

__all__ = ["METHODS", "TransferConfig", "run_transfer", "evaluate_run", "RunDir", "summary_text"]

METHODS = ("ours", "ours-s", "gama")
SOURCE, TARGET = 0, 1  # domain ids


@dataclass
class TransferConfig:
    """Options of ``xrobot transfer``."""

    src: str = "Sawyer"
    """Source robot: the one with demonstrations of the target task."""
    tgt: str = "UR5e"
    """Target robot: zero-shot, never sees the target task."""
    target_task: int = 4
    """Task id (0-8) to transfer; the other eight are the proxy tasks used for alignment."""
    method: str = "ours-s"
    """``ours`` (decoder sees the latent action), ``ours-s`` (decoder also sees the state) or
    ``gama`` (the GAMA baseline: direct state/action maps between the robots)."""
    lam: float = 0.5
    """Weight of the adversarial alignment term (paper: 0.5)."""
    demos: int = 600
    """Demonstrations per task per robot used for training (collected if the files have fewer)."""
    controller: str = "osc"
    """Arm controller of both robots' demos."""
    seed: int = 0
    """Seed of training and of the evaluation's initial poses."""
    episodes: int = 50
    """Zero-shot evaluation episodes on the target robot."""
    video: int | None = None
    """Record the first N evaluation episodes; None records all."""
    source_episodes: int = 0
    """Also evaluate the adapted policy on the *source* robot's target task for this many
    episodes (no video): a reference that tells behavioural-cloning quality apart from transfer
    quality (a policy that fails on the source cannot succeed zero-shot). 0 skips it."""
    out: str | None = None
    """Run directory; default ``runs/<src>-<tgt>_<method>_lam<lam>_task<k>_seed<s>``."""
    device: str = "auto"
    """Training device: ``auto`` (CUDA when present), ``cpu`` or ``cuda``."""
    data_dir: str = "data"
    """Where the demo files ``<robot>_<controller>.hdf5`` live (and are collected into)."""
    workers: int = 1
    """Collection worker processes when demos are missing."""
    preset: str = "paper"
    """Model/optimiser preset of ``xrobot.align.AlignConfig.preset``."""
    align_epochs: int | None = None
    """Override the preset's alignment epochs."""
    adapt_epochs: int | None = None
    """Override the preset's adaptation epochs."""
    max_steps_per_epoch: int | None = None
    """Cap on gradient steps per epoch (quick runs)."""
    min_steps_per_epoch: int | None = None
    """Floor on gradient steps per epoch (``xrobot.align.AlignConfig``): small data, several passes."""
    lr: float | None = None
    """Override the preset's learning rate (every optimiser; GAMA's too)."""
    task_conditioned_disc: bool = True
    """Condition the discriminator (or the MMD) on the task id (paper B.3)."""
    align_loss: str = "adversarial"
    """``adversarial`` (the paper's discriminator) or ``mmd`` (multi-scale Gaussian MMD between
    the robots' latent states, no discriminator gradient)."""
    adv_form: str = "confusion"
    """Encoder's adversarial term: ``confusion`` (KL(uniform || q), default) or ``minimax``
    (eq. (2) verbatim); see :mod:`xrobot.align.losses`."""
    disc_grad_penalty: float = 0.0
    """R1 gradient penalty weight on the discriminator (``xrobot.align.AlignConfig``); 0: the paper."""
    anchor_weight: float = 0.0
    """Weight of the shared-coordinates anchor (``xrobot.align.AlignConfig.anchor_weight``; 0: the
    paper): the first three latent components are pulled to the gripper's world position
    (``robot0_eef_pos``) in both robots, standardised by statistics pooled over both robots'
    proxy-task demos (one map for both, so equal positions get equal anchors)."""
    action_anchor_weight: float = 0.0
    """Weight of the shared-action anchor (``xrobot.align.AlignConfig.action_anchor_weight``; 0:
    the paper): in both phases the first latent-action components are pulled to the robot's own
    action. Both robots take the same command (the OSC controller's position delta, in the world
    frame, and the gripper command: their demo actions correlate 0.93-0.98 with the gripper's
    displacement per axis), so equal commands get equal latent actions."""
    use_bc: bool = True
    """BC during alignment; False is the adversarial-only ablation (paper Table 4)."""
    proxy_tasks_used: list[int] | None = None
    """Proxy tasks used for alignment (default: all eight other tasks; fewer: paper Fig. 9-11)."""
    align_from: str | None = None
    """Reuse the alignment of this run directory (its ``aligned.pt``: encoder, decoder and common
    policy as alignment left them, and its normalisers) instead of aligning: the run then adapts,
    evaluates and reports, in seconds instead of minutes. Robots, controller, method and model
    must be the alignment's, and the target task one it did not align on."""
    threads: int = 1
    """torch CPU threads. 1 by default: with 2 cores shared with the simulator, more threads
    measured slower here (549 vs ~5000 samples/s with 2 threads under load)."""
    progress: bool = True
    """Show progress bars."""

    def validate(self) -> "TransferConfig":
        check_robot(self.src)
        check_robot(self.tgt)
        if self.src == self.tgt:
            raise XRobotError(f"--src and --tgt are both {self.src!r}; transfer needs two different robots")
        if self.method not in METHODS:
            raise bad_choice("method", self.method, METHODS)
        check_task(self.target_task)
        check_controller(self.controller)
        for name in ("demos", "episodes", "workers", "threads"):
            if getattr(self, name) < 1:
                raise XRobotError(f"--{name} must be >= 1, got {getattr(self, name)}")
        if self.source_episodes < 0:
            raise XRobotError(f"--source-episodes must be >= 0, got {self.source_episodes}")
        if self.align_loss not in ALIGN_LOSSES:
            raise bad_choice("align loss", self.align_loss, ALIGN_LOSSES)
        if self.proxy_tasks_used is not None:
            from xrobot.envs.tasks import parse_tasks

            self.proxy_tasks_used = parse_tasks(self.proxy_tasks_used)
            if self.target_task in self.proxy_tasks_used or not self.proxy_tasks_used:
                raise XRobotError(f"--proxy-tasks {self.proxy_tasks_used} must be a non-empty subset of "
                                  f"the tasks other than the target task {self.target_task}")
        if self.lam < 0:
            raise XRobotError(f"--lam must be >= 0, got {self.lam}")
        for flag, weight in (("--anchor-weight", self.anchor_weight),
                             ("--action-anchor-weight", self.action_anchor_weight)):
            if weight < 0:
                raise XRobotError(f"{flag} must be >= 0, got {weight}")
            if weight > 0 and self.method == "gama":
                raise XRobotError(f"{flag} shapes the shared latent space of ours / ours-s; GAMA has none "
                                  "(valid methods with an anchor: ours, ours-s)")
        if self.action_anchor_weight > 0 and self.controller != "osc":
            # joint-position deltas differ in size and meaning per robot (7 Sawyer, 6 UR5e joints)
            raise XRobotError(f"--action-anchor-weight needs one command for both robots: --controller osc "
                              f"(its position delta and gripper command), got --controller {self.controller}")
        if self.align_from is not None:
            self._adopt_alignment_tasks()
        if self.out is None:
            self.out = str(Path("runs") / f"{self.src}-{self.tgt}_{self.method}_lam{self.lam:g}"
                                          f"_task{self.target_task}_seed{self.seed}")
        return self

    def _adopt_alignment_tasks(self) -> None:
        """With ``align_from``: its proxy tasks are this run's; refuse a target task among them."""
        from xrobot.align import check_alignment

        path, meta = check_alignment(self.align_from, self.method,
                                     {k: getattr(self, k) for k in ("src", "tgt", "controller", "method")})
        tasks = meta["proxy_tasks"]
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

    def _epoch_overrides(self) -> dict:
        out = {"seed": self.seed, "device": self.device, "lam": self.lam,
               "max_steps_per_epoch": self.max_steps_per_epoch,
               "min_steps_per_epoch": self.min_steps_per_epoch,
               "task_conditioned_disc": self.task_conditioned_disc}
        if self.align_epochs is not None:
            out["align_epochs"] = self.align_epochs
        if self.adapt_epochs is not None:
            out["adapt_epochs"] = self.adapt_epochs
        if self.lr is not None:
            out["lr"] = self.lr
        return out

    def align_config(self):
        """The model/training config of the run: xrobot.align's, or GAMA's for ``gama``."""
        if self.method == "gama":
            from xrobot.baselines import GamaConfig

            over = self._epoch_overrides()
            # GAMA's phases: dynamics and source-policy pretraining use the alignment epochs
            if "align_epochs" in over:
                over["dynamics_epochs"] = over["policy_epochs"] = over["align_epochs"]
            return GamaConfig(**over).validate()
        from xrobot.align import AlignConfig

        return AlignConfig.preset(self.preset, method=self.method, align_loss=self.align_loss,
                                  adv_form=self.adv_form, disc_grad_penalty=self.disc_grad_penalty,
                                  anchor_weight=self.anchor_weight,
                                  action_anchor_weight=self.action_anchor_weight,
                                  use_bc=self.use_bc, **self._epoch_overrides()).validate()


def _ensure_demos(cfg: TransferConfig) -> dict[str, Path]:
    """Each robot's demo file, collecting whatever of ``cfg.demos`` per task is missing."""
    from xrobot.data.hdf5 import DemoFile
    from xrobot.demos.collect import CollectConfig, collect, default_demo_path

    paths = {}
    for robot in (cfg.src, cfg.tgt):
        path = default_demo_path(robot, cfg.controller, cfg.data_dir)
        have = {}
        if path.exists():
            with DemoFile(path) as f:
                if f.controller != cfg.controller:
                    raise XRobotError(f"{str(path)!r} holds {f.controller!r} demos, not {cfg.controller!r}")
                if f.model_version != MODEL_VERSION:
                    raise XRobotError(
                        f"{str(path)!r} was collected on simulation model version {f.model_version}, "
                        f"this xrobot simulates version {MODEL_VERSION}; move it aside or use another "
                        f"--data-dir to collect anew")
                have = f.count_by_task()
        # the target robot never needs (and never gets) demos of the target task
        tasks = range(NUM_TASKS) if robot == cfg.src else cfg.proxy_tasks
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


def _load_domains(cfg: TransferConfig, paths: dict[str, Path]):
    from xrobot.align import DomainData
    from xrobot.data.dataset import load_demo_arrays

    src = load_demo_arrays(paths[cfg.src], tasks=list(range(NUM_TASKS)), max_demos_per_task=cfg.demos)
    tgt = load_demo_arrays(paths[cfg.tgt], tasks=cfg.proxy_tasks, max_demos_per_task=cfg.demos)
    for arr, robot in ((src, cfg.src), (tgt, cfg.tgt)):
        if arr.robot != robot or arr.controller != cfg.controller:
            raise XRobotError(f"demo file for {robot} holds {arr.robot}/{arr.controller} demos")
    if cfg.target_task not in set(src.tasks.tolist()):
        raise XRobotError(f"{paths[cfg.src]} has no demos of target task {cfg.target_task}")
    src_proxy, src_target = src.select_tasks(cfg.proxy_tasks), src.select_tasks([cfg.target_task])
    anchor = _shared_anchor(src_proxy, tgt) if cfg.anchor_weight > 0 else (lambda a: None)
    as_domain = lambda a, d: DomainData(a.states, a.actions, a.tasks, d, a.episode_starts, anchor(a))
    return (as_domain(src_proxy, SOURCE), as_domain(tgt, TARGET), as_domain(src_target, SOURCE),
            {"src": src.layout, "tgt": tgt.layout})


def _shared_anchor(*alignment_arrays):
    """``anchor(arrays)``: a demo array's gripper positions, standardised by one map for every
    robot, fitted on the alignment's data (both robots' proxy-task demos)."""
    from xrobot.envs.layout import ANCHOR_KEY

    position = lambda a: a.states[:, a.layout.slices()[ANCHOR_KEY]].astype(np.float64)
    pooled = np.concatenate([position(a) for a in alignment_arrays])
    mean, std = pooled.mean(0), pooled.std(0)
    return lambda a: ((position(a) - mean) / std).astype(np.float32)


def run_transfer(cfg: TransferConfig) -> dict:
    """Run one transfer end to end; returns the metrics written to ``metrics.json``."""
    import torch

    from xrobot.align import fit_normalizers
    from xrobot.align.runtime import resolve_device, seed_everything
    from xrobot.envs.lift import EnvSpec, env_args

    cfg.validate()
    acfg = cfg.align_config()
    torch.set_num_threads(cfg.threads)
    run = RunDir(cfg.out).create()
    # an unfinished run here continues (checked before anything in the directory is overwritten)
    resumed = (None if cfg.method == "gama" or cfg.align_from else
               run.unfinished_alignment(acfg, _alignment_key(cfg), announce=cfg.progress))
    run.config.write_text(json.dumps({"transfer": asdict(cfg), "align": acfg.to_dict(),
                                      "xrobot_version": __version__}, indent=2))
    run.set_status("running", phases=[])
    metrics: dict = {"config": asdict(cfg), "phases": {}, "xrobot_version": __version__}
    phases: list[str] = []
    try:
        t = time.time()
        paths = _ensure_demos(cfg)
        src_proxy, tgt_proxy, src_target, layouts = _load_domains(cfg, paths)
        metrics["phases"]["data"] = {"seconds": time.time() - t, "samples": {
            "src_proxy": len(src_proxy), "tgt_proxy": len(tgt_proxy), "src_target": len(src_target)}}
        phases.append("data")
        run.set_status("running", phases=phases)

        seed_everything(acfg.seed)
        device = resolve_device(acfg.device)
        if cfg.progress:
            print(f"training on {device}", file=sys.stderr)
        aligned = _load_alignment(cfg, acfg, layouts) if cfg.align_from else resumed
        if resumed is not None:
            _check_layouts(run.aligned, resumed.meta["alignment"], cfg, layouts)
        normalizers = aligned.normalizers if aligned else fit_normalizers([src_proxy, tgt_proxy])
        data = [normalizers[0].apply(src_proxy), normalizers[1].apply(tgt_proxy),
                normalizers[0].apply(src_target)]
        if cfg.method == "gama":
            model, save = _train_gama(cfg, acfg, data, metrics, run, phases)
        else:
            model, save = _train_method(cfg, acfg, data, metrics, run, phases, device,
                                        normalizers, _alignment_meta(cfg, layouts), aligned)

        spec = {role: EnvSpec(robot=robot, controller=cfg.controller, task_id=cfg.target_task).validate()
                for role, robot in (("src", cfg.src), ("tgt", cfg.tgt))}
        meta = {"xrobot_version": __version__, "src": cfg.src, "tgt": cfg.tgt,
                "domains": {cfg.src: SOURCE, cfg.tgt: TARGET}, "target_task": cfg.target_task,
                "proxy_tasks": cfg.proxy_tasks, "controller": cfg.controller,
                "state_layouts": {cfg.src: layouts["src"].to_json(), cfg.tgt: layouts["tgt"].to_json()},
                "env_args": {r: env_args(spec[role]) for role, r in (("src", cfg.src), ("tgt", cfg.tgt))},
                "transfer_config": asdict(cfg)}
        save(run.checkpoint, model, acfg, normalizers, meta)
        run.set_status("running", phases=phases + ["checkpoint"])

        t = time.time()
        result = evaluate_run(run.path, robot=cfg.tgt, task=cfg.target_task, episodes=cfg.episodes,
                              video=cfg.video, seed=cfg.seed, progress=cfg.progress, write=False)
        metrics["phases"]["evaluate"] = {"seconds": time.time() - t}
        metrics["evaluation"] = result.to_dict()
        metrics["success_rate"] = result.success_rate
        if cfg.source_episodes:
            src_res = evaluate_run(run.path, robot=cfg.src, task=cfg.target_task,
                                   episodes=cfg.source_episodes, video=0, seed=cfg.seed,
                                   progress=cfg.progress, write=False)
            metrics["source_evaluation"] = {k: v for k, v in src_res.to_dict().items() if k != "episodes"}
            metrics["source_success_rate"] = src_res.success_rate
        metrics["phases"]["evaluate"] = {"seconds": time.time() - t}
        phases.append("evaluate")
        _write_metrics_and_report(run, metrics, cfg, acfg)
        run.set_status("complete", phases=phases)
        return metrics
    except KeyboardInterrupt:
        run.set_status("interrupted", phases=phases)
        _write_metrics_and_report(run, metrics, cfg, acfg, incomplete=True)
        raise
    except Exception as e:
        run.set_status("failed", phases=phases, error=f"{type(e).__name__}: {e}")
        raise


def _alignment_key(cfg: TransferConfig) -> dict:
    """What an alignment depends on beside its training options and the state layouts."""
    return {"src": cfg.src, "tgt": cfg.tgt, "controller": cfg.controller, "method": cfg.method,
            "proxy_tasks": cfg.proxy_tasks, "demos": cfg.demos, "seed": cfg.seed}


def _alignment_meta(cfg: TransferConfig, layouts) -> dict:
    """What an alignment depends on, stored in ``aligned.pt`` and checked by ``--align-from``."""
    return {**_alignment_key(cfg),
            "state_layouts": {cfg.src: layouts["src"].to_json(), cfg.tgt: layouts["tgt"].to_json()}}


def _check_layouts(path: Path, have: dict, cfg: TransferConfig, layouts) -> None:
    if have.get("state_layouts") != _alignment_meta(cfg, layouts)["state_layouts"]:
        raise XRobotError(f"{str(path)!r}: its robots' state layouts differ from this run's demo files "
                          f"(collected by another xrobot version?)")


def _load_alignment(cfg: TransferConfig, acfg, layouts):
    """The ``aligned.pt`` of ``cfg.align_from``, refused unless this run can use it."""
    from xrobot.align import load_checkpoint, read_alignment_meta

    path, have = read_alignment_meta(cfg.align_from)  # robots, method, tasks: checked by validate()
    _check_layouts(path, have, cfg, layouts)
    aligned = load_checkpoint(path)
    acfg.check_architecture(aligned.config)
    return aligned


def _train_method(cfg: TransferConfig, acfg, data, metrics: dict, run: RunDir, phases: list, device,
                  normalizers, alignment_meta: dict, aligned=None):
    """The paper's method: alignment on both robots' proxy tasks (or ``aligned``'s, reused), then
    adaptation. The model as alignment left it is saved to ``aligned.pt`` for ``--align-from``."""
    from xrobot.align import (ALIGN_STATE_FILE, LatentPolicyModel, adapt, align, alignment_phase,
                              resumed_alignment_record, reused_alignment_record, save_alignment,
                              save_checkpoint, saved_align_epochs)

    src_proxy, tgt_proxy, src_target = data
    if aligned is None:
        model = LatentPolicyModel([src_proxy.state_dim, tgt_proxy.state_dim],
                                  [src_proxy.action_dim, tgt_proxy.action_dim], NUM_TASKS, acfg)
        state = run.path / ALIGN_STATE_FILE  # per-epoch state: an interrupted run resumes from it
        resumed_epochs = saved_align_epochs(state)
        t = time.time()
        hist = align(model, [src_proxy, tgt_proxy], acfg, progress=epoch_progress("align", cfg.progress),
                     state_file=state)
        metrics["phases"]["align"] = alignment_phase(hist, time.time() - t, resumed_epochs)
        metrics["throughput"] = _throughput(model, hist, device)
        save_alignment(run.aligned, model, acfg, normalizers, alignment_meta, metrics["phases"]["align"],
                       throughput=metrics["throughput"], xrobot_version=__version__)
        state.unlink(missing_ok=True)  # aligned.pt holds everything the rest of the run needs
    else:
        model = aligned.model.to(device)
        metrics["phases"]["align"] = (reused_alignment_record(aligned, cfg.align_from) if cfg.align_from
                                      else resumed_alignment_record(aligned))
        if "throughput" in aligned.meta:
            metrics["throughput"] = aligned.meta["throughput"]
    phases.append("align")
    run.set_status("running", phases=phases)
    t = time.time()
    hist = adapt(model, src_target, acfg, progress=epoch_progress("adapt", cfg.progress))
    metrics["phases"]["adapt"] = {"seconds": time.time() - t, "history": hist}
    phases.append("adapt")
    return model, save_checkpoint


def _train_gama(cfg: TransferConfig, acfg, data, metrics: dict, run: RunDir, phases: list):
    """The GAMA baseline: target dynamics, source policy, adversarial maps, adaptation."""
    from xrobot.baselines import per_phase_progress, phase_records, save_gama, train_gama

    t = time.time()
    model, hist = train_gama(*data, num_tasks=NUM_TASKS, cfg=acfg,
                             progress=per_phase_progress(lambda p: epoch_progress(f"gama {p}", cfg.progress)))
    metrics["phases"].update(phase_records(hist, time.time() - t))
    sps = hist["align"].get("samples_per_s", [])
    metrics["throughput"] = {"align_samples_per_s": float(np.mean(sps)) if sps else 0.0}
    phases += ["align", "adapt"]
    run.set_status("running", phases=phases)
    return model, save_gama


def _throughput(model, align_hist: dict, device) -> dict:
    """Alignment samples/s beside the machine's float32 matmul rate, measured in the same run."""
    from xrobot.align import matmul_gflops, training_flops_per_sample

    sps = float(np.mean(align_hist["samples_per_s"])) if align_hist.get("samples_per_s") else 0.0
    flops = training_flops_per_sample(model)
    gflops = matmul_gflops(device)
    return {"device": str(device), "align_samples_per_s": sps, "matmul_gflops": gflops,
            "training_gflops": sps * flops / 1e9, "flops_per_sample": flops}


def _write_metrics_and_report(run: RunDir, metrics: dict, cfg: TransferConfig, acfg,
                              incomplete: bool = False) -> None:
    from xrobot.report import write_report

    metrics["incomplete"] = incomplete
    run.write_metrics(metrics)
    write_report(run.path, metrics, {"transfer": asdict(cfg), "align": acfg.to_dict()},
                 summary_rows(metrics), _charts(metrics))


def _charts(metrics: dict) -> list[tuple[str, dict]]:
    out = []
    align_h = metrics.get("phases", {}).get("align", {}).get("history", {})
    adapt_h = metrics.get("phases", {}).get("adapt", {}).get("history", {})
    # one chart per curve: the losses live on very different scales
    for key, title in (("bc_loss", "alignment: BC loss"), ("adv_loss", "alignment: adversarial loss"),
                       ("disc_loss", "alignment: discriminator loss"),
                       ("disc_accuracy", "alignment: discriminator accuracy"),
                       ("anchor_loss", "alignment: gripper-position anchor loss"),
                       ("action_anchor_loss", "alignment: action anchor loss")):
        if key in align_h:
            # the BC chart also shows each domain's share (bc_loss_domain0 = source robot)
            out.append((title, {k: v for k, v in align_h.items() if k == key or
                                (key == "bc_loss" and k.startswith("bc_loss_domain"))}))
    if "bc_loss" in adapt_h:
        out.append(("adaptation: BC loss", {"bc_loss": adapt_h["bc_loss"]}))
    if "action_anchor_loss" in adapt_h:
        out.append(("adaptation: action anchor loss", {"action_anchor_loss": adapt_h["action_anchor_loss"]}))
    return out


def summary_rows(metrics: dict) -> list[tuple[str, object]]:
    cfg = metrics.get("config", {})
    ev = metrics.get("evaluation") or {}
    ph = metrics.get("phases", {})
    method = cfg.get("method")
    if cfg.get("align_loss", "adversarial") != "adversarial" and method != "gama":
        method = f"{method} ({cfg['align_loss']})"
    if not cfg.get("use_bc", True):
        method = f"{method} (no BC)"
    rows = [("transfer", f"{cfg.get('src')} -> {cfg.get('tgt')}"), ("method", method),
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
    al = ph.get("align", {}).get("history", {})
    if "reused_from" in ph.get("align", {}):
        a = ph["align"]
        rows.append(("alignment", f"reused from {a['reused_from']} (lam {a['config']['lam']:g}, "
                                  f"{a['config']['align_loss']}; aligned in {a.get('reused_seconds') or 0:.0f} s)"))
    if al.get("disc_accuracy"):
        rows.append(("final discriminator accuracy", f"{al['disc_accuracy'][-1]:.3f}"))
    tp = metrics.get("throughput")
    if tp and "matmul_gflops" in tp:
        rows.append(("alignment throughput", f"{tp['align_samples_per_s']:.0f} samples/s on {tp['device']} "
                     f"({tp['training_gflops']:.1f} GFLOP/s of {tp['matmul_gflops']:.1f} GFLOP/s float32 matmul)"))
    for name in ("data", "align", "adapt", "evaluate"):
        if name in ph:
            rows.append((f"{name} time", f"{ph[name]['seconds']:.1f} s"))
    if metrics.get("incomplete"):
        rows.append(("status", "INCOMPLETE (interrupted)"))
    return rows


def summary_text(metrics: dict) -> str:
    return format_rows(summary_rows(metrics))


def evaluate_run(run_dir: str | os.PathLike, robot: str | None = None, task: int | None = None,
                 episodes: int = 50, video: int | None = None, seed: int = 0,
                 progress: bool = True, write: bool = True, device: str = "cpu"):
    """Evaluate a run's checkpoint on ``robot`` (default: the target robot) and ``task``
    (default: the target task), from the run directory alone."""
    from xrobot.align.runtime import torch_threads
    from xrobot.envs.layout import StateLayout
    from xrobot.envs.lift import EnvSpec
    from xrobot.evaluate import EvalConfig, evaluate_policy

    run = RunDir(run_dir)
    policy = run.load_policy(device)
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
