"""The shared-feature baseline: behavioural cloning on what both robots measure alike.

A calibration row for every robot table, not a transfer method: it shows how far a policy gets on
the target robot with *no alignment at all*, when it reads only features whose meaning is the same
on both robots, so that a table can say what the alignment adds. The features are

* the grip site's position in the world frame (``robot0_eef_pos``), and
* the gripper's opening, 1 where the robot's fingers rest when commanded open and 0 where they
  hold the block.

The opening is calibrated per robot from that robot's own demonstrations (for the target robot, its
proxy-task demos, the unpaired data every method here sees): each finger joint is mapped linearly
from its rest pose under the open command (1) to its pose holding the lifted block (0), and the
joints' values are averaged. Both features are affine in the raw state, so each robot's feature
extractor is one fixed linear map of its *normalised* state (the per-robot
:class:`~xrobot.core.data.Normalizer` undone, the features picked, then standardised by one
statistic fitted on the source's features). Those maps are buffers of the model, stored in its
checkpoint; only the policy after them is trained, by BC on the source robot's target-task demos.
The policy is the preset's common-policy MLP, its output ends in tanh. The command it outputs is
the OSC one, which both robots share; joint control has no shared command and is refused.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
from torch import nn

from xrobot.core.checkpoint import LoadedPolicy, read_payload, restore, write_payload
from xrobot.core.data import DomainData, Normalizer
from xrobot.core.sampling import IndexStream, epoch_batches, steps_per_epoch
from xrobot.errors import XRobotError, bad_choice
from xrobot.options import config_from_dict

__all__ = ["SharedFeatureConfig", "SharedFeatureModel", "LoadedSharedFeatures", "SHARED_FEATURES_KIND",
           "POSITION_KEY", "GRIPPER_KEY", "FEATURES", "gripper_rest_poses", "gripper_opening_map", "feature_map",
           "train_shared_features", "save_shared_features", "load_shared_features"]

SHARED_FEATURES_KIND = "xrobot.baselines.shared_features"  # the stored name, kept from before the move
_FORMAT_VERSION = 1
#: The grip site's world position, and the finger joints whose travel makes the opening.
POSITION_KEY = "robot0_eef_pos"
GRIPPER_KEY = "robot0_gripper_qpos"
FEATURES = ("grip_x", "grip_y", "grip_z", "opening")
#: A demo's last steps, where the fingers hold the lifted block: their median pose is "closed".
_HOLD_STEPS = 5


@dataclass
class SharedFeatureConfig:
    """The baseline's policy and its BC budget (plain data, saved in the checkpoint)."""

    hidden: int = 256
    """Units in every hidden layer of the policy."""
    layers: int = 5
    """Hidden layers of the policy (the preset's common policy)."""
    activation: str = "relu"
    """Hidden-layer non-linearity: ``relu`` or ``mish``."""
    lr: float = 1e-4
    """Adam learning rate."""
    batch_size: int = 256
    """Samples per gradient step."""
    epochs: int = 40
    """Passes over the source's target-task demos."""
    max_steps_per_epoch: int | None = None
    """Cap on gradient steps per epoch."""
    min_steps_per_epoch: int | None = None
    """Floor on gradient steps per epoch (several passes over small data)."""
    seed: int = 0
    """Seed of initialisation and batch sampling."""
    device: str = "auto"
    """``auto``, ``cpu`` or ``cuda``."""

    def validate(self) -> "SharedFeatureConfig":
        from xrobot.core.sampling import check_epoch_bounds

        if self.activation not in ("relu", "mish"):
            raise bad_choice("activation", self.activation, ("relu", "mish"))
        if self.device not in ("auto", "cpu", "cuda"):
            raise bad_choice("device", self.device, ("auto", "cpu", "cuda"))
        for name in ("hidden", "layers", "batch_size"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise XRobotError(f"{name} must be a positive integer, got {value!r}")
        if not isinstance(self.epochs, int) or self.epochs < 0:
            raise XRobotError(f"epochs must be a non-negative integer, got {self.epochs!r}")
        if not self.lr > 0:
            raise XRobotError(f"lr must be > 0, got {self.lr!r}")
        check_epoch_bounds(self.min_steps_per_epoch, self.max_steps_per_epoch)
        return self

    def check_architecture(self, other: "SharedFeatureConfig") -> None:
        for name in ("hidden", "layers", "activation"):
            if getattr(self, name) != getattr(other, name):
                raise XRobotError(f"config {name}={getattr(self, name)!r} differs from the model's "
                                  f"{getattr(other, name)!r}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "SharedFeatureConfig":
        """Inverse of :meth:`to_dict`; unknown keys are an error (a typo must not pass silently)."""
        return config_from_dict(cls, data)


def gripper_rest_poses(gripper_qpos: np.ndarray, gripper_command: np.ndarray,
                       episode_starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(open_pose, held_pose)``: the finger joints' median pose over the demos' steps commanded
    open (``gripper_command < 0``, as in robosuite), and over each demo's last steps, where the
    fingers hold the lifted block. Rest poses rather than joint limits: a robot's fingers may start
    elsewhere (the Sawyer's start at their limit and settle half-way)."""
    q = np.asarray(gripper_qpos, dtype=np.float64)
    command = np.asarray(gripper_command, dtype=np.float64)
    starts = np.asarray(episode_starts, dtype=np.int64)
    if q.ndim != 2 or len(q) == 0 or len(starts) == 0 or command.shape != (len(q),):
        raise XRobotError(f"gripper calibration needs [N, G] finger joint positions, [N] gripper commands and "
                          f"episode starts; got {q.shape}, {command.shape} and {len(starts)} starts")
    if not (command < 0).any():
        raise XRobotError("gripper calibration: no demo step commands the gripper open")
    ends = np.append(starts[1:], len(q))
    last = np.concatenate([np.arange(max(s, e - _HOLD_STEPS), e) for s, e in zip(starts, ends)])
    return np.median(q[command < 0], 0), np.median(q[last], 0)


def gripper_opening_map(gripper_qpos: np.ndarray, gripper_command: np.ndarray,
                        episode_starts: np.ndarray) -> tuple[np.ndarray, float]:
    """``(w, c)`` with ``opening = gripper_qpos @ w + c``: 1 at the fingers' open rest pose, 0 where
    they hold the block (:func:`gripper_rest_poses`), averaged over the finger joints that move
    between the two."""
    open_pose, held_pose = gripper_rest_poses(gripper_qpos, gripper_command, episode_starts)
    travel = open_pose - held_pose
    moving = np.abs(travel) > 1e-6
    if not moving.any():
        raise XRobotError("gripper calibration: no finger joint moves between open and holding in these demos")
    # opening_j = (q_j - held_j) / (open_j - held_j), averaged over the moving joints
    w = np.where(moving, 1.0 / np.where(moving, travel, 1.0), 0.0) / moving.sum()
    return w, float(-(held_pose * w).sum())


def feature_map(layout, normalizer: Normalizer, opening: tuple[np.ndarray, float]) -> tuple[np.ndarray, np.ndarray]:
    """``(W, b)`` with ``features = W @ s_normalised + b``: the grip site's position and the opening
    of one robot, from its normalised state (``layout``: its :class:`~xrobot.data.layout.StateLayout`)."""
    slices = layout.slices()
    for key in (POSITION_KEY, GRIPPER_KEY):
        if key not in slices:
            raise XRobotError(f"the shared-feature baseline needs {key!r} in the state; this layout has "
                              f"{', '.join(layout.keys)}")
    raw_w = np.zeros((len(FEATURES), layout.dim))  # features = raw_w @ raw + raw_b
    pos = slices[POSITION_KEY]
    raw_w[np.arange(3), np.arange(pos.start, pos.stop)] = 1.0
    raw_w[3, slices[GRIPPER_KEY]] = opening[0]
    raw_b = np.array([0.0, 0.0, 0.0, opening[1]])
    std, mean = normalizer.std.astype(np.float64), normalizer.mean.astype(np.float64)
    return raw_w * std, raw_w @ mean + raw_b  # raw = s_n * std + mean


class SharedFeatureModel(nn.Module):
    """``pi(f_d(s))``: a fixed per-robot feature map (buffers) and one trained policy.

    The interface of :class:`~xrobot.methods.latent.modeling_latent.LatentPolicyModel` that
    :class:`~xrobot.core.checkpoint.LoadedPolicy` uses: ``model(s_normalised, domain, task)``."""

    def __init__(self, state_dims: list[int], action_dims: list[int], num_tasks: int, cfg: SharedFeatureConfig):
        super().__init__()
        if len(set(action_dims)) != 1:
            raise XRobotError(f"the shared-feature baseline runs one command on every robot; the action "
                              f"sizes differ ({action_dims}): use --controller osc")
        self.cfg = dataclasses.replace(cfg)
        self.state_dims, self.action_dims, self.num_tasks = list(state_dims), list(action_dims), int(num_tasks)
        f = len(FEATURES)
        for d, dim in enumerate(state_dims):
            self.register_buffer(f"map_w{d}", torch.zeros(f, dim))
            self.register_buffer(f"map_b{d}", torch.zeros(f))
        act = {"relu": nn.ReLU, "mish": nn.Mish}[cfg.activation]
        layers: list[nn.Module] = []
        width = f
        for _ in range(cfg.layers):
            layers += [nn.Linear(width, cfg.hidden), act()]
            width = cfg.hidden
        self.policy = nn.Sequential(*layers, nn.Linear(width, action_dims[0]), nn.Tanh())

    @property
    def num_domains(self) -> int:
        return len(self.state_dims)

    def dims(self) -> dict[str, list[int] | int]:
        return {"state_dims": self.state_dims, "action_dims": self.action_dims, "num_tasks": self.num_tasks}

    def set_feature_maps(self, maps: list[tuple[np.ndarray, np.ndarray]]) -> None:
        """Each robot's ``(W, b)`` of :func:`feature_map`, standardised by one shared statistic."""
        for d, (w, b) in enumerate(maps):
            getattr(self, f"map_w{d}").copy_(torch.as_tensor(w, dtype=torch.float32))
            getattr(self, f"map_b{d}").copy_(torch.as_tensor(b, dtype=torch.float32))

    def features(self, s: torch.Tensor, domain: int) -> torch.Tensor:
        return s @ getattr(self, f"map_w{domain}").T + getattr(self, f"map_b{domain}")

    def forward(self, s: torch.Tensor, domain: int, task: int | torch.Tensor | None = None) -> torch.Tensor:
        return self.policy(self.features(s, int(domain)))


class LoadedSharedFeatures(LoadedPolicy):
    """A trained shared-feature policy ready to act: raw states in, actions in [-1, 1] out."""

    kind = SHARED_FEATURES_KIND


def standardised_maps(layouts: list, normalizers: list[Normalizer], openings: list[tuple[np.ndarray, float]],
                      source_states: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Every robot's feature map, followed by one standardisation fitted on the source robot's
    (domain 0's) features of ``source_states`` (normalised): equal features stay equal."""
    maps = [feature_map(lay, norm, op) for lay, norm, op in zip(layouts, normalizers, openings)]
    feats = np.asarray(source_states, dtype=np.float64) @ maps[0][0].T + maps[0][1]
    mean, std = feats.mean(0), np.maximum(feats.std(0), 1e-3)
    return [(w / std[:, None], (b - mean) / std) for w, b in maps]


def train_shared_features(model: SharedFeatureModel, source: DomainData, cfg: SharedFeatureConfig,
                          progress: Callable[[dict], None] | None = None) -> dict[str, list]:
    """BC of the policy on ``source`` (the source robot's normalised target-task demos), the
    feature maps fixed. Returns per-epoch ``bc_loss, steps, samples, wall_s, samples_per_s``."""
    from xrobot.methods.latent.losses import bc_loss
    from xrobot.core.runtime import resolve_device, seed_everything

    cfg = cfg.validate()
    device = resolve_device(cfg.device)
    seed_everything(cfg.seed)
    rng = np.random.default_rng(cfg.seed + 1)
    model.to(device).train()
    states = torch.from_numpy(source.states).to(device)
    actions = torch.from_numpy(source.actions).to(device)
    domain = int(source.domain)
    n = len(states)
    batch = min(cfg.batch_size, n)
    stream = IndexStream(n, batch, rng)
    steps = steps_per_epoch(n, batch, cfg.max_steps_per_epoch, cfg.min_steps_per_epoch)
    opt = torch.optim.Adam(model.policy.parameters(), lr=cfg.lr)
    with torch.no_grad():
        feats = model.features(states, domain)  # fixed: computed once
    history: dict[str, list] = {}
    for epoch in range(1, cfg.epochs + 1):
        start = time.perf_counter()
        total = torch.zeros((), device=device)
        for (i,) in epoch_batches([stream], steps, device):
            loss = bc_loss(model.policy(feats[i]), actions[i])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += loss.detach()
        wall = time.perf_counter() - start
        row = {"phase": "bc", "epoch": epoch, "epochs": cfg.epochs, "bc_loss": float(total) / steps, "steps": steps,
               "samples": steps * batch, "wall_s": wall, "samples_per_s": steps * batch / wall}
        if not math.isfinite(row["bc_loss"]):
            raise XRobotError(f"shared-feature BC: epoch {epoch} loss is {row['bc_loss']} (not finite)")
        for k, v in row.items():
            if k not in ("phase", "epochs"):
                history.setdefault(k, []).append(v)
        if progress is not None:
            progress(row)
    model.eval()
    return history


def save_shared_features(path: str | Path, model: SharedFeatureModel, cfg: SharedFeatureConfig,
                         normalizers: list[Normalizer], meta: dict[str, Any] | None = None) -> Path:
    """Write a self-contained checkpoint (the feature maps travel as buffers of the model)."""
    return write_payload(path, SHARED_FEATURES_KIND, _FORMAT_VERSION, model, cfg, normalizers, meta)


def load_shared_features_payload(payload: dict, path: str | Path = "<payload>",
                                 device: str | torch.device = "cpu") -> LoadedSharedFeatures:
    return restore(payload, SHARED_FEATURES_KIND, _FORMAT_VERSION, SharedFeatureConfig, SharedFeatureModel,
                   LoadedSharedFeatures, path, device)


def load_shared_features(path: str | Path, device: str | torch.device = "cpu") -> LoadedSharedFeatures:
    return load_shared_features_payload(read_payload(path), path, device)
