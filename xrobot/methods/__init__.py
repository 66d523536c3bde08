"""Transfer methods, registered by name and made by a factory.

A method is one class (:class:`Method`) saying which training options it accepts, how it turns a
run's options into its training config, how it trains on a run's data and which checkpoint kind
it writes. The pipeline (:mod:`xrobot.pipeline`) knows methods only through this interface::

    method = get_method("gama")                   # unknown name: one-line error listing the names
    method.check_options(cfg, governed_options(type(cfg)))   # an option it does not take: one-line error
    settings = method.training_config(cfg, domain)
    trained = method.train(training)              # -> Trained(model, save, policy_cls)
    policy = load_policy("run/checkpoint.pt")     # any method's checkpoint, by its kind

A new method is one folder, ``xrobot/methods/<name>/``: its configuration (the one declaration of its
options), model, training and checkpoint, and a ``method_<name>.py`` that subclasses :class:`Method`
and calls :func:`register_method` (LeRobot's ``policies/<name>/``). Registering it as built-in is one
line in :func:`_load_builtin`.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from xrobot.errors import XRobotError, bad_choice
from xrobot.options import option_methods
from xrobot.methods.base import Method, Trained
from xrobot.methods import registry
from xrobot.methods.registry import register_method

__all__ = ["Method", "Trained", "register_method", "get_method", "method_names", "load_policy",
           "policy_from_run", "checkpoint_kind", "governed_options", "BUILTIN_MODULES"]


def method_names() -> tuple[str, ...]:
    """Every registered method name, in registration order."""
    _load_builtin()
    return tuple(registry.REGISTRY)


def get_method(name: str) -> Method:
    """The method registered as ``name``; a one-line error listing the names otherwise."""
    _load_builtin()
    if name not in registry.REGISTRY:
        raise bad_choice("method", name, tuple(registry.REGISTRY))
    return registry.REGISTRY[name]


def _by_kind(kind: Any) -> Method:
    _load_builtin()
    kinds = {m.checkpoint_kind: m for m in registry.REGISTRY.values()}
    if kind not in kinds:
        raise XRobotError(f"checkpoint kind {kind!r}; valid kinds: {', '.join(kinds)}")
    return kinds[kind]


def checkpoint_kind(path: str | Path) -> str:
    """The ``kind`` stored in the checkpoint at ``path``, refused unless a registered method writes it."""
    from xrobot.core.checkpoint import read_payload

    kind = read_payload(path).get("kind")
    try:
        return _by_kind(kind).checkpoint_kind
    except XRobotError as e:
        raise XRobotError(f"{str(path)!r} has {e}") from None


def load_policy(path: str | Path, device: str = "cpu"):
    """Any registered method's checkpoint at ``path`` as a policy: ``.act(state, domain, task)``
    and ``.meta``, dispatched on the ``kind`` the file stores."""
    from xrobot.core.checkpoint import read_payload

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
    try:
        return load_policy(run.checkpoint, device=device)
    except XRobotError:
        raise
    except Exception as e:  # truncated or not a checkpoint: torch's own message runs to many lines
        first = (str(e).strip().splitlines() or [""])[0][:200]
        raise XRobotError(f"checkpoint {str(run.checkpoint)!r} is damaged or not an xrobot checkpoint "
                          f"({type(e).__name__}: {first}); rerun the transfer with --overwrite") from None


def governed_options(cfg_cls: type) -> set[str]:
    """The options of run config class ``cfg_cls`` that depend on the method: the shared training
    options but ``method``, every registered method's own options and run options, and the
    domain's options that name their methods."""
    from xrobot.pipeline.options import TRAINING_OPTIONS

    out = set(TRAINING_OPTIONS) - {"method"}
    for name in method_names():
        method = get_method(name)
        out |= {f.name for cls in method.option_classes for f in dataclasses.fields(cls)} | method.run_options
    out |= {f.name for f in dataclasses.fields(cfg_cls) if option_methods(f) is not None}
    return out & {f.name for f in dataclasses.fields(cfg_cls)}


#: The built-in methods' modules, in the order ``--method`` lists them: the paper's method, GAMA,
#: the robot's calibration, the paper's other baselines. Each registers itself when imported.
BUILTIN_MODULES = ("xrobot.methods.latent.method_latent", "xrobot.methods.gama.method_gama",
                   "xrobot.methods.shared_features.method_shared_features", "xrobot.methods.cca.method_cca",
                   "xrobot.methods.cond.method_cond", "xrobot.methods.ifo.method_ifo",
                   "xrobot.methods.xirl.method_xirl", "xrobot.methods.target_oracle.method_target_oracle")


_builtin_loaded = False


def _load_builtin() -> None:
    """Import every built-in method's module (each registers itself; an import already made costs
    nothing), then order the registry as :data:`BUILTIN_MODULES` lists them, methods registered
    from elsewhere after them, whatever was imported first."""
    import importlib

    global _builtin_loaded
    if not _builtin_loaded:
        for module in BUILTIN_MODULES:  # (the layering test reads each method's own files)
            importlib.import_module(module)
        _builtin_loaded = True
    rank = {m: i for i, m in enumerate(BUILTIN_MODULES)}
    order = sorted(registry.REGISTRY.items(),
                   key=lambda item: rank.get(type(item[1]).__module__, len(rank)))  # stable: ties keep theirs
    if list(registry.REGISTRY) != [name for name, _ in order]:
        registry.REGISTRY.clear()
        registry.REGISTRY.update(order)
