"""The robosuite 1.5.2 problems the Lift domain works around, each reproduced and fixed."""

import numpy as np
import pytest

from xrobot.arm.collect import run_episode
from xrobot.arm.envs.lift import make_env
from xrobot.arm.envs.spec import INIT_EEF_BOX, EnvSpec
from xrobot.arm.envs.robots import JACO_GRIPPER_SPEED, ROBOTIQ_FINGER_DAMPING, ROBOTIQ_FINGER_KP

pytestmark = pytest.mark.sim


def _contact_bodies(env):
    m, d = env.sim.model._model, env.sim.data._data
    return {tuple(sorted((m.body(m.geom_bodyid[d.contact[i].geom1]).name,
                          m.body(m.geom_bodyid[d.contact[i].geom2]).name))) for i in range(d.ncon)}


@pytest.mark.parametrize("fixes", [True, False])
def test_ur5e_robotiq_finger_gain(fixes):
    spec = EnvSpec(robot="UR5e", model_fixes=fixes).validate()
    env = make_env(spec)
    m = env.sim.model._model
    kp = {m.actuator(a).name: m.actuator_gainprm[a, 0] for a in range(m.nu) if "finger" in m.actuator(a).name}
    assert set(kp.values()) == {ROBOTIQ_FINGER_KP if fixes else 20.0}
    fingers = [m.jnt_dofadr[m.joint(j).id] for j in env.robots[0].gripper["right"].joints]
    assert set(m.dof_damping[fingers]) == {ROBOTIQ_FINGER_DAMPING if fixes else 0.0}
    successes = [run_episode(spec, 4, attempt, seed=0, env=env).success for attempt in range(2)]
    # at robosuite's kp=20 the fingers stall open and the cube slips out; kp=100 holds it
    assert successes == ([True, True] if fixes else [False, False])


@pytest.mark.parametrize("fixes", [True, False])
def test_jaco_gripper_speed(fixes):
    """robosuite's Jaco hand moves its command 0.01 per step: the expert's 10 closing steps never
    hold the cube. At the other grippers' 0.2 the centre task lifts (joint control: 15/15 measured)."""
    spec = EnvSpec(robot="Jaco", controller="joint", model_fixes=fixes).validate()
    env = make_env(spec)
    gripper = env.robots[0].gripper["right"]
    assert gripper.speed == (JACO_GRIPPER_SPEED if fixes else 0.01)
    before = gripper.current_action.copy()
    gripper.format_action(np.array([1.0]))  # one closing step
    assert np.allclose(before - gripper.current_action, gripper.speed)  # robosuite: +1 lowers the command
    assert run_episode(spec, 4, attempt=0, seed=0, env=env).success == fixes


@pytest.mark.parametrize("fixes", [True, False])
def test_sawyer_link0_base_contact(fixes):
    env = make_env(robot="Sawyer", model_fixes=fixes)
    env.reset(seed=0)
    touching = ("robot0_right_arm_base_link", "robot0_right_l0") in _contact_bodies(env)
    assert touching == (not fixes)


def test_instability_is_detected_and_cleared_by_reset():
    env = make_env(robot="UR5e")
    env.reset(seed=0)
    env.sim.data.qvel[:] = 1e12  # guaranteed "Nan, Inf or huge value in QACC"
    _, _, _, info = env.step(np.zeros(env.action_dim))
    assert info["unstable"] and env.unstable
    env.reset(seed=1)
    assert not env.unstable
    _, _, _, info = env.step(np.zeros(env.action_dim))
    assert not info["unstable"]


@pytest.mark.parametrize("robot,dim", [("Sawyer", 32), ("UR5e", 37)])
def test_state_dims_and_seeded_start(robot, dim):
    env = make_env(robot=robot)
    obs = env.reset(seed=11)
    assert env.state_layout(obs).dim == dim
    assert env.state_layout(obs, object_state=True).dim == dim + 10
    start = obs["robot0_eef_pos"] - env.table_offset
    lo, hi = INIT_EEF_BOX
    assert np.all(start >= lo - 2e-3) and np.all(start <= hi + 2e-3)
    again = env.reset(seed=11)["robot0_eef_pos"]
    np.testing.assert_allclose(again, obs["robot0_eef_pos"], atol=1e-9)
    assert np.linalg.norm(env.reset(seed=12)["robot0_eef_pos"] - again) > 1e-3


def test_same_seed_same_start_on_both_robots():
    starts = [make_env(robot=r).reset(seed=5)["robot0_eef_pos"] for r in ("Sawyer", "UR5e")]
    np.testing.assert_allclose(starts[0], starts[1], atol=2e-3)


@pytest.mark.parametrize("task", [0, 8])
def test_cube_at_task_position(task):
    from xrobot.arm.envs.tasks import block_xy

    env = make_env(robot="UR5e", task_id=4)
    env.set_task(task)
    env.reset(seed=0)
    np.testing.assert_allclose(env.cube_pos()[:2] - env.table_offset[:2], block_xy(task), atol=1e-6)


def test_cube_size_is_the_same_in_every_process():
    # robosuite draws the cube size from its own generator; xrobot seeds it (MODEL_VERSION 2)
    sizes = {tuple(make_env(robot=r).cube.size) for r in ("UR5e", "Sawyer")}
    assert len(sizes) == 1


@pytest.mark.parametrize("robot", ["Panda", "IIWA", "Kinova3", "Jaco"])
def test_other_single_arm_robots_lift(robot):
    spec = EnvSpec(robot=robot).validate()
    env = make_env(spec)
    assert run_episode(spec, 4, attempt=0, seed=0, env=env).success
    assert env._control is not None  # the compiled control loop, as on Sawyer and UR5e


@pytest.mark.parametrize("robot,controller", [("UR5e", "osc"), ("Sawyer", "osc"), ("UR5e", "joint"),
                                              ("Sawyer", "joint")])
def test_compiled_controllers_compute_robosuites_torques(robot, controller):
    """Model version 3 runs the arm controllers compiled (xrobot.arm.envs.control_loop): on the states
    of an expert episode, its torques are robosuite's controllers' own, up to rounding."""
    import mujoco

    from xrobot.arm.experts import LiftExpert
    from xrobot.arm.envs.control_loop import _arm_state

    env = make_env(robot=robot, controller=controller)
    env.reset(seed=3)
    assert env._control is not None
    expert = LiftExpert(env)
    expert.reset()
    control, worst = env._control, 0.0
    c = control.controller
    for _ in range(40):
        env.step(expert.act())
        m, d = env.sim.model._model, env.sim.data._data
        mujoco.mj_step1(m, d)  # a substep's state (mj_step1 integrates nothing)
        control._mujoco_derivatives()
        _arm_state(d.site_xpos, d.site_xmat, d.qpos, d.qvel, control.mass_full, control.jacp, control.jacr,
                   control.ref_id, control.q0, control.v0, control.ref_pos, control.ref_ori_mat, control.ref_vel,
                   control.jac, control.mass, control.joint_pos, control.joint_vel)
        compiled = control._arm_torques(c)
        env.robots[0].composite_controller.update_state()
        c.new_update = True
        theirs = c.run_controller()
        worst = max(worst, float(np.max(np.abs(compiled - theirs)) / np.max(np.abs(theirs))))
        env.sim.forward()
    assert worst < 1e-12


def test_env_simulates_the_model_its_stored_xml_compiles_to():
    """A demo file stores env.model_xml; a replay compiles it (reset_from_xml_string). MuJoCo's
    XML writer rounds some numbers, so the env must simulate the model compiled from that XML."""
    import mujoco

    env = make_env(robot="UR5e")
    again = mujoco.MjModel.from_xml_string(env.model_xml)
    model = env.sim.model._model
    for field in ("dof_armature", "body_mass", "body_inertia", "body_ipos", "geom_size", "actuator_gainprm"):
        np.testing.assert_array_equal(getattr(model, field), getattr(again, field), err_msg=field)


def test_start_pose_ik_keeps_every_joint_in_range_and_the_arm_solution_unchanged(caplog):
    """Jaco's distal finger joints start (qpos0) outside their range, and mink warned on every IK
    iteration; clipped into range they no longer do, and the arm's solution is the same bits."""
    import logging

    import mujoco

    from xrobot.arm.envs.init_pose import ArmIK

    env = make_env(EnvSpec(robot="Jaco"))
    env.reset(seed=0)
    model, ik = env.sim.model._model, env._ik
    limited = [j for j in range(model.njnt) if model.jnt_limited[j]
               and model.jnt_type[j] in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)]
    assert any(not model.jnt_range[j][0] <= model.qpos0[model.jnt_qposadr[j]] <= model.jnt_range[j][1]
               for j in limited)  # the model's own start is out of range ...
    for j in limited:  # ... the IK's is not
        lo, hi = model.jnt_range[j]
        assert lo <= ik.q_home[model.jnt_qposadr[j]] <= hi
    unclipped = ArmIK(model, ik.q_home[ik.arm_idx], ik.arm_idx, ik.site)
    unclipped.q_home = model.qpos0.copy()
    unclipped.q_home[ik.arm_idx] = ik.q_home[ik.arm_idx]
    rng = np.random.default_rng(0)
    with caplog.at_level(logging.WARNING):
        for _ in range(5):
            target = env.table_offset + rng.uniform(*INIT_EEF_BOX)
            caplog.clear()
            q = ik.solve(target)
            assert not [r for r in caplog.records if "outside of its limits" in r.getMessage()]
            np.testing.assert_array_equal(q, unclipped.solve(target))
            assert ik.error(q, target) < 2e-3
