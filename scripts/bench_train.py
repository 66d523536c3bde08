#!/usr/bin/env python
"""Training throughput of the alignment phase (samples/s) beside this machine's float32 matmul rate,
measured in the same run, for the paper's network presets and both method variants.

    python scripts/bench_train.py [--threads 1] [--device auto] [--steps 50]
"""

from __future__ import annotations

import argparse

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
    for preset, (sdims, adims, ntasks) in DIMS.items():
        for method in ("ours", "ours-s"):
            cfg = AlignConfig.preset(preset, method=method, device=a.device)
            r = measure_throughput(cfg, sdims, adims, ntasks, steps=a.steps)
            print(f"| {preset} | {method} | {r['samples_per_s']:.0f} | {r['train_gflops']:.1f} | "
                  f"{r['matmul_gflops']:.1f} | {r['train_gflops'] / r['matmul_gflops']:.2f} |", flush=True)


if __name__ == "__main__":
    main()
