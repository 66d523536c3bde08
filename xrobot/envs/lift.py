"""Block Lifting for cross-robot transfer: robosuite ``Lift`` with a fixed cube position per task,
a seeded, IK-sampled initial arm pose, the model fixes of :mod:`xrobot.envs.robots` and detection of
MuJoCo's silent state resets.

``XLift`` subclasses robosuite's ``Lift``, so robosuite registers it by name: the ``env_args`` JSON
stored with every dataset rebuilds it with ``robosuite.make(env_name, **env_kwargs)`` once
``xrobot.envs.register()`` has run, as robomimic's tools expect.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from xrobot.envs.layout import StateLayout
from xrobot.envs.physics import instability_count
from xrobot.envs.robots import (
    CONTROLLERS,
    ROBOTIQ_FINGER_ACTUATORS,
    ROBOTIQ_FINGER_DAMPING,
    ROBOSUITE_SEED,
    MODEL_VERSION,
    ROBOTIQ_FINGER_KP,
    SAWYER_EXCLUDED_CONTACTS,
    check_controller,
    check_robot,
)
from xrobot.envs.tasks import block_xy, check_task
from xrobot.errors import XRobotError

__all__ = ["EnvSpec", "XLift", "register", "make_env", "env_args", "make_env_from_args", "DEFAULT_HORIZON",
           "HORIZONS", "INIT_EEF_BOX"]

# Control steps (20 Hz) before an episode times out. OSC expert demonstrations last 55-70 steps;
# joint-space ones 100-180: JOINT_POSITION moves each joint at most ~0.16 rad/s (see the joint
# expert in xrobot.demos.expert).
HORIZONS = {"osc": 150, "joint": 250}
DEFAULT_HORIZON = HORIZONS["osc"]

# A cube this far (m) from the table centre has been thrown by a contact blow-up that MuJoCo did
# not flag (seen on UR5e in joint mode: the cube at 8 m): treated like a flagged instability.
CUBE_ESCAPE_RADIUS = 1.0

# Initial gripper positions are drawn uniformly from this box (metres, relative to the table-top
# centre) and reached by IK with the gripper pointing down as at the robot's home pose, so every
# robot starts from comparable, varied configurations above the cube grid.
INIT_EEF_BOX = (np.array([-0.20, -0.15, 0.15]), np.array([0.05, 0.15, 0.30]))

EEF_SITE = "gripper0_right_grip_site"


@dataclass
class EnvSpec:
    """Everything needed to rebuild a Lift environment; stored as JSON with datasets and checkpoints."""

    robot: str = "Sawyer"
    """robosuite robot name (see ``xrobot.envs.robots.SUPPORTED_ROBOTS``)."""
    controller: str = "osc"
    """``osc`` (OSC_POSITION, 4-D action) or ``joint`` (JOINT_POSITION, n_joints + 1 action)."""
    task_id: int = 4
    """Cube position, 0-8 (``xrobot.envs.tasks``)."""
    horizon: int | None = None
    """Control steps before an episode times out; None: ``HORIZONS[controller]``."""
    control_freq: int = 20
    """Control steps per simulated second."""
    render: bool = False
    """Create an off-screen renderer (needed for video)."""
    camera: str = "frontview"
    """Camera used for video frames."""
    image_size: int = 256
    """Video frame width and height in pixels."""
    model_fixes: bool = True
    """Apply the robosuite 1.5.2 model fixes of ``xrobot.envs.robots`` (off only to reproduce the bugs)."""

    def validate(self) -> "EnvSpec":
        check_robot(self.robot)
        check_controller(self.controller)
        check_task(self.task_id)
        if self.horizon is None:
            self.horizon = HORIZONS[self.controller]
        if self.horizon <= 0:
            raise XRobotError(f"horizon must be positive, got {self.horizon}")
        return self


def _controller_config(robot: str, controller: str) -> dict:
    from robosuite.controllers import load_part_controller_config
    from robosuite.controllers.composite.composite_controller_factory import (
        refactor_composite_controller_config,
    )

    part = load_part_controller_config(default_controller=CONTROLLERS[controller])
    return refactor_composite_controller_config(part, robot, ["right"])


def _robosuite_kwargs(spec: EnvSpec) -> dict[str, Any]:
    return dict(
        robots=spec.robot,
        controller_configs=_controller_config(spec.robot, spec.controller),
        task_id=int(spec.task_id),
        model_fixes=bool(spec.model_fixes),
        has_renderer=False,
        has_offscreen_renderer=spec.render,
        render_camera=spec.camera,
        use_camera_obs=False,
        use_object_obs=True,
        reward_shaping=False,
        horizon=spec.horizon,
        control_freq=spec.control_freq,
        # A soft reset keeps the compiled model (and the fixes applied to it) between episodes and
        # is ~10x faster than rebuilding the XML every episode.
        hard_reset=False,
        ignore_done=False,
        initialization_noise={"type": "gaussian", "magnitude": 0.0},
        seed=ROBOSUITE_SEED,
    )


def register():
    """Define (once) and return ``XLift``, registering it with robosuite by name. Lazy because
    importing robosuite costs seconds and prints warnings."""
    global XLift
    if XLift is not None:
        return XLift
    from robosuite.environments.manipulation.lift import Lift
    from robosuite.utils.placement_samplers import UniformRandomSampler

    class XLift(Lift):  # noqa: F811 (binds the module global; robosuite registers it by name)
        def __init__(self, task_id: int = 4, model_fixes: bool = True, **kwargs):
            self.task_id = check_task(task_id)
            self.model_fixes = model_fixes
            self._pose_rng = np.random.default_rng()
            self._ik = None
            self._unstable_at_start = 0
            self.unstable = False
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
            if robot.name == "Sawyer":
                prefix = robot.robot_model.naming_prefix
                for b1, b2 in SAWYER_EXCLUDED_CONTACTS:
                    el = self.model.contact.makeelement(
                        "exclude", {"body1": prefix + b1, "body2": prefix + b2})
                    self.model.contact.append(el)

        # ---- tasks and reset ---------------------------------------------------------------
        def set_task(self, task_id: int) -> None:
            """Move the cube to another task's position from the next reset on."""
            self.task_id = check_task(task_id)
            x, y = block_xy(self.task_id)
            self.placement_initializer.x_range = [x, x]
            self.placement_initializer.y_range = [y, y]

        def reset(self, seed: int | None = None):
            """Reset; ``seed`` fixes the initial arm pose (same seed, same gripper start on any robot)."""
            if seed is not None:
                self._pose_rng = np.random.default_rng(seed)
            obs = super().reset()
            self._unstable_at_start = instability_count(self.sim.data._data)
            self.unstable = False
            return obs

        def _reset_internal(self):
            robot = self.robots[0]
            if self._ik is None and hasattr(self, "sim"):
                from xrobot.envs.init_pose import ArmIK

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
            obs, reward, done, info = super().step(action)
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
            return obs, reward, done, info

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
            """Restore a flat MuJoCo state and return the observations it implies."""
            self.sim.set_state_from_flattened(state)
            self.sim.forward()
            return self._get_observations(force_update=True)

    return XLift


XLift = None


def make_env(spec: EnvSpec | None = None, **overrides):
    """Build the Lift environment for ``spec`` (fields of :class:`EnvSpec` may be passed as keywords)."""
    spec = EnvSpec(**{**asdict(spec or EnvSpec()), **overrides}).validate()
    cls = register()
    env = cls(**_robosuite_kwargs(spec))
    env._xrobot_spec = spec
    env._xrobot_image_size = spec.image_size
    return env


def env_args(spec: EnvSpec) -> dict:
    """robomimic-style ``env_args``: rebuilds the env with ``robosuite.make(env_name, **env_kwargs)``
    after ``xrobot.envs.register()``; the ``xrobot`` entry rebuilds it with :func:`make_env`."""
    return {
        "env_name": "XLift",
        "type": 1,  # robomimic EnvType.ROBOSUITE_TYPE
        "env_kwargs": _robosuite_kwargs(spec),
        "env_version": _robosuite_version(),
        "model_version": MODEL_VERSION if spec.model_fixes else 0,
        "xrobot": asdict(spec),
    }


def make_env_from_args(args: dict | str, **overrides):
    if isinstance(args, str):
        args = json.loads(args)
    return make_env(EnvSpec(**args["xrobot"]), **overrides)


def _robosuite_version() -> str:
    import robosuite

    return robosuite.__version__
