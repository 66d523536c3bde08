"""The robot's recipes (``xrobot transfer --recipe NAME``): named bundles of ``TransferConfig`` options.

``default``
    The best configuration measured on Sawyer -> UR5e (``docs/results-osc.md``, "The recipes"): the
    method without the adversarial term, its latent state's first components anchored to the
    gripper's world position and its latent action's first components to the robot's own command,
    which both robots share under OSC control. Joint-position control has no shared command (the
    action anchor is refused there); there the best measured configuration is the paper's
    ``ours-s`` with the MMD alignment term (lambda 0.5) and the cube's position relative to the grip
    site in both robots' states (``--cube-state relative``), chosen on task 4 over the same without
    the cube, GAMA, the paper's method without the term, the state and grip-site motion anchors, a
    narrow latent action and the source's target task in the alignment (``docs/results-joint.md``,
    "The configurations compared on the choosing cells"), at 300 demos per task in the alignment
    steps of 100 (8 epochs), which kept the transfer and raised the source robot's own rate over
    100 demos, longer or cosine-scheduled adaptation and a higher learning rate ("The Sawyer's own
    rate: one change at a time on the default").
``none``
    No bundle: the options given and, for the rest, the config's field defaults (the commands
    written before recipes existed run as they did with ``--recipe none``).
``paper``
    The paper's method as written (Sec. 4, App. A, App. C.3): ``ours-s`` with lambda 0.5, the
    Maze2D architecture and optimiser, 600 demonstrations per task and 20 epochs in each phase, no
    addition of this package's. Of the text's readings of the encoder's adversarial term it takes
    App. A's, the discriminator's probability of the true domain E[q(d | z)]: among the faithful
    readings (that, eq. (2)'s log form, the confusion form, bounded latents, L_BC summed over the
    action) it transferred best and kept the source robot's imitation where it was chosen
    (``docs/results-paper.md``, "The paper's objective, read four ways, at 150 demos").
"""

from __future__ import annotations

from typing import Any

from xrobot.pipeline.recipes import Recipe

__all__ = ["RECIPES", "DEFAULT_RECIPE"]

DEFAULT_RECIPE = "default"


def _default(selection: Any) -> dict[str, Any]:
    if selection.controller == "osc":
        return {"method": "ours", "lam": 0.0, "anchor_weight": 1.0, "action_anchor_weight": 1.0,
                "demos": 300, "align_epochs": 25}
    # joint control: the configuration and the scale it was measured at (300 demos per task in
    # the alignment steps of the 100-demos protocol: 8 epochs of 2210 steps)
    return {"method": "ours-s", "lam": 0.5, "align_loss": "mmd", "cube_state": "relative", "demos": 300,
            "align_epochs": 8}


def _paper(selection: Any) -> dict[str, Any]:
    return {"method": "ours-s", "lam": 0.5, "align_loss": "adversarial", "adv_form": "probability", "preset": "paper",
            "demos": 600, "align_epochs": 20, "adapt_epochs": 20}


RECIPES = {r.name: r for r in (
    Recipe("default", "the best measured configuration for the controller in use", _default),
    Recipe("none", "no bundle: the options given, the rest at the config's field defaults", lambda selection: {}),
    Recipe("paper", "the paper's ours-s as written: App. A's adversarial term, lambda 0.5, 600 demos, 20 + 20 epochs",
           _paper),
)}
