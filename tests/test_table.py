"""``xrobot table``: a tiny two-cell maze table on the local backend and on a local Ray, which must
agree cell by cell; resuming runs nothing; a cell made with other options stops the table."""

from __future__ import annotations

import json

import pytest
import torch

import maze.tables  # noqa: F401  (registers the maze family and tables)
from xrobot.errors import XRobotError
from xrobot.table import Table, Variant, plan_table, register_table, run_table, write_table

TWO_CELLS = register_table(Table("test-two-cells", "maze", "two tiny cells",
                                 (Variant("ours", {"method": "ours"}), Variant("gama", {"method": "gama"})),
                                 ({"setting": "O", "maze": "umaze"},), {("O umaze", "ours"): (0.76, 0.33)}))


def _weights(run_dir) -> dict:
    return torch.load(f"{run_dir}/checkpoint.pt", weights_only=True)["model_state"]


@pytest.fixture(scope="module")
def local_table(tmp_path_factory):
    root = tmp_path_factory.mktemp("table")
    run = plan_table(TWO_CELLS, "quick", out=root / "local", device="cpu", data_dir=str(root / "data"))
    run_table(run, "local", jobs=2)
    write_table(run, ["test-two-cells", "--protocol", "quick"])
    return root, run


def test_the_local_table_runs_every_cell_and_writes_its_outputs(local_table):
    root, run = local_table
    assert [c.state for c in run.cells] == ["new", "new"] and all(c.metrics and not c.error for c in run.cells)
    text = (root / "local" / "table.md").read_text()
    assert "Protocol `quick`: a smoke test" in text and "Cells complete: 2/2" in text
    assert "| O umaze | ours |" in text and "0.76 ± 0.33" in text  # the paper's number beside it
    assert "Command: `xrobot table test-two-cells --protocol quick`" in text
    minutes = [sum(p["seconds"] for p in c.metrics["phases"].values()) / 60 for c in run.cells]
    assert "| minutes per cell |" in text and all(f"{m:.2f} ± 0.00" in text for m in minutes)
    rows = (root / "local" / "cells.csv").read_text().splitlines()
    assert rows[0].startswith("row,variant,seed,target,success_rate") and len(rows) == 3
    page = (root / "local" / "table.html").read_text()
    assert page.count("<svg") == 1 and page.count('<rect class="bar') == 2 and 'class="paper"' in page
    assert "<pre>" not in page and '<table class="results sortable">' in page
    assert "paper 0.76" in page and "under the <b>quick</b> protocol: a smoke test" in page


def _page_of(table, rates: dict, tmp_path):
    """table.html of ``table`` planned (not run), its cells given success rates by (row, variant)."""
    from xrobot.table.report import _html

    run = plan_table(table, "quick", out=tmp_path / "t", device="cpu", data_dir=str(tmp_path / "data"))
    for c in run.cells:
        rate = rates.get((c.row_label, c.variant.label))
        if rate is not None:
            c.metrics = {"success_rate": rate, "source_success_rate": 0.9,
                         "evaluation": {"outcomes": {"success": int(10 * rate), "stalled": 10 - int(10 * rate)}}}
    return run, _html(run, "xrobot table test-two-cells")


def test_the_page_prints_every_bar_and_shows_a_zero(tmp_path):
    """Each bar's value is printed on the chart; a zero bar is a visible mark on the axis with its
    "0.00"; the paper's number is written out and its dash named in the legend; the results are an
    HTML table with one row per variant, its numbers sortable by their value."""
    import re
    import xml.etree.ElementTree as ET

    run, page = _page_of(TWO_CELLS, {("O umaze", "ours"): 0.5, ("O umaze", "gama"): 0.0}, tmp_path)
    svg = ET.fromstring(page[page.index("<svg"):page.index("</svg>") + 6])
    ns = "{http://www.w3.org/2000/svg}"
    values = [t.text for t in svg.iter(f"{ns}text") if (t.get("class") or "").startswith("value")]
    assert values == ["0.50", "0.00"]
    bars = [r for r in svg.iter(f"{ns}rect") if (r.get("class") or "").startswith("bar")]
    assert [r.get("class") for r in bars] == ["bar", "bar zero"]
    assert float(bars[1].get("height")) >= 2  # the zero is seen, not a hairline
    paper = [t.text for t in svg.iter(f"{ns}text") if t.get("class") == "paper-value"]
    assert paper == ["paper 0.76"]
    legend = " ".join(t.text for t in svg.find(f"{ns}g[@class='legend']").iter(f"{ns}text"))
    assert "the paper's reported mean" in legend and "1 cells" in legend
    assert float(svg.get("width")) <= 1100 and "max-width:100%" in svg.get("style")
    body = page[page.index('<table class="results sortable">'):]
    body = body[:body.index("</table>")]
    rows = re.findall(r"<tr>(.*?)</tr>", body)
    assert len(rows) == 3 and "<button" in rows[0]  # the header and one row per variant
    assert 'data-sort="0.5"' in rows[1] and 'data-sort="0"' in rows[2]
    assert "<script>" in page and "aria-sort" in page


def test_a_wide_table_fits_the_page(tmp_path):
    """Seven variants in a row still make one chart no wider than the page's column."""
    import xml.etree.ElementTree as ET

    wide = register_table(Table("test-seven", "maze", "seven variants",
                                tuple(Variant(f"variant number {i}", {"method": "ours"}) for i in range(7)),
                                ({"setting": "O", "maze": "umaze"},)))
    _, page = _page_of(wide, {("O umaze", f"variant number {i}"): i / 6 for i in range(7)}, tmp_path)
    svg = ET.fromstring(page[page.index("<svg"):page.index("</svg>") + 6])
    assert float(svg.get("width")) <= 1100
    assert page.count('class="value"') == 7


def test_rerunning_the_table_runs_nothing_and_reports_the_same(local_table):
    root, run = local_table
    again = plan_table(TWO_CELLS, "quick", out=root / "local", device="cpu", data_dir=str(root / "data"))
    assert [c.state for c in again.cells] == ["complete", "complete"]
    run_table(again, "local", jobs=2)
    assert [c.metrics["success_rate"] for c in again.cells] == [c.metrics["success_rate"] for c in run.cells]


def test_a_cell_made_with_other_options_stops_the_table(local_table):
    root, run = local_table
    other = json.loads((root / "local" / "O_umaze_ours" / "target4_seed0" / "config.json").read_text())
    assert other["maze_transfer"]["episodes"] == 2
    with pytest.raises(XRobotError, match=r"holds a complete run made with other options \(demos: run 2, now 167; episodes: run 2, now 50"):
        plan_table(TWO_CELLS, "cpu", seeds=[0], out=root / "local", device="cpu", data_dir=str(root / "data"))


def test_ray_runs_the_same_cells_to_the_same_results(local_table):
    pytest.importorskip("ray")
    root, run = local_table
    on_ray = plan_table(TWO_CELLS, "quick", out=root / "ray", device="cpu", data_dir=str(root / "data"))
    run_table(on_ray, "ray", jobs=2)
    for local, remote in zip(run.cells, on_ray.cells):
        assert remote.metrics and not remote.error, remote.error
        assert remote.metrics["evaluation"]["episodes"] == local.metrics["evaluation"]["episodes"]
        a, b = _weights(local.config.out), _weights(remote.config.out)
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_bad_table_input_is_refused_before_any_cell(tmp_path):
    from xrobot.table import get_table

    with pytest.raises(XRobotError, match="unknown table 'table9'; valid choices: .*table7"):
        get_table("table9")
    with pytest.raises(XRobotError, match="unknown protocol 'huge'; valid choices: paper, cpu, quick"):
        plan_table(TWO_CELLS, "huge", out=tmp_path)
    run = plan_table(TWO_CELLS, "quick", out=tmp_path / "t", device="cpu", data_dir=str(tmp_path / "d"))
    with pytest.raises(XRobotError, match="unknown backend 'slurm'; valid choices: local, ray"):
        run_table(run, "slurm")
    labels = ", ".join(dict.fromkeys(c.variant.label for c in run.cells))
    with pytest.raises(XRobotError, match=f"unknown variant 'oracle'; valid choices: {labels}$"):
        run_table(run, variants=["oracle"])
    assert not (tmp_path / "t").exists() and not (tmp_path / "d").exists()


def test_every_registered_table_plans_under_every_protocol(tmp_path):
    """Each table's every cell is a valid run config under each protocol (nothing is run)."""
    import xrobot.arm.tables  # noqa: F401
    from xrobot.table import get_table, table_names

    for name in table_names():
        table = get_table(name)
        for protocol in ("paper", "cpu", "quick"):
            run = plan_table(table, protocol, seeds=[0], targets=None, out=tmp_path / name / protocol, device="cpu")
            assert run.cells and all(c.state == "new" for c in run.cells), (name, protocol)


SLOW_FAMILY = '''
import os, pathlib, time
from xrobot.table.spec import Family, register_family

class Slow(Family):
    """Each cell writes its pid, waits for the table to interrupt it, and records that it was."""
    name = "test-slow"
    module = __name__

    def run(self, cfg):
        marks = pathlib.Path(cfg)
        (marks / f"started-{os.getpid()}").touch()
        try:
            time.sleep(120)
        except KeyboardInterrupt:
            (marks / f"interrupted-{os.getpid()}").touch()
            raise
        return {"success_rate": 1.0}

register_family(Slow())
'''

DRIVER = '''
import signal, sys
from types import SimpleNamespace
sys.path.insert(0, sys.argv[1])
import slow_family
from xrobot.interrupt import terminate_as_interrupt
from xrobot.table.run import _run_local
from xrobot.table.spec import Variant

if __name__ == "__main__":  # the spawned workers import this file again
    signal.signal(signal.SIGTERM, terminate_as_interrupt)  # as `xrobot table` does
    cells = [SimpleNamespace(config=sys.argv[1], row_label="", variant=Variant(f"v{i}", {}), seed=0, target=i,
                             metrics=None, error=None) for i in range(3)]
    try:
        _run_local(SimpleNamespace(family=slow_family.Slow()), cells, 2, None)
    except KeyboardInterrupt:
        sys.exit(130)
'''


def start_slow_table(tmp_path, stderr=None):
    """A two-jobs table of slow fake cells in a process of its own (``DRIVER``; its and its cells'
    stderr into ``stderr``), once two of its cells have started (or two minutes have passed): the
    process and the cells that started."""
    import subprocess
    import sys
    import time

    (tmp_path / "slow_family.py").write_text(SLOW_FAMILY)
    (tmp_path / "driver.py").write_text(DRIVER)
    table = subprocess.Popen([sys.executable, str(tmp_path / "driver.py"), str(tmp_path)], stderr=stderr)
    deadline = time.time() + 120
    while len(list(tmp_path.glob("started-*"))) < 2 and time.time() < deadline and table.poll() is None:
        time.sleep(0.2)
    return table, sorted(int(p.name.split("-")[1]) for p in tmp_path.glob("started-*"))


def test_a_killed_local_table_interrupts_its_running_cells_and_starts_no_more(tmp_path):
    """`kill` on a table (SIGTERM: what a scheduler or a timeout sends, which reaches only the
    table's own process) must stop the cells running in its workers, each the way Ctrl-C stops a
    run, and leave no worker running on."""
    import os

    table, started = start_slow_table(tmp_path)
    assert len(started) == 2, "two cells at a time should have started"
    table.terminate()
    assert table.wait(timeout=90) == 130
    interrupted = sorted(int(p.name.split("-")[1]) for p in tmp_path.glob("interrupted-*"))
    assert interrupted == started  # each running cell saw the interruption
    assert len(list(tmp_path.glob("started-*"))) == 2  # the third cell never started
    for pid in started:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            continue
        raise AssertionError(f"worker {pid} outlived its table")


def test_variants_names_labels_that_hold_commas_whole():
    from xrobot.table.cli import variant_labels

    labels = ["ours-s", "ours, both anchors, lam=0", "gama"]
    assert variant_labels("ours, both anchors, lam=0", labels) == ["ours, both anchors, lam=0"]
    assert variant_labels("gama,ours,both anchors,lam=0, ours-s", labels) == ["gama", "ours, both anchors, lam=0", "ours-s"]
    assert variant_labels("ours, magic", labels) == ["ours", "magic"]  # refused later, naming the labels


REUSE = register_table(Table("test-reuse", "maze", "one alignment, two adaptations",
                             (Variant("ours", {"method": "ours"}),
                              Variant("ours again", {"method": "ours"}, align_from="ours"),
                              Variant("ours, 4 adaptation epochs", {"method": "ours", "adapt_epochs": 4},
                                      align_from="ours")),
                             ({"setting": "O", "maze": "umaze"},)))


def test_a_column_reusing_an_alignment_adapts_the_same_aligned_model(tmp_path):
    """A variant with ``align_from`` runs after the cell it reuses (which runs even when only the
    reusing column is asked for), aligns nothing, and with the same options as that cell
    reproduces its policy exactly."""
    run = plan_table(REUSE, "quick", out=tmp_path / "t", device="cpu", data_dir=str(tmp_path / "data"))
    source, same, longer = run.cells
    assert same.source is source and longer.source is source and source.source is None
    run_table(run, "local", jobs=2, variants=["ours again", "ours, 4 adaptation epochs"])
    assert all(c.metrics and not c.error for c in run.cells), [c.error for c in run.cells]
    for c in (same, longer):
        assert c.config.align_from == source.config.out
        align = c.metrics["phases"]["align"]
        assert align["seconds"] == 0.0 and align["reused_from"] == source.config.out
    a, b = _weights(source.config.out), _weights(same.config.out)
    assert all(torch.equal(a[k], b[k]) for k in a)
    c = _weights(longer.config.out)
    assert not all(torch.equal(a[k], c[k]) for k in a)
    again = plan_table(REUSE, "quick", out=tmp_path / "t", device="cpu", data_dir=str(tmp_path / "data"))
    assert [c.state for c in again.cells] == ["complete"] * 3  # the reusing cells' options as they ran


def test_a_column_reusing_a_column_the_table_lacks_is_refused(tmp_path):
    bad = Table("test-reuse-bad", "maze", "reuses nothing", (Variant("ours", {"method": "ours"}),
                Variant("ours again", {"method": "ours"}, align_from="oracle")), ({"setting": "O", "maze": "umaze"},))
    with pytest.raises(XRobotError, match="variant 'ours again' reuses the alignment of 'oracle', "
                                          "which is not a column of the table; valid choices: ours$"):
        plan_table(bad, "quick", out=tmp_path / "t", device="cpu")
    assert not (tmp_path / "t").exists()


def test_a_table_that_is_not_zero_shot_says_what_its_success_is(tmp_path):
    """A table's ``success`` heads its success column and chart in table.md and table.html; a table
    that sets none says "zero-shot success"."""
    from xrobot.table import get_table
    from xrobot.table.report import table_markdown

    rl = get_table("table2-rl")
    assert rl.success == "success after RL in the target domain"
    run, page = _page_of(rl, {("O umaze", "cca"): 0.5}, tmp_path / "rl")
    text = table_markdown(run)
    assert "| row | variant | success after RL in the target domain | cells |" in text
    assert "zero-shot success" not in text and "zero-shot success" not in page.lower()
    assert ">success after RL in the target domain</text>" in page  # the chart's axis
    _, plain = _page_of(TWO_CELLS, {("O umaze", "ours"): 0.5}, tmp_path / "plain")
    assert ">zero-shot success</text>" in plain


def test_the_maze_mr_oracle_is_the_default_recipe_on_the_ants_own_demos(tmp_path):
    """The Maze-MR table's target-oracle cell is its default-recipe cell in every option but the
    method (the recipe's objective would otherwise be dropped for another method), and the paper's
    ours-s stands beside the default and the plain ours-s."""
    from xrobot.table import get_table

    table = get_table("maze-mr")
    run = plan_table(table, "cpu", seeds=[0], out=tmp_path / "mr", device="cpu")
    by = {(c.row_label, c.variant.label): c.config for c in run.cells}
    for maze in ("umaze", "medium"):
        oracle, default = by[(f"MR {maze}", "target oracle")], by[(f"MR {maze}", "default recipe")]
        assert (oracle.method, default.method) == ("target-oracle", "ours-s")
        differ = {k for k in vars(default) if k not in ("method", "out", "recipe_overrides") and getattr(oracle, k) != getattr(default, k)}
        assert differ == set(), differ
        assert default.align_loss == "mmd" and default.width == 256  # the recipe's objective, the CPU's width
        assert table.paper[(f"MR {maze}", "default recipe")] == table.paper[(f"MR {maze}", "ours-s")]


def test_a_recipe_keeps_its_objective_for_the_method_that_trains_it():
    """``--method target-oracle`` under a recipe whose method is ``ours-s`` (the oracle's
    ``objective_of``) keeps the recipe's objective options, as a run by hand of the table's oracle
    does; a method with another objective (gama) drops them for its own defaults."""
    from maze.recipes import RECIPES
    from maze.transfer import MazeTransferConfig
    from xrobot.pipeline.recipes import apply_recipe

    given = {"setting": "MR", "maze": "umaze"}
    default = apply_recipe(MazeTransferConfig, RECIPES, "default", given)
    oracle = apply_recipe(MazeTransferConfig, RECIPES, "default", {**given, "method": "target-oracle"})
    gama = apply_recipe(MazeTransferConfig, RECIPES, "default", {**given, "method": "gama"})
    assert default.method == "ours-s" and default.align_loss == "mmd" and default.disc_grad_penalty == 1.0
    assert (oracle.align_loss, oracle.disc_grad_penalty) == (default.align_loss, default.disc_grad_penalty)
    fresh = MazeTransferConfig()
    assert (gama.align_loss, gama.disc_grad_penalty) == (fresh.align_loss, fresh.disc_grad_penalty)
