"""Scripted Block Lifting experts: Cartesian waypoints (above the cube, down to it, close, lift)
turned into the robot's actions.

``osc``: the action is the clipped, scaled gripper-position error, as an OSC_POSITION delta.
``joint``: mink differential IK turns a proportional Cartesian step into joint-position deltas for
the JOINT_POSITION controller (see :class:`_JointIK` for how the controller's delta semantics are
compensated), so the robots' action spaces differ (Sawyer 8-D, UR5e 7-D).

The expert reads the cube position from the simulator (it is privileged); the policies trained on
its demonstrations see only the robot's proprioception and the task id.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ArmJoints", "ExpertParams", "LiftExpert", "PHASES", "ROBOT_PARAMS", "arm_joints", "joint_speed_per_action"]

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
    pos_gain: float = 5.0
    """Joint mode: commanded gripper speed per metre of position error (1/s); saturating joints
    scale the whole motion down, so the far approach runs at the arm's top speed."""
    ori_gain: float = 5.0
    """Joint mode: commanded angular speed per radian of orientation error (1/s)."""
    posture_cost: float = 1e-2
    """Joint mode: weight of the pull towards the start configuration (null space of 7-DoF arms)."""
    ik_damping: float = 1e-3
    """Joint mode: Levenberg-Marquardt damping of the IK step (keeps it finite near singularities)."""
    robotiq_open: float = -0.6
    """Joint mode, robosuite's Robotiq 85 model with undamped fingers: robosuite gripper command
    level (-1 fully open, 1 closed) at which the gripper is held open instead of fully open. The
    model's six finger joints have no damping and no armature; fully open (fingers on their joint
    limits, coupling tendons at their range) or half open (the reset state), the linkage can start
    a growing ~100 Hz finger oscillation under the compliant JOINT_POSITION arm, which flings the
    cube or ends in a MuJoCo state reset (arm at qpos0, gripper near y = 0.37 m). At -0.6 it does
    not (0 of 54 resets vs 4 fully open, 60 idle steps). The pads stay 10.6 cm apart (12.5 fully
    open) for the 4 cm cube. Not applied once the model's finger joints have damping or armature
    (see :func:`_undamped_robotiq85`), so demonstrations then use plain -1 / +1 commands; the
    gripper action is 0 (hold) while the gripper rests at this level."""


#: Per robot, the :class:`ExpertParams` that differ from the defaults. Jaco under OSC: at gain 10 the
#: cube slips out of its three-finger hand as the lift starts at the corner tasks (task 0: 2/5 lifts);
#: at gain 5 (half the speed) it holds (tasks 0, 1, 3: 15/15 measured). Joint control ignores the gain.
ROBOT_PARAMS: dict[str, dict] = {"Jaco": {"gain": 5.0}}


class LiftExpert:
    """A finite-state scripted expert for one episode at a time (call :meth:`reset` first)."""

    def __init__(self, env, params: ExpertParams | None = None):
        self.env = env
        self.p = params or ExpertParams(**ROBOT_PARAMS.get(env._xrobot_spec.robot, {}))
        self.controller = env._xrobot_spec.controller
        self._ik = None
        self._open_level = None
        if self.controller == "joint":
            self._ik = _JointIK(env, self.p)
            gripper = env.robots[0].gripper["right"]
            if _undamped_robotiq85(env, gripper):
                self._gripper, self._open_level = gripper, self.p.robotiq_open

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
            arm = self._ik.joint_action(target)
            if grip == OPEN and self._open_level is not None:
                # robosuite's gripper command is incremental (sign only): stop at the open level
                grip = OPEN if self._gripper.current_action[0] > self._open_level + 1e-6 else 0.0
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
    """Joint-position deltas that move the gripper towards a Cartesian target, keeping the orientation
    it had at the start of the episode.

    robosuite's JOINT_POSITION controller sets its goal to the *measured* joint positions plus the
    action times ``output_max``, and tracks it with a mass-scaled PD (kp, kd = 2 sqrt(kp)) for one
    control period. The goal is forgotten at the next step, so an action is in effect a joint
    *velocity* command: holding action ``a`` settles (in 2-3 steps) at

        qdot = a * output_max * kp / (kd + kp * T / 2)          (0.16 rad/s at a = 1, kp = 50, T = 0.05 s)

    i.e. the joints move only about 16 % of the commanded delta per step. Each step this class

    * reads the arm's measured joint positions (closing the loop on the real state; the other joints
      of the model, gripper and cube, are pinned to in-range values so that they cannot trigger
      mink's joint-limit handling),
    * asks for a Cartesian step of ``pos_gain * T`` times the position error and an orientation step
      of ``ori_gain * T`` times the orientation error (both well below the deadbeat gain of 1, which
      the controller's 2-step lag would turn into an oscillation),
    * solves one mink differential-IK step for it over the control period ``T``, with joint limits,
      light Levenberg-Marquardt damping (singularities) and a weak posture task towards the start
      configuration (the null space of 7-DoF arms),
    * converts the joint velocity into the action by the velocity model above, and scales the whole
      vector down uniformly when a joint would exceed the controller's range: clipping each joint on
      its own changes the direction of the motion and tilts and twists the gripper (up to 0.19 rad
      on UR5e with per-joint clipping and a deadbeat step; 0.02 rad this way).

    The speed limit is the controller's: at ``a = 1`` every joint moves at most ~0.16 rad/s, so a
    joint-space demonstration takes ~110 steps where OSC takes ~60; only a stiffer ``kp`` or a larger
    ``output_max`` in the controller configuration would shorten it.
    """

    def __init__(self, env, params: ExpertParams):
        import mink

        self.env = env
        self.p = params
        model = env.sim.model._model
        arm = arm_joints(env)
        self.qpos_idx, self.dof_idx, self.dt = arm.qpos_idx, arm.dof_idx, arm.dt
        self.vel_per_action, self.q_fixed = arm.vel_per_action, arm.q_fixed
        self.config = mink.Configuration(model, self.q_fixed)
        self.site = "gripper0_right_grip_site"
        self.task = mink.FrameTask(self.site, "site", position_cost=1.0, orientation_cost=1.0)
        posture_cost = np.zeros(model.nv)
        posture_cost[self.dof_idx] = params.posture_cost
        self.posture = mink.PostureTask(model, cost=posture_cost)
        self.limits = [mink.ConfigurationLimit(model)]
        self.mink = mink

    def _update(self) -> None:
        q = self.q_fixed.copy()
        q[self.qpos_idx] = self.env.sim.data.qpos[self.qpos_idx]
        self.config.update(q)

    def reset(self) -> None:
        self._update()
        self.rotation = self.config.get_transform_frame_to_world(self.site, "site").rotation()
        self.posture.set_target(self.config.q)

    def joint_action(self, target_pos: np.ndarray) -> np.ndarray:
        mink, p = self.mink, self.p
        self._update()
        pose = self.config.get_transform_frame_to_world(self.site, "site")
        step = p.pos_gain * self.dt * (np.asarray(target_pos) - pose.translation())
        rot_err = (pose.rotation().inverse() @ self.rotation).log()  # body frame, rad
        rotation = pose.rotation() @ mink.SO3.exp(p.ori_gain * self.dt * rot_err)
        self.task.set_target(mink.SE3.from_rotation_and_translation(rotation, pose.translation() + step))
        vel = mink.solve_ik(self.config, [self.task, self.posture], dt=self.dt, solver="quadprog",
                            damping=p.ik_damping, limits=self.limits)
        action = vel[self.dof_idx] / self.vel_per_action
        peak = np.max(np.abs(action))
        return action / peak if peak > 1.0 else action


@dataclass(frozen=True)
class ArmJoints:
    """Where one robot's arm sits in its env's MuJoCo model, for joint-space IK on it."""

    qpos_idx: np.ndarray
    """The arm joints' indices into ``qpos``."""
    dof_idx: np.ndarray
    """The arm joints' indices into ``qvel`` (the IK's velocity vector)."""
    dt: float
    """The controller's period (s)."""
    vel_per_action: np.ndarray
    """Per arm joint, the settled speed a JOINT_POSITION action of 1 holds (:func:`joint_speed_per_action`)."""
    q_fixed: np.ndarray
    """A full ``qpos`` with every limited joint clipped into its range: the values the other joints
    (gripper, cube) are pinned to, since the grip site depends on the arm only and an out-of-range
    joint would trigger mink's joint-limit handling."""


def arm_joints(env) -> ArmJoints:
    """The arm of ``env``'s robot (robosuite single-arm env, controller ``right``)."""
    import mujoco

    model = env.sim.model._model
    robot = env.robots[0]
    joints = [model.joint(j).id for j in robot.robot_model.joints]
    ctrl = robot.part_controllers["right"]
    q = model.qpos0.copy()
    for j in range(model.njnt):
        if model.jnt_limited[j] and model.jnt_type[j] in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
            a = model.jnt_qposadr[j]
            q[a] = np.clip(q[a], *model.jnt_range[j])
    return ArmJoints(qpos_idx=np.array([model.jnt_qposadr[j] for j in joints]),
                     dof_idx=np.array([model.jnt_dofadr[j] for j in joints]),
                     dt=1.0 / float(ctrl.control_freq), vel_per_action=joint_speed_per_action(ctrl), q_fixed=q)


def joint_speed_per_action(ctrl) -> np.ndarray:
    """Per joint, the settled joint speed (rad/s) that a JOINT_POSITION action of 1 holds, for
    robosuite controller ``ctrl``: ``output_max kp / (kd + kp T / 2)`` (see :class:`_JointIK`)."""
    dt = 1.0 / float(ctrl.control_freq)
    kp, kd = np.asarray(ctrl.kp, float), np.asarray(ctrl.kd, float)
    return np.abs(ctrl.output_max) * kp / (kd + kp * dt / 2.0)


def _undamped_robotiq85(env, gripper) -> bool:
    """Whether ``gripper`` is robosuite 1.5.2's Robotiq 85 with all finger joints undamped and
    without armature (the model whose open linkage goes unstable in joint mode).

    Measured on UR5e (properly compiled models, fingers fully open): a finger joint damping of 0.1
    removes the instability (180/180 joint-mode and 180/180 OSC episodes, no finger oscillation at
    all); an armature of 1e-3 kg m^2 compiled into the model does not help: it makes every grasp
    slip (0/15 joint, 0/15 OSC)."""
    if not type(gripper).__name__.startswith("Robotiq85"):
        return False
    model = env.sim.model._model
    dofs = [model.jnt_dofadr[model.joint(j).id] for j in gripper.joints]
    return bool(np.all(model.dof_armature[dofs] == 0) and np.all(model.dof_damping[dofs] == 0))
