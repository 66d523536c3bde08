"""What a trained model's latent space does with a setting's known state correspondence: the
alignment score (the paper's Table 1), action transfer, and the latent picture (Fig. 4 / 7).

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

import os
import time
from dataclasses import dataclass

import numpy as np

from maze.collect import default_demo_path
from maze.settings import SOURCE, TARGET, available_settings, get_setting
from xrobot.errors import XRobotError
from xrobot.core.probe import fit_latent_probe
from xrobot.report.rundir import RunDirArgument, RunsTableOptions
from xrobot.report import RunDir
from xrobot.safeio import read_json, write_json

__all__ = ["alignment_score", "action_transfer", "latent_picture", "diagnose_maze_run", "MazeDiagnoseConfig",
           "ProxyCheckConfig", "proxy_check_table"]


def _encode(model, states: np.ndarray, norm, domain: int) -> np.ndarray:
    import torch

    with torch.no_grad():
        s = torch.from_numpy(np.ascontiguousarray(norm.normalize(states))).to(model.device)
        return model.encode(s, domain).cpu().numpy()


def alignment_score(model, normalizers, setting: str, source_states: np.ndarray, seed: int = 0,
                    steps: int = 1000, batch: int = 256, hidden: int = 256, max_states: int = 20000) -> dict:
    """Table 1's score for a trained model (see the module docstring). ``source_states`` are raw
    source-domain states; their target counterparts come from the setting's correspondence."""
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
    z_train = _encode(model, train, normalizers[SOURCE], SOURCE)
    z_src = _encode(model, test, normalizers[SOURCE], SOURCE)
    z_tgt = _encode(model, target_test, normalizers[TARGET], TARGET)
    norm = normalizers[SOURCE]
    t0 = time.time()
    decode = fit_latent_probe(z_train, norm.normalize(train), rng, seed=seed, steps=steps, batch=batch,
                              hidden=hidden)
    pred_from_tgt = norm.denormalize(decode(z_tgt))
    pred_from_src = norm.denormalize(decode(z_src))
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
            "latent_pair_distance": float(np.mean(np.linalg.norm(z_tgt - z_src, axis=1))),
            "latent_random_pair_distance": float(np.mean(np.linalg.norm(
                z_tgt - z_src[rng.permutation(len(z_src))], axis=1))),
            "train_states": int(n_train), "test_states": int(len(test)), "decoder_steps": steps,
            "seconds": time.time() - t0}


def action_transfer(model, normalizers, setting: str, source_states: np.ndarray,
                    source_actions: np.ndarray, task: int) -> dict:
    """Action errors of an adapted :class:`xrobot.methods.latent.LatentPolicyModel` on ``task`` (see the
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


@dataclass(kw_only=True)
class MazeDiagnoseConfig(RunDirArgument):
    """Options of ``xrobot maze diagnose`` (:func:`diagnose_maze_run`): a finished ours / ours-s run
    of setting O or OA."""


def diagnose_maze_run(run_dir: str | os.PathLike, write: bool = True) -> dict:
    """:func:`action_transfer` of a finished run, from its directory and its demo files (the
    source's target-goal demos it was adapted on); written to ``action_transfer.json`` there."""
    from xrobot.data.dataset import load_demo_arrays
    from xrobot.methods import policy_from_run
    from xrobot.methods.latent.method_latent import LatentMethod

    run = RunDir(run_dir)
    policy = policy_from_run(run.path)
    meta = policy.meta
    if meta.get("kind") != "maze":
        raise XRobotError(f"{str(run.path)!r} is not a maze run")
    if meta["method"] not in LatentMethod.names:
        raise XRobotError(f"{str(run.path)!r} is a {meta['method'].upper()} run: it has no latent action to "
                          f"diagnose; valid methods: {', '.join(LatentMethod.names)}")
    s = get_setting(meta["setting"])
    if not s.correspondence:
        known = [k for k in available_settings() if get_setting(k).correspondence]
        raise XRobotError(f"setting {s.key} ({s.title}) has no known state correspondence to diagnose; "
                          f"valid settings: {', '.join(known)}")
    tc = meta["transfer_config"]
    path = default_demo_path(meta["maze"], s.source, tc["data_dir"], tc.get("expert_noise"))
    if not path.exists():
        raise XRobotError(f"{str(path)!r} (the run's source demos) does not exist; collect it with "
                          f"`xrobot maze collect --domain {s.source} --maze {meta['maze']}`")
    demos = load_demo_arrays(path, tasks=[meta["target_goal"]], max_demos_per_task=tc["demos"])
    out = action_transfer(policy.model, policy.normalizers, s.key, demos.states, demos.actions,
                          meta["target_goal"])
    if write:
        write_json(run.path / "action_transfer.json", out)
    return out


@dataclass(kw_only=True)
class ProxyCheckConfig(RunsTableOptions):
    """Options of ``xrobot maze proxy-check`` (:func:`proxy_check_table` of finished ours / ours-s runs)."""

    goals: int = 3
    """Proxy goals per run."""
    episodes: int = 30
    """Episodes per goal and domain."""


def proxy_check_table(runs: list[str | os.PathLike], goals: int = 3, episodes: int = 30) -> str:
    """Markdown: the proxy check of finished ``ours`` / ``ours-s`` runs, older ones included (the
    model as alignment left it, ``aligned.pt``, on ``goals`` proxy goals spread over the proxy ids,
    ``episodes`` per goal and domain, in both domains), beside each run's zero-shot success."""
    from pathlib import Path

    from maze.envs import num_tasks
    from maze.evaluate import evaluate_maze_run, spread_goals

    paths = [Path(r) for r in runs]
    bad = [str(r) for r in paths if not (r / "aligned.pt").is_file() or not (r / "metrics.json").is_file()]
    if bad:
        raise XRobotError(f"not a finished ours / ours-s maze run (no aligned.pt or metrics.json): {', '.join(bad)}")
    if goals < 1 or episodes < 1:
        raise XRobotError(f"--goals and --episodes must be >= 1, got {goals} and {episodes}")
    lines = ["| run | proxy goals | source: success per goal | source mean | target: success per goal "
             "| target mean | zero-shot, target goal |", "|---|---|---|---|---|---|---|"]
    for run in paths:
        m = read_json(run / "metrics.json", what="metrics.json")
        cfg = m["config"]
        picked = spread_goals([k for k in range(num_tasks(cfg["maze"])) if k != cfg["target_goal"]], goals)
        cells = []
        for domain in (m["setting"]["source"]["name"], m["setting"]["target"]["name"]):
            rates = [evaluate_maze_run(run, domain=domain, goal=g, episodes=episodes, seed=cfg["seed"],
                                       progress=False, aligned=True)["success_rate"] for g in picked]
            cells.append(" / ".join(f"{r:.2f}" for r in rates) + f" | **{sum(rates) / len(rates):.2f}**")
        lines.append(f"| {run} | {', '.join(map(str, picked))} | {cells[0]} | {cells[1]} | "
                     f"{m.get('success_rate', float('nan')):.2f} |")
    return "\n".join(lines) + "\n"
