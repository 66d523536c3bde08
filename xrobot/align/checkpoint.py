"""Self-contained checkpoints: weights + config + dims + normalisation + metadata, in one file.

A checkpoint is a ``torch.save`` of plain data only (tensors, numbers, strings, lists, dicts), so
it loads with ``torch.load(weights_only=True)``: no pickled classes, nothing executed on load.
``meta`` (env metadata, run info, ...) is stored as a JSON string for the same reason.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from xrobot.align.config import AlignConfig, config_differences
from xrobot.align.data import Normalizer
from xrobot.align.models import LatentPolicyModel
from xrobot.align.runtime import resolve_device
from xrobot.errors import XRobotError, bad_choice

__all__ = ["FORMAT_VERSION", "save_checkpoint", "load_checkpoint", "LoadedPolicy", "ALIGNED_FILE",
           "save_alignment", "read_alignment_meta", "check_alignment", "reused_alignment_record",
           "resumable_alignment", "resumed_alignment_record"]

#: A run directory's model as alignment left it (before adaptation): ``--align-from`` reuses it.
ALIGNED_FILE = "aligned.pt"

#: Bump when the layout of the file or the meaning of a stored field changes.
FORMAT_VERSION = 1
_KIND = "xrobot.align.checkpoint"


class LoadedPolicy:
    """A trained model ready to act: numpy state in, numpy action out, normalisation included.

    Attributes: ``model`` (in eval mode), ``config``, ``normalizers`` (one per domain), ``meta``,
    ``device``. Build it with :func:`load_checkpoint`, or directly from in-memory objects.
    """

    def __init__(self, model: LatentPolicyModel, config: AlignConfig,
                 normalizers: list[Normalizer], meta: dict[str, Any] | None = None,
                 device: str | torch.device = "cpu"):
        if len(normalizers) != model.num_domains:
            raise XRobotError(f"need one normaliser per domain ({model.num_domains}), "
                              f"got {len(normalizers)}")
        for d, (norm, dim) in enumerate(zip(normalizers, model.state_dims)):
            if norm.dim != dim:
                raise XRobotError(f"normaliser of domain {d} has {norm.dim} features, "
                                  f"the model's state size is {dim}")
        self.device = resolve_device(device)
        self.model = model.to(self.device).eval()
        self.config, self.normalizers, self.meta = config, list(normalizers), dict(meta or {})

    @property
    def state_dims(self) -> list[int]:
        return self.model.state_dims

    @property
    def action_dims(self) -> list[int]:
        return self.model.action_dims

    @property
    def num_tasks(self) -> int:
        return self.model.num_tasks

    @torch.no_grad()
    def act(self, state: np.ndarray, domain: int, task: int) -> np.ndarray:
        """Action(s) for raw state(s) ``[S]`` or ``[N, S]`` of ``domain`` in ``task``.

        Returns float32 ``[A]`` or ``[N, A]`` in [-1, 1], matching the input's batching.
        """
        domain, task = int(domain), int(task)
        if not 0 <= domain < self.model.num_domains:
            raise bad_choice("domain", domain, range(self.model.num_domains))
        if not 0 <= task < self.model.num_tasks:
            raise bad_choice("task", task, range(self.model.num_tasks))
        state = np.asarray(state, dtype=np.float32)
        single, dim = state.ndim == 1, self.model.state_dims[domain]
        if state.ndim not in (1, 2) or state.shape[-1] != dim:
            raise XRobotError(f"domain {domain} expects states of shape [{dim}] or [N, {dim}], "
                              f"got {state.shape}")
        s = self.normalizers[domain].normalize(state.reshape(-1, dim))
        s = torch.from_numpy(np.ascontiguousarray(s)).to(self.device)
        action = self.model(s, domain, task).cpu().numpy()
        return action[0] if single else action


def write_payload(path: str | Path, kind: str, version: int, model, cfg, normalizers: list[Normalizer],
                  meta: dict[str, Any] | None) -> Path:
    """Write a self-contained checkpoint of plain data (loads with ``weights_only=True``):
    ``kind`` and ``version`` say which format it is; the model is rebuilt from ``dims`` + config."""
    try:
        meta_json = json.dumps(meta or {}, sort_keys=True)
    except TypeError as err:
        raise XRobotError(f"checkpoint meta must be JSON-serialisable: {err}") from None
    payload = {
        "kind": kind,
        "format_version": version,
        "config": cfg.to_dict(),
        "dims": model.dims(),
        # CPU copies: a checkpoint written on a GPU machine loads anywhere.
        "model_state": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
        "normalizers": [n.state_dict() for n in normalizers],
        "meta_json": meta_json,
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)  # atomic: a crash mid-write never leaves a truncated checkpoint behind
    return path


def read_payload(path: str | Path) -> dict:
    """The raw checkpoint dict at ``path``, with a clear error for a missing or unreadable file."""
    path = Path(path)
    if not path.is_file():
        raise XRobotError(f"checkpoint {str(path)!r} does not exist")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # corrupt file, not a torch file, or unsafe (pickled objects)
        raise XRobotError(f"{str(path)!r} is not a readable xrobot checkpoint: {err}") from None
    if not isinstance(payload, dict):
        raise XRobotError(f"{str(path)!r} is not an xrobot checkpoint")
    return payload


def restore(payload: dict, kind: str, version: int, config_cls, model_cls, loaded_cls,
            path: str | Path = "<payload>", device: str | torch.device = "cpu"):
    """Rebuild ``loaded_cls(model, cfg, normalizers, meta, device)`` from a checkpoint payload
    written by :func:`write_payload` with this ``kind``, refusing another format version."""
    if payload.get("kind") != kind:
        raise XRobotError(f"{str(path)!r} is not a {kind} checkpoint (kind {payload.get('kind')!r})")
    have = payload.get("format_version")
    if have != version:
        raise XRobotError(f"checkpoint {str(path)!r} has format version {have}, this xrobot "
                          f"reads format version {version}")
    cfg = config_cls.from_dict(payload["config"]).validate()
    dims = payload["dims"]
    # Built on the meta device: no wasted random init (and the caller's RNG state is untouched);
    # the stored tensors are then assigned as the parameters. Strict: names and shapes must match.
    with torch.device("meta"):
        model = model_cls(dims["state_dims"], dims["action_dims"], dims["num_tasks"], cfg)
    model.load_state_dict(payload["model_state"], assign=True)
    normalizers = [Normalizer.from_state_dict(n) for n in payload["normalizers"]]
    return loaded_cls(model, cfg, normalizers, json.loads(payload["meta_json"]), device)


def save_checkpoint(path: str | Path, model: LatentPolicyModel, cfg: AlignConfig,
                    normalizers: list[Normalizer], meta: dict[str, Any] | None = None) -> Path:
    """Write everything needed to rebuild and run ``model`` to ``path``; returns the path.

    ``meta`` must be JSON-serialisable (env metadata, robot names, target task, run info...).
    """
    cfg.validate()
    cfg.check_architecture(model.cfg)  # the file rebuilds the network from cfg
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
    is returned and :func:`~xrobot.align.train.align` continues it after its last epoch), or
    nothing (None). Either file is refused, naming the fields, unless made with ``cfg`` (the device
    aside) and ``alignment``'s fields: a rerun with other options must neither adopt nor silently
    overwrite it."""
    from xrobot.align.state import ALIGN_STATE_FILE, read_align_state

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
