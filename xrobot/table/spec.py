"""What a table is: variants (columns) x rows, run over seeds x targets under a named protocol,
for one experiment family (the robot, the maze), each a registered :class:`Family`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from xrobot.errors import bad_choice

__all__ = ["Variant", "Protocol", "Table", "Family", "register_family", "register_table", "get_table",
           "get_family", "table_names"]


@dataclass(frozen=True)
class Variant:
    """A column: a label, the run options it sets and, optionally, the recipe under them."""

    label: str
    options: Mapping[str, Any] = field(default_factory=dict)
    recipe: str | None = None
    align_from: str | None = None
    """The label of another column whose cell of the same row, seed and target this one takes its
    alignment from (``--align-from``), so that a column changing only what follows the alignment
    (the adaptation) is measured on the very same aligned model, at the cost of an adaptation. Its
    cells run after that column's."""


@dataclass(frozen=True)
class Protocol:
    """A named scale, printed with every table: the options every cell shares, the seeds and the
    targets it runs by default."""

    name: str
    description: str
    """The scale in full (data, training budget, evaluation episodes, seeds x targets)."""
    options: Mapping[str, Any]
    seeds: tuple[int, ...]
    targets: int
    """How many of the family's default target tasks (goals) per row."""
    row_options: Callable[[Mapping[str, Any]], Mapping[str, Any]] | None = None
    """Options the protocol gives some rows only (the maze's hard settings run narrower on a CPU)."""


@dataclass(frozen=True)
class Table:
    """One of the paper's tables (or one of this package's comparisons)."""

    name: str
    family: str
    title: str
    variants: tuple[Variant, ...]
    rows: tuple[Mapping[str, Any], ...] = ({},)
    """Options that make a row (the maze's setting and maze); one empty row for the robot."""
    paper: Mapping[tuple[str, str], tuple[float, float | None]] = field(default_factory=dict)
    """The paper's (mean, std) per (row label, variant label)."""
    calibration: bool = False
    """Add the calibration rows: the source's own success and the shared-feature baseline."""
    success: str = "zero-shot success"
    """What a cell's success rate is, as the outputs head its column and chart (a table of methods
    that adapt in the target domain, by RL or on its own demos, is not zero-shot)."""


class Family:
    """An experiment family's side of a table: how a cell becomes a run config and runs."""

    name: str = ""
    protocols: Mapping[str, Protocol] = {}
    module: str = ""
    """The module that registers it (imported again in each worker process)."""

    def targets(self, row: Mapping[str, Any], count: int) -> list[int]:
        raise NotImplementedError

    def row_label(self, row: Mapping[str, Any]) -> str:
        return ""

    def cell_config(self, row: Mapping[str, Any], variant: Variant, seed: int, target: int,
                    options: Mapping[str, Any]):
        """The validated run config of one cell (``options``: the protocol's and the table's own)."""
        raise NotImplementedError

    def domain(self, cfg):
        raise NotImplementedError

    def run(self, cfg) -> dict:
        raise NotImplementedError

    def prepare_data(self, configs: list, jobs: int) -> None:
        """Collect, once and before any cell starts, every demo the cells will read."""

    def calibration_variants(self) -> tuple[Variant, ...]:
        """The columns a table with ``calibration`` adds (the shared-feature baseline)."""
        return ()

    def row_variants(self, row: Mapping[str, Any], variants: tuple[Variant, ...]) -> tuple[Variant, ...]:
        """The variants a row runs (all of them; a family drops those a row cannot run)."""
        return variants

    def report_sections(self, run) -> list[tuple[str, str]]:
        """Extra ``(markdown, html)`` sections of a table's outputs (the robot's pair matrices)."""
        return []

    columns: tuple[tuple[str, Callable[[dict], float | None]], ...] = ()
    """Extra per-cell numbers of the family's runs (label, metrics -> value), tabulated as mean +- std."""


_FAMILIES: dict[str, Family] = {}
_TABLES: dict[str, Table] = {}


def register_family(family: Family) -> Family:
    _FAMILIES[family.name] = family
    return family


def register_table(table: Table) -> Table:
    if table.name in _TABLES:
        raise ValueError(f"table {table.name!r} is registered twice")
    _TABLES[table.name] = table
    return table


def _load_domains() -> None:
    """Import every declared domain, which registers its tables and families (:mod:`xrobot.domains`)."""
    from xrobot.domains import load_domains

    load_domains()


def table_names() -> tuple[str, ...]:
    """Every registered table's name, the domains' included."""
    _load_domains()
    return tuple(_TABLES)


def get_table(name: str) -> Table:
    """The table registered as ``name``; a one-line error listing the names otherwise."""
    _load_domains()
    if name not in _TABLES:
        raise bad_choice("table", name, tuple(_TABLES))
    return _TABLES[name]


def get_family(name: str, module: str | None = None) -> Family:
    """The family registered as ``name``; ``module`` (its :attr:`Family.module`) is imported first
    when the family is not registered yet (in a worker process, say)."""
    if name not in _FAMILIES and module:
        import importlib

        importlib.import_module(module)
    if name not in _FAMILIES:
        raise bad_choice("table family", name, tuple(_FAMILIES))
    return _FAMILIES[name]
