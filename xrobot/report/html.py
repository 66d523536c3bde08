"""A run's ``report.html``: the summary table, loss curves (inline SVG, no plotting dependency)
and every rollout video, readable straight from the run directory in a browser."""

from __future__ import annotations

import html
import json
import math
import os
from pathlib import Path
from typing import Mapping, Sequence

__all__ = ["svg_line_chart", "write_report"]

PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b")

#: Pixel layout of a chart: margins around the plot box (the y margin holds the tick labels and
#: the rotated axis label), the plot box's height, the legend's row height and an estimate of a
#: legend character's width at its 11 px font (sans-serif averages ~0.55 em).
_MARGIN = {"left": 70, "right": 16, "top": 30, "bottom": 44}
_PLOT_HEIGHT = 170
_LEGEND_ROW = 16
_CHAR_WIDTH = 6.4


def _nice_step(span: float, target: int) -> float:
    """A 1-2-2.5-5 x 10^k step that cuts ``span`` into at most about ``target`` intervals."""
    raw = span / max(1, target)
    mag = 10.0 ** math.floor(math.log10(raw))
    return next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw * (1 - 1e-9))


def _value_ticks(lo: float, hi: float, target: int = 5) -> tuple[list[float], int]:
    """Tick values covering ``[lo, hi]`` on a nice step (the first at or below ``lo``, the last at or
    above ``hi``), and the decimals their labels need."""
    step = _nice_step(hi - lo, target)
    first, last = math.floor(lo / step + 1e-9), math.ceil(hi / step - 1e-9)
    ticks = [k * step for k in range(first, last + 1)]
    decimals = max(0, -math.floor(math.log10(step) + 1e-9)) + (1 if round(step / 10.0 ** math.floor(
        math.log10(step)), 6) == 2.5 else 0)
    return ticks, decimals


def _tick_label(v: float, decimals: int, step: float) -> str:
    if abs(v) < step * 1e-6:
        return "0"
    if max(abs(v), step) >= 1e5 or step < 1e-4:
        return f"{v:.3g}"
    return f"{v:.{decimals}f}"


def _epoch_ticks(n: int, target: int = 6) -> list[int]:
    """Integer epochs 1..n to label: 1, then the multiples of a nice integer step up to n."""
    if n <= target:
        return list(range(1, n + 1))
    step = max(1, int(round(_nice_step(n - 1, target))))
    ticks = [1] + [k for k in range(step, n + 1, step) if k > 1]
    if ticks[-1] != n and n - ticks[-1] >= 0.5 * step:
        ticks.append(n)
    return ticks


def _legend_layout(names: Sequence[str], x0: float, width: float) -> list[tuple[float, int]]:
    """(x, row) of each legend entry, flowed left to right in rows no wider than ``width``."""
    out, x, row = [], x0, 0
    for name in names:
        w = 22 + _CHAR_WIDTH * len(name) + 14
        if x > x0 and x + w > x0 + width:
            x, row = x0, row + 1
        out.append((x, row))
        x += w
    return out


#: Title font size (px) and an estimate of its characters' width (sans-serif, ~0.55 em).
_TITLE_FONT = 13
_TITLE_CHAR_WIDTH = 7.2


def _lines(text: str, chars: int) -> list[str]:
    """``text`` broken at spaces into lines of at most ``chars`` characters (a longer word alone)."""
    out = [""]
    for word in text.split():
        if out[-1] and len(out[-1]) + 1 + len(word) > chars:
            out.append("")
        out[-1] = f"{out[-1]} {word}".strip()
    return out


def _quantity(title: str) -> str:
    """The y axis label a chart title implies: the part after its last ": ", up to a comment in
    parentheses or after a comma ("alignment: encoder gradient norm (one batch)" -> "encoder
    gradient norm")."""
    label = title.rsplit(": ", 1)[-1]
    for stop in (" (", ", "):
        label = label.split(stop, 1)[0]
    return label


def svg_line_chart(series: Mapping[str, Sequence[float]], title: str, width: int = 460,
                   x_label: str = "epoch", y_label: str | None = None) -> str:
    """An SVG line chart of one quantity: one or more series against their epoch (1, 2, ...).

    The plot box (``rect.plot-area``) carries tick marks and labels on both axes (``g.x-ticks``,
    ``g.y-ticks``) with light grid lines, the axis labels (``text.x-label``, ``text.y-label``:
    ``y_label``, by default the part of ``title`` after its last ``": "``), and the legend
    (``g.legend``) sits below the x axis label, outside the plot box. A title too long for the
    width wraps onto more lines (the plot moves down); a y label too long for the plot's height is
    cut with "…" (its whole text is the title). Non-finite values are left out (the line breaks
    there); a series with few points also gets a marker per point."""
    series = {str(k): [float(v) for v in vals] for k, vals in series.items() if len(vals)}
    if not series:
        return f"<p>{html.escape(title)}: no data</p>"
    y_label = _quantity(title) if y_label is None else y_label
    fit = int(_PLOT_HEIGHT / 6.0)  # a rotated 11 px label averages ~6 px a character
    if len(y_label) > fit:
        y_label = y_label[: fit - 1].rstrip() + "…"
    title_lines = _lines(title, int((width - 16) / _TITLE_CHAR_WIDTH))
    finite = [v for vals in series.values() for v in vals if math.isfinite(v)]
    lo, hi = (min(finite), max(finite)) if finite else (0.0, 1.0)
    if hi - lo < 1e-12 * max(1.0, abs(lo)):
        pad = abs(lo) * 0.1 or 1.0
        lo, hi = lo - pad, hi + pad
    ticks, decimals = _value_ticks(lo, hi)
    step = ticks[1] - ticks[0]
    lo, hi = ticks[0], ticks[-1]
    n = max(len(v) for v in series.values())
    ml, mr, mt, mb = (_MARGIN[k] for k in ("left", "right", "top", "bottom"))
    mt += (_TITLE_FONT + 3) * (len(title_lines) - 1)
    pw, ph = width - ml - mr, _PLOT_HEIGHT
    legend = _legend_layout(list(series), ml, pw)
    rows = 1 + max(r for _, r in legend)
    height = mt + ph + mb + rows * _LEGEND_ROW + 6
    sx = lambda e: ml + (pw * (e - 1) / (n - 1) if n > 1 else pw / 2)
    sy = lambda v: mt + ph * (hi - v) / (hi - lo)
    esc = html.escape
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" class="chart" width="{width}" height="{height}" '
             f'viewBox="0 0 {width} {height}" role="img" aria-label="{esc(title)}" font-family="sans-serif" '
             f'style="background:#fff;border:1px solid #ddd">',
             f'<title>{esc(title)}</title>',
             *(f'<text class="title" x="{width / 2:.1f}" y="{18 + (_TITLE_FONT + 3) * i}" text-anchor="middle" '
               f'font-size="{_TITLE_FONT}">{esc(line)}</text>' for i, line in enumerate(title_lines)),
             f'<rect class="plot-area" x="{ml}" y="{mt}" width="{pw}" height="{ph}" fill="none" stroke="#888"/>']
    parts.append('<g class="y-ticks" font-size="10" text-anchor="end">')
    for v in ticks:
        y = sy(v)
        parts.append(f'<line x1="{ml}" y1="{y:.1f}" x2="{ml + pw}" y2="{y:.1f}" stroke="#eee"/>'
                     f'<line x1="{ml - 4}" y1="{y:.1f}" x2="{ml}" y2="{y:.1f}" stroke="#888"/>'
                     f'<text x="{ml - 6}" y="{y + 3.5:.1f}">{_tick_label(v, decimals, step)}</text>')
    parts.append("</g>")
    parts.append('<g class="x-ticks" font-size="10" text-anchor="middle">')
    for e in _epoch_ticks(n):
        x = sx(e)
        parts.append(f'<line x1="{x:.1f}" y1="{mt + ph}" x2="{x:.1f}" y2="{mt + ph + 4}" stroke="#888"/>'
                     f'<text x="{x:.1f}" y="{mt + ph + 15}">{e}</text>')
    parts.append("</g>")
    parts.append(f'<text class="x-label" x="{ml + pw / 2:.1f}" y="{mt + ph + 31}" text-anchor="middle" '
                 f'font-size="11">{esc(x_label)}</text>')
    cy = mt + ph / 2
    parts.append(f'<text class="y-label" x="14" y="{cy:.1f}" transform="rotate(-90 14 {cy:.1f})" '
                 f'text-anchor="middle" font-size="11">{esc(y_label)}</text>')
    parts.append('<g class="series">')
    for j, (name, vals) in enumerate(series.items()):
        color = PALETTE[j % len(PALETTE)]
        runs, run = [], []
        for i, v in enumerate(vals):
            if math.isfinite(v):
                run.append(f"{sx(i + 1):.1f},{sy(v):.1f}")
            elif run:
                runs.append(run)
                run = []
        runs += [run] if run else []
        for r in runs:
            parts.append(f'<polyline fill="none" stroke="{color}" stroke-width="2" points="{" ".join(r)}"/>')
        if n <= 20:
            parts += [f'<circle cx="{pt.split(",")[0]}" cy="{pt.split(",")[1]}" r="2.5" fill="{color}"/>'
                      for r in runs for pt in r]
    parts.append("</g>")
    parts.append('<g class="legend" font-size="11">')
    top = mt + ph + mb
    for j, (name, (x, row)) in enumerate(zip(series, legend)):
        color = PALETTE[j % len(PALETTE)]
        y = top + row * _LEGEND_ROW + 8
        parts.append(f'<line x1="{x:.1f}" y1="{y:.1f}" x2="{x + 18:.1f}" y2="{y:.1f}" stroke="{color}" '
                     f'stroke-width="2"/><text x="{x + 22:.1f}" y="{y + 4:.1f}" fill="#222">{esc(name)}</text>')
    parts.append("</g></svg>")
    return "".join(parts)


def _table(rows: Sequence[tuple[str, object]]) -> str:
    body = "".join(f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(str(v))}</td></tr>" for k, v in rows)
    return f"<table>{body}</table>"


def _chart_figure(chart: tuple) -> str:
    """One chart of the report: ``(title, series)`` or ``(title, series, note)``, the note a line
    under it on what the curve looks like when training is healthy."""
    title, series, *rest = chart
    note = f'<figcaption class="healthy">{html.escape(rest[0])}</figcaption>' if rest and rest[0] else ""
    return f'<figure class="chart-box">{svg_line_chart(series, title)}{note}</figure>'


def write_report(run_dir: str | os.PathLike, metrics: dict, config: dict,
                 summary_rows: Sequence[tuple[str, object]], charts: Sequence[tuple],
                 figures: Sequence[tuple[str, str]] = ()) -> Path:
    """Write ``run_dir/report.html``; video paths in ``metrics['evaluation']`` are made relative.
    ``charts``: ``(title, series)`` or ``(title, series, note)``, the note printed under the chart
    (what it looks like when training is healthy). ``figures`` are extra ``(title, html)`` sections
    (e.g. an inline SVG) placed after the charts."""
    run_dir = Path(run_dir)
    evaluation = metrics.get("evaluation") or {}
    videos = []
    for ep in evaluation.get("episodes", []):
        if ep.get("video"):
            rel = os.path.relpath(ep["video"], run_dir)
            verdict = ep.get("outcome") or ("unstable" if ep["unstable"] else
                                            ("success" if ep["success"] else "failure"))
            videos.append(f'<figure><video src="{html.escape(rel)}" controls muted loop preload="metadata" '
                          f'width="192"></video><figcaption>episode {ep["index"]}: {verdict}</figcaption></figure>')
    chart_html = "".join(_chart_figure(chart) for chart in charts)
    doc = f"""<!doctype html>
<html><head><meta charset="utf-8"><title>xrobot run {html.escape(run_dir.name)}</title>
<style>body{{font-family:sans-serif;margin:24px;max-width:1100px}} table{{border-collapse:collapse}}
th,td{{border:1px solid #ccc;padding:4px 8px;text-align:left}} th{{background:#f4f4f4}}
figure{{display:inline-block;margin:4px}} figcaption{{font-size:12px;text-align:center}}
figure.chart-box{{margin:0;width:462px}} figcaption.healthy{{text-align:left;color:#444;padding:4px 2px}}
video{{max-width:100%;height:auto}}
.charts{{display:flex;flex-wrap:wrap;gap:10px;align-items:flex-start}}</style></head><body>
<h1>xrobot run: {html.escape(run_dir.name)}</h1>
<h2>Summary</h2>{_table(summary_rows)}
<h2>Training</h2><div class="charts">{chart_html}</div>
{"".join(f"<h2>{html.escape(t)}</h2>{body}" for t, body in figures)}
<h2>Rollouts ({len(videos)} videos)</h2><div>{"".join(videos) or "<p>no videos recorded</p>"}</div>
<h2>Configuration</h2><pre>{html.escape(json.dumps(config, indent=2))}</pre>
</body></html>"""
    from xrobot.safeio import write_text_atomic

    return write_text_atomic(run_dir / "report.html", doc)
