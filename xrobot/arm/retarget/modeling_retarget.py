"""Kinematic retargeting's model, checkpoint and loaded policy.

The only trained part is the source robot's own joint policy: an MLP (the preset's common-policy
layers, tanh output) over the source robot's normalised state, cloned from its target-task demos by
the shared-feature baseline's trainer (:func:`~xrobot.methods.shared_features.train_shared_features`,
here with the identity as the feature map) and its config
(:class:`~xrobot.methods.shared_features.SharedFeatureConfig`). The model's buffers also hold each
robot's gripper calibration (the finger joints open at rest and holding the block), so that the
checkpoint alone rebuilds the policy; the robots' kinematic models are rebuilt from the
checkpoint's ``env_args`` the first time the policy acts on the target robot
(:mod:`xrobot.arm.retarget.shadow`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from xrobot.core.checkpoint import LoadedPolicy, read_payload, restore, write_payload
from xrobot.core.data import Normalizer
from xrobot.errors import XRobotError, bad_choice
from xrobot.methods.shared_features.modeling_shared_features import SharedFeatureConfig

__all__ = ["RETARGET_KIND", "SourcePolicyModel", "LoadedRetarget", "save_retarget", "load_retarget",
           "load_retarget_payload"]

RETARGET_KIND = "xrobot.arm.retarget"
_FORMAT_VERSION = 1
SOURCE = 0  # the domain id of the source robot (xrobot.arm.transfer)


class SourcePolicyModel(nn.Module):
    """``pi(s_src)``: the source robot's joint policy, and both robots' gripper calibrations as
    buffers (``gripper_open{d}``, ``gripper_held{d}``). The interface
    :class:`~xrobot.core.checkpoint.LoadedPolicy` and the shared-feature trainer use:
    ``model(s_normalised, domain, task)``, ``model.features``, ``model.policy``; it acts on the
    source robot only (the target's actions are the retargeting's, :class:`LoadedRetarget`)."""

    def __init__(self, state_dims: list[int], action_dims: list[int], num_tasks: int, cfg: SharedFeatureConfig,
                 gripper_dims: list[int] | None = None):
        super().__init__()
        self.cfg = dataclasses.replace(cfg)
        self.state_dims, self.action_dims, self.num_tasks = list(state_dims), list(action_dims), int(num_tasks)
        self.gripper_dims = list(gripper_dims or [0] * len(state_dims))
        for d, g in enumerate(self.gripper_dims):
            self.register_buffer(f"gripper_open{d}", torch.zeros(g, dtype=torch.float64))
            self.register_buffer(f"gripper_held{d}", torch.zeros(g, dtype=torch.float64))
        act = {"relu": nn.ReLU, "mish": nn.Mish}[cfg.activation]
        layers: list[nn.Module] = []
        width = state_dims[SOURCE]
        for _ in range(cfg.layers):
            layers += [nn.Linear(width, cfg.hidden), act()]
            width = cfg.hidden
        self.policy = nn.Sequential(*layers, nn.Linear(width, action_dims[SOURCE]), nn.Tanh())

    @property
    def num_domains(self) -> int:
        return len(self.state_dims)

    def dims(self) -> dict[str, Any]:
        return {"state_dims": self.state_dims, "action_dims": self.action_dims, "num_tasks": self.num_tasks,
                "gripper_dims": self.gripper_dims}

    def set_gripper(self, domain: int, open_pose: np.ndarray, held_pose: np.ndarray) -> None:
        getattr(self, f"gripper_open{domain}").copy_(torch.as_tensor(open_pose, dtype=torch.float64))
        getattr(self, f"gripper_held{domain}").copy_(torch.as_tensor(held_pose, dtype=torch.float64))

    def gripper(self, domain: int) -> tuple[np.ndarray, np.ndarray]:
        return (getattr(self, f"gripper_open{domain}").cpu().numpy(),
                getattr(self, f"gripper_held{domain}").cpu().numpy())

    def features(self, s: torch.Tensor, domain: int) -> torch.Tensor:
        if int(domain) != SOURCE:
            raise XRobotError(f"the source policy reads the source robot's state (domain {SOURCE}), got domain {domain}")
        return s

    def forward(self, s: torch.Tensor, domain: int, task: int | torch.Tensor | None = None) -> torch.Tensor:
        return self.policy(self.features(s, domain))


class LoadedRetarget(LoadedPolicy):
    """Kinematic retargeting ready to act: on the source robot (domain 0) its own policy; on the
    target robot the source policy driving a shadow of the source robot
    (:class:`xrobot.arm.retarget.shadow.Retargeter`). Stateful on the target robot: one state per
    control step, a new episode recognised by itself (or :meth:`reset`)."""

    kind = RETARGET_KIND

    def __init__(self, model, config, normalizers: list[Normalizer], meta: dict[str, Any] | None = None,
                 device: str | torch.device = "cpu"):
        super().__init__(model, config, normalizers, meta, device)
        self._retargeter = None

    def reset(self) -> None:
        """Start a new episode on the target robot."""
        if self._retargeter is not None:
            self._retargeter.reset()

    def retargeter(self):
        """The shadow of the source robot (built from ``meta`` on first use: both robots' models)."""
        if self._retargeter is None:
            from xrobot.arm.retarget.shadow import ArmModel, GripperCalibration, Retargeter
            from xrobot.data.layout import StateLayout

            m = self.meta
            for key in ("src", "tgt", "env_args", "state_layouts"):
                if key not in m:
                    raise XRobotError(f"a retargeting policy needs its run's {key!r} in the checkpoint's meta")
            src, tgt = m["src"], m["tgt"]
            self._retargeter = Retargeter(
                ArmModel.build(m["env_args"][src]), ArmModel.build(m["env_args"][tgt]),
                StateLayout.from_json(m["state_layouts"][src]), StateLayout.from_json(m["state_layouts"][tgt]),
                GripperCalibration(*self.model.gripper(0)), GripperCalibration(*self.model.gripper(1)))
        return self._retargeter

    def act(self, state: np.ndarray, domain: int, task: int) -> np.ndarray:
        domain = int(domain)
        if domain == SOURCE:
            return super().act(state, domain, task)
        if not 0 <= domain < self.model.num_domains:
            raise bad_choice("domain", domain, range(self.model.num_domains))
        state = np.asarray(state, dtype=np.float32)
        if state.ndim != 1:
            raise XRobotError(f"kinematic retargeting acts on one target state per control step, got shape "
                              f"{state.shape}")
        r = self.retargeter()
        source_action = super().act(r.shadow_state(state), SOURCE, task)
        return r.target_action(source_action).astype(np.float32)


def save_retarget(path: str | Path, model: SourcePolicyModel, cfg: SharedFeatureConfig,
                  normalizers: list[Normalizer], meta: dict[str, Any] | None = None) -> Path:
    """Write a self-contained checkpoint (the gripper calibrations travel as buffers)."""
    return write_payload(path, RETARGET_KIND, _FORMAT_VERSION, model, cfg, normalizers, meta)


def load_retarget_payload(payload: dict, path: str | Path = "<payload>",
                          device: str | torch.device = "cpu") -> LoadedRetarget:
    """:func:`xrobot.core.checkpoint.restore` for this kind, whose model also needs its gripper sizes."""
    return restore(payload, RETARGET_KIND, _FORMAT_VERSION, SharedFeatureConfig, SourcePolicyModel, LoadedRetarget,
                   path, device, extra_dims=("gripper_dims",))


def load_retarget(path: str | Path, device: str | torch.device = "cpu") -> LoadedRetarget:
    return load_retarget_payload(read_payload(path), path, device)
