"""The fault suite, part two: nothing that is not ours is touched, and faults damage nothing.

Beside ``tests/test_faults.py`` (bad input), with its form: each case runs a command in-process
(or a real second process, for the lock) and must end with a one-line error (exit status 2) or the
correct result, and every file that existed before has the same bytes after (``_tree``). Faults:
an injected ``OSError(ENOSPC)`` (a full disk) while a demo batch, an export or a status file is
written; truncated or damaged status / metrics / config files; two processes on one run
directory; an export or a table pointed at a directory holding someone else's files. All on tiny
synthetic data: no simulator is built, and the whole file runs in seconds.
"""

from __future__ import annotations

import errno
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from conftest import synthetic_episode, synthetic_header
from test_faults import _tree
from xrobot.cli import main
from xrobot.data import schema as S
from xrobot.data.hdf5 import DemoFile, DemoWriter
from xrobot.errors import XRobotError


def _run(argv: list[str], capsys) -> tuple[int, str]:
    """``xrobot ARGV`` in-process: (exit status, stderr)."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as e:  # argparse refuses before the command runs
        code = e.code
    return code, capsys.readouterr().err.strip()


def _refused(argv: list[str], capsys, root: Path, needle: str) -> str:
    """Assert ``xrobot ARGV`` is refused in one line containing ``needle``, changing nothing under ``root``."""
    before = _tree(root)
    code, err = _run(argv, capsys)
    assert code == 2, err
    assert len(err.splitlines()) == 1, err
    assert needle in err, err
    assert _tree(root) == before, "a refused command changed the file system"
    return err


def _full_disk(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


# ---- export: only its own outputs ----------------------------------------------------------------

def _demo_file(path: Path, demos: int = 2, video: bool = False) -> Path:
    """A tiny robot demo file at 20 Hz (and, with ``video``, a video of each demo)."""
    header = synthetic_header()
    header[S.ENV_ARGS] = json.dumps({"env_name": "XLift", "xrobot": {"control_freq": 20, "camera": "frontview"}})
    with DemoWriter(path, header) as w:
        for i in range(demos):
            w.add(synthetic_episode(0, i, length=5))
    if video:
        from xrobot.video import write_mp4

        for i in range(demos):
            write_mp4(path.with_name(path.stem + "_videos") / f"demo_{i}.mp4",
                      [np.full((32, 32, 3), 10 * t, np.uint8) for t in range(6)], fps=20)
    return path


@pytest.fixture
def export_space(tmp_path) -> Path:
    pytest.importorskip("pyarrow", reason="the export extra (pyarrow) is not installed")
    data = tmp_path / "data"
    data.mkdir()
    _demo_file(data / "Sawyer_osc.hdf5")
    (data / "notes.txt").write_text("the user's own notes")
    return tmp_path


def test_export_overwrite_never_deletes_the_demo_file_or_its_neighbours(export_space, capsys):
    src = export_space / "data" / "Sawyer_osc.hdf5"
    for extra in ([], ["--overwrite"]):
        _refused(["export", src, "--out", export_space / "data", "--no-progress", *extra], capsys, export_space,
                 "holds the demo file being exported")
        _refused(["export", src, "--out", export_space, "--no-progress", *extra], capsys, export_space,
                 "holds the demo file being exported")


def test_export_refuses_a_directory_of_foreign_files_even_with_overwrite(export_space, capsys):
    src = export_space / "data" / "Sawyer_osc.hdf5"
    theirs = export_space / "theirs"
    (theirs / "meta").mkdir(parents=True)
    (theirs / "meta" / "info.json").write_text("{}")  # looks like a dataset, but no export manifest
    for extra in ([], ["--overwrite"]):
        _refused(["export", src, "--out", theirs, "--no-progress", *extra], capsys, export_space,
                 "holds files that xrobot export did not write ('meta/info.json')")


def test_export_overwrite_replaces_only_its_own_outputs(export_space, capsys):
    from xrobot.export.lerobot import MANIFEST

    src = export_space / "data" / "Sawyer_osc.hdf5"
    out = export_space / "ds"
    assert _run(["export", src, "--out", out, "--no-progress"], capsys)[0] == 0
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["complete"] and "meta/info.json" in manifest["files"]
    assert sorted(manifest["files"]) == sorted(str(p.relative_to(out)) for p in out.rglob("*")
                                               if p.is_file() and p.name != MANIFEST)
    _refused(["export", src, "--out", out, "--no-progress"], capsys, export_space, "pass --overwrite")
    (out / "meta" / "mine.txt").write_text("added by the user")
    _refused(["export", src, "--out", out, "--overwrite", "--no-progress"], capsys, export_space,
             "did not write ('meta/mine.txt')")
    (out / "meta" / "mine.txt").unlink()
    before = {k: v for k, v in _tree(export_space).items() if not k.startswith("ds")}
    assert _run(["export", src, "--out", out, "--overwrite", "--max-episodes", "1", "--no-progress"], capsys)[0] == 0
    assert {k: v for k, v in _tree(export_space).items() if not k.startswith("ds")} == before
    assert json.loads((out / "meta" / "info.json").read_text())["total_episodes"] == 1


def test_export_keeps_a_foreign_partial_folder_and_clears_its_own(export_space, capsys):
    from xrobot.export.lerobot import MANIFEST

    src = export_space / "data" / "Sawyer_osc.hdf5"
    partial = export_space / "ds.partial"
    partial.mkdir()
    (partial / "draft.txt").write_text("the user's draft")
    for extra in ([], ["--overwrite"]):
        _refused(["export", src, "--out", export_space / "ds", "--no-progress", *extra], capsys, export_space,
                 "ds.partial', where the export is written before it is moved to --out, holds files")
    (partial / "draft.txt").unlink()
    (partial / MANIFEST).write_text(json.dumps({"writer": "xrobot export", "complete": False, "files": []}))
    (partial / "meta").mkdir()  # a killed export's leftover: ours, cleared
    assert _run(["export", src, "--out", export_space / "ds", "--no-progress"], capsys)[0] == 0
    assert not partial.exists() and (export_space / "ds" / "meta" / "info.json").is_file()


@pytest.mark.parametrize("fps", ["1000000000", "0", "-5"])
def test_export_refuses_absurd_fps(export_space, capsys, fps):
    _refused(["export", export_space / "data" / "Sawyer_osc.hdf5", "--out", export_space / "ds", "--fps", fps,
              "--no-progress"], capsys, export_space, f"--fps must be an integer from 1 to 1000 (frames per second), got {fps}")


def test_export_out_naming_a_file_or_below_one_is_refused(export_space, capsys):
    src = export_space / "data" / "Sawyer_osc.hdf5"
    notes = export_space / "data" / "notes.txt"
    _refused(["export", src, "--out", notes, "--no-progress"], capsys, export_space, "is a file, not a directory")
    _refused(["export", src, "--out", notes / "ds", "--no-progress"], capsys, export_space, "which is a file, not a directory")
    _refused(["export", export_space / "data", "--out", export_space / "ds", "--no-progress"], capsys, export_space,
             "(it is a directory)")


def test_export_of_a_truncated_video_is_one_line_and_writes_nothing(tmp_path, capsys):
    pytest.importorskip("pyarrow", reason="the export extra (pyarrow) is not installed")
    src = _demo_file(tmp_path / "Sawyer_osc.hdf5", video=True)
    video = tmp_path / "Sawyer_osc_videos" / "demo_1.mp4"
    video.write_bytes(video.read_bytes()[: video.stat().st_size // 3])
    _refused(["export", src, "--out", tmp_path / "ds", "--no-progress"], capsys, tmp_path, "is damaged or truncated")
    video.write_bytes(b"")
    _refused(["export", src, "--out", tmp_path / "ds", "--no-progress"], capsys, tmp_path, "demo_1.mp4")


def test_export_on_a_full_disk_is_one_line_and_leaves_no_partial(export_space, capsys, monkeypatch):
    import pyarrow.parquet as pq

    monkeypatch.setattr(pq, "write_table", _full_disk)
    _refused(["export", export_space / "data" / "Sawyer_osc.hdf5", "--out", export_space / "ds", "--no-progress"],
             capsys, export_space, "no space left on the device")


# ---- table: only its own directory; a damaged cell is reported, the others tabulated -------------

TABLE = ["table", "table4", "--protocol", "quick", "--seeds", "0", "--settings", "O", "--device", "cpu"]


def _complete_cells(out: Path, rate: float = 0.5) -> list[Path]:
    """Write, for every cell of TABLE under ``out``, the files a finished cell leaves (its config as
    the pipeline records it, status complete, metrics): a finished table without running one."""
    import maze.tables  # noqa: F401
    from dataclasses import asdict

    from xrobot.methods import get_method
    from xrobot.table import get_table, plan_table

    run = plan_table(get_table("table4"), "quick", seeds=[0], out=out, device="cpu", rows=["O medium"])
    dirs = []
    for c in run.cells:
        domain = run.family.domain(c.config)
        settings = get_method(c.config.method).training_config(c.config, domain)
        d = Path(c.config.out)
        d.mkdir(parents=True)
        (d / "config.json").write_text(json.dumps({domain.config_key: asdict(c.config), "align": settings.to_dict()}))
        (d / "status.json").write_text(json.dumps({"state": "complete"}))
        (d / "metrics.json").write_text(json.dumps({"success_rate": rate, "config": asdict(c.config)}))
        dirs.append(d)
    return dirs


def test_table_refuses_a_directory_holding_the_users_files(tmp_path, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "table.md").write_text("# my own notes\n")
    for extra in ([], ["--report-only"]):
        _refused([*TABLE, "--out", mine, *extra], capsys, tmp_path, "holds files that are not table 'table4''s ('table.md')")
    _refused([*TABLE, "--out", mine / "table.md", "--report-only"], capsys, tmp_path, "is a file, not a directory")
    _refused([*TABLE, "--out", mine / "table.md" / "t"], capsys, tmp_path, "which is a file, not a directory")


def test_a_second_table_is_refused_in_a_finished_tables_directory(tmp_path, capsys):
    out = tmp_path / "t4"
    _complete_cells(out)
    assert _run([*TABLE, "--out", out, "--report-only"], capsys)[0] == 0  # a table from before manifests: adopted
    from xrobot.table.owner import TABLE_MANIFEST

    assert json.loads((out / TABLE_MANIFEST).read_text())["table"] == "table4"
    assert "Cells complete: 4/4" in (out / "table.md").read_text()
    for other, needle in ((["table2", "--protocol", "quick", "--settings", "O", "--mazes", "umaze"],
                           "holds table 'table4' (protocol 'quick'), not 'table2'"),
                          (["table4", "--protocol", "cpu", "--settings", "O"], "made with other options (demos: run 2")):
        for extra in ([], ["--report-only"]):
            _refused(["table", *other, "--seeds", "0", "--device", "cpu", "--out", out, *extra], capsys, tmp_path,
                     needle)


def test_table_report_only_on_a_missing_directory_is_refused_not_created(tmp_path, capsys):
    _refused([*TABLE, "--out", tmp_path / "nope", "--report-only"], capsys, tmp_path, "does not exist: there is no table")


@pytest.mark.parametrize("flag, value", [("--targets", "3-1"), ("--seeds", "3-1"), ("--seeds", "0-100000000000")])
def test_table_empty_or_huge_ranges_are_refused(tmp_path, capsys, flag, value):
    argv = [a for a in TABLE if a not in ("--seeds", "0")] + [flag, value, "--out", tmp_path / "t"]
    _refused(argv, capsys, tmp_path, f"{flag} '{value}': the range")


@pytest.mark.parametrize("damage", ["status", "metrics", "config"])
def test_a_table_reports_a_damaged_cell_and_tabulates_the_others(tmp_path, capsys, damage):
    out = tmp_path / "t4"
    cells = _complete_cells(out)
    bad = cells[1] / f"{damage}.json"
    bad.write_text(bad.read_text()[:7])  # a write cut short
    before = {k: v for k, v in _tree(tmp_path).items() if not k.startswith("t4/table") and not k.startswith("t4/cells")
              and not k.startswith("t4/.xrobot-table")}
    code, err = _run([*TABLE, "--out", out, "--report-only"], capsys)
    assert code == 0, err
    assert "Traceback" not in err and "JSONDecodeError" not in err
    text = (out / "table.md").read_text()
    assert "Cells complete: 3/4" in text
    assert f"{damage}.json" in text and "is damaged (not valid JSON" in text  # named among the failed cells
    after = {k: v for k, v in _tree(tmp_path).items() if k in before}
    assert after == before


# ---- one process per run directory -----------------------------------------------------------------

HOLD_LOCK = textwrap.dedent('''
    import sys, time
    from xrobot.report import RunDir
    RunDir(sys.argv[1]).lock().acquire()
    print("locked", flush=True)
    time.sleep(120)
''')


def _unfinished_run(root: Path) -> Path:
    """A data directory and a run of `xrobot transfer --out run --data-dir data` that stopped
    after alignment began (status running): a rerun of the same command resumes it."""
    from dataclasses import asdict

    from xrobot.arm.transfer import TransferConfig

    data = root / "data"
    data.mkdir()
    with DemoWriter(data / "Sawyer_osc.hdf5", synthetic_header("Sawyer", "osc")) as w:
        w.add(synthetic_episode(0, 0))
    cfg = TransferConfig.from_recipe("default", out=str(root / "run"), data_dir=str(data)).validate()
    run = root / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"transfer": asdict(cfg), "align": cfg.align_config().to_dict()}))
    (run / "status.json").write_text(json.dumps({"state": "running", "phases": ["data"]}))
    return run


def test_a_second_process_on_a_run_directory_is_refused_until_the_first_dies(tmp_path, capsys):
    run = _unfinished_run(tmp_path)
    holder = subprocess.Popen([sys.executable, "-c", HOLD_LOCK, str(run)], stdout=subprocess.PIPE, text=True,
                              env={**__import__("os").environ, "PYTHONPATH": str(Path(__file__).parents[1])})
    try:
        assert holder.stdout.readline().strip() == "locked"
        err = _refused(["transfer", "--out", run, "--data-dir", tmp_path / "data", "--no-progress"], capsys, tmp_path,
                       f"is in use by another process (pid {holder.pid})")
        assert "config.json" not in err
        from xrobot.report import RunDir

        with pytest.raises(XRobotError, match="in use by another process"):
            RunDir(run).lock().acquire()
    finally:
        holder.kill()  # kill -9: the kernel releases its lock
        holder.wait()
    with RunDir(run).lock() as lock:
        assert lock.held


def test_the_lock_file_alone_is_an_empty_run_directory(tmp_path):
    from xrobot.report import RunDir

    with RunDir(tmp_path / "new").create().lock():
        assert RunDir(tmp_path / "new").is_empty()
    RunDir(tmp_path / "new").clear()
    assert (tmp_path / "new" / ".xrobot.lock").exists()  # never removed: a held lock file stays the lock


@pytest.mark.parametrize("argv, needle", [
    (["transfer", "--tgt", "Jaco", "--out", "{root}/new", "--data-dir", "{root}/newdata"],
     "--tgt Jaco: the scripted expert cannot lift the cube"),
    (["transfer", "--src", "Jaco", "--tgt", "UR5e", "--out", "{root}/new"], "--src Jaco"),
    (["maze", "transfer", "--expert-noise", "2", "--out", "{root}/new", "--data-dir", "{root}/newdata"],
     "--expert-noise must be a number in [0, 1], got 2.0"),
])
def test_refusals_that_used_to_write_a_run_directory_write_nothing(tmp_path, capsys, monkeypatch, argv, needle):
    import xrobot.arm.transfer

    # no robot lacks an expert today (Jaco did until its gripper fix): the refusal is kept for the next
    monkeypatch.setattr(xrobot.arm.transfer, "NO_EXPERT_ROBOTS", ("Jaco",))
    (tmp_path / "notes.txt").write_text("someone's")
    _refused([a.replace("{root}", str(tmp_path)) for a in argv], capsys, tmp_path, needle)


# ---- demo files survive faults while collecting ---------------------------------------------------

def _two_demo_file(path: Path) -> Path:
    with DemoWriter(path, synthetic_header()) as w:
        w.add(synthetic_episode(0, 0))
        w.add(synthetic_episode(1, 1))
    return path


def _fail_after(monkeypatch, target, name: str, calls: int) -> None:
    """``target.name`` raises OSError(ENOSPC) from its ``calls + 1``-th call on (a disk that fills up)."""
    real, seen = getattr(target, name), []

    def filling(*args, **kwargs):
        seen.append(1)
        if len(seen) > calls:
            _full_disk()
        return real(*args, **kwargs)

    monkeypatch.setattr(target, name, filling)


@pytest.mark.parametrize("calls", [0, 3, 9])
def test_a_full_disk_mid_batch_leaves_the_demo_file_as_it_was(tmp_path, monkeypatch, calls):
    import h5py

    path = _two_demo_file(tmp_path / "Sawyer_osc.hdf5")
    before = _tree(tmp_path)
    w = DemoWriter(path, synthetic_header())
    w.add(synthetic_episode(2, 2))  # a batch under way: in the working copy, not yet in the file
    _fail_after(monkeypatch, h5py.Group, "create_dataset", calls)
    with pytest.raises(XRobotError, match="no space left on the device while writing demo file") as e:
        for i in range(3, 6):
            w.add(synthetic_episode(0, i))
    assert len(str(e.value).splitlines()) == 1
    w.close()  # after the error: commits nothing
    monkeypatch.undo()
    assert _tree(tmp_path) == before  # no working copy, no lock file left
    with DemoFile(path) as f:
        assert f.demos() == ["demo_0", "demo_1"]
    with DemoWriter(path, synthetic_header()) as w:  # the file takes demos again
        assert w.add(synthetic_episode(2, 2)) == "demo_2"


def test_a_full_disk_on_a_new_file_leaves_no_file(tmp_path, monkeypatch):
    import h5py

    _fail_after(monkeypatch, h5py.Group, "create_dataset", 2)
    w = DemoWriter(tmp_path / "new.hdf5", synthetic_header())
    with pytest.raises(XRobotError, match="no space left"):
        w.add(synthetic_episode(0, 0))
    w.close()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("stage", ["copyfile", "replace"])
def test_a_full_disk_while_committing_keeps_the_last_commit(tmp_path, monkeypatch, stage):
    import os
    import shutil

    path = _two_demo_file(tmp_path / "Sawyer_osc.hdf5")
    before = _tree(tmp_path)
    monkeypatch.setattr(DemoWriter, "COMMIT_EVERY_S", 0.0)  # every demo is a batch of its own
    if stage == "copyfile":  # the working copy of the file cannot be made
        monkeypatch.setattr(shutil, "copyfile", _full_disk)
        with pytest.raises(XRobotError, match="no space left"):
            DemoWriter(path, synthetic_header())
    else:  # the swap itself fails
        w = DemoWriter(path, synthetic_header())
        monkeypatch.setattr(os, "replace", _full_disk)
        with pytest.raises(XRobotError, match="no space left"):
            w.add(synthetic_episode(0, 2))
    monkeypatch.undo()
    assert _tree(tmp_path) == before


def test_each_commit_is_whole_and_a_later_fault_keeps_it(tmp_path, monkeypatch):
    import h5py

    path = _two_demo_file(tmp_path / "Sawyer_osc.hdf5")
    monkeypatch.setattr(DemoWriter, "COMMIT_EVERY_S", 0.0)
    monkeypatch.setattr(DemoWriter, "COMMIT_COST_FACTOR", 0.0)
    w = DemoWriter(path, synthetic_header())
    w.add(synthetic_episode(2, 2))  # committed at once
    committed = _tree(tmp_path)
    with DemoFile(path) as f:
        assert f.demos() == ["demo_0", "demo_1", "demo_2"]
    _fail_after(monkeypatch, h5py.Group, "create_dataset", 1)
    with pytest.raises(XRobotError, match="no space left"):
        w.add(synthetic_episode(0, 3))
    w.close()
    assert _tree(tmp_path) == {k: v for k, v in committed.items() if not k.endswith(".lock")}  # and the lock gone


def test_a_second_writer_of_one_demo_file_is_refused(tmp_path):
    path = _two_demo_file(tmp_path / "Sawyer_osc.hdf5")
    with DemoWriter(path, synthetic_header()):
        with pytest.raises(XRobotError, match=r"demo file '.*Sawyer_osc.hdf5' is in use by another process \(pid"):
            DemoWriter(path, synthetic_header())
        with DemoFile(path) as f:  # readers are not held up: they read the last commit
            assert len(f.demos()) == 2


KEEP_WRITING = textwrap.dedent('''
    import sys
    sys.path.insert(0, sys.argv[2])
    from conftest import synthetic_episode, synthetic_header
    from xrobot.data.hdf5 import DemoWriter
    DemoWriter.COMMIT_EVERY_S, DemoWriter.COMMIT_COST_FACTOR = 0.0, 0.0
    w = DemoWriter(sys.argv[1], synthetic_header())
    i = 2
    while True:
        w.add(synthetic_episode(i % 3, i, length=50))
        i += 1
''')


def test_kill_9_while_writing_loses_no_committed_demo(tmp_path):
    """A writer killed at a random point: the file opens, its first demos are byte for byte the
    same, and a new writer takes it over (the dead one's lock and working copy are cleared)."""
    import os
    import time

    path = _two_demo_file(tmp_path / "Sawyer_osc.hdf5")
    with DemoFile(path) as f:
        first = {n: f[n][S.ACTIONS][()].tobytes() for n in f.demos()}
    tests = Path(__file__).parent
    proc = subprocess.Popen([sys.executable, "-c", KEEP_WRITING, str(path), str(tests)],
                            env={**os.environ, "PYTHONPATH": str(tests.parent)})
    try:
        deadline = time.time() + 60
        while time.time() < deadline:
            with DemoFile(path) as f:
                if len(f.demos()) >= 8:
                    break
            time.sleep(0.05)
        time.sleep(np.random.default_rng().uniform(0, 0.2))
    finally:
        proc.kill()
        proc.wait()
    with DemoFile(path) as f:
        names = f.demos()
        assert len(names) >= 8
        assert {n: f[n][S.ACTIONS][()].tobytes() for n in first} == first
    with DemoWriter(path, synthetic_header()) as w:
        assert w.demo_names() == names
        w.add(synthetic_episode(0, 99))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["Sawyer_osc.hdf5"]


def test_maze_collect_on_a_full_disk_is_one_line_and_keeps_the_file(tmp_path, capsys, monkeypatch):
    import h5py

    argv = ["maze", "collect", "--maze", "umaze", "--domain", "point", "--data-dir", tmp_path, "--no-progress"]
    assert _run([*argv, "--goals", "0", "--episodes", "1"], capsys)[0] == 0
    monkeypatch.setattr(DemoWriter, "COMMIT_EVERY_S", 1e9)  # one batch: the whole run
    _fail_after(monkeypatch, h5py.Group, "create_dataset", 8)
    _refused([*argv, "--goals", "0,4", "--episodes", "2"], capsys, tmp_path, "no space left on the device")


# ---- nonsense values: refused in one line, before anything is written -----------------------------

@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    """A maze run, a run whose config.json is a JSON list, one with a truncated status, a
    truncated checkpoint, and a plain file."""
    root = tmp_path_factory.mktemp("nonsense")
    maze_run = root / "mazerun"
    maze_run.mkdir()
    (maze_run / "config.json").write_text(json.dumps({"maze_transfer": {"maze": "umaze"}, "align": {}}))
    (maze_run / "status.json").write_text(json.dumps({"state": "complete"}))
    (maze_run / "checkpoint.pt").write_bytes(b"not a checkpoint")
    listed = root / "listrun"
    listed.mkdir()
    (listed / "config.json").write_text("[1, 2, 3]")
    cut = root / "cutrun"
    cut.mkdir()
    (cut / "config.json").write_text(json.dumps({"transfer": {}}))
    (cut / "status.json").write_text('{"state": "runn')
    (cut / "metrics.json").write_text("")
    broken = root / "brokenckpt"
    broken.mkdir()
    (broken / "config.json").write_text(json.dumps({"transfer": {}}))
    (broken / "checkpoint.pt").write_bytes(b"PK\x03\x04 truncated")
    (root / "file.txt").write_text("a file")
    whole = _two_demo_file(root / "whole.hdf5").read_bytes()
    (root / "UR5e_osc.hdf5").write_bytes(whole[: len(whole) // 2])  # a demo file cut short
    return root


E24, S20 = str(10**24), str(10**20)
NONSENSE = [
    (["collect", "--robot", "UR5e", "--tasks", "0", "--episodes", E24, "--out", "{root}/n.hdf5"],
     f"--episodes must be <= 1000000, got {E24}"),
    (["transfer", "--episodes", E24, "--out", "{root}/new"], f"--episodes must be <= 1000000, got {E24}"),
    (["maze", "transfer", "--demos", E24, "--out", "{root}/new"], f"--demos must be <= 1000000, got {E24}"),
    (["maze", "collect", "--domain", "point", "--episodes", E24, "--data-dir", "{root}/md"], "--episodes must be <= 1000000"),
    (["maze", "evaluate", "{root}/mazerun", "--episodes", E24], "--episodes must be <= 1000000"),
    (["collect", "--robot", "UR5e", "--seed", S20, "--out", "{root}/n.hdf5"], f"--seed must be <= 4294967295, got {S20}"),
    (["transfer", "--seed", S20, "--out", "{root}/new"], "--seed must be <= 4294967295"),
    (["maze", "collect", "--domain", "point", "--seed", S20, "--data-dir", "{root}/md"], "--seed must be <= 4294967295"),
    (["maze", "transfer", "--seed", S20, "--out", "{root}/new"], "--seed must be <= 4294967295"),
    (["evaluate", "{root}/mazerun", "--seed", S20], "--seed must be <= 4294967295"),
    (["transfer", "--threads", E24, "--out", "{root}/new"], "--threads must be <= 1024"),
    (["collect", "--robot", "UR5e", "--workers", E24, "--out", "{root}/n.hdf5"], "--workers must be <= 1024"),
    (["transfer", "--out", "{root}/file.txt"], "is not an xrobot run directory"),
    (["transfer", "--out", "{root}/file.txt/run"], "lies below '{root}/file.txt', which is a file"),
    (["maze", "transfer", "--out", "{root}/file.txt/run"], "which is a file, not a directory"),
    (["collect", "--robot", "UR5e", "--out", "{root}/file.txt/d.hdf5"], "which is a file, not a directory"),
    (["maze", "collect", "--domain", "point", "--data-dir", "{root}/file.txt"], "--data-dir '{root}/file.txt' is a file"),
    (["table", "table7", "--out", "{root}/file.txt/t"], "which is a file, not a directory"),
    (["outcomes", "{root}/mazerun", "--out", "{root}/file.txt/o.md"], "which is a file, not a directory"),
    (["transfer", "--out", "{root}/listrun"], "config.json '{root}/listrun/config.json' is damaged (it holds JSON a list"),
    (["evaluate", "{root}/listrun"], "config.json '{root}/listrun/config.json' is damaged"),
    (["evaluate", "{root}/mazerun"], "is a maze run, not a robot run; `xrobot evaluate` evaluates robot runs; "
                                     "use `xrobot maze evaluate {root}/mazerun`"),
    (["maze", "evaluate", "{root}/brokenckpt"], "is a robot run, not a maze run"),
    (["evaluate", "{root}/brokenckpt"], "'{root}/brokenckpt/checkpoint.pt' is not a readable xrobot checkpoint"),
    (["evaluate", "{root}/cutrun"], "status.json '{root}/cutrun/status.json' is damaged (not valid JSON"),
    (["transfer", "--out", "{root}/cutrun"], "status.json '{root}/cutrun/status.json' is damaged"),
    (["outcomes", "{root}/cutrun"], "metrics.json '{root}/cutrun/metrics.json' is damaged (it is empty)"),
    (["collect", "--robot", "UR5e", "--tasks", "0", "--episodes", "1", "--out", "{root}/UR5e_osc.hdf5"],
     "cannot read demo file '{root}/UR5e_osc.hdf5': Unable to synchronously open file (truncated file"),
    (["export", "{root}/UR5e_osc.hdf5", "--out", "{root}/ds"], "cannot read demo file '{root}/UR5e_osc.hdf5'"),
    (["transfer", "--src", "Sawyer", "--tgt", "UR5e", "--data-dir", "{root}", "--out", "{root}/new"],
     "cannot read demo file '{root}/UR5e_osc.hdf5'"),
]


@pytest.mark.parametrize("argv, needle", NONSENSE, ids=[" ".join(a)[:60] for a, _ in NONSENSE])
def test_nonsense_is_one_line_and_writes_nothing(runs, capsys, argv, needle):
    _refused([a.replace("{root}", str(runs)) for a in argv], capsys, runs, needle.replace("{root}", str(runs)))


def test_the_gym_envs_refuse_options_contradicting_their_id_and_non_finite_actions():
    gymnasium = pytest.importorskip("gymnasium")
    import maze  # noqa: F401  (registers the ids)

    umaze = "xrobot/Maze2D-O-umaze-target-v0"
    with pytest.raises(XRobotError, match=r"is the 'umaze' maze's env; maze='medium' contradicts its id"):
        gymnasium.make(umaze, maze="medium")
    with pytest.raises(XRobotError, match=r"is the 'point-swap' domain's env; domain='ant' contradicts its id"):
        gymnasium.make(umaze, domain="ant")
    env = gymnasium.make(umaze, maze="umaze")  # the id's own value is no contradiction
    try:
        env.reset(seed=0)
        before = env.unwrapped.data.qpos.copy()
        for bad in ([np.nan, 0.0], [0.0, np.inf]):
            with pytest.raises(XRobotError, match="actions must be finite"):
                env.step(np.array(bad))
        np.testing.assert_array_equal(env.unwrapped.data.qpos, before)  # nothing stepped, nothing reset
    finally:
        env.close()


def test_kill_9_of_a_table_leaves_no_cell_running(tmp_path):
    """``kill -9`` of a table's own process (no handler runs): its cells get SIGTERM from the
    kernel (PR_SET_PDEATHSIG), stop as an interrupted run does, and none runs on as an orphan;
    none prints a traceback for the table it can no longer tell (found by scripts/kill_soak.py
    --table: each cell's last word to its dead table was a BrokenPipeError)."""
    import os
    import signal
    import time

    from test_table import start_slow_table

    if not sys.platform.startswith("linux"):
        pytest.skip("the parent-death signal is Linux's")
    log = tmp_path / "stderr.log"
    with open(log, "w") as err:
        table, started = start_slow_table(tmp_path, stderr=err)
    assert len(started) == 2
    table.send_signal(signal.SIGKILL)
    table.wait(timeout=30)
    deadline = time.time() + 60
    alive = set(started)
    while alive and time.time() < deadline:
        for pid in list(alive):
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                alive.discard(pid)
        time.sleep(0.2)
    assert not alive, f"cells {sorted(alive)} outlived their killed table"
    assert sorted(int(p.name.split("-")[1]) for p in tmp_path.glob("interrupted-*")) == started
    assert "Traceback" not in log.read_text(), log.read_text()[-1500:]


def test_a_run_killed_mid_write_keeps_a_whole_status_and_reruns(tmp_path, monkeypatch):
    """A kill during an atomic write leaves the old status whole and a temporary file, which a
    rerun (or --overwrite) treats as the run's own leftover, not as a foreign file."""
    import os

    from xrobot.report import RunDir

    run = RunDir(tmp_path / "run").create()
    run.set_status("running", phases=["data"])
    whole = run.status.read_bytes()

    def killed(src, dst):
        raise KeyboardInterrupt  # the moment between the temporary file and the rename

    monkeypatch.setattr(os, "replace", killed)
    with pytest.raises(KeyboardInterrupt):
        run.set_status("complete")
    monkeypatch.undo()
    assert run.status.read_bytes() == whole and run.read_status()["state"] == "running"
    fresh = RunDir(tmp_path / "new").create()
    (fresh.path / ".config.json.abc123.tmp").write_text('{"tran')  # killed before its first config
    assert fresh.is_empty()
    fresh.clear()
    assert [p.name for p in fresh.path.iterdir()] == []


def test_a_damaged_export_or_table_manifest_is_one_line(export_space, capsys):
    from xrobot.export.lerobot import MANIFEST
    from xrobot.table.owner import TABLE_MANIFEST

    src = export_space / "data" / "Sawyer_osc.hdf5"
    out = export_space / "ds"
    assert _run(["export", src, "--out", out, "--no-progress"], capsys)[0] == 0
    (out / MANIFEST).write_text('{"files": ["meta/in')
    for extra in ([], ["--overwrite"]):
        _refused(["export", src, "--out", out, "--no-progress", *extra], capsys, export_space,
                 "export manifest '" + str(out / MANIFEST) + "' is damaged (not valid JSON")
    (out / MANIFEST).write_text(json.dumps({"files": ["../data/notes.txt"]}))  # not an export's own
    _refused(["export", src, "--out", out, "--overwrite", "--no-progress"], capsys, export_space,
             "names '../data/notes.txt', outside")
    table = export_space / "t4"
    table.mkdir()
    (table / TABLE_MANIFEST).write_text("[]")
    _refused([*TABLE, "--out", table, "--report-only"], capsys, export_space,
             "table manifest '" + str(table / TABLE_MANIFEST) + "' is damaged (it holds JSON a list")


def test_an_attempt_is_committed_only_with_its_demo(tmp_path, monkeypatch):
    """A resumed collection continues after the file's last recorded attempt: an attempt
    committed without its demo (a kill between the two) would be skipped, and the rerun's demos
    would differ from an uninterrupted run's (found by scripts/kill_soak.py)."""
    monkeypatch.setattr(DemoWriter, "COMMIT_EVERY_S", 0.0)
    monkeypatch.setattr(DemoWriter, "COMMIT_COST_FACTOR", 0.0)
    path = tmp_path / "Sawyer_osc.hdf5"
    w = DemoWriter(path, synthetic_header())
    first = synthetic_episode(0, 0)
    w.record_attempt(first)
    w.add(first)
    w.record_attempt(synthetic_episode(0, 1))  # the next attempt, its demo not yet written
    with DemoFile(path) as f:  # what a kill -9 here would leave
        assert f.demos() == ["demo_0"] and f.stats()[0].last_attempt == 0
    w.close()


def test_a_partial_folder_killed_while_it_was_cleared_or_marked_is_still_ours(export_space, capsys):
    """Kills found by scripts/kill_soak.py: an export's working folder is marked before anything
    else goes in, and cleared with its manifest last, so every state a kill leaves is recognised."""
    from xrobot.export.lerobot import MANIFEST, _remove_partial

    src = export_space / "data" / "Sawyer_osc.hdf5"
    partial = export_space / "ds.partial"
    (partial / "meta").mkdir(parents=True)
    (partial / MANIFEST).write_text(json.dumps({"writer": "xrobot export", "files": []}))
    (partial / "data").mkdir()
    (partial / "data" / "file-000.parquet").write_bytes(b"half")
    real_rmdir, cut = Path.rmdir, []

    def killed_midway(self):  # the kill lands after the first folder went
        if cut:
            raise KeyboardInterrupt
        cut.append(self)
        return real_rmdir(self)

    Path.rmdir = killed_midway
    try:
        with pytest.raises(KeyboardInterrupt):
            _remove_partial(partial)
    finally:
        Path.rmdir = real_rmdir
    assert (partial / MANIFEST).is_file()  # still marked ours
    (export_space / "ds2.partial").mkdir()
    (export_space / "ds2.partial" / f".{MANIFEST}.x1y2.tmp").write_text('{"wri')  # killed while marking it
    for out in ("ds", "ds2"):
        assert _run(["export", src, "--out", export_space / out, "--no-progress"], capsys)[0] == 0
        assert not (export_space / f"{out}.partial").exists()
