"""The paper's maze settings (Sec. 5.1, App. C.1): which two domains each one transfers between.

A *domain* is one agent in one maze with one way of seeing and driving it:

    name               agent  dynamics  obs transform  action transform  used by
    point              point  force     identity       identity          O, OA (source); D (target)
    point-swap         point  force     swap_xy        identity          O (target)
    point-swap-neg     point  force     swap_xy        negate            OA (target)
    point-noinertia    point  velocity  identity       identity          D (source)
    point-noinertia-swap  point  velocity  swap_xy     identity          MR (source)
    ant                ant    torque    identity       identity          MR (target)

and a *setting* is an ordered (source, target) pair of domains plus the model preset it trains with:

    O   Maze2D-O   point -> point-swap          the target sees x and y swapped (obs and velocity)
    OA  Maze2D-OA  point -> point-swap-neg      as O, and the target's actions are negated
    D   Maze-D     point-noinertia -> point     the source has no inertia: its action *is* its velocity
    MR  Maze-MR    point-noinertia-swap -> ant  the target is the AntMaze ant (29-D obs, 8 torques);
                   the source sees x and y reversed w.r.t. the ant (App. C.1: so that nothing
                   about position leaks through the raw inputs without alignment)

The domains' data files are keyed by domain, not by setting: ``point`` is the same domain in O, OA
and D, so its demonstrations are collected once per maze and shared (:mod:`maze.collect`).

Transforms act on the agent's *native* observation (for the point ``(x, y, vx, vy)``, world frame)
and on its native action (world-frame force or velocity command in [-1, 1]):

- ``swap_xy``: exchange the x and y components of position and of velocity (its own inverse);
- ``negate``: ``a_domain = -a_world`` (its own inverse).

Dynamics:

- ``force``: gymnasium-robotics' point mass as it is (2-D force, gear 100, damping 1, speed
  clipped to 5 m/s, 100 Hz): the action sets the acceleration, so the point has inertia.
- ``torque``: the AntMaze ant as it is (gymnasium's Ant-v5 body, 8 hip/ankle torques in [-1, 1],
  gear 150, 5 physics steps of 0.01 s per control step). Its native observation is the 29-D
  ``(x, y) + qpos[2:15] + qvel`` of :mod:`maze.ant`'s layout (``include_cfrc_ext_in_observation=
  False``, as in the paper).
- ``velocity`` (no inertia): before every physics step the joint velocity is *set* to
  ``VELOCITY_SCALE * action`` (m/s), with actuator force 0 and joint damping 0. With no force,
  no damping and no gravity MuJoCo's acceleration in free space is exactly 0, so the semi-implicit
  Euler step moves the point by exactly ``dt * VELOCITY_SCALE * action``; against a wall the
  contact constraint still produces the acceleration that stops it, so walls block as before.
  Setting qvel each step (rather than a velocity actuator, which is a first-order servo with its
  own lag, i.e. inertia again) is why the displacement depends on the current action alone, and
  why nothing can build up: the velocity is overwritten every step, so there is no state to
  diverge. The observed velocity is MuJoCo's after the step: the commanded one in free space, its
  wall-tangent part (or 0) at a wall.

Mazes: ``umaze`` (7 free cells) and ``medium`` (26 free cells); the point runs PointMaze_*-v3
(cells 1 m, horizon 300 / 600), the ant AntMaze_*-v5 (cells 4 m, horizon 700 / 1000, the paper's);
cell ids are listed in :mod:`maze.envs`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from xrobot.errors import XRobotError, bad_choice

__all__ = ["SOURCE", "TARGET", "AgentDef", "AgentMaze", "DomainDef", "MazeDef", "Setting", "AGENTS", "DOMAINS", "MAZES", "SETTINGS",
           "OBS_TRANSFORMS", "ACTION_TRANSFORMS", "DYNAMICS", "VELOCITY_SCALE",
           "get_setting", "get_domain", "get_maze", "available_settings"]

#: Domain ids of a setting's source and target in the models, data and checkpoints.
SOURCE, TARGET = 0, 1

#: m/s of the no-inertia point at |action| = 1 (per axis). Chosen so that its P-controlled expert
#: needs about as many steps per episode as the force point's waypoint expert (umaze ~73 vs ~68,
#: medium ~141 vs ~133, measured with maze.experts.measure_expert), i.e. the two domains' episodes
#: cover the maze at the same pace; at 5 m/s (the force point's speed clip) they take ~44 / ~85.
VELOCITY_SCALE = 3.0

DYNAMICS = ("force", "velocity", "torque")
OBS_TRANSFORMS = ("identity", "swap_xy")
ACTION_TRANSFORMS = ("identity", "negate")


@dataclass(frozen=True)
class AgentDef:
    """An agent's native observation and action: sizes, the layout keys it is stored under, and
    where its world-frame x/y position and velocity sit (what ``swap_xy`` exchanges)."""

    name: str
    obs_keys: tuple[str, ...]
    obs_sizes: tuple[int, ...]
    action_dim: int
    xy_pos: tuple[int, int]
    xy_vel: tuple[int, int]

    @property
    def obs_dim(self) -> int:
        return sum(self.obs_sizes)


AGENTS: dict[str, AgentDef] = {
    # obs (x, y, vx, vy): stored as obs/pos [T, 2] and obs/vel [T, 2] in the domain's own frame
    "point": AgentDef("point", ("pos", "vel"), (2, 2), 2, (0, 1), (2, 3)),
    # obs (x, y) + qpos[2:15] + qvel (maze.ant's layout): obs/pos [T, 2], obs/qpos [T, 13],
    # obs/qvel [T, 14]; x/y velocity are qvel's first two entries (world frame)
    "ant": AgentDef("ant", ("pos", "qpos", "qvel"), (2, 13, 14), 8, (0, 1), (15, 16)),
}


@dataclass(frozen=True)
class AgentMaze:
    """One agent's gymnasium-robotics env of a maze."""

    env_id: str
    horizon: int
    """Step limit of an episode (the registered env's max_episode_steps; paper: point 300 / 600,
    ant 700 / 1000)."""
    scale: float
    """Metres per cell (the env's ``maze_size_scaling``)."""


@dataclass(frozen=True)
class MazeDef:
    name: str
    agents: dict[str, AgentMaze]

    def for_agent(self, agent: str) -> AgentMaze:
        if agent not in self.agents:
            raise bad_choice(f"agent of maze {self.name!r}", agent, self.agents)
        return self.agents[agent]


MAZES: dict[str, MazeDef] = {
    "umaze": MazeDef("umaze", {"point": AgentMaze("PointMaze_UMaze-v3", 300, 1.0),
                               "ant": AgentMaze("AntMaze_UMaze-v5", 700, 4.0)}),
    "medium": MazeDef("medium", {"point": AgentMaze("PointMaze_Medium-v3", 600, 1.0),
                                 "ant": AgentMaze("AntMaze_Medium-v5", 1000, 4.0)}),
}


@dataclass(frozen=True)
class DomainDef:
    """One agent seen and driven one way (see the module docstring's table)."""

    name: str
    agent: str = "point"
    dynamics: str = "force"
    obs_transform: str = "identity"
    action_transform: str = "identity"

    @property
    def agent_def(self) -> AgentDef:
        return AGENTS[self.agent]

    @property
    def controller(self) -> str:
        """The demo files' ``controller`` attribute: what the action means in this domain."""
        return self.dynamics + ("-negated" if self.action_transform == "negate" else "")

    # ---- transforms (native <-> domain); each works on [n] or [T, n] arrays ---------------------
    def _perm(self) -> np.ndarray:
        a = self.agent_def
        perm = np.arange(a.obs_dim)
        if self.obs_transform == "swap_xy":
            for i, j in (a.xy_pos, a.xy_vel):
                perm[i], perm[j] = j, i
        return perm

    def obs_from_native(self, native: np.ndarray) -> np.ndarray:
        """What this domain observes of the agent's native (world-frame) observation."""
        return np.asarray(native)[..., self._perm()]

    def obs_to_native(self, obs: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`obs_from_native` (the permutations used are involutions)."""
        perm = self._perm()
        inv = np.empty_like(perm)
        inv[perm] = np.arange(len(perm))
        return np.asarray(obs)[..., inv]

    def action_to_native(self, action: np.ndarray) -> np.ndarray:
        """The native (world-frame) action a domain action stands for."""
        action = np.asarray(action, dtype=np.float64)
        return -action if self.action_transform == "negate" else action

    def action_from_native(self, native: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`action_to_native` (``negate`` is its own inverse)."""
        native = np.asarray(native, dtype=np.float64)
        return -native if self.action_transform == "negate" else native

    def validate(self) -> "DomainDef":
        if self.agent not in AGENTS:
            raise bad_choice("agent", self.agent, AGENTS)
        for what, value, choices in (("dynamics", self.dynamics, DYNAMICS),
                                     ("obs transform", self.obs_transform, OBS_TRANSFORMS),
                                     ("action transform", self.action_transform, ACTION_TRANSFORMS)):
            if value not in choices:
                raise bad_choice(what, value, choices)
        return self

    def to_dict(self) -> dict:
        return asdict(self)


DOMAINS: dict[str, DomainDef] = {d.name: d.validate() for d in (
    DomainDef("point"),
    DomainDef("point-swap", obs_transform="swap_xy"),
    DomainDef("point-swap-neg", obs_transform="swap_xy", action_transform="negate"),
    DomainDef("point-noinertia", dynamics="velocity"),
    DomainDef("point-noinertia-swap", dynamics="velocity", obs_transform="swap_xy"),
    DomainDef("ant", agent="ant", dynamics="torque"),
)}


@dataclass(frozen=True)
class Setting:
    """A transfer problem: source domain (has target-task demos) -> target domain (zero-shot)."""

    key: str
    title: str
    source: str
    target: str
    preset: str
    """``xrobot.methods.latent.AlignConfig`` preset (App. C.3): Maze2D uses ``paper``, Maze-D ``maze-d``,
    Maze-MR ``maze-mr``."""
    correspondence: bool
    """Whether a ground-truth state correspondence exists (O, OA), so Table 1's score is defined."""
    available: bool = True
    note: str = ""
    mazes: tuple[str, ...] = field(default=("umaze", "medium"))

    @property
    def source_domain(self) -> DomainDef:
        return get_domain(self.source)

    @property
    def target_domain(self) -> DomainDef:
        return get_domain(self.target)

    @property
    def domains(self) -> tuple[DomainDef, DomainDef]:
        return self.source_domain, self.target_domain

    def corresponding_target_obs(self, source_obs: np.ndarray) -> np.ndarray:
        """The target domain's observation of the same world state as ``source_obs`` (O, OA)."""
        if not self.correspondence:
            raise XRobotError(f"setting {self.key} ({self.title}) has no known state correspondence; "
                              f"only {', '.join(k for k, s in SETTINGS.items() if s.correspondence)} do")
        return self.target_domain.obs_from_native(self.source_domain.obs_to_native(source_obs))

    def corresponding_target_action(self, source_action: np.ndarray) -> np.ndarray:
        if not self.correspondence:
            raise XRobotError(f"setting {self.key} ({self.title}) has no known action correspondence")
        return self.target_domain.action_from_native(self.source_domain.action_to_native(source_action))

    def to_dict(self) -> dict:
        return {"key": self.key, "title": self.title, "source": self.source_domain.to_dict(),
                "target": self.target_domain.to_dict(), "preset": self.preset,
                "correspondence": self.correspondence}


SETTINGS: dict[str, Setting] = {s.key: s for s in (
    Setting("O", "Maze2D-O", "point", "point-swap", "paper", correspondence=True),
    Setting("OA", "Maze2D-OA", "point", "point-swap-neg", "paper", correspondence=True),
    Setting("D", "Maze-D", "point-noinertia", "point", "maze-d", correspondence=False),
    # paper C.1: the point's x/y are reversed w.r.t. the ant's, so the source is the swapped one
    Setting("MR", "Maze-MR", "point-noinertia-swap", "ant", "maze-mr", correspondence=False),
)}


def available_settings() -> list[str]:
    return [k for k, s in SETTINGS.items() if s.available]


def get_setting(key: str) -> Setting:
    """The setting ``key`` (``O``, ``OA``, ``D``, ``MR``; case-insensitive), or an error listing them."""
    s = SETTINGS.get(str(key).upper())
    if s is None:
        raise bad_choice("setting", key, available_settings())
    if not s.available:
        raise XRobotError(f"setting {s.key} ({s.title}) is not available yet: {s.note}; "
                          f"valid choices: {', '.join(available_settings())}")
    return s


def get_domain(name: str) -> DomainDef:
    if name not in DOMAINS:
        raise bad_choice("domain", name, DOMAINS)
    return DOMAINS[name]


def get_maze(name: str) -> MazeDef:
    if name not in MAZES:
        raise bad_choice("maze", name, MAZES)
    return MAZES[name]
