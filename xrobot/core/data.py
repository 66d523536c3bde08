"""The arrays the method trains on: one :class:`DomainData` per domain, and state normalisation."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from xrobot.errors import XRobotError

__all__ = ["DomainData", "Normalizer", "fit_normalizers"]


@dataclass
class DomainData:
    """Demonstration samples of one domain (robot), flattened over episodes.

    Attributes:
        states: ``[N, S]`` float32 states (raw or normalised; the model is trained on normalised).
        actions: ``[N, A]`` float32 actions, already in [-1, 1] (the decoder ends in tanh).
        tasks: ``[N]`` int64 task id of each sample.
        domain: the domain id ``d`` in ``0..D-1`` this data belongs to.
        episode_starts: optional ``[E]`` int64 index of each episode's first sample (kept for
            methods that need trajectories; alignment itself samples transitions i.i.d.).
        anchors: optional ``[N, K]`` float32 anchor features (``AlignConfig.anchor_weight``):
            quantities every domain measures alike, already put on one shared scale (they are
            not touched by this domain's :class:`Normalizer`).
        action_anchors: optional ``[N, K]`` float32 targets of the latent action's first ``K``
            components (``AlignConfig.action_anchor_weight``), on one shared scale for every
            domain; without them that anchor's targets are the actions themselves.
    """

    states: np.ndarray
    actions: np.ndarray
    tasks: np.ndarray
    domain: int
    episode_starts: np.ndarray | None = None
    anchors: np.ndarray | None = None
    action_anchors: np.ndarray | None = None

    def __post_init__(self) -> None:
        # Coerce once here so every consumer can rely on dtypes and shapes.
        self.states = np.ascontiguousarray(self.states, dtype=np.float32)
        self.actions = np.ascontiguousarray(self.actions, dtype=np.float32)
        self.tasks = np.ascontiguousarray(self.tasks, dtype=np.int64)
        if self.states.ndim != 2 or self.actions.ndim != 2 or self.tasks.ndim != 1:
            raise XRobotError(f"domain {self.domain}: expected states [N,S], actions [N,A], "
                              f"tasks [N]; got shapes {self.states.shape}, {self.actions.shape}, "
                              f"{self.tasks.shape}")
        n = len(self.states)
        if len(self.actions) != n or len(self.tasks) != n:
            raise XRobotError(f"domain {self.domain}: states, actions and tasks must have the "
                              f"same length; got {n}, {len(self.actions)}, {len(self.tasks)}")
        if n == 0:
            raise XRobotError(f"domain {self.domain}: no samples")
        if not isinstance(self.domain, (int, np.integer)) or self.domain < 0:
            raise XRobotError(f"domain must be a non-negative integer, got {self.domain!r}")
        self.domain = int(self.domain)
        if self.tasks.min() < 0:
            raise XRobotError(f"domain {self.domain}: task ids must be >= 0, got {self.tasks.min()}")
        if self.episode_starts is not None:
            self.episode_starts = np.asarray(self.episode_starts, dtype=np.int64)
        for name in ("anchors", "action_anchors"):
            value = getattr(self, name)
            if value is not None:
                value = np.ascontiguousarray(value, dtype=np.float32)
                if value.ndim != 2 or len(value) != n or value.shape[1] < 1:
                    raise XRobotError(f"domain {self.domain}: {name} must be [N, K] with N = {n} samples, "
                                      f"got shape {value.shape}")
                setattr(self, name, value)

    def __len__(self) -> int:
        return len(self.states)

    @property
    def state_dim(self) -> int:
        return self.states.shape[1]

    @property
    def action_dim(self) -> int:
        return self.actions.shape[1]

    @classmethod
    def concatenate(cls, parts: list["DomainData"]) -> "DomainData":
        """One domain's samples of ``parts`` in order (episode starts shifted; anchors kept where every
        part has them)."""
        domains = {p.domain for p in parts}
        if len(domains) != 1:
            raise XRobotError(f"concatenate: parts of one domain only, got domains {sorted(domains)}")
        offsets = np.cumsum([0] + [len(p) for p in parts[:-1]])
        starts = (None if any(p.episode_starts is None for p in parts) else
                  np.concatenate([p.episode_starts + o for p, o in zip(parts, offsets)]))
        joined = {name: None if any(getattr(p, name) is None for p in parts) else
                  np.concatenate([getattr(p, name) for p in parts]) for name in ("anchors", "action_anchors")}
        return cls(np.concatenate([p.states for p in parts]), np.concatenate([p.actions for p in parts]),
                   np.concatenate([p.tasks for p in parts]), parts[0].domain, starts, **joined)

    def select_tasks(self, tasks: int | list[int] | tuple[int, ...]) -> "DomainData":
        """The samples of the given task id(s) only (episode_starts is dropped: indices change)."""
        wanted = np.atleast_1d(np.asarray(tasks, dtype=np.int64))
        mask = np.isin(self.tasks, wanted)
        if not mask.any():
            present = ", ".join(str(t) for t in np.unique(self.tasks))
            raise XRobotError(f"domain {self.domain} has no samples of task(s) "
                              f"{wanted.tolist()}; tasks present: {present}")
        return DomainData(self.states[mask], self.actions[mask], self.tasks[mask], self.domain,
                          anchors=None if self.anchors is None else self.anchors[mask],
                          action_anchors=None if self.action_anchors is None else self.action_anchors[mask])


class Normalizer:
    """Per-feature standardisation ``(s - mean) / std`` of one domain's states.

    Only states are normalised: actions are already in [-1, 1], the range of the decoder's tanh,
    and must stay in it. ``std`` is floored so that constant or near-constant features (a fixed
    joint, a quaternion component that never moves) are not blown up into large values by noise.
    The statistics travel inside every checkpoint (:meth:`state_dict`).
    """

    def __init__(self, mean: np.ndarray, std: np.ndarray, std_floor: float = 1e-2):
        self.mean = np.asarray(mean, dtype=np.float32).copy()
        self.std = np.maximum(np.asarray(std, dtype=np.float32), np.float32(std_floor))
        self.std_floor = float(std_floor)
        if self.mean.shape != self.std.shape or self.mean.ndim != 1:
            raise XRobotError(f"Normalizer needs 1-D mean and std of equal size, got "
                              f"{self.mean.shape} and {self.std.shape}")

    @classmethod
    def fit(cls, states: np.ndarray, std_floor: float = 1e-2) -> "Normalizer":
        """Statistics of ``states`` ``[N, S]`` (computed in float64 for accuracy)."""
        states = np.asarray(states, dtype=np.float64)
        if states.ndim != 2 or len(states) == 0:
            raise XRobotError(f"Normalizer.fit needs a non-empty [N, S] array, got {states.shape}")
        return cls(states.mean(0), states.std(0), std_floor)

    @property
    def dim(self) -> int:
        return self.mean.shape[0]

    def normalize(self, states: np.ndarray) -> np.ndarray:
        """``(states - mean) / std`` as float32; works on ``[S]`` or ``[N, S]``."""
        states = np.asarray(states, dtype=np.float32)
        if states.shape[-1] != self.dim:
            raise XRobotError(f"state has {states.shape[-1]} features, the normaliser {self.dim}")
        return (states - self.mean) / self.std

    def denormalize(self, states: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`normalize`."""
        states = np.asarray(states, dtype=np.float32)
        return states * self.std + self.mean

    def apply(self, data: DomainData) -> DomainData:
        """A copy of ``data`` with normalised states (actions, tasks untouched)."""
        return replace(data, states=self.normalize(data.states))

    def state_dict(self) -> dict[str, Any]:
        """Plain-data form for checkpoints (lists, so it survives ``torch.load(weights_only=True)``)."""
        return {"mean": self.mean.tolist(), "std": self.std.tolist(), "std_floor": self.std_floor}

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> "Normalizer":
        # std is stored already floored; flooring again is a no-op, so the round trip is exact.
        return cls(np.asarray(state["mean"], np.float32), np.asarray(state["std"], np.float32),
                   state["std_floor"])


def fit_normalizers(domains: list[DomainData], std_floor: float = 1e-2) -> list[Normalizer]:
    """One normaliser per domain, fitted on that domain's (alignment) states, in domain-id order."""
    return [Normalizer.fit(d.states, std_floor) for d in sorted(domains, key=lambda d: d.domain)]


def check_domain_data(data: DomainData, label: str, state_dim: int, action_dim: int,
                      num_tasks: int) -> None:
    """Refuse data a model of these sizes cannot train on, naming ``label`` and the bad value."""
    if data.state_dim != state_dim or data.action_dim != action_dim:
        raise XRobotError(f"{label}: data has state/action sizes {data.state_dim}/{data.action_dim}, "
                          f"the model {state_dim}/{action_dim}")
    if data.tasks.max() >= num_tasks:
        raise XRobotError(f"{label}: task id {int(data.tasks.max())} out of range; the model has "
                          f"tasks 0..{num_tasks - 1}")
    if not (np.isfinite(data.states).all() and np.isfinite(data.actions).all()):
        raise XRobotError(f"{label}: states or actions contain NaN/inf")
    if data.anchors is not None and not np.isfinite(data.anchors).all():
        raise XRobotError(f"{label}: anchors contain NaN/inf")
    worst = float(np.abs(data.actions).max())
    if worst > 1.0 + 1e-6:
        # Decoders and action maps end in tanh: an action outside [-1, 1] can only be chased.
        raise XRobotError(f"{label}: actions must lie in [-1, 1] (the networks end in tanh); "
                          f"found |a| = {worst:.3g}; clip or rescale them")
