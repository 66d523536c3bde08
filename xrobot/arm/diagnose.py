"""Offline diagnosis of a robot transfer run: where its latent space puts the target robot's
gripper, and how its actions on the target task differ from the expert's.

Robots have no exact state correspondence (unlike the maze's O and OA settings), but both see the
gripper's world position (``robot0_eef_pos``) and the cube sits at the same place for both. So the
robot analogue of the paper's alignment score (Table 1) reads positions out of the latent space:

- **Gripper belief.** A probe (a small MLP, :func:`fit_latent_probe`) is fit on the source robot's
  latents ``z = phi(s, source)`` to predict the source gripper's position. Read on the *target*
  robot's latents, it says where, in the source robot's terms, the common policy believes the
  target gripper is. Its error per axis (bias and RMSE, cm) against the target gripper's true
  position measures the alignment. The same probe on held-out source episodes is the floor.
- **Action error.** On each robot's expert demonstrations of the target task, the adapted policy's
  action minus the expert's action, per action component (bias and RMSE, in the env's [-1, 1]
  units), beside the do-nothing RMSE.

Both are reported over all states and over states with the gripper within :data:`NEAR_CUBE` of the
cube, where a centimetre decides the grasp. The target robot's target-task demos are used here
only: training never sees them (zero-shot), and the diagnosis skips them when the file lacks them.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np

from xrobot.data.dataset import DemoArrays
from xrobot.arm.envs.layout import ANCHOR_KEY, OBJECT_KEYS
from xrobot.core.probe import fit_latent_probe
from xrobot.errors import XRobotError
from xrobot.report.rundir import RunDirsArgument
from xrobot.safeio import write_json

__all__ = ["DiagnoseConfig", "NEAR_CUBE", "fit_latent_probe", "gripper_belief", "action_error", "diagnose_run",
           "summary_row", "DIAGNOSIS_FILE"]

NEAR_CUBE = 0.05
"""Gripper-to-cube distance (m) below which a state counts as "near the cube": the last few
control steps of the approach and the grasp itself."""

DIAGNOSIS_FILE = "diagnosis.json"

EEF_KEY = ANCHOR_KEY
CUBE_OFFSET_KEY = OBJECT_KEYS[2]


def _encode(policy, states: np.ndarray, domain: int) -> np.ndarray:
    import torch

    s = policy.normalizers[domain].normalize(states[:, :policy.state_dims[domain]])
    with torch.no_grad():
        return policy.model.encode(torch.from_numpy(np.ascontiguousarray(s)).to(policy.device),
                                   domain).cpu().numpy()


def _columns(arrays: DemoArrays, key: str) -> np.ndarray:
    slices = arrays.layout.slices()
    if key not in slices:
        raise XRobotError(f"the {arrays.robot} demos have no {key!r}; their state keys: {list(slices)}")
    return arrays.states[:, slices[key]]


def _near_cube(arrays: DemoArrays) -> np.ndarray:
    return np.linalg.norm(_columns(arrays, CUBE_OFFSET_KEY), axis=1) < NEAR_CUBE


def _error_stats(err: np.ndarray, scale: float = 1.0, digits: int = 4) -> dict:
    """Bias (mean) and RMSE per component of ``err`` rows, times ``scale``."""
    if len(err) == 0:
        return {"states": 0, "bias": None, "rmse": None}
    err = np.asarray(err, dtype=np.float64)  # float32 rounds to 0.2470999956...
    return {"states": int(len(err)),
            "bias": np.round(scale * err.mean(0), digits).tolist(),
            "rmse": np.round(scale * np.sqrt((err ** 2).mean(0)), digits).tolist()}


def _by_region(err: np.ndarray, near: np.ndarray, scale: float = 1.0) -> dict:
    return {"all": _error_stats(err, scale), "near_cube": _error_stats(err[near], scale)}


def _episode_mask(arrays: DemoArrays, episodes: np.ndarray) -> np.ndarray:
    """Row mask of the given episode indices."""
    ends = np.append(arrays.episode_starts[1:], len(arrays))
    ep_of_row = np.repeat(np.arange(arrays.num_episodes), ends - arrays.episode_starts)
    return np.isin(ep_of_row, episodes)


def gripper_belief(policy, source: DemoArrays, target: DemoArrays, seed: int = 0,
                   steps: int = 2000, held_out: float = 0.2) -> dict:
    """The gripper-belief probe of the module docstring, per task and robot.

    ``source`` and ``target`` are the two robots' demos loaded with the cube's state
    (``object_state=True``). The probe is fit on the source's episodes but a held-out
    ``held_out`` fraction, which give the source rows; the target's rows use all its episodes.
    Returns ``{"probe": ..., robot: {str(task): {"all" | "near_cube": {"bias", "rmse"} in cm}}}``.
    """
    meta = policy.meta
    rng = np.random.default_rng(seed)
    dom = meta["domains"]
    if source.num_episodes < 2:  # the probe is fit on some source episodes and tested on the others
        raise XRobotError(f"the gripper-belief probe needs at least 2 {source.robot} demos, got "
                          f"{source.num_episodes}; pass a larger --demos or collect more")
    episodes = rng.permutation(source.num_episodes)
    n_test = max(1, int(held_out * source.num_episodes))
    test_rows = _episode_mask(source, episodes[:n_test])
    z_src = _encode(policy, source.states, dom[source.robot])
    eef_src = _columns(source, EEF_KEY)
    mean, std = eef_src[~test_rows].mean(0), eef_src[~test_rows].std(0) + 1e-6
    t0 = time.time()
    probe = fit_latent_probe(z_src[~test_rows], (eef_src[~test_rows] - mean) / std, rng, seed=seed,
                             steps=steps)
    believe = lambda z: probe(z) * std + mean
    out: dict = {"probe": {"fit_states": int((~test_rows).sum()), "steps": steps,
                           "seconds": round(time.time() - t0, 2)}}
    z_tgt = _encode(policy, target.states, dom[target.robot])
    for arrays, z, rows in ((source, z_src, test_rows), (target, z_tgt, np.ones(len(target), bool))):
        err = believe(z) - _columns(arrays, EEF_KEY)
        near = _near_cube(arrays)
        per_task = {}
        for k in np.unique(arrays.tasks):
            m = rows & (arrays.tasks == k)
            per_task[str(int(k))] = _by_region(err[m], near[m], scale=100.0)
        out[arrays.robot] = per_task
    return out


def action_error(policy, arrays: DemoArrays, task: int) -> dict:
    """The adapted policy's action error on ``arrays``' demos of ``task`` (its own robot's
    domain): bias and RMSE per action component, and the do-nothing RMSE, over all states and
    near the cube."""
    m = arrays.tasks == task
    if not m.any():
        return {"all": _error_stats(np.zeros((0, 1))), "near_cube": _error_stats(np.zeros((0, 1)))}
    domain = policy.meta["domains"][arrays.robot]
    states = arrays.states[m][:, :policy.state_dims[domain]]
    expert = arrays.actions[m]
    err = policy.act(states, domain, task) - expert
    near = _near_cube(arrays)[m]
    out = _by_region(err, near)
    expert = expert.astype(np.float64)
    out["all"]["zero_rmse"] = np.round(np.sqrt((expert ** 2).mean(0)), 4).tolist()
    out["near_cube"]["zero_rmse"] = (np.round(np.sqrt((expert[near] ** 2).mean(0)), 4).tolist()
                                     if near.any() else None)
    return out


@dataclass(kw_only=True)
class DiagnoseConfig(RunDirsArgument):
    """Options of ``xrobot diagnose`` (:func:`diagnose_run` of each run)."""
    demos: int = 100
    """Demos per task and robot to read."""
    steps: int = 2000
    """Probe training steps."""
    data_dir: str | None = None
    """Demo files' directory (default: the run's)."""
    seed: int = 0
    """Seed of the probe's held-out episodes and of its training."""


def diagnose_run(run_dir: str | os.PathLike, demos: int = 100, seed: int = 0, steps: int = 2000,
                 data_dir: str | None = None, write: bool = True) -> dict:
    """:func:`gripper_belief` and :func:`action_error` of a finished robot run, from its
    directory and the robots' demo files (at most ``demos`` per task; ``data_dir`` defaults to
    the run's own); written to ``diagnosis.json`` there."""
    from xrobot.core.runtime import torch_threads
    from xrobot.data.dataset import load_demo_arrays
    from xrobot.arm.collect import default_demo_path
    from xrobot.arm.envs.layout import StateLayout
    from xrobot.report import RunDir

    if demos < 1:
        raise XRobotError(f"--demos must be >= 1, got {demos}")
    if steps < 1:  # an untrained probe would report its random init as the alignment
        raise XRobotError(f"--steps must be >= 1, got {steps}")
    if seed < 0:
        raise XRobotError(f"--seed must be >= 0, got {seed}")
    from xrobot.methods import policy_from_run
    from xrobot.methods.latent.method_latent import LatentMethod

    run = RunDir(run_dir)
    policy = policy_from_run(run.path)
    meta = policy.meta
    if meta.get("kind") == "maze":
        raise XRobotError(f"{str(run.path)!r} is a maze run; diagnose it with `xrobot maze diagnose`")
    tc = meta["transfer_config"]
    if tc["method"] not in LatentMethod.names:
        raise XRobotError(f"{str(run.path)!r} is a {tc['method'].upper()} run: it has no shared latent space to "
                          f"diagnose; valid methods: {', '.join(LatentMethod.names)}")
    root = data_dir if data_dir is not None else tc["data_dir"]
    arrays = {}
    for robot in (meta["src"], meta["tgt"]):
        path = default_demo_path(robot, meta["controller"], root)
        if not path.exists():
            raise XRobotError(f"{str(path)!r} ({robot}'s demos) does not exist; collect it with "
                              f"`xrobot collect --robot {robot}` or pass --data-dir")
        arrays[robot] = load_demo_arrays(path, max_demos_per_task=demos, object_state=True)
        if (arrays[robot].robot, arrays[robot].controller) != (robot, meta["controller"]):
            raise XRobotError(f"{str(path)!r} holds {arrays[robot].robot} / {arrays[robot].controller} demos, not "
                              f"{robot} / {meta['controller']} (the run's {'source' if robot == meta['src'] else 'target'})")
        want = StateLayout.from_json(meta["state_layouts"][robot]).keys
        if arrays[robot].layout.keys[:len(want)] != want:
            raise XRobotError(f"{str(path)!r}'s state keys {arrays[robot].layout.keys} do not begin with "
                              f"the run's {want}")
    task = meta["target_task"]
    t0 = time.time()
    with torch_threads(1):
        belief = gripper_belief(policy, arrays[meta["src"]], arrays[meta["tgt"]], seed=seed, steps=steps)
        actions = {robot: action_error(policy, a, task) for robot, a in arrays.items()}
    out = {"run": str(run.path), "src": meta["src"], "tgt": meta["tgt"], "target_task": task,
           "near_cube_m": NEAR_CUBE, "demos_per_task": demos, "gripper_belief_cm": belief,
           "action_error": actions, "seconds": round(time.time() - t0, 1)}
    if write:
        write_json(run.path / DIAGNOSIS_FILE, out)
    return out


def summary_row(diagnosis: dict, success_rate: float | None = None) -> dict:
    """The numbers that decide a grasp, from one :func:`diagnose_run` result: on the target task,
    near the cube, the target gripper's belief bias and RMSE (cm, x y z) beside the source's
    floor, and the target robot's action bias in its first three action components (the
    world-frame x y z under OSC control, the first three joints under joint control)."""
    task, belief = diagnosis["target_task"], diagnosis["gripper_belief_cm"]
    near = lambda robot: belief[robot].get(str(task), {}).get("near_cube", {})
    src, tgt = near(diagnosis["src"]), near(diagnosis["tgt"])
    act = diagnosis["action_error"][diagnosis["tgt"]]["near_cube"]
    return {"run": diagnosis["run"], "success_rate": success_rate,
            "target_belief_bias_cm": tgt.get("bias"), "target_belief_rmse_cm": tgt.get("rmse"),
            "source_belief_rmse_cm": src.get("rmse"),
            "target_action_bias": act["bias"][:3] if act.get("bias") else None}
