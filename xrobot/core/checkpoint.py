"""The checkpoint format every method writes, and the loaded-policy interface every method's
checkpoint loads as.

A checkpoint is a ``torch.save`` of plain data only (tensors, numbers, strings, lists, dicts), so
it loads with ``torch.load(weights_only=True)``: no pickled classes, nothing executed on load.
``meta`` (env metadata, run info, ...) is stored as a JSON string for the same reason. ``kind``
names the method's format (:func:`xrobot.methods.load_policy` dispatches on it) and
``format_version`` its layout.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from xrobot.core.data import Normalizer
from xrobot.core.runtime import resolve_device
from xrobot.errors import XRobotError, bad_choice

__all__ = ["LoadedPolicy", "write_payload", "read_payload", "restore"]


class LoadedPolicy:
    """A trained model ready to act: numpy state in, numpy action out, normalisation included.

    Attributes: ``model`` (in eval mode), ``config``, ``normalizers`` (one per domain), ``meta``,
    ``device``. Build it with :func:`load_checkpoint`, or directly from in-memory objects.
    """

    def __init__(self, model, config,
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
    ``kind`` and ``version`` say which format it is; the model is rebuilt from ``dims`` + config,
    so a config whose architecture is not the model's is refused before anything is written."""
    cfg.validate()
    cfg.check_architecture(model.cfg)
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
            path: str | Path = "<payload>", device: str | torch.device = "cpu", extra_dims: tuple[str, ...] = ()):
    """Rebuild ``loaded_cls(model, cfg, normalizers, meta, device)`` from a checkpoint payload
    written by :func:`write_payload` with this ``kind``, refusing another format version.
    ``extra_dims``: the names of ``model.dims()`` entries the model takes after its config."""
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
        model = model_cls(dims["state_dims"], dims["action_dims"], dims["num_tasks"], cfg,
                          *(dims[k] for k in extra_dims))
    model.load_state_dict(payload["model_state"], assign=True)
    normalizers = [Normalizer.from_state_dict(n) for n in payload["normalizers"]]
    return loaded_cls(model, cfg, normalizers, json.loads(payload["meta_json"]), device)
