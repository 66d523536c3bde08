"""report.html's charts: plain SVG, one quantity each, ticks and labels on both axes, the legend
outside the plot box (checked on the SVG's structure; the page itself was looked at in headless
Chromium, see the closing note of issue #29)."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from xrobot.report import svg_line_chart, write_report

NS = {"s": "http://www.w3.org/2000/svg"}


def _parse(svg: str) -> ET.Element:
    return ET.fromstring(svg)


def _box(root):
    r = root.find("s:rect[@class='plot-area']", NS)
    x, y, w, h = (float(r.get(k)) for k in ("x", "y", "width", "height"))
    return x, y, x + w, y + h


def _group(root, name):
    g = root.find(f"s:g[@class='{name}']", NS)
    assert g is not None, name
    return g


def _points(root):
    for line in root.iter("{http://www.w3.org/2000/svg}polyline"):
        for pt in line.get("points").split():
            yield tuple(float(v) for v in pt.split(","))


def test_legend_sits_outside_the_plot_box_and_inside_the_picture():
    series = {"bc_loss": [1.2, 0.8, 0.5, 0.4], "bc_loss_domain0": [1.0, 0.7, 0.45, 0.35],
              "bc_loss_domain1": [1.4, 0.9, 0.55, 0.45]}
    root = _parse(svg_line_chart(series, "alignment: BC loss"))
    x0, y0, x1, y1 = _box(root)
    width, height = float(root.get("width")), float(root.get("height"))
    legend = _group(root, "legend")
    texts = legend.findall("s:text", NS)
    assert [t.text for t in texts] == list(series)
    for el in list(legend):
        ys = [float(el.get(k)) for k in ("y", "y1", "y2") if el.get(k) is not None]
        xs = [float(el.get(k)) for k in ("x", "x1", "x2") if el.get(k) is not None]
        assert min(ys) > y1 + 20, "legend entries lie below the plot box and its x axis labels"
        assert max(ys) < height and min(xs) >= 0 and max(xs) < width
    # the curves stay inside the plot box
    for x, y in _points(root):
        assert x0 - 1e-6 <= x <= x1 + 1e-6 and y0 - 1e-6 <= y <= y1 + 1e-6


def test_axes_have_ticks_and_labels():
    vals = [2.31, 1.7, 1.1, 0.62, 0.4, 0.33, 0.31]
    root = _parse(svg_line_chart({"bc_loss": vals}, "adaptation: BC loss"))
    x0, y0, x1, y1 = _box(root)
    assert root.find("s:text[@class='x-label']", NS).text == "epoch"
    assert root.find("s:text[@class='y-label']", NS).text == "BC loss"
    assert root.find("s:text[@class='title']", NS).text == "adaptation: BC loss"
    y_ticks = _group(root, "y-ticks").findall("s:text", NS)
    labels = [float(t.text) for t in y_ticks]
    assert len(labels) >= 3 and labels == sorted(labels)
    assert labels[0] <= min(vals) and labels[-1] >= max(vals)  # the ticks span the data
    steps = np.diff(labels)
    np.testing.assert_allclose(steps, steps[0])  # evenly spaced
    ys = [float(t.get("y")) for t in y_ticks]
    assert ys == sorted(ys, reverse=True) and all(y0 <= y - 3.5 + 1e-6 <= y1 + 1e-6 for y in ys)
    x_ticks = [int(t.text) for t in _group(root, "x-ticks").findall("s:text", NS)]
    assert x_ticks == [1, 2, 3, 4, 5, 6, 7]
    long = _parse(svg_line_chart({"loss": list(np.linspace(1, 0, 120))}, "alignment: loss"))
    x_ticks = [int(t.text) for t in _group(long, "x-ticks").findall("s:text", NS)]
    assert x_ticks[0] == 1 and x_ticks[-1] == 120 and 4 <= len(x_ticks) <= 8


@pytest.mark.parametrize("vals", [[3e-6, 1e-6, 2e-6], [2.5e6, 1e6, 1.2e6], [0.5, 0.5, 0.5], [-3.0, 2.0, 0.1]])
def test_tick_labels_are_distinct_at_any_scale(vals):
    root = _parse(svg_line_chart({"x": vals}, "q"))
    labels = [t.text for t in _group(root, "y-ticks").findall("s:text", NS)]
    assert len(labels) >= 2 and len(set(labels)) == len(labels), labels
    assert all(math.isfinite(float(v)) for v in labels)


def test_long_legends_wrap_into_rows_and_gaps_break_the_line():
    names = [f"a_rather_long_series_name_{i}" for i in range(5)]
    root = _parse(svg_line_chart({n: [1.0, float("nan"), 0.5, 0.4] for n in names}, "loss"))
    width, height = float(root.get("width")), float(root.get("height"))
    texts = _group(root, "legend").findall("s:text", NS)
    rows = {float(t.get("y")) for t in texts}
    assert len(rows) >= 2 and max(rows) < height
    for t in texts:  # each entry starts inside the picture and its text fits the width at ~6.4 px/char
        assert float(t.get("x")) + 6.4 * len(t.text) <= width
    # one series' NaN splits it into two polylines: no point is drawn for the missing epoch
    assert len(root.findall("s:g[@class='series']/s:polyline", NS)) == 2 * len(names)


def test_report_has_one_chart_per_quantity(tmp_path):
    charts = [("alignment: BC loss", {"bc_loss": [1, 0.5], "bc_loss_domain0": [0.9, 0.4]}),
              ("alignment: discriminator accuracy", {"disc_accuracy": [0.5, 0.6]}),
              ("adaptation: BC loss", {"bc_loss": [0.3, 0.2]})]
    page = write_report(tmp_path, {"evaluation": {"episodes": []}}, {}, [("x", 1)], charts).read_text()
    body = page[page.index('<div class="charts">'):page.index("</div>", page.index('<div class="charts">'))]
    svgs = [_parse(s + "</svg>") for s in ("<svg" + part.split("</svg>")[0] for part in body.split("<svg")[1:])]
    assert [s.get("aria-label") for s in svgs] == [t for t, _ in charts]
    assert [s.find("s:text[@class='y-label']", NS).text for s in svgs] == ["BC loss", "discriminator accuracy", "BC loss"]
    assert "<script" not in page and "display:flex" in page  # plain SVG, no plotting library


def test_a_long_title_wraps_and_the_y_label_is_the_quantity():
    """The encoder-gradient chart's title is longer than the chart: it wraps onto lines that fit
    the width (at ~7.2 px per 13 px character), the plot box moves down below them, and the y label
    is the quantity alone, short enough for the plot's height (it used to be clipped both sides)."""
    title = "alignment: encoder gradient norm, from BC and from lambda * L_align (one batch per epoch)"
    root = _parse(svg_line_chart({"encoder_grad_bc": [2.0, 1.0], "encoder_grad_align": [0.5, 0.4]}, title))
    width = float(root.get("width"))
    lines = [t.text for t in root.findall("s:text[@class='title']", NS)]
    assert len(lines) >= 2 and " ".join(lines) == title
    assert all(7.2 * len(line) <= width - 16 for line in lines)
    ys = [float(t.get("y")) for t in root.findall("s:text[@class='title']", NS)]
    assert _box(root)[1] > max(ys) + 4  # the plot starts below the title's last line
    y_label = root.find("s:text[@class='y-label']", NS).text
    assert y_label == "encoder gradient norm" and 6.4 * len(y_label) <= _box(root)[3] - _box(root)[1]


def test_every_training_chart_says_what_healthy_looks_like(tmp_path):
    """report.html prints one line under each chart on what the curve looks like when training is
    healthy (at lambda 0 a discriminator at 1.0 is expected, and the line says so)."""
    from xrobot.pipeline.summary import training_charts

    history = {k: [1.0, 0.5] for k in ("bc_loss", "adv_loss", "disc_loss", "disc_accuracy", "encoder_grad_bc",
                                       "encoder_grad_align", "latent_norm")}
    metrics = {"phases": {"align": {"history": history}, "adapt": {"history": {"bc_loss": [0.4, 0.2]}}}}
    charts = training_charts(metrics)
    assert len(charts) == 7 and all(len(c) == 3 and c[2].startswith("Healthy") for c in charts)
    page = write_report(tmp_path, {"evaluation": {"episodes": []}}, {}, [("x", 1)], charts).read_text()
    notes = page.count('<figcaption class="healthy">')
    assert notes == 7
    accuracy = next(c for c in charts if c[0].endswith("discriminator accuracy"))
    assert "lambda 0" in accuracy[2] and "1.0" in accuracy[2]
