#!/usr/bin/env python
"""Two runs of the same cell side by side: how far their training histories drift apart and
whether they transfer alike. For a change that alters floating-point order (a fused kernel, a
merged matmul): run the cell before and after it, then

    python scripts/compare_runs.py RUN_BEFORE RUN_AFTER [RUN_BEFORE2 RUN_AFTER2 ...]

For each pair: per phase, the largest relative difference of every loss history between the two
(per epoch, ``|a - b| / max(|a|, |b|)``), the first epoch's (before drift compounds) beside it,
each phase's wall time and samples/s, and both runs' zero-shot and source success rates and
outcome counts. With several pairs, the success rates' means over the pairs close the output.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

#: history keys that are not losses or measurements of the model
_BOOKKEEPING = {"epoch", "epochs", "steps", "samples", "wall_s", "samples_per_s"}


def _metrics(run: Path) -> dict:
    path = run / "metrics.json"
    if not path.is_file():
        sys.exit(f"compare_runs: no metrics.json in {run} (a finished run directory is needed)")
    return json.loads(path.read_text())


def _relative(a: float, b: float) -> float:
    scale = max(abs(a), abs(b))
    return 0.0 if scale == 0 else abs(a - b) / scale


def history_drift(a: dict, b: dict) -> dict[str, tuple[float, float]]:
    """Per history key both have: (first epoch's, largest over epochs) relative difference."""
    out = {}
    for key in sorted(set(a) & set(b) - _BOOKKEEPING):
        pairs = [(x, y) for x, y in zip(a[key], b[key]) if isinstance(x, (int, float)) and isinstance(y, (int, float))]
        if pairs:
            diffs = [_relative(x, y) for x, y in pairs]
            out[key] = (diffs[0], max(diffs))
    return out


def _rate(m: dict, key: str) -> float | None:
    value = m.get(key)
    return None if value is None else float(value)


def compare(before: Path, after: Path) -> tuple[float | None, float | None]:
    a, b = _metrics(before), _metrics(after)
    print(f"## {before}  vs  {after}\n")
    for phase in ("align", "adapt"):
        pa, pb = a.get("phases", {}).get(phase), b.get("phases", {}).get(phase)
        if not pa or not pb or "history" not in pa or "history" not in pb:
            continue
        ha, hb = pa["history"], pb["history"]
        rate = lambda h: sum(h.get("samples", [0])) / max(1e-9, sum(h.get("wall_s", [0])))  # noqa: E731
        print(f"{phase}: {pa.get('seconds', 0):.0f} s -> {pb.get('seconds', 0):.0f} s, "
              f"{rate(ha):.0f} -> {rate(hb):.0f} samples/s")
        print("| history | first epoch relative difference | largest relative difference |")
        print("|---|---|---|")
        for key, (first, worst) in history_drift(ha, hb).items():
            print(f"| {key} | {first:.1e} | {worst:.1e} |")
        print()
    rates = []
    for key in ("success_rate", "source_success_rate"):
        ra, rb = _rate(a, key), _rate(b, key)
        print(f"{key}: {ra} -> {rb}")
        rates.append((ra, rb))
    oa, ob = (m.get("evaluation", {}).get("outcomes") for m in (a, b))
    if oa or ob:
        print(f"outcomes: {oa} -> {ob}")
    print()
    return rates[0]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", type=Path, help="run directories, in (before, after) pairs")
    a = p.parse_args()
    if len(a.runs) % 2:
        p.error(f"runs come in (before, after) pairs; got {len(a.runs)} directories")
    pairs = [compare(x, y) for x, y in zip(a.runs[::2], a.runs[1::2])]
    known = [(x, y) for x, y in pairs if x is not None and y is not None]
    if len(known) > 1:
        print(f"zero-shot success over {len(known)} pairs: before {sum(x for x, _ in known) / len(known):.3f}, "
              f"after {sum(y for _, y in known) / len(known):.3f}")


if __name__ == "__main__":
    main()
