"""Tables: many runs of the pipeline (variants x seeds x targets) under a named protocol, run
resumably on local processes or Ray tasks, tabulated as markdown, CSV and an HTML bar chart.

    run = plan_table(get_table("table7"), protocol="cpu")    # every cell, refused if one mixes options
    run_table(run, backend="local", jobs=2)                   # the missing cells
    write_table(run)                                          # table.md, cells.csv, table.html
"""

from xrobot.table.report import table_markdown, write_table
from xrobot.table.run import BACKENDS, Cell, TableRun, plan_table, run_table
from xrobot.table.spec import (Family, Protocol, Table, Variant, get_family, get_table, register_family,
                               register_table, table_names)

__all__ = ["Variant", "Protocol", "Table", "Family", "register_family", "register_table", "get_table", "get_family",
           "table_names", "Cell", "TableRun", "plan_table", "run_table", "BACKENDS", "write_table", "table_markdown"]
