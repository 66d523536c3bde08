"""Which robots the Lift domain supports, and the robosuite 1.5.2 model fixes each one needs.

Every fix here was measured on robosuite 1.5.2 / MuJoCo 3.9 and has a test in
``tests/test_envs_physics.py``.
"""

from __future__ import annotations

from xrobot.errors import bad_choice

__all__ = ["SUPPORTED_ROBOTS", "CONTROLLERS", "check_robot", "check_controller"]

# Single-arm, fixed-base robots that robosuite 1.5.2 ships. Baxter and GR1 are bimanual, PandaOmron
# and Tiago are mobile, PandaDex* carry dexterous hands and XArm7 has no default gripper that
# closes on the cube with the GRIP controller: Lift's one-arm, one-gripper setting does not fit them.
SUPPORTED_ROBOTS = ("Sawyer", "UR5e", "Panda", "IIWA", "Jaco", "Kinova3")

# Arm controllers. ``osc``: robosuite OSC_POSITION, action = [dx, dy, dz, gripper] in [-1, 1], the
# paper's action space, identical for every robot. ``joint``: JOINT_POSITION deltas, action =
# [dq_1..dq_n, gripper], so robots with different numbers of joints have different action sizes.
CONTROLLERS = {"osc": "OSC_POSITION", "joint": "JOINT_POSITION"}

# robosuite's Robotiq85 finger actuators have kp=20: at that gain the fingers stall about 3 cm open
# on the 4 cm cube and UR5e cannot hold it (0/5 lifts at the centre task measured). kp=100 closes
# them fully on the cube.
ROBOTIQ_FINGER_KP = 100.0
ROBOTIQ_FINGER_ACTUATORS = ("finger_1", "finger_2")

# Sawyer's link0 collision sphere (body right_l0) touches the base cylinder (right_arm_base_link) at
# the home pose: the contact's friction locks joint j0, so grasps come slowly and tilted. The two
# bodies can never meaningfully collide, so their contact is excluded.
SAWYER_EXCLUDED_CONTACTS = (("right_arm_base_link", "right_l0"),)


def check_robot(robot: str) -> str:
    if robot not in SUPPORTED_ROBOTS:
        raise bad_choice("robot", robot, SUPPORTED_ROBOTS)
    return robot


def check_controller(controller: str) -> str:
    if controller not in CONTROLLERS:
        raise bad_choice("controller", controller, CONTROLLERS)
    return controller
