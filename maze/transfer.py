"""``xrobot maze transfer``: align on proxy goals, adapt on the source's target goal, evaluate
zero-shot on the target domain, score the alignment, report.

The run directory has the robot case's shape (:class:`xrobot.report.RunDir`)::

    config.json      the resolved MazeTransferConfig and AlignConfig
    status.json      "running" / "complete" / "interrupted" / "failed", with the phases done
    checkpoint.pt    self-contained (xrobot.align.save_checkpoint): weights, configs, normalisers,
                     and meta (setting, maze, domains, target goal, layouts, env_args)
    aligned.pt       the model as alignment left it (ours / ours-s), for ``--align-from``
    align_state.pt   while aligning: the training state after the last epoch (removed once aligned.pt
                     is written); rerunning an interrupted run continues from it, or from aligned.pt
    metrics.json     success rates with their episodes, the aligned model's on proxy goals, losses
                     per epoch, discriminator accuracy, wall time per phase, throughput,
                     alignment score, latent-space picture info
    videos/          one mp4 per recorded evaluation episode (target domain)
    latent.svg       latent states of both domains in 2-D (t-SNE), lines join corresponding pairs
    report.html      xrobot.report's page, plus the latent picture and the alignment score

Phases: data (collect what is missing, load) -> align (proxy goals, both domains) -> proxy check
(the aligned model on a few proxy goals in both domains) -> adapt (source domain, target goal) ->
checkpoint -> evaluate (target domain zero-shot; also the source domain, for reference) ->
alignment score (Table 1; settings with a known correspondence) -> latent picture (optionally
beside a lam = 0 twin, Fig. 4 / 7).

The alignment score, action transfer and latent picture are :mod:`maze.diagnostics`; the
rollouts are :mod:`maze.evaluate`.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from maze.collect import collect, default_demo_path, demos_per_goal, env_args, MazeCollectConfig, SCALES
from maze.diagnostics import action_transfer, alignment_score, latent_picture
from maze.envs import DEFAULT_TARGET_GOALS, cell_of, free_cells, num_tasks, parse_goal
from maze.evaluate import evaluate_policy_on, proxy_check, spread_goals
from maze.experts import default_walker
from maze.settings import SOURCE, TARGET, get_maze, get_setting
from xrobot import __version__
from xrobot.align.config import ALIGN_LOSSES
from xrobot.errors import XRobotError, bad_choice
from xrobot.report import RunDir, epoch_progress, format_rows, outcome_text

__all__ = ["METHODS", "MazeTransferConfig", "run_maze_transfer", "summary_rows", "summary_text"]

METHODS = ("ours", "ours-s", "gama")


@dataclass
class MazeTransferConfig:
    """Options of ``xrobot maze transfer``."""

    setting: str = "OA"
    """O, OA or D (maze.settings)."""
    maze: str = "umaze"
    """umaze or medium."""
    method: str = "ours"
    """``ours`` (decoder sees the latent action), ``ours-s`` (decoder also sees the state) or
    ``gama`` (the GAMA baseline, :mod:`xrobot.baselines.gama`: direct state/action maps)."""
    target_goal: int | str | None = None
    """Goal id or cell 'i,j' to transfer; default the maze's first of DEFAULT_TARGET_GOALS."""
    lam: float = 0.5
    """Weight of the alignment term: the adversarial one (paper 0.5), or MMD^2 with ``align_loss``."""
    align_loss: str = "adversarial"
    """``adversarial`` (the paper's discriminator) or ``mmd`` (squared MMD between the domains'
    latent states, per goal; :mod:`xrobot.align.losses`). ``ours`` / ``ours-s`` only: GAMA's
    maps are adversarial by construction."""
    demos: int | None = None
    """Demos per goal per domain used (and collected when missing); None: from ``scale``."""
    scale: str = "small"
    """Data scale when ``demos`` is None: paper (~10k trajectories), small (~1k), tiny (5/goal)."""
    expert_noise: float | None = None
    """DART action noise of the experts whose demos are used (and collected when missing), one
    value for both domains; None: each agent's default (``maze.collect.DEFAULT_ACTION_NOISE``)."""
    seed: int = 0
    """Seed of training and of the evaluation episodes."""
    episodes: int = 50
    """Zero-shot evaluation episodes on the target domain (random start cells)."""
    source_episodes: int | None = None
    """Reference evaluation episodes on the source domain (None: as ``episodes``; 0: skip)."""
    video: int | None = 4
    """Record the first N target-domain episodes (None: all, 0: none)."""
    proxy_check_episodes: int = 10
    """Episodes per proxy goal and domain on which the model is rolled out as alignment left it,
    before adaptation (``ours`` / ``ours-s``; 0: skip). It says whether the alignment's BC learnt
    the proxy tasks in each domain at all: a target task does not cross better than that."""
    proxy_check_goals: int = 3
    """How many proxy goals the check runs on, spread over the proxy goal ids."""
    out: str | None = None
    """Run directory; default ``runs/maze/<setting>_<maze>_<method>_lam<lam>_goal<k>_seed<s>``."""
    data_dir: str = "data/maze"
    device: str = "auto"
    preset: str | None = None
    """AlignConfig preset; None: the setting's (paper for O/OA, maze-d for D)."""
    align_epochs: int | None = None
    adapt_epochs: int | None = None
    max_steps_per_epoch: int | None = None
    """Cap on gradient steps per epoch, both phases."""
    min_steps_per_epoch: int | None = None
    """Floor on gradient steps per epoch, both phases (``xrobot.align.AlignConfig``): a goal's
    demos at the small scale are 22-62 adaptation steps per epoch, where the paper's data had ~10x."""
    lr: float | None = None
    """Override the preset's learning rate (all optimisers)."""
    batch_size: int | None = None
    """Override the preset's batch size."""
    width: int | None = None
    """Override the preset's hidden width and latent size (e.g. 256 for Maze-D on a CPU)."""
    task_conditioned_disc: bool = True
    """Feed the goal id to the discriminator (paper B.3); False is Table 5's "w/o task" column."""
    use_bc: bool = True
    """Align with the BC term; False aligns with the adversarial term alone (paper Table 4).
    ``ours`` / ``ours-s`` only: GAMA's maps always train against its proxy demos."""
    disc_grad_penalty: float = 0.0
    """R1 gradient penalty weight on the discriminator (``xrobot.align.AlignConfig``); 0: the paper."""
    score: bool = True
    """Compute the alignment score (settings with a known correspondence)."""
    score_steps: int = 1000
    """Training steps of the alignment score's state decoder."""
    picture: bool = True
    """Draw the latent-space picture."""
    compare_no_adv: bool = False
    """Also align a lam = 0 twin (same data and seed) for the picture's "without adversarial" panel
    and its alignment score (doubles the alignment time)."""
    embedding: str = "tsne"
    align_from: str | None = None
    """Reuse this run directory's alignment (``aligned.pt``) instead of aligning: only adapt,
    evaluate, score and report. Setting, maze, method, target goal and demos must be its."""
    threads: int | None = None
    """torch CPU threads (None: torch's default)."""
    progress: bool = True

    def validate(self) -> "MazeTransferConfig":
        s = get_setting(self.setting)
        self.setting = s.key
        get_maze(self.maze)
        if self.maze not in s.mazes:
            raise bad_choice(f"maze of setting {s.key}", self.maze, s.mazes)
        if self.method not in METHODS:
            raise bad_choice("method", self.method, METHODS)
        if self.target_goal is None:
            self.target_goal = DEFAULT_TARGET_GOALS[self.maze][0]
        self.target_goal = parse_goal(self.maze, self.target_goal)
        if self.demos is None:
            self.demos = demos_per_goal(self.maze, self.scale, s.target_domain.agent)
        elif self.scale not in SCALES:
            raise bad_choice("scale", self.scale, SCALES)
        if self.source_episodes is None:
            self.source_episodes = self.episodes
        for name in ("demos", "episodes"):
            if getattr(self, name) < 1:
                raise XRobotError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(self, name)}")
        if self.source_episodes < 0 or (self.video is not None and self.video < 0):
            raise XRobotError("--source-episodes and --video must be >= 0")
        if self.proxy_check_episodes < 0:
            raise XRobotError(f"--proxy-check-episodes must be >= 0, got {self.proxy_check_episodes}")
        if not 1 <= self.proxy_check_goals <= num_tasks(self.maze) - 1:
            raise XRobotError(f"--proxy-check-goals must be in 1..{num_tasks(self.maze) - 1} (the {self.maze} "
                              f"maze's proxy goals), got {self.proxy_check_goals}")
        if not self.lam >= 0:
            raise XRobotError(f"--lam must be >= 0, got {self.lam}")
        if self.align_loss not in ALIGN_LOSSES:
            raise bad_choice("align loss", self.align_loss, ALIGN_LOSSES)
        if self.align_loss != "adversarial" and self.method == "gama":
            raise XRobotError(f"align_loss={self.align_loss!r} (--align-loss) is an option of ours / ours-s; "
                              "GAMA's maps are trained adversarially")
        if not self.use_bc and self.method == "gama":
            raise XRobotError("use_bc=False (--no-bc) is an ablation of ours / ours-s; GAMA's maps have no "
                              "BC term to drop")
        if not self.use_bc and self.lam == 0:
            raise XRobotError("use_bc=False (--no-bc) with lam=0 leaves nothing to align; set --lam > 0")
        if not self.use_bc and self.compare_no_adv:
            raise XRobotError("--compare-no-adv aligns a lam=0 twin, which needs the BC term; drop --no-bc "
                              "or --compare-no-adv")
        if self.embedding not in ("tsne", "pca"):
            raise bad_choice("embedding", self.embedding, ("tsne", "pca"))
        if self.align_from is not None:
            self._check_alignment()
        if self.out is None:
            ablations = (("" if self.align_loss == "adversarial" else f"_{self.align_loss}")
                         + ("" if self.use_bc else "_nobc") + ("" if self.task_conditioned_disc else "_notask"))
            self.out = str(Path("runs") / "maze" / (f"{self.setting}_{self.maze}_{self.method}_lam{self.lam:g}"
                                                    f"{ablations}_goal{self.target_goal}_seed{self.seed}"))
        return self

    @property
    def proxy_goals(self) -> list[int]:
        return [k for k in range(num_tasks(self.maze)) if k != self.target_goal]

    def _alignment_key(self) -> dict:
        """What an alignment depends on (stored in ``aligned.pt``; ``--align-from`` must match it)."""
        return {"setting": self.setting, "maze": self.maze, "method": self.method,
                "proxy_goals": self.proxy_goals, "demos": self.demos, "expert_noise": self.expert_noise}

    def _check_alignment(self) -> None:
        from xrobot.align import check_alignment

        check_alignment(self.align_from, self.method, self._alignment_key())

    def align_config(self, lam: float | None = None):
        """The run's model/training config: xrobot.align's, or GAMA's for ``gama``."""
        from xrobot.align import AlignConfig

        overrides = dict(method="ours" if self.method == "gama" else self.method,
                         lam=self.lam if lam is None else lam, seed=self.seed,
                         device=self.device, task_conditioned_disc=self.task_conditioned_disc,
                         use_bc=self.use_bc, align_loss=self.align_loss, disc_grad_penalty=self.disc_grad_penalty,
                         max_steps_per_epoch=self.max_steps_per_epoch,
                         min_steps_per_epoch=self.min_steps_per_epoch)
        if self.align_epochs is not None:
            overrides["align_epochs"] = self.align_epochs
        if self.adapt_epochs is not None:
            overrides["adapt_epochs"] = self.adapt_epochs
        if self.lr is not None:
            overrides["lr"] = self.lr
        if self.batch_size is not None:
            overrides["batch_size"] = self.batch_size
        if self.width is not None:
            overrides["hidden"] = overrides["latent_dim"] = self.width
        acfg = AlignConfig.preset(self.preset or get_setting(self.setting).preset, **overrides).validate()
        return self._gama_config(acfg) if self.method == "gama" else acfg

    def _gama_config(self, acfg):
        """GAMA with the same budget and policy capacity as the method on this setting.

        The source policy copies the preset's common policy (layers, width, activation) and every
        phase gets the preset's epoch counts, so ``ours`` and ``gama`` differ in how they transfer,
        not in capacity or training length. Learning rate and batch size stay GAMA's (App. C.4: lr
        1e-4) unless ``--lr`` / ``--batch-size`` are given; maps, discriminator and dynamics model
        keep dail's sizes (xrobot.baselines.gama)."""
        from xrobot.baselines import GamaConfig

        over = dict(lam=acfg.lam, seed=acfg.seed, device=acfg.device,
                    task_conditioned_disc=acfg.task_conditioned_disc,
                    max_steps_per_epoch=acfg.max_steps_per_epoch,
                    min_steps_per_epoch=acfg.min_steps_per_epoch,
                    dynamics_epochs=acfg.align_epochs, policy_epochs=acfg.align_epochs,
                    align_epochs=acfg.align_epochs, adapt_epochs=acfg.adapt_epochs,
                    policy_hidden=(acfg.hidden,) * acfg.policy_layers, policy_activation=acfg.activation)
        if self.lr is not None:
            over["lr"] = self.lr
        if self.batch_size is not None:
            over["batch_size"] = self.batch_size
        return GamaConfig(**over).validate()


# ---- data ---------------------------------------------------------------------------------------
def _ensure_demos(cfg: MazeTransferConfig) -> dict[str, Path]:
    """Each domain's demo file, collecting what is missing: source all goals, target proxy goals."""
    s = get_setting(cfg.setting)
    if "ant" in (s.source_domain.agent, s.target_domain.agent):
        default_walker()  # the ant's expert: fail before collecting anything if it is missing
    paths = {}
    for role, domain in (("source", s.source), ("target", s.target)):
        goals = list(range(num_tasks(cfg.maze))) if role == "source" else cfg.proxy_goals
        path = default_demo_path(cfg.maze, domain, cfg.data_dir)
        res = collect(MazeCollectConfig(maze=cfg.maze, domain=domain, goals=goals, episodes=cfg.demos,
                                        seed=0, out=str(path), progress=cfg.progress,
                                        action_noise=cfg.expert_noise))
        if res.interrupted:
            raise KeyboardInterrupt
        short = [k for k in goals if res.kept.get(k, 0) < cfg.demos]
        if short:
            raise XRobotError(f"{path}: could not collect {cfg.demos} demos of goals {short}")
        paths[role] = path
    return paths


def _load_domains(cfg: MazeTransferConfig, paths: dict[str, Path]):
    from xrobot.align import DomainData
    from xrobot.data.dataset import load_demo_arrays

    s = get_setting(cfg.setting)
    src = load_demo_arrays(paths["source"], tasks=list(range(num_tasks(cfg.maze))),
                           max_demos_per_task=cfg.demos)
    tgt = load_demo_arrays(paths["target"], tasks=cfg.proxy_goals, max_demos_per_task=cfg.demos)
    for arr, dom in ((src, s.source), (tgt, s.target)):
        if arr.robot != dom:
            raise XRobotError(f"demo file for domain {dom!r} holds {arr.robot!r} demos")
    if cfg.target_goal in set(tgt.tasks.tolist()):  # load_demo_arrays filtered: cannot happen
        raise AssertionError("target-domain data of the target goal")
    src_proxy, src_target = src.select_tasks(cfg.proxy_goals), src.select_tasks([cfg.target_goal])
    as_domain = lambda a, d: DomainData(a.states, a.actions, a.tasks, d, a.episode_starts)
    return (as_domain(src_proxy, SOURCE), as_domain(tgt, TARGET), as_domain(src_target, SOURCE),
            {"source": src.layout, "target": tgt.layout})


# ---- the run ---------------------------------------------------------------------------------------
def run_maze_transfer(cfg: MazeTransferConfig) -> dict:
    """One maze transfer end to end; returns the metrics written to ``metrics.json``."""
    from xrobot.align.runtime import torch_threads

    cfg.validate()
    with torch_threads(cfg.threads):
        return _run(cfg)


def _run(cfg: MazeTransferConfig) -> dict:
    from xrobot.align import (ALIGN_STATE_FILE, LatentPolicyModel, LoadedPolicy, adapt, align, alignment_phase,
                              fit_normalizers, load_checkpoint, read_alignment_meta, resumed_alignment_record,
                              reused_alignment_record, save_alignment, save_checkpoint, saved_align_epochs)
    from xrobot.align.runtime import resolve_device, seed_everything

    s = get_setting(cfg.setting)
    acfg = cfg.align_config()
    run = RunDir(cfg.out).create()
    # an unfinished run here continues (checked before anything in the directory is overwritten)
    resumed = (None if cfg.method == "gama" or cfg.align_from else
               run.unfinished_alignment(acfg, cfg._alignment_key(), announce=cfg.progress))
    run.config.write_text(json.dumps({"maze_transfer": asdict(cfg), "align": acfg.to_dict(),
                                      "setting": s.to_dict(), "xrobot_version": __version__}, indent=2))
    run.set_status("running", phases=[])
    metrics: dict = {"kind": "maze", "config": asdict(cfg), "setting": s.to_dict(), "phases": {},
                     "xrobot_version": __version__}
    phases: list[str] = []

    def done(name: str, t: float, **extra) -> None:
        metrics["phases"][name] = {"seconds": time.time() - t, **extra}
        phases.append(name)
        run.set_status("running", phases=phases)

    try:
        t = time.time()
        paths = _ensure_demos(cfg)
        src_proxy, tgt_proxy, src_target, layouts = _load_domains(cfg, paths)
        done("data", t, samples={"src_proxy": len(src_proxy), "tgt_proxy": len(tgt_proxy),
                                 "src_target": len(src_target)},
             files={k: str(v) for k, v in paths.items()})

        seed_everything(acfg.seed)
        device = resolve_device(acfg.device)
        if cfg.progress:
            print(f"training on {device}", file=sys.stderr)
        n_tasks = num_tasks(cfg.maze)
        aligned = load_checkpoint(read_alignment_meta(cfg.align_from)[0]) if cfg.align_from else resumed
        if aligned is not None:
            acfg.check_architecture(aligned.config)
        normalizers = aligned.normalizers if aligned else fit_normalizers([src_proxy, tgt_proxy])
        data = [normalizers[SOURCE].apply(src_proxy), normalizers[TARGET].apply(tgt_proxy)]
        src_target_n = normalizers[SOURCE].apply(src_target)
        if cfg.method == "gama":
            model, save, loaded_cls = _train_gama(cfg, acfg, data, src_target_n, n_tasks, done)
        elif aligned is not None:
            model = aligned.model.to(device)
            metrics["phases"]["align"] = (reused_alignment_record(aligned, cfg.align_from) if cfg.align_from
                                          else resumed_alignment_record(aligned))
            phases.append("align")
        else:
            model = LatentPolicyModel([src_proxy.state_dim, tgt_proxy.state_dim],
                                      [src_proxy.action_dim, tgt_proxy.action_dim], n_tasks, acfg)
            state = run.path / ALIGN_STATE_FILE  # per-epoch state: an interrupted run resumes from it
            resumed_epochs = saved_align_epochs(state)
            t = time.time()
            hist = align(model, data, acfg, progress=epoch_progress("align", cfg.progress), state_file=state)
            record = alignment_phase(hist, time.time() - t, resumed_epochs)
            done("align", time.time() - record.pop("seconds"), **record)
            save_alignment(run.aligned, model, acfg, normalizers, cfg._alignment_key(),
                           metrics["phases"]["align"], xrobot_version=__version__)
            state.unlink(missing_ok=True)  # aligned.pt holds everything the rest of the run needs
        if cfg.method != "gama" and cfg.proxy_check_episodes:
            t = time.time()
            checked = LoadedPolicy(model, acfg, normalizers, device=device)
            metrics["proxy_check"] = proxy_check(
                lambda o, d, g: checked.act(o, domain=d, task=g), cfg.maze, {s.source: SOURCE, s.target: TARGET},
                spread_goals(cfg.proxy_goals, cfg.proxy_check_goals), cfg.proxy_check_episodes, cfg.seed)
            done("proxy_check", t)
        if cfg.method != "gama":
            t = time.time()
            hist = adapt(model, src_target_n, acfg, progress=epoch_progress("adapt", cfg.progress))
            done("adapt", t, history=hist)
            save, loaded_cls = save_checkpoint, LoadedPolicy

        meta = {"kind": "maze", "xrobot_version": __version__, "setting": s.key, "maze": cfg.maze,
                "method": cfg.method, "source": s.source, "target": s.target,
                "domains": {s.source: SOURCE, s.target: TARGET}, "target_goal": cfg.target_goal,
                "target_cell": list(cell_of(cfg.maze, cfg.target_goal)), "proxy_goals": cfg.proxy_goals,
                "cells": [list(c) for c in free_cells(cfg.maze)],
                "state_layouts": {s.source: layouts["source"].to_json(), s.target: layouts["target"].to_json()},
                "env_args": {d: env_args(cfg.maze, d, cfg.expert_noise) for d in (s.source, s.target)},
                "transfer_config": asdict(cfg)}
        save(run.checkpoint, model, acfg, normalizers, meta)
        phases.append("checkpoint")
        run.set_status("running", phases=phases)

        t = time.time()
        policy = loaded_cls(model, acfg, normalizers, meta, device=device)
        label = f"{s.key} {cfg.method} "
        result = evaluate_policy_on(lambda o: policy.act(o, domain=TARGET, task=cfg.target_goal), cfg.maze,
                                    s.target, cfg.target_goal, cfg.episodes, cfg.seed, cfg.video,
                                    run.videos, label=label, progress=cfg.progress)
        metrics["evaluation"] = result
        metrics["success_rate"] = result["success_rate"]
        if cfg.source_episodes:
            src_res = evaluate_policy_on(lambda o: policy.act(o, domain=SOURCE, task=cfg.target_goal),
                                         cfg.maze, s.source, cfg.target_goal, cfg.source_episodes,
                                         cfg.seed, 0, None, progress=cfg.progress)
            metrics["source_evaluation"] = {k: v for k, v in src_res.items() if k != "episodes"}
            metrics["source_success_rate"] = src_res["success_rate"]
        done("evaluate", t)

        twin = None
        if cfg.compare_no_adv and (cfg.score or cfg.picture) and cfg.method != "gama":
            t = time.time()
            acfg0 = cfg.align_config(lam=0.0)
            seed_everything(acfg0.seed)
            twin = LatentPolicyModel(model.state_dims, model.action_dims, n_tasks, acfg0)
            hist0 = align(twin, data, acfg0, progress=epoch_progress("align lam=0", cfg.progress))
            done("align_no_adv", t, history=hist0)
        scoring_states = src_proxy.states
        if cfg.score and s.correspondence:
            t = time.time()
            metrics["alignment"] = alignment_score(model, normalizers, s.key, scoring_states, seed=cfg.seed,
                                                   steps=cfg.score_steps)
            if twin is not None:
                metrics["alignment_no_adv"] = alignment_score(twin, normalizers, s.key, scoring_states,
                                                              seed=cfg.seed, steps=cfg.score_steps)
            if cfg.method != "gama":  # GAMA has no latent action to decompose the error by
                metrics["action_transfer"] = action_transfer(model, normalizers, s.key, src_target.states,
                                                             src_target.actions, cfg.target_goal)
            done("alignment_score", t)
        if cfg.picture:
            t = time.time()
            title = (f"GAMA: source states and f(target states) (lam={cfg.lam:g})" if cfg.method == "gama"
                     else f"with adversarial term (lam={cfg.lam:g})")
            models = [(title, model)]
            if twin is not None:
                models.insert(0, ("without adversarial term (lam=0)", twin))
            svg, info = latent_picture(models, normalizers, s.key, scoring_states, tgt_proxy.states,
                                       seed=cfg.seed, method=cfg.embedding)
            (run.path / "latent.svg").write_text(svg)
            info["file"] = "latent.svg"
            metrics["latent_picture"] = info
            done("latent_picture", t)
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


def _train_gama(cfg: MazeTransferConfig, gcfg, data, src_target_n, n_tasks: int, done):
    """The GAMA baseline's four phases (dynamics, source policy, maps, adaptation); as
    xrobot.transfer's, with the pretraining phases recorded beside the alignment."""
    from xrobot.baselines import LoadedGama, per_phase_progress, phase_records, save_gama, train_gama

    t = time.time()
    model, hist = train_gama(*data, src_target_n, num_tasks=n_tasks, cfg=gcfg,
                             progress=per_phase_progress(lambda p: epoch_progress(f"gama {p}", cfg.progress)))
    for name, record in phase_records(hist, time.time() - t).items():  # done() takes a start time
        done(name, time.time() - record.pop("seconds"), **record)
    return model, save_gama, LoadedGama


# ---- metrics and report --------------------------------------------------------------------------
def _charts(metrics: dict) -> list[tuple[str, dict]]:
    out = []
    ph = metrics.get("phases", {})
    al, ad, al0 = (ph.get(k, {}).get("history", {}) for k in ("align", "adapt", "align_no_adv"))
    if al:
        out.append(("alignment: losses",
                    {k: al[k] for k in ("bc_loss", "adv_loss", "gen_loss", "disc_loss") if k in al}))
        per_domain = {k: v for k, v in al.items() if k.startswith("bc_loss_domain")}
        if per_domain:  # domain 0 = source, 1 = target: whose imitation lags
            out.append(("alignment: BC loss per domain", per_domain))
        acc = {"disc_accuracy": al.get("disc_accuracy", [])}
        if al0:
            acc["disc_accuracy (lam=0 twin)"] = al0.get("disc_accuracy", [])
        out.append(("alignment: discriminator accuracy", acc))
    if ad:
        out.append(("adaptation: BC loss", {"bc_loss": ad.get("bc_loss", [])}))
    return out


def summary_rows(metrics: dict) -> list[tuple[str, object]]:
    cfg, st = metrics.get("config", {}), metrics.get("setting", {})
    ev, ph = metrics.get("evaluation") or {}, metrics.get("phases", {})
    maze = cfg.get("maze")
    goal = cfg.get("target_goal")
    cell = tuple(cell_of(maze, goal)) if maze and isinstance(goal, int) else "?"
    rows = [("setting", f"{st.get('key')} ({st.get('title')}), {maze}: "
                        f"{st.get('source', {}).get('name')} -> {st.get('target', {}).get('name')}"),
            ("method", f"{cfg.get('method')}"
             + ("" if cfg.get("align_loss", "adversarial") == "adversarial" else f" ({cfg['align_loss']})")
             + ("" if cfg.get("use_bc", True) else " (no BC)") +
             ("" if cfg.get("task_conditioned_disc", True) else " (discriminator w/o task)")),
            ("lambda", cfg.get("lam")),
            ("target goal", f"{goal} {cell}"), ("seed", cfg.get("seed")),
            ("demos per goal per domain", cfg.get("demos"))]
    if ev:
        rows.append(("zero-shot success rate (target)",
                     f"{ev['success_rate']:.3f} ({sum(e['success'] for e in ev['episodes'])}/{ev['num_episodes']} "
                     f"episodes, mean {ev['mean_length']:.0f} steps)"))
        if "outcomes" in ev:  # runs evaluated before the outcome measures existed lack them
            rows.append(("zero-shot outcomes", outcome_text(ev["outcomes"])))
            lost = [e for e in ev["episodes"] if not e["success"]]
            if lost:
                rows.append(("failed episodes, cells from the goal",
                             f"median {np.median([e['start_cells_to_goal'] for e in lost]):g} at the start, "
                             f"{np.median([e['closest_cells_to_goal'] for e in lost]):g} at the closest, "
                             f"{np.median([e['end_cells_to_goal'] for e in lost]):g} at the end"))
    if "proxy_check" in metrics:
        pc = metrics["proxy_check"]
        rows.append(("aligned model on proxy goals", ", ".join(
            f"{name} {v['success_rate']:.2f}" for name, v in pc["domains"].items())
            + f" (goals {', '.join(map(str, pc['goals']))}; {pc['episodes']} episodes each, before adaptation)"))
    if "source_success_rate" in metrics:
        rows.append(("success rate on the source domain", f"{metrics['source_success_rate']:.3f}"))
        if "outcomes" in metrics.get("source_evaluation", {}):
            rows.append(("source outcomes", outcome_text(metrics["source_evaluation"]["outcomes"])))
    for key, name in (("alignment", "alignment score (MSE)"), ("alignment_no_adv", "alignment score, lam=0 twin")):
        if key in metrics:
            a = metrics[key]
            rows.append((name, f"{a['alignment_mse']:.4f} (normalised {a['alignment_mse_normalized']:.4f}; "
                               f"source reconstruction {a['source_recon_mse']:.4f}, mean predictor "
                               f"{a['mean_predictor_mse']:.4f})"))
    if "action_transfer" in metrics:
        a = metrics["action_transfer"]
        rows.append(("action MSE on the target goal", f"zero-shot {a['zero_shot_action_mse']:.3f}, source "
                     f"{a['source_action_mse']:.3f}, do-nothing {a['zero_action_mse']:.3f}; target decoder on "
                     f"source latent actions {a['cross_decoded_action_mse']:.3f}"))
    al = ph.get("align", {}).get("history", {})
    if "reused_from" in ph.get("align", {}):
        a = ph["align"]
        rows.append(("alignment", f"reused from {a['reused_from']} (lam {a['config']['lam']:g}; aligned in "
                                  f"{a.get('reused_seconds') or 0:.0f} s)"))
    if al.get("disc_accuracy"):
        rows.append(("final discriminator accuracy", f"{al['disc_accuracy'][-1]:.3f}"))
    if al.get("samples_per_s"):
        rows.append(("alignment throughput", f"{np.mean(al['samples_per_s']):.0f} samples/s"))
    for name in ("data", "align", "proxy_check", "adapt", "evaluate", "align_no_adv", "alignment_score", "latent_picture"):
        if name in ph:
            rows.append((f"{name} time", f"{ph[name]['seconds']:.1f} s"))
    if metrics.get("incomplete"):
        rows.append(("status", "INCOMPLETE (interrupted)"))
    return rows


def summary_text(metrics: dict) -> str:
    return format_rows(summary_rows(metrics))


def _write_metrics_and_report(run: RunDir, metrics: dict, cfg: MazeTransferConfig, acfg,
                              incomplete: bool = False) -> None:
    from xrobot.report import write_report

    metrics["incomplete"] = incomplete
    run.write_metrics(metrics)
    figures = []
    pic = metrics.get("latent_picture")
    if pic:
        note = ("Latent states z of corresponding state pairs from both domains (black lines join "
                f"{pic['lines']} pairs)" if pic["lines"] else "Latent states z sampled from both domains' data")
        figures.append((f"Latent space ({pic['embedding']})",
                        f'<p>{note}; paper Fig. 4 / 7.</p><img src="{pic["file"]}" alt="latent states">'))
    write_report(run.path, metrics, {"maze_transfer": asdict(cfg), "align": acfg.to_dict()},
                 summary_rows(metrics), _charts(metrics), figures=figures)
