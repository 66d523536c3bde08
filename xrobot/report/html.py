"""A run's ``report.html``: the summary table, loss curves (inline SVG, no plotting dependency)
and every rollout video, readable straight from the run directory in a browser."""

from __future__ import annotations

import html
import json
import os
from pathlib import Path
from typing import Mapping, Sequence

__all__ = ["svg_line_chart", "write_report"]

PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b")


def svg_line_chart(series: Mapping[str, Sequence[float]], title: str, width: int = 420,
                   height: int = 220) -> str:
    """A small SVG line chart of one or more series against their index (epoch)."""
    series = {k: [float(v) for v in vals] for k, vals in series.items() if len(vals)}
    pad = 52
    if not series:
        return f"<p>{html.escape(title)}: no data</p>"
    lo = min(min(v) for v in series.values())
    hi = max(max(v) for v in series.values())
    if hi - lo < 1e-12:
        hi = lo + 1.0
    n = max(len(v) for v in series.values())
    sx = lambda i: pad + (width - 2 * pad) * (i / max(1, n - 1))
    sy = lambda v: height - pad + (pad * 2 - height) * ((v - lo) / (hi - lo))
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
             f'style="background:#fff;border:1px solid #ddd">',
             f'<text x="{width / 2}" y="16" text-anchor="middle" font-size="13">{html.escape(title)}</text>',
             f'<line x1="{pad}" y1="{height - pad}" x2="{width - pad}" y2="{height - pad}" stroke="#888"/>',
             f'<line x1="{pad}" y1="{pad}" x2="{pad}" y2="{height - pad}" stroke="#888"/>',
             f'<text x="{pad - 4}" y="{pad + 4}" text-anchor="end" font-size="10">{hi:.3g}</text>',
             f'<text x="{pad - 4}" y="{height - pad}" text-anchor="end" font-size="10">{lo:.3g}</text>',
             f'<text x="{width - pad}" y="{height - pad + 14}" text-anchor="end" font-size="10">epoch {n}</text>']
    for j, (name, vals) in enumerate(series.items()):
        color = PALETTE[j % len(PALETTE)]
        pts = " ".join(f"{sx(i):.1f},{sy(v):.1f}" for i, v in enumerate(vals))
        parts.append(f'<polyline fill="none" stroke="{color}" stroke-width="2" points="{pts}"/>')
        parts.append(f'<text x="{pad + 6}" y="{pad + 14 * (j + 1)}" font-size="11" fill="{color}">'
                     f'{html.escape(name)}</text>')
    parts.append("</svg>")
    return "".join(parts)


def _table(rows: Sequence[tuple[str, object]]) -> str:
    body = "".join(f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(str(v))}</td></tr>" for k, v in rows)
    return f"<table>{body}</table>"


def write_report(run_dir: str | os.PathLike, metrics: dict, config: dict,
                 summary_rows: Sequence[tuple[str, object]], charts: Sequence[tuple[str, dict]],
                 figures: Sequence[tuple[str, str]] = ()) -> Path:
    """Write ``run_dir/report.html``; video paths in ``metrics['evaluation']`` are made relative.
    ``figures`` are extra ``(title, html)`` sections (e.g. an inline SVG) placed after the charts."""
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
    chart_html = "".join(svg_line_chart(series, title) for title, series in charts)
    doc = f"""<!doctype html>
<html><head><meta charset="utf-8"><title>xrobot run {html.escape(run_dir.name)}</title>
<style>body{{font-family:sans-serif;margin:24px;max-width:1100px}} table{{border-collapse:collapse}}
th,td{{border:1px solid #ccc;padding:4px 8px;text-align:left}} th{{background:#f4f4f4}}
figure{{display:inline-block;margin:4px}} figcaption{{font-size:12px;text-align:center}}
.charts svg{{margin:6px}}</style></head><body>
<h1>xrobot run: {html.escape(run_dir.name)}</h1>
<h2>Summary</h2>{_table(summary_rows)}
<h2>Training</h2><div class="charts">{chart_html}</div>
{"".join(f"<h2>{html.escape(t)}</h2>{body}" for t, body in figures)}
<h2>Rollouts ({len(videos)} videos)</h2><div>{"".join(videos) or "<p>no videos recorded</p>"}</div>
<h2>Configuration</h2><pre>{html.escape(json.dumps(config, indent=2))}</pre>
</body></html>"""
    path = run_dir / "report.html"
    path.write_text(doc)
    return path
