#!/usr/bin/env python
"""The heatmaps of finished robot matrices (``xrobot table robots``) as SVG files, for pages
outside the table directory (the documentation's), e.g.

    python scripts/robot_matrix_figures.py runs/tables/robots-osc_matrix runs/tables/robots-joint_matrix \
        --out docs/figures

writes ``robots-<controller>-<variant>.svg`` per controller and variant: the same heatmap
``table.html`` draws (:func:`xrobot.arm.matrix.heatmap_svg`), from every finished cell (every seed
and target the inputs hold, or ``--seeds`` only). An input is a table directory or a table's
``cells.csv`` (one line per finished cell), so that a matrix whose cells ran on several machines,
or whose run directories are gone, is drawn from the cells' records; a cell given twice is refused.
Nothing is run. A file is replaced only when an earlier run of this script wrote it (its first
line says so); any other is refused in one line.
"""

from __future__ import annotations

import argparse
import csv
import re
import sys
from pathlib import Path
from types import SimpleNamespace

#: The first line of every SVG this script writes: a rerun replaces such a file, and no other.
MARK = "<!-- written by scripts/robot_matrix_figures.py; a rerun replaces this file -->"


def finished_run(table_dir: Path, seeds: list[int] | None = None):
    """The robot-matrix table in ``table_dir`` with every finished cell's metrics read, of
    ``seeds`` only when given."""
    import xrobot.arm.tables  # noqa: F401  (registers the robot's tables)
    from xrobot.errors import XRobotError
    from xrobot.safeio import read_json
    from xrobot.table import get_table, plan_table
    from xrobot.table.owner import TABLE_MANIFEST
    from xrobot.table.run import run_table

    manifest = table_dir / TABLE_MANIFEST
    if not manifest.is_file():
        raise XRobotError(f"{str(table_dir)!r} is not an xrobot table directory (no {TABLE_MANIFEST})")
    spec = read_json(manifest, what="table manifest")
    if spec.get("table") != "robots":
        raise XRobotError(f"{str(table_dir)!r} holds table {spec.get('table')!r}, not 'robots'")
    found = [re.fullmatch(r"target(\d+)_seed(\d+)", p.name) for p in table_dir.glob("*/*") if p.is_dir()]
    seeds = seeds or sorted({int(m.group(2)) for m in found if m}) or None
    targets = sorted({int(m.group(1)) for m in found if m}) or None
    run = plan_table(get_table("robots"), spec["protocol"], seeds=seeds, targets=targets, out=table_dir,
                     device="cpu", rows=spec["rows"])
    return run_table(run, report_only=True)


def cells_from_csv(path: Path, seeds: list[int] | None = None) -> list[SimpleNamespace]:
    """The finished pair cells a robots table's ``cells.csv`` records (of ``seeds`` only when
    given), as objects with the ``row``, ``variant``, ``seed``, ``target`` and ``metrics`` that
    :func:`figures` reads; a row label that is no pair of the robots table is refused."""
    import xrobot.arm.tables  # noqa: F401  (registers the robot's tables)
    from xrobot.errors import XRobotError, bad_choice
    from xrobot.table import get_family, get_table

    table = get_table("robots")
    rows = {get_family(table.family).row_label(r): r for r in table.rows}
    cells = []
    try:
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            if not {"row", "variant", "seed", "target", "success_rate"} <= set(reader.fieldnames or ()):
                raise XRobotError(f"{str(path)!r} is not a table's cells.csv (it needs the columns row, variant, "
                                  "seed, target and success_rate)")
            for line in reader:
                if line["row"] not in rows:
                    raise bad_choice(f"row of {path}", line["row"], list(rows))
                try:
                    seed, target = int(line["seed"]), int(line["target"])
                    metrics = {"success_rate": float(line["success_rate"])}
                    if line.get("source_success_rate"):
                        metrics["source_success_rate"] = float(line["source_success_rate"])
                except (TypeError, ValueError) as e:
                    raise XRobotError(f"{str(path)!r} line {reader.line_num}: not a cell's numbers ({e})") from None
                if seeds is None or seed in seeds:
                    cells.append(SimpleNamespace(row=dict(rows[line["row"]]), seed=seed, target=target,
                                                 variant=SimpleNamespace(label=line["variant"]), metrics=metrics))
    except UnicodeDecodeError:
        raise XRobotError(f"{str(path)!r} is not a table's cells.csv (not text)") from None
    return cells


def finished_cells(path: Path, seeds: list[int] | None = None) -> list:
    """The finished cells of a table directory or of a ``cells.csv`` file."""
    from xrobot.errors import XRobotError

    if not path.exists():
        raise XRobotError(f"{str(path)!r} does not exist; give a robots table directory or its cells.csv")
    if path.is_file() and path.suffix == ".csv":
        return cells_from_csv(path, seeds)
    return [c for c in finished_run(path, seeds).cells if c.metrics]


def merged_cells(paths: list[Path], seeds: list[int] | None = None) -> list:
    """Every input's finished cells; a cell (row, variant, seed, target) in two inputs is refused."""
    from xrobot.errors import XRobotError

    seen: dict[tuple, Path] = {}
    out = []
    for path in paths:
        for c in finished_cells(path, seeds):
            key = (c.row.get("controller"), c.row.get("src"), c.row.get("tgt"), c.variant.label, c.seed, c.target)
            if key in seen:
                raise XRobotError(f"cell {key[0]} {key[1]} -> {key[2]}, {key[3]!r}, seed {key[4]}, target {key[5]} "
                                  f"is in both {str(seen[key])!r} and {str(path)!r}; give each cell once")
            seen[key] = path
            out.append(c)
    return out


def figures(cells) -> dict[str, str]:
    """``{file name: SVG}``: one heatmap per controller and variant of the finished pair cells."""
    from xrobot.arm.matrix import MATRIX_ROBOTS, heatmap_svg, robot_matrix

    out = {}
    pairs = [c for c in cells if "src" in c.row and "tgt" in c.row]
    for controller in dict.fromkeys(c.row["controller"] for c in pairs):
        for variant in dict.fromkeys(c.variant.label for c in pairs if c.row["controller"] == controller):
            chosen = [c for c in pairs if c.row["controller"] == controller and c.variant.label == variant]
            slug = re.sub(r"[^a-z0-9]+", "-", variant.lower()).strip("-")
            out[f"robots-{controller}-{slug}.svg"] = heatmap_svg(f"{controller}: {variant}",
                                                                robot_matrix(chosen, MATRIX_ROBOTS))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tables", nargs="+", type=Path,
                    help="robot-matrix table directories (xrobot table robots --out) or their cells.csv files")
    ap.add_argument("--out", required=True, help="directory to write the SVG files into")
    ap.add_argument("--seeds", default=None, help="only these seeds' cells, e.g. 0 (default: every seed found)")
    a = ap.parse_args(argv)

    from xrobot.errors import XRobotError
    from xrobot.safeio import check_out_path, write_text_atomic

    try:
        out = check_out_path("--out", a.out)
        from xrobot.options import int_list

        seeds = int_list("--seeds", a.seeds)
        files = figures(merged_cells(a.tables, seeds))
        for name in files:
            path = out / name
            if path.exists() and not path.read_text(errors="replace").startswith(MARK):
                raise XRobotError(f"--out {str(path)!r} exists and was not written by this script; give another --out")
    except XRobotError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    for name, svg in files.items():
        write_text_atomic(out / name, MARK + "\n" + svg + "\n")
        print(out / name)
    return 0


if __name__ == "__main__":
    sys.exit(main())
