"""The run lifecycle, once for every domain and method.

    validate -> run directory -> data (collect what is missing, load) -> align -> adapt -> checkpoint
    -> evaluate -> analyse (the domain's own diagnostics) -> metrics and report

with a status file through it all, resume of an unfinished alignment, ``--align-from``, and the
same handling of Ctrl-C (``interrupted``, metrics so far) and of errors (``failed``, the error).
A domain (:class:`Domain`) supplies what is its own: its data, its evaluator, what its
checkpoint records, its summary rows; a method (:mod:`xrobot.methods`) its training phases.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

from xrobot.errors import MAX_COUNT, MAX_SEED, MAX_THREADS, XRobotError, check_int
from xrobot.report import RunDir, epoch_progress

if TYPE_CHECKING:  # xrobot.methods imports this package's options
    from xrobot.methods import Method

__all__ = ["Domain", "DomainArrays", "Training", "run_pipeline", "run_name", "run_state", "check_run_options",
           "check_evaluation_options"]


@dataclass
class DomainArrays:
    """A run's training data as :class:`xrobot.core.data.DomainData`: both domains' proxy tasks and the
    source's target task, and each domain's state layout (``layouts``, keyed as the domain keys them).
    ``tgt_target``, the target domain's own target-task demos, only for a method that reads them
    (:attr:`xrobot.methods.base.Method.reads_target_demos`: the target oracle, never a transfer)."""

    src_proxy: Any
    tgt_proxy: Any
    src_target: Any
    layouts: dict[str, Any]
    tgt_target: Any = None

    def normalized(self, normalizers) -> "DomainArrays":
        src, tgt = normalizers
        return DomainArrays(src.apply(self.src_proxy), tgt.apply(self.tgt_proxy), src.apply(self.src_target),
                            self.layouts, None if self.tgt_target is None else tgt.apply(self.tgt_target))

    def sizes(self) -> dict[str, int]:
        out = {"src_proxy": len(self.src_proxy), "tgt_proxy": len(self.tgt_proxy), "src_target": len(self.src_target)}
        if self.tgt_target is not None:
            out["tgt_target"] = len(self.tgt_target)
        return out


class Domain:
    """What an experiment family supplies to the pipeline. Built from a validated run config."""

    config_key: ClassVar[str] = "transfer"
    """Key of the run config in ``config.json`` (and of the report's config section)."""
    offers_target_demos: ClassVar[bool] = False
    """Whether :meth:`load_data` gives the target domain's target-task demos (``tgt_target``) to a
    method that reads them (the target oracle)."""

    def __init__(self, cfg: Any):
        self.cfg = cfg

    def method_settings(self) -> dict[str, Any]:
        """Values of the method's training config that the domain sets from its own options (the
        robot's grip-site motion anchor is the latent method's latent-action anchor); none by default."""
        return {}

    # -- what the run is about ------------------------------------------------------------------
    @property
    def num_tasks(self) -> int:
        raise NotImplementedError

    @property
    def default_preset(self) -> str:
        return "paper"

    def alignment_key(self) -> dict:
        """What an alignment depends on beside its training options (``aligned.pt``, resume)."""
        raise NotImplementedError

    def alignment_meta(self, layouts: dict) -> dict:
        """What ``aligned.pt`` records of the alignment (``--align-from`` checks it)."""
        return self.alignment_key()

    def config_record(self) -> dict:
        """Extra entries of ``config.json`` and of the metrics' header."""
        return {}

    def metrics_header(self) -> dict:
        return {}

    # -- data --------------------------------------------------------------------------------------
    def ensure_data(self) -> dict[str, Path]:
        """Each domain's demo file, collecting what is missing."""
        raise NotImplementedError

    def load_data(self, paths: dict[str, Path]) -> DomainArrays:
        raise NotImplementedError

    def check_data(self) -> None:
        """Refuse, before anything is written, demo files already there that this run cannot use
        (another robot, controller or version); collection only ever adds to the usable ones."""

    def check_alignment(self, path: Path, alignment: dict, layouts: dict) -> None:
        """Refuse a resumed or reused alignment ``path`` made on other data (its ``alignment`` meta)."""

    # -- phases the domain adds ----------------------------------------------------------------
    def after_alignment(self, training: "Training", model) -> None:
        """Called between alignment and adaptation (a method with an alignment only)."""

    def checkpoint_meta(self, layouts: dict) -> dict:
        """The checkpoint's ``meta``: what rebuilds the domains' envs and reads their states."""
        raise NotImplementedError

    def evaluate(self, training: "Training", policy) -> None:
        """Evaluate the adapted policy, zero-shot on the target domain (and the source, for
        reference), into ``training.metrics``."""
        raise NotImplementedError

    def analyse(self, training: "Training", model) -> None:
        """The domain's diagnostics after evaluation (alignment score, pictures...)."""

    # -- report --------------------------------------------------------------------------------
    def summary_rows(self, metrics: dict) -> list[tuple[str, object]]:
        raise NotImplementedError

    def charts(self, metrics: dict) -> list[tuple[str, dict]]:
        from xrobot.pipeline.summary import training_charts

        return training_charts(metrics)

    def figures(self, metrics: dict) -> list[tuple[str, str]]:
        return []


@dataclass
class Training:
    """One run in progress: what a method's training and a domain's phases read and record."""

    cfg: Any
    domain: Domain
    method: "Method"
    settings: Any
    """The method's training config (``AlignConfig``, ``GamaConfig``)."""
    run: RunDir
    metrics: dict
    data: DomainArrays | None = None
    """Normalised training data."""
    raw: DomainArrays | None = None
    """The same data, unnormalised."""
    normalizers: list | None = None
    device: Any = None
    aligned: Any = None
    """The alignment to continue from (a resumed run's or ``--align-from``'s), or None."""
    phases: list[str] = field(default_factory=list)

    def progress(self, desc: str):
        return epoch_progress(desc, self.cfg.progress)

    def finish(self, name: str, record: dict) -> None:
        """Record phase ``name`` as done (its ``metrics["phases"]`` entry) in the status file."""
        self.metrics["phases"][name] = record
        self.phases.append(name)
        self.run.set_status("running", phases=self.phases)

    def done(self, name: str, start: float, **extra) -> None:
        """:meth:`finish` for a phase that began at ``start`` (``time.time()``)."""
        self.finish(name, {"seconds": time.time() - start, **extra})


#: Options that do not change what a run computes (left out of its directory's name and of the
#: comparison of a rerun with the run already in its directory).
_NOT_IN_NAME = ("out", "progress", "threads", "workers", "device", "data_dir", "overwrite", "recipe",
                "recipe_overrides")


def run_name(cfg: Any, readable: str, shown: tuple[str, ...], baseline: dict | None = None) -> str:
    """``readable``, plus ``_<hash>`` of every other option that differs from its default (or from
    ``baseline``'s value: the recipe's), so that two runs with different options never share a
    directory (``shown`` are the options ``readable`` spells out)."""
    baseline = baseline or {}
    given = {f: getattr(cfg, f) for f in cfg.__dataclass_fields__}
    fresh = type(cfg)()  # the field defaults
    defaults = {**{f: getattr(fresh, f) for f in given}, **baseline}
    rest = {k: v for k, v in given.items() if v != defaults[k] and k not in shown and k not in _NOT_IN_NAME}
    if not rest:
        return readable
    digest = hashlib.sha256(json.dumps(rest, sort_keys=True, default=str).encode()).hexdigest()[:8]
    return f"{readable}_{digest}"


def check_run_options(cfg: Any, domain_cls: type[Domain]) -> "Method":
    """The checks every run config shares, made before anything is written; returns its method
    (refusing the options it does not take)."""
    from xrobot.core.runtime import resolve_device
    from xrobot.methods import get_method, governed_options

    method = get_method(cfg.method)
    method.check_options(cfg, governed_options(type(cfg)))
    for name, value in vars(cfg).items():  # every number: finite (inf or 1e400 would train on NaN)
        if isinstance(value, float) and not math.isfinite(value):
            raise XRobotError(f"--{name.replace('_', '-')} must be a finite number, got {value}")
    for name, low in (("seed", 0), ("episodes", 1), ("demos", 1), ("threads", 1), ("source_episodes", 0),
                      ("video", 0)):
        _check_count(name, getattr(cfg, name), low)
    if isinstance(getattr(cfg, "workers", None), int):
        check_int("--workers", cfg.workers, 1, MAX_THREADS)
    if not cfg.lam >= 0:  # also refuses NaN
        raise XRobotError(f"--lam must be >= 0, got {cfg.lam}")
    if not cfg.use_bc and cfg.lam == 0:
        raise XRobotError("--no-bc with --lam 0 leaves nothing to align; set --lam > 0")
    resolve_device(cfg.device)  # a GPU asked for and absent: refused now, not after writing the run
    if Path(cfg.data_dir).exists() and not Path(cfg.data_dir).is_dir():
        raise XRobotError(f"--data-dir {cfg.data_dir!r} is a file, not a directory of demo files")
    from xrobot.safeio import check_out_path

    check_out_path("--data-dir", cfg.data_dir)
    if cfg.out:
        _check_out_dir(cfg.out)
    return method


def _check_out_dir(out: str) -> None:
    """``--out`` may be absent or a directory; a path below a file is refused (a file itself is
    refused by the run's claim, which names what it is)."""
    from xrobot.safeio import check_out_path

    path = Path(out)
    if not (path.exists() and not path.is_dir()):
        check_out_path("--out", path)


def _check_count(name: str, value: Any, low: int) -> None:
    """``value`` (None: the option's own default) an integer >= ``low``, or a one-line error."""
    flag = f"--{name.replace('_', '-')}"
    if value is None:
        return
    high = MAX_SEED if name == "seed" else MAX_THREADS if name in ("threads", "workers") else MAX_COUNT
    check_int(flag, value, low, high)


def check_evaluation_options(episodes: int, video: int | None, seed: int) -> None:
    """A re-evaluation's options, checked before a policy is loaded or an env built."""
    for name, value, low in (("episodes", episodes, 1), ("seed", seed, 0), ("video", video, 0)):
        _check_count(name, value, low)


def run_pipeline(cfg: Any, domain: Domain) -> dict:
    """One transfer run end to end on a validated ``cfg``; returns the metrics of ``metrics.json``."""
    from xrobot.core.runtime import torch_threads

    with torch_threads(cfg.threads):
        return _run(cfg, domain)


def _run(cfg: Any, domain: Domain) -> dict:
    from xrobot.methods import get_method

    method = get_method(cfg.method)
    settings = method.training_config(cfg, domain)
    domain.check_data()
    run = RunDir(cfg.out)
    # checked first without touching the directory, so that a refusal writes nothing
    if _claim(run, cfg, settings, domain, clear=False) == "complete":
        print(f"{run.path} is already complete with these options: its results stand (--overwrite reruns it)",
              file=sys.stderr)
        return run.read_metrics()
    run.create()
    # one process per run directory, for the run's lifetime (released however this process ends)
    with run.lock():
        if _claim(run, cfg, settings, domain) == "complete":  # another process finished it meanwhile
            return run.read_metrics()
        return _run_locked(cfg, domain, method, settings, run)


def _run_locked(cfg: Any, domain: Domain, method: Any, settings: Any, run: RunDir) -> dict:
    from xrobot import __version__
    from xrobot.core.data import fit_normalizers
    from xrobot.core.runtime import resolve_device, seed_everything
    from xrobot.methods.latent import load_checkpoint, read_alignment_meta

    # an unfinished run here continues (checked before anything in the directory is overwritten)
    resumed = (method.unfinished_alignment(run, settings, domain.alignment_key(), announce=cfg.progress)
               if method.resumable and not cfg.align_from else None)
    run.write_config({domain.config_key: asdict(cfg), "align": settings.to_dict(),
                      **domain.config_record(), "xrobot_version": __version__})
    run.set_status("running", phases=[])
    metrics: dict = {**domain.metrics_header(), "config": asdict(cfg), "phases": {}, "xrobot_version": __version__}
    t = Training(cfg, domain, method, settings, run, metrics)
    try:
        start = time.time()
        paths = domain.ensure_data()
        t.raw = domain.load_data(paths)
        t.done("data", start, samples=t.raw.sizes(), files={k: str(v) for k, v in paths.items()})

        seed_everything(settings.seed)
        t.device = resolve_device(settings.device)
        if cfg.progress:
            print(f"training on {t.device}", file=sys.stderr)
        t.aligned = resumed
        if cfg.align_from:
            path, alignment = read_alignment_meta(cfg.align_from)
            domain.check_alignment(path, alignment, t.raw.layouts)
            t.aligned = load_checkpoint(path)
        elif resumed is not None:
            domain.check_alignment(run.aligned, resumed.meta["alignment"], t.raw.layouts)
        if t.aligned is not None:
            settings.check_architecture(t.aligned.config)
        t.normalizers = (t.aligned.normalizers if t.aligned is not None
                         else fit_normalizers([t.raw.src_proxy, t.raw.tgt_proxy]))
        t.data = t.raw.normalized(t.normalizers)
        trained = method.train(t)

        meta = domain.checkpoint_meta(t.raw.layouts)
        trained.save(run.checkpoint, trained.model, settings, t.normalizers, meta)
        t.phases.append("checkpoint")
        run.set_status("running", phases=t.phases)

        start = time.time()
        domain.evaluate(t, trained.policy_cls(trained.model, settings, t.normalizers, meta, device=t.device))
        t.done("evaluate", start)
        domain.analyse(t, trained.model)
        _write_metrics_and_report(t)
        run.set_status("complete", phases=t.phases)
        return metrics
    except KeyboardInterrupt:
        run.set_status("interrupted", phases=t.phases)
        _write_metrics_and_report(t, incomplete=True)
        raise
    except Exception as e:
        run.set_status("failed", phases=t.phases, error=f"{type(e).__name__}: {e}")
        raise


def run_state(cfg: Any, domain: Domain) -> str:
    """What running the validated ``cfg`` would do with its run directory, without touching it:
    ``"new"``, ``"resume"`` (an unfinished run of the same options) or ``"complete"`` (a finished
    one, whose results stand); a directory that is not a run, or a run of other options, is
    refused in one line naming the differing options (``--overwrite`` would replace it)."""
    from xrobot.methods import get_method

    return _claim(RunDir(cfg.out), cfg, get_method(cfg.method).training_config(cfg, domain), domain, clear=False)


def _claim(run: RunDir, cfg: Any, settings: Any, domain: Domain, clear: bool = True) -> str:
    """Whether ``cfg`` may write into ``run``: ``"new"`` (empty, or cleared with ``--overwrite``),
    ``"resume"`` (an unfinished run of the same options) or ``"complete"`` (a finished one); a
    directory that is not a run, or a run of other options without ``--overwrite``, is refused."""
    from xrobot.options import config_differences
    from xrobot.safeio import DamagedFileError

    if run.is_empty():
        return "new"
    if not run.path.is_dir() or not run.config.is_file():
        raise XRobotError(f"--out {str(run.path)!r} exists and is not an xrobot run directory (no config.json); "
                          f"choose another --out")
    try:
        saved = run.read_config()  # a damaged or non-object config.json: one line naming it
        state = run.read_status().get("state", "unknown")
    except OSError as e:
        raise XRobotError(f"--out {str(run.path)!r}: its config.json is unreadable ({e.strerror or e}); "
                          f"choose another --out") from None
    except DamagedFileError:
        if not cfg.overwrite:
            raise
        if clear:  # a damaged run is replaced only when asked to, as any other
            run.clear()
        return "new"
    fresh = type(cfg)()  # the field defaults, for options an older run did not record
    defaults = {f: getattr(fresh, f) for f in cfg.__dataclass_fields__}
    labels = ("run", "now")
    want = {k: v for k, v in asdict(cfg).items() if k not in _NOT_IN_NAME}
    diff = config_differences(want, saved.get(domain.config_key, {}), defaults=defaults, labels=labels)
    if not diff:  # the same run options: the same training config, unless xrobot's defaults changed
        # (a training field the run predates had its default then)
        diff = config_differences(settings.to_dict(), saved.get("align", {}), defaults=type(settings)().to_dict(),
                                  ignore=("device",), labels=labels)
    if cfg.overwrite:
        if clear:
            run.clear()
        return "new"
    if diff:
        raise XRobotError(f"--out {str(run.path)!r} holds a {state} run made with other options ({'; '.join(diff)}); "
                          f"rerun with them, choose another --out, or pass --overwrite to replace it")
    return "complete" if state == "complete" and run.metrics.is_file() else "resume"


def _write_metrics_and_report(t: Training, incomplete: bool = False) -> None:
    from xrobot.report import write_report

    t.metrics["incomplete"] = incomplete
    t.run.write_metrics(t.metrics)
    write_report(t.run.path, t.metrics, {t.domain.config_key: asdict(t.cfg), "align": t.settings.to_dict()},
                 t.domain.summary_rows(t.metrics), t.domain.charts(t.metrics), figures=t.domain.figures(t.metrics))
