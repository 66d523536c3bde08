"""Frozen behaviour: a digest of what a run computed, compared with the digest recorded for this
machine, so a refactor of the pipeline cannot change a single bit of a run's training or evaluation.

The digest covers the checkpoint's tensors and normalisers and the numbers of ``metrics.json``
that training and evaluation produce (loss histories, every evaluated episode, success rates);
it leaves out wall times, throughput and the run's own paths, which differ from run to run.
Floating-point results depend on the CPU's kernels, so digests are recorded per machine
fingerprint (CPU model, torch version and its CPU capability); on another machine the test is
skipped with the command that records them there (it runs every test that checks a digest):
``XROBOT_RECORD_FROZEN=1 python -m pytest tests/test_transfer.py tests/test_maze_transfer.py``.
A change that alters training's floating-point order on purpose re-records them with it, and
says so with its measured tolerance (``CHANGELOG.md``).
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
from pathlib import Path

import pytest

GOLDEN = Path(__file__).with_name("golden") / "frozen_runs.json"
#: metrics keys that depend on the clock or the machine's load, not on what was computed
_VOLATILE = {"seconds", "samples_per_s", "wall_s", "time", "throughput", "reused_seconds", "video", "steps_per_s",
             "episodes_per_s", "files"}
#: measurements beside training that read the model and change nothing (the encoder's gradient
#: norms of xrobot.methods.latent.training_latent.encoder_gradients): left out, so the digests recorded before they
#: existed still say whether training itself computes the same bits
_PROBES = {"encoder_grad_bc", "encoder_grad_align", "latent_norm"}


def fingerprint() -> str:
    import torch

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu} | torch {torch.__version__} | {torch.backends.cpu.get_cpu_capability()}"


def _numbers(value):
    """``value`` with the volatile keys dropped at every depth."""
    if isinstance(value, dict):
        return {k: _numbers(v) for k, v in sorted(value.items()) if k not in _VOLATILE}
    if isinstance(value, list):
        return [_numbers(v) for v in value]
    return value


def run_digest(run_dir: str | os.PathLike) -> str:
    """sha256 over the checkpoint's tensors and normalisers and the computed numbers of metrics.json."""
    import torch

    run = Path(run_dir)
    h = hashlib.sha256()
    payload = torch.load(run / "checkpoint.pt", map_location="cpu", weights_only=True)
    for name in sorted(payload["model_state"]):
        t = payload["model_state"][name].contiguous()
        h.update(name.encode())
        h.update(t.numpy().tobytes())
    h.update(json.dumps(payload["normalizers"], sort_keys=True, default=lambda o: o.tolist()).encode())
    metrics = json.loads((run / "metrics.json").read_text())
    computed = {k: metrics.get(k) for k in ("success_rate", "source_success_rate", "evaluation",
                                            "source_evaluation", "proxy_check", "alignment",
                                            "alignment_no_adv", "action_transfer")}
    strip = lambda h: {k: v for k, v in h.items() if k not in _PROBES} if isinstance(h, dict) else h
    computed["histories"] = {name: strip(phase["history"]) for name, phase in metrics.get("phases", {}).items()
                             if isinstance(phase, dict) and "history" in phase}
    h.update(json.dumps(_numbers(computed), sort_keys=True).encode())
    return h.hexdigest()


def check_frozen(name: str, run_dir: str | os.PathLike) -> None:
    """Assert ``run_dir``'s digest equals the one recorded as ``name`` on this machine (or record
    it, with ``XROBOT_RECORD_FROZEN=1``)."""
    digest, fp = run_digest(run_dir), fingerprint()
    golden = json.loads(GOLDEN.read_text()) if GOLDEN.exists() else {}
    if os.environ.get("XROBOT_RECORD_FROZEN") == "1":
        golden.setdefault(fp, {})[name] = digest
        GOLDEN.write_text(json.dumps(golden, indent=2, sort_keys=True) + "\n")
        return
    want = golden.get(fp, {}).get(name)
    if want is None:
        pytest.skip(f"no frozen digest of {name!r} for this machine ({fp}); record with "
                    f"XROBOT_RECORD_FROZEN=1 python -m pytest tests/test_transfer.py tests/test_maze_transfer.py")
    assert digest == want, f"{name}: the run computed something else than the recorded run did"
