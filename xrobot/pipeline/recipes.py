"""Recipes: named, documented bundles of a run's declared options.

A recipe gives values to some of a run config's fields; which values may depend on options the
user chose (the controller, the maze setting), so a recipe is a function of them. A run's options
are resolved in one order, each layer overriding the one before::

    field defaults  <  the recipe's values  <  --quick's values  <  the flags the user typed

and the run records which recipe it ran and which of its values were overridden
(``recipe`` and ``recipe_overrides`` in ``config.json``, the summary and the report).

A recipe's objective belongs to its method: given another ``--method``, the recipe keeps only its
data and budget values (demos, epochs, architecture) and leaves out its method's objective
(lambda, the alignment loss, the anchors), as well as any value the chosen method does not take.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

from xrobot.errors import bad_choice

__all__ = ["Recipe", "apply_recipe", "objective_options"]



def objective_options(cls: type) -> set[str]:
    """A recipe's values that belong to its method's objective, dropped when another method is
    chosen: the method, lambda, the task conditioning, and every option a method declares as its
    own or a domain names the methods of (:func:`xrobot.methods.governed_options`, less the budget
    and architecture options every method shares)."""
    from xrobot.methods import governed_options
    from xrobot.pipeline.options import TRAINING_OPTIONS

    return {"method", "lam", "task_conditioned_disc"} | (governed_options(cls) - set(TRAINING_OPTIONS))


@dataclass(frozen=True)
class Recipe:
    """A named bundle of option values."""

    name: str
    summary: str
    """One line on what it is and where its values come from."""
    values: Callable[[Any], dict[str, Any]]
    """``values(selection)``: the option values, given a config holding the user's choices (field
    defaults, ``--quick`` and the typed flags; the recipe reads only the options it depends on)."""


def _objective(method: str) -> str:
    """The method whose objective ``method`` trains (:attr:`~xrobot.methods.base.Method.objective_of`;
    itself for most, and for a name no method has, which validation refuses later)."""
    from xrobot.methods import get_method, method_names

    return (get_method(method).objective_of or method) if method in method_names() else method


def apply_recipe(cls: type, recipes: dict[str, Recipe], name: str, given: dict[str, Any],
                 bundle: dict[str, Any] | None = None):
    """``cls(...)`` (a run config) with recipe ``name`` of ``recipes`` applied under ``bundle``
    (``--quick``) and ``given`` (the typed flags); an unknown name is a one-line error."""
    if name not in recipes:
        raise bad_choice("recipe", name, tuple(recipes))
    from xrobot.methods import get_method, governed_options, method_names

    chosen = {**(bundle or {}), **given}
    values = recipes[name].values(cls(**chosen))
    overridden = sorted(k for k, v in values.items() if k in chosen and chosen[k] != v)
    method = chosen.get("method", values.get("method", cls().method))
    if "method" in values and _objective(method) != _objective(values["method"]):
        values = {k: v for k, v in values.items() if k not in objective_options(cls)}
    if method in method_names():  # (an unknown method is refused by the config's validation)
        # (the method itself is the recipe's choice, whichever method's options list names it)
        accepted = get_method(method).accepts(cls)
        keep = lambda k: k not in governed_options(cls) or k in accepted
        values = {k: v for k, v in values.items() if keep(k)}
        # a bundle (--quick) is a budget for whichever method runs: it gives each the options it takes
        chosen = {**{k: v for k, v in (bundle or {}).items() if keep(k)}, **given}
    return cls(**{**values, **chosen, "recipe": name, "recipe_overrides": overridden or None})
