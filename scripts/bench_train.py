#!/usr/bin/env python
"""Training throughput of alignment and adaptation (samples/s and GFLOP/s) beside this machine's
float32 matmul rate, measured in the same run, for the paper's network presets and both method
variants; then what resumability costs: the size and write time of one epoch's alignment state
(``align_state.pt``, written after every alignment epoch) beside the time of a 500-step epoch at
the measured rate.

    python scripts/bench_train.py [--threads 1] [--device auto] [--steps 50] [--epochs 4] [--presets paper,maze-d]
                                  [--methods ours] [--set disc_grad_penalty=1 anchor_weight=1] [--profile]

The FLOPs come from the layer shapes (``xrobot.methods.latent.bench``): *ratio* counts forward + backward
as 6 x MACs per layer of every back-propagated pass (2 x for a forward-only one), *exact* only the
matmuls autograd runs, and *matmul-only* is the exact rate of the alignment step's matmuls replayed
alone at its shapes: the most a step of these shapes can reach. ``--profile`` adds, per preset and
method, where an alignment step's time goes.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import numpy as np
import torch

from xrobot.methods.latent import AlignConfig, measure_throughput
from xrobot.core.runtime import resolve_device
from xrobot.methods.latent.bench import profile_align_step

# Sawyer / UR5e flat states and OSC actions (xrobot.arm.envs.layout); maze dims for the maze presets
DIMS = {"paper": ([32, 37], [4, 4], 9), "maze-d": ([4, 4], [2, 2], 26), "maze-mr": ([4, 29], [2, 8], 26)}


def _value(text: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--device", default="auto")
    p.add_argument("--steps", type=int, default=50, help="steps per timed epoch")
    p.add_argument("--epochs", type=int, default=4, help="epochs per phase; the rate is the median after the first")
    p.add_argument("--presets", default=",".join(DIMS))
    p.add_argument("--methods", default="ours,ours-s")
    p.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE", help="AlignConfig overrides")
    p.add_argument("--profile", action="store_true")
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    device = resolve_device(a.device)
    presets, methods = a.presets.split(","), a.methods.split(",")
    overrides = {k: _value(v) for k, v in (item.split("=", 1) for item in a.set)}
    print(f"device {device}, torch threads {torch.get_num_threads()}, load average {os.getloadavg()}, "
          f"options {overrides or 'the presets'}\n")
    print("| preset | method | phase | samples/s | MFLOP/sample | training GFLOP/s | float32 matmul GFLOP/s "
          "| ratio | exact ratio | matmul-only ratio |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    rates: dict[str, float] = {}
    for preset in presets:
        sdims, adims, ntasks = DIMS[preset]
        for method in methods:
            cfg = AlignConfig.preset(preset, method=method, device=a.device, **overrides)
            r = measure_throughput(cfg, sdims, adims, ntasks, steps=a.steps, epochs=a.epochs)
            mm = r["matmul_gflops"]
            for phase, pre in (("align", ""), ("adapt", "adapt_")):
                ceiling = f"{r['matmul_only_gflops'] / mm:.2f}" if phase == "align" else ""
                print(f"| {preset} | {method} | {phase} | {r[pre + 'samples_per_s']:.0f} | "
                      f"{r[pre + 'flops_per_sample'] / 1e6:.2f} | {r[pre + 'train_gflops']:.1f} | {mm:.1f} | "
                      f"{r[pre + 'train_gflops'] / mm:.2f} | {r[pre + 'exact_train_gflops'] / mm:.2f} | {ceiling} |",
                      flush=True)
            rates[preset] = r["samples_per_s"]
    if a.profile:
        print("\nWhere an alignment step's time goes (ms per step, torch.profiler):\n")
        rows = {}
        for preset in presets:
            sdims, adims, ntasks = DIMS[preset]
            for method in methods:
                cfg = AlignConfig.preset(preset, method=method, device=a.device, **overrides)
                rows[f"{preset} {method}"] = profile_align_step(cfg, sdims, adims, ntasks, steps=a.steps)
        cats = list(next(iter(rows.values())))
        print("| category | " + " | ".join(rows) + " |")
        print("|---|" + "---|" * len(rows))
        for cat in cats:
            print(f"| {cat} | " + " | ".join(f"{r[cat]:.2f}" for r in rows.values()) + " |")
    print("\n| preset | parameters | align_state.pt MB | write s | 500-step epoch s |")
    print("|---|---|---|---|---|")
    for preset in presets:
        sdims, adims, ntasks = DIMS[preset]
        size, seconds, params = state_write_cost(AlignConfig.preset(preset, method="ours-s", device=a.device),
                                                 sdims, adims, ntasks)
        cfg = AlignConfig.preset(preset)
        print(f"| {preset} | {params} | {size / 1e6:.1f} | {seconds:.3f} | "
              f"{500 * cfg.batch_size / rates[preset]:.1f} |", flush=True)


def state_write_cost(cfg: AlignConfig, sdims, adims, ntasks, repeats: int = 5) -> tuple[int, float, int]:
    """Bytes and mean seconds of one ``save_align_state`` of this network with stepped Adam
    optimisers (their moment buffers are most of the file), and its parameter count."""
    from xrobot.methods.latent import LatentPolicyModel
    from xrobot.core.sampling import IndexStream
    from xrobot.methods.latent.state import save_align_state

    model = LatentPolicyModel(sdims, adims, ntasks, cfg)
    opts = {"model": torch.optim.Adam([p for n in ("encoder", "policy", "decoder")
                                       for p in model.component(n).parameters()]),
            "discriminator": torch.optim.Adam(model.discriminator.parameters())}
    sum(p.sum() for p in model.parameters()).backward()
    for opt in opts.values():
        opt.step()
    rng = np.random.default_rng(0)
    streams = [IndexStream(80_000, cfg.batch_size // 2, rng) for _ in sdims]  # ~ a 150-demo robot domain
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "align_state.pt")
        start = time.perf_counter()
        for _ in range(repeats):
            save_align_state(path, epoch=1, cfg=cfg, fingerprint="0" * 40, model=model, optimizers=opts,
                             rng=rng, streams=streams, history={"bc_loss": [0.0] * 40})
        seconds = (time.perf_counter() - start) / repeats
        size = os.path.getsize(path)
    return size, seconds, sum(p.numel() for p in model.parameters())


if __name__ == "__main__":
    main()
