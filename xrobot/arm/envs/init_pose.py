"""Seeded initial arm poses: a gripper position in a box above the table, solved by mink IK."""

from __future__ import annotations

import mink
import mujoco
import numpy as np

__all__ = ["ArmIK"]


class ArmIK:
    """Position + orientation IK for one arm of a robosuite model, by mink's differential IK.

    Starts every solve from the robot's home configuration and keeps the home orientation of the
    gripper (pointing down), so solutions vary smoothly with the target and stay in the same IK
    branch for every sample. A light posture task breaks the redundancy of 7-DoF arms towards home.
    """

    def __init__(self, model: mujoco.MjModel, home_qpos, arm_qpos_idx, site: str,
                 tol: float = 1e-3, max_iters: int = 300):
        self.model = model
        self.arm_idx = np.asarray(arm_qpos_idx)
        self.site = site
        self.tol = tol
        self.max_iters = max_iters
        self.q_home = model.qpos0.copy()
        # robosuite's Jaco three-finger hand has qpos0 -0.5 on its distal finger joints, outside
        # their range [0, 2]: mink then logs a joint-limit warning on every IK iteration (thousands
        # a collection). The fingers do not move the grip site, so clipping them into range leaves
        # the arm's solution unchanged, bit for bit (tests/test_envs_physics.py).
        for j in range(model.njnt):
            if model.jnt_limited[j] and model.jnt_type[j] in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
                a = model.jnt_qposadr[j]
                self.q_home[a] = np.clip(self.q_home[a], *model.jnt_range[j])
        self.q_home[self.arm_idx] = home_qpos
        self.config = mink.Configuration(model, self.q_home)
        self.home_pose = self.config.get_transform_frame_to_world(site, "site")
        self.frame_task = mink.FrameTask(site, "site", position_cost=1.0, orientation_cost=1.0)
        self.posture_task = mink.PostureTask(model, cost=1e-2)
        self.posture_task.set_target(self.q_home)
        self.limits = [mink.ConfigurationLimit(model)]

    def solve(self, target_pos: np.ndarray) -> np.ndarray:
        """Arm joint positions that put the site at ``target_pos`` with the home orientation."""
        target = mink.SE3.from_rotation_and_translation(self.home_pose.rotation(), np.asarray(target_pos))
        self.frame_task.set_target(target)
        self.config.update(self.q_home)
        for _ in range(self.max_iters):
            err = self.frame_task.compute_error(self.config)
            if np.linalg.norm(err[:3]) < self.tol and np.linalg.norm(err[3:]) < 10 * self.tol:
                break
            vel = mink.solve_ik(self.config, [self.frame_task, self.posture_task], dt=0.1,
                                solver="quadprog", damping=1e-3, limits=self.limits)
            self.config.integrate_inplace(vel, 0.1)
        return self.config.q[self.arm_idx].copy()

    def error(self, q_arm: np.ndarray, target_pos: np.ndarray) -> float:
        q = self.q_home.copy()
        q[self.arm_idx] = q_arm
        self.config.update(q)
        site = self.config.get_transform_frame_to_world(self.site, "site")
        return float(np.linalg.norm(site.translation() - target_pos))
