"""Kinematic retargeting (``--method retarget``): the shadow's kinematics on both robots' real
models, the velocity model's round trip, the gripper mapping, the refusals and one tiny run."""

from __future__ import annotations

import numpy as np
import pytest

from xrobot.errors import XRobotError

ROBOTS = ("Sawyer", "UR5e")


@pytest.fixture(scope="module")
def arms():
    """Each robot's kinematic model and a live env of it (joint control, task 4), built once."""
    from xrobot.arm.envs.lift import make_env
    from xrobot.arm.envs.spec import EnvSpec, env_args
    from xrobot.arm.retarget.shadow import ArmModel

    out = {}
    for robot in ROBOTS:
        spec = EnvSpec(robot=robot, controller="joint", task_id=4)
        out[robot] = (ArmModel.build(env_args(spec)), make_env(spec))
    yield out
    for _, env in out.values():
        env.close()


def _layout(env, obs):
    from xrobot.arm.envs.layout import StateLayout

    return StateLayout.from_obs(obs, object_state=True)


def _calibration(robot: str):
    """Round, made-up finger poses of the right sizes (what matters is the mapping between them)."""
    from xrobot.arm.retarget.shadow import GripperCalibration

    if robot == "Sawyer":
        return GripperCalibration(open=[0.02, -0.02], held=[0.008, -0.008])
    return GripperCalibration(open=[0.1] * 6, held=[0.5] * 6)


def _rollout(env, steps: int, seed: int = 3):
    """A real episode's states: reset, then ``steps`` steps of a fixed joint action (opening the
    gripper), so the joints move and their velocities are not zero."""
    obs = env.reset(seed=seed)
    layout = _layout(env, obs)
    n = env.robots[0].robot_model.dof
    action = np.concatenate([0.6 * np.cos(np.arange(n)), [-1.0]])
    states = [layout.flatten(obs)]
    for _ in range(steps):
        obs, *_ = env.step(action)
        states.append(layout.flatten(obs))
    return layout, np.array(states)


def _retargeter(arms, src: str, tgt: str, layouts):
    from xrobot.arm.retarget.shadow import Retargeter

    return Retargeter(arms[src][0], arms[tgt][0], layouts[src], layouts[tgt], _calibration(src), _calibration(tgt))


def test_the_shadow_grip_site_is_placed_at_the_targets_with_the_frames_offset(arms):
    """Sawyer shadow of a moving UR5e: its grip site at the UR5e's (first step: the env's own
    initial-pose solver, 1 mm; then 0.1 mm), its grip frame the UR5e's times the constant home
    offset, its state in the Sawyer's layout with the cube copied and the cube offset its own."""
    from xrobot.arm.retarget.shadow import SHADOW_KEYS

    ur_layout, states = _rollout(arms["UR5e"][1], 6)
    sawyer_env = arms["Sawyer"][1]
    sawyer_layout = _layout(sawyer_env, sawyer_env.reset(seed=0))
    r = _retargeter(arms, "Sawyer", "UR5e", {"Sawyer": sawyer_layout, "UR5e": ur_layout})
    src, tgt = arms["Sawyer"][0], arms["UR5e"][0]
    sl, tl = sawyer_layout.slices(), ur_layout.slices()
    for t, state in enumerate(states):
        shadow = r.shadow_state(state)
        assert shadow.shape == (sawyer_layout.dim,) and sawyer_layout.keys == SHADOW_KEYS
        tol = 1.5e-3 if t == 0 else 2e-4
        np.testing.assert_allclose(shadow[sl["robot0_eef_pos"]], state[tl["robot0_eef_pos"]], atol=tol)
        q_s = np.arctan2(shadow[sl["robot0_joint_pos_sin"]], shadow[sl["robot0_joint_pos_cos"]])
        q_t = np.arctan2(state[tl["robot0_joint_pos_sin"]], state[tl["robot0_joint_pos_cos"]])
        src.set(q_s)
        tgt.set(q_t)
        mismatch = (src.site_pose().rotation().inverse() @ tgt.site_pose().rotation() @ r.offset).log()
        assert np.linalg.norm(mismatch) < (1e-2 if t == 0 else 2e-3)
        np.testing.assert_allclose(shadow[sl["robot0_eef_quat"]], src.hand_quat_xyzw(), atol=1e-6)
        for key in ("cube_pos", "cube_quat"):
            np.testing.assert_allclose(shadow[sl[key]], state[tl[key]], atol=1e-6)
        np.testing.assert_allclose(shadow[sl["gripper_to_cube_pos"]],
                                   shadow[sl["cube_pos"]] - shadow[sl["robot0_eef_pos"]], atol=1e-6)
        r.target_action(np.zeros(8))  # the step's second half: the shadow warm-starts from it
    # at the homes the shadow's grip frame is the Sawyer's own home frame
    src.set(src.home)
    tgt.set(tgt.home)
    home_mismatch = (src.site_pose().rotation().inverse() @ tgt.site_pose().rotation() @ r.offset).log()
    assert np.linalg.norm(home_mismatch) < 1e-9


def test_the_shadow_of_the_source_robot_itself_reproduces_its_state(arms):
    """Retargeting a robot onto itself: the shadow's state is the robot's own (joints to the IK's
    tolerance, grip site, hand orientation, fingers), and its joint velocities move the grip site
    as the measured ones do (the same twist: a 7-DoF arm's null-space motion is not observable); the
    fingers to their asymmetry (one opening drives them all)."""
    layout, states = _rollout(arms["Sawyer"][1], 5)
    r = _retargeter(arms, "Sawyer", "Sawyer", {"Sawyer": layout})
    sl = layout.slices()
    arm = arms["Sawyer"][0]
    for state in states:
        shadow = r.shadow_state(state)
        for key, tol in (("robot0_joint_pos_cos", 2e-2), ("robot0_joint_pos_sin", 2e-2), ("robot0_eef_pos", 1.5e-3),
                         ("robot0_eef_quat", 5e-3), ("robot0_gripper_qpos", 1e-4), ("robot0_gripper_qvel", 1e-4)):
            np.testing.assert_allclose(shadow[sl[key]], state[sl[key]], atol=tol, err_msg=key)
        q = np.arctan2(state[sl["robot0_joint_pos_sin"]], state[sl["robot0_joint_pos_cos"]])
        arm.set(q)
        twist = arm.site_jacobian() @ state[sl["robot0_joint_vel"]]
        arm.set(np.arctan2(shadow[sl["robot0_joint_pos_sin"]], shadow[sl["robot0_joint_pos_cos"]]))
        np.testing.assert_allclose(arm.site_jacobian() @ shadow[sl["robot0_joint_vel"]], twist, atol=2e-3)
        r.target_action(np.zeros(8))
    assert np.abs(states[-1][sl["robot0_joint_vel"]]).max() > 0.05  # the test saw motion


def test_the_velocity_model_and_one_ik_step_invert_each_other(arms):
    """UR5e onto itself (six joints: one IK solution): an action moves the shadow by the velocity
    model, and the IK step that follows its grip site gives the action back; the gripper command
    is copied. Sawyer onto UR5e: the UR5e's commanded grip-site motion is the shadow's. (Each
    state an episode's first: the orientation servo has no tilt to correct.)"""
    ur_layout, states = _rollout(arms["UR5e"][1], 2)
    r = _retargeter(arms, "UR5e", "UR5e", {"UR5e": ur_layout})
    rng = np.random.default_rng(0)
    for state in states:
        r.reset()
        r.shadow_state(state)
        action = np.concatenate([rng.uniform(-0.8, 0.8, 6), [0.7]])
        back = r.target_action(action)
        np.testing.assert_allclose(back[:6], action[:6], atol=0.03)
        assert back[6] == action[6]
    ur = arms["UR5e"][0]  # the velocity model stops at the joint limits
    np.testing.assert_allclose(ur.advance(ur.range[1] - 1e-3, np.ones(6)), ur.range[1])
    np.testing.assert_allclose(ur.advance(np.zeros(6), np.full(6, 0.5)), 0.5 * ur.vel_per_action * ur.dt)
    sawyer_env = arms["Sawyer"][1]
    sawyer_layout = _layout(sawyer_env, sawyer_env.reset(seed=0))
    r = _retargeter(arms, "Sawyer", "UR5e", {"Sawyer": sawyer_layout, "UR5e": ur_layout})
    src, tgt = arms["Sawyer"][0], arms["UR5e"][0]
    tl = ur_layout.slices()
    for state in states:
        r.reset()
        shadow = r.shadow_state(state)
        q_s = np.arctan2(shadow[sawyer_layout.slices()["robot0_joint_pos_sin"]],
                         shadow[sawyer_layout.slices()["robot0_joint_pos_cos"]])
        action = np.concatenate([0.3 * np.sin(np.arange(7) + 1.0), [-1.0]])
        src.set(q_s)
        moved = src.site_jacobian() @ (action[:7] * src.vel_per_action * src.dt)
        out = r.target_action(action)
        assert out.shape == (7,) and out[6] == -1.0 and np.abs(out).max() <= 1.0
        tgt.set(np.arctan2(state[tl["robot0_joint_pos_sin"]], state[tl["robot0_joint_pos_cos"]]))
        follows = tgt.site_jacobian() @ (out[:6] * tgt.vel_per_action * tgt.dt)
        np.testing.assert_allclose(follows[:3], moved[:3], atol=1e-4)  # metres per step (moves ~5 mm)
        np.testing.assert_allclose(follows[3:], moved[3:], atol=2e-3)  # radians per step


def test_joint_angles_read_from_cos_and_sin_lie_in_the_joints_range():
    """A Jaco joint whose range reaches past pi (its second, 0.82-5.46 rad) and a Panda one (its
    sixth, up to 3.75) are read back on their own turn, not atan2's (-pi, pi]; a joint whose range
    spans both turns (UR5e's +-2 pi) is read on the turn nearest the reference."""
    from xrobot.arm.envs.spec import EnvSpec, env_args
    from xrobot.arm.retarget.shadow import ArmModel

    for robot, joint, value in (("Jaco", 1, 4.0), ("Jaco", 3, 5.5), ("Panda", 5, 3.5), ("Panda", 3, -3.0)):
        arm = ArmModel.build(env_args(EnvSpec(robot=robot, controller="joint", task_id=4)))
        q = arm.home.copy()
        q[joint] = value
        assert arm.range[0, joint] <= value <= arm.range[1, joint]
        np.testing.assert_allclose(arm.angles(np.cos(q), np.sin(q)), q, atol=1e-12)
        np.testing.assert_allclose(arm.angles(np.cos(q), np.sin(q), near=q + 0.3), q, atol=1e-12)
        arm.env.close()
    arm = ArmModel.build(env_args(EnvSpec(robot="UR5e", controller="joint", task_id=4)))
    q = np.array([-4.0, 4.0, 0.5, -3.5, 3.3, 0.0])
    np.testing.assert_allclose(arm.angles(np.cos(q), np.sin(q), near=q - 0.2), q, atol=1e-12)
    np.testing.assert_allclose(arm.angles(np.cos(q), np.sin(q), near=np.zeros(6)),
                               np.arctan2(np.sin(q), np.cos(q)), atol=1e-12)
    arm.env.close()


def test_the_velocity_model_turns_an_unlimited_joint_freely():
    """Kinova3's odd joints turn without limit (MuJoCo: limited 0, range 0 0): the velocity model
    moves them by the action like any joint, and stops only the limited joints at their limits."""
    from xrobot.arm.envs.spec import EnvSpec, env_args
    from xrobot.arm.retarget.shadow import ArmModel

    arm = ArmModel.build(env_args(EnvSpec(robot="Kinova3", controller="joint", task_id=4)))
    free = np.isinf(arm.range[1])
    assert free.tolist() == [True, False, True, False, True, False, True]
    step = 0.5 * arm.vel_per_action * arm.dt
    np.testing.assert_allclose(arm.advance(np.zeros(7), np.full(7, 0.5)), step)
    near = np.where(free, 3.1, arm.range[1] - 1e-4)  # past pi on a free joint: no wrap, no clip
    np.testing.assert_allclose(arm.advance(near, np.ones(7)), np.where(free, near + 2 * step, arm.range[1]))
    arm.env.close()


def test_the_target_turns_a_tilt_back_to_its_start_orientation(arms):
    """With the shadow at rest, the target's command is the joint expert's orientation servo: an
    angular velocity of ``ori_gain`` times the tilt from the episode's start orientation, and no
    translation."""
    ur_layout, states = _rollout(arms["UR5e"][1], 8)
    sawyer_env = arms["Sawyer"][1]
    layouts = {"Sawyer": _layout(sawyer_env, sawyer_env.reset(seed=0)), "UR5e": ur_layout}
    r = _retargeter(arms, "Sawyer", "UR5e", layouts)
    tgt, tl = arms["UR5e"][0], ur_layout.slices()
    angles = [np.arctan2(s[tl["robot0_joint_pos_sin"]], s[tl["robot0_joint_pos_cos"]]) for s in states]
    tgt.set(angles[0])
    start = tgt.site_pose().rotation()
    for state in states:
        r.shadow_state(state)
        out = r.target_action(np.zeros(8))
    tgt.set(angles[-1])
    now = tgt.site_pose().rotation()
    tilt_world = now.apply((now.inverse() @ start).log())
    assert np.linalg.norm(tilt_world) > 0.02  # the rollout tilted the hand
    twist = tgt.site_jacobian() @ (out[:6] * tgt.vel_per_action)
    want = tgt.p.ori_gain * tilt_world
    # the direction exactly; the size that, or less where a joint would exceed the controller's
    # range and the whole command is scaled down (as the joint expert's)
    assert twist[3:] @ want / (np.linalg.norm(twist[3:]) * np.linalg.norm(want)) > 0.999
    scale = np.linalg.norm(twist[3:]) / np.linalg.norm(want)
    assert (0.8 < scale < 1.01) and (scale > 0.99 or np.abs(out[:6]).max() == pytest.approx(1.0))
    assert np.linalg.norm(twist[:3]) < 1e-3  # m/s, beside ~0.2 rad/s: no translation to speak of


def test_a_jump_of_the_targets_joints_starts_a_new_episode(arms):
    """A new episode (the joints jump as no control step moves them) restarts the shadow from the
    source's own initial-pose solver, not from where the last episode left it."""
    ur_layout, first = _rollout(arms["UR5e"][1], 1, seed=3)
    _, second = _rollout(arms["UR5e"][1], 0, seed=4)
    sawyer_env = arms["Sawyer"][1]
    layouts = {"Sawyer": _layout(sawyer_env, sawyer_env.reset(seed=0)), "UR5e": ur_layout}
    r = _retargeter(arms, "Sawyer", "UR5e", layouts)
    for state in first:
        r.shadow_state(state)
        r.target_action(np.zeros(8))
    continued = r.shadow_state(second[0])
    fresh = _retargeter(arms, "Sawyer", "UR5e", layouts).shadow_state(second[0])
    np.testing.assert_allclose(continued, fresh, atol=1e-9)
    r.target_action(np.zeros(8))
    with pytest.raises(XRobotError, match="shadow_state first"):  # one action per state
        r.target_action(np.zeros(8))


def test_the_gripper_calibration_maps_one_robots_opening_onto_the_others():
    from xrobot.arm.retarget.shadow import GripperCalibration

    ur, sawyer = _calibration("UR5e"), _calibration("Sawyer")
    assert ur.opening(np.full(6, 0.1), np.zeros(6)) == pytest.approx((1.0, 0.0))
    assert ur.opening(np.full(6, 0.5), np.full(6, -0.4)) == pytest.approx((0.0, 1.0))
    q, qd = sawyer.fingers(*ur.opening(np.full(6, 0.3), np.full(6, 0.2)))
    np.testing.assert_allclose(q, [0.014, -0.014])  # half open
    np.testing.assert_allclose(qd, [-0.006, 0.006])  # closing at half the travel per second
    with pytest.raises(XRobotError, match="no finger joint moves"):
        GripperCalibration(open=[0.1, 0.2], held=[0.1, 0.2])


@pytest.mark.parametrize("options, message", [
    ({"controller": "osc", "cube_state": "full"}, r"--controller joint, got --controller osc$"),
    ({"controller": "joint", "cube_state": "relative"}, r"--cube-state full, got --cube-state relative$"),
    ({"controller": "joint", "cube_state": "full", "lam": 0.1}, r"^--lam \(lam=0.1\) is not an option of method 'retarget'"),
])
def test_retargeting_refuses_what_it_cannot_run_in_one_line(tmp_path, options, message):
    from xrobot.arm.transfer import TransferConfig

    with pytest.raises(XRobotError, match=message):
        TransferConfig(method="retarget", demos=2, out=str(tmp_path / "r"), **options).validate()
    assert not (tmp_path / "r").exists()


def test_retargeting_runs_end_to_end_and_its_checkpoint_alone_rebuilds_it(tmp_path):
    """A tiny run: the Sawyer's BC, a checkpoint that re-evaluates to the same episodes (the
    retargeting rebuilt from it alone), the Sawyer's own rate beside the UR5e's."""
    from xrobot.arm.retarget.modeling_retarget import LoadedRetarget
    from xrobot.arm.transfer import TransferConfig, evaluate_run, run_transfer
    from xrobot.methods import get_method, policy_from_run
    from xrobot.report import RunDir

    cfg = TransferConfig(controller="joint", method="retarget", cube_state="full", demos=2, align_epochs=2,
                         adapt_epochs=2, max_steps_per_epoch=5, episodes=1, source_episodes=1, video=0,
                         progress=False, device="cpu", seed=1, data_dir=str(tmp_path / "data"),
                         out=str(tmp_path / "run"))
    metrics = run_transfer(cfg)
    assert RunDir(cfg.out).read_status()["state"] == "complete"
    assert len(metrics["phases"]["bc"]["history"]["bc_loss"]) == 4  # align + adapt epochs
    assert metrics["evaluation"]["robot"] == "UR5e" and metrics["source_evaluation"]["robot"] == "Sawyer"
    policy = policy_from_run(cfg.out)
    assert isinstance(policy, LoadedRetarget) and policy.action_dims == [8, 7]
    assert policy.meta["domains"] == {"Sawyer": 0, "UR5e": 1}
    assert get_method("retarget").checkpoint_kind == "xrobot.arm.retarget"
    saved = metrics["phases"]["bc"]["gripper"]
    for d, robot_fingers in enumerate((2, 6)):
        open_pose, held_pose = policy.model.gripper(d)
        assert len(open_pose) == robot_fingers and np.allclose(open_pose, saved[d]["open"])
        assert np.allclose(held_pose, saved[d]["held"]) and not np.allclose(open_pose, held_pose)
    again = evaluate_run(cfg.out, episodes=1, video=0, seed=cfg.seed, progress=False, write=False)
    first = metrics["evaluation"]["episodes"][0]
    assert (again.episodes[0].length, again.episodes[0].closest_approach) == (first["length"], first["closest_approach"])
