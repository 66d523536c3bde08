"""The checks of scripts/kill_soak.py (its soaks take minutes; these check what they rely on, in
seconds): finding every process a killed command left, probing locks without writing them, and
telling a finished table's files from damaged or foreign ones."""

from __future__ import annotations

import os
import subprocess
import sys
import uuid

import pytest
from conftest import load_script

soak = load_script("kill_soak")

linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")


@linux
def test_a_tagged_command_is_found_with_its_re_parented_children_and_nothing_else(tmp_path):
    """A command's grandchild outlives it (re-parented, as a table's cell is when its table is
    killed): it is found by the tag its environment inherited; an untagged process is not."""
    tag = uuid.uuid4().hex
    pid_file = tmp_path / "grandchild"
    code = (f"import subprocess, sys; p = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)']); "
            f"open({str(pid_file)!r}, 'w').write(str(p.pid))")
    subprocess.run([sys.executable, "-c", code], env={**os.environ, soak.TAG: tag}, check=True)
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"],
                             env={**os.environ, soak.TAG: uuid.uuid4().hex})
    grandchild = int(pid_file.read_text())
    try:
        assert soak.tagged_processes(tag) == [grandchild]  # its parent has ended; it runs on
    finally:
        os.kill(grandchild, 9)
        other.kill()
        other.wait()
    for _ in range(100):  # the kernel reaps the re-parented grandchild
        if not soak.tagged_processes(tag):
            break
        import time

        time.sleep(0.05)
    assert soak.tagged_processes(tag) == []


def test_a_lock_is_reported_held_only_while_a_process_holds_it_and_is_not_written(tmp_path):
    from xrobot.safeio import RunLock

    cell = tmp_path / "table" / "cell"
    cell.mkdir(parents=True)
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from xrobot.safeio import RunLock; "
                               f"RunLock({str(cell)!r}).acquire(); print('held', flush=True); time.sleep(60)"],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        lock = cell / ".xrobot.lock"
        before = lock.read_bytes()
        assert soak.held_locks(tmp_path) == [lock]
        assert lock.read_bytes() == before  # the probe wrote nothing (the holder's pid stays)
    finally:
        holder.kill()
        holder.wait()
    assert soak.held_locks(tmp_path) == []  # the kernel released it with its holder
    RunLock(cell).acquire().release()  # and a rerun takes it


CSV = ("row,variant,seed,target,success_rate,source_success_rate,run_dir\n"
       "O umaze,default recipe,0,4,0.0,0.0,{out}/a/target4_seed0\n"
       "O umaze,paper recipe,0,4,0.5,0.0,{out}/b/target4_seed0\n")


def _table(path, csv_text=CSV, md="# T\n\nCommand: `xrobot table t --out {out}`\n"):
    path.mkdir()
    (path / "cells.csv").write_text(csv_text.format(out=path))
    (path / "table.md").write_text(md.format(out=path))
    return path


def test_table_files_are_the_finished_tables_when_absent_or_equal_to_the_reference_but_their_path(tmp_path):
    ref = _table(tmp_path / "ref")
    assert soak.read_cells_csv(ref / "cells.csv") == {
        ("O umaze", "default recipe", "0", "4"): {"success_rate": "0.0", "source_success_rate": "0.0"},
        ("O umaze", "paper recipe", "0", "4"): {"success_rate": "0.5", "source_success_rate": "0.0"}}
    empty = tmp_path / "none"
    empty.mkdir()
    assert soak.table_outputs_fault(empty, ref) is None  # a killed table wrote neither
    assert soak.table_outputs_fault(_table(tmp_path / "same"), ref) is None  # another --out, the same table


@pytest.mark.parametrize("damage", ["cut", "rate", "md"])
def test_a_cut_or_different_table_file_is_a_fault(tmp_path, damage):
    ref = _table(tmp_path / "ref")
    if damage == "cut":  # a cells.csv cut short inside its last line
        bad = _table(tmp_path / "bad", CSV[:CSV.rindex(",0.0,")])
    elif damage == "rate":
        bad = _table(tmp_path / "bad", CSV.replace("0.5", "1.0"))
    else:
        bad = _table(tmp_path / "bad", md="# T\n")
    assert soak.table_outputs_fault(bad, ref) is not None


GLFW_PROBE = 'Traceback (most recent call last):\n  File "<string>", line 28, in <module>\nEOFError: EOF when reading a line\n'
OURS = ('Traceback (most recent call last):\n  File "xrobot/table/run.py", line 194, in _cell_process\n'
        '    conn.send(("interrupted", None))\nBrokenPipeError: [Errno 32] Broken pipe\n')


def test_a_traceback_counts_unless_it_is_a_dependencys_known_helper_cut_off_by_the_kill():
    assert soak.our_traceback("") == soak.our_traceback("collecting...\n") == ""
    assert soak.our_traceback("collecting...\n" + GLFW_PROBE) == ""  # pyGLFW's probe, met EOF
    assert soak.our_traceback(GLFW_PROBE + OURS).endswith("BrokenPipeError: [Errno 32] Broken pipe")
    assert soak.our_traceback(OURS.replace("BrokenPipeError: [Errno 32] Broken pipe", "EOFError: EOF when reading a line"))
