"""The paper's maze domains as registered gymnasium environments (done on ``import maze``).

One id per setting, maze and role, ``xrobot/<setting title>-<maze>-<role>-v0``::

    xrobot/Maze2D-O-umaze-source-v0      xrobot/Maze2D-O-umaze-target-v0
    xrobot/Maze2D-OA-medium-target-v0    xrobot/Maze-D-umaze-source-v0
    xrobot/Maze-MR-medium-target-v0      ...  (4 settings x 2 mazes x 2 roles)

each making :class:`maze.envs.MazeDomainEnv` on the setting's source or target domain, the env
the package itself collects, evaluates and transfers on. The goal is a reset option
(``env.reset(options={"goal": 4})``: a goal id of :mod:`maze.envs`' cell table, a cell
``(i, j)`` or ``"i,j"``) or a ``gymnasium.make`` keyword (``goal=4``), by default the maze's first
target goal of the paper table (:data:`maze.envs.DEFAULT_TARGET_GOALS`). ``max_episode_steps``
is the domain's horizon, at which the env itself truncates.

    import gymnasium, maze
    env = gymnasium.make("xrobot/Maze2D-OA-medium-target-v0")
    obs, info = env.reset(seed=0, options={"goal": 25})
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
"""

from __future__ import annotations

from maze.settings import SETTINGS, get_domain, get_maze, get_setting
from xrobot.errors import XRobotError, bad_choice

__all__ = ["NAMESPACE", "ROLES", "ENV_IDS", "env_id", "register_envs", "make"]

NAMESPACE = "xrobot"
ROLES = ("source", "target")
ENTRY_POINT = "maze.gym_envs:make_registered"


def env_id(setting: str, maze: str, role: str = "target") -> str:
    """The registered id of ``setting``'s ``role`` domain in ``maze``
    (``env_id("OA", "medium")`` -> ``"xrobot/Maze2D-OA-medium-target-v0"``)."""
    s, m = get_setting(setting), get_maze(maze)
    if role not in ROLES:
        raise bad_choice("role", role, ROLES)
    if m.name not in s.mazes:
        raise bad_choice(f"maze of setting {s.key}", maze, s.mazes)
    return f"{NAMESPACE}/{s.title}-{m.name}-{role}-v0"


def _specs() -> list[tuple[str, dict, int]]:
    """(id, make kwargs, horizon) of every domain env, in setting, maze, role order."""
    out = []
    for s in SETTINGS.values():
        if not s.available:
            continue
        for maze in s.mazes:
            for role, domain in zip(ROLES, (s.source, s.target)):
                horizon = get_maze(maze).for_agent(get_domain(domain).agent).horizon
                name = env_id(s.key, maze, role)
                out.append((name, {"maze": maze, "domain": domain, "registered_as": name}, horizon))
    return out


ENV_IDS: tuple[str, ...] = tuple(i for i, _, _ in _specs())


def register_envs() -> tuple[str, ...]:
    """Register every id of :data:`ENV_IDS` with gymnasium (again: a no-op); returns them."""
    import gymnasium

    for name, kwargs, horizon in _specs():
        if name not in gymnasium.registry:
            gymnasium.register(name, entry_point=ENTRY_POINT, kwargs=kwargs, max_episode_steps=horizon)
    return ENV_IDS


def make_registered(*, registered_as: str, maze: str, domain: str, **kwargs):
    """The entry point of every registered id: :class:`maze.envs.MazeDomainEnv` on the id's maze and
    domain. ``gymnasium.make`` lets keywords replace the registered ones, so a ``maze`` or
    ``domain`` that contradicts the id (``maze="medium"`` on a umaze id) is refused, naming the
    id that has it, instead of building another env under this id's name."""
    from maze.envs import MazeDomainEnv

    spec = next(kw for name, kw, _ in _specs() if name == registered_as)
    for key, given in (("maze", maze), ("domain", domain)):
        if given != spec[key]:
            others = [name for name, kw, _ in _specs() if kw[key] == given]
            hint = f" (ids with it: {', '.join(others[:4])}{', ...' if len(others) > 4 else ''})" if others else ""
            raise XRobotError(f"{registered_as} is the {spec[key]!r} {key}'s env; {key}={given!r} contradicts "
                              f"its id: make another id{hint} or leave {key} out")
    return MazeDomainEnv(maze=maze, domain=domain, **kwargs)


def make(setting: str, maze: str, role: str = "target", **kwargs):
    """``gymnasium.make(env_id(setting, maze, role), **kwargs)``."""
    import gymnasium

    register_envs()
    return gymnasium.make(env_id(setting, maze, role), **kwargs)
