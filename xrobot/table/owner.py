"""Which directories a table may write into: its own, recognised by a manifest of its own.

``<out>/.xrobot-table.json`` names the table, its protocol and family, its rows and variants. A
table writes into ``--out`` only when it is absent, empty, or holds this table's manifest (the
same table: other seeds or targets extend it; another protocol's cells are refused by their own
runs' check, naming the options); a directory holding anything else
(a user's own ``table.md``, another table's cells) is refused in one line before any cell runs.
A table directory written before manifests existed is adopted when it holds nothing but this
table's outputs and cell folders, and its ``table.md`` is this table's.
"""

from __future__ import annotations

from pathlib import Path

from xrobot.errors import XRobotError
from xrobot.safeio import LOCK_FILE, check_out_path, read_json, write_json

__all__ = ["TABLE_MANIFEST", "TABLE_OUTPUTS", "check_table_dir", "write_table_manifest"]

TABLE_MANIFEST = ".xrobot-table.json"
#: The files a table writes at its top level (its cells go in folders of their own).
TABLE_OUTPUTS = ("table.md", "cells.csv", "table.html", TABLE_MANIFEST, LOCK_FILE)


def _spec(run) -> dict:
    return {"writer": "xrobot table", "table": run.table.name, "protocol": run.protocol,
            "family": run.family.name, "title": run.table.title,
            "rows": list(dict.fromkeys(c.row_label for c in run.cells)),
            "variants": list(dict.fromkeys(c.variant.label for c in run.cells))}


def _cell_folders(run) -> set[str]:
    root = Path(run.out)
    return {Path(c.config.out).relative_to(root).parts[0] for c in run.cells
            if Path(c.config.out).is_relative_to(root)}


def check_table_dir(run, report_only: bool = False) -> None:
    """Refuse (one line) a ``--out`` that this table may not write into; reads only."""
    out = Path(run.out)
    check_out_path("--out", out)
    if not out.exists():
        if report_only:
            raise XRobotError(f"--out {str(out)!r} does not exist: there is no table to report; run it first "
                              f"without --report-only (or give the table's --out)")
        return
    entries = sorted(p.name for p in out.iterdir())
    if not entries:
        if report_only:
            raise XRobotError(f"--out {str(out)!r} is empty: there is no table to report; run it first without "
                              f"--report-only")
        return
    want = _spec(run)
    if (out / TABLE_MANIFEST).exists():
        have = read_json(out / TABLE_MANIFEST, what="table manifest",
                         hint="which table it holds is unknown; choose another --out")
        # another protocol of the same table is left to its cells' own check, which names the options
        if (have.get("table"), have.get("family")) != (want["table"], want["family"]):
            raise XRobotError(f"--out {str(out)!r} holds table {have.get('table')!r} (protocol "
                              f"{have.get('protocol')!r}), not {want['table']!r}; choose another --out")
        return
    # no manifest: adopted only if it is this table's directory from before manifests
    known = set(TABLE_OUTPUTS) | _cell_folders(run)
    foreign = [e for e in entries if e not in known]
    md = out / "table.md"
    if not foreign and md.is_file():
        first = md.read_text(errors="replace").split("\n", 1)[0]
        if first != f"# {run.table.title}":
            foreign = ["table.md"]
    if foreign:
        more = f" and {len(foreign) - 1} more" if len(foreign) > 1 else ""
        raise XRobotError(f"--out {str(out)!r} holds files that are not table {want['table']!r}'s "
                          f"({foreign[0]!r}{more}); choose another --out")


def write_table_manifest(run) -> None:
    """Mark ``run.out`` as this table's (creating it); kept as is when it is already."""
    out = Path(run.out)
    out.mkdir(parents=True, exist_ok=True)
    if not (out / TABLE_MANIFEST).exists():
        write_json(out / TABLE_MANIFEST, _spec(run))
