"""Which robots the Lift domain supports, and the robosuite 1.5.2 model fixes each one needs.

Every fix here was measured on robosuite 1.5.2 / MuJoCo 3.9 and has a test in
``tests/test_envs_physics.py``.
"""

from __future__ import annotations

from xrobot.errors import bad_choice

__all__ = ["SUPPORTED_ROBOTS", "NO_EXPERT_ROBOTS", "CONTROLLERS", "MODEL_VERSION", "JACO_GRIPPER_SPEED",
           "check_robot", "check_controller"]

# Single-arm, fixed-base robots that robosuite 1.5.2 ships. Baxter and GR1 are bimanual, PandaOmron
# and Tiago are mobile, PandaDex* carry dexterous hands and XArm7 has no default gripper that
# closes on the cube with the GRIP controller: Lift's one-arm, one-gripper setting does not fit them.
SUPPORTED_ROBOTS = ("Sawyer", "UR5e", "Panda", "IIWA", "Jaco", "Kinova3")

# Robots whose gripper the scripted expert cannot lift the cube with; their envs work, collecting
# demonstrations on them is refused. None since the Jaco gripper fix (JACO_GRIPPER_SPEED).
NO_EXPERT_ROBOTS: tuple[str, ...] = ()

# Arm controllers. ``osc``: robosuite OSC_POSITION, action = [dx, dy, dz, gripper] in [-1, 1], the
# paper's action space, identical for every robot. ``joint``: JOINT_POSITION deltas, action =
# [dq_1..dq_n, gripper], so robots with different numbers of joints have different action sizes.
CONTROLLERS = {"osc": "OSC_POSITION", "joint": "JOINT_POSITION"}

# robosuite's Robotiq85 finger actuators have kp=20: at that gain the fingers stall about 3 cm open
# on the 4 cm cube and UR5e cannot hold it (0/5 lifts at the centre task measured). kp=100 closes
# them fully on the cube.
ROBOTIQ_FINGER_KP = 100.0
ROBOTIQ_FINGER_ACTUATORS = ("finger_1", "finger_2")

# robosuite's Robotiq85 finger joints have neither damping nor armature, and the gripper's reset
# state lies outside their ranges: under the compliant JOINT_POSITION arm (and under a learned
# policy's intermediate gripper commands) the linkage starts a growing ~100 Hz oscillation that
# flings the cube or ends in a MuJoCo state reset (bad QACC at a finger DOF). Damping 0.1 on the
# six finger joints removes it (UR5e expert 180/180 in joint and in OSC mode, fully open). An
# armature of 1e-3 instead would make every grasp slip.
ROBOTIQ_FINGER_DAMPING = 0.1

# robosuite 1.5.2's JacoThreeFingerGripper moves its command by 0.01 per control step (every other
# gripper: 0.2), so the fingers need ~100 steps (5 s) to close: the scripted expert's 10 closing
# steps moved them 5 % of their range and the cube was never held (0/15 OSC, 0/15 joint, tasks 0, 4,
# 8). At 0.2, as the other grippers, the expert lifts it (15/15 joint; OSC 12/15, the misses at
# the corner task 0, where the cube slips out of the three fingers as the fast OSC lift starts;
# at half the OSC gain, xrobot.arm.experts.ROBOT_PARAMS, 45/45 over tasks 0-8). Not a simulation-
# model change that any demo file could hold: Jaco demos were refused before this fix, so
# MODEL_VERSION stays.
JACO_GRIPPER_SPEED = 0.2

# Sawyer's link0 collision sphere (body right_l0) touches the base cylinder (right_arm_base_link) at
# the home pose: the contact's friction locks joint j0, so grasps come slowly and tilted. The two
# bodies can never meaningfully collide, so their contact is excluded.
SAWYER_EXCLUDED_CONTACTS = (("right_arm_base_link", "right_l0"),)


# Bumped whenever a fix changes the simulated dynamics: demonstrations are only valid for the
# model they were collected on, so files and checkpoints record it and mismatches are refused.
#   1: Robotiq85 finger kp 100; Sawyer link0/base contact excluded
#   2: + Robotiq85 finger damping 0.1; cube size fixed by seeding robosuite (it drew 2.0-2.2 cm
#      half-sizes from an unseeded generator, differing between processes)
#   3: + the arm controllers run compiled (xrobot.arm.envs.control_loop): robosuite's OSC and
#      joint-position laws, the OSC's matrix inverses by Cholesky where robosuite takes SVD
#      pseudo-inverses (the same inverses up to rounding, which a contact-rich trajectory
#      amplifies), and every policy step's controller update taken from the current state
#      (robosuite reused, at the first step after a reset, the update it made when building the
#      controller, before the gripper and the cube were placed); the simulated model is the one
#      its saved XML (the demo files' model_file) compiles to, which MuJoCo's XML writer had
#      rounded (armatures, inertias), so that a replay from model_file simulates the same model
MODEL_VERSION = 3

# robosuite's own generator seed: it draws the cube size (Lift: half-size 2.0-2.2 cm); nothing else
# of Lift's randomness is used (cube placement and arm start are xrobot's, seeded per episode).
ROBOSUITE_SEED = 0


def check_robot(robot: str) -> str:
    if robot not in SUPPORTED_ROBOTS:
        raise bad_choice("robot", robot, SUPPORTED_ROBOTS)
    return robot


def check_controller(controller: str) -> str:
    if controller not in CONTROLLERS:
        raise bad_choice("controller", controller, CONTROLLERS)
    return controller
