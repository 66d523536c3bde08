"""Kill -9 xrobot's long commands at random moments, again and again, and check that nothing
complete is ever lost: a fault soak (seconds per run on the maze's point domain).

1. An uninterrupted ``xrobot maze collect`` into ``WORK/ref`` is the reference.
2. The same command into ``WORK/soak`` is started ``--kills`` times and killed with SIGKILL at a
   random moment of its run (each start resumes what the last kill left; a finished file is
   removed first); after each kill the file must open, hold every demo it held before the start,
   and each demo must be the reference's demo of the same name, value for value (nothing
   half-written, nothing committed lost). A last rerun then finishes it: the file must hold
   exactly the reference's demos.
3. ``xrobot export`` of the finished file is killed the same way: after each kill ``--out`` is
   absent or a complete export, and a rerun (``--overwrite`` when one exists) always succeeds.
4. With ``--transfer``, a small ``xrobot maze transfer`` is killed the same way (resuming between
   kills): its status and config always read back, no kill leaves the run locked, and the finished
   run's success rate is the uninterrupted run's. ``--robot-transfer`` does the same to a tiny
   robosuite ``xrobot transfer --src Sawyer --tgt UR5e`` (a minute to collect its demos, then
   seconds per run).
5. With ``--table``, a two-cell ``xrobot table`` (maze-recipes, protocol quick, ``--jobs 2``) is
   killed the same way on its main process: after each kill its cells' processes must end by
   themselves (none left running as an orphan), no lock of the table or of a cell may stay held,
   ``table.md`` and ``cells.csv`` are absent or the finished table's, and the finished table's cells
   have the uninterrupted table's success rates.

After every kill of every soak, no process the killed command started may stay running (each start
is tagged in its environment, so its descendants are found wherever they were re-parented), and
its stderr shows no traceback but a dependency's known one (:data:`FOREIGN_TRACEBACKS`).
``--skip-collect`` leaves out soaks 1-3 to run only the others.

Prints one line per kill and a summary; exits 1 if any check failed. Run from the repository:
``python scripts/kill_soak.py --kills 20 --work /tmp/soak``.
"""

from __future__ import annotations

import argparse
import csv
import errno
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: The environment variable that tags every process one start of a command makes.
TAG = "XROBOT_KILL_SOAK_TAG"
#: How long a killed command's descendants have to end by themselves: a table's cells get SIGTERM
#: when it dies and save what they have (the table's own grace for them is 60 s).
ORPHAN_WAIT_S = 90.0
#: A traceback a kill cuts out of a dependency's helper, not ours: on import, pyGLFW (imported by
#: gymnasium's MuJoCo envs) starts ``python -c`` to probe a library, which reads the library's path
#: from its stdin and meets EOF if its parent is killed within those milliseconds; it then exits.
FOREIGN_TRACEBACKS = (re.compile(r'Traceback \(most recent call last\):\n  File "<string>", line \d+, in <module>\n'
                                 r'EOFError: EOF when reading a line\n?'),)


def _collect_cmd(data_dir: Path, goals: str, episodes: int) -> list[str]:
    return [sys.executable, "-m", "xrobot", "maze", "collect", "--maze", "umaze", "--domain", "point",
            "--goals", goals, "--episodes", str(episodes), "--data-dir", str(data_dir), "--no-progress"]


def _demos(path: Path) -> dict[str, dict[str, np.ndarray]]:
    """Every complete demo of ``path``: its actions, states and observations."""
    from xrobot.data import schema as S
    from xrobot.data.hdf5 import DemoFile

    out = {}
    with DemoFile(path) as f:
        for name, g in f.iter_demos():
            out[name] = {"actions": g[S.ACTIONS][()], "states": g[S.STATES][()],
                         **{f"obs/{k}": g[S.OBS][k][()] for k in g[S.OBS]}, "task": np.array(g.attrs[S.DEMO_TASK])}
    return out


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def tagged_processes(tag: str) -> list[int]:
    """The running processes whose environment carries ``TAG=tag``: every process one start of a
    command made, its main process's children included, wherever they were re-parented (Linux's
    ``/proc``; an empty list elsewhere)."""
    needle = f"{TAG}={tag}".encode()
    pids = []
    for entry in Path("/proc").glob("[0-9]*"):
        try:
            env = (entry / "environ").read_bytes()  # a zombie's reads empty: it runs nothing
        except OSError:  # ended meanwhile, or not ours to read
            continue
        if needle in env.split(b"\0"):
            pids.append(int(entry.name))
    return sorted(pids)


def held_locks(root: Path) -> list[Path]:
    """The lock files (``.*.lock``) under ``root`` that some process still holds: each is probed
    with a non-blocking ``flock`` on a read-only descriptor, so nothing is written."""
    import fcntl

    held = []
    for path in sorted(root.rglob(".*.lock")) if root.exists() else []:
        try:
            fd = os.open(path, os.O_RDONLY)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            fcntl.flock(fd, fcntl.LOCK_UN)
        except OSError as e:
            if e.errno in (errno.EAGAIN, errno.EACCES):
                held.append(path)
        finally:
            os.close(fd)
    return held


@dataclass
class Killed:
    """One start of a command, killed with SIGKILL on its main process (or ended first)."""

    at: float  #: seconds after the start
    code: int | None  #: its exit status, if it ended before the kill
    lingered: float = 0.0  #: seconds its other processes took to end after it
    orphans: list[int] = field(default_factory=list)  #: pids still running after ORPHAN_WAIT_S (killed)
    traceback: str = ""  #: the end of its stderr, if that shows a traceback

    def line(self) -> str:
        """``at 3.1 s`` (with how it ended first, and how long the rest of it took to end)."""
        return (f"at {self.at:.1f} s{' (it had ended, exit ' + str(self.code) + ')' if self.code is not None else ''}"
                f"{f', its other processes ended {self.lingered:.1f} s later' if self.lingered >= 0.5 else ''}")

    def faults(self, what: str) -> list[str]:
        """What went wrong, as failure lines: a refusal (a nonzero exit before the kill), orphans,
        a traceback."""
        out = []
        if self.code not in (None, 0):  # refused what the last kill left (a lock, a damaged file)
            out.append(f"{what}: it ended with exit {self.code} before the kill")
        if self.orphans:
            out.append(f"{what}: processes {self.orphans} still ran {ORPHAN_WAIT_S:.0f} s after the kill (orphans)")
        if self.traceback:
            out.append(f"{what}: a traceback: {self.traceback}")
        return out


def kill_at_random(cmd: list[str], seconds: float, rng: np.random.Generator, log: Path | None = None,
                   env: dict[str, str] | None = None) -> Killed:
    """Start ``cmd`` (its stderr into ``log``), SIGKILL its main process after a random time in
    [0.2, ``seconds``], then wait up to :data:`ORPHAN_WAIT_S` for every other process it started
    to end by itself; those still running then are orphans, killed here so the soak goes on."""
    tag = uuid.uuid4().hex
    full_env = {**os.environ, **(env or {}), TAG: tag}
    with open(log or os.devnull, "w") as err:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, env=full_env)
        wait = float(rng.uniform(0.2, seconds))
        try:
            code = proc.wait(timeout=wait)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            code = None
        gone, left = time.time(), tagged_processes(tag)
        while left and time.time() < gone + ORPHAN_WAIT_S:
            time.sleep(0.2)
            left = tagged_processes(tag)
        killed = Killed(wait, code, time.time() - gone)
        for pid in left:
            killed.orphans.append(pid)
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    if log is not None:
        killed.traceback = our_traceback(log.read_text(errors="replace"))
    return killed


def our_traceback(stderr: str) -> str:
    """The end of the last traceback in ``stderr`` that is not one of :data:`FOREIGN_TRACEBACKS`
    (three lines joined by `` | ``), or ``""``."""
    for known in FOREIGN_TRACEBACKS:
        stderr = known.sub("", stderr)
    if "Traceback (most recent call last)" not in stderr:
        return ""
    return " | ".join(stderr.strip().splitlines()[-3:])[-300:]


def _same_weights(a: Path, b: Path) -> bool:
    """Whether two checkpoints hold the same model weights, tensor for tensor."""
    import torch

    wa = torch.load(a, weights_only=True)["model_state"]
    wb = torch.load(b, weights_only=True)["model_state"]
    return wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)


def _maze_transfer_cmd(work: Path, out: str) -> list[str]:
    """A small maze transfer (seconds per phase), its demos in ``WORK/tdata``."""
    return [sys.executable, "-m", "xrobot", "maze", "transfer", "--setting", "O", "--maze", "umaze", "--demos", "20",
            "--align-epochs", "4", "--adapt-epochs", "4", "--max-steps-per-epoch", "30", "--min-steps-per-epoch", "30",
            "--episodes", "4", "--source-episodes", "1", "--video", "0", "--no-score", "--no-picture", "--threads", "1",
            "--data-dir", str(work / "tdata"), "--out", str(work / out), "--no-progress"]


def _robot_transfer_cmd(work: Path, out: str) -> list[str]:
    """A tiny robosuite transfer, Sawyer -> UR5e (2 demos per task, collected into ``WORK/rdata``
    in about a minute; then seconds per run), on the CPU without video."""
    return [sys.executable, "-m", "xrobot", "transfer", "--src", "Sawyer", "--tgt", "UR5e", "--demos", "2",
            "--align-epochs", "3", "--adapt-epochs", "3", "--max-steps-per-epoch", "20", "--min-steps-per-epoch", "20",
            "--episodes", "3", "--source-episodes", "1", "--video", "0", "--threads", "1", "--device", "cpu",
            "--data-dir", str(work / "rdata"), "--out", str(work / out), "--no-progress"]


#: The transfers ``_transfer_soak`` kills: (its name, its command, its directories' prefix, its environment).
TRANSFERS = {"maze": ("transfer", _maze_transfer_cmd, "t", {}),
             "robot": ("robot transfer", _robot_transfer_cmd, "r",
                       {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "OMP_NUM_THREADS": "1"})}


def _transfer_soak(work: Path, kills: int, rng: np.random.Generator, failures: list[str], kind: str = "maze") -> None:
    """Kill -9 a transfer at random moments, resuming between kills: its status and config must
    always read back, no kill may leave the directory locked, and the finished run must report what
    an uninterrupted one does."""
    from xrobot.report import RunDir

    name, command, p, env = TRANSFERS[kind]
    env = {**os.environ, **env}
    subprocess.run(command(work, f"{p}ref"), check=True, capture_output=True, env=env)  # collects the demos too
    t = time.time()
    subprocess.run(command(work, f"{p}ref2"), check=True, capture_output=True, env=env)  # the same, data collected
    full = time.time() - t
    ref = RunDir(work / f"{p}ref").read_metrics()
    ref2 = RunDir(work / f"{p}ref2").read_metrics()
    print(f"{name} reference: success {ref['success_rate']:.2f} in {full:.0f} s; an identical second run: "
          f"success {ref2['success_rate']:.2f}, same weights: "
          f"{_same_weights(RunDir(work / f'{p}ref').checkpoint, RunDir(work / f'{p}ref2').checkpoint)}", flush=True)
    run = RunDir(work / f"{p}soak")
    logs = work / "logs"
    logs.mkdir(exist_ok=True)
    for i in range(kills):
        if run.path.exists() and run.read_status().get("state") == "complete":
            shutil.rmtree(run.path)
        killed = kill_at_random(command(work, f"{p}soak"), full, rng, logs / f"{p}soak-{i + 1}.log", env)
        failures.extend(killed.faults(f"{name} kill {i + 1}"))
        try:
            state = run.read_status().get("state", "-") if run.status.exists() else \
                ("without status" if run.path.exists() else "absent")
            if run.config.exists():
                run.read_config()
        except Exception as e:
            failures.append(f"{name} kill {i + 1}: {type(e).__name__}: {e}")
            continue
        locked = held_locks(run.path)
        if locked:
            failures.append(f"{name} kill {i + 1}: {[str(x) for x in locked]} still locked")
        print(f"{name} kill {i + 1}/{kills} {killed.line()}: status {state}, "
              f"{'LOCKED' if locked else 'no lock held'}", flush=True)
    done = subprocess.run(command(work, f"{p}soak"), capture_output=True, text=True, env=env)
    if done.returncode != 0:
        failures.append(f"{name} rerun: exit {done.returncode}: {done.stderr.strip()[-300:]}")
        return
    got = run.read_metrics()
    same_weights = _same_weights(run.checkpoint, RunDir(work / f"{p}ref").checkpoint)
    print(f"{name} rerun: exit 0, success {got['success_rate']:.2f} (uninterrupted {ref['success_rate']:.2f}); "
          f"checkpoint weights identical to the uninterrupted run's: {same_weights}", flush=True)
    if got["success_rate"] != ref["success_rate"]:
        failures.append(f"{name} rerun: success {got['success_rate']} != uninterrupted {ref['success_rate']}")


def _table_cmd(work: Path, out: str) -> list[str]:
    """A two-cell table (maze-recipes' two recipes on O umaze, protocol quick), both cells at once;
    its demos in ``WORK/tabdata``."""
    return [sys.executable, "-m", "xrobot", "table", "maze-recipes", "--protocol", "quick", "--settings", "O",
            "--mazes", "umaze", "--jobs", "2", "--data-dir", str(work / "tabdata"), "--out", str(work / out)]


def read_cells_csv(path: Path) -> dict[tuple[str, ...], dict[str, str]]:
    """A table's ``cells.csv`` by cell (row, variant, seed, target), without the run directory's
    path; raises ValueError unless every line has the header's columns."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows or rows[0][:4] != ["row", "variant", "seed", "target"] or rows[0][-1] != "run_dir":
        raise ValueError(f"{path}: no cells.csv header")
    head = rows[0]
    if any(len(r) != len(head) for r in rows[1:]):
        raise ValueError(f"{path}: a line without the header's {len(head)} columns")
    return {tuple(r[:4]): dict(zip(head[4:-1], r[4:-1])) for r in rows[1:]}


def table_outputs_fault(out: Path, ref: Path) -> str | None:
    """Why ``out``'s ``table.md`` / ``cells.csv`` are neither absent nor the finished table's
    (equal to the uninterrupted table ``ref``'s, its path aside); None when they are. A table
    killed with SIGKILL writes neither, so one present is a finished table's."""
    for name in ("table.md", "cells.csv"):
        path = out / name
        if not path.exists():
            continue
        if name == "cells.csv":
            try:
                same = read_cells_csv(path) == read_cells_csv(ref / name)
            except (ValueError, OSError) as e:
                return str(e)
        else:
            same = path.read_text().replace(str(out), "OUT") == (ref / name).read_text().replace(str(ref), "OUT")
        if not same:
            return f"{path} is not the finished table's"
    return None


def _table_soak(work: Path, kills: int, rng: np.random.Generator, failures: list[str]) -> None:
    """Kill -9 a table's main process at random moments, resuming between kills: its cells must
    end with it, no lock may stay held, its table files must be absent or complete, and the
    finished table must hold the uninterrupted table's cells."""
    from xrobot.report import RunDir

    subprocess.run(_table_cmd(work, "tabref"), check=True, capture_output=True)  # collects the demos too
    t = time.time()
    subprocess.run(_table_cmd(work, "tabref2"), check=True, capture_output=True)
    full = time.time() - t
    ref = read_cells_csv(work / "tabref" / "cells.csv")
    with open(work / "tabref" / "cells.csv", newline="") as fh:
        cell_dirs = [Path(r["run_dir"]).relative_to(work / "tabref") for r in csv.DictReader(fh)]
    rates = ", ".join(f"{k[1]} {v['success_rate']}" for k, v in ref.items())
    print(f"table reference: {len(ref)} cells ({rates}) in {full:.0f} s; an identical second table: same cells: "
          f"{read_cells_csv(work / 'tabref2' / 'cells.csv') == ref}", flush=True)
    soak, logs = work / "tabsoak", work / "logs"
    logs.mkdir(exist_ok=True)
    for i in range(kills):
        if (soak / "table.html").exists():  # finished: the next kill hits a fresh table
            shutil.rmtree(soak)
        killed = kill_at_random(_table_cmd(work, "tabsoak"), full, rng, logs / f"tabsoak-{i + 1}.log")
        what = f"table kill {i + 1}"
        failures.extend(killed.faults(what))
        try:
            states = [RunDir(soak / d).read_status().get("state", "-") if (soak / d / "status.json").exists()
                      else "absent" for d in cell_dirs]
        except Exception as e:
            failures.append(f"{what}: {type(e).__name__}: {e}")
            continue
        locked = held_locks(soak)
        if locked:
            failures.append(f"{what}: {[str(x) for x in locked]} still locked")
        bad = table_outputs_fault(soak, work / "tabref")
        if bad:
            failures.append(f"{what}: {bad}")
        print(f"table kill {i + 1}/{kills} {killed.line()}: cells {', '.join(states)}; "
              f"{'LOCKED' if locked else 'no lock held'}; table.md "
              f"{'finished' if (soak / 'table.md').exists() else 'absent'}{'' if not bad else ' (DAMAGED)'}", flush=True)
    done = subprocess.run(_table_cmd(work, "tabsoak"), capture_output=True, text=True)
    if done.returncode != 0:
        failures.append(f"table rerun: exit {done.returncode}: {done.stderr.strip()[-300:]}")
        return
    got = read_cells_csv(soak / "cells.csv")
    weights = all(_same_weights(RunDir(soak / d).checkpoint, RunDir(work / "tabref" / d).checkpoint) for d in cell_dirs)
    print(f"table rerun: exit 0, success {', '.join(v['success_rate'] for v in got.values())} (uninterrupted "
          f"{', '.join(v['success_rate'] for v in ref.values())}); every column of cells.csv the same: {got == ref}; "
          f"table.md the same: {table_outputs_fault(soak, work / 'tabref') is None}; checkpoint weights identical: "
          f"{weights}", flush=True)
    if {k: v["success_rate"] for k, v in got.items()} != {k: v["success_rate"] for k, v in ref.items()}:
        failures.append(f"table rerun: success rates {got} != uninterrupted {ref}")


def _collect_soak(work: Path, args, rng: np.random.Generator, failures: list[str]) -> None:
    """Soaks 1-3: kill -9 a maze collection, then an export of its file."""
    t = time.time()
    subprocess.run(_collect_cmd(work / "ref", args.goals, args.episodes), check=True, capture_output=True)
    full = time.time() - t
    ref_file = next((work / "ref").glob("*.hdf5"))
    ref = _demos(ref_file)
    print(f"reference: {len(ref)} demos in {full:.1f} s ({ref_file.name})", flush=True)

    soak, logs = work / "soak", work / "logs"
    logs.mkdir(exist_ok=True)
    fresh = 0
    for i in range(args.kills):
        files = list(soak.glob("*.hdf5")) if soak.exists() else []
        before = _demos(files[0]) if files else {}
        if len(before) == len(ref):  # finished: the next kill hits a fresh collection
            shutil.rmtree(soak)
            before, fresh = {}, fresh + 1
        killed = kill_at_random(_collect_cmd(soak, args.goals, args.episodes), full, rng, logs / f"soak-{i + 1}.log")
        failures.extend(killed.faults(f"collect kill {i + 1}"))
        files = list(soak.glob("*.hdf5")) if soak.exists() else []
        try:
            have = _demos(files[0]) if files else {}
        except Exception as e:  # an unreadable file: the fault this soak is for
            failures.append(f"collect kill {i + 1}: file unreadable: {type(e).__name__}: {e}")
            continue
        bad = [n for n in have if n not in ref or not _same(have[n], ref[n])]
        lost = [n for n in before if n not in have]
        if bad or lost:
            failures.append(f"collect kill {i + 1}: demos {bad} differ from the reference, {lost} were lost")
        locked = held_locks(soak)
        if locked:
            failures.append(f"collect kill {i + 1}: {[str(x) for x in locked]} still locked")
        leftovers = sorted(p.name for p in soak.iterdir() if p.name.startswith(".") and not p.name.endswith(".lock")) \
            if soak.exists() else []
        print(f"collect kill {i + 1}/{args.kills} {killed.line()}: {len(before)} -> {len(have)} "
              f"demos, all intact{'; LOCKED' if locked else ''}"
              f"{'; leftovers ' + ', '.join(leftovers) + ' (cleared by the next run)' if leftovers else ''}", flush=True)
    done = subprocess.run(_collect_cmd(soak, args.goals, args.episodes), capture_output=True, text=True)
    final = _demos(next(soak.glob("*.hdf5")))
    same = final.keys() == ref.keys() and all(_same(final[n], ref[n]) for n in ref)
    if done.returncode != 0 or not same:
        failures.append(f"collect rerun: exit {done.returncode}, {len(final)} demos, same as reference: {same}")
    print(f"collect rerun: exit {done.returncode}, {len(final)} demos, identical to the uninterrupted run: {same} "
          f"({fresh} fresh starts after a finished file)", flush=True)

    try:
        import pyarrow  # noqa: F401
    except ImportError:
        print("export: skipped (pyarrow, the export extra, is not installed)")
        return
    out = work / "export"
    t = time.time()
    subprocess.run([sys.executable, "-m", "xrobot", "export", str(ref_file), "--out", str(work / "export_ref"),
                    "--no-progress"], check=True, capture_output=True)
    export_s = time.time() - t
    for i in range(args.kills):
        cmd = [sys.executable, "-m", "xrobot", "export", str(ref_file), "--out", str(out), "--no-progress",
               *(["--overwrite"] if out.exists() else [])]
        killed = kill_at_random(cmd, export_s, rng, logs / f"export-{i + 1}.log")
        ok = not out.exists() or ((out / ".xrobot-export.json").is_file() and
                                  json.loads((out / "meta" / "info.json").read_text())["total_episodes"] == len(ref))
        if not ok:
            failures.append(f"export kill {i + 1}: {out} is neither absent nor a complete export")
        failures.extend(killed.faults(f"export kill {i + 1}"))
        print(f"export kill {i + 1}/{args.kills} {killed.line()}: --out {'complete' if out.exists() else 'absent'}"
              f"{', OUT.partial left (cleared by the next export)' if out.with_name(out.name + '.partial').exists() else ''}",
              flush=True)
    rerun = subprocess.run([sys.executable, "-m", "xrobot", "export", str(ref_file), "--out", str(out),
                            "--overwrite", "--no-progress"], capture_output=True, text=True)
    if rerun.returncode != 0:
        failures.append(f"export rerun: exit {rerun.returncode}: {rerun.stderr.strip()[-300:]}")
    print(f"export rerun: exit {rerun.returncode}", flush=True)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--kills", type=int, default=20, help="kills of each command (default 20)")
    p.add_argument("--episodes", type=int, default=25, help="demos per goal (default 25)")
    p.add_argument("--goals", default="0,4", help="goals collected (default 0,4)")
    p.add_argument("--work", default="runs/kill_soak",
                   help="scratch directory: new, empty, or an earlier soak's (emptied first; any other is refused)")
    p.add_argument("--seed", type=int, default=0, help="seed of the kill times")
    p.add_argument("--transfer", action="store_true", help="also kill a small maze transfer (minutes)")
    p.add_argument("--robot-transfer", action="store_true",
                   help="also kill a tiny robosuite transfer, Sawyer -> UR5e (minutes)")
    p.add_argument("--table", action="store_true", help="also kill a two-cell maze table, --jobs 2 (minutes)")
    p.add_argument("--skip-collect", action="store_true",
                   help="leave out the collection and export soaks (run only those asked for)")
    args = p.parse_args()
    if args.kills < 1:
        print(f"kill_soak.py: error: --kills must be >= 1, got {args.kills}", file=sys.stderr)
        return 2
    rng = np.random.default_rng(args.seed)
    work = Path(args.work)
    marker = work / ".xrobot-kill-soak"  # the soak empties only a directory it made itself
    if work.exists() and (not work.is_dir() or (any(work.iterdir()) and not marker.exists())):
        print(f"kill_soak.py: error: --work {str(work)!r} exists and is not an earlier soak's directory; "
              f"give a new or empty one", file=sys.stderr)
        return 2
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    marker.write_text("made by scripts/kill_soak.py; it empties this directory when run again\n")
    failures: list[str] = []

    if not args.skip_collect:
        _collect_soak(work, args, rng, failures)
    if args.transfer:
        _transfer_soak(work, args.kills, rng, failures, "maze")
    if args.robot_transfer:
        _transfer_soak(work, args.kills, rng, failures, "robot")
    if args.table:
        _table_soak(work, args.kills, rng, failures)
    print(f"{len(failures)} failures" + "".join(f"\n  {f}" for f in failures))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
