"""DESIGN.md's dependency rules, enforced.

The toolkit (``xrobot.core``) and ``xrobot.data`` import no simulator, no method, no domain and no
``maze``; methods import no domain and no simulator (gymnasium's env interface, through which the
RL baselines act in a domain's env, is allowed); nothing in ``xrobot`` imports ``maze`` (domains
plug in through entry points, :mod:`xrobot.domains`); reports take numbers (no models, no torch,
not even inside a function); the first-party modules import each other without a circle; no module
does work at import time beyond registrations (no import hooks, no classes defined inside
functions); scripts import the installed package and never patch ``sys.path``.

Each rule is checked statically (every import statement of every file, those inside functions
included) and, where an import's side effects matter, in a fresh interpreter: importing a module
runs its packages' ``__init__`` files too, so only a real import shows what loads.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SIMULATORS = ("mujoco", "robosuite", "gymnasium", "gymnasium_robotics")
# the domains: the robosuite arm (a package of xrobot) and the maze (a top-level package)
DOMAINS = ("xrobot.arm", "maze")
METHODS = ("xrobot.methods",)
PURE_BANNED = SIMULATORS + DOMAINS + METHODS
# a method may speak gymnasium's env interface (the RL baselines adapt in the env a domain hands
# them), never a simulator or a domain
METHOD_BANNED = tuple(s for s in SIMULATORS if s != "gymnasium") + DOMAINS
REPORT_BANNED = ("torch", "xrobot.methods", "xrobot.core.checkpoint", "xrobot.core.runtime")


def _files(*parts: str) -> list[Path]:
    return sorted((ROOT.joinpath(*parts)).rglob("*.py"))


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    names = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(names)


def _rel(path: Path) -> str:
    return path.relative_to(ROOT).as_posix() if path.is_relative_to(ROOT) else str(path)


def _parse(path: Path, source: str | None) -> ast.AST:
    return ast.parse(path.read_text() if source is None else source, filename=str(path))


def _nodes(tree: ast.AST, at_import: bool):
    """Every node of ``tree``; with ``at_import``, only those outside function bodies (what runs
    when the module is imported)."""
    stack = [tree]
    while stack:
        node = stack.pop()
        yield node
        stack += [c for c in ast.iter_child_nodes(node)
                  if not (at_import and isinstance(c, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)))]


def imports(path: Path, source: str | None = None, at_import: bool = False) -> list[tuple[int, str]]:
    """(line, module) of every import in ``path``, anywhere in it (with ``at_import``, only outside
    functions): ``import a.b`` gives ``a.b``; ``from a import b`` gives ``a`` and ``a.b`` (b may be
    a module); relative imports are resolved; ``importlib.import_module("a")`` and
    ``__import__("a")`` with a literal name count too. ``source`` stands in for the file's text."""
    package = _module_name(path) if path.name == "__init__.py" else _module_name(path).rpartition(".")[0]
    found = []
    for node in _nodes(_parse(path, source), at_import):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parent + ([base] if base else []))
            found.append((node.lineno, base))
            found += [(node.lineno, f"{base}.{alias.name}") for alias in node.names if alias.name != "*"]
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant):
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
            if name in ("import_module", "__import__") and isinstance(node.args[0].value, str):
                found.append((node.lineno, node.args[0].value))
    return sorted(found)


def _matches(module: str, banned: tuple[str, ...]) -> str | None:
    return next((b for b in banned if module == b or module.startswith(b + ".")), None)


def violations(files: list[Path], banned: tuple[str, ...]) -> list[str]:
    """One line per import of a banned module: ``file:line imports module``."""
    out = []
    for path in files:
        seen = set()
        for line, module in imports(path):
            hit = _matches(module, banned)
            if hit and (line, hit) not in seen:
                seen.add((line, hit))
                out.append(f"{_rel(path)}:{line} imports {module} (rule: no {hit})")
    return out


def loaded_after_import(modules: list[str], watched: tuple[str, ...]) -> dict[str, list[str]]:
    """In a fresh interpreter, import each of ``modules`` in turn; for each, the watched modules
    (or their submodules) that were newly loaded by that import."""
    code = (
        "import importlib, json, sys\n"
        f"watched = {list(watched)!r}\n"
        "def hits():\n"
        "    return {w for w in watched if any(m == w or m.startswith(w + '.') for m in sys.modules)}\n"
        "out = {}\n"
        f"for name in {modules!r}:\n"
        "    before = hits()\n"
        "    importlib.import_module(name)\n"
        "    out[name] = sorted(hits() - before)\n"
        "print(json.dumps(out))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _modules_of(*packages: str) -> list[str]:
    return [_module_name(p) for pkg in packages for p in _files(*pkg.split("."))]


def _source_of(module: str) -> Path | None:
    """The file of a first-party module (``xrobot`` or ``maze``), or None."""
    if module.split(".")[0] not in ("xrobot", "maze"):
        return None
    base = ROOT.joinpath(*module.split("."))
    return next((p for p in (base.with_suffix(".py"), base / "__init__.py") if p.exists()), None)


def _run_on_import(module: str) -> list[str]:
    """The first-party modules whose code runs on ``import module``: its packages, then itself."""
    parts = module.split(".")
    return [m for m in (".".join(parts[:i]) for i in range(1, len(parts) + 1)) if _source_of(m)]


def import_chain(module: str, banned: tuple[str, ...], seen: set[Path] | None = None) -> list[str] | None:
    """The import statements by which ``import module`` reaches a banned module, following the
    first-party files' module-level imports; None where none does."""
    seen = set() if seen is None else seen
    for name in _run_on_import(module):
        path = _source_of(name)
        if path in seen:
            continue
        seen.add(path)
        for line, target in imports(path, at_import=True):
            step = f"{_rel(path)}:{line} imports {target}"
            if _matches(target, banned):
                return [step]
            rest = import_chain(target, banned, seen)
            if rest is not None:
                return [step] + rest
    return None


def _describe_loaded(loaded: dict[str, list[str]]) -> list[str]:
    """``import m loads x, by: file:line imports a -> file:line imports x`` per module that loaded any."""
    out = []
    for name, hits in loaded.items():
        for hit in hits:
            chain = import_chain(name, (hit,)) or ["(no static import found: a dynamic import?)"]
            out.append(f"import {name} loads {hit}, by: " + " -> ".join(chain))
    return out


# --- the toolkit and xrobot.data: arrays only ------------------------------------------------

def test_toolkit_and_data_load_no_simulator_method_or_domain():
    modules = _modules_of("xrobot.data", "xrobot.core")
    assert "xrobot.data.hdf5" in modules and "xrobot.core.checkpoint" in modules
    bad = _describe_loaded(loaded_after_import(modules, PURE_BANNED))
    assert not bad, "xrobot.data / xrobot.core must load no simulator, method or domain:\n" + "\n".join(bad)


def test_toolkit_and_data_import_no_simulator_method_or_domain():
    bad = violations(_files("xrobot", "data") + _files("xrobot", "core"), PURE_BANNED)
    assert not bad, "xrobot.data / xrobot.core must import no simulator, no method and no domain:\n" + "\n".join(bad)


# --- methods: arrays and the toolkit, no domain -------------------------------------------------

def test_methods_import_no_domain_or_simulator():
    files = _files("xrobot", "methods")
    assert any(p.name == "method_latent.py" for p in files)
    bad = violations(files, METHOD_BANNED)
    assert not bad, "methods know arrays, not domains or simulators:\n" + "\n".join(bad)


def test_methods_load_no_domain_or_simulator():
    bad = _describe_loaded(loaded_after_import(_modules_of("xrobot.methods"), METHOD_BANNED))
    assert not bad, "methods must load no domain and no simulator:\n" + "\n".join(bad)


# --- maze: nothing in xrobot imports it ---------------------------------------------------------

def test_nothing_in_xrobot_imports_maze():
    bad = violations(_files("xrobot"), ("maze",))
    assert not bad, "xrobot finds the maze domain by its entry point, never by name:\n" + "\n".join(bad)


def test_every_domain_is_declared_as_an_entry_point():
    from xrobot.domains import load_domains

    text = (ROOT / "pyproject.toml").read_text()
    assert '[project.entry-points."xrobot.domains"]' in text
    for module in ("xrobot.arm.cli", "maze.cli"):
        assert f'"{module}"' in text, module
    assert [m.__name__ for m in load_domains()] == ["xrobot.arm.cli", "maze.cli"]


# --- reports take numbers -----------------------------------------------------------------------

def test_reports_import_no_models_methods_or_torch():
    bad = violations(_files("xrobot", "report"), REPORT_BANNED)
    assert not bad, "xrobot.report takes numbers, not models:\n" + "\n".join(bad)


def test_reports_load_no_models_methods_or_torch():
    bad = _describe_loaded(loaded_after_import(_modules_of("xrobot.report"), REPORT_BANNED))
    assert not bad, "xrobot.report takes numbers, not models:\n" + "\n".join(bad)


# --- no import circles ---------------------------------------------------------------------------

def _first_party_modules() -> dict[str, Path]:
    return {_module_name(p): p for p in _files("xrobot") + _files("maze")}


def _resolve(target: str, known: dict[str, Path]) -> str | None:
    """The first-party module an import names: ``a.b.c`` is module ``a.b.c``, or ``a.b`` when ``c``
    is a name inside it."""
    while target and target not in known:
        target = target.rpartition(".")[0]
    return target or None


def import_graph() -> dict[str, set[str]]:
    """module -> the first-party modules its import statements name (function bodies included)."""
    known = _first_party_modules()
    graph: dict[str, set[str]] = {}
    for name, path in known.items():
        by_line: dict[int, set[str]] = {}
        for line, module in imports(path):
            by_line.setdefault(line, set()).add(_resolve(module, known))
        edges = set()
        for targets in by_line.values():
            # ``from pkg import submodule`` names the submodule, not the package's other contents
            edges |= {t for t in targets if t and not any(o.startswith(f"{t}.") for o in targets if o)}
        graph[name] = edges - {name}
    return graph


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycles():
    graph = import_graph()
    assert "xrobot.cli" in graph["xrobot.arm.cli"]  # the graph sees the domains' imports
    cycles = import_cycles(graph)
    assert not cycles, "import circles (break them with a registry or an entry point):\n" + "\n".join(
        " <-> ".join(c) for c in cycles)


def test_the_cycle_finder_finds_a_circle():
    assert import_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert import_cycles({"a": {"b"}, "b": set()}) == []


# --- no work at import time ---------------------------------------------------------------------

def import_time_work(path: Path, source: str | None = None) -> list[str]:
    """Import hooks (``sys.meta_path``, ``sys.path_hooks``) and classes defined inside functions."""
    out = []
    for node in ast.walk(_parse(path, source)):
        if (isinstance(node, ast.Attribute) and node.attr in ("meta_path", "path_hooks")
                and isinstance(node.value, ast.Name) and node.value.id == "sys"):
            out.append(f"{_rel(path)}:{node.lineno} uses sys.{node.attr}")
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            out += [f"{_rel(path)}:{inner.lineno} defines class {inner.name} inside {node.name}()"
                    for inner in ast.walk(node) if isinstance(inner, ast.ClassDef)]
    return out


def test_no_import_hooks_and_classes_at_module_level():
    bad = [line for path in _files("xrobot") + _files("maze") for line in import_time_work(path)]
    assert not bad, "no import-time work beyond registrations; classes at module level:\n" + "\n".join(bad)
    probe = ROOT / "xrobot" / "probe.py"  # need not exist: the source is given
    found = import_time_work(probe, "import sys\nsys.meta_path.insert(0, None)\ndef f():\n    class A: pass\n")
    assert sorted(found) == ["xrobot/probe.py:2 uses sys.meta_path", "xrobot/probe.py:4 defines class A inside f()"]


# --- scripts import the installed package -------------------------------------------------------

def sys_path_edits(path: Path, source: str | None = None) -> list[str]:
    """Every use of ``sys.path`` (or ``from sys import path``) and of ``site.addsitedir`` in ``path``."""
    out = []
    for node in ast.walk(_parse(path, source)):
        if (isinstance(node, ast.Attribute) and node.attr == "path" and isinstance(node.value, ast.Name)
                and node.value.id == "sys"):
            out.append(f"{_rel(path)}:{node.lineno} uses sys.path")
        elif (isinstance(node, ast.ImportFrom) and node.module == "sys"
              and any(a.name == "path" for a in node.names)):
            out.append(f"{_rel(path)}:{node.lineno} imports sys.path")
        elif isinstance(node, ast.Attribute) and node.attr == "addsitedir":
            out.append(f"{_rel(path)}:{node.lineno} calls addsitedir")
    return out


def test_scripts_never_patch_sys_path():
    scripts = _files("scripts")
    assert scripts
    bad = [line for path in scripts for line in sys_path_edits(path)]
    assert not bad, "scripts import the installed package; drop the sys.path edits:\n" + "\n".join(bad)


# --- the checks themselves ----------------------------------------------------------------------

def test_the_scans_see_every_form():
    probe = ROOT / "xrobot" / "data" / "probe.py"  # need not exist: the source is given
    source = ("import mujoco.viewer\nfrom xrobot.arm import envs\nfrom . import hdf5\n"
              "from ..arm.envs.tasks import block_xy\n"
              "def f():\n    import maze.cli\n    importlib.import_module('robosuite')\n")
    found = [module for _, module in imports(probe, source)]
    for module in ("mujoco.viewer", "xrobot.arm.envs", "xrobot.data.hdf5", "xrobot.arm.envs.tasks.block_xy", "maze.cli",
                   "robosuite"):
        assert module in found, module
    assert _matches("xrobot.arm.envs.layout", PURE_BANNED) == "xrobot.arm"
    assert _matches("xrobot.armx", PURE_BANNED) is None
    assert import_chain("xrobot.data.dataset", ("h5py",))[-1].endswith("imports h5py")
    # a package's __init__ runs too: every xrobot.data module reaches h5py through xrobot/data/__init__.py
    assert import_chain("xrobot.data.schema", ("h5py",))[0].startswith("xrobot/data/__init__.py:")
    assert import_chain("xrobot.errors", ("h5py",)) is None
    edits = sys_path_edits(ROOT / "scripts" / "probe.py", "import sys\nsys.path.insert(0, '.')\nprint(sys.argv)\n")
    assert edits == ["scripts/probe.py:2 uses sys.path"]
