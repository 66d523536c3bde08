"""Running a table: plan its cells, refuse what would mix options, collect the demos once, run the
missing cells on a backend (local processes or Ray tasks), and tabulate every finished cell.

A cell is one run of the pipeline in its own run directory under the table's ``out``; the
pipeline's own rule keeps a table safe to resume: a finished cell is never rerun, an unfinished
one continues, and one made with other options stops the table before anything runs, naming
the options (:func:`xrobot.pipeline.run_state`).
"""

from __future__ import annotations

import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from xrobot.errors import XRobotError, bad_choice
from xrobot.options import option
from xrobot.safeio import DamagedFileError, check_out_path, read_json
from xrobot.table.spec import Family, Table, Variant, get_family

__all__ = ["TableConfig", "Cell", "TableRun", "plan_table", "run_table", "BACKENDS"]

BACKENDS = ("local", "ray")


@dataclass(kw_only=True)
class TableConfig:
    """Options of ``xrobot table`` (:func:`plan_table`, then :func:`run_table`)."""

    name: str = option(positional=True, metavar="NAME")
    """The table to run, one of those the description lists."""
    protocol: str = "cpu"
    """``paper``, ``cpu`` (this machine's reduced scale), ``quick`` (a smoke test) or, for the
    robot, ``100-demos`` or ``150-demos``."""
    seeds: str | None = None
    """Seeds, e.g. ``0-3`` (default: the protocol's)."""
    targets: str | None = None
    """Target tasks or goals, e.g. ``0,4,8`` (default: the protocol's)."""
    settings: str | None = None
    """Maze tables: the settings to run, e.g. ``O,OA,D``."""
    mazes: str | None = None
    """Maze tables: the mazes to run, e.g. ``umaze``."""
    controller: str | None = None
    """Robot tables with a row per controller (robots): ``osc`` or ``joint``."""
    pairs: str | None = option(None, metavar="SRC:TGT,...")
    """Robot tables with a row per robot pair (robots): only these ordered pairs, e.g. ``Panda:IIWA``."""
    out: str | None = None
    """Where the cells and the tables go (default ``runs/tables/NAME_PROTOCOL``, with --controller
    ``runs/tables/NAME-CONTROLLER_PROTOCOL``)."""
    data_dir: str | None = None
    """Demo files' directory (default: each family's)."""
    device: str = "auto"
    """``auto``, ``cpu`` or ``cuda`` (on Ray, a cuda cell asks for one GPU)."""
    backend: str = "local"
    """``local`` (processes on this machine) or ``ray``."""
    address: str | None = None
    """Ray cluster address (default: a local Ray for this table)."""
    jobs: int = 1
    """Cells at a time."""
    variants: str | None = option(None, metavar="LABELS")
    """Run only these columns' cells, comma-separated labels as the table prints them (the table
    still reports every finished cell)."""
    report_only: bool = False
    """Run nothing: tabulate the finished cells."""


@dataclass
class Cell:
    """One run of a table: a row, a variant, a seed and a target, and its validated config."""

    row: dict
    row_label: str
    variant: Variant
    seed: int
    target: int
    config: Any
    state: str = "new"
    metrics: dict | None = None
    error: str | None = None
    source: "Cell | None" = None
    """The cell whose alignment this one reuses (its variant's ``align_from``), or None."""


@dataclass
class TableRun:
    """A planned (and perhaps run) table: its spec, protocol, cells and where it writes."""

    table: Table
    family: Family
    protocol: str
    seeds: list[int]
    out: Path
    cells: list[Cell] = field(default_factory=list)
    seconds: float = 0.0


def cell_dir(root: Path, row_label: str, variant: Variant, seed: int, target: int) -> Path:
    """``<out>/<row>_<variant>/target<k>_seed<s>``: plain names, one folder per row and variant."""
    name = re.sub(r"[^A-Za-z0-9._=+-]+", "_", f"{row_label} {variant.label}".strip()).strip("_")
    return root / name / f"target{target}_seed{seed}"


def plan_table(table: Table, protocol: str = "cpu", seeds: list[int] | None = None,
               targets: list[int] | None = None, out: str | Path | None = None, device: str = "auto",
               data_dir: str | None = None, rows: list[str] | None = None) -> TableRun:
    """Every cell of ``table`` under ``protocol`` as a validated config, with the state of its
    run directory; refuses, before anything runs, a cell made with other options."""
    from xrobot.pipeline import run_state
    from xrobot.report import RunDir
    from xrobot.table.owner import check_table_dir

    family = get_family(table.family)
    if protocol not in family.protocols:
        raise bad_choice("protocol", protocol, tuple(family.protocols))
    p = family.protocols[protocol]
    seeds = list(p.seeds) if seeds is None else seeds
    if not seeds or any(s < 0 for s in seeds):
        raise XRobotError(f"--seeds must be non-negative integers, got {seeds}")
    root = Path(out or Path("runs") / "tables" / f"{table.name}_{protocol}")
    check_out_path("--out", root)
    variants = table.variants + (family.calibration_variants() if table.calibration else ())
    chosen_rows = [r for r in table.rows if rows is None or family.row_label(r) in rows]
    if rows is not None and len(chosen_rows) != len(rows):
        raise bad_choice("row", next(r for r in rows if r not in {family.row_label(x) for x in table.rows}),
                         [family.row_label(x) for x in table.rows])
    run = TableRun(table, family, protocol, seeds, root)
    for row in chosen_rows:
        label = family.row_label(row)
        for target in (targets if targets is not None else family.targets(row, p.targets)):
            for variant in family.row_variants(row, variants):
                for seed in seeds:
                    options = {**p.options, **(p.row_options(row) if p.row_options else {}), "device": device,
                               "out": str(cell_dir(root, label, variant, seed, target))}
                    if data_dir is not None:
                        options["data_dir"] = data_dir
                    if variant.align_from is not None:  # set once that alignment exists (_reuse_alignment)
                        source = _variant(variants, variant.align_from, variant)
                        aligned = cell_dir(root, label, source, seed, target)
                        if RunDir(aligned).aligned.is_file():
                            options["align_from"] = str(aligned)
                    cfg = family.cell_config(row, variant, seed, target, options)
                    run.cells.append(Cell(dict(row), label, variant, seed, target, cfg))
    _link_sources(run)
    check_table_dir(run)  # a directory that is not this table's: refused before its cells are read
    for cell in run.cells:
        try:
            cell.state = run_state(cell.config, family.domain(cell.config))
        except DamagedFileError as e:  # reported as this cell's; the others go on
            cell.state, cell.error = "damaged", str(e)
    return run


def _variant(variants: tuple[Variant, ...], label: str, by: Variant) -> Variant:
    """The variant labelled ``label``, which ``by`` reuses the alignment of."""
    for v in variants:
        if v.label == label:
            return v
    aligning = ", ".join(v.label for v in variants if v.align_from is None)
    raise XRobotError(f"variant {by.label!r} reuses the alignment of {label!r}, which is not a column of the table; "
                      f"valid choices: {aligning}")


def _link_sources(run: TableRun) -> None:
    """Point each cell of a variant with ``align_from`` at the cell it reuses the alignment of."""
    by_key = {(c.row_label, c.variant.label, c.seed, c.target): c for c in run.cells}
    for c in run.cells:
        if c.variant.align_from is not None:
            c.source = by_key.get((c.row_label, c.variant.align_from, c.seed, c.target))
            if c.source is None:
                raise XRobotError(f"variant {c.variant.label!r} reuses the alignment of {c.variant.align_from!r}, "
                                  f"which row {c.row_label or 'of this table'!r} does not run")


def _reuse_alignment(cell: Cell) -> bool:
    """Give ``cell`` its source cell's alignment (``align_from``) once that cell has run; False,
    with the cell's error set, when there is none to reuse."""
    import dataclasses

    from xrobot.report import RunDir

    source = Path(cell.source.config.out)
    if not RunDir(source).aligned.is_file():
        cell.error = f"the cell whose alignment it reuses ({source}) did not align"
        return False
    if cell.config.align_from is None:
        cell.config = dataclasses.replace(cell.config, align_from=str(source)).validate()
    return True


def run_table(run: TableRun, backend: str = "local", jobs: int = 1, address: str | None = None,
              report_only: bool = False, variants: list[str] | None = None) -> TableRun:
    """Run the cells of ``run`` that are not complete (none with ``report_only``; only those of the
    variants labelled ``variants``, if given) and read every finished cell's metrics; a failed cell
    is recorded and the others go on."""
    from xrobot.report import RunDir

    if backend not in BACKENDS:
        raise bad_choice("backend", backend, BACKENDS)
    if jobs < 1:
        raise XRobotError(f"--jobs must be >= 1, got {jobs}")
    from xrobot.safeio import RunLock
    from xrobot.table.owner import check_table_dir, write_table_manifest

    labels = list(dict.fromkeys(c.variant.label for c in run.cells))
    for label in variants or ():
        if label not in labels:
            raise bad_choice("variant", label, labels)
    check_table_dir(run, report_only)  # a directory holding something else: refused before any cell
    todo = [] if report_only else [c for c in run.cells if c.state not in ("complete", "damaged")
                                   and (variants is None or c.variant.label in variants)]
    for c in list(todo):  # a reused alignment runs first, even in a column not asked for
        if c.source is not None and c.source.state not in ("complete", "damaged") and c.source not in todo:
            todo.insert(0, c.source)
    for c in run.cells:
        if c.state == "damaged":
            print(f"{c.config.out}: skipped, {c.error}", file=sys.stderr, flush=True)
    start = time.time()
    lock = RunLock(run.out, "table directory")
    if todo:
        write_table_manifest(run)
        lock.acquire()  # one table per directory (each cell also locks its own run directory)
        # counted over the columns asked for (--variants), not the whole table's
        asked = [c for c in run.cells if variants is None or c.variant.label in variants]
        complete = sum(c.state == "complete" for c in asked)
        print(f"{complete} of {len(asked)} cells complete; running {len(todo)}"
              f"{' (of the variants ' + ', '.join(variants) + ')' if variants else ''} on {backend} ({jobs} at a time)",
              file=sys.stderr, flush=True)
        run.family.prepare_data([c.config for c in todo], jobs)
        runner = _run_local if backend == "local" else _run_ray
        # two waves: the cells that align, then those that reuse an alignment made in the first
        later = [c for c in todo if c.source is not None and c.source in todo]
        first = [c for c in todo if c not in later]
        try:
            runner(run, first, jobs, address, (0, len(todo)))
            ready = [c for c in later if _reuse_alignment(c)]
            for c in later:
                if c.error:
                    _report(len(first) + later.index(c) + 1, len(todo), c, start)
            runner(run, ready, jobs, address, (len(todo) - len(ready), len(todo)))
        finally:
            lock.release()
    run.seconds = time.time() - start
    for c in run.cells:
        rd = RunDir(c.config.out)
        if c.state == "damaged":  # its options cannot be checked: not tabulated
            continue
        try:
            if c.metrics is None and rd.read_status().get("state") == "complete" and rd.metrics.exists():
                c.metrics = read_json(rd.metrics, what="metrics.json")
        except DamagedFileError as e:  # this cell is reported damaged; the others are tabulated
            c.metrics, c.error = None, str(e)
    return run


def _cell_job(family: str, module: str, cfg) -> dict:
    """One cell in a worker (a process of its own, or a Ray task): one torch thread, the
    family's run of the pipeline."""
    import os

    import torch

    os.environ.setdefault("MUJOCO_GL", "egl")
    torch.set_num_threads(1)
    return get_family(family, module).run(cfg)


def _report(i: int, n: int, cell: Cell, start: float) -> None:
    what = f"[{i}/{n}] {cell.row_label + ' ' if cell.row_label else ''}{cell.variant.label} seed {cell.seed} " \
           f"target {cell.target}"
    if cell.error:
        print(f"{what} FAILED: {cell.error}", file=sys.stderr, flush=True)
    else:
        print(f"{what}: {cell.metrics['success_rate']:.2f} ({time.time() - start:.0f} s)", file=sys.stderr, flush=True)


def _cell_process(conn, family: str, module: str, cfg, parent: int | None = None) -> None:
    """A local cell's process: runs the cell and sends back ``(outcome, value)``. It stops when
    the table tells it to, once: it ignores SIGINT (a terminal's Ctrl-C reaches every process of
    the group, and a second one would cut short the cell's own clean stop) and takes the table's
    SIGTERM as Ctrl-C, so its run saves what it has and stops as an interrupted ``xrobot
    transfer`` does."""
    import signal

    from xrobot.interrupt import terminate_as_interrupt

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, terminate_as_interrupt)
    _die_with_parent(parent)
    try:
        outcome = ("done", _cell_job(family, module, cfg))
    except KeyboardInterrupt:
        outcome = ("interrupted", None)
    except Exception as e:  # reported as the cell's failure; the other cells go on
        outcome = ("failed", f"{type(e).__name__}: {e}")
    try:
        conn.send(outcome)
    except OSError:  # the table died (kill -9): nobody to tell; its rerun reads the run directory
        pass
    finally:
        conn.close()


def _die_with_parent(parent: int | None) -> None:
    """Linux: have the kernel send this process SIGTERM (taken as Ctrl-C: the cell saves and
    stops) when the table's process dies, even by ``kill -9``, so no cell runs on as an orphan."""
    import ctypes
    import os
    import signal

    if parent is None or not sys.platform.startswith("linux"):
        return
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM), 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the table died before the request took effect
        os.kill(os.getpid(), signal.SIGTERM)


#: How long interrupted cells have to save their state before their processes are killed.
STOP_GRACE_S = 60.0


def _stop_cells(processes: list) -> None:
    """Interrupt the running cells (SIGTERM, then SIGKILL after :data:`STOP_GRACE_S`), so an
    interrupted table leaves no cell running on after it."""
    for proc in processes:
        if proc.is_alive():
            proc.terminate()
    deadline = time.time() + STOP_GRACE_S
    for proc in processes:
        proc.join(max(0.0, deadline - time.time()))
        if proc.is_alive():
            proc.kill()
            proc.join()


def _run_local(run: TableRun, todo: list[Cell], jobs: int, address: str | None,
               count: tuple[int, int] | None = None) -> None:
    """Each cell in a spawned process of its own, ``jobs`` at a time. The table owns its cells'
    processes: interrupted (Ctrl-C, or `kill`, which the CLI raises as Ctrl-C) it interrupts the
    running cells, waits for them to save, and starts no more."""
    import multiprocessing as mp
    import os
    from multiprocessing.connection import wait

    ctx = mp.get_context("spawn")
    start, waiting, running, (finished, total) = time.time(), list(todo), {}, count or (0, len(todo))
    try:
        while waiting or running:
            while waiting and len(running) < jobs:
                cell = waiting.pop(0)
                receive, send = ctx.Pipe(duplex=False)
                proc = ctx.Process(target=_cell_process, args=(send, run.family.name, run.family.module, cell.config,
                                                                   os.getpid()))
                proc.start()
                send.close()  # the child holds the only writer: its exit reads as EOF here
                running[receive] = (proc, cell)
            for receive in wait(list(running)):
                proc, cell = running.pop(receive)
                try:
                    outcome, value = receive.recv()
                except EOFError:
                    outcome, value = "failed", "its process ended without a result"
                proc.join()
                if outcome == "done":
                    cell.metrics = value
                else:
                    cell.error = value if outcome == "failed" else "interrupted"
                finished += 1
                _report(finished, total, cell, start)
    except BaseException:
        _stop_cells([proc for proc, _ in running.values()])
        raise


def _run_ray(run: TableRun, todo: list[Cell], jobs: int, address: str | None,
             count: tuple[int, int] | None = None) -> None:
    if not todo:
        return
    try:
        import ray
    except ImportError:
        raise XRobotError("--backend ray needs Ray: pip install -e '.[ray]' (or pip install 'ray>=2.60')") from None
    started_here = not ray.is_initialized()
    if started_here:
        # a local Ray for this table when no cluster is given; the cells' run directories (and the
        # demo files) must be on a path every worker sees
        ray.init(address=address, num_cpus=None if address else jobs, include_dashboard=False,
                 log_to_driver=False, ignore_reinit_error=True)
    try:
        def gpus(cell: Cell) -> float:
            return 1.0 if str(cell.config.device).startswith("cuda") else 0.0

        remote = ray.remote(_cell_job)
        start = time.time()
        refs = {remote.options(num_cpus=1, num_gpus=gpus(c)).remote(run.family.name, run.family.module, c.config): c
                for c in todo}
        pending, (i, total) = list(refs), count or (0, len(todo))
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                cell, i = refs[done[0]], i + 1
                try:
                    cell.metrics = ray.get(done[0])
                except Exception as e:
                    cell.error = f"{type(e).__name__}: {e}"
                _report(i, total, cell, start)
        except BaseException:  # on a cluster the tasks outlive this driver unless cancelled
            for ref in pending:
                ray.cancel(ref)  # a running task gets KeyboardInterrupt and saves its state
            raise
    finally:
        if started_here:
            ray.shutdown()
