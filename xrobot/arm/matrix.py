"""``xrobot table robots``: any arm to any other, as a matrix of ordered robot pairs.

Each row of the table is one ordered pair under one controller (``{"controller", "src", "tgt"}``);
its cells are the controller's default recipe (and, under OSC, the shared-feature calibration row).
This module turns the finished cells into matrices, source robot by target robot:

* off the diagonal, the zero-shot success on the target robot, averaged over the pair's cells
  (seeds x target tasks);
* on the diagonal, the source robot's own success on the target task (``source_success_rate``),
  averaged over every cell whose source it is: the ceiling a transfer from it can reach;

and draws each as a heatmap with the numbers in its cells (:func:`heatmap_svg`). The matrices go
into ``table.md`` and ``table.html`` beside the table's usual rows (:func:`matrix_sections`), one
per controller and variant, with their off-diagonal means and, per pair that falls short, what
fails first (:func:`first_failure`).
"""

from __future__ import annotations

import html
from typing import Iterable, Mapping, Sequence

import numpy as np

from xrobot.arm.envs.robots import CONTROLLERS, NO_EXPERT_ROBOTS, SUPPORTED_ROBOTS

__all__ = ["MATRIX_ROBOTS", "pair_rows", "pair_label", "RobotMatrix", "robot_matrix", "first_failure",
           "matrix_markdown", "heatmap_svg", "matrix_sections", "SHORT_OF"]

#: The robots a matrix runs over: every supported robot the scripted expert collects on.
MATRIX_ROBOTS = tuple(r for r in SUPPORTED_ROBOTS if r not in NO_EXPERT_ROBOTS)

#: A pair whose zero-shot success is below this is named with what fails first.
SHORT_OF = 0.5


def pair_rows(robots: Sequence[str] = MATRIX_ROBOTS, controllers: Iterable[str] = tuple(CONTROLLERS)) -> tuple[dict, ...]:
    """Every ordered pair of different ``robots`` under each controller, as table rows."""
    return tuple({"controller": c, "src": a, "tgt": b} for c in controllers for a in robots for b in robots if a != b)


def pair_label(row: Mapping) -> str:
    """``"osc Panda -> IIWA"``: a pair row's label (and, made plain, its cells' folder)."""
    return f"{row['controller']} {row['src']} -> {row['tgt']}"


class RobotMatrix:
    """Success by source (rows) and target (columns) robot; ``None`` where no cell finished.

    ``values[i][j]`` is the mean over ``counts[i][j]`` cells; the diagonal is the source's own rate."""

    def __init__(self, robots: Sequence[str], values: list[list[float | None]], counts: list[list[int]]):
        self.robots, self.values, self.counts = tuple(robots), values, counts

    def off_diagonal(self) -> list[float]:
        n = len(self.robots)
        return [v for i in range(n) for j in range(n) if i != j and (v := self.values[i][j]) is not None]

    def mean(self) -> float | None:
        """Mean over the finished off-diagonal cells (the transfers)."""
        off = self.off_diagonal()
        return float(np.mean(off)) if off else None

    def worst(self) -> float | None:
        off = self.off_diagonal()
        return min(off) if off else None


def robot_matrix(cells: Iterable, robots: Sequence[str]) -> RobotMatrix:
    """The matrix of finished table cells (objects with ``row`` and ``metrics``, as
    :class:`xrobot.table.run.Cell`): zero-shot rate per pair, the source's own rate on the diagonal."""
    index = {r: i for i, r in enumerate(robots)}
    n = len(robots)
    sums = [[[] for _ in range(n)] for _ in range(n)]
    for c in cells:
        if not c.metrics or c.row.get("src") not in index or c.row.get("tgt") not in index:
            continue
        i, j = index[c.row["src"]], index[c.row["tgt"]]
        sums[i][j].append(float(c.metrics["success_rate"]))
        if "source_success_rate" in c.metrics:
            sums[i][i].append(float(c.metrics["source_success_rate"]))
    values = [[float(np.mean(v)) if v else None for v in row] for row in sums]
    return RobotMatrix(robots, values, [[len(v) for v in row] for row in sums])


def first_failure(cells: Sequence) -> str:
    """What fails first in a pair's finished cells: the source robot's own imitation (its rate on
    the target task below :data:`SHORT_OF`), else the commonest way the zero-shot episodes ended
    short of success (``missed`` the cube, ``no_grasp``, ``not_lifted``, ``unstable``)."""
    done = [c.metrics for c in cells if c.metrics]
    source = [m["source_success_rate"] for m in done if "source_success_rate" in m]
    if source and np.mean(source) < SHORT_OF:
        return f"the source's own imitation ({np.mean(source):.2f})"
    counts: dict[str, int] = {}
    for m in done:
        for name, k in (m.get("evaluation") or {}).get("outcomes", {}).items():
            if name != "success":
                counts[name] = counts.get(name, 0) + int(k)
    if not counts or not any(counts.values()):
        return "—"
    name = max(counts, key=lambda k: counts[k])
    return {"missed": "the reach (missed the cube)", "no_grasp": "the grasp (never held it)",
            "not_lifted": "the hold (held, not lifted)", "unstable": "the physics (unstable)"}.get(name, name)


def matrix_markdown(title: str, m: RobotMatrix) -> str:
    """A markdown matrix: source robots down, target robots across, the diagonal in italics."""
    cell = lambda i, j: ("—" if m.values[i][j] is None else
                         (f"*{m.values[i][j]:.2f}*" if i == j else f"{m.values[i][j]:.2f}"))
    lines = [f"### {title}", "", "| source \\ target | " + " | ".join(m.robots) + " |",
             "|---|" + "---:|" * len(m.robots)]
    for i, r in enumerate(m.robots):
        lines.append(f"| **{r}** | " + " | ".join(cell(i, j) for j in range(len(m.robots))) + " |")
    mean, worst = m.mean(), m.worst()
    done, pairs = len(m.off_diagonal()), len(m.robots) * (len(m.robots) - 1)
    # a column the table has not run yet (the calibration, say) reads as not run, not as failed
    summary = (f"Off-diagonal: not run yet (none of the {pairs} pairs has a finished cell)" if mean is None else
               f"Off-diagonal: {done} of {pairs} pairs finished, mean {mean:.2f}, worst {worst:.2f}")
    lines += ["", summary + "; diagonal (italics): the source robot's own success on the target task."]
    return "\n".join(lines)


def _colour(v: float) -> str:
    """White (0) to dark blue (1), on a light-to-dark ramp readable under black or white text."""
    v = min(max(v, 0.0), 1.0)
    lo, hi = np.array([247, 251, 255]), np.array([8, 48, 107])
    r, g, b = (lo + (hi - lo) * v).round().astype(int)
    return f"#{r:02x}{g:02x}{b:02x}"


def heatmap_svg(title: str, m: RobotMatrix) -> str:
    """An SVG heatmap of ``m``: one square per (source, target), its rate written in it; the
    diagonal (the source's own rate) outlined, cells without a finished run grey with a dash."""
    n, size, left, top = len(m.robots), 56, 90, 60
    w, h = left + n * size + 20, top + n * size + 40
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" role="img" class="heatmap">',
             f'<text x="{w / 2}" y="16" text-anchor="middle" font-size="14">{html.escape(title)}</text>',
             f'<text x="{left + n * size / 2}" y="34" text-anchor="middle" font-size="11">target robot</text>',
             f'<text x="12" y="{top + n * size / 2}" font-size="11" text-anchor="middle" '
             f'transform="rotate(-90 12 {top + n * size / 2})">source robot</text>']
    for j, r in enumerate(m.robots):
        parts.append(f'<text x="{left + j * size + size / 2}" y="{top - 6}" text-anchor="middle" '
                     f'font-size="11">{html.escape(r)}</text>')
    for i, r in enumerate(m.robots):
        y = top + i * size
        parts.append(f'<text x="{left - 6}" y="{y + size / 2 + 4}" text-anchor="end" font-size="11">{html.escape(r)}</text>')
        for j in range(n):
            x, v = left + j * size, m.values[i][j]
            fill = "#dddddd" if v is None else _colour(v)
            stroke = ' stroke="#e45756" stroke-width="3"' if i == j else ' stroke="white"'
            what = "own rate" if i == j else "zero-shot"
            tip = (f"{m.robots[i]} -> {m.robots[j]}: " if i != j else f"{m.robots[i]} {what}: ") + \
                  ("no finished cell" if v is None else f"{v:.2f} over {m.counts[i][j]} cell(s)")
            parts.append(f'<rect x="{x}" y="{y}" width="{size}" height="{size}" fill="{fill}"{stroke}>'
                         f'<title>{html.escape(tip)}</title></rect>')
            text = "—" if v is None else f"{v:.2f}"
            ink = "white" if v is not None and v > 0.55 else "black"
            parts.append(f'<text x="{x + size / 2}" y="{y + size / 2 + 5}" text-anchor="middle" font-size="14" '
                         f'fill="{ink}">{text}</text>')
    mean = m.mean()
    parts.append(f'<text x="{left}" y="{h - 12}" font-size="11">off-diagonal mean '
                 f'{"—" if mean is None else f"{mean:.2f}"}; outlined diagonal: the source robot\'s own rate</text>')
    parts.append("</svg>")
    return "".join(parts)


def matrix_sections(cells: Sequence, robots: Sequence[str] = MATRIX_ROBOTS) -> list[tuple[str, str]]:
    """``(markdown, html)`` per controller and variant of the pair rows in ``cells``: the matrix,
    its heatmap, and the pairs below :data:`SHORT_OF` with what fails first."""
    pair_cells = [c for c in cells if "src" in c.row and "tgt" in c.row]
    out = []
    for controller in dict.fromkeys(c.row["controller"] for c in pair_cells):
        for variant in dict.fromkeys(c.variant.label for c in pair_cells if c.row["controller"] == controller):
            chosen = [c for c in pair_cells if c.row["controller"] == controller and c.variant.label == variant]
            m = robot_matrix(chosen, robots)
            title = f"{controller}: {variant}"
            md = [matrix_markdown(title, m)]
            short = []
            for a in robots:
                for b in robots:
                    pair = [c for c in chosen if (c.row["src"], c.row["tgt"]) == (a, b) and c.metrics]
                    rates = [c.metrics["success_rate"] for c in pair]
                    if rates and np.mean(rates) < SHORT_OF:
                        short.append(f"{a} -> {b} {np.mean(rates):.2f}: {first_failure(pair)}")
            if short:
                md += ["", f"Pairs below {SHORT_OF:g}, with what fails first: " + "; ".join(short) + "."]
            text = "\n".join(md)
            out.append((text, f"<section class='robot-matrix'>{heatmap_svg(title, m)}"
                              f"<pre>{html.escape(text)}</pre></section>"))
    return out
