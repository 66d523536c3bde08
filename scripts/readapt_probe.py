#!/usr/bin/env python
"""Probe: continue a finished run's adaptation phase for more epochs and re-evaluate it, without
re-aligning. Tells whether a transfer is limited by the adaptation budget (if success rises) or by
the frozen latent space the alignment left (if it does not).

    python scripts/readapt_probe.py runs/t7v2/ours-s_lam0.5/task4_seed0 --extra-epochs 60

Writes a copy of the run (checkpoint with the longer-adapted policy) to ``--out`` (default
``runs/probes/<variant>_<cell>_plus<N>``) and prints the BC loss and the success on both robots.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir")
    p.add_argument("--extra-epochs", type=int, default=60)
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--data-dir", default="data")
    p.add_argument("--out", default=None)
    a = p.parse_args(argv)

    import torch

    from xrobot.core.data import DomainData
    from xrobot.methods.latent import adapt, load_checkpoint, save_checkpoint
    from xrobot.data.dataset import load_demo_arrays
    from xrobot.arm.transfer import evaluate_run

    torch.set_num_threads(1)
    run = Path(a.run_dir)
    out = Path(a.out or Path("runs") / "probes" / f"{run.parent.name}_{run.name}_plus{a.extra_epochs}")
    marker = out / ".xrobot-readapt-probe"  # a rerun replaces only a probe copy it made itself
    if out.exists() and not marker.exists():
        print(f"readapt_probe.py: error: --out {str(out)!r} exists and is not an earlier probe's copy; "
              f"give a new one", file=sys.stderr)
        return 2
    policy = load_checkpoint(run / "checkpoint.pt")
    meta, cfg = policy.meta, policy.config
    tc = meta["transfer_config"]
    arr = load_demo_arrays(Path(a.data_dir) / f"{meta['src']}_{meta['controller']}.hdf5",
                           tasks=[meta["target_task"]], max_demos_per_task=tc["demos"])
    data = policy.normalizers[0].apply(DomainData(arr.states, arr.actions, arr.tasks, 0, arr.episode_starts))
    t = time.time()
    hist = adapt(policy.model, data, dataclasses.replace(cfg, adapt_epochs=a.extra_epochs, device="cpu"))
    shutil.rmtree(out, ignore_errors=True)
    shutil.copytree(run, out, ignore=shutil.ignore_patterns("videos", "evaluations"))
    marker.write_text("made by scripts/readapt_probe.py; a rerun with the same --out replaces it\n")
    save_checkpoint(out / "checkpoint.pt", policy.model, cfg, policy.normalizers, meta)
    res = {"run": str(run), "extra_epochs": a.extra_epochs, "adapt_s": time.time() - t,
           "bc_loss_first": hist["bc_loss"][0], "bc_loss_last": hist["bc_loss"][-1]}
    for robot in (meta["src"], meta["tgt"]):
        r = evaluate_run(out, robot=robot, episodes=a.episodes, video=0, progress=False, write=False)
        res[f"success_{robot}"], res[f"unstable_{robot}"] = r.success_rate, r.num_unstable
    (out / "probe.json").write_text(json.dumps(res, indent=2))
    print(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
