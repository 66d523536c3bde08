"""``xrobot table NAME``: one of the paper's tables (or this package's comparisons) as one
resumable command, on this machine's processes or on a Ray cluster."""

from __future__ import annotations

import sys

__all__ = ["add_table_command"]


def _ints(flag: str, text: str | None) -> list[int] | None:
    """``"0-3"``, ``"0,4,8"``, ``"0-2,7"`` -> the integers; None stays None."""
    from xrobot.errors import XRobotError

    if text is None:
        return None
    out: list[int] = []
    try:
        for part in text.split(","):
            lo, _, hi = part.strip().partition("-")
            first, last = int(lo), int(hi or lo)
            if last < first:
                raise XRobotError(f"{flag} {text!r}: the range {part.strip()!r} is empty (it runs downwards); "
                                  f"write it as {last}-{first}")
            if last - first > 100_000:
                raise XRobotError(f"{flag} {text!r}: the range {part.strip()!r} has {last - first + 1} values; "
                                  f"expected a few integers such as '0-3' or '0,4,8'")
            out.extend(range(first, last + 1))
    except ValueError as e:
        if isinstance(e, XRobotError):
            raise
        raise XRobotError(f"{flag} {text!r}: expected integers such as '0-3' or '0,4,8'") from None
    return out


def add_table_command(subparsers) -> None:
    from xrobot.table.spec import table_names

    p = subparsers.add_parser("table", help="run one of the paper's tables, resumably, locally or on Ray",
                              description="Run every cell (variant x seed x target) of a table that is not "
                                          "complete yet, then write table.md, cells.csv and table.html under "
                                          "--out. Rerun the same command to continue an interrupted table.")
    p.add_argument("name", metavar="NAME", help="one of: " + ", ".join(table_names()))
    p.add_argument("--protocol", default="cpu", help="paper, cpu (this machine's reduced scale), quick (a smoke test) or, for "
                                                   "the robot, 100-demos or 150-demos (default cpu)")
    p.add_argument("--seeds", default=None, help="e.g. 0-3 (default: the protocol's)")
    p.add_argument("--targets", default=None, help="target tasks or goals, e.g. 0,4,8 (default: the protocol's)")
    p.add_argument("--settings", default=None, help="maze tables: the settings to run, e.g. O,OA,D")
    p.add_argument("--mazes", default=None, help="maze tables: the mazes to run, e.g. umaze")
    p.add_argument("--controller", default=None, help="robot tables with a row per controller (robots): osc or joint")
    p.add_argument("--pairs", default=None, metavar="SRC:TGT,...",
                   help="robot tables with a row per robot pair (robots): only these ordered pairs, e.g. Panda:IIWA")
    p.add_argument("--out", default=None, help="where the cells and the tables go (default runs/tables/NAME_PROTOCOL, "
                                               "with --controller runs/tables/NAME-CONTROLLER_PROTOCOL)")
    p.add_argument("--data-dir", default=None, help="demo files' directory (default: each family's)")
    p.add_argument("--device", default="auto", help="auto, cpu or cuda (on Ray, a cuda cell asks for one GPU)")
    p.add_argument("--backend", default="local", help="local (processes on this machine) or ray")
    p.add_argument("--address", default=None, help="Ray cluster address (default: a local Ray for this table)")
    p.add_argument("--jobs", type=int, default=1, help="cells at a time (default 1)")
    p.add_argument("--variants", default=None, metavar="LABELS",
                   help="run only these columns' cells, comma-separated labels as the table prints them "
                        "(the table still reports every finished cell)")
    p.add_argument("--report-only", action="store_true", help="run nothing: tabulate the finished cells")
    p.set_defaults(func=_cmd_table)


def _cmd_table(args) -> int:
    from xrobot.errors import XRobotError
    from xrobot.table.report import write_table
    from xrobot.table.run import BACKENDS, plan_table, run_table
    from xrobot.table.spec import get_table

    if args.backend not in BACKENDS:
        from xrobot.errors import bad_choice

        raise bad_choice("backend", args.backend, BACKENDS)
    if args.jobs < 1:
        raise XRobotError(f"--jobs must be >= 1, got {args.jobs}")
    table = get_table(args.name)
    rows = None
    if args.controller is not None:
        from xrobot.table.spec import get_family

        family = get_family(table.family)
        controllers = list(dict.fromkeys(r["controller"] for r in table.rows if "controller" in r))
        if args.controller not in controllers:
            from xrobot.errors import bad_choice

            raise bad_choice(f"controller for table {table.name!r}", args.controller, controllers or ("none",))
        rows = [family.row_label(r) for r in table.rows if r.get("controller") == args.controller]
    if args.pairs is not None:
        from xrobot.table.spec import get_family

        family = get_family(table.family)
        have = list(dict.fromkeys(f"{r['src']}:{r['tgt']}" for r in table.rows if "src" in r))
        pairs = [p.strip() for p in args.pairs.split(",") if p.strip()]
        for pair in pairs:
            if pair not in have:
                from xrobot.errors import bad_choice

                raise bad_choice(f"pair for table {table.name!r}", pair, have or ("none",))
        picked = [family.row_label(r) for r in table.rows if f"{r.get('src')}:{r.get('tgt')}" in pairs]
        rows = picked if rows is None else [r for r in rows if r in picked]
    if args.settings or args.mazes:
        keep = lambda r: ((not args.settings or r.get("setting") in args.settings.split(","))
                          and (not args.mazes or r.get("maze") in args.mazes.split(",")))
        from xrobot.table.spec import get_family

        family = get_family(table.family)
        rows = [family.row_label(r) for r in table.rows if keep(r)]
        if not rows:
            raise XRobotError(f"--settings {args.settings} --mazes {args.mazes}: no row of table {table.name!r}; "
                              f"its rows: {', '.join(family.row_label(r) for r in table.rows)}")
    out = args.out
    if out is None and args.controller is not None:  # one table directory per controller's matrix
        from pathlib import Path

        out = Path("runs") / "tables" / f"{table.name}-{args.controller}_{args.protocol}"
    run = plan_table(table, args.protocol, _ints("--seeds", args.seeds), _ints("--targets", args.targets),
                     out, args.device, args.data_dir, rows)
    try:
        run_table(run, args.backend, args.jobs, args.address, args.report_only,
                  None if args.variants is None else [v.strip() for v in args.variants.split(",")])
    except KeyboardInterrupt:
        write_table(run, sys.argv[2:] if len(sys.argv) > 2 else None)
        raise
    path = write_table(run, [args.name] + sys.argv[3:] if sys.argv[1:2] == ["table"] else None)
    print(path.read_text())
    print(f"table: {path} (and {path.with_name('cells.csv')}, {path.with_name('table.html')})")
    missing = sum(c.metrics is None for c in run.cells)
    return 1 if missing and not args.report_only and any(c.error for c in run.cells) else 0
