"""The latent method's checkpoints (``checkpoint.pt``) and saved alignments (``aligned.pt``), in
the toolkit's self-contained format (:mod:`xrobot.core.checkpoint`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch

from xrobot.methods.latent.configuration_latent import AlignConfig, config_differences
from xrobot.core.data import Normalizer
from xrobot.methods.latent.modeling_latent import LatentPolicyModel
from xrobot.core.checkpoint import LoadedPolicy, read_payload, restore, write_payload
from xrobot.errors import XRobotError

__all__ = ["CHECKPOINT_KIND", "FORMAT_VERSION", "save_checkpoint", "load_checkpoint", "LoadedPolicy", "ALIGNED_FILE",
           "save_alignment", "read_alignment_meta", "check_alignment", "reused_alignment_record",
           "resumable_alignment", "resumed_alignment_record"]

#: A run directory's model as alignment left it (before adaptation): ``--align-from`` reuses it.
ALIGNED_FILE = "aligned.pt"

#: Bump when the layout of the file or the meaning of a stored field changes.
FORMAT_VERSION = 1
#: The format's stored name (from before the latent method had its own folder: older files load).
CHECKPOINT_KIND = _KIND = "xrobot.align.checkpoint"


def save_checkpoint(path: str | Path, model: LatentPolicyModel, cfg: AlignConfig,
                    normalizers: list[Normalizer], meta: dict[str, Any] | None = None) -> Path:
    """Write everything needed to rebuild and run ``model`` to ``path``; returns the path.

    ``meta`` must be JSON-serialisable (env metadata, robot names, target task, run info...).
    """
    if len(normalizers) != model.num_domains:
        raise XRobotError(f"need one normaliser per domain ({model.num_domains}), "
                          f"got {len(normalizers)}")
    return write_payload(path, _KIND, FORMAT_VERSION, model, cfg, normalizers, meta)


def load_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> LoadedPolicy:
    """Rebuild the model stored at ``path`` from its own dims and config and load its weights."""
    return restore(read_payload(path), _KIND, FORMAT_VERSION, AlignConfig, LatentPolicyModel,
                   LoadedPolicy, path, device)


# -- a saved alignment (``aligned.pt``) --------------------------------------------------------------
def save_alignment(path: str | Path, model: LatentPolicyModel, cfg: AlignConfig,
                   normalizers: list[Normalizer], alignment: dict[str, Any], align_phase: dict,
                   **meta: Any) -> Path:
    """Save ``model`` as alignment left it. ``alignment`` is what the alignment depends on
    (domains, method, proxy tasks, data: checked by whoever reuses it), ``align_phase`` the run's
    ``metrics["phases"]["align"]`` (seconds, history), copied into the reusing run's metrics."""
    return save_checkpoint(path, model, cfg, normalizers,
                           {"alignment": alignment, "align_phase": align_phase, **meta})


def read_alignment_meta(align_from: str | Path) -> tuple[Path, dict[str, Any]]:
    """``align_from``'s :data:`ALIGNED_FILE` (a run directory or the file itself) and the
    ``alignment`` dict it was saved with; reads the file's metadata only, not the model."""
    path = Path(align_from)
    path = path / ALIGNED_FILE if path.is_dir() else path
    if not path.is_file():
        raise XRobotError(f"--align-from {str(align_from)!r} is neither a run directory holding "
                          f"{ALIGNED_FILE} nor such a file (runs with --method ours or ours-s write "
                          f"one after alignment)")
    meta = json.loads(read_payload(path).get("meta_json", "{}")).get("alignment")
    if not meta:
        raise XRobotError(f"--align-from {str(path)!r} is not an alignment checkpoint ({ALIGNED_FILE})")
    return path, meta


def check_alignment(align_from: str | Path, expected: dict[str, Any]) -> tuple[Path, dict[str, Any]]:
    """:func:`read_alignment_meta`, refused when any of ``expected``'s fields differs from what the
    alignment was made with (the field is named)."""
    path, have = read_alignment_meta(align_from)
    for key, want in expected.items():
        if have.get(key) != want:
            raise XRobotError(f"--align-from {str(path)!r} aligned with {key} {have.get(key)!r}, this run "
                              f"has {want!r}: they must match")
    return path, have


def reused_alignment_record(aligned: LoadedPolicy, align_from: str | Path) -> dict[str, Any]:
    """``metrics["phases"]["align"]`` of a run that reused ``aligned``: no time spent, the
    alignment's own training options (lam, loss, ...) and its history beside this run's."""
    phase = aligned.meta.get("align_phase", {})
    return {"seconds": 0.0, "reused_from": str(align_from), "reused_seconds": phase.get("seconds"),
            "config": aligned.config.to_dict(), "history": phase.get("history", {})}


def resumable_alignment(run_dir: str | Path, cfg: AlignConfig,
                        alignment: dict[str, Any]) -> LoadedPolicy | None:
    """What an unfinished run in ``run_dir`` left to continue from instead of aligning again: its
    finished alignment (``aligned.pt``, returned), or an interrupted one (``align_state.pt``: None
    is returned and :func:`~xrobot.methods.latent.training_latent.align` continues it after its last epoch), or
    nothing (None). Either file is refused, naming the fields, unless made with ``cfg`` (the device
    aside) and ``alignment``'s fields: a rerun with other options must neither adopt nor silently
    overwrite it."""
    from xrobot.methods.latent.state import ALIGN_STATE_FILE, read_align_state

    path = Path(run_dir) / ALIGNED_FILE
    if not path.is_file():
        if (Path(run_dir) / ALIGN_STATE_FILE).exists():
            read_align_state(Path(run_dir) / ALIGN_STATE_FILE, cfg)  # its data: checked when align starts
        return None
    payload = read_payload(path)
    have_meta = json.loads(payload.get("meta_json", "{}")).get("alignment") or {}
    labels = ("aligned with", "now")
    diff = config_differences(cfg.to_dict(), payload.get("config", {}), defaults=type(cfg)().to_dict(),
                              ignore=("device",), labels=labels)
    diff += config_differences(alignment, have_meta, labels=labels)
    if diff:
        raise XRobotError(f"{str(path.parent)!r} is an unfinished run whose alignment was made with other "
                          f"options ({'; '.join(diff)}); rerun with them to finish it, or use another "
                          f"run directory")
    return restore(payload, _KIND, FORMAT_VERSION, AlignConfig, LatentPolicyModel, LoadedPolicy, path)


def resumed_alignment_record(aligned: LoadedPolicy) -> dict[str, Any]:
    """``metrics["phases"]["align"]`` of a run continued from its own ``aligned.pt``: the
    alignment's own record (seconds, history), marked as resumed."""
    return {**aligned.meta.get("align_phase", {}), "resumed": True}
