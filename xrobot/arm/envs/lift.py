"""Block Lifting for cross-robot transfer: robosuite ``Lift`` with a fixed cube position per task,
a seeded, IK-sampled initial arm pose, the model fixes of :mod:`xrobot.arm.envs.robots`, the compiled
control loop of :mod:`xrobot.arm.envs.control_loop` and detection of MuJoCo's silent state resets.

``XLift`` subclasses robosuite's ``Lift``, so robosuite registers it by name: the ``env_args`` JSON
stored with every dataset rebuilds it with ``robosuite.make(env_name, **env_kwargs)`` once
this module is imported (``import xrobot.arm.envs.lift``), as robomimic's and robosuite's tools expect. Their replay idiom
(``reset()``, ``reset_from_xml_string(model_file)``, ``sim.set_state_from_flattened(states[0])``,
then the stored actions) reproduces a stored demo exactly: the env simulates the model its saved
XML compiles to, and a step after the state was set from outside starts the controllers from that
state as a reset does.
"""

from __future__ import annotations

import json
from dataclasses import asdict

import mujoco
import numpy as np
from robosuite.environments.manipulation.lift import Lift
from robosuite.models.grippers import JacoThreeFingerGripper
from robosuite.utils.placement_samplers import UniformRandomSampler

from xrobot.arm.envs.control_loop import Substeps
from xrobot.arm.envs.layout import StateLayout
from xrobot.arm.envs.physics import instability_count
from xrobot.arm.envs.robots import (JACO_GRIPPER_SPEED, ROBOTIQ_FINGER_ACTUATORS, ROBOTIQ_FINGER_DAMPING,
                                    ROBOTIQ_FINGER_KP, SAWYER_EXCLUDED_CONTACTS)
from xrobot.arm.envs.spec import CUBE_ESCAPE_RADIUS, EEF_SITE, INIT_EEF_BOX, EnvSpec, env_args, robosuite_kwargs
from xrobot.arm.envs.tasks import block_xy, check_task

__all__ = ["XLift", "register", "make_env", "make_env_from_args", "EnvSpec", "env_args"]


class XLift(Lift):  # robosuite registers it by name when the class is defined
    def __init__(self, task_id: int = 4, model_fixes: bool = True, task_ids: list[int] | None = None,
                 **kwargs):
        """``task_ids``: the tasks of a demo file (its ``env_args``); each reset then places
        the cube at one of them, drawn at random, until :meth:`set_task` picks one (an env that
        robomimic rebuilds from a file's ``env_args`` rolls out on that file's tasks only)."""
        self.task_id = check_task(task_id)
        self.task_ids = None if task_ids is None else [check_task(k) for k in task_ids]
        self._task_rng = np.random.default_rng(kwargs.get("seed"))
        self._task_chosen = False
        self.model_fixes = model_fixes
        self._pose_rng = np.random.default_rng()
        self._ik = None
        self._unstable_at_start = 0
        self.unstable = False
        # False: robosuite's own control loop, as model version 2 stepped (benchmarks and
        # tests compare against it); see xrobot.arm.envs.control_loop
        self.compiled_control = True
        self._control = None
        self._last_state = (None, None, None)
        super().__init__(**kwargs)

    # ---- model -------------------------------------------------------------------------
    def _load_model(self):
        super()._load_model()
        if self.model_fixes:
            self._apply_model_fixes()
        x, y = block_xy(self.task_id)
        self.placement_initializer = UniformRandomSampler(
            name="CubeSampler",
            mujoco_objects=self.cube,
            x_range=[x, x],
            y_range=[y, y],
            rotation=0.0,
            ensure_object_boundary_in_range=False,
            ensure_valid_placement=False,
            reference_pos=self.table_offset,
            z_offset=0.01,
        )

    def _apply_model_fixes(self):
        from robosuite.models.grippers import Robotiq85Gripper

        robot = self.robots[0]
        gripper = robot.gripper["right"]
        if isinstance(gripper, Robotiq85Gripper):
            for act in self.model.actuator.findall("position"):
                if any(act.get("name", "").endswith(n) for n in ROBOTIQ_FINGER_ACTUATORS):
                    act.set("kp", str(ROBOTIQ_FINGER_KP))
            finger_joints = set(gripper.joints)
            for joint in self.model.worldbody.iter("joint"):
                if joint.get("name") in finger_joints:
                    joint.set("damping", str(ROBOTIQ_FINGER_DAMPING))
        if type(gripper).__name__ == "JacoThreeFingerGripper":  # (not a subclass: the dexterous one differs)
            gripper.__class__ = JacoThreeFingerGripperFixed  # its command moves JACO_GRIPPER_SPEED per step
        if robot.name == "Sawyer":
            prefix = robot.robot_model.naming_prefix
            for b1, b2 in SAWYER_EXCLUDED_CONTACTS:
                el = self.model.contact.makeelement(
                    "exclude", {"body1": prefix + b1, "body2": prefix + b2})
                self.model.contact.append(el)

    def _initialize_sim(self, xml_string=None):
        super()._initialize_sim(xml_string)
        # MuJoCo's XML writer rounds some of the compiled model's numbers (armatures, the
        # inertia of welded bodies), so the model its saved XML compiles to is not quite the
        # one compiled from robosuite's: the env simulates the former, which is what the demo
        # files store (model_file) and what a replay's reset_from_xml_string compiles. Read
        # right after compiling: mj_saveLastXML writes the model last loaded in the process.
        saved = self.sim.model.get_xml()
        if xml_string is None:
            self._destroy_sim()
            super()._initialize_sim(saved)
            saved = self.sim.model.get_xml()
        self.model_xml = saved

    # ---- tasks and reset ---------------------------------------------------------------
    def set_task(self, task_id: int) -> None:
        """Move the cube to another task's position from the next reset on (and stop drawing
        among ``task_ids``)."""
        self._task_chosen = True
        self._place_cube(task_id)

    def _place_cube(self, task_id: int) -> None:
        self.task_id = check_task(task_id)
        x, y = block_xy(self.task_id)
        self.placement_initializer.x_range = [x, x]
        self.placement_initializer.y_range = [y, y]

    def reset(self, seed: int | None = None):
        """Reset; ``seed`` fixes the initial arm pose (same seed, same gripper start on any robot)."""
        if seed is not None:
            self._pose_rng = np.random.default_rng(seed)
        if self.task_ids and not self._task_chosen:
            self._place_cube(int(self._task_rng.choice(self.task_ids)))
        obs = super().reset()
        # robosuite builds new controllers at every reset (and a new sim in reset_from_xml_string)
        self._control = Substeps.for_env(self) if self.compiled_control else None
        self._unstable_at_start = instability_count(self.sim.data._data)
        self.unstable = False
        self._remember_state()
        return obs

    def _reset_internal(self):
        robot = self.robots[0]
        if self._ik is None and hasattr(self, "sim"):
            from xrobot.arm.envs.init_pose import ArmIK

            model = self.sim.model._model
            arm_qpos = [model.jnt_qposadr[model.joint(j).id] for j in robot.robot_model.joints]
            self._ik = ArmIK(model, robot.robot_model.init_qpos, arm_qpos, EEF_SITE)
        if self._ik is not None:
            lo, hi = INIT_EEF_BOX
            target = self.table_offset + self._pose_rng.uniform(lo, hi)
            robot.init_qpos = self._ik.solve(target)
        super()._reset_internal()

    # ---- stepping ----------------------------------------------------------------------
    def step(self, action):
        if self._control is None:
            _, reward, done, info = super().step(action)
        else:
            # the compiled loop with a viewer too (robosuite's playback script opens one): the
            # stored states were stepped by it, and robosuite's loop differs in the last bits
            reward, done, info = self._step_compiled(action)
            # the viewer updated as robosuite's step does it, once per control step
            if self.viewer is not None and self.renderer != "mujoco":
                self.viewer.update()
            elif self.has_renderer and self.renderer == "mjviewer" and self.viewer is None:
                self.initialize_renderer()
                self.viewer.update()
        # After mj_step, positions (site_xpos, ...) are those computed *before* the last
        # integration, so robosuite's observations lag the state by one substep (1.6e-4 m on
        # the gripper). One mj_forward makes observations a function of the state, so that
        # stored states replay exactly to stored observations.
        self.sim.forward()
        obs = self._get_observations(force_update=True)
        if (instability_count(self.sim.data._data) > self._unstable_at_start
                or np.linalg.norm(self.cube_pos()[:2] - self.table_offset[:2]) > CUBE_ESCAPE_RADIUS):
            self.unstable = True
        info["unstable"] = self.unstable
        info["success"] = bool(self._check_success())
        self._remember_state()
        return obs, reward, done, info

    def _step_compiled(self, action):
        """robosuite's ``MujocoEnv.step`` (lite physics, no viewer) with the controllers of
        :class:`xrobot.arm.envs.control_loop.Substeps`, without robosuite's per-substep observable
        updates and its final observation read (:meth:`step` computes the observations afresh
        from the state it returns)."""
        if self.done:
            raise ValueError("executing action in terminated episode")
        if len(action) != self.action_dim:  # robosuite's RobotEnv._pre_action check
            raise AssertionError(f"environment got invalid action dimension -- expected "
                                 f"{self.action_dim}, got {len(action)}")
        if self._state_was_set():
            self._control.restart_from_state()
        self.timestep += 1
        model, data, control = self.sim.model._model, self.sim.data._data, self._control
        mujoco.mj_step1(model, data)
        control.policy_substep(action)
        mujoco.mj_step2(model, data)
        control.substeps(int(self.control_timestep / self.model_timestep) - 1)
        control.finish()
        # as robosuite: added once per control step, not per substep
        self.cur_time += self.control_timestep
        return self._post_action(action)

    def _remember_state(self) -> None:
        data = self.sim.data._data
        self._last_state = (data.time, data.qpos.copy(), data.qvel.copy())

    def _state_was_set(self) -> bool:
        """Whether the simulation state changed since this env last reset or stepped it: a
        replay set it (robosuite's and robomimic's ``sim.set_state_from_flattened``)."""
        data = self.sim.data._data
        time, qpos, qvel = self._last_state
        return not (data.time == time and np.array_equal(data.qpos, qpos) and np.array_equal(data.qvel, qvel))

    # ---- helpers -----------------------------------------------------------------------
    def state_layout(self, obs: dict, object_state: bool = False) -> StateLayout:
        return StateLayout.from_obs(obs, object_state)

    def eef_pos(self) -> np.ndarray:
        return np.array(self.sim.data.site_xpos[self.robots[0].eef_site_id["right"]])

    def cube_pos(self) -> np.ndarray:
        return np.array(self.sim.data.body_xpos[self.cube_body_id])

    def touching(self) -> bool:
        """Any of the gripper's contact geoms touches the cube."""
        robot = self.robots[0]  # robosuite 1.5 keys a robot's grippers by arm
        return bool(self.check_contact(robot.gripper[robot.arms[0]], self.cube))

    def grasping(self) -> bool:
        """robosuite's own grasp test (the one its Lift reward uses): both finger pads touch
        the cube."""
        return bool(self._check_grasp(gripper=self.robots[0].gripper, object_geoms=self.cube))

    def render_frame(self) -> np.ndarray:
        """An RGB frame (H, W, 3 uint8) from the video camera; needs ``render=True``."""
        size = self._xrobot_image_size
        img = self.sim.render(camera_name=self._xrobot_spec.camera, width=size, height=size)
        return np.ascontiguousarray(img[::-1])

    def get_state(self) -> np.ndarray:
        return np.array(self.sim.get_state().flatten())

    def set_state(self, state: np.ndarray) -> dict:
        """Restore a flat MuJoCo state and return the observations it implies; a following
        :meth:`step` starts from it as from a reset (see :meth:`_state_was_set`)."""
        self.sim.set_state_from_flattened(state)
        self.sim.forward()
        return self._get_observations(force_update=True)


class JacoThreeFingerGripperFixed(JacoThreeFingerGripper):
    """robosuite's ``JacoThreeFingerGripper`` with its command moving :data:`JACO_GRIPPER_SPEED`
    per control step (robosuite 1.5.2: 0.01; see :mod:`xrobot.arm.envs.robots`)."""

    @property
    def speed(self):
        return JACO_GRIPPER_SPEED


def register():
    """``XLift``, which importing this module registered with robosuite by name."""
    return XLift


def make_env(spec: EnvSpec | None = None, **overrides):
    """Build the Lift environment for ``spec`` (fields of :class:`EnvSpec` may be passed as keywords)."""
    spec = EnvSpec(**{**asdict(spec or EnvSpec()), **overrides}).validate()
    env = XLift(**robosuite_kwargs(spec))
    env._xrobot_spec = spec
    env._xrobot_image_size = spec.image_size
    return env


def make_env_from_args(args: dict | str, **overrides):
    if isinstance(args, str):
        args = json.loads(args)
    return make_env(EnvSpec(**args["xrobot"]), **overrides)


