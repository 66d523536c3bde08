"""The ant's 90-degree symmetry: one walking direction becomes all four (Maze-MR groundwork).

The ant of gymnasium-robotics' AntMaze (``gymnasium_robotics/envs/mujoco/assets/ant.xml``) has four
identical legs at 45, 135, 225 and 315 degrees of its torso frame (legs 1-4, joints ``hip_i``,
``ankle_i``) on a spherical torso, and the floor is a plane. So a quarter turn ``G`` is an exact
symmetry of the dynamics: turn the whole ant and the world by +90 degrees about z, then *relabel*
the legs so that leg i is called leg i+1 (4 becomes 1) -- the torso frame is re-chosen by -90
degrees so that the ant looks, to itself, as before. In coordinates:

* the torso's world position and linear velocity rotate by +90 degrees;
* its orientation quaternion is conjugated, ``r q r^-1`` (``r q`` turns it with the world,
  ``. r^-1`` re-chooses the body frame); a pure heading is unchanged, a tilt turns with the world;
* its angular velocity, which MuJoCo's free joint stores in the body frame, rotates by +90
  degrees (the coordinates of the same vector in the re-chosen frame);
* hip i's angle becomes hip i+1's; the ankle axes alternate between ``(-1, 1, 0)`` (legs 1, 3)
  and ``(1, 1, 0)`` (legs 2, 4), and in the re-chosen frame leg 1's axis is ``-(1, 1, 0)``: ankles
  1 and 3 change sign on the way to 2 and 4, ankles 2 and 4 keep it on the way to 3 and 1 (the
  joint ranges, 30..70 for ankles 1 and 4, -70..-30 for 2 and 3, and the initial pose agree);
* torques map like the angles they drive.

A trajectory mapped by ``G`` is a trajectory (``tests/test_ant_symmetry.py`` checks it against
MuJoCo to 1e-9 over 50 physics steps; after hundreds of steps round-off grows chaotically, as it
does between any two runs that differ in the last bit). Hence a policy that walks +x, fed the
observation turned by ``-k`` and with its action turned back by ``+k``, walks in direction k --
the paper's "one cell up, down, left or right" controller needs training for one direction only.

Observation layout (AntMaze ``observation``, ``include_cfrc_ext_in_observation=False``; 27 dims)::

    qpos[2:15]  z, quat (w, x, y, z), hip_1, ankle_1, hip_2, ankle_2, hip_3, ankle_3, hip_4, ankle_4
    qvel[0:14]  vx, vy, vz (world), wx, wy, wz (body), the eight joint velocities, same order

Action layout (the XML's actuator order): ``hip_4, ankle_4, hip_1, ankle_1, hip_2, ankle_2, hip_3,
ankle_3``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["OBS_DIM", "ACTION_DIM", "JOINT_SIGN", "rotate_qpos", "rotate_qvel", "rotate_obs",
           "rotate_action", "quarter_turns_to"]

OBS_DIM = 27
ACTION_DIM = 8
#: Sign an ankle angle takes when leg i (1-4) is carried onto leg i+1 by a +90 degree turn.
ANKLE_SIGN = np.array([-1.0, 1.0, -1.0, 1.0])
#: Per joint of the qpos order (hip_1, ankle_1, ..., hip_4, ankle_4): the sign under one turn.
JOINT_SIGN = np.stack([np.ones(4), ANKLE_SIGN], axis=1).reshape(-1)
#: Leg of each actuator, in the XML's actuator order (legs 0-based), and whether it is an ankle.
_ACTUATOR_LEG = np.array([3, 3, 0, 0, 1, 1, 2, 2])
_ACTUATOR_IS_ANKLE = np.array([0, 1, 0, 1, 0, 1, 0, 1], dtype=bool)
#: Unit direction of each quarter turn count: 0 +x, 1 +y, 2 -x, 3 -y.
DIRECTIONS = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])


def _turns(k: int) -> int:
    return int(k) % 4


def _rotate_joints(joints: np.ndarray, k: int) -> np.ndarray:
    """Joint values ``[..., 8]`` (hip_1, ankle_1, ..., ankle_4) after ``k`` quarter turns."""
    out = np.array(joints, dtype=np.float64, copy=True)
    for _ in range(_turns(k)):
        legs = out.reshape(*out.shape[:-1], 4, 2) * JOINT_SIGN.reshape(4, 2)
        out = np.roll(legs, 1, axis=-2).reshape(out.shape)  # leg i's values move to leg i+1
    return out


def _rot2(k: int) -> np.ndarray:
    c, s = np.round(np.cos(np.pi / 2 * k)), np.round(np.sin(np.pi / 2 * k))
    return np.array([[c, -s], [s, c]])


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def _rotate_quat(q: np.ndarray, k: int) -> np.ndarray:
    """``r q r^-1``: the world turns by r (``r q``) and the body frame is relabelled by r^-1."""
    half = np.pi / 4 * _turns(k)
    r = np.broadcast_to(np.array([np.cos(half), 0.0, 0.0, np.sin(half)]), np.shape(q))
    r_inv = r * np.array([1.0, -1.0, -1.0, -1.0])
    return _quat_mul(_quat_mul(r, q), r_inv)


def rotate_qpos(qpos: np.ndarray, k: int) -> np.ndarray:
    """The ant's ``qpos [..., 15]`` (x, y, z, quat, 8 joints) in a world turned ``k`` x 90 deg."""
    qpos = np.asarray(qpos, dtype=np.float64)
    out = np.empty_like(qpos)
    out[..., :2] = qpos[..., :2] @ _rot2(k).T
    out[..., 2] = qpos[..., 2]
    out[..., 3:7] = _rotate_quat(qpos[..., 3:7], k)
    out[..., 7:15] = _rotate_joints(qpos[..., 7:15], k)
    return out


def rotate_qvel(qvel: np.ndarray, k: int) -> np.ndarray:
    """The ant's ``qvel [..., 14]`` after ``k`` quarter turns: the world linear velocity turns with
    the world, the body-frame angular velocity turns with the relabelled body frame."""
    qvel = np.asarray(qvel, dtype=np.float64)
    out = np.array(qvel, copy=True)
    out[..., :2] = qvel[..., :2] @ _rot2(k).T
    out[..., 3:5] = qvel[..., 3:5] @ _rot2(k).T
    out[..., 6:14] = _rotate_joints(qvel[..., 6:14], k)
    return out


def rotate_obs(obs: np.ndarray, k: int) -> np.ndarray:
    """An AntMaze observation ``[..., 27]`` (qpos[2:] + qvel) as seen after ``k`` quarter turns."""
    obs = np.asarray(obs, dtype=np.float64)
    if obs.shape[-1] != OBS_DIM:
        raise ValueError(f"ant observations have {OBS_DIM} components, got {obs.shape[-1]}")
    out = np.empty_like(obs)
    out[..., 0] = obs[..., 0]
    out[..., 1:5] = _rotate_quat(obs[..., 1:5], k)
    out[..., 5:13] = _rotate_joints(obs[..., 5:13], k)
    out[..., 13:27] = rotate_qvel(obs[..., 13:27], k)
    return out


def rotate_action(action: np.ndarray, k: int) -> np.ndarray:
    """Actuator commands ``[..., 8]`` (XML actuator order) after ``k`` quarter turns."""
    action = np.asarray(action, dtype=np.float64)
    if action.shape[-1] != ACTION_DIM:
        raise ValueError(f"ant actions have {ACTION_DIM} components, got {action.shape[-1]}")
    joints = np.empty_like(action)  # actuator order -> qpos joint order (leg-major, hip then ankle)
    joints[..., 2 * _ACTUATOR_LEG + _ACTUATOR_IS_ANKLE] = action
    turned = _rotate_joints(joints, k)
    return turned[..., 2 * _ACTUATOR_LEG + _ACTUATOR_IS_ANKLE]


def quarter_turns_to(direction: np.ndarray) -> int:
    """Quarter turns that carry +x onto the grid direction nearest ``direction`` (0 +x, 1 +y, 2 -x,
    3 -y): a +x walker walks ``direction`` when its observation is rotated by ``-k`` and its
    action by ``+k``."""
    d = np.asarray(direction, dtype=np.float64)
    return int(np.argmax(DIRECTIONS @ d))
