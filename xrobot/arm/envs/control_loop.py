"""The arm's control loop, compiled: robosuite's controllers at the physics' pace.

A robosuite control step runs 25 physics substeps (20 Hz control, 2 ms timestep) and calls the
robot's controllers on every one of them. The arm's torques must be recomputed every substep (they
depend on the state), but robosuite spends more time around that computation than in the physics:
it looks sites up by name, rebuilds the action limits three times per substep to check the action's
length, asks MuJoCo for each Jacobian twice, reruns the gripper controller (whose output only
changes at a policy step), updates every observable (which :class:`xrobot.arm.envs.lift.XLift`
recomputes after the step anyway) and runs some forty small numpy operations. Its OSC inverts the
operational-space inertia with three SVD pseudo-inverses per substep, a large share of a Sawyer
substep's physics by themselves.

:class:`Substeps` runs the same control laws, with the same gains, goals, limits and clipping, as
compiled numba functions:

* OSC (robosuite's ``OperationalSpaceController``: fixed impedance, delta input in the base frame,
  position and orientation uncoupled, nullspace posture torques towards the initial joints): the
  inverses of the arm's mass matrix and of ``J M^-1 J^T`` (full, positional, rotational) by
  Cholesky factorisation, where robosuite takes SVD pseudo-inverses with a relative cut-off of
  1e-15. For the positive definite matrices these are away from singular arm poses, both give the
  inverse, up to rounding; a matrix Cholesky cannot factor gets robosuite's pseudo-inverse. Its
  goal (position only, goal update mode "achieved") is robosuite's ``set_goal`` arithmetic.
* JOINT_POSITION (fixed impedance): ``M (kp (goal - q) - kd qdot) + bias``, its goal set by
  robosuite's own ``set_goal``.

The controller state behind a goal is always the current one (robosuite reuses, at the first step
after a reset, the update it made while building the controller, before the gripper and the cube
were placed). The gripper's controls come from robosuite's GRIP controller, once per control step
(its output does not change between policy steps). The 24 substeps after the policy substep run
as one compiled loop that calls MuJoCo's own library (``mj_step1``, the controller, ``mj_step2``),
so Python is entered once per control step. Results differ from robosuite's loop in the last bits
(summation order, Cholesky instead of SVD), which a contact-rich trajectory amplifies: model
version 3 (``xrobot.arm.envs.robots.MODEL_VERSION``). ``tests/test_envs_physics.py`` checks the
compiled torques against robosuite's controllers on the same states.

It serves the controller configurations xrobot builds: one fixed-base arm with one of those two
controllers (no interpolator) and a GRIP gripper; :meth:`Substeps.for_env` returns None for anything
else, which then runs robosuite's own loop (every robot and controller xrobot supports gets the
compiled one, which the tests check).
"""

from __future__ import annotations

import ctypes
import glob
import os

import mujoco
import numba
import numpy as np

__all__ = ["Substeps", "NULLSPACE_KP"]

#: robosuite's ``nullspace_torques`` gain (joint_kp), critically damped.
NULLSPACE_KP = 10.0


# ---- compiled linear algebra ------------------------------------------------------------
@numba.njit(cache=True)
def _spd_inverse(a, out):
    """``out = a^-1`` for a symmetric positive definite ``a`` (Cholesky); False where ``a`` is not
    (numerically) positive definite."""
    n = a.shape[0]
    low = np.zeros((n, n))
    for j in range(n):
        s = a[j, j]
        for k in range(j):
            s -= low[j, k] * low[j, k]
        if not s > 0.0:  # also false for NaN
            return False
        low[j, j] = np.sqrt(s)
        for i in range(j + 1, n):
            s = a[i, j]
            for k in range(j):
                s -= low[i, k] * low[j, k]
            low[i, j] = s / low[j, j]
    inv_low = np.zeros((n, n))
    for i in range(n):
        inv_low[i, i] = 1.0 / low[i, i]
        for j in range(i):
            s = 0.0
            for k in range(j, i):
                s -= low[i, k] * inv_low[k, j]
            inv_low[i, j] = s / low[i, i]
    for i in range(n):
        for j in range(i, n):
            s = 0.0
            for k in range(j, n):
                s += inv_low[k, i] * inv_low[k, j]
            out[i, j] = s
            out[j, i] = s
    return True


@numba.njit(cache=True)
def _inverse(a):
    """The inverse of a symmetric positive semi-definite matrix: Cholesky where it factors,
    robosuite's choice (an SVD pseudo-inverse, relative cut-off 1e-15) where it does not."""
    out = np.empty_like(a)
    if _spd_inverse(a, out):
        return out
    return np.linalg.pinv(np.ascontiguousarray(a), 1e-15)


@numba.njit(cache=True)
def _matmul(a, b):
    n, k = a.shape
    m = b.shape[1]
    out = np.zeros((n, m))
    for i in range(n):
        for j in range(m):
            s = 0.0
            for p in range(k):
                s += a[i, p] * b[p, j]
            out[i, j] = s
    return out


@numba.njit(cache=True)
def _matvec(a, x):
    n, k = a.shape
    out = np.zeros(n)
    for i in range(n):
        s = 0.0
        for p in range(k):
            s += a[i, p] * x[p]
        out[i] = s
    return out


@numba.njit(cache=True)
def _matvec_transposed(a, x):
    """``a.T @ x``."""
    k, n = a.shape
    out = np.zeros(n)
    for p in range(k):
        for i in range(n):
            out[i] += a[p, i] * x[p]
    return out


# ---- the controllers ----------------------------------------------------------------------
@numba.njit(cache=True)
def _arm_state(site_xpos, site_xmat, qpos, qvel, mass_full, jacp, jacr, ref_id, q0, v0,
               ref_pos, ref_ori_mat, ref_vel, jac, mass, joint_pos, joint_vel):
    """What robosuite's ``Controller.update`` reads: the grip site's pose and velocity, its
    Jacobian over the arm's joints, the arm's block of the mass matrix, the arm's joints."""
    n = joint_pos.shape[0]
    ref_pos[:] = site_xpos[ref_id]
    ref_ori_mat[:, :] = site_xmat[ref_id].reshape((3, 3))
    ref_vel[:3] = _matvec(jacp, qvel)
    ref_vel[3:] = _matvec(jacr, qvel)
    jac[:3, :] = jacp[:, v0:v0 + n]
    jac[3:, :] = jacr[:, v0:v0 + n]
    mass[:, :] = mass_full[v0:v0 + n, v0:v0 + n]
    joint_pos[:] = qpos[q0:q0 + n]
    joint_vel[:] = qvel[v0:v0 + n]


@numba.njit(cache=True)
def _osc_torques(origin_pos, origin_ori, goal_pos, goal_ori, ref_pos, ref_ori_mat, ref_vel, base_vel,
                 kp, kd, jac, mass, bias, initial_joint, joint_pos, joint_vel):
    """robosuite's ``OperationalSpaceController.run_controller`` (base frame, uncoupled, no
    interpolator) and its ``nullspace_torques``."""
    n = joint_pos.shape[0]
    desired_pos = origin_pos + _matvec(origin_ori, goal_pos)
    desired_ori = _matmul(origin_ori, goal_ori)
    # robosuite's orientation_error(desired, current): half the sum of the columns' cross products
    error = np.zeros(6)
    error[:3] = desired_pos - ref_pos
    for c in range(3):
        rc, rd = ref_ori_mat[:, c], desired_ori[:, c]
        error[3] += 0.5 * (rc[1] * rd[2] - rc[2] * rd[1])
        error[4] += 0.5 * (rc[2] * rd[0] - rc[0] * rd[2])
        error[5] += 0.5 * (rc[0] * rd[1] - rc[1] * rd[0])
    wrench = kp * error - kd * (ref_vel - base_vel)
    mass_inv = _inverse(mass)
    jac_minv = _matmul(jac, mass_inv)                      # J M^-1        (6 x n)
    lambda_full_inv = _matmul(jac_minv, jac.T.copy())      # J M^-1 J^T    (6 x 6)
    lambda_full = _inverse(lambda_full_inv)
    lambda_pos = _inverse(np.ascontiguousarray(lambda_full_inv[:3, :3]))
    lambda_ori = _inverse(np.ascontiguousarray(lambda_full_inv[3:, 3:]))
    decoupled = np.zeros(6)
    decoupled[:3] = _matvec(lambda_pos, wrench[:3])
    decoupled[3:] = _matvec(lambda_ori, wrench[3:])
    torques = _matvec_transposed(jac, decoupled) + bias
    # nullspace: N = I - Jbar J, Jbar = M^-1 J^T lambda_full; torques += N^T M (kp dq - kv qdot)
    jbar = _matmul(jac_minv.T.copy(), lambda_full)         # (n x 6)
    nullspace = -_matmul(jbar, jac)
    for i in range(n):
        nullspace[i, i] += 1.0
    kv = np.sqrt(NULLSPACE_KP) * 2.0
    pose_torques = _matvec(mass, NULLSPACE_KP * (initial_joint - joint_pos) - kv * joint_vel)
    torques += _matvec_transposed(nullspace, pose_torques)
    return torques


@numba.njit(cache=True)
def _osc_goal(origin_pos, origin_ori, ref_pos, ref_ori_mat, delta, goal_pos, goal_ori):
    """robosuite's ``OperationalSpaceController.set_goal`` for position-only control, goal update
    mode "achieved", input in the base frame: the goal is the grip site's current pose in the
    arm's base frame, moved by the (scaled) delta; the orientation held is the current one."""
    rot_t = origin_ori.T.copy()
    goal_pos[:] = _matvec(rot_t, ref_pos) - _matvec(rot_t, origin_pos) + delta
    goal_ori[:, :] = _matmul(rot_t, ref_ori_mat)


@numba.njit(cache=True)
def _joint_position_torques(goal_qpos, joint_pos, joint_vel, kp, kd, mass, bias, compensate):
    """robosuite's ``JointPositionController.run_controller`` (no interpolator)."""
    desired = kp * (goal_qpos - joint_pos) - kd * joint_vel
    if compensate:
        return _matvec(mass, desired) + bias
    return desired


@numba.njit(cache=True)
def _clip_into(ctrl, a0, values, low, high):
    """``ctrl[a0:a0 + n] = np.clip(values, low, high)``."""
    for i in range(values.shape[0]):
        x = values[i]
        if x < low[i]:
            x = low[i]
        elif x > high[i]:
            x = high[i]
        ctrl[a0 + i] = x


@numba.njit(cache=True)
def _osc_substep(site_xpos, site_xmat, qpos, qvel, qfrc_bias, mass_full, jacp, jacr, ref_id, center_id,
                 q0, v0, ref_pos, ref_ori_mat, ref_vel, jac, mass, joint_pos, joint_vel,
                 base_vel, goal_pos, goal_ori, kp, kd, initial_joint, ctrl, a0, ctrl_low, ctrl_high):
    _arm_state(site_xpos, site_xmat, qpos, qvel, mass_full, jacp, jacr, ref_id, q0, v0,
               ref_pos, ref_ori_mat, ref_vel, jac, mass, joint_pos, joint_vel)
    n = joint_pos.shape[0]
    origin_ori = np.ascontiguousarray(site_xmat[center_id].reshape((3, 3)))
    torques = _osc_torques(site_xpos[center_id], origin_ori, goal_pos, goal_ori, ref_pos, ref_ori_mat, ref_vel,
                           base_vel, kp, kd, jac, mass, qfrc_bias[v0:v0 + n], initial_joint, joint_pos, joint_vel)
    _clip_into(ctrl, a0, torques, ctrl_low, ctrl_high)
    return torques


@numba.njit(cache=True)
def _joint_position_substep(site_xpos, site_xmat, qpos, qvel, qfrc_bias, mass_full, jacp, jacr, ref_id, q0, v0,
                            ref_pos, ref_ori_mat, ref_vel, jac, mass, joint_pos, joint_vel,
                            goal_qpos, kp, kd, compensate, ctrl, a0, ctrl_low, ctrl_high):
    _arm_state(site_xpos, site_xmat, qpos, qvel, mass_full, jacp, jacr, ref_id, q0, v0,
               ref_pos, ref_ori_mat, ref_vel, jac, mass, joint_pos, joint_vel)
    n = joint_pos.shape[0]
    torques = _joint_position_torques(goal_qpos, joint_pos, joint_vel, kp, kd, mass, qfrc_bias[v0:v0 + n],
                                      compensate)
    _clip_into(ctrl, a0, torques, ctrl_low, ctrl_high)
    return torques


@numba.njit(cache=True)
def _base_velocity(center_jacp, center_jacr, qvel, base_vel):
    base_vel[:3] = _matvec(center_jacp, qvel)
    base_vel[3:] = _matvec(center_jacr, qvel)


@numba.njit(cache=True)
def _osc_substeps(step1, step2, jac_site, full_m, model, data, substeps, qM, base_static, center_jacp,
                  center_jacr, site_xpos, site_xmat, qpos, qvel, qfrc_bias, mass_full, jacp, jacr, ref_id,
                  center_id, q0, v0, ref_pos, ref_ori_mat, ref_vel, jac, mass, joint_pos, joint_vel, base_vel,
                  goal_pos, goal_ori, kp, kd, initial_joint, ctrl, a0, ctrl_low, ctrl_high):
    """The substeps after the policy substep, MuJoCo's ``mj_step1``, the OSC and ``mj_step2`` in a
    loop, without a return to Python in between."""
    torques = np.zeros(joint_pos.shape[0])
    for _ in range(substeps):
        step1(model, data)
        jac_site(model, data, jacp.ctypes.data, jacr.ctypes.data, ref_id)
        if not base_static:
            jac_site(model, data, center_jacp.ctypes.data, center_jacr.ctypes.data, center_id)
            _base_velocity(center_jacp, center_jacr, qvel, base_vel)
        full_m(model, mass_full.ctypes.data, qM.ctypes.data)
        torques = _osc_substep(site_xpos, site_xmat, qpos, qvel, qfrc_bias, mass_full, jacp, jacr, ref_id,
                               center_id, q0, v0, ref_pos, ref_ori_mat, ref_vel, jac, mass, joint_pos, joint_vel,
                               base_vel, goal_pos, goal_ori, kp, kd, initial_joint, ctrl, a0, ctrl_low, ctrl_high)
        step2(model, data)
    return torques


@numba.njit(cache=True)
def _joint_position_substeps(step1, step2, jac_site, full_m, model, data, substeps, qM, site_xpos, site_xmat,
                             qpos, qvel, qfrc_bias, mass_full, jacp, jacr, ref_id, q0, v0, ref_pos, ref_ori_mat,
                             ref_vel, jac, mass, joint_pos, joint_vel, goal_qpos, kp, kd, compensate, ctrl, a0,
                             ctrl_low, ctrl_high):
    """As :func:`_osc_substeps`, for the joint-position controller."""
    torques = np.zeros(joint_pos.shape[0])
    for _ in range(substeps):
        step1(model, data)
        jac_site(model, data, jacp.ctypes.data, jacr.ctypes.data, ref_id)
        full_m(model, mass_full.ctypes.data, qM.ctypes.data)
        torques = _joint_position_substep(site_xpos, site_xmat, qpos, qvel, qfrc_bias, mass_full, jacp, jacr,
                                          ref_id, q0, v0, ref_pos, ref_ori_mat, ref_vel, jac, mass, joint_pos,
                                          joint_vel, goal_qpos, kp, kd, compensate, ctrl, a0, ctrl_low, ctrl_high)
        step2(model, data)
    return torques


_MUJOCO_CALLS: tuple | None | bool = False


def _mujoco_calls() -> tuple | None:
    """MuJoCo's ``mj_step1``, ``mj_step2``, ``mj_jacSite`` and ``mj_fullM`` as ctypes functions that
    compiled code can call, from the library the ``mujoco`` bindings loaded (so the same
    simulator, warning counters included); None where that library is not found, and the
    substeps then return to Python between MuJoCo's calls. Called this way, a MuJoCo fatal error
    (which the bindings turn into a Python exception) ends the process."""
    global _MUJOCO_CALLS
    if _MUJOCO_CALLS is False:
        found = sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), f"libmujoco.so.{mujoco.__version__}")))
        _MUJOCO_CALLS = None
        if found:
            lib, ptr = ctypes.CDLL(found[0]), ctypes.c_uint64
            _MUJOCO_CALLS = (ctypes.CFUNCTYPE(None, ptr, ptr)(("mj_step1", lib)),
                             ctypes.CFUNCTYPE(None, ptr, ptr)(("mj_step2", lib)),
                             ctypes.CFUNCTYPE(None, ptr, ptr, ptr, ptr, ctypes.c_int)(("mj_jacSite", lib)),
                             ctypes.CFUNCTYPE(None, ptr, ptr, ptr)(("mj_fullM", lib)))
    return _MUJOCO_CALLS


def _as_slice(indexes) -> slice | None:
    """``indexes`` as the slice it spans, if it is a contiguous increasing range."""
    idx = [int(i) for i in indexes]
    if idx and idx == list(range(idx[0], idx[0] + len(idx))):
        return slice(idx[0], idx[0] + len(idx))
    return None


def _static_body(model: mujoco.MjModel, body: int) -> bool:
    """Whether ``body`` is welded to the world: no joint on the way up and no mocap."""
    while body > 0:
        if model.body_jntnum[body] or model.body_mocapid[body] >= 0:
            return False
        body = model.body_parentid[body]
    return True


class Substeps:
    """One single-arm robot's control loop (see the module docstring)."""

    @classmethod
    def for_env(cls, env) -> "Substeps | None":
        """The compiled loop for ``env``, or None where its robot or controllers are not the
        configurations reproduced here."""
        from robosuite.controllers.composite.composite_controller import CompositeController
        from robosuite.controllers.parts.arm.osc import OperationalSpaceController
        from robosuite.controllers.parts.generic.joint_pos import JointPositionController
        from robosuite.controllers.parts.gripper.simple_grip import SimpleGripController
        from robosuite.environments.robot_env import RobotEnv
        from robosuite.robots.fixed_base_robot import FixedBaseRobot

        if len(env.robots) != 1 or not env.lite_physics or type(env)._pre_action is not RobotEnv._pre_action:
            return None
        robot = env.robots[0]
        composite = robot.composite_controller
        if type(robot) is not FixedBaseRobot or type(composite) is not CompositeController or len(robot.arms) != 1:
            return None
        arm = robot.arms[0]
        gripper_part = f"{arm}_gripper"
        parts = composite.part_controllers
        if list(parts) != [arm, gripper_part] or not all(robot._enabled_parts.get(p, False) for p in parts):
            return None
        arm_ctrl, grip_ctrl = parts[arm], parts[gripper_part]
        if type(grip_ctrl) is not SimpleGripController or grip_ctrl.interpolator is not None:
            return None
        if type(arm_ctrl) is OperationalSpaceController:
            if not (arm_ctrl.impedance_mode == "fixed" and arm_ctrl.input_ref_frame == "base"
                    and arm_ctrl.interpolator_pos is None and arm_ctrl.interpolator_ori is None
                    and arm_ctrl.uncoupling):
                return None
        elif type(arm_ctrl) is JointPositionController:
            if not (arm_ctrl.impedance_mode == "fixed" and arm_ctrl.interpolator is None
                    and arm_ctrl.input_type == "delta"):
                return None
        else:
            return None
        if not (arm_ctrl.lite_physics and arm_ctrl.num_ref_sites == 1):
            return None
        qpos, qvel = _as_slice(arm_ctrl.qpos_index), _as_slice(arm_ctrl.qvel_index)
        actuators = _as_slice(robot._ref_actuators_indexes_dict[arm])
        if qpos is None or qvel is None or actuators is None:
            return None
        return cls(env, robot, arm, gripper_part, qpos, qvel, actuators)

    def __init__(self, env, robot, arm: str, gripper_part: str, qpos: slice, qvel: slice, actuators: slice):
        from robosuite.controllers.parts.arm.osc import OperationalSpaceController

        self.env, self.robot = env, robot
        self.composite = robot.composite_controller
        self.controller = self.composite.part_controllers[arm]
        self.gripper = self.composite.part_controllers[gripper_part]
        self.is_osc = type(self.controller) is OperationalSpaceController
        m, d = env.sim.model._model, env.sim.data._data
        self.model, self.data = m, d
        c = self.controller
        n, nv = qvel.stop - qvel.start, m.nv
        self.q0, self.v0, self.a0 = qpos.start, qvel.start, actuators.start
        self.ctrl_low = np.array(m.actuator_ctrlrange[actuators, 0])
        self.ctrl_high = np.array(m.actuator_ctrlrange[actuators, 1])
        self.gripper_actuators = robot._ref_actuators_indexes_dict[gripper_part]
        self.gripper_low = np.array(m.actuator_ctrlrange[self.gripper_actuators, 0])
        self.gripper_high = np.array(m.actuator_ctrlrange[self.gripper_actuators, 1])
        self.ref_id = env.sim.model.site_name2id(c.ref_name)
        # the controller's origin: robosuite's CompositeController.get_controller_base_pose site
        self.center_id = env.sim.model.site_name2id(f"{c.naming_prefix}{c.part_name}_center")
        # a base welded to the world has zero velocity; otherwise its Jacobian is asked for
        self.base_static = _static_body(m, int(m.site_bodyid[self.center_id]))
        self.jacp, self.jacr = np.zeros((3, nv)), np.zeros((3, nv))
        self.center_jacp, self.center_jacr = np.zeros((3, nv)), np.zeros((3, nv))
        self.base_vel = np.zeros(6)
        self.mass_full = np.zeros((nv, nv))
        self.ref_pos, self.ref_ori_mat, self.ref_vel = np.zeros(3), np.zeros((3, 3)), np.zeros(6)
        self.jac, self.mass = np.zeros((6, n)), np.zeros((n, n))
        self.joint_pos, self.joint_vel = np.zeros(n), np.zeros(n)
        self.torques = None
        self.arm_dim = c.control_dim
        self.gripper_model = robot.gripper[arm]
        # robosuite's set_goal, compiled, for the OSC xrobot builds (OSC_POSITION); any other
        # goal semantics are left to robosuite's own set_goal
        self.compiled_goal = (self.is_osc and not c.use_ori and c._goal_update_mode == "achieved"
                              and c.position_limits is None and c.orientation_limits is None)
        self.history = _PolicyStepHistory(robot, arm, m)

    # ---- per substep -----------------------------------------------------------------------
    def _mujoco_derivatives(self) -> None:
        """The grip site's Jacobians (one call fills both halves; robosuite makes two) and the
        dense mass matrix, from the state ``mj_step1`` has just computed."""
        m, d = self.model, self.data
        mujoco.mj_jacSite(m, d, self.jacp, self.jacr, self.ref_id)
        if self.is_osc and not self.base_static:
            mujoco.mj_jacSite(m, d, self.center_jacp, self.center_jacr, self.center_id)
            _base_velocity(self.center_jacp, self.center_jacr, d.qvel, self.base_vel)
        mujoco.mj_fullM(m, self.mass_full, d.qM)

    def policy_substep(self, action: np.ndarray) -> None:
        """The first substep of a control step (between ``mj_step1`` and ``mj_step2``), where the
        action sets the goals: robosuite's ``robot.control(action, policy_step=True)``, the arm's
        part compiled (an OSC's goal too), the gripper's robosuite's own."""
        c, d = self.controller, self.data
        self._mujoco_derivatives()
        _arm_state(d.site_xpos, d.site_xmat, d.qpos, d.qvel, self.mass_full, self.jacp, self.jacr, self.ref_id,
                   self.q0, self.v0, self.ref_pos, self.ref_ori_mat, self.ref_vel, self.jac, self.mass,
                   self.joint_pos, self.joint_vel)
        self._store_state(c)
        arm_action, gripper_action = action[:self.arm_dim], action[self.arm_dim:]
        if self.compiled_goal:
            if c.goal_pos is None or c.goal_ori is None:  # robosuite allocates them at its first set_goal
                c.goal_pos, c.goal_ori = np.zeros(3), np.zeros((3, 3))
            _osc_goal(c.origin_pos, c.origin_ori, self.ref_pos, self.ref_ori_mat, c.scale_action(arm_action),
                      c.goal_pos, c.goal_ori)
        else:
            c.new_update = False  # the update is fresh: robosuite's set_goal uses it as it is
            c.set_goal(arm_action)
        # robosuite's CompositeController.set_goal for the gripper
        self.gripper.set_goal(self.gripper_model.format_action(gripper_action))
        self.torques = self._arm_torques(c)
        _clip_into(d.ctrl, self.a0, self.torques, self.ctrl_low, self.ctrl_high)
        d.ctrl[self.gripper_actuators] = np.clip(self.gripper.run_controller(), self.gripper_low, self.gripper_high)
        self.history.record(action, c)

    def _arm_torques(self, c) -> np.ndarray:
        d, n = self.data, len(self.joint_pos)
        bias = d.qfrc_bias[self.v0:self.v0 + n]
        if self.is_osc:
            origin_pos, origin_ori = d.site_xpos[self.center_id], d.site_xmat[self.center_id].reshape(3, 3)
            return _osc_torques(origin_pos, np.ascontiguousarray(origin_ori), c.goal_pos, c.goal_ori, self.ref_pos,
                                self.ref_ori_mat, self.ref_vel, self.base_vel, c.kp, c.kd, self.jac, self.mass,
                                bias, c.initial_joint, self.joint_pos, self.joint_vel)
        return _joint_position_torques(np.asarray(c.goal_qpos, dtype=np.float64), self.joint_pos, self.joint_vel,
                                       c.kp, c.kd, self.mass, bias, bool(c.use_torque_compensation))

    def substep(self) -> None:
        """A substep after the first, between ``mj_step1`` and ``mj_step2``. The gripper's
        controls stay as the policy substep wrote them: robosuite's GRIP controller computes the
        same numbers from the goal set there at every substep."""
        c, d = self.controller, self.data
        self._mujoco_derivatives()
        if self.is_osc:
            self.torques = _osc_substep(
                d.site_xpos, d.site_xmat, d.qpos, d.qvel, d.qfrc_bias, self.mass_full, self.jacp, self.jacr,
                self.ref_id, self.center_id, self.q0, self.v0, self.ref_pos, self.ref_ori_mat, self.ref_vel,
                self.jac, self.mass, self.joint_pos, self.joint_vel, self.base_vel, c.goal_pos, c.goal_ori,
                c.kp, c.kd, c.initial_joint, d.ctrl, self.a0, self.ctrl_low, self.ctrl_high)
        else:
            self.torques = _joint_position_substep(
                d.site_xpos, d.site_xmat, d.qpos, d.qvel, d.qfrc_bias, self.mass_full, self.jacp, self.jacr,
                self.ref_id, self.q0, self.v0, self.ref_pos, self.ref_ori_mat, self.ref_vel, self.jac, self.mass,
                self.joint_pos, self.joint_vel, np.asarray(c.goal_qpos, dtype=np.float64), c.kp, c.kd,
                bool(c.use_torque_compensation), d.ctrl, self.a0, self.ctrl_low, self.ctrl_high)

    def substeps(self, count: int) -> None:
        """``count`` substeps after the first (``mj_step1``, the controller, ``mj_step2`` each), in one
        compiled call where MuJoCo's library is at hand, one :meth:`substep` at a time otherwise."""
        calls = _mujoco_calls()
        if calls is None:
            for _ in range(count):
                mujoco.mj_step1(self.model, self.data)
                self.substep()
                mujoco.mj_step2(self.model, self.data)
            return
        c, d = self.controller, self.data
        pointers = (np.uint64(self.model._address), np.uint64(d._address), count, d.qM)
        if self.is_osc:
            self.torques = _osc_substeps(
                *calls, *pointers, self.base_static, self.center_jacp, self.center_jacr, d.site_xpos, d.site_xmat,
                d.qpos, d.qvel, d.qfrc_bias, self.mass_full, self.jacp, self.jacr, self.ref_id, self.center_id,
                self.q0, self.v0, self.ref_pos, self.ref_ori_mat, self.ref_vel, self.jac, self.mass, self.joint_pos,
                self.joint_vel, self.base_vel, c.goal_pos, c.goal_ori, c.kp, c.kd, c.initial_joint, d.ctrl, self.a0,
                self.ctrl_low, self.ctrl_high)
        else:
            self.torques = _joint_position_substeps(
                *calls, *pointers, d.site_xpos, d.site_xmat, d.qpos, d.qvel, d.qfrc_bias, self.mass_full, self.jacp,
                self.jacr, self.ref_id, self.q0, self.v0, self.ref_pos, self.ref_ori_mat, self.ref_vel, self.jac,
                self.mass, self.joint_pos, self.joint_vel, np.asarray(c.goal_qpos, dtype=np.float64), c.kp, c.kd,
                bool(c.use_torque_compensation), d.ctrl, self.a0, self.ctrl_low, self.ctrl_high)

    def _store_state(self, c) -> None:
        """The compiled update into the arm controller's own attributes, where robosuite's goal
        setting and anyone inspecting the controller read them."""
        d = self.data
        c.update_origin(np.array(d.site_xpos[self.center_id]), np.array(d.site_xmat[self.center_id].reshape(3, 3)))
        c.ref_pos[:] = self.ref_pos
        c.ref_ori_mat[:, :] = self.ref_ori_mat
        c.ref_pos_vel[:] = self.ref_vel[:3]
        c.ref_ori_vel[:] = self.ref_vel[3:]
        c.J_pos[:, :] = self.jac[:3]
        c.J_ori[:, :] = self.jac[3:]
        c.J_full[:, :] = self.jac
        c.joint_pos = self.joint_pos.copy()
        c.joint_vel = self.joint_vel.copy()
        c.mass_matrix = self.mass.copy()

    def finish(self) -> None:
        """After a control step's last substep: the arm controller holds the torques of that
        substep (and the update of the policy substep), and both controllers are flagged for a
        fresh update, as robosuite's ``run_controller`` leaves them."""
        self.controller.torques = self.torques
        self.controller.new_update = True
        self.gripper.new_update = True

    def restart_from_state(self) -> None:
        """After the simulation state was set from outside (a replay's
        ``sim.set_state_from_flattened``): the nullspace posture target becomes the current arm
        pose, as at a reset, where it is the start pose every stored episode begins with."""
        c = self.controller
        if self.is_osc:
            c.initial_joint = np.array(self.data.qpos[self.q0:self.q0 + len(self.joint_pos)])


class _PolicyStepHistory:
    """The history buffers robosuite's ``FixedBaseRobot.control`` updates at every policy step
    (recent joint positions, actions, end-effector forces, poses, velocities and accelerations),
    the same quantities computed with the sensor addresses looked up once. xrobot reads none of
    them; robosuite's energy and force-integral properties and some of its other tasks do."""

    def __init__(self, robot, arm: str, model: mujoco.MjModel):
        self.robot, self.arm = robot, arm
        sensors = robot.gripper[arm].important_sensors
        self.force = self._sensor_slice(model, robot.sim.model.sensor_name2id(sensors["force_ee"]))
        self.torque = self._sensor_slice(model, robot.sim.model.sensor_name2id(sensors["torque_ee"]))
        self.qpos_index = np.asarray(robot._ref_joint_pos_indexes)
        self.tenth = np.full(10, 0.1)  # robosuite's 10-sample moving average of the acceleration

    @staticmethod
    def _sensor_slice(model, sensor_id: int) -> slice:
        adr = int(model.sensor_adr[sensor_id])
        return slice(adr, adr + int(model.sensor_dim[sensor_id]))

    def record(self, action, controller) -> None:
        import robosuite.utils.transform_utils as T

        robot, arm, data = self.robot, self.arm, self.robot.sim.data._data
        robot.recent_qpos.push(data.qpos[self.qpos_index])
        robot.recent_actions.push(action)
        robot.recent_torques.push(robot.torques)
        robot.recent_ee_forcetorques[arm].push(np.concatenate((data.sensordata[self.force],
                                                               data.sensordata[self.torque])))
        robot.recent_ee_pose[arm].push(np.concatenate((controller.ref_pos, T.mat2quat(controller.ref_ori_mat))))
        velocity = np.concatenate((controller.ref_pos_vel, controller.ref_ori_vel))
        robot.recent_ee_vel[arm].push(velocity)
        robot.recent_ee_vel_buffer[arm].push(velocity)
        diffs = np.vstack([robot.recent_ee_acc[arm].current,
                           robot.control_freq * np.diff(robot.recent_ee_vel_buffer[arm].buf, axis=0)])
        robot.recent_ee_acc[arm].push(self.tenth @ diffs)
