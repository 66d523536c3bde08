#!/usr/bin/env python
"""Training throughput of the alignment phase (samples/s) beside this machine's float32 matmul rate,
measured in the same run, for the paper's network presets and both method variants; then what
resumability costs: the size and write time of one epoch's alignment state (``align_state.pt``,
written after every alignment epoch) beside the time of a 500-step epoch at the measured rate.

    python scripts/bench_train.py [--threads 1] [--device auto] [--steps 50]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np
import torch

from xrobot.align import AlignConfig, measure_throughput, resolve_device

# Sawyer / UR5e flat states and OSC actions (xrobot.envs.layout); maze dims for the maze presets
DIMS = {"paper": ([32, 37], [4, 4], 9), "maze-d": ([4, 4], [2, 2], 26), "maze-mr": ([4, 29], [2, 8], 26)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--device", default="auto")
    p.add_argument("--steps", type=int, default=50)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    device = resolve_device(a.device)
    print(f"device {device}, torch threads {torch.get_num_threads()}\n")
    print("| preset | method | samples/s | training GFLOP/s | float32 matmul GFLOP/s | ratio |")
    print("|---|---|---|---|---|---|")
    rates: dict[str, float] = {}
    for preset, (sdims, adims, ntasks) in DIMS.items():
        for method in ("ours", "ours-s"):
            cfg = AlignConfig.preset(preset, method=method, device=a.device)
            r = measure_throughput(cfg, sdims, adims, ntasks, steps=a.steps)
            print(f"| {preset} | {method} | {r['samples_per_s']:.0f} | {r['train_gflops']:.1f} | "
                  f"{r['matmul_gflops']:.1f} | {r['train_gflops'] / r['matmul_gflops']:.2f} |", flush=True)
            rates[preset] = r["samples_per_s"]
    print("\n| preset | parameters | align_state.pt MB | write s | 500-step epoch s |")
    print("|---|---|---|---|---|")
    for preset, (sdims, adims, ntasks) in DIMS.items():
        size, seconds, params = state_write_cost(AlignConfig.preset(preset, method="ours-s", device=a.device),
                                                 sdims, adims, ntasks)
        cfg = AlignConfig.preset(preset)
        print(f"| {preset} | {params} | {size / 1e6:.1f} | {seconds:.3f} | "
              f"{500 * cfg.batch_size / rates[preset]:.1f} |", flush=True)


def state_write_cost(cfg: AlignConfig, sdims, adims, ntasks, repeats: int = 5) -> tuple[int, float, int]:
    """Bytes and mean seconds of one ``save_align_state`` of this network with stepped Adam
    optimisers (their moment buffers are most of the file), and its parameter count."""
    from xrobot.align import LatentPolicyModel
    from xrobot.align.sampling import IndexStream
    from xrobot.align.state import save_align_state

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
