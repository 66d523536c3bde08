"""The interface every transfer method implements (see :mod:`xrobot.methods`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, ClassVar

import dataclasses

from xrobot.errors import XRobotError
from xrobot.options import non_default_options, option_flag, option_methods
from xrobot.pipeline.options import TRAINING_OPTIONS

__all__ = ["Method", "Trained", "budget_overrides"]


@dataclass
class Trained:
    """What training leaves: the model, the function that saves it as a checkpoint
    (``save(path, model, settings, normalizers, meta)``) and the policy class that runs it in memory
    (``policy_cls(model, settings, normalizers, meta, device)``)."""

    model: Any
    save: Callable[..., Any]
    policy_cls: type


class Method:
    """One transfer method. Subclasses set the class attributes and implement the three phases'
    entry points; the instance is stateless and shared (the registry holds one per method)."""

    names: ClassVar[tuple[str, ...]] = ()
    """The names it is registered under (``--method``)."""
    option_classes: ClassVar[tuple[type, ...]] = ()
    """The dataclasses that declare its own options (its objective): a run config inherits those its
    domain offers, and the method takes every field of them."""
    shared_options: ClassVar[frozenset[str]] = frozenset(TRAINING_OPTIONS) - {"method"}
    """The options of :class:`~xrobot.pipeline.options.TrainingOptions` it takes (all by default)."""
    run_options: ClassVar[frozenset[str]] = frozenset()
    """Run options that only some methods serve and that it does (``align_from``: reusing an
    alignment)."""
    checkpoint_kind: ClassVar[str] = ""
    """The ``kind`` its checkpoints store; :func:`xrobot.methods.load_policy` dispatches on it (a
    property that reads it from the method's checkpoint module, where it is declared)."""
    reads_target_demos: ClassVar[bool] = False
    """Whether it trains on the target domain's target-task demos (a calibration row, the target
    oracle; a transfer method never does): the domain then collects and loads them."""
    objective_of: ClassVar[str | None] = None
    """The method whose objective this one trains, where it trains another's (the target oracle
    trains ``ours-s``'s on other data): a recipe's objective options stay with it as with that
    method (:func:`xrobot.pipeline.recipes.apply_recipe`)."""
    resumable: ClassVar[bool] = False
    """Whether its alignment is saved per epoch and as ``aligned.pt`` (resume, ``--align-from``)."""

    def accepts(self, cfg_cls: type) -> frozenset[str]:
        """The options of run config class ``cfg_cls`` this method takes: the shared training
        options it takes, the fields of its :attr:`option_classes`, its :attr:`run_options`, and the
        domain's options whose ``methods`` (:func:`xrobot.options.option`) name it."""
        own = {f.name for cls in self.option_classes for f in dataclasses.fields(cls)}
        by_domain = {f.name for f in dataclasses.fields(cfg_cls) if set(option_methods(f) or ()) & set(self.names)}
        return frozenset(self.shared_options | own | self.run_options | by_domain)

    def check_options(self, cfg: Any, governed: set[str]) -> None:
        """Refuse, in one line naming the option and the method, any of ``cfg``'s method-dependent
        options ``governed`` (:func:`xrobot.methods.governed_options`) that this method does not take
        and that was given a value other than its default."""
        accepted = self.accepts(type(cfg))
        given = non_default_options(cfg, governed)
        fields = cfg.__dataclass_fields__
        for name in sorted(set(given) - accepted):
            takes = sorted(option_flag(fields[n]) for n in accepted if n in fields)
            raise XRobotError(f"{option_flag(fields[name])} ({name}={given[name]!r}) is not an option of "
                              f"method {cfg.method!r}; its options: {', '.join(takes)}")

    def training_config(self, cfg: Any, domain: Any, **overrides: Any) -> Any:
        """The method's training config (saved in its checkpoints) from a run's options."""
        raise NotImplementedError

    def train(self, training: Any) -> Trained:
        """Run the method's training phases on ``training`` (:class:`xrobot.pipeline.Training`)."""
        raise NotImplementedError

    def unfinished_alignment(self, run: Any, settings: Any, alignment: dict, announce: bool = False) -> Any:
        """For a rerun into ``run`` (:class:`xrobot.report.RunDir`) of a :attr:`resumable` method:
        what an unfinished run there left to continue from (None: nothing, or an interrupted
        alignment its training continues by itself)."""
        return None

    def load(self, payload: dict, path: Any, device: str) -> Any:
        """Rebuild a policy from a checkpoint payload of :attr:`checkpoint_kind`."""
        raise NotImplementedError


def budget_overrides(cfg: Any) -> dict[str, Any]:
    """The budget options a run gives explicitly (epochs, learning rate, batch size): the
    training config's fields they override, with ``width`` as hidden and latent size."""
    out = {k: getattr(cfg, k) for k in ("align_epochs", "adapt_epochs", "lr", "batch_size")
           if getattr(cfg, k) is not None}
    if cfg.width is not None:
        out["hidden"] = out["latent_dim"] = cfg.width
    return out

