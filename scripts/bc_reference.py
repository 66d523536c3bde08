#!/usr/bin/env python
"""Plain behavioural cloning on one robot's demos of one task, evaluated on that robot: the
reference that tells whether a transfer is limited by imitation or by alignment.

The network is the method's (``xrobot.align.LatentPolicyModel`` with one domain: encoder, common
policy and decoder, ``ours-s`` by default) trained with lambda = 0 on the chosen task only -- the
best the method's architecture does when there is nothing to transfer. Compare its success with
``xrobot transfer``'s "success on the source robot" (``--source-episodes``), which is the same
network after alignment on proxy tasks and adaptation with a frozen encoder and decoder.

    python scripts/bc_reference.py --robot Sawyer --task 4 --demos 150 --steps 8000 --episodes 20
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("MUJOCO_GL", "egl")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--robot", default="Sawyer")
    p.add_argument("--task", type=int, default=4)
    p.add_argument("--demos", type=int, default=150)
    p.add_argument("--method", default="ours-s", help="architecture: ours or ours-s")
    p.add_argument("--steps", type=int, default=8000, help="gradient steps (batch 256)")
    p.add_argument("--lr", type=float, default=1e-4)
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--controller", default="osc")
    p.add_argument("--data-dir", default="data")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", default=None, help="write the result as JSON here")
    a = p.parse_args(argv)

    import numpy as np
    import torch

    from xrobot.align import AlignConfig, DomainData, LatentPolicyModel, align, fit_normalizers
    from xrobot.data.dataset import load_demo_arrays
    from xrobot.envs.lift import EnvSpec
    from xrobot.envs.tasks import NUM_TASKS
    from xrobot.evaluate import EvalConfig, evaluate_policy

    torch.set_num_threads(a.threads)
    arr = load_demo_arrays(Path(a.data_dir) / f"{a.robot}_{a.controller}.hdf5", tasks=[a.task],
                           max_demos_per_task=a.demos)
    data = DomainData(arr.states, arr.actions, arr.tasks, 0, arr.episode_starts)
    norm = fit_normalizers([data])[0]
    per_epoch = -(-len(data) // 256)
    cfg = AlignConfig.preset("paper", method=a.method, lam=0.0, seed=a.seed, lr=a.lr, device="cpu",
                             align_epochs=max(1, -(-a.steps // per_epoch))).validate()
    model = LatentPolicyModel([data.state_dim], [data.action_dim], NUM_TASKS, cfg)
    t = time.time()
    hist = align(model, [norm.apply(data)], cfg)
    train_s = time.time() - t
    model.eval()

    def act(state):
        with torch.no_grad():
            s = torch.as_tensor(norm.normalize(np.atleast_2d(state)), dtype=torch.float32)
            out = model.decode(model.policy(model.encode(s, 0), torch.full((len(s),), a.task)), 0, s)
            return out.numpy().reshape(np.shape(state)[:-1] + (-1,))

    spec = EnvSpec(robot=a.robot, controller=a.controller, task_id=a.task).validate()
    res = evaluate_policy(act, spec, arr.layout, EvalConfig(episodes=a.episodes, seed=a.seed, video=0,
                                                            progress=True))
    out = {"robot": a.robot, "task": a.task, "demos": a.demos, "samples": len(data), "method": a.method,
           "steps": int(sum(hist["steps"])), "final_bc_loss": hist["bc_loss"][-1], "train_s": train_s,
           "success_rate": res.success_rate, "episodes": len(res.episodes), "unstable": res.num_unstable}
    print(json.dumps(out, indent=2))
    if a.out:
        Path(a.out).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
