"""The interface every transfer method implements (see :mod:`xrobot.methods`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, ClassVar

from xrobot.errors import XRobotError
from xrobot.options import non_default_options, option_flag
from xrobot.pipeline.options import TRAINING_OPTIONS

__all__ = ["Method", "Trained", "METHOD_RUN_OPTIONS", "budget_overrides"]

#: Run options (beside :data:`~xrobot.pipeline.options.TRAINING_OPTIONS`) that only some methods
#: serve; a domain adds its own through ``Domain.method_options``.
METHOD_RUN_OPTIONS = ("align_from", "anchor_weight", "action_anchor_weight", "motion_anchor_weight",
                      "align_on_source_target")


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
    accepts: ClassVar[frozenset[str]] = frozenset()
    """The method-dependent options (training options and :data:`METHOD_RUN_OPTIONS`) it takes;
    any other given a non-default value is refused."""
    checkpoint_kind: ClassVar[str] = ""
    """The ``kind`` its checkpoints store; :func:`xrobot.methods.load_policy` dispatches on it."""
    resumable: ClassVar[bool] = False
    """Whether its alignment is saved per epoch and as ``aligned.pt`` (resume, ``--align-from``)."""

    def check_options(self, cfg: Any, extra: tuple[str, ...] = ()) -> None:
        """Refuse, in one line naming the option and the method, any method-dependent option of
        ``cfg`` (its training options, :data:`METHOD_RUN_OPTIONS` and ``extra``) that this method
        does not accept and that was given a value other than its default."""
        governed = set(TRAINING_OPTIONS) - {"method"} | set(METHOD_RUN_OPTIONS) | set(extra)
        given = non_default_options(cfg, governed)
        fields = cfg.__dataclass_fields__
        for name in sorted(set(given) - self.accepts):
            takes = sorted(option_flag(fields[n]) for n in self.accepts if n in fields)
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

