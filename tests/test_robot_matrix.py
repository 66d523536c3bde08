"""``xrobot table robots``: the ordered-pair rows, the matrices made of fake finished cells (the
zero-shot rate off the diagonal, the source's own rate on it), their heatmaps, and ``--controller``."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from types import SimpleNamespace

import numpy as np
import pytest

from xrobot.arm.matrix import (MATRIX_ROBOTS, first_failure, heatmap_svg, matrix_markdown, pair_label, pair_rows,
                               robot_matrix)
from xrobot.table import Variant

SVG = "{http://www.w3.org/2000/svg}"
DEFAULT = Variant("default recipe", recipe="default")


def _cell(src, tgt, rate, source=None, controller="osc", variant=DEFAULT, outcomes=None):
    metrics = {"success_rate": rate, "evaluation": {"outcomes": outcomes or {}}}
    if source is not None:
        metrics["source_success_rate"] = source
    return SimpleNamespace(row={"controller": controller, "src": src, "tgt": tgt}, variant=variant, metrics=metrics)


def test_pair_rows_are_every_ordered_pair_of_different_robots_per_controller():
    rows = pair_rows(("A", "B", "C"), ("osc", "joint"))
    assert len(rows) == 2 * 3 * 2
    assert {(r["src"], r["tgt"]) for r in rows if r["controller"] == "joint"} == {
        ("A", "B"), ("A", "C"), ("B", "A"), ("B", "C"), ("C", "A"), ("C", "B")}
    assert len({pair_label(r) for r in rows}) == len(rows)
    assert MATRIX_ROBOTS == ("Sawyer", "UR5e", "Panda", "IIWA", "Jaco", "Kinova3") and len(pair_rows()) == 2 * 30


def test_matrix_is_zero_shot_off_the_diagonal_and_the_sources_own_rate_on_it():
    robots = ("A", "B", "C")
    cells = [_cell("A", "B", 0.8, source=1.0), _cell("A", "B", 0.6, source=0.9),  # two seeds of one pair
             _cell("A", "C", 0.2, source=0.8), _cell("B", "A", 1.0, source=0.5),
             SimpleNamespace(row={"controller": "osc", "src": "C", "tgt": "A"}, variant=DEFAULT, metrics=None)]
    m = robot_matrix(cells, robots)
    assert m.values[0][1] == pytest.approx(0.7) and m.counts[0][1] == 2
    assert m.values[0][2] == pytest.approx(0.2)
    assert m.values[0][0] == pytest.approx(np.mean([1.0, 0.9, 0.8])) and m.counts[0][0] == 3
    assert m.values[1][1] == pytest.approx(0.5) and m.values[1][0] == 1.0
    assert m.values[2][0] is None and m.values[2][2] is None  # C's only cell is unfinished
    assert m.mean() == pytest.approx(np.mean([0.7, 0.2, 1.0])) and m.worst() == pytest.approx(0.2)
    text = matrix_markdown("osc", m)
    assert "| **A** | *0.90* | 0.70 | 0.20 |" in text and "| **C** | — | — | — |" in text
    assert "3 of 6 pairs finished, mean 0.63, worst 0.20" in text


def test_heatmap_has_a_square_per_pair_with_its_number_and_a_darker_colour_for_a_higher_rate():
    robots = ("A", "B")
    m = robot_matrix([_cell("A", "B", 0.25, source=1.0), _cell("B", "A", 0.75)], robots)
    svg = ET.fromstring(heatmap_svg("osc: default recipe", m))
    rects = svg.findall(f"{SVG}rect")
    assert len(rects) == 4
    fills = {(float(r.get("x")), float(r.get("y"))): r.get("fill") for r in rects}
    xs, ys = sorted({x for x, _ in fills}), sorted({y for _, y in fills})
    grid = [[fills[(x, y)] for x in xs] for y in ys]  # [source][target]
    assert grid[1][1] == "#dddddd"  # B's own rate: no cell gives it (grey, no number)
    brightness = lambda colour: sum(int(colour[k:k + 2], 16) for k in (1, 3, 5))
    assert brightness(grid[0][0]) < brightness(grid[1][0]) < brightness(grid[0][1])  # 1.0 < 0.75 < 0.25
    numbers = [t.text for t in svg.findall(f"{SVG}text")]
    assert {"1.00", "0.25", "0.75", "—"} <= set(numbers)


def test_first_failure_names_the_source_before_the_zero_shot_outcomes():
    low_source = [_cell("A", "B", 0.0, source=0.2, outcomes={"missed": 5})]
    assert first_failure(low_source).startswith("the source's own imitation")
    grasp = [_cell("A", "B", 0.3, source=1.0, outcomes={"success": 3, "no_grasp": 5, "missed": 2})]
    assert first_failure(grasp) == "the grasp (never held it)"


def test_the_robots_table_runs_each_controllers_calibration_and_writes_the_matrices(tmp_path):
    import xrobot.arm.tables  # noqa: F401
    from xrobot.table import get_table, plan_table, write_table

    rows = ["osc Panda -> IIWA", "osc IIWA -> Panda", "joint Panda -> IIWA"]
    run = plan_table(get_table("robots"), "matrix", out=tmp_path / "t", device="cpu", rows=rows)
    kinds = {(c.row_label, c.variant.label) for c in run.cells}
    assert kinds == {("osc Panda -> IIWA", "default recipe"), ("osc IIWA -> Panda", "default recipe"),
                     ("osc Panda -> IIWA", "shared-feature BC (no alignment)"),
                     ("osc IIWA -> Panda", "shared-feature BC (no alignment)"),
                     ("joint Panda -> IIWA", "default recipe"), ("joint Panda -> IIWA", "kinematic retargeting")}
    for c in run.cells:
        assert (c.config.src, c.config.tgt, c.config.controller) == (c.row["src"], c.row["tgt"], c.row["controller"])
        assert c.config.demos == 100 and c.target == 4 and c.config.source_episodes == 10
        if c.row["controller"] == "osc":  # the --quick run's training; joint pairs: the 100-demos protocol's
            assert (c.config.align_epochs, c.config.max_steps_per_epoch, c.config.min_steps_per_epoch) == (30, 150, 30)
        elif c.variant.label == "default recipe":
            assert (c.config.align_epochs, c.config.adapt_epochs, c.config.max_steps_per_epoch) == (25, 20, None)
    rates = {"osc Panda -> IIWA": 0.9, "osc IIWA -> Panda": 0.4, "joint Panda -> IIWA": 0.55}
    for c in run.cells:
        calib = c.variant.label != "default recipe"
        c.metrics = {"success_rate": rates[c.row_label] - 0.3 * calib, "source_success_rate": 0.95,
                     "evaluation": {"outcomes": {"success": 9, "no_grasp": 1}}}
    write_table(run)
    md = (tmp_path / "t" / "table.md").read_text()
    assert "### osc: default recipe" in md and "### joint: default recipe" in md
    assert "### osc: shared-feature BC (no alignment)" in md and "### joint: shared-feature" not in md
    assert "### joint: kinematic retargeting" in md and "### osc: kinematic retargeting" not in md
    iiwa, panda = MATRIX_ROBOTS.index("IIWA"), MATRIX_ROBOTS.index("Panda")
    osc = md.split("### osc: default recipe")[1].split("###")[0]
    panda_row = next(line for line in osc.splitlines() if line.startswith("| **Panda** |"))
    assert panda_row.split(" | ")[1 + iiwa] == "0.90" and panda_row.split(" | ")[1 + panda] == "*0.95*"
    assert "IIWA -> Panda 0.40: the grasp (never held it)" in osc
    page = (tmp_path / "t" / "table.html").read_text()
    assert page.count("class=\"heatmap\"") == 4 and ">0.90<" in page and ">0.60<" in page


def test_table_controller_flag_picks_its_rows_and_refuses_a_controller_the_table_lacks(tmp_path, capsys,
                                                                                       monkeypatch):
    import xrobot.table.run
    from xrobot import cli

    planned = []
    monkeypatch.setattr(xrobot.table.run, "run_table", lambda run, *a, **k: planned.append(run) or run)
    assert cli.main(["table", "robots", "--controller", "joint", "--protocol", "matrix",
                     "--out", str(tmp_path / "j")]) == 0
    assert {c.config.controller for c in planned[0].cells} == {"joint"}
    monkeypatch.chdir(tmp_path)  # without --out: one directory per controller's matrix
    assert cli.main(["table", "robots", "--controller", "joint", "--protocol", "matrix"]) == 0
    assert planned[-1].out.as_posix() == "runs/tables/robots-joint_matrix"
    planned.pop()
    md = (tmp_path / "j" / "table.md").read_text()
    assert "joint Panda -> IIWA" in md and "osc Panda -> IIWA" not in md
    assert f"not run yet (none of the {len(MATRIX_ROBOTS) * (len(MATRIX_ROBOTS) - 1)} pairs" in md
    assert cli.main(["table", "robots", "--controller", "jnt", "--out", str(tmp_path / "x")]) == 2
    assert "unknown controller for table 'robots' 'jnt'; valid choices: osc, joint" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    assert cli.main(["table", "robots", "--controller", "osc", "--pairs", "Panda:IIWA,IIWA:Panda", "--protocol",
                     "matrix", "--out", str(tmp_path / "p")]) == 0
    assert {(c.row_label, c.variant.label) for c in planned[1].cells} == {
        (f"osc {a} -> {b}", v) for a, b in (("Panda", "IIWA"), ("IIWA", "Panda"))
        for v in ("default recipe", "shared-feature BC (no alignment)")}
    assert cli.main(["table", "robots", "--pairs", "Panda:Panda", "--out", str(tmp_path / "y")]) == 2
    assert "unknown pair for table 'robots' 'Panda:Panda'" in capsys.readouterr().err


def test_every_ordered_pair_of_the_six_arms_is_a_valid_transfer_under_both_controllers():
    from xrobot.arm.envs.robots import CONTROLLERS, SUPPORTED_ROBOTS
    from xrobot.arm.transfer import TransferConfig

    for row in pair_rows(SUPPORTED_ROBOTS, CONTROLLERS):
        cfg = TransferConfig.from_recipe("default", **row).validate()
        assert (cfg.src, cfg.tgt, cfg.controller) == (row["src"], row["tgt"], row["controller"])
        assert cfg.out.startswith(f"runs/{row['src']}-{row['tgt']}_default_task4")
