"""The kinematics of kinematic retargeting: a shadow of the source robot kept in step with the
target robot, by mink IK on both robots' MuJoCo models (never stepped).

Per control step, from the target robot's flat state alone (:meth:`Retargeter.shadow_state`):

1. the target's joint angles (from their cos / sin, each on the turn its joint's range allows:
   :meth:`ArmModel.angles`) give its grip site's pose by forward kinematics;
2. the shadow's arm is placed by IK so that its grip site has that position, and the orientation
   the target's has with the two grip frames' constant offset ``B = R_t,home^T R_s,home`` (the
   source's grip frame carried rigidly by the target's hand: at the robots' home poses, both
   pointing down, the shadow is at its own home orientation). The first placement of an episode
   is the env's own solver of initial poses (:class:`xrobot.arm.envs.init_pose.ArmIK`: the
   source's home orientation, from its home configuration), so the shadow starts where the source
   robot's demos start; later ones start from where the source's last action moved the shadow
   and take the smallest joint motion to the target's pose, so the null space of a 7-DoF source
   is where its own policy moved it;
3. the shadow's joint velocities are the target's grip-site twist (``J_t qdot_t``, world frame)
   mapped through the shadow's damped pseudo-inverse Jacobian; its fingers are the target's
   opening (1 at the fingers' open rest pose, 0 holding the block, each robot calibrated on its own
   demos) on the source's fingers; the cube's blocks are copied (``gripper_to_cube_pos`` from the
   shadow's own grip site);
4. the source policy's action then moves the shadow by the JOINT_POSITION controller's velocity
   model (:func:`xrobot.arm.experts.joint_speed_per_action`: an action is in effect a joint
   velocity), and the target follows the shadow's new grip-site pose (the shadow's motion over the
   step, applied to the target's grip site, with the joint expert's orientation servo towards the
   grip's orientation at the episode's start: the source's demos hold their orientation, so a tilt
   left by the target's tracking must not reach the source policy) by one mink differential-IK step
   over the control period, as the joint expert follows its waypoints
   (:class:`xrobot.arm.experts._JointIK`: joint limits, light damping, a weak posture task towards
   the episode's start, the whole vector scaled down when a joint would exceed the controller's
   range) (:meth:`Retargeter.target_action`). The gripper command is copied.

Both robots' joint-position controllers filter a commanded joint velocity alike (the same mass-scaled
PD gains), so mapping the commanded motion, not the measured one, keeps the target's lag the
source's. A new episode is recognised by a jump of the target's joints that no control step makes
(:data:`NEW_EPISODE_JUMP`), or by :meth:`Retargeter.reset`.
"""

from __future__ import annotations

from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from xrobot.arm.envs.init_pose import ArmIK
from xrobot.arm.envs.spec import EEF_SITE
from xrobot.arm.experts import ExpertParams, arm_joints
from xrobot.data.layout import StateLayout
from xrobot.errors import XRobotError

__all__ = ["ArmModel", "GripperCalibration", "Retargeter", "NEW_EPISODE_JUMP", "SHADOW_KEYS"]

#: A change of some target joint (rad) between two calls that no control step makes: at most
#: ~0.16 rad/s x 0.05 s = 0.008 rad per step under JOINT_POSITION; episodes start at IK-sampled
#: poses tens of centimetres apart.
NEW_EPISODE_JUMP = 0.1
#: The state blocks the shadow builds (robosuite observation keys).
SHADOW_KEYS = ("robot0_joint_pos_cos", "robot0_joint_pos_sin", "robot0_joint_vel", "robot0_eef_pos",
               "robot0_eef_quat", "robot0_gripper_qpos", "robot0_gripper_qvel", "cube_pos", "cube_quat",
               "gripper_to_cube_pos")
#: The target state's blocks the retargeting reads.
TARGET_KEYS = ("robot0_joint_pos_cos", "robot0_joint_pos_sin", "robot0_joint_vel", "robot0_gripper_qpos",
               "robot0_gripper_qvel", "cube_pos", "cube_quat")
_PLACE_DT = 0.1  # ArmIK's integration step (a full Gauss-Newton step of the pose error per iteration)
_PLACE_POS_TOL, _PLACE_ROT_TOL, _PLACE_ITERS = 1e-4, 1e-3, 50
_JACOBIAN_DAMPING = 1e-4  # of the shadow's pseudo-inverse (m, rad): finite near singularities


class ArmModel:
    """One robot's arm on its Lift env's compiled MuJoCo model, for kinematics only: forward
    kinematics of the grip site and hand, site Jacobian, pose IK and one differential-IK step.
    Every joint but the arm's is pinned to an in-range value (the grip site depends on the arm
    only), as in the joint expert."""

    def __init__(self, env, params: ExpertParams | None = None):
        self.env = env  # kept: it owns the model
        self.p = params or ExpertParams()
        model = env.sim.model._model
        self.model = model
        robot = env.robots[0]
        self.robot = robot.name
        joints = [model.joint(j).id for j in robot.robot_model.joints]
        arm = arm_joints(env)
        self.qpos_idx, self.dof_idx, self.dt = arm.qpos_idx, arm.dof_idx, arm.dt
        self.vel_per_action, self.q_fixed = arm.vel_per_action, arm.q_fixed
        # [2, n]: the arm's joint limits; a joint MuJoCo marks unlimited (Kinova3's continuous
        # joints: limited=0, range 0 0) turns freely, not clipped to [0, 0]
        self.range = model.jnt_range[joints].T.copy()
        free = ~model.jnt_limited[joints].astype(bool)
        self.range[0, free], self.range[1, free] = -np.inf, np.inf
        self.home = np.asarray(robot.robot_model.init_qpos, dtype=np.float64).copy()
        self.config = mink.Configuration(model, self.q_fixed)
        self.site_id = model.site(EEF_SITE).id
        self.hand_id = model.body(robot.robot_model.eef_name["right"]).id  # robosuite's eef_quat body
        self.task = mink.FrameTask(EEF_SITE, "site", position_cost=1.0, orientation_cost=1.0)
        cost = np.zeros(model.nv)
        cost[self.dof_idx] = self.p.posture_cost
        self.posture = mink.PostureTask(model, cost=cost)
        self.limits = [mink.ConfigurationLimit(model)]
        # the env's own solver of initial poses: a shadow's first pose is one the source starts from
        self.start_ik = ArmIK(model, self.home, self.qpos_idx, EEF_SITE)

    @classmethod
    def build(cls, env_args: dict) -> "ArmModel":
        """From a robot's ``env_args`` (a checkpoint's ``meta["env_args"][robot]``): its Lift env,
        built without renderer and never stepped."""
        from xrobot.arm.envs.lift import make_env
        from xrobot.arm.envs.spec import EnvSpec

        spec = EnvSpec(**{**env_args["xrobot"], "render": False}).validate()
        if spec.controller != "joint":
            raise XRobotError(f"kinematic retargeting follows joint-position commands: --controller joint, "
                              f"got --controller {spec.controller}")
        return cls(make_env(spec))

    @property
    def n(self) -> int:
        return len(self.qpos_idx)

    def angles(self, cos: np.ndarray, sin: np.ndarray, near: np.ndarray | None = None) -> np.ndarray:
        """The arm's joint angles from their cos and sin (a state's ``robot0_joint_pos_cos`` /
        ``_sin``), each on the turn that lies in its joint's range and is nearest ``near`` (default
        the home pose). ``atan2`` alone gives (-pi, pi], but a joint's range can reach past pi
        (Jaco's second joint 0.82-5.46 rad, Panda's sixth up to 3.75): an angle read off the wrong
        turn is outside its limits, and the IK step that starts there cannot move the arm."""
        a = np.arctan2(np.asarray(sin, np.float64), np.asarray(cos, np.float64))
        ref = self.home if near is None else np.asarray(near, np.float64)
        a = a + 2 * np.pi * np.round((ref - a) / (2 * np.pi))  # the turn nearest ref
        lo, hi = self.range
        a = np.where(a < lo, a + 2 * np.pi, a)  # then into the range where the other turn is
        return np.where(a > hi, a - 2 * np.pi, a)

    def _full(self, q_arm: np.ndarray) -> np.ndarray:
        q = self.q_fixed.copy()
        q[self.qpos_idx] = q_arm
        return q

    def set(self, q_arm: np.ndarray) -> None:
        """Put the arm at joint angles ``q_arm`` (forward kinematics)."""
        self.config.update(self._full(np.asarray(q_arm, dtype=np.float64)))

    def arm_q(self) -> np.ndarray:
        return self.config.q[self.qpos_idx].copy()

    def site_pose(self) -> mink.SE3:
        return self.config.get_transform_frame_to_world(EEF_SITE, "site")

    def hand_quat_xyzw(self) -> np.ndarray:
        """robosuite's ``robot0_eef_quat``: the hand body's world orientation, x y z w."""
        w, x, y, z = self.config.data.xquat[self.hand_id]
        return np.array([x, y, z, w])

    def site_jacobian(self) -> np.ndarray:
        """``[6, n]``: the grip site's linear and angular velocity (world frame) per arm joint velocity."""
        jacp, jacr = np.zeros((3, self.model.nv)), np.zeros((3, self.model.nv))
        mujoco.mj_jacSite(self.model, self.config.data, jacp, jacr, self.site_id)
        return np.concatenate([jacp, jacr])[:, self.dof_idx]

    def place(self, target: mink.SE3, q_start: np.ndarray) -> tuple[np.ndarray, float]:
        """Arm joint angles that put the grip site at ``target``, by mink IK from ``q_start`` (damped
        least-squares steps: the smallest joint motion, so a redundant arm's null space stays where
        ``q_start`` has it); returns them and the position error left (m)."""
        self.task.set_target(target)
        self.set(q_start)
        for _ in range(_PLACE_ITERS):
            err = self.task.compute_error(self.config)
            if np.linalg.norm(err[:3]) < _PLACE_POS_TOL and np.linalg.norm(err[3:]) < _PLACE_ROT_TOL:
                break
            vel = mink.solve_ik(self.config, [self.task], dt=_PLACE_DT, solver="quadprog",
                                damping=self.p.ik_damping, limits=self.limits)
            q = self.config.q.copy()
            q[self.qpos_idx] += vel[self.dof_idx] * _PLACE_DT  # hinge joints: q + v dt
            self.set(q[self.qpos_idx])
        err = self.task.compute_error(self.config)
        return self.arm_q(), float(np.linalg.norm(err[:3]))

    def step_velocity(self, target: mink.SE3, posture: np.ndarray) -> np.ndarray:
        """The arm joint velocity of one mink differential-IK step that reaches ``target`` in one
        control period from the current configuration (:meth:`set`), as the joint expert's."""
        q_now = self.arm_q()
        self.task.set_target(target)
        self.posture.set_target(self._full(posture))
        self.set(q_now)
        vel = mink.solve_ik(self.config, [self.task, self.posture], dt=self.dt, solver="quadprog",
                            damping=self.p.ik_damping, limits=self.limits)
        return vel[self.dof_idx]

    def action_for(self, joint_velocity: np.ndarray) -> np.ndarray:
        """The controller action whose settled joint velocity is ``joint_velocity``, scaled down as a
        whole when a joint would exceed the controller's range (the joint expert's rule)."""
        action = np.asarray(joint_velocity) / self.vel_per_action
        peak = np.max(np.abs(action))
        return action / peak if peak > 1.0 else action

    def advance(self, q_arm: np.ndarray, action: np.ndarray) -> np.ndarray:
        """Where ``action`` (the arm part) moves the joints in one control period by the velocity
        model, stopped at the joint limits."""
        return np.clip(np.asarray(q_arm) + np.asarray(action) * self.vel_per_action * self.dt, *self.range)


@dataclass
class GripperCalibration:
    """A robot's finger joints at rest under the open command (``open``) and holding the block
    (``held``), from its own demos (:func:`xrobot.methods.shared_features.modeling_shared_features.gripper_rest_poses`)."""

    open: np.ndarray
    held: np.ndarray

    def __post_init__(self):
        self.open, self.held = np.asarray(self.open, np.float64), np.asarray(self.held, np.float64)
        if self.open.shape != self.held.shape or self.open.ndim != 1:
            raise XRobotError(f"gripper calibration: open and held poses of one shape, got {self.open.shape} "
                              f"and {self.held.shape}")
        self.travel = self.open - self.held
        self.moving = np.abs(self.travel) > 1e-6
        if not self.moving.any():
            raise XRobotError("gripper calibration: no finger joint moves between open and holding")

    def opening(self, qpos: np.ndarray, qvel: np.ndarray) -> tuple[float, float]:
        """The opening (1 open, 0 holding) and its rate, averaged over the moving finger joints."""
        m = self.moving
        return (float(np.mean((qpos[m] - self.held[m]) / self.travel[m])),
                float(np.mean(qvel[m] / self.travel[m])))

    def fingers(self, opening: float, rate: float) -> tuple[np.ndarray, np.ndarray]:
        """Finger joint positions and velocities at ``opening`` and its ``rate``."""
        return self.held + opening * self.travel, rate * self.travel


class Retargeter:
    """The source robot's shadow, kept in step with the target robot (see the module docstring).
    Stateful: one target state per control step, :meth:`shadow_state` then :meth:`target_action`."""

    def __init__(self, source: ArmModel, target: ArmModel, source_layout: StateLayout,
                 target_layout: StateLayout, source_gripper: GripperCalibration,
                 target_gripper: GripperCalibration):
        extra = [k for k in source_layout.keys if k not in SHADOW_KEYS]  # (a block it lacks: not built)
        if extra or [k for k in TARGET_KEYS if k not in target_layout.keys]:
            raise XRobotError(f"kinematic retargeting builds the source state {list(SHADOW_KEYS)} from a target "
                              f"state with {list(TARGET_KEYS)} (--cube-state full); got source blocks "
                              f"{list(source_layout.keys)}, target blocks {list(target_layout.keys)}")
        self.src, self.tgt = source, target
        self.src_layout, self.tgt_layout = source_layout, target_layout
        self.src_slices, self.tgt_slices = source_layout.slices(), target_layout.slices()
        self.src_gripper, self.tgt_gripper = source_gripper, target_gripper
        for arm, layout, grip in ((source, source_layout, source_gripper), (target, target_layout, target_gripper)):
            sizes = dict(zip(layout.keys, layout.sizes))
            if sizes["robot0_joint_pos_cos"] != arm.n or sizes["robot0_gripper_qpos"] != len(grip.open):
                raise XRobotError(f"{arm.robot}'s state layout ({sizes['robot0_joint_pos_cos']} joints, "
                                  f"{sizes['robot0_gripper_qpos']} finger joints) does not match its model "
                                  f"({arm.n} joints) or gripper calibration ({len(grip.open)})")
        source.set(source.home)
        r_src_home = source.site_pose().rotation()
        target.set(target.home)
        # the source's grip frame in the target's: the two robots' home orientations coincide
        self.offset = target.site_pose().rotation().inverse() @ r_src_home
        self.reset()

    def reset(self) -> None:
        """Forget the episode: the next state starts a new one."""
        self._q_tgt_last: np.ndarray | None = None
        self._q_src_next: np.ndarray | None = None
        self._step: dict | None = None

    # ---- target state -> shadow state ------------------------------------------------------
    def _block(self, state: np.ndarray, key: str) -> np.ndarray:
        return np.asarray(state[self.tgt_slices[key]], dtype=np.float64)

    def shadow_state(self, target_state: np.ndarray) -> np.ndarray:
        """The source robot's flat state (its layout) for the target's ``target_state``."""
        s = np.asarray(target_state, dtype=np.float64)
        if s.shape != (self.tgt_layout.dim,):
            raise XRobotError(f"kinematic retargeting takes one target state of shape [{self.tgt_layout.dim}] "
                              f"per step, got {s.shape}")
        q_t = self.tgt.angles(self._block(s, "robot0_joint_pos_cos"), self._block(s, "robot0_joint_pos_sin"),
                              near=self._q_tgt_last)
        if self._q_tgt_last is None or np.max(np.abs(q_t - self._q_tgt_last)) > NEW_EPISODE_JUMP:
            self.reset()
            q_t = self.tgt.angles(self._block(s, "robot0_joint_pos_cos"), self._block(s, "robot0_joint_pos_sin"))
        new_episode = self._q_tgt_last is None
        self.tgt.set(q_t)
        pose_t = self.tgt.site_pose()
        twist = self.tgt.site_jacobian() @ self._block(s, "robot0_joint_vel")
        target = mink.SE3.from_rotation_and_translation(pose_t.rotation() @ self.offset, pose_t.translation())
        if new_episode:  # as the env solves the source's own initial pose (home orientation)
            q_s = self.src.start_ik.solve(pose_t.translation())
            self.src.set(q_s)
            self._episode = {"tgt_start": q_t, "tgt_rotation": pose_t.rotation()}
        else:  # self.src is left at q_s
            q_s, _ = self.src.place(target, self._q_src_next)
        jac = self.src.site_jacobian()
        qd_s = jac.T @ np.linalg.solve(jac @ jac.T + _JACOBIAN_DAMPING ** 2 * np.eye(6), twist)
        opening, rate = self.tgt_gripper.opening(self._block(s, "robot0_gripper_qpos"),
                                                 self._block(s, "robot0_gripper_qvel"))
        fingers, finger_vel = self.src_gripper.fingers(opening, rate)
        eef = self.src.site_pose().translation()
        cube = self._block(s, "cube_pos")
        blocks = {"robot0_joint_pos_cos": np.cos(q_s), "robot0_joint_pos_sin": np.sin(q_s),
                  "robot0_joint_vel": qd_s, "robot0_eef_pos": eef, "robot0_eef_quat": self.src.hand_quat_xyzw(),
                  "robot0_gripper_qpos": fingers, "robot0_gripper_qvel": finger_vel, "cube_pos": cube,
                  "cube_quat": self._block(s, "cube_quat"), "gripper_to_cube_pos": cube - eef}
        self._q_tgt_last = q_t
        self._step = {"q_src": q_s, "q_tgt": q_t}
        return self.src_layout.flatten(blocks)

    # ---- source action -> target action --------------------------------------------------------
    def target_action(self, source_action: np.ndarray) -> np.ndarray:
        """The target's action that follows the shadow moved by ``source_action`` (after
        :meth:`shadow_state` of this step): arm by one IK step, gripper command copied."""
        if self._step is None:
            raise XRobotError("target_action needs this step's shadow_state first")
        a = np.asarray(source_action, dtype=np.float64)
        if a.shape != (self.src.n + 1,):
            raise XRobotError(f"{self.src.robot}'s action has {self.src.n + 1} components (joints and gripper), "
                              f"got {a.shape}")
        q_next = self.src.advance(self._step["q_src"], a[:-1])
        self.src.set(self._step["q_src"])
        before = self.src.site_pose()
        self.src.set(q_next)
        after = self.src.site_pose()
        # the shadow's motion over the step (world frame) applied to the target's grip site: what
        # the placement left of a pose error is not turned into a command (the next step re-places
        # the shadow at the target's pose, so nothing accumulates)
        self.tgt.set(self._step["q_tgt"])
        now = self.tgt.site_pose()
        # and the joint expert's orientation servo towards the grip's orientation at the episode's
        # start: the source's demos hold their orientation to a few mrad, so its policy never
        # learnt to correct a tilt, and a tilt the target's tracking leaves would be fed back to it
        # through the shadow's hand orientation, far outside its demos
        tilt = (now.rotation().inverse() @ self._episode["tgt_rotation"]).log()  # body frame, rad
        rotation = (after.rotation() @ before.rotation().inverse() @ now.rotation()
                    @ mink.SO3.exp(self.tgt.p.ori_gain * self.tgt.dt * tilt))
        goal = mink.SE3.from_rotation_and_translation(
            rotation, now.translation() + after.translation() - before.translation())
        arm = self.tgt.action_for(self.tgt.step_velocity(goal, self._episode["tgt_start"]))
        self._q_src_next, self._step = q_next, None
        return np.concatenate([arm, a[-1:]])
