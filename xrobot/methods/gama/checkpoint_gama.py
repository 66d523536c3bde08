"""GAMA's checkpoint format: :func:`save_gama` writes all five networks with the config and the
normalisers, :func:`load_gama` / :func:`load_gama_payload` rebuild them as a :class:`LoadedGama`
ready to act, and :data:`GAMA_KIND` / :data:`GAMA_FORMAT_VERSION` tell the format from the method's.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from xrobot.core.checkpoint import LoadedPolicy, read_payload, restore, write_payload
from xrobot.core.data import Normalizer
from xrobot.methods.gama.configuration_gama import GamaConfig
from xrobot.methods.gama.modeling_gama import GamaModel
from xrobot.errors import XRobotError

__all__ = ["GAMA_KIND", "GAMA_FORMAT_VERSION", "LoadedGama", "save_gama", "load_gama",
           "load_gama_payload"]

GAMA_KIND = "xrobot.baselines.gama"  # the stored name, kept from before the move: older files load
GAMA_FORMAT_VERSION = 1


class LoadedGama(LoadedPolicy):
    """A trained GAMA model ready to act: :class:`xrobot.core.checkpoint.LoadedPolicy`'s interface and its
    checks, over a :class:`GamaModel` (whose ``forward`` does the domain dispatch).

    ``act(state, domain, task)``: domain 1 (target) runs ``g(pi_x(f(s)))``, domain 0 (source)
    runs ``pi_x(s)``; raw states in (normalised here), actions in [-1, 1] out.
    """

    kind = GAMA_KIND


def _check_normalizers(model: GamaModel, normalizers: list[Normalizer]) -> None:
    if len(normalizers) != 2:
        raise XRobotError(f"need one normaliser per domain (source, target), got {len(normalizers)}")
    for d, (norm, dim) in enumerate(zip(normalizers, model.state_dims)):
        if norm.dim != dim:
            raise XRobotError(f"normaliser of domain {d} has {norm.dim} features, the model's "
                              f"state size is {dim}")


def save_gama(path: str | Path, model: GamaModel, cfg: GamaConfig, normalizers: list[Normalizer],
              meta: dict[str, Any] | None = None) -> Path:
    """Write a self-contained GAMA checkpoint (all five networks) to ``path``; returns the path.

    Plain data only (loads with ``torch.load(weights_only=True)``); ``kind`` is
    :data:`GAMA_KIND` so :func:`xrobot.methods.load_policy` can tell it from the method's.
    """
    _check_normalizers(model, normalizers)
    return write_payload(path, GAMA_KIND, GAMA_FORMAT_VERSION, model, cfg, normalizers, meta)


def load_gama_payload(payload: dict, path: str | Path = "<payload>",
                      device: str | torch.device = "cpu") -> LoadedGama:
    """Rebuild a :class:`LoadedGama` from an already loaded checkpoint ``payload``."""
    return restore(payload, GAMA_KIND, GAMA_FORMAT_VERSION, GamaConfig, GamaModel, LoadedGama,
                   path, device)


def load_gama(path: str | Path, device: str | torch.device = "cpu") -> LoadedGama:
    """Load a checkpoint written by :func:`save_gama`."""
    return load_gama_payload(read_payload(path), path, device)
