"""A table's outputs, from its cells' metrics: markdown, CSV (one line per cell) and an HTML page:
the protocol in prose, a bar chart per row (each variant's mean +- std over seeds x targets, its
value printed, the paper's mean beside it) and the results as sortable HTML tables."""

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


def _cell_minutes(metrics: dict) -> float | None:
    """A cell's cost: the minutes its run's phases took (data, training, evaluation; a reused
    alignment counts nothing)."""
    seconds = [p["seconds"] for p in (metrics.get("phases") or {}).values()
               if isinstance(p, dict) and isinstance(p.get("seconds"), (int, float))]
    return sum(seconds) / 60 if seconds else None


def _columns(run: TableRun) -> tuple:
    """The family's extra per-cell numbers, then every table's cost per cell."""
    return (*run.family.columns, ("minutes per cell", _cell_minutes))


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
    extra = _columns(run)
    lines = [f"# {run.table.title}", "",
             f"Protocol `{p.name}`: {p.description}. This table: seeds {', '.join(map(str, run.seeds))}; targets "
             + ", ".join(map(str, sorted({c.target for c in run.cells}))) + ".", f"Cells complete: {done}/{len(run.cells)}."]
    if command:
        lines.append(f"Command: `{command}`")
    head = ["row"] if any(c.row_label for c in run.cells) else []
    lines += ["", "| " + " | ".join(head + ["variant", run.table.success, "cells", "source's own success",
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
        lines += ["", "How the evaluated episodes on the target ended (fraction of each variant's episodes over its cells):", "",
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
                    *(label for label, _ in _columns(run)), *outcome_names, "run_dir"])
        for c in run.cells:
            if not c.metrics:
                continue
            m = c.metrics
            outcomes = (m.get("evaluation") or {}).get("outcomes", {})
            w.writerow([c.row_label, c.variant.label, c.seed, c.target, m["success_rate"],
                        m.get("source_success_rate", ""), *(fn(m) for _, fn in _columns(run)),
                        *(outcomes.get(k, "") for k in outcome_names), c.config.out])
        write_text_atomic(path, fh.getvalue())
    finally:
        fh.close()


#: Largest width of a chart (px): the page's text column, so that a 1280 px window shows it whole.
_CHART_MAX_WIDTH = 1100


def _wrap(text: str, chars: int, lines: int = 2) -> list[str]:
    """``text`` in at most ``lines`` lines of about ``chars`` characters (the last one cut with "…")."""
    words, out = text.split(), [""]
    for word in words:
        if out[-1] and len(out[-1]) + 1 + len(word) > chars:
            out.append("")
        out[-1] = f"{out[-1]} {word}".strip()
    if len(out) > lines:
        out = out[:lines]
        out[-1] = out[-1][: max(1, chars - 1)].rstrip() + "…"
    return [line if len(line) <= chars else line[: chars - 1] + "…" for line in out]


def _bar_chart(title: str, bars: list[tuple[str, float | None, float | None, float | None]], cells: int,
               axis: str) -> str:
    """An SVG bar chart: per bar (label, mean, std, the paper's mean), success on a 0-1 axis. Each
    bar's value is printed above it (a zero as a visible line on the axis with its "0.00"), the
    paper's mean is a red dash across the bar's slot with its number under the bar's label, and the
    legend says which is which. At most :data:`_CHART_MAX_WIDTH` wide; it scales down with the page."""
    left, right, top, plot_h = 56, 16, 34, 200
    n = max(len(bars), 1)
    slot = min(120.0, max(64.0, (_CHART_MAX_WIDTH - left - right) / n))
    w = int(left + right + slot * n)
    label_lines = 2
    bottom = 18 + 14 * label_lines + 16 + 44  # labels, the paper's number, the legend's two lines
    h = top + plot_h + bottom
    y = lambda v: top + plot_h * (1 - v)
    bar_w = min(60.0, slot * 0.55)
    esc = html.escape
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" class="bars" width="{w}" height="{h}" viewBox="0 0 {w} {h}" '
             f'role="img" aria-label="{esc(title)}" font-family="sans-serif" style="max-width:100%;height:auto">',
             f'<title>{esc(title)}</title>',
             f'<text class="title" x="{w / 2:.1f}" y="20" text-anchor="middle" font-size="14">{esc(title)}</text>']
    for tick in (0, 0.25, 0.5, 0.75, 1.0):
        parts.append(f'<line x1="{left}" x2="{w - right}" y1="{y(tick):.1f}" y2="{y(tick):.1f}" stroke="#ddd"/>'
                     f'<text x="{left - 6}" y="{y(tick) + 4:.1f}" text-anchor="end" font-size="11">{tick:g}</text>')
    parts.append(f'<line x1="{left}" x2="{w - right}" y1="{y(0):.1f}" y2="{y(0):.1f}" stroke="#444"/>')
    parts.append(f'<text x="14" y="{top + plot_h / 2:.1f}" font-size="11" '
                 f'transform="rotate(-90 14 {top + plot_h / 2:.1f})" text-anchor="middle">{esc(axis)}</text>')
    chars = max(8, int(slot / 6.2))
    values = []  # drawn last, over the paper's dashes (their halo keeps them legible)
    for i, (label, mean, std, paper) in enumerate(bars):
        cx = left + slot * (i + 0.5)
        x = cx - bar_w / 2
        if mean is not None:
            height = plot_h * mean
            if height >= 2:
                parts.append(f'<rect class="bar" x="{x:.1f}" y="{y(mean):.1f}" width="{bar_w:.1f}" '
                             f'height="{height:.1f}" fill="#4c78a8"><title>{esc(label)}: {mean:.2f} ± {std:.2f}'
                             f'</title></rect>')
            else:  # a zero (or near-zero) bar: a thick line on the axis, so that it is seen
                parts.append(f'<rect class="bar zero" x="{x:.1f}" y="{y(0) - 3:.1f}" width="{bar_w:.1f}" height="3" '
                             f'fill="#4c78a8"><title>{esc(label)}: {mean:.2f} ± {std:.2f}</title></rect>')
            lo, hi = max(0.0, mean - std), min(1.0, mean + std)
            if std > 0:
                parts.append(f'<line x1="{cx:.1f}" x2="{cx:.1f}" y1="{y(lo):.1f}" y2="{y(hi):.1f}" stroke="black"/>'
                             f'<line x1="{cx - 8:.1f}" x2="{cx + 8:.1f}" y1="{y(hi):.1f}" y2="{y(hi):.1f}" stroke="black"/>'
                             f'<line x1="{cx - 8:.1f}" x2="{cx + 8:.1f}" y1="{y(lo):.1f}" y2="{y(lo):.1f}" stroke="black"/>')
            # the value: inside the bar near its foot (clear of the whisker's caps and the paper's
            # dash, which lie higher), or just above a bar too short to hold it
            if height >= 24:
                values.append(f'<text class="value" x="{cx:.1f}" y="{y(0) - 7:.1f}" text-anchor="middle" '
                             f'font-size="12" font-weight="bold" fill="#fff" paint-order="stroke" stroke="#4c78a8" '
                             f'stroke-width="4">{mean:.2f}</text>')
            else:  # above the whisker's cap, which would cross it
                values.append(f'<text class="value" x="{cx:.1f}" y="{min(y(0) - 3, y(hi)) - 5:.1f}" '
                             f'text-anchor="middle" font-size="12" font-weight="bold" fill="#1d3557" '
                             f'paint-order="stroke" stroke="#fff" stroke-width="3">{mean:.2f}</text>')
        else:
            parts.append(f'<text class="value missing" x="{cx:.1f}" y="{y(0) - 6:.1f}" text-anchor="middle" '
                         f'font-size="11" fill="#888">no cells yet</text>')
        if paper is not None:
            parts.append(f'<line class="paper" x1="{cx - slot * 0.42:.1f}" x2="{cx + slot * 0.42:.1f}" '
                         f'y1="{y(paper):.1f}" y2="{y(paper):.1f}" stroke="#e45756" stroke-width="3" '
                         f'stroke-dasharray="6 3"><title>the paper: {paper:.2f}</title></line>')
        ly = top + plot_h + 16
        for j, line in enumerate(_wrap(label, chars, label_lines)):
            parts.append(f'<text class="label" x="{cx:.1f}" y="{ly + 13 * j:.1f}" text-anchor="middle" '
                         f'font-size="11">{esc(line)}</text>')
        if paper is not None:
            parts.append(f'<text class="paper-value" x="{cx:.1f}" y="{ly + 13 * label_lines + 2:.1f}" '
                         f'text-anchor="middle" font-size="11" fill="#c0392b">paper {paper:.2f}</text>')
    parts += values
    ly = h - 30
    parts.append(f'<g class="legend" font-size="11"><rect x="{left}" y="{ly - 9}" width="14" height="10" fill="#4c78a8"/>'
                 f'<text x="{left + 24}" y="{ly}">this package: mean ± std over {cells} cells (seeds × targets)</text>')
    if any(b[3] is not None for b in bars):
        parts.append(f'<line x1="{left - 4}" x2="{left + 18}" y1="{ly + 12}" y2="{ly + 12}" stroke="#e45756" '
                     f'stroke-width="3" stroke-dasharray="6 3"/><text x="{left + 24}" y="{ly + 16}">the paper\'s '
                     f'reported mean (its number under each label)</text>')
    parts.append("</g></svg>")
    return "".join(parts)


def _num(value: float | None) -> str:
    return "" if value is None else f"{value:.6g}"


_SORT_SCRIPT = """
for (const table of document.querySelectorAll("table.sortable")) {
  const heads = table.tHead.rows[0].cells;
  for (let i = 0; i < heads.length; i++) {
    const button = heads[i].querySelector("button");
    if (!button) continue;
    button.addEventListener("click", () => {
      const down = heads[i].getAttribute("aria-sort") === "ascending";
      for (const h of heads) h.removeAttribute("aria-sort");
      heads[i].setAttribute("aria-sort", down ? "descending" : "ascending");
      const key = (row) => {
        const cell = row.cells[i], v = cell.dataset.sort;
        return v === undefined ? cell.textContent.trim() : (v === "" ? NaN : Number(v));
      };
      const rows = Array.from(table.tBodies[0].rows);
      rows.sort((a, b) => {
        const x = key(a), y = key(b);
        if (typeof x === "number" && typeof y === "number") {
          if (isNaN(x)) return 1; if (isNaN(y)) return -1;
          return down ? y - x : x - y;
        }
        return down ? String(y).localeCompare(String(x)) : String(x).localeCompare(String(y));
      });
      for (const row of rows) table.tBodies[0].appendChild(row);
    });
  }
}
"""

_STYLE = """
body{font-family:sans-serif;margin:24px auto;max-width:1180px;padding:0 16px;color:#222;line-height:1.45}
h1{font-size:24px} h2{font-size:18px;margin-top:28px}
.protocol{max-width:75ch}
.charts{display:flex;flex-wrap:wrap;gap:12px 20px;align-items:flex-start}
.chart{margin:4px 0 12px}
table{border-collapse:collapse;width:100%;font-size:14px}
th,td{border:1px solid #ccc;padding:4px 8px;text-align:left;vertical-align:top}
thead th{background:#f4f4f4}
th button{all:unset;cursor:pointer;font-weight:bold}
th button::after{content:" \\2195";color:#999;font-weight:normal}
th[aria-sort=ascending] button::after{content:" \\2191"}
th[aria-sort=descending] button::after{content:" \\2193"}
td.num{text-align:right;white-space:nowrap;font-variant-numeric:tabular-nums}
td.per-cell{font-size:12px;color:#444}
code{background:#f4f4f4;padding:1px 4px;overflow-wrap:anywhere}
"""


def _html_table(head: list[str], rows: list[list[tuple[str, float | None]]], numeric: set[int],
                css: str = "results") -> str:
    """A sortable table: ``rows`` of (text, sort key) per column (numbers sort by their key)."""
    esc = html.escape
    ths = "".join(f'<th scope="col"><button type="button">{esc(h)}</button></th>' for h in head)
    body = []
    for row in rows:
        tds = []
        for i, (text, key) in enumerate(row):
            cls = ' class="num"' if i in numeric else (' class="per-cell"' if head[i].startswith("per cell") else "")
            sort = f' data-sort="{_num(key)}"' if i in numeric else ""
            tds.append(f"<td{cls}{sort}>{esc(text)}</td>")
        body.append("<tr>" + "".join(tds) + "</tr>")
    return (f'<table class="{css} sortable"><thead><tr>{ths}</tr></thead><tbody>' + "".join(body)
            + "</tbody></table>")


def _html(run: TableRun, command: str = "") -> str:
    """``table.html``: the protocol in prose, a bar chart per row, the results and the episodes'
    outcomes as sortable HTML tables (the same numbers as ``table.md``)."""
    esc = html.escape
    p = run.family.protocols[run.protocol]
    done = sum(c.metrics is not None for c in run.cells)
    targets = sorted({c.target for c in run.cells})
    groups = _groups(run)
    charts = []
    for row in dict.fromkeys(c.row_label for c in run.cells):
        bars, cells = [], 0
        for r, variant, finished in groups:
            if r != row:
                continue
            rates = [c.metrics["success_rate"] for c in finished]
            cells = max(cells, len(finished))
            ref = run.table.paper.get((row, variant))
            bars.append((variant, float(np.mean(rates)) if rates else None, float(np.std(rates)) if rates else None,
                         ref[0] if ref else None))
        charts.append(f'<div class="chart">{_bar_chart(row or run.table.title, bars, cells, run.table.success)}</div>')
    extra = _columns(run)
    has_row = any(c.row_label for c in run.cells)
    head = (["row"] if has_row else []) + ["variant", run.table.success, "cells", "source's own success",
                                            *(label for label, _ in extra), "per cell (seed/target: rate)", "paper"]
    numeric = {i for i, h in enumerate(head) if h not in ("row", "variant") and not h.startswith("per cell")}
    rows = []
    for row, variant, cells in groups:
        rates = [c.metrics["success_rate"] for c in cells]
        src = [c.metrics["source_success_rate"] for c in cells if "source_success_rate" in c.metrics]
        values = [[v for c in cells if (v := fn(c.metrics)) is not None] for _, fn in extra]
        ref = run.table.paper.get((row, variant))
        mean = lambda v: float(np.mean(v)) if v else None
        rows.append(([(row, None)] if has_row else []) + [
            (variant, None), (_stat(rates), mean(rates)), (str(len(cells)), len(cells)), (_stat(src), mean(src)),
            *((_stat(v), mean(v)) for v in values),
            (" ".join(f"{c.seed}/{c.target}: {c.metrics['success_rate']:.2f}" for c in cells), None),
            (_paper(run, row, variant), ref[0] if ref else None)])
    outcome_rows = [(row, variant, _outcomes(cells)) for row, variant, cells in groups]
    names = list(dict.fromkeys(k for _, _, o in outcome_rows for k in o))
    outcomes = ""
    if names:
        o_head = (["row"] if has_row else []) + ["variant", *names]
        o_rows = [([(row, None)] if has_row else []) + [(variant, None)] + [(f"{o.get(k, 0.0):.2f}", o.get(k, 0.0))
                                                                             for k in names]
                  for row, variant, o in outcome_rows if o]
        outcomes = ("<h2>How the evaluated episodes on the target ended</h2><p>The fraction of each variant's evaluation "
                    "episodes, over its cells, that ended each way.</p>"
                    + _html_table(o_head, o_rows, set(range(len(o_head) - len(names), len(o_head))), "outcomes"))
    failed = [c for c in run.cells if c.error]
    failures = ("<h2>Failed cells</h2><ul>" + "".join(f"<li><code>{esc(str(c.config.out))}</code>: {esc(c.error)}</li>"
                                                      for c in failed) + "</ul>") if failed else ""
    seeds = ", ".join(map(str, run.seeds))
    prose = (f"Each cell is one run: a seed and a target, trained and then evaluated on the target domain under the "
             f"<b>{esc(p.name)}</b> protocol: {esc(p.description.rstrip('.'))}. This table ran seeds {esc(seeds)} on "
             f"targets {esc(', '.join(map(str, targets)))}; {done} of its {len(run.cells)} cells are complete. "
             f"A bar is the mean {esc(run.table.success)} over a variant's complete cells, its whisker one standard "
             f"deviation; the red dash is the paper's reported mean, where the paper has one.")
    cmd = f"<p>Command: <code>{esc(command)}</code></p>" if command else ""
    return ("<!doctype html><html lang='en'><head><meta charset='utf-8'>"
            "<meta name='viewport' content='width=device-width, initial-scale=1'><title>"
            + esc(run.table.title) + f"</title><style>{_STYLE}</style></head><body>"
            f"<h1>{esc(run.table.title)}</h1><p class='protocol'>{prose}</p>{cmd}"
            f"<h2>{esc(run.table.success[:1].upper() + run.table.success[1:])}</h2><div class='charts'>" + "".join(charts) + "</div>"
            + "<h2>Results</h2><p>Click a column's name to sort by it. The same numbers are in "
              "<code>table.md</code>, and each cell's in <code>cells.csv</code>.</p>"
            + _html_table(head, rows, numeric) + outcomes + failures
            + f"<script>{_SORT_SCRIPT}</script></body></html>")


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
    page = _html(run, command)
    if sections:
        page = page.replace("</body>", "".join(h for _, h in sections) + "</body>", 1)
    write_text_atomic(run.out / "table.html", page)
    return run.out / "table.md"
