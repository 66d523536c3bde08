"""A table's outputs, from its cells' metrics: markdown, CSV (one line per cell) and an HTML page
with a bar chart per row (each variant's mean +- std over seeds x targets, the paper's beside it)."""

from __future__ import annotations

import csv
import html
import io
import shlex
from pathlib import Path

import numpy as np

from xrobot.safeio import write_text_atomic
from xrobot.table.run import TableRun

__all__ = ["write_table", "table_markdown"]


def _groups(run: TableRun) -> list[tuple[str, str, list]]:
    """(row label, variant label, its finished cells) in the table's order."""
    out, seen = [], set()
    for c in run.cells:
        key = (c.row_label, c.variant.label)
        if key not in seen:
            seen.add(key)
            out.append((*key, [x for x in run.cells if (x.row_label, x.variant.label) == key and x.metrics]))
    return out


def _stat(values: list[float]) -> str:
    return "—" if not values else f"{np.mean(values):.2f} ± {np.std(values):.2f}"


def _paper(run: TableRun, row: str, variant: str) -> str:
    ref = run.table.paper.get((row, variant))
    if ref is None:
        return "—"
    return f"{ref[0]:.2f}" + (f" ± {ref[1]:.2f}" if ref[1] is not None else "")


def _outcomes(cells: list) -> dict[str, float]:
    total: dict[str, int] = {}
    for c in cells:  # in the order the evaluation lists them
        for name, n in (c.metrics.get("evaluation") or {}).get("outcomes", {}).items():
            total[name] = total.get(name, 0) + n
    n = sum(total.values())
    return {k: v / n for k, v in total.items()} if n else {}


def table_markdown(run: TableRun, command: str = "") -> str:
    p = run.family.protocols[run.protocol]
    done = sum(c.metrics is not None for c in run.cells)
    extra = run.family.columns
    lines = [f"# {run.table.title}", "",
             f"Protocol `{p.name}`: {p.description}. This table: seeds {', '.join(map(str, run.seeds))}; targets "
             + ", ".join(map(str, sorted({c.target for c in run.cells}))) + ".", f"Cells complete: {done}/{len(run.cells)}."]
    if command:
        lines.append(f"Command: `{command}`")
    head = ["row"] if any(c.row_label for c in run.cells) else []
    lines += ["", "| " + " | ".join(head + ["variant", "zero-shot success", "cells", "source's own success",
                                            *(label for label, _ in extra), "per cell (seed/target: rate)", "paper"])
              + " |", "|" + "---|" * (len(head) + 6 + len(extra))]
    for row, variant, cells in _groups(run):
        rates = [c.metrics["success_rate"] for c in cells]
        src = [c.metrics["source_success_rate"] for c in cells if "source_success_rate" in c.metrics]
        values = [_stat([v for c in cells if (v := fn(c.metrics)) is not None]) for _, fn in extra]
        per = " ".join(f"{c.seed}/{c.target}: {c.metrics['success_rate']:.2f}" for c in cells)
        lines.append("| " + " | ".join(([row] if head else []) + [variant, _stat(rates), str(len(cells)), _stat(src),
                                                                   *values, per, _paper(run, row, variant)]) + " |")
    outcome_rows = [(row, variant, _outcomes(cells)) for row, variant, cells in _groups(run)]
    names = list(dict.fromkeys(k for _, _, o in outcome_rows for k in o))
    if names:
        lines += ["", "How the zero-shot episodes ended (fraction of each variant's episodes over its cells):", "",
                  "| " + " | ".join(head + ["variant", *names]) + " |", "|" + "---|" * (len(head) + 1 + len(names))]
        for row, variant, o in outcome_rows:
            if o:
                lines.append("| " + " | ".join(([row] if head else []) + [variant] +
                                               [f"{o.get(k, 0.0):.2f}" for k in names]) + " |")
    failed = [c for c in run.cells if c.error]
    if failed:
        lines += ["", "Failed cells: " + "; ".join(f"{c.config.out}: {c.error}" for c in failed)]
    return "\n".join(lines) + "\n"


def _csv(run: TableRun, path: Path) -> None:
    outcome_names = list(dict.fromkeys(k for c in run.cells if c.metrics
                                       for k in (c.metrics.get("evaluation") or {}).get("outcomes", {})))
    fh = io.StringIO(newline="")
    try:
        w = csv.writer(fh)
        w.writerow(["row", "variant", "seed", "target", "success_rate", "source_success_rate",
                    *(label for label, _ in run.family.columns), *outcome_names, "run_dir"])
        for c in run.cells:
            if not c.metrics:
                continue
            m = c.metrics
            outcomes = (m.get("evaluation") or {}).get("outcomes", {})
            w.writerow([c.row_label, c.variant.label, c.seed, c.target, m["success_rate"],
                        m.get("source_success_rate", ""), *(fn(m) for _, fn in run.family.columns),
                        *(outcomes.get(k, "") for k in outcome_names), c.config.out])
        write_text_atomic(path, fh.getvalue())
    finally:
        fh.close()


def _bar_chart(title: str, bars: list[tuple[str, float | None, float | None, float | None]]) -> str:
    """An SVG bar chart: per bar (label, mean, std, the paper's mean), success on a 0-1 axis."""
    w, h, left, bottom, top = 120 * max(len(bars), 1) + 80, 260, 50, 60, 30
    plot_h = h - bottom - top
    y = lambda v: top + plot_h * (1 - v)
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" role="img">',
             f'<text x="{w / 2}" y="18" text-anchor="middle" font-size="14">{html.escape(title)}</text>']
    for tick in (0, 0.25, 0.5, 0.75, 1.0):
        parts.append(f'<line x1="{left}" x2="{w - 20}" y1="{y(tick)}" y2="{y(tick)}" stroke="#ddd"/>'
                     f'<text x="{left - 6}" y="{y(tick) + 4}" text-anchor="end" font-size="11">{tick:g}</text>')
    parts.append(f'<text x="14" y="{top + plot_h / 2}" font-size="11" transform="rotate(-90 14 {top + plot_h / 2})" '
                 f'text-anchor="middle">zero-shot success</text>')
    for i, (label, mean, std, paper) in enumerate(bars):
        x = left + 20 + 120 * i
        if mean is not None:
            parts.append(f'<rect x="{x}" y="{y(mean)}" width="60" height="{plot_h * mean}" fill="#4c78a8">'
                         f'<title>{html.escape(label)}: {mean:.2f} ± {std:.2f}</title></rect>')
            lo, hi = max(0.0, mean - std), min(1.0, mean + std)
            parts.append(f'<line x1="{x + 30}" x2="{x + 30}" y1="{y(lo)}" y2="{y(hi)}" stroke="black"/>'
                         f'<line x1="{x + 22}" x2="{x + 38}" y1="{y(hi)}" y2="{y(hi)}" stroke="black"/>'
                         f'<line x1="{x + 22}" x2="{x + 38}" y1="{y(lo)}" y2="{y(lo)}" stroke="black"/>')
        if paper is not None:
            parts.append(f'<line x1="{x - 4}" x2="{x + 64}" y1="{y(paper)}" y2="{y(paper)}" stroke="#e45756" '
                         f'stroke-width="3" stroke-dasharray="6 3"><title>paper: {paper:.2f}</title></line>')
        parts.append(f'<text x="{x + 30}" y="{h - bottom + 16}" text-anchor="middle" font-size="11">'
                     f'{html.escape(label[:18])}</text>')
    parts.append(f'<text x="{w - 20}" y="{h - 12}" text-anchor="end" font-size="11">bars: mean ± std over seeds x '
                 f'targets; red dashes: the paper</text></svg>')
    return "".join(parts)


def _html(run: TableRun, markdown: str) -> str:
    charts = []
    rows = list(dict.fromkeys(c.row_label for c in run.cells))
    for row in rows:
        bars = []
        for r, variant, cells in _groups(run):
            if r != row:
                continue
            rates = [c.metrics["success_rate"] for c in cells]
            ref = run.table.paper.get((row, variant))
            bars.append((variant, float(np.mean(rates)) if rates else None, float(np.std(rates)) if rates else None,
                         ref[0] if ref else None))
        charts.append(_bar_chart(f"{run.table.title}{' — ' + row if row else ''}", bars))
    return ("<!doctype html><html><head><meta charset='utf-8'><title>" + html.escape(run.table.title) +
            "</title></head><body>" + "".join(f"<div>{c}</div>" for c in charts) +
            f"<pre>{html.escape(markdown)}</pre></body></html>")


def write_table(run: TableRun, argv: list[str] | None = None) -> Path:
    """``table.md``, ``cells.csv`` and ``table.html`` under the table's ``out`` (each written
    atomically, into a directory that is this table's: :func:`xrobot.table.owner.check_table_dir`);
    returns the markdown's path."""
    from xrobot.table.owner import check_table_dir, write_table_manifest

    check_table_dir(run)
    write_table_manifest(run)
    command = "xrobot table " + " ".join(shlex.quote(a) for a in argv) if argv is not None else ""
    text = table_markdown(run, command)
    sections = run.family.report_sections(run)  # the family's own (the robot's pair matrices)
    text += "".join("\n" + md + "\n" for md, _ in sections)
    write_text_atomic(run.out / "table.md", text)
    _csv(run, run.out / "cells.csv")
    page = _html(run, text)
    if sections:
        page = page.replace("</body>", "".join(h for _, h in sections) + "</body>", 1)
    write_text_atomic(run.out / "table.html", page)
    return run.out / "table.md"
