"""Transfer methods, registered by name and made by a factory.

A method is one class (:class:`Method`) saying which training options it accepts, how it turns a
run's options into its training config, how it trains on a run's data and which checkpoint kind
it writes. The pipeline (:mod:`xrobot.pipeline`) knows methods only through this interface::

    method = get_method("gama")                   # unknown name: one-line error listing the names
    method.check_options(cfg)                     # an option it does not take: one-line error
    settings = method.training_config(cfg, domain)
    trained = method.train(training)              # -> Trained(model, save, policy_cls)
    policy = load_policy("run/checkpoint.pt")     # any method's checkpoint, by its kind

A new method is one module that subclasses :class:`Method` and calls :func:`register_method`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from xrobot.methods.base import Method, Trained
from xrobot.errors import XRobotError, bad_choice

__all__ = ["Method", "Trained", "register_method", "get_method", "method_names", "load_policy",
           "policy_from_run", "checkpoint_kind"]

_REGISTRY: dict[str, Method] = {}
#: The built-in methods' modules, in the order their names are listed.
_BUILTIN_MODULES = ("xrobot.methods.latent", "xrobot.methods.gama", "xrobot.methods.shared_features",
                    "xrobot.methods.cca", "xrobot.methods.cond", "xrobot.methods.ifo", "xrobot.methods.xirl")
_builtin_loaded = False


def register_method(method: Method) -> Method:
    """Add ``method`` to the registry under each of its :attr:`Method.names`."""
    for name in method.names:
        if name in _REGISTRY:
            raise ValueError(f"method {name!r} is registered twice")
        _REGISTRY[name] = method
    _reorder()
    return method


def _reorder() -> None:
    """The built-in methods first, in :data:`_BUILTIN_MODULES`' order, whichever module was
    imported first (importing ``xrobot.methods.cca`` directly registers CCA before the others);
    other methods after them, in registration order."""
    rank = {m: i for i, m in enumerate(_BUILTIN_MODULES)}
    items = list(_REGISTRY.items())
    items.sort(key=lambda kv: rank.get(type(kv[1]).__module__, len(rank)))  # stable: names keep their order
    _REGISTRY.clear()
    _REGISTRY.update(items)


def method_names() -> tuple[str, ...]:
    """Every registered method name, in registration order."""
    _load_builtin()
    return tuple(_REGISTRY)


def get_method(name: str) -> Method:
    """The method registered as ``name``; a one-line error listing the names otherwise."""
    _load_builtin()
    if name not in _REGISTRY:
        raise bad_choice("method", name, tuple(_REGISTRY))
    return _REGISTRY[name]


def _by_kind(kind: Any) -> Method:
    _load_builtin()
    kinds = {m.checkpoint_kind: m for m in _REGISTRY.values()}
    if kind not in kinds:
        raise XRobotError(f"checkpoint kind {kind!r}; valid kinds: {', '.join(kinds)}")
    return kinds[kind]


def checkpoint_kind(path: str | Path) -> str:
    """The ``kind`` stored in the checkpoint at ``path``, refused unless a registered method writes it."""
    from xrobot.align.checkpoint import read_payload

    kind = read_payload(path).get("kind")
    try:
        return _by_kind(kind).checkpoint_kind
    except XRobotError as e:
        raise XRobotError(f"{str(path)!r} has {e}") from None


def load_policy(path: str | Path, device: str = "cpu"):
    """Any registered method's checkpoint at ``path`` as a policy: ``.act(state, domain, task)``
    and ``.meta``, dispatched on the ``kind`` the file stores."""
    from xrobot.align.checkpoint import read_payload

    payload = read_payload(path)
    try:
        method = _by_kind(payload.get("kind"))
    except XRobotError as e:
        raise XRobotError(f"{str(path)!r} has {e}") from None
    return method.load(payload, path, device)


def policy_from_run(run_dir: str | Path, device: str = "cpu"):
    """A run directory's ``checkpoint.pt`` as a policy (:func:`load_policy`), refused with the run's
    status when it has none (an interrupted or failed run)."""
    from xrobot.report import RunDir

    run = RunDir(run_dir)
    if not run.checkpoint.exists():
        status = run.read_status().get("state", "no status.json")
        raise XRobotError(f"{str(run.path)!r} has no checkpoint.pt (run status: {status})")
    return load_policy(run.checkpoint, device=device)


def _load_builtin() -> None:
    """Register the built-in methods on first use (their modules import torch)."""
    global _builtin_loaded
    if not _builtin_loaded:  # (not "registry empty": a method module imported directly registers itself first)
        _builtin_loaded = True
        import importlib

        for module in _BUILTIN_MODULES:  # each registers itself: the paper's method, then its baselines
            importlib.import_module(module)
