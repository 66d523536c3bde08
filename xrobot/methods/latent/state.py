"""An alignment's training state at an epoch boundary, so an interrupted alignment resumes.

Alignment is the long phase of a run (10-40 min on a CPU). :func:`~xrobot.methods.latent.training_latent.align`
with ``state_file`` writes this state after every epoch (atomically) and, when the file exists at
the start, continues after its last epoch. Everything the remaining epochs depend on is in it: the
model's weights, both Adam optimisers, the sampler's generator and each domain's current pass
(permutation and position), torch's generator and the history so far. So a resumed alignment is
bit-identical to an uninterrupted one on CPU (``tests/test_align.py``).

Resuming is refused, naming what differs, when the training options (the device aside) or the
data differ from the saved state's: continuing another run's optimiser would silently make a
model that neither run describes.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from xrobot.methods.latent.configuration_latent import AlignConfig, config_differences
from xrobot.core.data import DomainData
from xrobot.core.sampling import IndexStream
from xrobot.errors import XRobotError

__all__ = ["ALIGN_STATE_FILE", "data_fingerprint", "save_align_state", "read_align_state",
           "restore_align_state"]

#: A run directory's alignment state while alignment runs; removed once ``aligned.pt`` is written.
ALIGN_STATE_FILE = "align_state.pt"

_KIND = "xrobot.align.state"  # the stored name, kept so that older runs resume
#: Bump when the saved fields or their meaning change.
_FORMAT_VERSION = 1
#: Config fields that may differ on resume: where the arithmetic runs, not what it computes.
_RESUMABLE_FIELDS = ("device",)


def data_fingerprint(domains: list[DomainData]) -> str:
    """SHA-1 of every domain's arrays (states, actions, tasks, and the two kinds of anchors when
    present) in domain order."""
    h = hashlib.sha1()
    for d in sorted(domains, key=lambda d: d.domain):
        h.update(np.int64(d.domain).tobytes())
        # anchors only when present: data without them hashes as it did before they existed
        extra = tuple(a for a in (d.anchors, d.action_anchors) if a is not None)
        for a in (d.states, d.actions, d.tasks) + extra:
            a = np.ascontiguousarray(a)
            h.update(str((a.dtype.str, a.shape)).encode())
            h.update(a.tobytes())
    return h.hexdigest()


def save_align_state(path: str | Path, *, epoch: int, cfg: AlignConfig, fingerprint: str,
                     model: torch.nn.Module, optimizers: dict[str, torch.optim.Optimizer],
                     rng: np.random.Generator, streams: list[IndexStream], history: dict) -> Path:
    """Write the state after ``epoch`` finished epochs (plain data: loads with ``weights_only``)."""
    payload = {
        "kind": _KIND, "format_version": _FORMAT_VERSION, "epoch": int(epoch),
        "config_json": json.dumps(cfg.to_dict(), sort_keys=True), "data_sha1": fingerprint,
        "model": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
        "optimizers": {name: opt.state_dict() for name, opt in optimizers.items()},
        "rng_json": json.dumps(rng.bit_generator.state),
        "streams": [s.state_dict() for s in streams],
        "torch_rng": torch.get_rng_state(),
        "history_json": json.dumps(history),
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)  # atomic: an interrupt mid-write leaves the previous epoch's state intact
    return path


def read_align_state(path: str | Path, cfg: AlignConfig, fingerprint: str | None = None) -> dict[str, Any]:
    """The saved state at ``path``, refused unless it was made with ``cfg`` (the device aside) and,
    if given, data of ``fingerprint``."""
    path = Path(path)
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:
        reason = (str(err).strip().splitlines() or [type(err).__name__])[0]
        raise XRobotError(f"{str(path)!r} is not a readable alignment state ({reason}); delete it to "
                          f"align from the start") from None
    if not isinstance(payload, dict) or payload.get("kind") != _KIND:
        raise XRobotError(f"{str(path)!r} is not an xrobot alignment state")
    if payload.get("format_version") != _FORMAT_VERSION:
        raise XRobotError(f"{str(path)!r} has alignment-state format {payload.get('format_version')}, "
                          f"this xrobot resumes format {_FORMAT_VERSION}; delete it to align from the start")
    # a field the state predates had its default then
    diff = config_differences(cfg.to_dict(), json.loads(payload["config_json"]), defaults=type(cfg)().to_dict(),
                              ignore=_RESUMABLE_FIELDS, labels=("saved", "now"))
    if diff:
        raise XRobotError(f"{str(path)!r} is an interrupted alignment with other options "
                          f"({'; '.join(diff)}); rerun with its options to resume it, or use another "
                          f"run directory")
    if fingerprint is not None and payload["data_sha1"] != fingerprint:
        raise XRobotError(f"{str(path)!r} is an interrupted alignment on other data (the demo files or "
                          f"--demos changed); rerun on its data to resume it, or use another run directory")
    return payload


def saved_align_epochs(path: str | Path) -> int:
    """Finished epochs in the alignment state at ``path``; 0 if there is none (or it is unreadable:
    :func:`read_align_state` says why when ``align`` reaches it). Lets a caller count the earlier
    processes' share of a resumed alignment's wall time."""
    path = Path(path)
    if not path.exists():
        return 0
    try:  # mmap: only the header is read, not the 14 MB of weights
        payload = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
        return int(payload["epoch"]) if isinstance(payload, dict) and payload.get("kind") == _KIND else 0
    except Exception:
        return 0


def alignment_phase(history: dict, seconds: float, resumed_epochs: int) -> dict[str, Any]:
    """``metrics["phases"]["align"]`` of an alignment that took ``seconds`` in this process after
    resuming from ``resumed_epochs`` finished epochs: its seconds include the earlier processes'
    epochs (their ``wall_s``), so a resumed run reports the alignment's whole cost."""
    earlier = float(sum(history.get("wall_s", [])[:resumed_epochs]))
    record: dict[str, Any] = {"seconds": seconds + earlier, "history": history}
    if resumed_epochs:
        record["resumed_after_epoch"] = int(resumed_epochs)
    return record


def restore_align_state(payload: dict, model: torch.nn.Module, optimizers: dict[str, torch.optim.Optimizer],
                        rng: np.random.Generator, streams: list[IndexStream]) -> tuple[int, dict]:
    """Load ``payload`` (from :func:`read_align_state`) into the live objects; returns the number
    of finished epochs and the history so far."""
    model.load_state_dict(payload["model"])
    for name, opt in optimizers.items():
        opt.load_state_dict(payload["optimizers"][name])
    rng.bit_generator.state = json.loads(payload["rng_json"])
    if len(payload["streams"]) != len(streams):
        raise XRobotError(f"alignment state has {len(payload['streams'])} domain samplers, "
                          f"this alignment {len(streams)}")
    for stream, saved in zip(streams, payload["streams"]):
        stream.load_state_dict(saved)
    torch.set_rng_state(payload["torch_rng"])
    return int(payload["epoch"]), json.loads(payload["history_json"])
