"""The fault suite: bad input to every command, as a careless user would type it.

Each case runs the ``xrobot`` command in-process and must end with exit status 2 and a single line
on stderr that names the bad value, having changed nothing on disk: every file that existed
before (demo files, a complete run, files that are not ours) has the same bytes after, and no
file or directory was added. Every case is refused before a simulator is built, so the whole
table runs in seconds.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from pathlib import Path

import h5py
import numpy as np
import pytest

from conftest import synthetic_episode, synthetic_header
from xrobot.cli import main


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    """A data directory (a Sawyer demo file), another with a UR5e file of the other controller
    under the OSC name, a complete run directory, a robomimic-layout HDF5 file that is not ours, and a plain
    HDF5 file."""
    from xrobot.data.hdf5 import DemoWriter
    from xrobot.arm.transfer import TransferConfig

    root = tmp_path_factory.mktemp("faults")
    data = root / "data"
    data.mkdir()
    with DemoWriter(data / "Sawyer_osc.hdf5", synthetic_header("Sawyer", "osc")) as w:
        w.add(synthetic_episode(0, 0))
    (root / "baddata").mkdir()
    with DemoWriter(root / "baddata" / "UR5e_osc.hdf5", synthetic_header("UR5e", "joint")) as w:
        w.add(synthetic_episode(0, 0))
    with h5py.File(root / "robomimic.hdf5", "w") as f:  # someone else's dataset
        f.create_dataset("data/demo_0/actions", data=np.zeros((3, 7)))
        f["data"].attrs["env_args"] = "{}"
    with h5py.File(root / "plain.hdf5", "w") as f:
        f.create_dataset("weights", data=np.arange(4.0))
    # a complete run: its config as a finished `xrobot transfer --out run --data-dir data` wrote it
    cfg = TransferConfig.from_recipe("default", out=str(root / "run"), data_dir=str(data)).validate()
    run = root / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"transfer": asdict(cfg), "align": cfg.align_config().to_dict()}))
    (run / "status.json").write_text(json.dumps({"state": "complete", "phases": ["data", "align", "adapt"]}))
    (run / "metrics.json").write_text(json.dumps({"config": asdict(cfg), "success_rate": 0.5, "phases": {}}))
    (run / "checkpoint.pt").write_bytes(b"weights")
    (root / "mazerun").mkdir()
    (root / "mazerun" / "status.json").write_text(json.dumps({"state": "complete"}))
    (root / "notes").mkdir()
    (root / "notes" / "paper.txt").write_text("not a run")
    return root


def _tree(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): (hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir")
            for p in sorted(root.rglob("*"))}


#: (argv with {root} for the workspace, text the one-line error must contain)
CASES = [
    # found by the probe of bad inputs
    (["collect", "--robot", "UR5e", "--tasks", "0", "--episodes", "1", "--out", "{root}/robomimic.hdf5"],
     "robomimic.hdf5"),
    (["collect", "--robot", "UR5e", "--tasks", "0", "--episodes", "1", "--out", "{root}/plain.hdf5"], "plain.hdf5"),
    (["transfer", "--out", "{root}/run", "--data-dir", "{root}/data", "--lam", "0.7"], "lam: run 0.0, now 0.7"),
    (["maze", "evaluate", "{root}/mazerun", "--episodes", "0"], "--episodes must be >= 1, got 0"),
    (["transfer", "--lam", "inf", "--out", "{root}/new"], "'inf'"),
    (["transfer", "--lam", "1e400", "--out", "{root}/new"], "'1e400'"),
    (["maze", "transfer", "--lam", "inf", "--out", "{root}/new"], "'inf'"),
    (["collect", "--robot", "UR5e", "--seed", "-1", "--out", "{root}/new.hdf5"], "-1"),
    (["transfer", "--seed", "-1", "--out", "{root}/new", "--data-dir", "{root}/data"], "--seed must be >= 0, got -1"),
    (["evaluate", "{root}/run", "--seed", "-1"], "--seed must be >= 0, got -1"),
    (["maze", "collect", "--setting", "O", "--seed", "-1", "--data-dir", "{root}/new"], "--seed must be an integer >= 0"),
    (["maze", "evaluate", "{root}/mazerun", "--seed", "-1"], "--seed must be >= 0, got -1"),
    (["maze", "transfer", "--threads", "0", "--out", "{root}/new"], "--threads must be >= 1, got 0"),
    (["maze", "evaluate", "{root}/mazerun", "--video", "-1"], "--video must be >= 0, got -1"),
    (["transfer", "--video", "-1", "--out", "{root}/new", "--data-dir", "{root}/data"], "--video must be >= 0, got -1"),
    (["collect", "--robot", "UR5e", "--episodes", "-3", "--out", "{root}/new.hdf5"], "-3"),
    # unknown names
    (["collect", "--robot", "Robby", "--out", "{root}/new.hdf5"], "unknown robot 'Robby'"),
    (["transfer", "--method", "magic", "--out", "{root}/new"], "unknown method 'magic'; valid choices: ours, ours-s, gama, shared-features"),
    (["transfer", "--controller", "torque", "--out", "{root}/new"], "'torque'"),
    (["transfer", "--align-loss", "kl", "--out", "{root}/new"], "unknown align_loss 'kl'"),
    (["transfer", "--cube-state", "xyz", "--out", "{root}/new"], "unknown cube-state 'xyz'; valid choices: none, relative, full"),
    (["transfer", "--preset", "huge", "--out", "{root}/new"], "unknown preset 'huge'"),
    (["transfer", "--device", "tpu", "--out", "{root}/new"], "unknown device 'tpu'"),
    (["maze", "transfer", "--setting", "Q", "--out", "{root}/new"], "unknown setting 'Q'"),
    (["maze", "collect", "--maze", "large", "--domain", "point", "--data-dir", "{root}/new"], "unknown maze 'large'"),
    (["transfer", "--bogus", "1"], "--bogus"),
    (["transfer", "--recipe", "best", "--out", "{root}/new"], "unknown recipe 'best'; valid choices: default, none, paper"),
    (["maze", "transfer", "--recipe", "fast", "--out", "{root}/new"], "unknown recipe 'fast'; valid choices: default"),
    (["table", "table9"], "unknown table 'table9'"),
    (["table", "table7", "--protocol", "huge", "--out", "{root}/new"], "unknown protocol 'huge'; valid choices: paper"),
    (["table", "table7", "--backend", "slurm", "--out", "{root}/new"], "unknown backend 'slurm'; valid choices: local, ray"),
    (["table", "table7", "--seeds", "a-b", "--out", "{root}/new"], "--seeds 'a-b'"),
    (["table", "table2", "--settings", "Q", "--out", "{root}/new"], "no row of table 'table2'"),
    # out-of-range numbers and options that do not apply
    (["transfer", "--target-task", "9", "--out", "{root}/new"], "task id 9 out of range"),
    (["transfer", "--episodes", "0", "--out", "{root}/new"], "--episodes must be >= 1, got 0"),
    (["transfer", "--lr", "-1", "--out", "{root}/new"], "lr must be > 0, got -1"),
    (["transfer", "--demos", "x", "--out", "{root}/new"], "'x' is not an integer"),
    (["transfer", "--method", "gama", "--align-loss", "mmd", "--out", "{root}/new"],
     "--align-loss (align_loss='mmd') is not an option of method 'gama'"),
    (["transfer", "--controller", "joint", "--action-anchor-weight", "1", "--out", "{root}/new"],
     "got --controller joint"),
    (["maze", "transfer", "--proxy-check-goals", "9", "--out", "{root}/new"], "got 9"),
    # wrong files and directories that are not ours
    (["transfer", "--out", "{root}/new", "--data-dir", "{root}/baddata", "--target-task", "3"],
     "holds 'joint' demos, not 'osc'"),
    (["transfer", "--out", "{root}/notes", "--data-dir", "{root}/new"], "is not an xrobot run directory"),
    (["evaluate", "{root}/notes"], "has no checkpoint.pt"),
    (["diagnose", "{root}/notes"], "has no checkpoint.pt"),
    (["maze", "transfer", "--out", "{root}/new", "--data-dir", "{root}/data/Sawyer_osc.hdf5"], "Sawyer_osc.hdf5"),
]


@pytest.mark.parametrize("argv, needle", CASES, ids=[" ".join(a)[:60] for a, _ in CASES])
def test_bad_input_is_one_line_exit_2_and_changes_nothing(workspace, capsys, argv, needle):
    before = _tree(workspace)
    argv = [a.replace("{root}", str(workspace)) for a in argv]
    try:
        code = main(argv)
    except SystemExit as e:  # argparse refuses before the command runs
        code = e.code
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1, err
    assert needle.replace("{root}", str(workspace)) in err, err
    assert _tree(workspace) == before, "a refused command changed the file system"


def test_cuda_without_a_gpu_is_refused_before_the_run_is_touched(workspace, capsys):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    before = _tree(workspace)
    assert main(["transfer", "--out", str(workspace / "run"), "--data-dir", str(workspace / "data"),
                 "--device", "cuda"]) == 2
    assert "no CUDA GPU is available" in capsys.readouterr().err
    assert _tree(workspace) == before  # the complete run is still complete, config and status untouched


def test_a_complete_run_with_the_same_options_is_reported_not_rerun(workspace, capsys):
    before = _tree(workspace)
    assert main(["transfer", "--out", str(workspace / "run"), "--data-dir", str(workspace / "data"),
                 "--no-progress"]) == 0
    captured = capsys.readouterr()
    assert "already complete with these options" in captured.err
    assert _tree(workspace) == before


def test_collect_zero_episodes_is_a_no_op(workspace, capsys):
    before = _tree(workspace)
    out = workspace / "data" / "Sawyer_osc.hdf5"
    assert main(["collect", "--robot", "Sawyer", "--tasks", "0", "--episodes", "0", "--out", str(out),
                 "--no-progress"]) == 0
    assert "nan" not in capsys.readouterr().out
    assert _tree(workspace) == before
