"""gymnasium-robotics PointMaze and AntMaze as the paper's maze domains: tasks are goal cells.

A *task* is a goal cell; its id is the cell's index among the maze's free cells in row-major order
(row ``i`` from the top, column ``j`` from the left, as in the env's ``maze_map``). This table is
the one place the ids are defined (``tests/test_maze_envs.py`` checks it against the maps)::

    umaze (5 x 5, PointMaze_UMaze-v3), 7 free cells:
        id:   0      1      2      3      4      5      6
        cell: (1,1)  (1,2)  (1,3)  (2,3)  (3,1)  (3,2)  (3,3)

    medium (8 x 8, PointMaze_Medium-v3), 26 free cells:
        id:   0      1      2      3      4      5      6      7      8
        cell: (1,1)  (1,2)  (1,5)  (1,6)  (2,1)  (2,2)  (2,4)  (2,5)  (2,6)
        id:   9      10     11     12     13     14     15     16     17
        cell: (3,2)  (3,3)  (3,4)  (4,1)  (4,2)  (4,4)  (4,5)  (4,6)  (5,1)
        id:   18     19     20     21     22     23     24     25
        cell: (5,3)  (5,4)  (5,6)  (6,1)  (6,2)  (6,3)  (6,5)  (6,6)

Cell ``(i, j)`` has its centre at ``x = s (j + 0.5 - W/2)``, ``y = s (H/2 - i - 0.5)`` (the env's
``cell_rowcol_to_xy``), with ``s`` the agent's metres per cell (point 1, ant 4). In a transfer run
one goal is the target task and all the others are the proxy tasks (paper: 6 for umaze, 25 for
medium).

An episode: ``reset`` puts the goal in its cell and the agent in a start cell (uniformly random
among the other free cells unless given), both with a uniform noise of +-0.25 m per axis; the env
is built with ``continuing_task=False``; success is the env's own criterion (the agent within
0.45 m of the goal, ``compute_terminated``), and the episode ends at the first success or after
the horizon (point 300 / 600, ant 700 / 1000 steps). AntMaze scales its position noise with the
cell (+-1 m in a 4 m cell), which would put the unobservable goal up to 1.4 m from the cell
centre, out of the 0.45 m success radius of any policy that learns the *cell* as its task; the
ant's noise range is therefore set to the point's +-0.25 m. The ant's episode also ends,
as a failure, when its torso leaves Ant-v5's healthy height range (flipped over: it cannot get up).
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import sys
from types import ModuleType

import gymnasium as gym
import numpy as np

from maze.settings import AgentMaze, DomainDef, MazeDef, VELOCITY_SCALE, get_domain, get_maze
from xrobot.errors import XRobotError, bad_choice

__all__ = ["free_cells", "num_tasks", "cell_of", "task_of", "parse_goal", "parse_goals",
           "cell_center", "cell_at", "MazeDomainEnv", "make_env", "maze_map", "DEFAULT_TARGET_GOALS",
           "POSITION_NOISE", "import_gymnasium_robotics"]

#: Half-width (m) of the uniform noise on the start and goal positions (PointMaze's own).
POSITION_NOISE = 0.25
#: Ant-v5's healthy torso height range: outside it the ant has flipped (or jumped).
ANT_HEALTHY_Z = (0.2, 1.0)

#: The three fixed target goals per maze of the paper-table script (paper: "three fixed goals");
#: far-apart cells so that the three target tasks differ: the two ends of the U and its bend;
#: three corners of the medium maze.
DEFAULT_TARGET_GOALS = {"umaze": (4, 0, 3), "medium": (25, 3, 21)}


def import_gymnasium_robotics() -> ModuleType:
    """``gymnasium_robotics``, imported without the notice it prints on import.

    Versions 1.2.1-1.4.2 print a farama-notifications message to stderr about their Adroit hand
    envs' rewards on every import, which lands in every maze command's log although xrobot uses
    no Adroit env. Only that message is dropped: anything else written to stderr during the import
    is passed on, and an import error is raised as usual."""
    if "gymnasium_robotics" in sys.modules:
        return sys.modules["gymnasium_robotics"]
    captured = io.StringIO()
    with contextlib.redirect_stderr(captured):
        import gymnasium_robotics
    text = captured.getvalue()
    try:
        from farama_notifications import notifications

        notice = notifications.get("gymnasium_robotics", {}).get(gymnasium_robotics.__version__)
    except ImportError:  # the package prints nothing without it
        notice = None
    if notice:
        text = text.replace(notice + "\n", "", 1)
    if text:
        sys.stderr.write(text)
    return gymnasium_robotics


def maze_map(maze: str) -> list[list]:
    """The maze's ``maze_map`` (1 = wall), straight from gymnasium-robotics' registration."""
    import_gymnasium_robotics()
    from gymnasium_robotics.envs.maze import maps

    return {"umaze": maps.U_MAZE, "medium": maps.MEDIUM_MAZE}[get_maze(maze).name]


def free_cells(maze: str) -> list[tuple[int, int]]:
    """Free cells ``(i, j)`` of ``maze`` in task-id order (row-major)."""
    m = maze_map(maze)
    return [(i, j) for i in range(len(m)) for j in range(len(m[0])) if m[i][j] != 1]


def num_tasks(maze: str) -> int:
    return len(free_cells(maze))


def cell_of(maze: str, task: int) -> tuple[int, int]:
    cells = free_cells(maze)
    if not isinstance(task, (int, np.integer)) or not 0 <= task < len(cells):
        raise bad_choice(f"goal id of maze {maze!r}", task, range(len(cells)))
    return cells[int(task)]


def task_of(maze: str, cell) -> int:
    cells = free_cells(maze)
    cell = (int(cell[0]), int(cell[1]))
    if cell not in cells:
        raise bad_choice(f"free cell of maze {maze!r}", cell, cells)
    return cells.index(cell)


def parse_goal(maze: str, text) -> int:
    """A goal given as a task id (``"4"``) or a cell (``"3,1"``, ``"(3,1)"``) -> task id."""
    if isinstance(text, (int, np.integer)):
        return task_of(maze, cell_of(maze, int(text)))
    s = str(text).strip()
    if re.fullmatch(r"\d+", s):
        return task_of(maze, cell_of(maze, int(s)))
    m = re.fullmatch(r"\(?\s*(\d+)\s*,\s*(\d+)\s*\)?", s)
    if m:
        return task_of(maze, (int(m.group(1)), int(m.group(2))))
    raise XRobotError(f"goal {text!r} is neither a goal id 0-{num_tasks(maze) - 1} nor a cell 'i,j' "
                      f"of maze {maze!r}; free cells: {free_cells(maze)}")


def parse_goals(maze: str, text) -> list[int]:
    """``"all"``, ``"0-5"``, ``"0,4,6"`` (ids) or a list of ids -> sorted unique task ids."""
    n = num_tasks(maze)
    if text is None or (isinstance(text, str) and text.strip().lower() == "all"):
        return list(range(n))
    if isinstance(text, (list, tuple, range)):
        return sorted({parse_goal(maze, t) for t in text})
    out: set[int] = set()
    for part in str(text).split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)\s*-\s*(\d+)", part)
        if m:
            a, b = int(m.group(1)), int(m.group(2))
            if a > b:
                raise XRobotError(f"goal range {part!r} is empty (start > end)")
            out.update(parse_goal(maze, k) for k in range(a, b + 1))
        elif part:
            out.add(parse_goal(maze, part))
    if not out:
        raise XRobotError(f"no goals in {text!r}; give ids like '0-{n - 1}' or 'all'")
    return sorted(out)


def cell_center(maze: str, cell, scale: float = 1.0) -> np.ndarray:
    """World (x, y) of a cell's centre for ``scale`` metres per cell (the env's
    ``cell_rowcol_to_xy``)."""
    m = maze_map(maze)
    h, w = len(m), len(m[0])
    return scale * np.array([cell[1] + 0.5 - w / 2, h / 2 - cell[0] - 0.5])


def cell_at(maze: str, xy, scale: float = 1.0) -> tuple[int, int]:
    """The cell ``(i, j)`` holding world position ``xy`` (the inverse of :func:`cell_center`);
    positions outside the grid go to the nearest border cell."""
    m = maze_map(maze)
    h, w = len(m), len(m[0])
    i = int(np.floor(h / 2 - float(xy[1]) / scale))
    j = int(np.floor(float(xy[0]) / scale + w / 2))
    return min(max(i, 0), h - 1), min(max(j, 0), w - 1)


class MazeDomainEnv(gym.Env):
    """One domain (:class:`maze.settings.DomainDef`) of one maze as a ``gymnasium.Env``: domain
    observations and actions in, episodes with goal cells, the env's own success test.

    The registered ids of :mod:`maze.gym_envs` (``gymnasium.make("xrobot/Maze2D-OA-medium-target-v0")``)
    build this class, and the package's collection, experts and evaluation use it the same way:

    - ``reset(seed=None, options=None) -> (obs, info)``; ``options`` may hold ``"goal"`` (a goal id,
      a cell ``(i, j)`` or its text ``"i,j"``; default: the ``goal`` the env was made with) and
      ``"start_cell"`` (default: random among the other free cells). ``seed`` fixes the start cell
      and both position noises; without one the env's generator carries on.
    - ``step(action) -> (obs, reward, terminated, truncated, info)``: ``reward`` 1.0 on success
      (the sparse reward of PointMaze), ``terminated`` at the first success or when the ant falls,
      ``truncated`` at the horizon; ``info["success"]``, ``info["fell"]``.

    ``obs`` is the domain's flat observation (point 4-D, ant 29-D, in the domain's frame), which
    does not show the goal: the goal is the episode's task (``info["goal"]``), as in the paper.
    :meth:`native_obs` is the world-frame one the experts use; :meth:`obs_dict` splits a flat
    observation into the layout's keys.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": None}

    def __init__(self, maze: str = "umaze", domain: str | DomainDef = "point", render: bool = False,
                 image_size: int = 192, *, goal=None, render_mode: str | None = None):
        if render_mode not in (None, "rgb_array"):
            raise bad_choice("render mode", render_mode, self.metadata["render_modes"])
        render = bool(render) or render_mode == "rgb_array"
        gym.register_envs(import_gymnasium_robotics())
        self.maze: MazeDef = get_maze(maze)
        self.domain: DomainDef = get_domain(domain) if isinstance(domain, str) else domain.validate()
        self.agent: AgentMaze = self.maze.for_agent(self.domain.agent)
        self.is_ant = self.domain.agent == "ant"
        self.cells = free_cells(self.maze.name)
        self.default_goal = self._goal_id(DEFAULT_TARGET_GOALS[self.maze.name][0] if goal is None else goal)
        self.render_enabled = render
        self.render_mode = "rgb_array" if render else None
        kwargs = dict(render_mode="rgb_array", width=image_size, height=image_size) if render else {}
        if render:
            os.environ.setdefault("MUJOCO_GL", "egl")
            if self.is_ant:  # Ant-v5's camera follows the torso; the maze wants a top-down view
                m = maze_map(self.maze.name)
                kwargs["default_camera_config"] = {
                    "trackbodyid": -1, "elevation": -90.0, "azimuth": 90.0, "lookat": np.zeros(3),
                    "distance": 1.3 * self.agent.scale * max(len(m), len(m[0]))}
        if self.is_ant:
            kwargs["include_cfrc_ext_in_observation"] = False  # 27 + 2 = 29 dims, as in the paper
        self.env = gym.make(self.agent.env_id, continuing_task=False, disable_env_checker=True,
                            max_episode_steps=self.agent.horizon, **kwargs)
        self.u = self.env.unwrapped  # we count steps ourselves (all dynamics)
        try:  # gymnasium-robotics leaves its generated maze XML in the temp dir; only needed to build
            os.remove(self.u.tmp_xml_file_path)
        except OSError:
            pass
        # AntMaze multiplies this range by its 4 m cells (see the module docstring)
        self.u.position_noise_range = POSITION_NOISE / self.agent.scale
        body = self.u.ant_env if self.is_ant else self.u
        self.model, self.data = body.model, body.data
        if self.domain.dynamics == "velocity":
            self.model.dof_damping[:] = 0.0  # no damping: free-space motion is exactly v * dt
        a = self.domain.agent_def
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (a.obs_dim,), np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (a.action_dim,), np.float32)
        self.metadata = {**type(self).metadata, "render_fps": int(round(1.0 / self.dt))}
        self.task: int | None = None
        self.start_cell: tuple[int, int] | None = None
        self.t = 0
        self.success = False

    # ---- properties ------------------------------------------------------------------------
    @property
    def horizon(self) -> int:
        return self.agent.horizon

    @property
    def scale(self) -> float:
        """Metres per cell."""
        return self.agent.scale

    @property
    def num_tasks(self) -> int:
        return len(self.cells)

    @property
    def goal(self) -> np.ndarray:
        """The (noisy) goal position of the current episode, world frame."""
        return np.array(self.u.goal)

    @property
    def goal_cell(self) -> tuple[int, int]:
        return self.cells[self.task]

    @property
    def frame_skip(self) -> int:
        return int((self.u.ant_env if self.is_ant else self.u.point_env).frame_skip)

    @property
    def dt(self) -> float:
        return float(self.model.opt.timestep) * self.frame_skip

    @property
    def cell(self) -> tuple[int, int]:
        """The cell the agent is in now."""
        return cell_at(self.maze.name, self.data.qpos[:2], self.scale)

    def native_obs(self) -> np.ndarray:
        """World-frame point ``(x, y, vx, vy)``; ant ``(x, y) + qpos[2:15] + qvel`` (29-D)."""
        if self.is_ant:
            return np.concatenate([self.data.qpos[:15], self.data.qvel[:14]]).astype(np.float64)
        return np.concatenate([self.data.qpos[:2], self.data.qvel[:2]]).astype(np.float64)

    @property
    def fell(self) -> bool:
        """The ant's torso is outside its healthy height range, or upside down (on its back at a
        healthy-looking 0.27 m, it never gets up); always False for the point."""
        if not self.is_ant:
            return False
        w, x, y, z = self.data.qpos[3:7]
        upside_down = 1.0 - 2.0 * (x * x + y * y) < 0.0  # the torso's z axis points down
        return upside_down or not ANT_HEALTHY_Z[0] <= float(self.data.qpos[2]) <= ANT_HEALTHY_Z[1]

    def obs(self) -> np.ndarray:
        return self.domain.obs_from_native(self.native_obs())

    def obs_dict(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """Split flat observation(s) ``[..., n]`` into the agent's layout keys."""
        a, out, start = self.domain.agent_def, {}, 0
        for key, size in zip(a.obs_keys, a.obs_sizes):
            out[key] = np.asarray(obs)[..., start:start + size]
            start += size
        return out

    # ---- episodes --------------------------------------------------------------------------
    def _goal_id(self, goal) -> int:
        """A goal id from an id, a cell ``(i, j)`` or its text (``"3,1"``)."""
        if isinstance(goal, (tuple, list, np.ndarray)):
            if len(goal) != 2:
                raise XRobotError(f"goal {goal!r} is neither a goal id 0-{len(self.cells) - 1} nor a cell "
                                  f"(i, j) of maze {self.maze.name!r}; free cells: {self.cells}")
            return task_of(self.maze.name, goal)
        if isinstance(goal, (bool, float)):
            raise bad_choice(f"goal id of maze {self.maze.name!r}", goal, range(len(self.cells)))
        return parse_goal(self.maze.name, goal)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode (see the class docstring for ``options``)."""
        options = dict(options or {})
        unknown = sorted(set(options) - {"goal", "start_cell"})
        if unknown:
            raise bad_choice("reset option", unknown[0], ("goal", "start_cell"))
        task = self._goal_id(options["goal"]) if options.get("goal") is not None else self.default_goal
        start_cell = options.get("start_cell")
        super().reset(seed=None if seed is None else int(seed))
        rng = self.np_random
        if start_cell is None:
            others = [c for k, c in enumerate(self.cells) if k != task]
            start_cell = others[int(rng.integers(len(others)))]
        elif tuple(int(v) for v in start_cell) not in self.cells:
            raise bad_choice(f"start cell of maze {self.maze.name!r}", tuple(start_cell), self.cells)
        self.task, self.t, self.success = int(task), 0, False
        self.start_cell = tuple(int(v) for v in start_cell)
        self.u.reset(seed=int(rng.integers(2**31 - 1)),
                     options={"goal_cell": np.array(self.cells[task]), "reset_cell": np.array(self.start_cell)})
        return self.obs(), {"goal": self.task, "goal_cell": self.goal_cell, "start_cell": self.start_cell,
                            "goal_position": self.goal}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Apply a *domain* action (clipped to [-1, 1] in the agent's native frame)."""
        if self.task is None:
            raise XRobotError("call reset() before step()")
        action = np.asarray(action, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(action)):  # MuJoCo would reset the simulation and carry on silently
            raise XRobotError(f"actions must be finite, got {action.tolist()}")
        native = np.clip(self.domain.action_to_native(action), -1.0, 1.0)
        n = self.domain.agent_def.action_dim
        if native.shape != (n,):
            raise XRobotError(f"{self.domain.agent} actions are {n}-D, got shape {np.shape(action)}")
        if self.domain.dynamics in ("force", "torque"):
            self.u.step(native)  # the env's own step (the point's clips its velocity to 5 m/s)
        else:
            self._velocity_step(native)
        self.t += 1
        self.success = bool(self.u.compute_terminated(self.data.qpos[:2].copy(), self.u.goal, {}))
        fell = self.fell
        terminated = self.success or fell
        truncated = not terminated and self.t >= self.horizon
        return self.obs(), float(self.success), terminated, truncated, {"success": self.success, "fell": fell}

    def _velocity_step(self, native: np.ndarray) -> None:
        import mujoco

        self.data.ctrl[:] = 0.0
        self.data.qvel[:2] = VELOCITY_SCALE * native
        mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)

    def render(self) -> np.ndarray | None:
        """An RGB frame (``render_mode="rgb_array"``); None, with gymnasium's warning, otherwise."""
        if self.render_mode is None:
            gym.logger.warn("render() called on an env made without render_mode='rgb_array'")
            return None
        return self.u.render()

    def render_frame(self) -> np.ndarray:
        if not self.render_enabled:
            raise XRobotError("this env was built without render=True")
        return self.u.render()

    def close(self) -> None:
        self.env.close()


def make_env(maze: str, domain: str, render: bool = False, image_size: int = 192) -> MazeDomainEnv:
    return MazeDomainEnv(maze, domain, render=render, image_size=image_size)
