#!/usr/bin/env python
"""Reproduce the paper's Sawyer -> UR5e table (Table 7): a grid of variants x seeds x target tasks,
run in parallel processes, resumable (a cell whose run directory is complete is not rerun; one
made with other options, e.g. another --demos, stops the table with the differing fields), written
as a markdown and a CSV table with mean +- std over seeds x tasks.

A variant is ``method[:key=value,...]`` with TransferConfig fields as keys, e.g.

    python scripts/transfer_table.py --variants ours ours-s:lam=0 ours-s:lam=0.5 \
        --seeds 0-8 --target-tasks 0,4,8 --demos 600 --jobs 2 --out runs/table7

Demo files must exist (``xrobot collect``) or are collected by the first cells that need them; run
the collection first when several jobs start at once.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import csv
import json
import multiprocessing as mp
import os
import re
import sys
import time
from dataclasses import fields
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

PAPER_TABLE7 = {"ours": (0.00, 0.00), "ours-s:lam=0": (0.61, 0.33), "ours-s:lam=0.5": (0.86, 0.22),
                "gama": (0.18, None)}

#: ``--table NAME``: the variants of one of the paper's tables (or of this package's comparisons),
#: on the robot case. The paper's Tables 3-5 and Figs. 9-11 are maze experiments; here the same
#: ablations run through ``xrobot transfer`` options on Sawyer -> UR5e.
TABLES = {
    "table7": ["ours", "ours-s:lam=0", "ours-s:lam=0.5", "gama"],
    "lambda": [f"ours-s:lam={lam}" for lam in ("0", "0.1", "0.5", "2", "10")],       # Table 3
    "bc": ["ours-s", "ours-s:use_bc=false"],                                          # Table 4
    "task-conditioning": ["ours-s", "ours-s:task_conditioned_disc=false",
                          "gama", "gama:task_conditioned_disc=false"],                # Table 5
    "align-loss": ["ours-s", 'ours-s:align_loss="mmd"', "ours", 'ours:align_loss="mmd"'],
    "proxy-tasks": ["ours-s", "ours-s:proxy_tasks_used=[1,3,5,7]",
                    "ours-s:proxy_tasks_used=[1,7]"],  # Fig. 9-10; mid-edge tasks: no target task 0/4/8
    "demos": ["ours-s:demos=600", "ours-s:demos=300", "ours-s:demos=100"],            # Fig. 11
    # beyond the paper (RESULTS parts H, O-S): the R1 penalty, the gripper-position anchor, the
    # shared-command anchor, each added to the one before, then `ours` with all three
    "extensions": ["ours-s:lam=0.5",
                   "ours-s:lam=0.5,disc_grad_penalty=1",
                   "ours-s:lam=0.5,disc_grad_penalty=1,anchor_weight=1",
                   "ours-s:lam=0.5,disc_grad_penalty=1,anchor_weight=1,action_anchor_weight=1",
                   "ours:lam=0.5,disc_grad_penalty=1,anchor_weight=1,action_anchor_weight=1"],
}


def parse_ints(spec: str) -> list[int]:
    out: list[int] = []
    for part in spec.split(","):
        lo, _, hi = part.partition("-")
        out.extend(range(int(lo), int(hi or lo) + 1))
    return out


def parse_variant(text: str) -> dict:
    from xrobot.transfer import TransferConfig

    method, _, rest = text.partition(":")
    kw: dict = {"method": method}
    names = {f.name: f.type for f in fields(TransferConfig)}
    # split at commas that start a new "key=", so list values such as [1,3,5,7] stay whole
    for item in filter(None, re.split(r",(?=[A-Za-z_]+=)", rest)):
        key, _, value = item.partition("=")
        if key not in names:
            raise SystemExit(f"unknown field {key!r} in variant {text!r}; valid: {', '.join(names)}")
        kw[key] = json.loads(value) if value not in ("true", "false") else value == "true"
    return kw


def variant_dir(variant: str) -> str:
    """A variant's directory name: ``ours-s:lam=0.5,align_loss="mmd"`` -> ``ours-s_lam0.5_align_lossmmd``."""
    name = variant.replace(":", "_").replace(",", "_").replace("=", "")
    return re.sub(r"[^A-Za-z0-9._-]", "", name)


def cell_dir(variant: str, seed: int, task: int, args: dict) -> Path:
    return Path(args["out"]) / variant_dir(variant) / f"task{task}_seed{seed}"


#: TransferConfig fields that change a cell's result beside its resolved training config
#: (``config.json["align"]``, compared whole): a complete cell made with other values (e.g. another
#: --demos into the same --out) is refused, not silently tabulated (see ``check_reused``).
RESULT_FIELDS = ("src", "tgt", "target_task", "method", "lam", "demos", "controller", "seed", "episodes",
                 "source_episodes", "proxy_tasks_used", "align_from")
#: Resolved-config fields that do not change a result (``auto`` may resolve to either device).
IGNORED_ALIGN_FIELDS = ("device",)


def cell_config(variant: str, seed: int, task: int, args: dict):
    """The TransferConfig of one cell: the table's options, then the variant's fields (which win,
    e.g. ``demos=100``)."""
    from xrobot.transfer import TransferConfig

    base = dict(src=args["src"], tgt=args["tgt"], target_task=task, seed=seed,
                out=str(cell_dir(variant, seed, task, args)), demos=args["demos"], episodes=args["episodes"],
                video=args["video"], source_episodes=args["source_episodes"], device=args["device"],
                data_dir=args["data_dir"], progress=False, align_epochs=args["align_epochs"],
                adapt_epochs=args["adapt_epochs"], max_steps_per_epoch=args["max_steps"])
    return TransferConfig(**{**base, **parse_variant(variant)})


def check_reused(cfg, run_dir: Path) -> None:
    """Exit naming the differing fields if the complete cell in ``run_dir`` was made with other
    options than ``cfg``: resuming or tabulating must not mix scales in one table."""
    from dataclasses import asdict

    from xrobot.report import config_differences
    from xrobot.transfer import TransferConfig

    cfg.validate()
    saved = run_dir / "config.json"
    have = json.loads(saved.read_text()) if saved.exists() else {}
    want = asdict(cfg)
    diff = config_differences({k: want[k] for k in RESULT_FIELDS}, have.get("transfer", {}),
                              defaults=asdict(TransferConfig()))
    want_align = cfg.align_config()  # as resolved: an explicit lr equal to the preset's is the same run
    diff += config_differences(want_align.to_dict(), have.get("align", {}),
                               defaults=type(want_align)().to_dict(), ignore=IGNORED_ALIGN_FIELDS)
    if diff:
        raise SystemExit(f"error: {run_dir} is a complete cell made with other options ({'; '.join(diff)}); "
                         f"pass the options it was made with, use another --out, or delete it")


def finished_cell(variant: str, seed: int, task: int, args: dict) -> dict | None:
    """The metrics of a complete cell made with this table's options, None if it is not complete."""
    from xrobot.report import RunDir

    run = RunDir(cell_dir(variant, seed, task, args))
    if run.read_status().get("state") == "complete" and run.metrics.exists():
        check_reused(cell_config(variant, seed, task, args), run.path)
        return json.loads(run.metrics.read_text())
    return None


def outcome_table(variants: list[str], results: dict[tuple, dict]) -> list[str]:
    """Markdown lines: how each variant's zero-shot episodes ended (``xrobot.evaluate.OUTCOMES``),
    as fractions of its episodes over all its cells; cells evaluated before the outcome measures
    existed are left out and counted. No lines when no cell has them."""
    from xrobot.evaluate import OUTCOMES

    lines, measured = [], False
    for v in variants:
        mine = [m["evaluation"] for (vv, _, _), m in results.items() if vv == v]
        have = [ev["outcomes"] for ev in mine if "outcomes" in ev]
        if have:
            measured = True
            total = {o: sum(h[o] for h in have) for o in OUTCOMES}
            n = sum(total.values())
            lines.append(f"| {v} | " + " | ".join(f"{total[o] / n:.2f}" for o in OUTCOMES) +
                         f" | {n} | {len(mine) - len(have)} |")
        elif mine:
            lines.append(f"| {v} | " + " | ".join("-" for _ in OUTCOMES) + f" | 0 | {len(mine)} |")
    if not measured:
        return []
    return ["", "How the zero-shot episodes ended (fraction of a variant's episodes over its cells; "
                "missed: the gripper never reached the cube, no_grasp: reached, never held it, "
                "not_lifted: held, not lifted to the success height):", "",
            "| variant | " + " | ".join(OUTCOMES) + " | episodes | cells without the measures |",
            "|---|" + "---|" * (len(OUTCOMES) + 2), *lines]


def run_cell(variant: str, seed: int, task: int, args: dict) -> dict:
    import torch

    torch.set_num_threads(args["threads"])
    from xrobot.report import RunDir
    from xrobot.transfer import run_transfer

    done = finished_cell(variant, seed, task, args)
    if done is not None:
        return done
    cfg = cell_config(variant, seed, task, args)
    # cells run without progress bars (several share one terminal): say what started and where,
    # and whether it continues an interrupted run (its status.json says how far it got)
    state = RunDir(cfg.out).read_status().get("state")
    print(f"start {variant} seed {seed} task {task}: {cfg.out}" +
          (f" (unfinished, status {state!r}: continuing it)" if state else ""), flush=True)
    return run_transfer(cfg)


def main() -> None:
    # one table per line: argparse's help wrapping would split the variant strings mid-name
    tables = "\n".join(f"  {k}:\n" + "".join(f"    {v}\n" for v in vs) for k, vs in TABLES.items())
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog=f"--table variants:\n{tables}")
    p.add_argument("--table", choices=sorted(TABLES), default=None,
                   help="run the variants of this table (overrides --variants; listed below)")
    p.add_argument("--variants", nargs="+", default=TABLES["table7"])
    p.add_argument("--seeds", default="0-2")
    p.add_argument("--target-tasks", default="0,4,8")
    p.add_argument("--src", default="Sawyer")
    p.add_argument("--tgt", default="UR5e")
    p.add_argument("--demos", type=int, default=600)
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--video", type=int, default=2, help="videos per cell (default 2)")
    p.add_argument("--source-episodes", type=int, default=20,
                   help="reference episodes on the source robot per cell (default 20; 0 skips)")
    p.add_argument("--align-epochs", type=int, default=None)
    p.add_argument("--adapt-epochs", type=int, default=None)
    p.add_argument("--max-steps", type=int, default=None, help="cap gradient steps per epoch")
    p.add_argument("--device", default="auto")
    p.add_argument("--data-dir", default="data")
    p.add_argument("--jobs", type=int, default=1, help="parallel cells (processes)")
    p.add_argument("--threads", type=int, default=1, help="torch threads per cell")
    p.add_argument("--out", default="runs/table7")
    p.add_argument("--report-only", action="store_true",
                   help="run nothing: tabulate the cells of the grid that are already complete")
    a = p.parse_args()
    if a.table:
        a.variants = TABLES[a.table]
    for v in a.variants:
        parse_variant(v)  # a typo fails here, before any cell starts
    seeds, tasks = parse_ints(a.seeds), parse_ints(a.target_tasks)
    args = {k: getattr(a, k) for k in ("src", "tgt", "demos", "episodes", "video", "source_episodes",
                                       "device", "data_dir",
                                       "align_epochs", "adapt_epochs", "threads", "out")}
    args["max_steps"] = a.max_steps
    cells = [(v, s, k) for v in a.variants for s in seeds for k in tasks]
    t0 = time.time()
    # finished cells first, in this process: one made with other options stops the table here,
    # before any cell runs
    results: dict[tuple, dict] = {}
    for v, s, k in cells:
        done = finished_cell(v, s, k, args)
        if done is not None:
            results[(v, s, k)] = done
    todo = [] if a.report_only else [c for c in cells if c not in results]
    if results and todo:
        print(f"{len(results)} of {len(cells)} cells already complete; running {len(todo)}", flush=True)
    if todo:
        with cf.ProcessPoolExecutor(a.jobs, mp_context=mp.get_context("spawn")) as pool:
            futs = {pool.submit(run_cell, v, s, k, args): (v, s, k) for v, s, k in todo}
            for i, fut in enumerate(cf.as_completed(futs), 1):
                cell = futs[fut]
                try:
                    results[cell] = fut.result()
                    sr = results[cell]["success_rate"]
                    print(f"[{i}/{len(todo)}] {cell[0]} seed {cell[1]} task {cell[2]}: {sr:.2f} "
                          f"({time.time() - t0:.0f} s)", flush=True)
                except Exception as e:  # one failed cell must not lose the others
                    print(f"[{i}/{len(todo)}] {cell} FAILED: {type(e).__name__}: {e}", file=sys.stderr, flush=True)
    wall = time.time() - t0

    from xrobot.evaluate import OUTCOMES

    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    with open(out / "cells.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["variant", "seed", "target_task", "success_rate", "num_unstable", "source_success_rate",
                    "align_s", "adapt_s", *OUTCOMES])
        for (v, s, k), m in sorted(results.items()):
            ph = m["phases"]
            outcomes = m["evaluation"].get("outcomes", {})  # blank for cells evaluated before they existed
            w.writerow([v, s, k, m["success_rate"], m["evaluation"]["num_unstable"], m.get("source_success_rate", ""),
                        round(ph["align"]["seconds"], 1), round(ph["adapt"]["seconds"], 1),
                        *(outcomes.get(o, "") for o in OUTCOMES)])
    lines = [f"Sawyer -> UR5e zero-shot success ({len(seeds)} seeds x target tasks {tasks}, "
             f"{a.demos} demos/task, {a.episodes} episodes/cell; " +
             ("tabulated from finished cells)" if a.report_only else f"wall {wall / 60:.1f} min)"), "",
             "| variant | success (mean +- std) | cells | per cell (seed/task: rate) | unstable episodes "
             "| source robot success | align s/cell | paper |", "|---|---|---|---|---|---|---|---|"]
    for v in a.variants:
        mine = sorted(((s, k), m) for (vv, s, k), m in results.items() if vv == v)
        srs = [m["success_rate"] for _, m in mine]
        paper = PAPER_TABLE7.get(v) if a.table in (None, "table7") else None
        ptxt = "" if paper is None else (f"{paper[0]:.2f}" + (f" +- {paper[1]:.2f}" if paper[1] is not None else ""))
        if not srs:
            lines.append(f"| {v} | - | 0 | | | | | {ptxt} |")
            continue
        per = " ".join(f"{s}/{k}: {m['success_rate']:.2f}" for (s, k), m in mine)
        unstable = sum(m["evaluation"]["num_unstable"] for _, m in mine)
        align_s = np.mean([m["phases"]["align"]["seconds"] for _, m in mine])
        src = [m["source_success_rate"] for _, m in mine if "source_success_rate" in m]
        src_txt = f"{np.mean(src):.2f} +- {np.std(src):.2f}" if src else "-"
        lines.append(f"| {v} | {np.mean(srs):.2f} +- {np.std(srs):.2f} | {len(srs)} | {per} | {unstable} "
                     f"| {src_txt} | {align_s:.0f} | {ptxt} |")
        rows.append((v, srs))
    text = "\n".join(lines + outcome_table(a.variants, results))
    (out / "table.md").write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
