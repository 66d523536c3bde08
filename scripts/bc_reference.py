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
    a = p.parse_args(argv)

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
    arr = load_demo_arrays(path, tasks=train_tasks, max_demos_per_task=demos)
    data = DomainData(arr.states, arr.actions, arr.tasks, 0, arr.episode_starts)
    norm = fit_normalizers([data])[0]
    per_epoch = -(-len(data) // a.batch_size)
    epochs = max(1, -(-a.steps // per_epoch))
    overrides = dict(method=a.method, lam=0.0, seed=a.seed, lr=a.lr, device="cpu", batch_size=a.batch_size,
                     align_epochs=epochs, max_steps_per_epoch=-(-a.steps // epochs))
    if a.width is not None:
        overrides["hidden"] = overrides["latent_dim"] = a.width
    cfg = AlignConfig.preset(a.preset, **overrides).validate()
    model = LatentPolicyModel([data.state_dim], [data.action_dim], n_tasks, cfg)
    t = time.time()
    hist = align(model, [norm.apply(data)], cfg)
    train_s = time.time() - t
    model.eval()

    def act(state):
        with torch.no_grad():
            s = torch.as_tensor(norm.normalize(np.atleast_2d(state)), dtype=torch.float32)
            out = model.decode(model.policy(model.encode(s, 0), torch.full((len(s),), a.task)), 0, s)
            return out.numpy().reshape(np.shape(state)[:-1] + (-1,))

    if a.maze is not None:
        from maze.evaluate import evaluate_policy_on

        res = evaluate_policy_on(act, a.maze, a.robot, a.task, a.episodes, seed=a.seed, video=0,
                                 progress=True)
        success, unstable = res["success_rate"], 0
        extra = {"maze": a.maze, "mean_length": res["mean_length"]}
    else:
        from xrobot.arm.envs.spec import EnvSpec
        from xrobot.arm.evaluate import EvalConfig, evaluate_policy

        spec = EnvSpec(robot=a.robot, controller=a.controller, task_id=a.task).validate()
        res = evaluate_policy(act, spec, arr.layout, EvalConfig(episodes=a.episodes, seed=a.seed, video=0,
                                                                progress=True))
        success, unstable, extra = res.success_rate, res.num_unstable, {}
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
