"""What rebuilds a Lift environment, without importing robosuite: :class:`EnvSpec`, the horizons,
the keyword arguments robosuite builds ``XLift`` with, and the robomimic-style ``env_args`` stored
with every demo file. The environment itself is :mod:`xrobot.arm.envs.lift`."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from xrobot.arm.envs.robots import CONTROLLERS, MODEL_VERSION, ROBOSUITE_SEED, check_controller, check_robot
from xrobot.arm.envs.tasks import check_task
from xrobot.errors import XRobotError

__all__ = ["EnvSpec", "env_args", "robosuite_kwargs", "DEFAULT_HORIZON", "HORIZONS", "INIT_EEF_BOX",
           "CUBE_ESCAPE_RADIUS", "EEF_SITE"]

# Control steps (20 Hz) before an episode times out. OSC expert demonstrations last 55-70 steps;
# joint-space ones 100-180: JOINT_POSITION moves each joint at most ~0.16 rad/s (see the joint
# expert in xrobot.arm.experts).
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
    """robosuite robot name (see ``xrobot.arm.envs.robots.SUPPORTED_ROBOTS``)."""
    controller: str = "osc"
    """``osc`` (OSC_POSITION, 4-D action) or ``joint`` (JOINT_POSITION, n_joints + 1 action)."""
    task_id: int = 4
    """Cube position, 0-8 (``xrobot.arm.envs.tasks``)."""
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
    """Apply the robosuite 1.5.2 model fixes of ``xrobot.arm.envs.robots`` (off only to reproduce the bugs)."""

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


def robosuite_kwargs(spec: EnvSpec) -> dict[str, Any]:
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


def env_args(spec: EnvSpec, task_ids: list[int] | None = None) -> dict:
    """robomimic-style ``env_args``: rebuilds the env with ``robosuite.make(env_name, **env_kwargs)``
    after ``import xrobot.arm.envs.lift``; the ``xrobot`` entry rebuilds it with
    :func:`~xrobot.arm.envs.lift.make_env`.

    ``task_ids``: the tasks a demo file holds. They go into ``env_kwargs`` (each reset of the
    rebuilt env draws one of them, as robomimic's rollouts reset it), and ``task_id`` becomes the
    first of them, so that no field names a task the file does not hold."""
    kwargs = robosuite_kwargs(spec)
    if task_ids:
        tasks = sorted({check_task(int(k)) for k in task_ids})
        spec = EnvSpec(**{**asdict(spec), "task_id": tasks[0]})
        kwargs.update(task_id=tasks[0], task_ids=tasks)
    return {
        "env_name": "XLift",
        "type": 1,  # robomimic EnvType.ROBOSUITE_TYPE
        "env_kwargs": kwargs,
        "env_version": _robosuite_version(),
        "model_version": MODEL_VERSION if spec.model_fixes else 0,
        "xrobot": asdict(spec),
    }


def _robosuite_version() -> str:
    import robosuite

    return robosuite.__version__
