"""``xrobot maze transfer``: align on proxy goals, adapt on the source's target goal, evaluate
zero-shot on the target domain, score the alignment, report.

The run directory has the robot case's shape (:class:`xrobot.report.RunDir`)::

    config.json      the resolved MazeTransferConfig and AlignConfig
    status.json      "running" / "complete" / "interrupted" / "failed", with the phases done
    checkpoint.pt    self-contained (xrobot.methods.latent.save_checkpoint): weights, configs, normalisers,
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

import dataclasses
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from maze.collect import collect, default_demo_path, demos_per_goal, env_args, MazeCollectConfig, SCALES
from maze.diagnostics import action_transfer, alignment_score, latent_picture
from maze.envs import DEFAULT_TARGET_GOALS, cell_of, free_cells, num_tasks, parse_goal
from maze.evaluate import evaluate_policy_on, policy_act, proxy_check, spread_goals
from maze.experts import default_walker
from maze.settings import SOURCE, TARGET, get_maze, get_setting
from xrobot.errors import XRobotError, bad_choice
from xrobot.methods.latent.configuration_latent import METHODS, LatentOptions
from xrobot.options import option
from xrobot.pipeline import (Domain, DomainArrays, RunOptions, TrainingOptions, check_run_options, run_name,
                             run_pipeline)
from xrobot.pipeline.summary import method_label, recipe_rows, summary_text as _rows_text, training_rows
from xrobot.report import outcome_text

__all__ = ["MazeTransferConfig", "MazeDomain", "run_maze_transfer", "target_domain_goals", "summary_rows", "summary_text"]


@dataclass
class MazeTransferConfig(TrainingOptions, LatentOptions, RunOptions):
    """Options of ``xrobot maze transfer``."""

    setting: str = "OA"
    """O, OA, D or MR (maze.settings)."""
    maze: str = "umaze"
    """umaze or medium."""
    target_goal: int | str | None = option(None, parse="str")
    """Goal id or cell 'i,j' to transfer (default: the maze's first of DEFAULT_TARGET_GOALS)."""
    scale: str = "small"
    """Data scale when ``--demos`` is not given: paper (~10k trajectories), small (~1k), tiny (5 per goal)."""
    expert_noise: float | None = option(None, metavar="STD")
    """DART action noise of the experts whose demos are used (and collected when missing), one
    value for both domains (default: each agent's, ``maze.collect.DEFAULT_ACTION_NOISE``)."""
    proxy_check_episodes: int = option(10, metavar="N", methods=METHODS)
    """Episodes per proxy goal and domain on which the model is rolled out as alignment left it,
    before adaptation (0: skip). It says whether the alignment's BC learnt the proxy tasks in each
    domain at all: a target task does not cross better than that."""
    proxy_check_goals: int = option(3, metavar="K", methods=METHODS)
    """How many proxy goals that check runs on, spread over the proxy goal ids."""
    score: bool = True
    """Compute the alignment score (settings with a known correspondence)."""
    score_steps: int = 1000
    """Training steps of the alignment score's state decoder."""
    picture: bool = True
    """Draw the latent-space picture."""
    compare_no_adv: bool = option(False, methods=METHODS)
    """Also align a lam = 0 twin (same data and seed) for the picture's "without adversarial" panel
    and its alignment score (doubles the alignment time)."""
    embedding: str = "tsne"
    """How the latent picture embeds the latents in 2-D: tsne or pca."""
    env_steps: int | None = option(None, metavar="N", methods=("cca", "ifo", "xirl"))
    """Environment steps of the RL adaptation of the baselines that adapt by RL (cca, ifo, xirl;
    default the method's: the paper's 200k for DDPG, 800k for XIRL's SAC)."""
    # the maze's own defaults of shared options
    method: str = "ours"
    preset: str | None = None
    """Model and optimiser preset of :meth:`xrobot.methods.latent.AlignConfig.preset` (default: the
    setting's, paper for O / OA and maze-d for D)."""
    demos: int | None = None
    """Demos per goal per domain used (and collected when missing); default from ``--scale``."""
    source_episodes: int | None = option(None, metavar="N")
    """Reference evaluation episodes on the source domain (default as ``--episodes``; 0: skip)."""
    video: int | None = option(4, metavar="N")
    """Record the first N target-domain evaluation episodes (0: none)."""
    data_dir: str = "data/maze"
    """Where the demo files ``<maze>_<domain>.hdf5`` live (and are collected into)."""
    threads: int | None = None
    """torch CPU threads (default torch's)."""

    def validate(self) -> "MazeTransferConfig":
        s = get_setting(self.setting)
        self.setting = s.key
        get_maze(self.maze)
        if self.recipe is not None:
            from maze.recipes import RECIPES

            if self.recipe not in RECIPES:
                raise bad_choice("recipe", self.recipe, tuple(RECIPES))
        if self.maze not in s.mazes:
            raise bad_choice(f"maze of setting {s.key}", self.maze, s.mazes)
        if self.target_goal is None:
            self.target_goal = DEFAULT_TARGET_GOALS[self.maze][0]
        self.target_goal = parse_goal(self.maze, self.target_goal)
        as_given = dataclasses.replace(self)  # the run's name shows the options given, not their resolution
        if self.demos is None:
            self.demos = demos_per_goal(self.maze, self.scale, s.target_domain.agent)
        elif self.scale not in SCALES:
            raise bad_choice("scale", self.scale, SCALES)
        if self.source_episodes is None:
            self.source_episodes = self.episodes
        method = check_run_options(self, MazeDomain)
        noise = self.expert_noise  # the collector's own check, made before the run is written
        if noise is not None and not (isinstance(noise, (int, float)) and not isinstance(noise, bool)
                                      and 0 <= noise <= 1):
            raise XRobotError(f"--expert-noise must be a number in [0, 1], got {self.expert_noise!r}")
        if self.proxy_check_episodes < 0:
            raise XRobotError(f"--proxy-check-episodes must be >= 0, got {self.proxy_check_episodes}")
        if not 1 <= self.proxy_check_goals <= num_tasks(self.maze) - 1:
            raise XRobotError(f"--proxy-check-goals must be in 1..{num_tasks(self.maze) - 1} (the {self.maze} "
                              f"maze's proxy goals), got {self.proxy_check_goals}")
        if not self.use_bc and self.compare_no_adv:
            raise XRobotError("--compare-no-adv aligns a lam=0 twin, which needs the BC term; drop --no-bc "
                              "or --compare-no-adv")
        if self.embedding not in ("tsne", "pca"):
            raise bad_choice("embedding", self.embedding, ("tsne", "pca"))
        method.training_config(self, MazeDomain(self))  # its own checks (learning rate, epochs, ...)
        if self.align_from is not None:
            from xrobot.methods.latent import check_alignment

            check_alignment(self.align_from, MazeDomain(self).alignment_key())
        if self.out is None:
            self.out = str(Path("runs") / "maze" / as_given._run_name())
        return self

    def _run_name(self) -> str:
        """``<setting>_<maze>_<recipe>_goal<k>_seed<s>`` (or the method, lambda and ablations, for a
        run of no recipe) and a hash of the options that differ from the recipe's (or the defaults)."""
        from maze.recipes import RECIPES

        where, which = f"{self.setting}_{self.maze}", f"goal{self.target_goal}_seed{self.seed}"
        if self.recipe is not None:
            return run_name(self, f"{where}_{self.recipe}_{which}", ("setting", "maze", "target_goal", "seed"),
                            RECIPES[self.recipe].values(self))
        ablations = (("" if self.align_loss == "adversarial" else f"_{self.align_loss}")
                     + ("" if self.use_bc else "_nobc") + ("" if self.task_conditioned_disc else "_notask"))
        return run_name(self, f"{where}_{self.method}_lam{self.lam:g}{ablations}_{which}", (
            "setting", "maze", "method", "lam", "align_loss", "use_bc", "task_conditioned_disc", "target_goal", "seed"))

    @classmethod
    def from_recipe(cls, name: str = "default", **options) -> "MazeTransferConfig":
        """The config of recipe ``name`` (:mod:`maze.recipes`) with ``options`` overriding its values."""
        from maze.recipes import RECIPES
        from xrobot.pipeline.recipes import apply_recipe

        return apply_recipe(cls, RECIPES, name, options)

    @property
    def proxy_goals(self) -> list[int]:
        return [k for k in range(num_tasks(self.maze)) if k != self.target_goal]

    def align_config(self, lam: float | None = None):
        """The method's training config of the run (``AlignConfig``, or ``GamaConfig`` for ``gama``)."""
        from xrobot.methods import get_method

        over = {} if lam is None else {"lam": lam}
        return get_method(self.method).training_config(self, MazeDomain(self), **over)


class MazeDomain(Domain):
    """Two domains of one of the paper's maze settings (:mod:`maze.settings`), goals as tasks."""

    config_key = "maze_transfer"
    offers_target_demos = True

    def __init__(self, cfg: MazeTransferConfig):
        super().__init__(cfg)
        self.setting = get_setting(cfg.setting)

    @property
    def num_tasks(self) -> int:
        return num_tasks(self.cfg.maze)

    @property
    def default_preset(self) -> str:
        return self.setting.preset

    def alignment_key(self) -> dict:
        c = self.cfg
        return {"setting": c.setting, "maze": c.maze, "method": c.method, "proxy_goals": c.proxy_goals,
                "demos": c.demos, "expert_noise": c.expert_noise}

    def config_record(self) -> dict:
        return {"setting": self.setting.to_dict()}

    def metrics_header(self) -> dict:
        return {"kind": "maze", "setting": self.setting.to_dict()}

    def check_data(self) -> None:
        from maze.collect import check_demo_file

        if "ant" in (self.setting.source_domain.agent, self.setting.target_domain.agent):
            default_walker()  # the ant's expert: refused now if it is missing, before anything is written
        for domain in (self.setting.source, self.setting.target):
            check_demo_file(default_demo_path(self.cfg.maze, domain, self.cfg.data_dir, self.cfg.expert_noise),
                            self.cfg.maze, domain,
                            self.cfg.expert_noise)

    def ensure_data(self) -> dict[str, Path]:
        return _ensure_demos(self.cfg)

    def load_data(self, paths: dict[str, Path]) -> DomainArrays:
        return DomainArrays(*_load_domains(self.cfg, paths))

    def target_env(self):
        """The target domain's env on the run's target goal (the RL baselines adapt in it)."""
        from maze.envs import MazeDomainEnv

        return MazeDomainEnv(self.cfg.maze, self.setting.target, goal=self.cfg.target_goal)

    def after_alignment(self, training, model) -> None:
        """The proxy check: the aligned model on a few proxy goals in both domains."""
        from xrobot.core.checkpoint import LoadedPolicy

        c, s = self.cfg, self.setting
        if not c.proxy_check_episodes:
            return
        start = time.time()
        checked = LoadedPolicy(model, training.settings, training.normalizers, device=training.device)
        training.metrics["proxy_check"] = proxy_check(
            lambda o, d, g: checked.act(o, domain=d, task=g), c.maze, {s.source: SOURCE, s.target: TARGET},
            spread_goals(c.proxy_goals, c.proxy_check_goals), c.proxy_check_episodes, c.seed)
        training.done("proxy_check", start)

    def checkpoint_meta(self, layouts: dict) -> dict:
        from xrobot import __version__

        c, s = self.cfg, self.setting
        return {"kind": "maze", "xrobot_version": __version__, "setting": s.key, "maze": c.maze,
                "method": c.method, "source": s.source, "target": s.target,
                "domains": {s.source: SOURCE, s.target: TARGET}, "target_goal": c.target_goal,
                "target_cell": list(cell_of(c.maze, c.target_goal)), "proxy_goals": c.proxy_goals,
                "cells": [list(cell) for cell in free_cells(c.maze)],
                "state_layouts": {s.source: layouts["source"].to_json(), s.target: layouts["target"].to_json()},
                "env_args": {d: env_args(c.maze, d, c.expert_noise) for d in (s.source, s.target)},
                "transfer_config": asdict(c)}

    def evaluate(self, training, policy) -> None:
        c, s, m = self.cfg, self.setting, training.metrics
        result = evaluate_policy_on(policy_act(policy, TARGET, c.target_goal), c.maze,
                                    s.target, c.target_goal, c.episodes, c.seed, c.video,
                                    training.run.videos, label=f"{s.key} {c.method} ", progress=c.progress)
        m["evaluation"] = result
        m["success_rate"] = result["success_rate"]
        if c.source_episodes and getattr(policy, "acts_on_source", True):  # RL baselines: target only
            src = evaluate_policy_on(policy_act(policy, SOURCE, c.target_goal), c.maze,
                                     s.source, c.target_goal, c.source_episodes, c.seed, 0, None,
                                     progress=c.progress)
            m["source_evaluation"] = {k: v for k, v in src.items() if k != "episodes"}
            m["source_success_rate"] = src["success_rate"]

    def analyse(self, training, model) -> None:
        """The lam = 0 twin, the alignment score (Table 1) and the latent picture (Fig. 4 / 7)."""
        from xrobot.methods.latent import LatentPolicyModel, align
        from xrobot.core.runtime import seed_everything
        from xrobot.methods.latent.method_latent import LatentMethod

        c, s, m = self.cfg, self.setting, training.metrics
        latent = isinstance(training.method, LatentMethod)
        raw, norms = training.raw, training.normalizers
        twin = None
        if c.compare_no_adv and (c.score or c.picture) and latent:
            start = time.time()
            settings0 = c.align_config(lam=0.0)
            seed_everything(settings0.seed)
            twin = LatentPolicyModel(model.state_dims, model.action_dims, self.num_tasks, settings0)
            hist0 = align(twin, [training.data.src_proxy, training.data.tgt_proxy], settings0,
                          progress=training.progress("align lam=0"))
            training.done("align_no_adv", start, history=hist0)
        if c.score and s.correspondence:
            start = time.time()
            m["alignment"] = alignment_score(model, norms, s.key, raw.src_proxy.states, seed=c.seed,
                                             steps=c.score_steps)
            if twin is not None:
                m["alignment_no_adv"] = alignment_score(twin, norms, s.key, raw.src_proxy.states, seed=c.seed,
                                                        steps=c.score_steps)
            if latent:  # GAMA has no latent action to decompose the error by
                m["action_transfer"] = action_transfer(model, norms, s.key, raw.src_target.states,
                                                       raw.src_target.actions, c.target_goal)
            training.done("alignment_score", start)
        if c.picture:
            start = time.time()
            title = (f"with adversarial term (lam={c.lam:g})" if latent else
                     f"{c.method.upper()}: source states and f(target states) (lam={c.lam:g})")
            models = [(title, model)]
            if twin is not None:
                models.insert(0, ("without adversarial term (lam=0)", twin))
            svg, info = latent_picture(models, norms, s.key, raw.src_proxy.states, raw.tgt_proxy.states,
                                       seed=c.seed, method=c.embedding)
            (training.run.path / "latent.svg").write_text(svg)
            info["file"] = "latent.svg"
            m["latent_picture"] = info
            training.done("latent_picture", start)

    def summary_rows(self, metrics: dict) -> list[tuple[str, object]]:
        return summary_rows(metrics)

    def figures(self, metrics: dict) -> list[tuple[str, str]]:
        pic = metrics.get("latent_picture")
        if not pic:
            return []
        note = ("Latent states z of corresponding state pairs from both domains (black lines join "
                f"{pic['lines']} pairs)" if pic["lines"] else "Latent states z sampled from both domains' data")
        return [(f"Latent space ({pic['embedding']})",
                 f'<p>{note}; paper Fig. 4 / 7.</p><img src="{pic["file"]}" alt="latent states">')]


def run_maze_transfer(cfg: MazeTransferConfig) -> dict:
    """One maze transfer end to end; returns the metrics written to ``metrics.json``."""
    cfg.validate()
    return run_pipeline(cfg, MazeDomain(cfg))


# ---- data ---------------------------------------------------------------------------------------
def _ensure_demos(cfg: MazeTransferConfig) -> dict[str, Path]:
    """Each domain's demo file, collecting what is missing: source all goals, target proxy goals."""
    s = get_setting(cfg.setting)
    if "ant" in (s.source_domain.agent, s.target_domain.agent):
        default_walker()  # the ant's expert: fail before collecting anything if it is missing
    paths = {}
    for role, domain in (("source", s.source), ("target", s.target)):
        goals = list(range(num_tasks(cfg.maze))) if role == "source" else target_domain_goals(cfg)
        path = default_demo_path(cfg.maze, domain, cfg.data_dir, cfg.expert_noise)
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
    from xrobot.core.data import DomainData
    from xrobot.data.dataset import load_demo_arrays

    s = get_setting(cfg.setting)
    src = load_demo_arrays(paths["source"], tasks=list(range(num_tasks(cfg.maze))),
                           max_demos_per_task=cfg.demos)
    tgt = load_demo_arrays(paths["target"], tasks=target_domain_goals(cfg), max_demos_per_task=cfg.demos)
    for arr, dom in ((src, s.source), (tgt, s.target)):
        if arr.robot != dom:
            raise XRobotError(f"demo file for domain {dom!r} holds {arr.robot!r} demos")
    tgt_target = None
    if _reads_target_demos(cfg):  # the target oracle: the target domain's own target-goal demos
        tgt, tgt_target = tgt.select_tasks(cfg.proxy_goals), tgt.select_tasks([cfg.target_goal])
    elif cfg.target_goal in set(tgt.tasks.tolist()):  # load_demo_arrays filtered: cannot happen
        raise AssertionError("target-domain data of the target goal")
    src_proxy, src_target = src.select_tasks(cfg.proxy_goals), src.select_tasks([cfg.target_goal])
    as_domain = lambda a, d: DomainData(a.states, a.actions, a.tasks, d, a.episode_starts)
    return (as_domain(src_proxy, SOURCE), as_domain(tgt, TARGET), as_domain(src_target, SOURCE),
            {"source": src.layout, "target": tgt.layout}, None if tgt_target is None else as_domain(tgt_target, TARGET))


def _reads_target_demos(cfg: MazeTransferConfig) -> bool:
    from xrobot.methods import get_method

    return get_method(cfg.method).reads_target_demos


def target_domain_goals(cfg: MazeTransferConfig) -> list[int]:
    """The target domain's goals a run reads: the proxy goals, and for the target oracle the target goal."""
    return sorted(cfg.proxy_goals + ([cfg.target_goal] if _reads_target_demos(cfg) else []))


def summary_rows(metrics: dict) -> list[tuple[str, object]]:
    cfg, st = metrics.get("config", {}), metrics.get("setting", {})
    ev = metrics.get("evaluation") or {}
    maze = cfg.get("maze")
    goal = cfg.get("target_goal")
    cell = tuple(cell_of(maze, goal)) if maze and isinstance(goal, int) else "?"
    rows = [("setting", f"{st.get('key')} ({st.get('title')}), {maze}: "
                        f"{st.get('source', {}).get('name')} -> {st.get('target', {}).get('name')}"),
            *recipe_rows(cfg),
            ("method", method_label(cfg)),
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
    return rows + training_rows(metrics)


def summary_text(metrics: dict) -> str:
    return _rows_text(summary_rows(metrics))
