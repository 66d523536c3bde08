"""``--method retarget``: kinematic retargeting under joint-position control, a calibration row.

What a roboticist writes by hand with both robots' models, and no learned alignment: the source
robot's own joint policy (BC on its target-task demos) drives a shadow of the source robot kept in
step with the target robot (its grip site placed at the target's by IK, the cube copied), and the
target follows the shadow's new grip-site pose by IK, its gripper command copied
(:mod:`xrobot.arm.retarget.shadow`). It bounds what a learned alignment must beat. It reads the
cube's pose from the state (``--cube-state full``) and runs under ``--controller joint`` only.
"""

from __future__ import annotations

import time
from typing import Any

from xrobot.errors import XRobotError
from xrobot.methods.base import Trained
from xrobot.methods.registry import register_method
from xrobot.methods.shared_features.method_shared_features import SharedFeaturesMethod

__all__ = ["RetargetMethod"]

#: ``--cube-state`` it needs: the shadow's cube is copied from the target's state.
CUBE_STATE = "full"


class RetargetMethod(SharedFeaturesMethod):
    """The source robot's BC policy, retargeted kinematically to the target robot; its training
    budget is the shared-feature baseline's (the preset's common policy for both phases' epochs)."""

    names = ("retarget",)

    @property
    def checkpoint_kind(self) -> str:
        from xrobot.arm.retarget.modeling_retarget import RETARGET_KIND

        return RETARGET_KIND

    def check_run(self, cfg: Any) -> None:
        if getattr(cfg, "controller", None) is None:
            raise XRobotError(f"--method {cfg.method} retargets between two robots' models: it runs on the robot "
                              f"(xrobot transfer), not on this domain")
        if cfg.controller != "joint":
            raise XRobotError(f"--method {cfg.method} retargets joint-position commands: --controller joint, "
                              f"got --controller {cfg.controller}")
        if cfg.cube_state != CUBE_STATE:
            raise XRobotError(f"--method {cfg.method} copies the cube's pose from the target's state to the "
                              f"shadow's: --cube-state {CUBE_STATE}, got --cube-state {cfg.cube_state}")

    def train(self, training) -> Trained:
        from xrobot.arm.retarget.modeling_retarget import LoadedRetarget, SourcePolicyModel, save_retarget
        from xrobot.methods.shared_features import train_shared_features
        from xrobot.methods.shared_features.modeling_shared_features import GRIPPER_KEY, gripper_rest_poses

        t, raw, data = training, training.raw, training.data
        layouts = [raw.layouts["src"], raw.layouts["tgt"]]
        # each robot's fingers from its own proxy-task demos (the target robot has no others), as the
        # shared-feature baseline's opening; the gripper command is the last action component
        # (robosuite: -1 open, +1 close)
        poses = [gripper_rest_poses(arr.states[:, lay.slices()[GRIPPER_KEY]], arr.actions[:, -1], arr.episode_starts)
                 for arr, lay in ((raw.src_proxy, layouts[0]), (raw.tgt_proxy, layouts[1]))]
        model = SourcePolicyModel([data.src_proxy.state_dim, data.tgt_proxy.state_dim],
                                  [data.src_proxy.action_dim, data.tgt_proxy.action_dim], t.domain.num_tasks,
                                  t.settings, [len(p[0]) for p in poses])
        for d, (open_pose, held_pose) in enumerate(poses):
            model.set_gripper(d, open_pose, held_pose)
        start = time.time()
        hist = train_shared_features(model, data.src_target, t.settings, progress=t.progress("source joint BC"))
        t.finish("bc", {"seconds": time.time() - start, "history": hist,
                        "gripper": [{"open": o.tolist(), "held": h.tolist()} for o, h in poses]})
        return Trained(model, save_retarget, LoadedRetarget)

    def load(self, payload: dict, path: Any, device: str):
        from xrobot.arm.retarget.modeling_retarget import load_retarget_payload

        return load_retarget_payload(payload, path, device)


register_method(RetargetMethod())
