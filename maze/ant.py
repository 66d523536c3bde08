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

import functools
import json
from pathlib import Path

import numpy as np

__all__ = ["OBS_DIM", "ACTION_DIM", "WALKER_OBS_DIM", "TARGET_SPEED", "MAX_STEER", "learner_input", "JOINT_SIGN",
           "DIRECTIONS", "AntWalkEnv", "AntWalker", "ant_xml_path", "rotate_qpos", "rotate_qvel", "rotate_obs",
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
    """An AntMaze observation ``[..., 27]`` (qpos[2:] + qvel) as seen after ``k`` quarter turns.

    Every part of the map is linear (the conjugation ``r q r^-1`` too), so it is one cached
    27 x 27 signed permutation: a matmul per call, which matters in an RL loop."""
    obs = np.asarray(obs, dtype=np.float64)
    if obs.shape[-1] != OBS_DIM:
        raise ValueError(f"ant observations have {OBS_DIM} components, got {obs.shape[-1]}")
    return obs @ _obs_matrix(_turns(k)).T


@functools.lru_cache(maxsize=4)
def _obs_matrix(k: int) -> np.ndarray:
    return np.stack([_rotate_obs_explicit(e, k) for e in np.eye(OBS_DIM)], axis=1)


@functools.lru_cache(maxsize=4)
def _action_matrix(k: int) -> np.ndarray:
    return np.stack([_rotate_action_explicit(e, k) for e in np.eye(ACTION_DIM)], axis=1)


def _rotate_obs_explicit(obs: np.ndarray, k: int) -> np.ndarray:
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
    return action @ _action_matrix(_turns(k)).T


def _rotate_action_explicit(action: np.ndarray, k: int) -> np.ndarray:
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


# ---- an ant walking a commanded heading on open floor ---------------------------------------------
HEALTHY_Z = (0.2, 1.0)  # Ant-v5's healthy_z_range: outside it the ant has flipped or jumped
FRAME_SKIP = 5          # AntMaze's: 5 physics steps of 0.01 s per control step
CTRL_COST = 0.5         # Ant-v5's ctrl_cost_weight
#: Walking speed the walker is trained to hold (m/s). The task's own measurement: a walker
#: rewarded for raw forward speed reaches ~3 m/s and flips over on the maze's sharp turns; an
#: AntMaze cell is 4 m and medium's longest path (~12 cells) takes ~35 s of its 50 s at this speed.
TARGET_SPEED = 1.5
#: Steering range of the learner's command, radians either side of +x. The 90-degree symmetry
#: covers the rest; +-60 (not +-45) leaves room for hysteresis when the planner picks the turn.
MAX_STEER = np.pi / 3
#: Learner input: the turned 27-D observation, then the command's (cos, sin) in its frame.
WALKER_OBS_DIM = OBS_DIM + 2


def ant_xml_path() -> Path:
    """The AntMaze ant (gymnasium-robotics' asset): the same body the maze runs, on a plane."""
    from maze.envs import import_gymnasium_robotics

    return Path(import_gymnasium_robotics().__file__).parent / "envs" / "mujoco" / "assets" / "ant.xml"


def learner_input(obs: np.ndarray, k: int, heading: np.ndarray) -> np.ndarray:
    """What the +x learner sees: the AntMaze observation turned by ``-k`` quarter turns, then the
    commanded world heading (a unit 2-vector) in the same turned frame."""
    u = np.asarray(heading, dtype=np.float64) @ _rot2(-_turns(k)).T
    return np.concatenate([rotate_obs(obs, -k), u], axis=-1)


class AntWalkEnv:
    """The maze's ant on open floor, rewarded for walking a commanded heading at ``TARGET_SPEED``.

    Defaults: the shipped walker's recipe (``reward="progress"``, ``steer=0``, switches every
    100-300 steps); the steerable ``reward="tracking"`` variant is described first.

    A command is a world heading ``R(k * 90 deg + theta) x`` with ``k`` in 0-3 and
    ``|theta| <= MAX_STEER``. The learner sees the world turned by ``-k`` (``learner_input``) and its
    action is turned back by ``+k``; by the symmetry above this is exactly a learner that only ever
    steers within ``MAX_STEER`` of +x. Commands change every ``switch_every`` steps (uniform), with
    ``k`` redrawn (sharp turns and reversals, as on a maze path) and ``theta`` redrawn (steering).
    Reward per step: ``TARGET_SPEED - |v - TARGET_SPEED * heading|`` (velocity tracking: no gain
    from going faster than the corridor allows) + 1 (alive) - 0.5 |a|^2 (Ant-v5's control cost).
    The episode ends when the torso leaves ``HEALTHY_Z`` (flipped) or after ``horizon`` steps.

    ``reward="progress"`` instead pays the speed along the heading up to ``speed`` (Ant-v5's forward
    reward, capped) minus half the sideways speed; ``steer`` (radians) bounds theta (0: the four
    grid directions only, the paper's "one cell up, down, left or right").
    """

    REWARDS = ("tracking", "progress")

    def __init__(self, horizon: int = 1000, switch_every: tuple[int, int] | None = (100, 300),
                 reset_noise: float = 0.1, seed: int = 0, steer: float = 0.0,
                 reward: str = "progress", speed: float = TARGET_SPEED):
        import mujoco

        self._mj = mujoco
        self.model = mujoco.MjModel.from_xml_path(str(ant_xml_path()))
        self.data = mujoco.MjData(self.model)
        self.dt = self.model.opt.timestep * FRAME_SKIP
        self.horizon, self.switch_every, self.reset_noise = horizon, switch_every, reset_noise
        self.rng = np.random.default_rng(seed)
        self.k, self.t, self._next_switch = 0, 0, None
        self.heading = DIRECTIONS[0]
        self.tracking_error = 0.0
        if reward not in self.REWARDS:
            raise ValueError(f"unknown reward {reward!r}; valid choices: {', '.join(self.REWARDS)}")
        if not 0.0 <= steer <= MAX_STEER:
            raise ValueError(f"steer {steer!r} outside 0..{MAX_STEER:.3f} rad")
        self.steer, self.reward_kind, self.speed = float(steer), reward, float(speed)

    def _raw_obs(self) -> np.ndarray:
        return np.concatenate([self.data.qpos[2:], self.data.qvel]).astype(np.float64)

    def obs(self) -> np.ndarray:
        return learner_input(self._raw_obs(), self.k, self.heading)

    def _new_command(self) -> None:
        self.k = int(self.rng.integers(4))
        theta = np.pi / 2 * self.k + (self.rng.uniform(-self.steer, self.steer) if self.steer else 0.0)
        self.heading = np.array([np.cos(theta), np.sin(theta)])
        self._next_switch = (None if self.switch_every is None
                             else self.t + int(self.rng.integers(*self.switch_every)))

    def reset(self) -> np.ndarray:
        m, d = self.model, self.data
        self._mj.mj_resetData(m, d)
        d.qpos[:] = m.qpos0 + self.rng.uniform(-self.reset_noise, self.reset_noise, m.nq)
        d.qpos[3:7] /= np.linalg.norm(d.qpos[3:7])
        d.qvel[:] = self.reset_noise * self.rng.standard_normal(m.nv)
        self._mj.mj_forward(m, d)
        self.t = 0
        self._new_command()
        return self.obs()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool]:
        """Returns (obs, reward, terminated, truncated) for a learner's (+x frame) action."""
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        xy = self.data.qpos[:2].copy()
        self.data.ctrl[:] = rotate_action(a, self.k)
        for _ in range(FRAME_SKIP):
            self._mj.mj_step(self.model, self.data)
        self.t += 1
        velocity = (self.data.qpos[:2] - xy) / self.dt
        self.commanded_velocity = float(velocity @ self.heading)  # m/s along the command
        self.tracking_error = float(np.linalg.norm(velocity - self.speed * self.heading))
        if self.reward_kind == "tracking":
            task = self.speed - self.tracking_error
        else:
            sideways = abs(float(velocity @ np.array([-self.heading[1], self.heading[0]])))
            task = min(self.commanded_velocity, self.speed) - 0.5 * sideways
        reward = task + 1.0 - CTRL_COST * float(np.square(a).sum())
        z = self.data.qpos[2]
        terminated = not (HEALTHY_Z[0] <= z <= HEALTHY_Z[1]) or not np.isfinite(self.data.qpos).all()
        if self._next_switch is not None and self.t >= self._next_switch:
            self._new_command()
        return self.obs(), reward, terminated, self.t >= self.horizon


class AntWalker:
    """A trained walker (``scripts/train_ant_walker.py``'s ``.npz``) that walks any heading:
    ``act(obs, heading)`` picks the quarter turn ``k`` nearest the heading (keeping the previous
    one while the heading is within max(trained steering, 55 deg) of it: no relabelling back and
    forth on a diagonal), clips the heading to the steering range it was trained on (0: the grid
    direction itself), runs the actor's mean network on ``learner_input`` (numpy only,
    deterministic) and turns the action back.
    """

    def __init__(self, path: str | Path):
        with np.load(path, allow_pickle=False) as f:
            self.obs_mean, self.obs_var = f["obs_mean"].astype(np.float64), f["obs_var"].astype(np.float64)
            n = sum(1 for key in f.files if key.startswith("W"))
            self.layers = [(f[f"W{i}"].astype(np.float64), f[f"b{i}"].astype(np.float64)) for i in range(n)]
            self.info = json.loads(str(f["info"]))
        if self.layers[0][0].shape[1] != WALKER_OBS_DIM or self.layers[-1][0].shape[0] != ACTION_DIM:
            raise ValueError(f"{path}: not an ant walker ({self.layers[0][0].shape[1]} inputs, "
                             f"{self.layers[-1][0].shape[0]} outputs; expected {WALKER_OBS_DIM}, {ACTION_DIM})")
        self.k: int | None = None
        #: the steering range it was trained on (0: grid directions only); it keeps its quarter turn
        #: while the heading is within max(steer, 55 deg) of it, so a diagonal does not flip it
        self.steer = float(np.deg2rad(self.info.get("args", {}).get("steer_deg", np.rad2deg(MAX_STEER))))
        self.keep = max(self.steer, float(np.deg2rad(55.0)))

    def reset(self) -> None:
        """Forget the quarter turn in use (call at the start of an episode)."""
        self.k = None

    def learner_action(self, x_in: np.ndarray) -> np.ndarray:
        """The network on ``learner_input``: ``[..., 29] -> [..., 8]`` in the learner's frame."""
        x = np.clip((x_in - self.obs_mean) / np.sqrt(self.obs_var + 1e-8), -10, 10)
        for i, (w, b) in enumerate(self.layers):
            # einsum's own loop, not BLAS: for one 256-wide row per step, OpenBLAS's threads cost
            # ~6 ms a call on this 2-core machine when the other core is busy (measured with
            # cProfile during collection), against ~0.05 ms here
            x = np.einsum("...i,oi->...o", x, w) + b
            if i < len(self.layers) - 1:
                x = np.tanh(x)
        return np.clip(x, -1.0, 1.0)

    def turn_for(self, heading: np.ndarray) -> int:
        h = np.asarray(heading, dtype=np.float64)
        if self.k is not None:
            u = h @ _rot2(-self.k).T
            if u[0] > 0 and abs(np.arctan2(u[1], u[0])) <= self.keep:
                return self.k
        self.k = quarter_turns_to(h)
        return self.k

    def act(self, obs: np.ndarray, heading: np.ndarray) -> np.ndarray:
        """Actuator commands that walk the ant along the world ``heading`` (any 2-vector)."""
        h = np.asarray(heading, dtype=np.float64)
        h = h / max(np.linalg.norm(h), 1e-9)
        k = self.turn_for(h)
        angle = np.clip(np.arctan2(*(h @ _rot2(-k).T)[::-1]), -self.steer, self.steer)  # in k's frame
        h = np.array([np.cos(angle), np.sin(angle)]) @ _rot2(k).T
        return rotate_action(self.learner_action(learner_input(obs, k, h)), k)
