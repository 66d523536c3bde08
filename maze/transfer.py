"""``xrobot maze transfer``: align on proxy goals, adapt on the source's target goal, evaluate
zero-shot on the target domain, score the alignment, report.

The run directory has the robot case's shape (:class:`xrobot.transfer.RunDir`)::

    config.json      the resolved MazeTransferConfig and AlignConfig
    status.json      "running" / "complete" / "interrupted" / "failed", with the phases done
    checkpoint.pt    self-contained (xrobot.align.save_checkpoint): weights, configs, normalisers,
                     and meta (setting, maze, domains, target goal, layouts, env_args)
    aligned.pt       the model as alignment left it (ours / ours-s), for ``--align-from``
    align_state.pt   while aligning: the training state after the last epoch (removed once aligned.pt
                     is written); rerunning an interrupted run continues from it, or from aligned.pt
    metrics.json     success rates with their episodes, losses per epoch, discriminator accuracy,
                     wall time per phase, throughput, alignment score, latent-space picture info
    videos/          one mp4 per recorded evaluation episode (target domain)
    latent.svg       latent states of both domains in 2-D (t-SNE), lines join corresponding pairs
    report.html      xrobot.report's page, plus the latent picture and the alignment score

Phases: data (collect what is missing, load) -> align (proxy goals, both domains) -> adapt
(source domain, target goal) -> checkpoint -> evaluate (target domain zero-shot; also the source
domain, for reference) -> alignment score (Table 1; settings with a known correspondence) ->
latent picture (optionally beside a lam = 0 twin, Fig. 4 / 7).

Alignment score (paper Sec. 5.3): a state decoder ``phi_x^-1: z -> s_x`` (an MLP) is trained on
the source domain's latents ``z = phi(s_x, source)`` of 80 % of the source's proxy-goal states;
on the other 20 %, each source state's corresponding target state ``s_y`` (the same world state as
the target sees it, ``Setting.corresponding_target_obs``) is encoded by the *target* encoder and
decoded: ``alignment_mse = mean ||phi_x^-1(phi(s_y, target)) - s_x||^2`` over the state's 4
components, in raw units (m, m/s; also reported on normalised states). ``source_recon_mse`` is
the same decoder on ``phi(s_x, source)``: the floor the score is measured against.

Action transfer (not in the paper; same settings): on the source's *target-goal* demo states and
their target-domain counterparts, the adapted policy's action error in each domain against the
expert's (corresponding) action, beside the do-nothing baseline. It separates "the source policy
never learnt the goal" (source error high) from "it did not transfer" (zero-shot error high, near
the do-nothing error), offline and without a rollout. Two more numbers say how the latent actions
line up: their gap between corresponding states (beside their power), and the target decoder's
error when fed the *source* state's latent action (low only when both decoders read a latent
action alike: a shared latent action space, which the method does not enforce).
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from maze.collect import collect, default_demo_path, demos_per_goal, env_args, MazeCollectConfig, SCALES
from maze.experts import default_walker
from maze.envs import DEFAULT_TARGET_GOALS, MazeDomainEnv, cell_of, free_cells, num_tasks, parse_goal
from maze.settings import available_settings, get_maze, get_setting
from xrobot import __version__
from xrobot.errors import XRobotError, bad_choice
from xrobot.report import RunDir, epoch_progress, format_rows

__all__ = ["METHODS", "MazeTransferConfig", "run_maze_transfer", "evaluate_policy_on",
           "evaluate_maze_run", "alignment_score", "action_transfer", "diagnose_maze_run",
           "latent_picture", "summary_rows", "summary_text", "eval_seed"]

METHODS = ("ours", "ours-s", "gama")
SOURCE, TARGET = 0, 1  # domain ids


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
    """Weight of the adversarial term (paper 0.5)."""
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
        if not self.lam >= 0:
            raise XRobotError(f"--lam must be >= 0, got {self.lam}")
        if self.embedding not in ("tsne", "pca"):
            raise bad_choice("embedding", self.embedding, ("tsne", "pca"))
        if self.align_from is not None:
            self._check_alignment()
        if self.out is None:
            self.out = str(Path("runs") / "maze" / (f"{self.setting}_{self.maze}_{self.method}_lam{self.lam:g}"
                                                    f"_goal{self.target_goal}_seed{self.seed}"))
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
                         disc_grad_penalty=self.disc_grad_penalty,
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


# ---- evaluation ---------------------------------------------------------------------------------
def eval_seed(seed: int, domain: str, goal: int, index: int) -> int:
    """Evaluation episode seed; spawn key 1 keeps it apart from the demo seeds (maze.collect)."""
    import zlib

    return int(np.random.SeedSequence([seed, zlib.crc32(domain.encode()), goal, index],
                                      spawn_key=(1,)).generate_state(1)[0])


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

    Returns the robot case's evaluation dict (success_rate, episodes with index/seed/success/
    length/video, seconds); ``num_unstable`` is 0 (the maze has no physics failures)."""
    from tqdm import tqdm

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
    running: dict[int, int] = {}  # env slot -> episode index
    obs = np.zeros((pool, envs[0].domain.agent_def.obs_dim))
    next_ep = 0

    def start(slot: int) -> None:
        nonlocal next_ep
        if next_ep < episodes:
            obs[slot] = envs[slot].reset(goal, seeds[next_ep])
            start_cells[next_ep] = list(envs[slot].start_cell)
            running[slot] = next_ep
            next_ep += 1

    for slot in range(pool):
        start(slot)
    bar = tqdm(total=episodes, desc=f"evaluate {maze}/{domain} goal {goal}", unit="ep",
               disable=not progress, file=sys.stderr)
    while running:
        slots = sorted(running)
        for slot in slots:
            ep = running[slot]
            if ep in frames and envs[slot].t % frame_skip == 0:
                frames[ep].append(envs[slot].render_frame())
        actions = np.asarray(act(obs[slots]), dtype=np.float64).reshape(len(slots), -1)
        for slot, a in zip(slots, actions):
            ep = running[slot]
            obs[slot], success[ep], done = envs[slot].step(a)
            length[ep] = envs[slot].t
            if done:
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
              "unstable": False, "length": int(length[i]), "video": None}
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
            "mean_length": float(length.mean()), "seconds": time.time() - t0, "episodes": eps}


def evaluate_maze_run(run_dir: str | os.PathLike, domain: str | None = None, goal=None,
                      episodes: int = 50, video: int | None = 0, seed: int = 0,
                      progress: bool = True, write: bool = True, device: str = "cpu") -> dict:
    """Evaluate a maze run's checkpoint on ``domain`` (default its target) and ``goal`` (default
    its target goal) from the run directory alone."""
    from xrobot.baselines import load_policy

    run = RunDir(run_dir)
    if not run.checkpoint.exists():
        status = run.read_status().get("state", "no status.json")
        raise XRobotError(f"{str(run.path)!r} has no checkpoint.pt (run status: {status})")
    policy = load_policy(run.checkpoint, device=device)
    meta = policy.meta
    if meta.get("kind") != "maze":
        raise XRobotError(f"{str(run.path)!r} is not a maze run (use `xrobot evaluate`)")
    domain = domain or meta["target"]
    if domain not in meta["domains"]:
        raise bad_choice("domain for this run", domain, list(meta["domains"]))
    goal = meta["target_goal"] if goal is None else parse_goal(meta["maze"], goal)
    d = meta["domains"][domain]
    vdir = (run.videos if not write else run.path / "evaluations" / f"{domain}_goal{goal}_seed{seed}")
    label = f"{meta['setting']} {meta['method']} " if d == TARGET else f"{meta['setting']} source "
    result = evaluate_policy_on(lambda o: policy.act(o, domain=d, task=goal), meta["maze"], domain, goal,
                                episodes, seed, video, vdir, label=label, progress=progress)
    if write:
        out = run.path / "evaluations" / f"{domain}_goal{goal}_seed{seed}.json"
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result, indent=2))
    return result


def diagnose_maze_run(run_dir: str | os.PathLike, write: bool = True) -> dict:
    """:func:`action_transfer` of a finished run, from its directory and its demo files (the
    source's target-goal demos it was adapted on); written to ``action_transfer.json`` there."""
    from xrobot.baselines import load_policy
    from xrobot.data.dataset import load_demo_arrays

    run = RunDir(run_dir)
    if not run.checkpoint.exists():
        status = run.read_status().get("state", "no status.json")
        raise XRobotError(f"{str(run.path)!r} has no checkpoint.pt (run status: {status})")
    policy = load_policy(run.checkpoint)
    meta = policy.meta
    if meta.get("kind") != "maze":
        raise XRobotError(f"{str(run.path)!r} is not a maze run")
    if meta["method"] == "gama":
        raise XRobotError(f"{str(run.path)!r} is a GAMA run: it has no latent action to diagnose; "
                          f"valid methods: {', '.join(m for m in METHODS if m != 'gama')}")
    s = get_setting(meta["setting"])
    if not s.correspondence:
        known = [k for k in available_settings() if get_setting(k).correspondence]
        raise XRobotError(f"setting {s.key} ({s.title}) has no known state correspondence to diagnose; "
                          f"valid settings: {', '.join(known)}")
    tc = meta["transfer_config"]
    path = default_demo_path(meta["maze"], s.source, tc["data_dir"])
    if not path.exists():
        raise XRobotError(f"{str(path)!r} (the run's source demos) does not exist; collect it with "
                          f"`xrobot maze collect --domain {s.source} --maze {meta['maze']}`")
    demos = load_demo_arrays(path, tasks=[meta["target_goal"]], max_demos_per_task=tc["demos"])
    out = action_transfer(policy.model, policy.normalizers, s.key, demos.states, demos.actions,
                          meta["target_goal"])
    if write:
        (run.path / "action_transfer.json").write_text(json.dumps(out, indent=2))
    return out


# ---- alignment score and latent picture ------------------------------------------------------------
def _encode(model, states: np.ndarray, norm, domain: int) -> np.ndarray:
    import torch

    with torch.no_grad():
        s = torch.from_numpy(np.ascontiguousarray(norm.normalize(states))).to(model.device)
        return model.encode(s, domain).cpu().numpy()


def alignment_score(model, normalizers, setting: str, source_states: np.ndarray, seed: int = 0,
                    steps: int = 1000, batch: int = 256, hidden: int = 256, max_states: int = 20000) -> dict:
    """Table 1's score for a trained model (see the module docstring). ``source_states`` are raw
    source-domain states; their target counterparts come from the setting's correspondence."""
    import torch
    from torch import nn

    s = get_setting(setting)
    rng = np.random.default_rng(seed)
    states = np.asarray(source_states, dtype=np.float32)
    if len(states) > max_states:
        states = states[rng.choice(len(states), max_states, replace=False)]
    perm = rng.permutation(len(states))
    n_train = int(0.8 * len(states))
    train, test = states[perm[:n_train]], states[perm[n_train:]]
    target_test = s.corresponding_target_obs(test).astype(np.float32)
    was_training = model.training
    model.eval()
    z_train = torch.from_numpy(_encode(model, train, normalizers[SOURCE], SOURCE))
    z_src = torch.from_numpy(_encode(model, test, normalizers[SOURCE], SOURCE))
    z_tgt = torch.from_numpy(_encode(model, target_test, normalizers[TARGET], TARGET))
    norm = normalizers[SOURCE]
    y_train = torch.from_numpy(norm.normalize(train))
    torch.manual_seed(seed)
    dec = nn.Sequential(nn.Linear(z_train.shape[1], hidden), nn.ReLU(), nn.Linear(hidden, hidden),
                        nn.ReLU(), nn.Linear(hidden, states.shape[1]))
    opt = torch.optim.Adam(dec.parameters(), lr=1e-3)
    t0 = time.time()
    for _ in range(steps):
        i = torch.from_numpy(rng.integers(0, len(z_train), batch))
        loss = ((dec(z_train[i]) - y_train[i]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        pred_from_tgt = norm.denormalize(dec(z_tgt).numpy())
        pred_from_src = norm.denormalize(dec(z_src).numpy())
    model.train(was_training)
    mse = lambda a, b: float(np.mean((a - b) ** 2))
    nmse = lambda a, b: float(np.mean(((a - b) / norm.std) ** 2))
    # a baseline that ignores the latent: always predict the mean source state
    mean_pred = np.broadcast_to(train.mean(0), test.shape)
    return {"alignment_mse": mse(pred_from_tgt, test), "alignment_mse_normalized": nmse(pred_from_tgt, test),
            "source_recon_mse": mse(pred_from_src, test),
            "source_recon_mse_normalized": nmse(pred_from_src, test),
            "mean_predictor_mse": mse(mean_pred, test),
            "per_component_mse": np.mean((pred_from_tgt - test) ** 2, axis=0).tolist(),
            "latent_pair_distance": float(np.mean(np.linalg.norm(z_tgt.numpy() - z_src.numpy(), axis=1))),
            "latent_random_pair_distance": float(np.mean(np.linalg.norm(
                z_tgt.numpy() - z_src.numpy()[rng.permutation(len(z_src))], axis=1))),
            "train_states": int(n_train), "test_states": int(len(test)), "decoder_steps": steps,
            "seconds": time.time() - t0}


def action_transfer(model, normalizers, setting: str, source_states: np.ndarray,
                    source_actions: np.ndarray, task: int) -> dict:
    """Action errors of an adapted :class:`xrobot.align.LatentPolicyModel` on ``task`` (see the
    module docstring); all MSEs in the env's action units ([-1, 1] per component).

    Returns ``source_action_mse`` (source domain, its own expert actions), ``zero_shot_action_mse``
    (target domain, corresponding states and actions), ``cross_decoded_action_mse`` (the target
    decoder on the source state's latent action), ``zero_action_mse`` (the do-nothing
    baseline, ``mean ||a_y||^2``), ``latent_action_gap`` (``mean ||a_z(s_x) - a_z(s_y)||^2``)
    beside ``latent_action_power`` (``mean ||a_z(s_x)||^2``), and ``states``.
    """
    import torch

    s = get_setting(setting)
    states = np.asarray(source_states, dtype=np.float32)
    actions = np.asarray(source_actions, dtype=np.float32)
    tgt_states = s.corresponding_target_obs(states).astype(np.float32)
    tgt_actions = s.corresponding_target_action(actions).astype(np.float32)
    was_training = model.training
    model.eval()
    as_tensor = lambda x, d: torch.from_numpy(np.ascontiguousarray(normalizers[d].normalize(x))).to(model.device)
    with torch.no_grad():
        x_src, x_tgt = as_tensor(states, SOURCE), as_tensor(tgt_states, TARGET)
        az_src = model.policy(model.encode(x_src, SOURCE), task)
        az_tgt = model.policy(model.encode(x_tgt, TARGET), task)
        decoded = {"source": (model.decode(az_src, SOURCE, x_src), actions),
                   "zero_shot": (model.decode(az_tgt, TARGET, x_tgt), tgt_actions),
                   "cross_decoded": (model.decode(az_src, TARGET, x_tgt), tgt_actions)}
        out = {f"{k}_action_mse": float(np.mean((a.cpu().numpy() - want) ** 2))
               for k, (a, want) in decoded.items()}
        out["latent_action_gap"] = float((az_src - az_tgt).pow(2).sum(-1).mean())
        out["latent_action_power"] = float(az_src.pow(2).sum(-1).mean())
    model.train(was_training)
    out["zero_action_mse"] = float(np.mean(tgt_actions ** 2))
    out["states"] = int(len(states))
    return out


def latent_picture(models: list[tuple[str, object]], normalizers, setting: str, source_states: np.ndarray,
                   target_states: np.ndarray, points: int = 200, lines: int = 20, seed: int = 0,
                   method: str = "tsne") -> tuple[str, dict]:
    """SVG of latent states of both domains, one panel per (title, model).

    With a known correspondence (O, OA) the target points are the counterparts of the sampled
    source states and ``lines`` pairs are joined (Fig. 4 / 7); otherwise both domains' states are
    sampled from their own data and no lines are drawn (as for Maze-MR in Fig. 7)."""
    from maze.analysis import embed, svg_scatter

    s = get_setting(setting)
    rng = np.random.default_rng(seed)
    src = np.asarray(source_states, np.float32)[rng.choice(len(source_states), points, replace=False)]
    if s.correspondence:
        tgt = s.corresponding_target_obs(src).astype(np.float32)
        pairs = [(i, points + i) for i in rng.choice(points, min(lines, points), replace=False)]
    else:
        tgt = np.asarray(target_states, np.float32)[rng.choice(len(target_states), points, replace=False)]
        pairs = []
    panels, info = [], {"points_per_domain": points, "lines": len(pairs), "embedding": method, "panels": []}
    for title, model in models:
        z = np.concatenate([_encode(model, src, normalizers[SOURCE], SOURCE),
                            _encode(model, tgt, normalizers[TARGET], TARGET)])
        y = embed(z, method, seed)
        panels.append({"title": title, "pairs": pairs,
                       "groups": [(f"source ({s.source})", "#1f77b4", y[:points]),
                                  (f"target ({s.target})", "#d62728", y[points:])]})
        entry = {"title": title}
        if pairs:
            d_pair = np.mean([np.linalg.norm(y[i] - y[j]) for i, j in pairs])
            d_any = np.mean(np.linalg.norm(y[:points] - y[points:][rng.permutation(points)], axis=1))
            entry["embedded_pair_over_random_distance"] = float(d_pair / d_any)
        info["panels"].append(entry)
    return svg_scatter(panels), info


# ---- the run ---------------------------------------------------------------------------------------
def run_maze_transfer(cfg: MazeTransferConfig) -> dict:
    """One maze transfer end to end; returns the metrics written to ``metrics.json``."""
    import torch

    cfg.validate()
    threads = torch.get_num_threads()
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    try:
        return _run(cfg)
    finally:
        torch.set_num_threads(threads)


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
            ("method", cfg.get("method")), ("lambda", cfg.get("lam")),
            ("target goal", f"{goal} {cell}"), ("seed", cfg.get("seed")),
            ("demos per goal per domain", cfg.get("demos"))]
    if ev:
        rows.append(("zero-shot success rate (target)",
                     f"{ev['success_rate']:.3f} ({sum(e['success'] for e in ev['episodes'])}/{ev['num_episodes']} "
                     f"episodes, mean {ev['mean_length']:.0f} steps)"))
    if "source_success_rate" in metrics:
        rows.append(("success rate on the source domain", f"{metrics['source_success_rate']:.3f}"))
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
    for name in ("data", "align", "adapt", "evaluate", "align_no_adv", "alignment_score", "latent_picture"):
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
