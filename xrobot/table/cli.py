"""``xrobot table NAME``: one of the paper's tables (or this package's comparisons) as one
resumable command, on this machine's processes or on a Ray cluster."""

from __future__ import annotations

import sys

__all__ = ["add_table_command"]


def add_table_command(subparsers) -> None:
    from xrobot.options import add_command
    from xrobot.table.run import TableConfig
    from xrobot.table.spec import table_names

    add_command(subparsers, "table", TableConfig, _cmd_table,
                help="run one of the paper's tables, resumably, locally or on Ray",
                description="Run every cell (variant x seed x target) of a table that is not "
                            "complete yet, then write table.md, cells.csv and table.html under "
                            "--out. Rerun the same command to continue an interrupted table. "
                            "Tables: " + ", ".join(table_names()) + ".")


def _cmd_table(args) -> int:
    from xrobot.errors import XRobotError
    from xrobot.options import given_options, int_list
    from xrobot.table.report import write_table
    from xrobot.table.run import BACKENDS, TableConfig, plan_table, run_table
    from xrobot.table.spec import get_table

    cfg = TableConfig(**given_options(args, TableConfig))

    if cfg.backend not in BACKENDS:
        from xrobot.errors import bad_choice

        raise bad_choice("backend", cfg.backend, BACKENDS)
    if cfg.jobs < 1:
        raise XRobotError(f"--jobs must be >= 1, got {cfg.jobs}")
    table = get_table(cfg.name)
    rows = None
    if cfg.controller is not None:
        from xrobot.table.spec import get_family

        family = get_family(table.family)
        controllers = list(dict.fromkeys(r["controller"] for r in table.rows if "controller" in r))
        if cfg.controller not in controllers:
            from xrobot.errors import bad_choice

            raise bad_choice(f"controller for table {table.name!r}", cfg.controller, controllers or ("none",))
        rows = [family.row_label(r) for r in table.rows if r.get("controller") == cfg.controller]
    if cfg.pairs is not None:
        from xrobot.table.spec import get_family

        family = get_family(table.family)
        have = list(dict.fromkeys(f"{r['src']}:{r['tgt']}" for r in table.rows if "src" in r))
        pairs = [p.strip() for p in cfg.pairs.split(",") if p.strip()]
        for pair in pairs:
            if pair not in have:
                from xrobot.errors import bad_choice

                raise bad_choice(f"pair for table {table.name!r}", pair, have or ("none",))
        picked = [family.row_label(r) for r in table.rows if f"{r.get('src')}:{r.get('tgt')}" in pairs]
        rows = picked if rows is None else [r for r in rows if r in picked]
    if cfg.settings or cfg.mazes:
        keep = lambda r: ((not cfg.settings or r.get("setting") in cfg.settings.split(","))
                          and (not cfg.mazes or r.get("maze") in cfg.mazes.split(",")))
        from xrobot.table.spec import get_family

        family = get_family(table.family)
        rows = [family.row_label(r) for r in table.rows if keep(r)]
        if not rows:
            raise XRobotError(f"--settings {cfg.settings} --mazes {cfg.mazes}: no row of table {table.name!r}; "
                              f"its rows: {', '.join(family.row_label(r) for r in table.rows)}")
    out = cfg.out
    if out is None and cfg.controller is not None:  # one table directory per controller's matrix
        from pathlib import Path

        out = Path("runs") / "tables" / f"{table.name}-{cfg.controller}_{cfg.protocol}"
    run = plan_table(table, cfg.protocol, int_list("--seeds", cfg.seeds), int_list("--targets", cfg.targets),
                     out, cfg.device, cfg.data_dir, rows)
    try:
        run_table(run, cfg.backend, cfg.jobs, cfg.address, cfg.report_only,
                  None if cfg.variants is None else variant_labels(cfg.variants, [c.variant.label for c in run.cells]))
    except KeyboardInterrupt:
        write_table(run, sys.argv[2:] if len(sys.argv) > 2 else None)
        raise
    path = write_table(run, [cfg.name] + sys.argv[3:] if sys.argv[1:2] == ["table"] else None)
    print(path.read_text())
    print(f"table: {path} (and {path.with_name('cells.csv')}, {path.with_name('table.html')})")
    missing = sum(c.metrics is None for c in run.cells)
    return 1 if missing and not cfg.report_only and any(c.error for c in run.cells) else 0


def variant_labels(text: str, labels: list[str]) -> list[str]:
    """The labels ``--variants`` names: comma-separated, where a label that itself holds commas
    (``ours, both anchors, lam=0``) is named whole; a name that is no label is kept as typed, for
    the table to refuse with the valid choices."""
    norm = lambda name: ",".join(part.strip() for part in name.split(","))
    known = {norm(label): label for label in labels}
    parts, out, i = [part.strip() for part in text.split(",")], [], 0
    while i < len(parts):
        for j in range(len(parts), i, -1):  # the longest run of parts that is one label
            if ",".join(parts[i:j]) in known:
                out.append(known[",".join(parts[i:j])])
                i = j
                break
        else:
            out.append(parts[i])
            i += 1
    return out
