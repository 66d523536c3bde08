"""Kill -9 a collection (and an export) at random moments, again and again, and check that nothing
complete is ever lost: a fault soak on the maze's point domain (seconds per run).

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
   run's success rate is the uninterrupted run's.

Prints one line per kill and a summary; exits 1 if any check failed. Run from the repository:
``python scripts/kill_soak.py --kills 20 --work /tmp/soak``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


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


def _kill_at_random(cmd: list[str], seconds: float, rng: np.random.Generator) -> tuple[float, int | None]:
    """Start ``cmd``, SIGKILL it after a random time in [0.2, ``seconds``]; (the time, its exit
    status if it ended first)."""
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wait = float(rng.uniform(0.2, seconds))
    try:
        return wait, proc.wait(timeout=wait)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        return wait, None


def _transfer_cmd(work: Path, out: str) -> list[str]:
    """A small maze transfer (seconds per phase), its demos in ``WORK/tdata``."""
    return [sys.executable, "-m", "xrobot", "maze", "transfer", "--setting", "O", "--maze", "umaze", "--demos", "20",
            "--align-epochs", "4", "--adapt-epochs", "4", "--max-steps-per-epoch", "30", "--min-steps-per-epoch", "30",
            "--episodes", "4", "--source-episodes", "1", "--video", "0", "--no-score", "--no-picture", "--threads", "1",
            "--data-dir", str(work / "tdata"), "--out", str(work / out), "--no-progress"]


def _transfer_soak(work: Path, kills: int, rng: np.random.Generator, failures: list[str]) -> None:
    """Kill -9 a transfer at random moments, resuming between kills: its status and config must
    always read back, no kill may leave the directory locked, and the finished run must report what
    an uninterrupted one does."""
    import torch

    from xrobot.report import RunDir

    subprocess.run(_transfer_cmd(work, "tref"), check=True, capture_output=True)  # collects tdata too
    t = time.time()
    subprocess.run(_transfer_cmd(work, "tref2"), check=True, capture_output=True)  # the same, data collected
    full = time.time() - t
    ref = RunDir(work / "tref").read_metrics()
    ref2 = RunDir(work / "tref2").read_metrics()
    print(f"transfer reference: success {ref['success_rate']:.2f} in {full:.0f} s; an identical second run: "
          f"success {ref2['success_rate']:.2f}")
    run = RunDir(work / "tsoak")
    for i in range(kills):
        if run.path.exists() and run.read_status().get("state") == "complete":
            shutil.rmtree(run.path)
        at, code = _kill_at_random(_transfer_cmd(work, "tsoak"), full, rng)
        if code not in (None, 0):  # refused what the last kill left (a lock, a damaged file)
            failures.append(f"transfer kill {i}: the transfer ended with exit {code} before the kill")
        try:
            state = run.read_status().get("state", "-") if run.path.exists() else "absent"
            if run.config.exists():
                run.read_config()
        except Exception as e:
            failures.append(f"transfer kill {i}: {type(e).__name__}: {e}")
            continue
        print(f"transfer kill {i + 1}/{kills} at {at:.1f} s{' (it had ended, exit ' + str(code) + ')' if code is not None else ''}: "
              f"status {state}")
    done = subprocess.run(_transfer_cmd(work, "tsoak"), capture_output=True, text=True)
    if done.returncode != 0:
        failures.append(f"transfer rerun: exit {done.returncode}: {done.stderr.strip()[-300:]}")
        return
    got = run.read_metrics()
    same_weights = all(torch.equal(a, b) for a, b in zip(
        torch.load(run.checkpoint, weights_only=True)["model_state"].values(),
        torch.load(RunDir(work / "tref").checkpoint, weights_only=True)["model_state"].values()))
    print(f"transfer rerun: exit 0, success {got['success_rate']:.2f} (uninterrupted {ref['success_rate']:.2f}); "
          f"checkpoint weights identical to the uninterrupted run's: {same_weights}")
    if got["success_rate"] != ref["success_rate"]:
        failures.append(f"transfer rerun: success {got['success_rate']} != uninterrupted {ref['success_rate']}")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--kills", type=int, default=20, help="kills of each command (default 20)")
    p.add_argument("--episodes", type=int, default=25, help="demos per goal (default 25)")
    p.add_argument("--goals", default="0,4", help="goals collected (default 0,4)")
    p.add_argument("--work", default="runs/kill_soak",
                   help="scratch directory: new, empty, or an earlier soak's (emptied first; any other is refused)")
    p.add_argument("--seed", type=int, default=0, help="seed of the kill times")
    p.add_argument("--transfer", action="store_true", help="also kill a small maze transfer (minutes)")
    args = p.parse_args()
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

    t = time.time()
    subprocess.run(_collect_cmd(work / "ref", args.goals, args.episodes), check=True, capture_output=True)
    full = time.time() - t
    ref_file = next((work / "ref").glob("*.hdf5"))
    ref = _demos(ref_file)
    print(f"reference: {len(ref)} demos in {full:.1f} s ({ref_file.name})")

    soak = work / "soak"
    held, fresh = [], 0
    for i in range(args.kills):
        files = list(soak.glob("*.hdf5")) if soak.exists() else []
        before = _demos(files[0]) if files else {}
        if len(before) == len(ref):  # finished: the next kill hits a fresh collection
            shutil.rmtree(soak)
            before, fresh = {}, fresh + 1
        at, code = _kill_at_random(_collect_cmd(soak, args.goals, args.episodes), full, rng)
        if code not in (None, 0):
            failures.append(f"collect kill {i}: the collection ended with exit {code} before the kill")
        files = list(soak.glob("*.hdf5")) if soak.exists() else []
        try:
            have = _demos(files[0]) if files else {}
        except Exception as e:  # an unreadable file: the fault this soak is for
            failures.append(f"collect kill {i}: file unreadable: {type(e).__name__}: {e}")
            continue
        bad = [n for n in have if n not in ref or not _same(have[n], ref[n])]
        lost = [n for n in before if n not in have]
        if bad or lost:
            failures.append(f"collect kill {i}: demos {bad} differ from the reference, {lost} were lost")
        leftovers = sorted(p.name for p in soak.iterdir() if p.name.startswith(".")) if soak.exists() else []
        held.append(len(have))
        print(f"collect kill {i + 1}/{args.kills} at {at:.1f} s"
              f"{' (it had ended, exit ' + str(code) + ')' if code is not None else ''}: {len(before)} -> {len(have)} "
              f"demos, all intact{'; leftovers ' + ', '.join(leftovers) + ' (cleared by the next run)' if leftovers else ''}")
    done = subprocess.run(_collect_cmd(soak, args.goals, args.episodes), capture_output=True, text=True)
    final = _demos(next(soak.glob("*.hdf5")))
    same = final.keys() == ref.keys() and all(_same(final[n], ref[n]) for n in ref)
    if done.returncode != 0 or not same:
        failures.append(f"collect rerun: exit {done.returncode}, {len(final)} demos, same as reference: {same}")
    print(f"collect rerun: exit {done.returncode}, {len(final)} demos, identical to the uninterrupted run: {same} "
          f"({fresh} fresh starts after a finished file)")

    try:
        import pyarrow  # noqa: F401
    except ImportError:
        print("export: skipped (pyarrow, the export extra, is not installed)")
    else:
        out = work / "export"
        t = time.time()
        subprocess.run([sys.executable, "-m", "xrobot", "export", str(ref_file), "--out", str(work / "export_ref"),
                        "--no-progress"], check=True, capture_output=True)
        export_s = time.time() - t
        for i in range(args.kills):
            cmd = [sys.executable, "-m", "xrobot", "export", str(ref_file), "--out", str(out), "--no-progress",
                   *(["--overwrite"] if out.exists() else [])]
            at, code = _kill_at_random(cmd, export_s, rng)
            ok = not out.exists() or ((out / ".xrobot-export.json").is_file() and
                                      json.loads((out / "meta" / "info.json").read_text())["total_episodes"] == len(ref))
            if not ok:
                failures.append(f"export kill {i}: {out} is neither absent nor a complete export")
            if code not in (None, 0):  # refused what the last kill left
                failures.append(f"export kill {i}: the export ended with exit {code} before the kill")
            print(f"export kill {i + 1}/{args.kills} at {at:.1f} s: --out {'complete' if out.exists() else 'absent'}"
                  f"{', OUT.partial left (cleared by the next export)' if out.with_name(out.name + '.partial').exists() else ''}")
        rerun = subprocess.run([sys.executable, "-m", "xrobot", "export", str(ref_file), "--out", str(out),
                                "--overwrite", "--no-progress"], capture_output=True, text=True)
        if rerun.returncode != 0:
            failures.append(f"export rerun: exit {rerun.returncode}: {rerun.stderr.strip()[-300:]}")
        print(f"export rerun: exit {rerun.returncode}")

    if args.transfer:
        _transfer_soak(work, args.kills, rng, failures)
    print(f"{len(failures)} failures" + "".join(f"\n  {f}" for f in failures))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
