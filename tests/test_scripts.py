"""The research probes and benchmarks in scripts/: each runs from the installed package and does what it says."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import load_script as _load

from xrobot.arm.transfer import TransferConfig

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"




@pytest.mark.parametrize("script", sorted(p.name for p in SCRIPTS.glob("*.py")))
def test_every_script_finds_the_installed_package_from_any_directory(script, tmp_path):
    """Scripts import the installed package (DESIGN.md): run from elsewhere, without the
    repository on ``sys.path`` or PYTHONPATH, each still imports it and prints its help."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run([sys.executable, str(SCRIPTS / script), "--help"], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"{script} --help failed:\n{proc.stderr[-2000:]}"
    assert "usage:" in proc.stdout


@pytest.mark.parametrize("script, args", [("kill_soak.py", ["--work", "{dir}"]),
                                          ("readapt_probe.py", ["{dir}/run", "--out", "{dir}"])])
def test_scratch_scripts_refuse_a_directory_they_did_not_make(script, args, tmp_path):
    """The scripts that empty or replace their output directory refuse one that holds a user's
    file, before any work, and leave it as it was."""
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me\n")
    proc = subprocess.run([sys.executable, str(SCRIPTS / script), *[a.format(dir=mine) for a in args]],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert "is not an earlier" in proc.stderr.strip().splitlines()[-1]
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]
    assert (mine / "notes.txt").read_text() == "keep me\n"


def test_bc_reference_trains_and_evaluates_on_real_demos(small_collection, tmp_path, capsys):
    import json

    bc = _load("bc_reference")
    out = tmp_path / "bc.json"
    assert bc.main(["--robot", "UR5e", "--task", "4", "--demos", "2", "--steps", "5", "--episodes", "1",
                    "--data-dir", str(small_collection.path.parent), "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["robot"] == "UR5e" and res["samples"] > 0 and res["episodes"] == 1
    assert res["steps"] >= 5 and 0.0 <= res["success_rate"] <= 1.0


def test_adversarial_form_is_a_transfer_option():
    from xrobot.cli import main

    cfg = TransferConfig(method="ours-s", adv_form="minimax").validate()
    assert cfg.align_config().adv_form == "minimax"
    assert main(["transfer", "--adv-form", "gan", "--no-progress"]) == 2


def _write_cell_config(run_dir: Path, cfg: TransferConfig) -> None:
    """The config.json a cell's run directory records (as xrobot.arm.transfer writes it)."""
    import json
    from dataclasses import asdict

    cfg.validate()
    (run_dir / "config.json").write_text(json.dumps({"transfer": asdict(cfg), "align": cfg.align_config().to_dict()}))


def test_config_differences_fill_missing_fields_with_defaults_and_compare_as_json():
    from xrobot.report import config_differences

    want = {"lr": 1e-4, "widths": (256, 256), "device": "cpu", "new_field": None}
    assert config_differences(want, {"lr": 1e-4, "widths": [256, 256], "device": "cuda"},
                              defaults={"new_field": None}, ignore=("device",)) == []
    assert config_differences(want, {"lr": 3e-4, "widths": [256], "device": "cpu", "new_field": 2}) == [
        "lr: run 0.0003, wanted 0.0001", "widths: run [256], wanted (256, 256)", "new_field: run 2, wanted None"]


def test_bc_reference_maze_mode_trains_on_several_goals(tmp_path):
    import json

    from maze.collect import MazeCollectConfig, collect

    collect(MazeCollectConfig(maze="umaze", domain="point", goals="0,1", episodes=2,
                              out=str(tmp_path / "umaze_point.hdf5"), progress=False))
    bc = _load("bc_reference")
    out = tmp_path / "bc.json"
    assert bc.main(["--maze", "umaze", "--robot", "point", "--task", "0", "--train-tasks", "0,1",
                    "--steps", "7", "--batch-size", "16", "--episodes", "1", "--data-dir", str(tmp_path),
                    "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["maze"] == "umaze" and res["train_tasks"] == [0, 1] and res["episodes"] == 1
    assert res["steps"] == 7 and 0.0 <= res["success_rate"] <= 1.0


def test_maze_table_and_transfer_refuse_ablations_that_do_not_apply(capsys):
    from maze.cli import main as maze_main
    from maze.transfer import MazeTransferConfig
    from xrobot.errors import XRobotError

    with pytest.raises(XRobotError, match=r"--no-bc \(use_bc=False\) is not an option of method 'gama'"):
        MazeTransferConfig(method="gama", use_bc=False).validate()
    cfg = MazeTransferConfig(method="ours-s", use_bc=False, task_conditioned_disc=False).validate()
    assert cfg.out.endswith("ours-s_lam0.5_nobc_notask_goal4_seed0") and not cfg.align_config().use_bc
    assert maze_main(["maze", "transfer", "--no-bc", "--lam", "0", "--no-progress"]) == 2
    assert "--no-bc with --lam 0 leaves nothing to align" in capsys.readouterr().err
    with pytest.raises(XRobotError, match=r"--align-loss \(align_loss='mmd'\) is not an option of method 'gama'"):
        MazeTransferConfig(method="gama", align_loss="mmd").validate()
    cfg = MazeTransferConfig(method="ours", align_loss="mmd").validate()
    assert cfg.out.endswith("ours_lam0.5_mmd_goal4_seed0") and cfg.align_config().align_loss == "mmd"
    assert maze_main(["maze", "transfer", "--align-loss", "wasserstein", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "wasserstein" in err and "adversarial" in err and "mmd" in err


def test_disc_grad_penalty_is_a_transfer_option(capsys):
    from maze.cli import main as maze_main
    from xrobot.cli import main

    cfg = TransferConfig(method="ours-s", lam=0.5, disc_grad_penalty=1.0).validate()
    assert cfg.align_config().disc_grad_penalty == 1
    assert main(["transfer", "--disc-grad-penalty", "-1", "--no-progress"]) == 2
    assert "disc_grad_penalty must be a number >= 0, got -1" in capsys.readouterr().err
    assert maze_main(["maze", "transfer", "--disc-grad-penalty", "-1", "--no-progress"]) == 2
    assert "disc_grad_penalty must be a number >= 0, got -1" in capsys.readouterr().err


def test_min_steps_per_epoch_reaches_both_phases_through_every_command(capsys):
    from maze.cli import main as maze_main
    from maze.transfer import MazeTransferConfig
    from xrobot.cli import main

    cfg = TransferConfig(method="ours-s", lam=0.5, min_steps_per_epoch=500).validate()
    assert cfg.align_config().min_steps_per_epoch == 500
    assert TransferConfig(method="gama", min_steps_per_epoch=7).validate().align_config().min_steps_per_epoch == 7
    assert MazeTransferConfig(method="gama", min_steps_per_epoch=9).validate().align_config().min_steps_per_epoch == 9
    assert MazeTransferConfig(min_steps_per_epoch=500).validate().align_config().min_steps_per_epoch == 500
    assert main(["transfer", "--min-steps-per-epoch", "0", "--no-progress"]) == 2
    assert "min_steps_per_epoch must be None or a positive integer, got 0" in capsys.readouterr().err
    assert maze_main(["maze", "transfer", "--min-steps-per-epoch", "600", "--max-steps-per-epoch", "500",
                      "--no-progress"]) == 2
    assert "min_steps_per_epoch (600) must not exceed max_steps_per_epoch (500)" in capsys.readouterr().err


def test_outcomes_command_counts_every_evaluation_of_the_runs(tmp_path, capsys):
    import json

    from xrobot.cli import main as cli_main

    from xrobot.arm.evaluate import EpisodeResult, EvalResult

    def evaluation(robot, *specs):
        eps = [EpisodeResult(i, 0, success=s, unstable=False, length=10, closest_approach=d,
                             closest_offset=[0.0, 0.6 * d, 0.8 * d], touched=d < 0.03, grasped=s,
                             max_cube_height=0.05 if s else 0.02) for i, (s, d) in enumerate(specs)]
        return EvalResult(robot, 4, eps).to_dict()

    run = tmp_path / "cell"
    (run / "evaluations").mkdir(parents=True)
    (run / "metrics.json").write_text(json.dumps({"evaluation": evaluation("UR5e", (True, 0.01), (False, 0.05))}))
    (run / "evaluations" / "Sawyer_task4_seed0.json").write_text(json.dumps(
        evaluation("Sawyer", (True, 0.002), (True, 0.004), (False, 0.025))))
    (run / "evaluations" / "UR5e_task4_seed0.json").write_text(  # the run's own episodes again
        (run / "metrics.json").read_text().replace('{"evaluation": ', "")[:-1])
    old = tmp_path / "old"  # evaluated before the episode measures: skipped, counted
    old.mkdir()
    (old / "metrics.json").write_text(json.dumps({"evaluation": {"robot": "UR5e", "episodes": [
        {"index": 0, "seed": 0, "success": True, "unstable": False, "length": 5, "video": None}]}}))
    out = tmp_path / "outcomes.md"
    assert cli_main(["outcomes", str(run), str(old), "--out", str(out)]) == 0
    text = out.read_text()
    assert f"| {run} / UR5e_task4_seed0 | UR5e | 2 | 1 | 1 | 0 | 0 | 0 | 1.0 | 5.0 | 4.0 | 3.0 (x 0.0, y 3.0) |" in text
    assert f"| {run} / run |" not in text  # the same episodes, counted once
    assert f"| {run} / Sawyer_task4_seed0 | Sawyer | 3 | 2 | 0 | 1 | 0 | 0 | 0.3 | 2.5 | 2.0 | 1.5 (x 0.0, y 1.5) |" in text
    assert "| **all** | UR5e | 2 |" in text and "1 evaluation(s) without the episode measures skipped" in text
    assert cli_main(["outcomes", str(tmp_path / "nope")]) == 2
    assert "not a run directory" in capsys.readouterr().err


def test_outcomes_command_tabulates_maze_runs_in_cells(tmp_path):
    import json

    from xrobot.cli import main as cli_main

    from maze.evaluate import OUTCOMES, episode_outcome

    def ep(i, success, start, closest, end):
        return {"index": i, "seed": i, "success": success, "unstable": False, "length": 9, "video": None,
                "start_cells_to_goal": start, "closest_cells_to_goal": closest, "end_cells_to_goal": end,
                "outcome": episode_outcome(success, False, start, closest)}

    eps = [ep(0, True, 4, 0, 0), ep(1, False, 6, 1, 2), ep(2, False, 5, 3, 3), ep(3, False, 2, 2, 4)]
    run = tmp_path / "O_medium"
    run.mkdir()
    (run / "metrics.json").write_text(json.dumps({"evaluation": {
        "robot": "point-swap", "domain": "point-swap", "maze": "medium", "task_id": 25, "episodes": eps,
        "outcomes": {o: sum(e["outcome"] == o for e in eps) for o in OUTCOMES}}}))
    out = tmp_path / "outcomes.md"
    assert cli_main(["outcomes", str(run), "--out", str(out)]) == 0
    text = out.read_text()
    assert "| maze run / evaluation | domain |" in text and "| run / evaluation | robot |" not in text
    # success, near, partway, no_progress, fell; failures' medians at the start, closest, end
    assert f"| {run} / run | point-swap | 4 | 1 | 1 | 1 | 1 | 0 | 5 | 2 | 3 |" in text
    assert "| **all** | medium/point-swap | 4 |" in text
    # a rerun replaces the file it wrote; a user's own file of that name is refused and kept
    assert cli_main(["outcomes", str(run), "--out", str(out)]) == 0 and out.read_text() == text
    mine = tmp_path / "notes.md"
    mine.write_text("# my notes\n")
    assert cli_main(["outcomes", str(run), "--out", str(mine)]) == 2
    assert mine.read_text() == "# my notes\n"
    # the aligned model on the same episodes (`xrobot maze evaluate --aligned`) is a row and a pool of its own
    (run / "evaluations").mkdir()
    (run / "evaluations" / "aligned_point-swap_goal25_seed0.json").write_text(json.dumps({
        "robot": "point-swap", "domain": "point-swap", "maze": "medium", "task_id": 25, "model": "aligned",
        "episodes": eps[:1]}))
    assert cli_main(["outcomes", str(run), "--out", str(out)]) == 0
    text = out.read_text()
    assert f"| {run} / run | point-swap | 4 |" in text
    assert f"| {run} / aligned_point-swap_goal25_seed0 | point-swap | 1 |" in text
    assert "| **all** | medium/point-swap | 4 |" in text and "| **all** | medium/point-swap (aligned model) | 1 |" in text


def test_action_frames_recovers_a_known_gain_and_skips_each_demos_last_step(monkeypatch, capsys):
    """Synthetic demos where the gripper moves exactly ``gain * action`` per step: the script must
    report correlation 1 and that gain per axis. The last step of each demo (whose next state
    repeats the state) would break both if it were counted."""
    from xrobot.data import DemoArrays
    from xrobot.data.layout import ANCHOR_KEY, StateLayout

    frames = _load("action_frames")
    rng = np.random.default_rng(0)
    gains = np.array([0.010, 0.012, 0.008])  # metres per unit of action
    layout = StateLayout(("robot0_joint_pos_cos", ANCHOR_KEY), (2, 3))
    states, next_states, actions, starts = [], [], [], []
    for length in (7, 11, 5):
        a = rng.uniform(-1, 1, size=(length, 4))
        eef = np.concatenate([np.zeros((1, 3)), np.cumsum(gains * a[:-1, :3], axis=0)])
        s = np.concatenate([rng.normal(size=(length, 2)), eef], axis=1)
        starts.append(sum(len(x) for x in states))
        states.append(s)
        next_states.append(np.concatenate([s[1:], s[-1:]]))
        actions.append(a)
    demos = DemoArrays(np.concatenate(states), np.concatenate(actions), np.zeros(23, dtype=np.int64),
                       np.concatenate(next_states), np.array(starts), layout, "Sawyer", "osc")
    monkeypatch.setattr(frames, "load_demo_arrays", lambda path, tasks: demos)

    rows = frames.action_frame_rows("unused.hdf5", None)
    assert [r["axis"] for r in rows] == ["x", "y", "z"]
    assert all(r["steps"] == 23 - 3 and r["demos"] == 3 for r in rows)
    np.testing.assert_allclose([r["corr"] for r in rows], 1.0, atol=1e-9)
    np.testing.assert_allclose([r["gain_mm"] for r in rows], 1000 * gains, rtol=1e-9)
    assert frames.main(["unused.hdf5", "--tasks", "1,3"]) == 0
    assert "| Sawyer | osc | y | 3 | 20 | 1.000 |" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        frames.main(["unused.hdf5", "--tasks", "one"])

    joint = DemoArrays(*[getattr(demos, f) for f in ("states", "actions", "tasks", "next_states",
                                                      "episode_starts", "layout", "robot")], "joint")
    monkeypatch.setattr(frames, "load_demo_arrays", lambda path, tasks: joint)
    assert frames.main(["joint.hdf5"]) == 2
    assert "controller 'joint'" in capsys.readouterr().err


def test_demo_shortcuts_finds_the_key_that_copies_the_action(tmp_path, capsys):
    """A key that is a linear map of three of the four action dimensions leaves exactly the fourth's
    share of the action variance; noise keys leave nearly all of it; repeated actions are counted."""
    from conftest import synthetic_episode, synthetic_header
    from xrobot.data.hdf5 import DemoWriter

    shortcuts = _load("demo_shortcuts")
    path = tmp_path / "d.hdf5"
    rng = np.random.default_rng(0)
    with DemoWriter(path, synthetic_header()) as w:
        for i in range(6):
            ep = synthetic_episode(i % 2, i, length=40, rng=rng)
            ep.actions = np.repeat(ep.actions[::2], 2, axis=0)  # every action held for two steps
            ep.obs["robot0_eef_pos"] = 3.0 * ep.actions[:, :3] - 1.0
            w.add(ep)
    r = shortcuts.shortcut_stats(path, max_demos=10, repeat_tol=1e-6)
    assert r["demos"] == 6 and r["steps"] == 240
    assert 0.15 < r["unexplained"]["robot0_eef_pos"] < 0.35  # the 4th dimension's share, ~1/4
    assert min(v for k, v in r["unexplained"].items() if k != "robot0_eef_pos") > 0.8
    assert r["repeat_fraction"] == pytest.approx(20 / 39)  # 20 of each demo's 39 steps repeat
    assert shortcuts.main([str(path)]) == 0
    row = capsys.readouterr().out.splitlines()[-1]
    assert row.startswith(f"| {path} | 6 | 240 | robot0_eef_pos 0.")  # the best-fitting key first
    assert shortcuts.main([str(tmp_path / "none.hdf5")]) == 2
    assert "no such demo file" in capsys.readouterr().err


def test_expert_table_from_demos_reads_every_attempt_of_a_collection(small_collection, capsys):
    """``--from-demos`` tabulates a collection's own record (attempts, successes, the kept demos'
    lengths) without simulating; a missing file is a one-line refusal."""
    from xrobot.data.hdf5 import DemoFile

    mod = _load("expert_table")
    rows = mod.from_demos(small_collection.path, [0, 4, 8])
    assert [r["task"] for r in rows] == [0, 4]  # task 8 was not collected
    with DemoFile(small_collection.path) as f:
        stats = f.stats()
        lengths = [int(g.attrs["num_samples"]) for _, g in f.iter_demos([4])]
    four = rows[1]
    assert (four["episodes"], four["success"]) == (stats[4].attempts, stats[4].attempts - stats[4].failures
                                                   - stats[4].unstable)
    assert four["robot"] == "UR5e" and four["controller"] == "osc" and four["mean_length"] == np.mean(lengths)
    table = mod.markdown(rows)
    assert f"| UR5e | osc | {rows[0]['success']}/{rows[0]['episodes']} |" in table and table.rstrip().endswith("| — |")
    assert mod.main(["--robots", "UR5e", "--tasks", "0,4", "--from-demos", str(small_collection.path.parent)]) == 0
    assert "| UR5e | osc |" in capsys.readouterr().out
    assert mod.main(["--robots", "Panda", "--from-demos", str(small_collection.path.parent)]) == 2
    assert "Panda_osc.hdf5' does not exist" in capsys.readouterr().err


def test_robot_matrix_figures_draws_a_heatmap_per_controller_and_variant_and_keeps_foreign_files(tmp_path, capsys):
    """The figures script turns a robots table's cells into one SVG per controller and variant,
    replaces only files it wrote, and refuses a directory that is not a robots table."""
    import xml.etree.ElementTree as ET
    from types import SimpleNamespace

    from xrobot.table import Variant

    mod = _load("robot_matrix_figures")
    default, retarget = Variant("default recipe", recipe="default"), Variant("kinematic retargeting")
    cell = lambda c, a, b, v, rate: SimpleNamespace(row={"controller": c, "src": a, "tgt": b}, variant=v,
                                                    metrics={"success_rate": rate, "source_success_rate": 0.9})
    run = SimpleNamespace(cells=[cell("joint", "Panda", "IIWA", default, 0.8), cell("joint", "IIWA", "Panda", default, 0.6),
                                 cell("joint", "Panda", "IIWA", retarget, 0.3)])
    svgs = mod.figures(run.cells)
    assert sorted(svgs) == ["robots-joint-default-recipe.svg", "robots-joint-kinematic-retargeting.svg"]
    numbers = [t.text for t in ET.fromstring(svgs["robots-joint-default-recipe.svg"]).iter("{http://www.w3.org/2000/svg}text")]
    assert {"0.80", "0.60", "0.90"} <= set(numbers)
    assert mod.main([str(tmp_path), "--out", str(tmp_path / "figs")]) == 2
    assert "not an xrobot table directory" in capsys.readouterr().err
    assert not (tmp_path / "figs").exists()


def test_robot_matrix_figures_reads_cells_csv_and_merges_inputs(tmp_path, capsys):
    """A robots table's ``cells.csv`` (as the table writes it) gives back its cells' rates; inputs
    from two machines merge into one heatmap; a cell given twice and a file that is no table's
    cells.csv are one-line refusals that write nothing."""
    import xml.etree.ElementTree as ET

    import xrobot.arm.tables  # noqa: F401
    from xrobot.table import get_table, plan_table
    from xrobot.table.report import write_table

    mod = _load("robot_matrix_figures")

    def table_csv(name, pairs, rate):
        run = plan_table(get_table("robots"), "quick", out=tmp_path / name, device="cpu",
                         rows=[f"joint {a} -> {b}" for a, b in pairs])
        for c in run.cells:
            if c.variant.label == "default recipe":
                c.metrics = {"success_rate": rate, "source_success_rate": 0.95,
                             "evaluation": {"outcomes": {"success": 1, "missed": 1}}}
        write_table(run)
        return tmp_path / name / "cells.csv"

    first, second = table_csv("a", [("Panda", "IIWA")], 0.8), table_csv("b", [("IIWA", "Panda")], 0.65)
    cells = mod.cells_from_csv(first)
    assert [(c.row, c.variant.label, c.seed, c.target, c.metrics) for c in cells] == [
        ({"controller": "joint", "src": "Panda", "tgt": "IIWA"}, "default recipe", 0, 4,
         {"success_rate": 0.8, "source_success_rate": 0.95})]
    assert mod.cells_from_csv(first, seeds=[1]) == []
    assert mod.main([str(first), str(second), "--out", str(tmp_path / "figs")]) == 0
    svg = (tmp_path / "figs" / "robots-joint-default-recipe.svg").read_text()
    numbers = [t.text for t in ET.fromstring(svg.split("\n", 1)[1]).iter("{http://www.w3.org/2000/svg}text")]
    assert {"0.80", "0.65", "0.95"} <= set(numbers)
    capsys.readouterr()
    assert mod.main([str(first), str(first), "--out", str(tmp_path / "again")]) == 2
    assert "is in both" in capsys.readouterr().err and not (tmp_path / "again").exists()
    (tmp_path / "other.csv").write_text("a,b\n1,2\n")
    assert mod.main([str(tmp_path / "other.csv"), "--out", str(tmp_path / "again")]) == 2
    assert "is not a table's cells.csv" in capsys.readouterr().err
    (tmp_path / "header.csv").write_text("a,b\n")  # no cell line: still no table's file
    assert mod.main([str(tmp_path / "header.csv"), "--out", str(tmp_path / "again")]) == 2
    assert "is not a table's cells.csv" in capsys.readouterr().err
    bad = first.read_text().replace(",0,4,", ",zero,4,", 1)
    (tmp_path / "bad.csv").write_text(bad)
    assert mod.main([str(tmp_path / "bad.csv"), "--out", str(tmp_path / "again")]) == 2
    assert "line 2: not a cell's numbers" in capsys.readouterr().err
    assert mod.main([str(tmp_path / "missing.csv"), "--out", str(tmp_path / "again")]) == 2
    assert "does not exist" in capsys.readouterr().err and not (tmp_path / "again").exists()
