"""The paper's D4RL maze experiments (Maze2D-O, Maze2D-OA, Maze-D) on gymnasium-robotics PointMaze.

Reuses the shared code: ``xrobot.data`` (HDF5 layout), ``xrobot.methods.latent`` (the method),
``xrobot.report`` / ``xrobot.video`` (run reports). Modules:

    settings   domains (agent, dynamics, obs/action transforms), settings O / OA / D (+ MR slot), mazes
    envs       PointMaze as a domain: goal-cell tasks (the cell-id table), random starts, success
    experts    BFS waypoint experts (force point: D4RL's PD controller; no-inertia point: P-control)
    collect    resumable demo collection per (maze, domain) into the shared HDF5 layout
    transfer   align on proxy goals, adapt on source demos of the target goal, zero-shot evaluation,
               diagnostics, run directory + report
    evaluate   batched rollouts of a policy on a domain, with video; re-evaluating a run directory
    diagnostics  alignment score (Table 1), action transfer, latent-space picture
    analysis   t-SNE / PCA embedding and SVG scatter plots (no extra dependency)
    gym_envs   the domains as gymnasium ids (``xrobot/Maze2D-OA-medium-target-v0``, ...), registered
               on ``import maze``
    cli        ``xrobot maze collect|transfer|expert`` (hooked into ``xrobot.cli``)
"""

from maze.gym_envs import register_envs as _register_envs

_register_envs()  # the maze domains' gymnasium ids (maze.gym_envs)
