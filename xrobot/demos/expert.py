"""Scripted Block Lifting experts: Cartesian waypoints (above the cube, down to it, close, lift)
turned into the robot's actions.

``osc``: the action is the clipped, scaled gripper-position error, as an OSC_POSITION delta.
``joint``: mink differential IK turns the next Cartesian step into joint-position deltas for the
JOINT_POSITION controller, so the robots' action spaces differ (Sawyer 8-D, UR5e 7-D).

The expert reads the cube position from the simulator (it is privileged); the policies trained on
its demonstrations see only the robot's proprioception and the task id.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ExpertParams", "LiftExpert", "PHASES"]

PHASES = ("approach", "descend", "grasp", "lift", "hold")
OPEN, CLOSE = -1.0, 1.0


@dataclass
class ExpertParams:
    """Waypoint offsets and gains of the scripted expert (metres, control steps)."""

    hover: float = 0.08
    """Height above the cube centre to line up before descending."""
    grasp_depth: float = -0.005
    """Grip-site height relative to the cube centre when closing."""
    lift: float = 0.15
    """How far to raise the cube after the grasp."""
    xy_tol: float = 0.008
    """Horizontal error at which the approach ends."""
    z_tol: float = 0.01
    """Vertical error at which the approach / descent ends."""
    close_steps: int = 10
    """Control steps spent closing the gripper before lifting."""
    hold_steps: int = 5
    """Control steps of continuous success before the demonstration ends."""
    gain: float = 10.0
    """OSC action per metre of error (an action of 1 moves the goal 5 cm)."""
    max_step: float = 0.04
    """Largest Cartesian step per control step in joint mode (metres)."""


class LiftExpert:
    """A finite-state scripted expert for one episode at a time (call :meth:`reset` first)."""

    def __init__(self, env, params: ExpertParams | None = None):
        self.env = env
        self.p = params or ExpertParams()
        self.controller = env._xrobot_spec.controller
        self._ik = None
        if self.controller == "joint":
            self._ik = _JointIK(env)

    def reset(self) -> None:
        self.phase = "approach"
        self.phase_steps = 0
        self.success_steps = 0
        self.grasp_pos: np.ndarray | None = None
        if self._ik is not None:
            self._ik.reset()

    @property
    def done(self) -> bool:
        return self.phase == "hold" and self.success_steps >= self.p.hold_steps

    def act(self) -> np.ndarray:
        eef, cube = self.env.eef_pos(), self.env.cube_pos()
        target, grip = self._waypoint(eef, cube)
        self.phase_steps += 1
        if self.controller == "osc":
            arm = np.clip(self.p.gain * (target - eef), -1.0, 1.0)
        else:
            step = np.clip(target - eef, -self.p.max_step, self.p.max_step)
            arm = self._ik.joint_action(eef + step)
        return np.concatenate([arm, [grip]])

    def _set(self, phase: str) -> None:
        self.phase, self.phase_steps = phase, 0

    def _waypoint(self, eef: np.ndarray, cube: np.ndarray) -> tuple[np.ndarray, float]:
        p = self.p
        if self.phase == "approach":
            target = cube + [0.0, 0.0, p.hover]
            err = target - eef
            if np.linalg.norm(err[:2]) < p.xy_tol and abs(err[2]) < 2 * p.z_tol:
                self._set("descend")
            return target, OPEN
        if self.phase == "descend":
            target = cube + [0.0, 0.0, p.grasp_depth]
            err = target - eef
            if abs(err[2]) < p.z_tol * 0.5 and np.linalg.norm(err[:2]) < p.xy_tol:
                self.grasp_pos = target.copy()
                self._set("grasp")
            return target, OPEN
        if self.phase == "grasp":
            if self.phase_steps >= p.close_steps:
                self._set("lift")
            return self.grasp_pos, CLOSE
        target = self.grasp_pos + [0.0, 0.0, p.lift]
        if self.env._check_success():
            self.success_steps += 1
            self.phase = "hold"
        else:
            self.success_steps = 0
        return target, CLOSE


class _JointIK:
    """One differential-IK step per control step: joint deltas that move the gripper to a Cartesian
    target with the orientation it had at the start of the episode."""

    def __init__(self, env):
        import mink

        self.env = env
        model = env.sim.model._model
        robot = env.robots[0]
        joints = [model.joint(j).id for j in robot.robot_model.joints]
        self.qpos_idx = np.array([model.jnt_qposadr[j] for j in joints])
        self.dof_idx = np.array([model.jnt_dofadr[j] for j in joints])
        ctrl = robot.part_controllers["right"]
        self.output_max = float(np.max(np.abs(ctrl.output_max)))
        self.config = mink.Configuration(model)
        self.task = mink.FrameTask("gripper0_right_grip_site", "site", position_cost=1.0,
                                   orientation_cost=0.5)
        self.limits = [mink.ConfigurationLimit(model)]
        self.mink = mink

    def reset(self) -> None:
        self.config.update(np.array(self.env.sim.data.qpos))
        self.rotation = self.config.get_transform_frame_to_world("gripper0_right_grip_site", "site").rotation()

    def joint_action(self, target_pos: np.ndarray) -> np.ndarray:
        mink = self.mink
        self.config.update(np.array(self.env.sim.data.qpos))
        self.task.set_target(mink.SE3.from_rotation_and_translation(self.rotation, target_pos))
        dt = 1.0
        vel = mink.solve_ik(self.config, [self.task], dt=dt, solver="quadprog", damping=1e-2,
                            limits=self.limits)
        dq = vel[self.dof_idx] * dt
        return np.clip(dq / self.output_max, -1.0, 1.0)
