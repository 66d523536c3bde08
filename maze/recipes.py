"""The maze's recipes (``xrobot maze transfer --recipe NAME``): named bundles of ``MazeTransferConfig``
options.

``default``
    Per setting and maze, the best configuration measured on its Table 2 row (``docs/results-maze.md``,
    "Recipes"): MMD in place of the discriminator, 30 x 500 alignment steps, 20 adaptation epochs of
    at least 500 steps, an R1 penalty on the (diagnostic) discriminator; ``ours`` on the Maze2D
    umaze rows, ``ours-s`` elsewhere; on Maze-D umaze the maze-d preset at width 256, on Maze-D
    medium the Maze2D preset with noise-injected (DART 0.3) demos.
``none``
    No bundle: the options given and, for the rest, the config's field defaults (the commands
    written before recipes existed run as they did with ``--recipe none``).
``paper``
    The paper's method as written: ``ours-s``, the adversarial term of eq. (2) in its minimax form
    with lambda 0.5, the setting's preset (App. C.3) with its epochs, the paper's data scale.
"""

from __future__ import annotations

from typing import Any

from xrobot.pipeline.recipes import Recipe

__all__ = ["RECIPES"]

#: The measured budget of the default recipe, on every row.
_BUDGET = {"align_loss": "mmd", "align_epochs": 30, "adapt_epochs": 20, "max_steps_per_epoch": 500,
           "min_steps_per_epoch": 500, "disc_grad_penalty": 1.0}


def _default(selection: Any) -> dict[str, Any]:
    setting, maze = selection.setting.upper(), selection.maze
    method = "ours" if setting in ("O", "OA") and maze == "umaze" else "ours-s"
    row = {("D", "umaze"): {"preset": "maze-d", "width": 256, "batch_size": 256},
           ("D", "medium"): {"preset": "paper", "expert_noise": 0.3}}.get((setting, maze), {})
    return {**_BUDGET, "method": method, **row}


def _paper(selection: Any) -> dict[str, Any]:
    return {"method": "ours-s", "lam": 0.5, "align_loss": "adversarial", "adv_form": "minimax", "preset": None,
            "scale": "paper"}


RECIPES = {r.name: r for r in (
    Recipe("default", "the best measured configuration of the setting and maze", _default),
    Recipe("none", "no bundle: the options given, the rest at the config's field defaults", lambda selection: {}),
    Recipe("paper", "the paper's ours-s as written: eq. (2), lambda 0.5, the setting's preset, paper scale", _paper),
)}
