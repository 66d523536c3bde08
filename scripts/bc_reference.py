#!/usr/bin/env python
"""Plain behavioural cloning on one robot's (or maze domain's) demos, evaluated on that robot: the
reference that tells whether a transfer is limited by imitation or by alignment.

The network is the method's (``xrobot.methods.latent.LatentPolicyModel`` with one domain: encoder, common
policy and decoder, ``ours-s`` by default) trained with lambda = 0 on the chosen tasks only -- the
best the method's architecture does when there is nothing to transfer. Compare its success with
``xrobot transfer``'s "success on the source robot" (``--source-episodes``), which is the same
network after alignment on proxy tasks and adaptation with a frozen encoder and decoder.

    python scripts/bc_reference.py --robot Sawyer --task 4 --demos 150 --steps 8000 --episodes 20

Maze mode (``--maze``): ``--robot`` names a maze domain (``maze.settings``), tasks are goals, and
``--train-tasks`` lets the model learn several goals at once as the alignment phase does (e.g. the
ant's proxy goals of target goal 4, evaluated on proxy goal 0):

    python scripts/bc_reference.py --maze umaze --robot ant --task 0 --train-tasks 0,1,2,3,5,6 \
        --preset maze-mr --width 256 --steps 15000 --lr 3e-4 --episodes 20

Joint-control probes (robot mode; every option defaults to the plain BC above, and each changes one
thing, so one run measures one candidate against the default; docs/results-joint-imitation.md):

* ``--balanced``: task-balanced batches (every task's rows repeated to the largest task's count);
* ``--extra-obs cube_rel,grip_cmd,cube_xy``: features appended to the state: the cube relative to
  the grip site, the last gripper command, the task's cube position on the table;
* ``--task-input none``: the policy's task one-hot is held at 0 (use with ``--extra-obs cube_xy``,
  which gives the task as coordinates instead);
* ``--actions absolute``: the network predicts the controller's absolute joint goal
  ``q + output_max * a`` (scaled to [-1, 1]) instead of the delta ``a``;
* ``--chunk H [--ensemble-m M]``: predict the next H actions, executed with ACT's temporal
  ensembling (weights ``exp(-M i)``, i = 0 for the oldest prediction);
* ``--layers E,P,D``, ``--width``, ``--lr``, ``--steps``, ``--demos``: capacity and training;
* ``--eval-tasks 0,4``: evaluate one trained network on several tasks (one row per task), with the
  episodes' outcomes (success / missed / no_grasp / not_lifted / unstable);
* ``--horizon``: the evaluation's episode step limit.

    python scripts/bc_reference.py --robot Sawyer --controller joint --data-dir D --demos 100 \
        --train-tasks 0-8 --eval-tasks 0,4 --steps 8000 --episodes 20 --balanced
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")


def _task_list(spec: str) -> list[int]:
    """``"0-8"``, ``"0,4,8"`` or ``"0-2,7"`` as sorted unique ints (robot tasks or maze goals)."""
    out: set[int] = set()
    for part in spec.split(","):
        lo, _, hi = part.strip().partition("-")
        try:
            out.update(range(int(lo), int(hi or lo) + 1))
        except ValueError:
            print(f"bc_reference.py: error: bad --train-tasks {spec!r}; use ids as '0-8', '0,4,8' or '0-2,7'",
                  file=sys.stderr)
            raise SystemExit(2) from None
    return sorted(out)


#: Extra state features of ``--extra-obs``.
EXTRA_OBS = ("cube_rel", "grip_cmd", "cube_xy")
#: JOINT_POSITION's ``output_max`` (robosuite's default part config): an action of 1 sets the
#: controller's goal this many radians from the measured joint position.
JOINT_OUTPUT_MAX = 0.05


def balanced_rows(tasks, rng):
    """Row indices in which every task appears as often as the largest one (its rows repeated
    whole, the remainder drawn without replacement): a uniform batch is then task-balanced."""
    import numpy as np

    groups = [np.flatnonzero(tasks == k) for k in np.unique(tasks)]
    n = max(len(g) for g in groups)
    out = []
    for g in groups:
        reps, rest = divmod(n, len(g))
        out += [np.tile(g, reps), rng.choice(g, rest, replace=False)]
    return np.concatenate(out)


def episode_ends(starts, n):
    """One past the last row of each episode, given its first rows ``starts`` of ``n`` rows."""
    import numpy as np

    return np.append(np.asarray(starts[1:]), n)


def previous_grip(actions, starts):
    """Each row's previous gripper command (the last action component), -1 (open) at an
    episode's first step: what the gripper was last told, which the finger positions lag."""
    import numpy as np

    prev = np.empty(len(actions), dtype=np.float32)
    prev[1:] = actions[:-1, -1]
    prev[np.asarray(starts)] = -1.0
    return prev


def chunk_actions(actions, starts, horizon):
    """``[N, H * A]``: at each row the next H actions of its episode, the episode's last action
    repeating past its end (the expert holds its final command)."""
    import numpy as np

    n, a = actions.shape
    out = np.empty((n, horizon, a), dtype=actions.dtype)
    for lo, hi in zip(starts, episode_ends(starts, n)):
        for i in range(horizon):
            idx = np.minimum(np.arange(lo, hi) + i, hi - 1)
            out[lo:hi, i] = actions[idx]
    return out.reshape(n, horizon * a)


class TemporalEnsemble:
    """ACT's temporal ensembling of action chunks: at step t, average every stored chunk's
    prediction for t, weighted ``exp(-m * i)`` with i = 0 for the oldest (m = 0: a plain mean)."""

    def __init__(self, horizon: int, m: float):
        self.horizon, self.m = horizon, m
        self.reset()

    def reset(self) -> None:
        self.chunks: list = []  # (step the chunk was predicted at, [H, A])

    def step(self, t: int, chunk):
        import numpy as np

        self.chunks = [(t0, c) for t0, c in self.chunks if t - t0 < self.horizon] + [(t, chunk)]
        preds = np.stack([c[t - t0] for t0, c in self.chunks])  # oldest first
        w = np.exp(-self.m * np.arange(len(preds)))
        return (w[:, None] * preds).sum(0) / w.sum()


def joint_positions(states, n_joints):
    """Joint angles from the state's ``joint_pos_cos | joint_pos_sin`` blocks (its first 2n columns)."""
    import numpy as np

    return np.arctan2(states[..., n_joints:2 * n_joints], states[..., :n_joints])


def small_action_weights(actions, floor: float):
    """Per-sample loss weights ``1 / max(max_j |a_arm_j|, floor)``, scaled to mean 1: the joint
    expert saturates (max |a| = 1) on most steps and moves in small corrections only near its
    waypoints, where a mean squared error of the network's size hides the correction."""
    import numpy as np

    w = 1.0 / np.maximum(np.abs(actions[:, :-1]).max(1), floor)
    return (w / w.mean()).astype(np.float32)


def plain_bc(model, data, steps: int, batch_size: int, lr: float, seed: int, weights=None) -> dict:
    """Behavioural cloning alone: the loss and optimiser of ``xrobot.methods.latent.align`` at lambda = 0
    (mean squared error, fused Adam, batches drawn without replacement pass after pass), without
    the discriminator it trains beside (which at lambda = 0 never reaches the model): the same
    objective with less work per step. Returns ``align``-style history lists."""
    import numpy as np
    import torch

    from xrobot.methods.latent.losses import bc_loss
    from xrobot.core.runtime import seed_everything
    from xrobot.core.sampling import IndexStream

    seed_everything(seed)
    stream = IndexStream(len(data), batch_size, np.random.default_rng(seed))
    s, act, k = (torch.from_numpy(x) for x in (data.states, data.actions, data.tasks))
    w = None if weights is None else torch.from_numpy(weights)
    params = [p for name in ("encoder", "policy", "decoder") for p in model.component(name).parameters()]
    opt = torch.optim.Adam(params, lr=lr, fused=True)
    model.train()
    losses = []
    for _ in range(steps):
        i = torch.from_numpy(stream.next())
        if w is None:
            loss = bc_loss(model(s[i], 0, k[i]), act[i])
        else:
            loss = (w[i, None] * (model(s[i], 0, k[i]) - act[i]).square()).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses.append(loss.detach())
    tail = torch.stack(losses[-max(1, steps // 20):]).mean().item()  # the last 5% of steps
    return {"steps": [steps], "bc_loss": [tail]}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--robot", default="Sawyer", help="robot, or maze domain with --maze")
    p.add_argument("--maze", default=None, help="maze mode: umaze or medium (data from --data-dir, "
                   "default data/maze)")
    p.add_argument("--task", type=int, default=4, help="the task (goal) evaluated")
    p.add_argument("--train-tasks", default=None, help="tasks trained on, e.g. 0-8 or 0,4,8 "
                   "(default: --task only)")
    p.add_argument("--demos", type=int, default=None, help="demos per task (default: robot 150, "
                   "maze all in the file)")
    p.add_argument("--method", default="ours-s", help="architecture: ours or ours-s")
    p.add_argument("--preset", default="paper", help="xrobot.methods.latent preset: paper, maze-d, maze-mr")
    p.add_argument("--width", type=int, default=None, help="hidden width and latent size "
                   "(default: the preset's)")
    p.add_argument("--batch-size", type=int, default=256)
    p.add_argument("--steps", type=int, default=8000, help="gradient steps")
    p.add_argument("--lr", type=float, default=1e-4)
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--controller", default="osc")
    p.add_argument("--data-dir", default=None, help="default: data (robot), data/maze (maze)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", default=None, help="write the result as JSON here")
    p.add_argument("--eval-tasks", default=None, help="robot mode: evaluate on these tasks, one row each "
                   "(default: --task)")
    p.add_argument("--balanced", action="store_true", help="task-balanced batches")
    p.add_argument("--extra-obs", default="", help=f"state features to append, comma-separated: {EXTRA_OBS}")
    p.add_argument("--task-input", default="onehot", choices=("onehot", "none"),
                   help="none: the policy's task one-hot is always task 0")
    p.add_argument("--actions", default="delta", choices=("delta", "absolute"),
                   help="joint control: predict the delta (the controller's action) or the absolute goal")
    p.add_argument("--chunk", type=int, default=1, help="predict this many future actions (ACT chunks)")
    p.add_argument("--ensemble-m", type=float, default=0.01, help="temporal ensembling's exp(-m i) weights")
    p.add_argument("--layers", default=None, help="hidden layers E,P,D of encoder, policy, decoder "
                   "(default: the preset's, 3,5,3)")
    p.add_argument("--fast", action="store_true", help="train with plain_bc (BC alone, no discriminator "
                   "beside it; the same objective at lambda 0, with less work per step)")
    p.add_argument("--small-action-weight", type=float, default=None, metavar="FLOOR",
                   help="with --fast: weight each sample's loss by 1 / max(max |arm action|, FLOOR)")
    p.add_argument("--horizon", type=int, default=None, help="evaluation step limit (default: the controller's)")
    a = p.parse_args(argv)
    extra_obs = [e for e in a.extra_obs.split(",") if e]
    for e in extra_obs:
        if e not in EXTRA_OBS:
            print(f"bc_reference.py: error: bad --extra-obs {e!r}; choose from {', '.join(EXTRA_OBS)}",
                  file=sys.stderr)
            return 2
    if a.chunk < 1:
        print(f"bc_reference.py: error: --chunk must be >= 1, got {a.chunk}", file=sys.stderr)
        return 2
    if a.small_action_weight is not None and not (a.fast and a.small_action_weight > 0 and a.actions == "delta"):
        print("bc_reference.py: error: --small-action-weight needs --fast, a FLOOR > 0 and delta actions",
              file=sys.stderr)
        return 2
    probing = bool(extra_obs or a.balanced or a.task_input != "onehot" or a.actions != "delta" or a.chunk > 1)
    if a.maze is not None and probing:
        print("bc_reference.py: error: --balanced, --extra-obs, --task-input, --actions and --chunk are "
              "robot-mode options", file=sys.stderr)
        return 2

    import numpy as np
    import torch

    from xrobot.methods.latent import AlignConfig, LatentPolicyModel, align
    from xrobot.core.data import DomainData, fit_normalizers
    from xrobot.data.dataset import load_demo_arrays

    torch.set_num_threads(a.threads)
    train_tasks = [a.task] if a.train_tasks is None else _task_list(a.train_tasks)
    if a.maze is not None:
        from maze.collect import default_demo_path
        from maze.envs import num_tasks

        path = default_demo_path(a.maze, a.robot, a.data_dir or "data/maze")
        n_tasks = num_tasks(a.maze)
    else:
        from xrobot.arm.envs.tasks import NUM_TASKS

        path = Path(a.data_dir or "data") / f"{a.robot}_{a.controller}.hdf5"
        n_tasks = NUM_TASKS
    demos = a.demos if a.demos is not None or a.maze is not None else 150
    arr = load_demo_arrays(path, tasks=train_tasks, max_demos_per_task=demos,
                           object_state=bool(set(extra_obs) & {"cube_rel", "cube_xy"}))
    base_dim = sum(size for key, size in zip(arr.layout.keys, arr.layout.sizes) if not key.startswith(("cube", "gripper_to")))
    cols = arr.layout.slices()
    n_joints = arr.layout.sizes[0]

    def features(states, prev_grip):
        """The policy's input: the proprioceptive state, then the --extra-obs features."""
        parts = [states[..., :base_dim]]
        for e in extra_obs:
            if e == "cube_rel":
                parts.append(states[..., cols["gripper_to_cube_pos"]])
            elif e == "cube_xy":
                parts.append(states[..., cols["cube_pos"]][..., :2])
            else:
                parts.append(np.reshape(prev_grip, np.shape(states)[:-1] + (1,)).astype(np.float32))
        return np.concatenate(parts, axis=-1).astype(np.float32)

    # the targets: deltas, or absolute goals scaled to [-1, 1] by the data's joint range
    targets = arr.actions.copy()
    if a.actions == "absolute":
        if a.controller != "joint":
            print("bc_reference.py: error: --actions absolute needs --controller joint", file=sys.stderr)
            return 2
        q = joint_positions(arr.states, n_joints)
        goal = q + JOINT_OUTPUT_MAX * arr.actions[:, :n_joints]
        g_lo, g_hi = goal.min(0) - 0.05, goal.max(0) + 0.05
        targets[:, :n_joints] = 2 * (goal - g_lo) / (g_hi - g_lo) - 1
    act_dim = targets.shape[1]
    if a.chunk > 1:
        targets = chunk_actions(targets, arr.episode_starts, a.chunk)
    states_in = features(arr.states, previous_grip(arr.actions, arr.episode_starts))
    task_ids = arr.tasks if a.task_input == "onehot" else np.zeros_like(arr.tasks)
    rows = balanced_rows(arr.tasks, np.random.default_rng(a.seed)) if a.balanced else np.arange(len(arr.tasks))
    data = DomainData(states_in[rows], targets[rows], task_ids[rows], 0)
    norm = fit_normalizers([DomainData(states_in, targets, task_ids, 0)])[0]
    per_epoch = -(-len(data) // a.batch_size)
    epochs = max(1, -(-a.steps // per_epoch))
    overrides = dict(method=a.method, lam=0.0, seed=a.seed, lr=a.lr, device="cpu", batch_size=a.batch_size,
                     align_epochs=epochs, max_steps_per_epoch=-(-a.steps // epochs))
    if a.width is not None:
        overrides["hidden"] = overrides["latent_dim"] = a.width
    if a.layers is not None:
        overrides.update(zip(("enc_layers", "policy_layers", "dec_layers"), (int(v) for v in a.layers.split(","))))
    cfg = AlignConfig.preset(a.preset, **overrides).validate()
    model = LatentPolicyModel([data.state_dim], [data.action_dim], n_tasks, cfg)
    t = time.time()
    if a.fast:
        weights = None if a.small_action_weight is None else small_action_weights(data.actions[:, :act_dim],
                                                                                  a.small_action_weight)
        hist = plain_bc(model, norm.apply(data), a.steps, a.batch_size, a.lr, a.seed, weights)
    else:
        hist = align(model, [norm.apply(data)], cfg)
    train_s = time.time() - t
    model.eval()

    eval_tasks = [a.task] if a.eval_tasks is None else _task_list(a.eval_tasks)

    def act(state, task=a.task):
        with torch.no_grad():
            s = torch.as_tensor(norm.normalize(np.atleast_2d(state)), dtype=torch.float32)
            k = task if a.task_input == "onehot" else 0
            out = model.decode(model.policy(model.encode(s, 0), torch.full((len(s),), k)), 0, s)
            return out.numpy().reshape(np.shape(state)[:-1] + (-1,))

    class Controller:
        """The trained network as a policy on the robot's flat state: features, chunks, goals."""

        def __init__(self, task: int):
            self.task, self.ensemble = task, TemporalEnsemble(a.chunk, a.ensemble_m)
            self.reset()

        def reset(self) -> None:
            """A new episode: no chunks, the gripper last told to open."""
            self.t, self.prev_grip = 0, -1.0
            self.ensemble.reset()

        def __call__(self, state):
            state = np.asarray(state, dtype=np.float32)
            out = act(features(state, self.prev_grip), self.task).reshape(a.chunk, act_dim)
            action = self.ensemble.step(self.t, out) if a.chunk > 1 else out[0]
            action = np.array(action, dtype=np.float64)
            if a.actions == "absolute":
                goal = g_lo + (action[:n_joints] + 1) / 2 * (g_hi - g_lo)
                action[:n_joints] = (goal - joint_positions(state, n_joints)) / JOINT_OUTPUT_MAX
            self.t += 1
            self.prev_grip = float(np.clip(action[-1], -1.0, 1.0))
            return action

    if a.maze is not None:
        from maze.evaluate import evaluate_policy_on

        res = evaluate_policy_on(act, a.maze, a.robot, a.task, a.episodes, seed=a.seed, video=0,
                                 progress=True)
        success, unstable = res["success_rate"], 0
        extra = {"maze": a.maze, "mean_length": res["mean_length"]}
    else:
        from xrobot.arm.envs.spec import EnvSpec
        from xrobot.arm.evaluate import EvalConfig, evaluate_policy

        import xrobot.arm.envs.lift as lift  # evaluate_policy builds its env through lift.make_env

        per_task = {}
        for task in eval_tasks:
            policy = Controller(task)
            spec = EnvSpec(robot=a.robot, controller=a.controller, task_id=task).validate()
            make_env = lift.make_env

            def make_env_resetting(spec_, _make=make_env, _policy=policy):
                # the policy keeps per-episode memory (chunks, last gripper command): clear it at reset
                env = _make(spec_)
                reset = env.reset

                def reset_policy_too(*args, **kwargs):
                    _policy.reset()
                    return reset(*args, **kwargs)

                env.reset = reset_policy_too
                return env

            lift.make_env = make_env_resetting
            try:
                res = evaluate_policy(policy, spec, arr.layout, EvalConfig(episodes=a.episodes, seed=a.seed, video=0,
                                                                           horizon=a.horizon, progress=True))
            finally:
                lift.make_env = make_env
            per_task[task] = {"success_rate": res.success_rate, "unstable": res.num_unstable,
                              "outcomes": res.outcomes,
                              "mean_length": float(np.mean([e.length for e in res.episodes])),
                              # where the failures were closest to the cube (grip site minus cube, mm)
                              "failed_closest_offset_mm": [[round(1000 * v, 1) for v in e.closest_offset]
                                                           for e in res.episodes if not e.success],
                              "failed_max_cube_height_mm": [round(1000 * e.max_cube_height, 1)
                                                            for e in res.episodes if not e.success]}
        first = per_task[eval_tasks[0]]
        success, unstable = first["success_rate"], first["unstable"]
        extra = {"per_task": per_task, "options": {k: getattr(a, k) for k in (
            "balanced", "extra_obs", "task_input", "actions", "chunk", "ensemble_m", "layers", "lr", "horizon",
            "seed", "batch_size", "fast", "small_action_weight")}}
        a.task = eval_tasks[0]
    out = {"robot": a.robot, **extra, "task": a.task, "train_tasks": train_tasks, "demos": demos,
           "samples": len(data), "method": a.method, "preset": a.preset, "width": cfg.hidden,
           "steps": int(sum(hist["steps"])), "final_bc_loss": hist["bc_loss"][-1], "train_s": train_s,
           "success_rate": success, "episodes": a.episodes, "unstable": unstable}
    print(json.dumps(out, indent=2))
    if a.out:
        Path(a.out).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
