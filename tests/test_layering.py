"""DESIGN.md's dependency rules, enforced.

``xrobot.data`` and ``xrobot.methods.latent`` import no simulator and no ``maze``; nothing in ``xrobot``
imports ``maze`` except the CLI's dispatch; reports take numbers (no models, no torch); scripts
import the installed package and never patch ``sys.path``.

Each rule is checked statically (every import statement of every file, those inside functions
included) and, where an import's side effects matter, in a fresh interpreter: importing any
``xrobot.methods.latent`` module runs ``xrobot/methods/latent/__init__.py``, so only a real import shows what loads.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

SIMULATORS = ("mujoco", "robosuite", "gymnasium", "gymnasium_robotics")
# the Lift domain's simulator-side packages, which data and align must not reach into
DOMAIN = ("xrobot.arm.envs", "xrobot.arm", "xrobot.arm.evaluate")
PURE_BANNED = SIMULATORS + DOMAIN + ("maze",)
REPORT_BANNED = ("torch", "xrobot.methods.latent.modeling_latent", "xrobot.methods.gama")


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


# --- xrobot.data and xrobot.methods.latent: arrays only --------------------------------------------------

def test_data_and_align_load_no_simulator_and_no_maze():
    modules = _modules_of("xrobot.data", "xrobot.methods.latent")
    assert "xrobot.data.hdf5" in modules and "xrobot.methods.latent.training_latent" in modules
    bad = _describe_loaded(loaded_after_import(modules, PURE_BANNED))
    assert not bad, "xrobot.data / xrobot.methods.latent must load no simulator and no maze:\n" + "\n".join(bad)


def test_data_and_align_import_no_simulator_domain_or_maze():
    bad = violations(_files("xrobot", "data") + _files("xrobot", "align"), PURE_BANNED)
    assert not bad, "xrobot.data / xrobot.methods.latent must import no simulator, no Lift domain code and " \
                    "no maze:\n" + "\n".join(bad)


# --- maze: only the CLI's dispatch --------------------------------------------------------------

def test_only_the_cli_imports_maze():
    files = [p for p in _files("xrobot") if _rel(p) != "xrobot/cli.py"]
    bad = violations(files, ("maze",))
    assert not bad, "only xrobot/cli.py may import maze:\n" + "\n".join(bad)


# --- reports take numbers -----------------------------------------------------------------------

def test_reports_import_no_models_baselines_or_torch():
    bad = violations(_files("xrobot", "report"), REPORT_BANNED)
    assert not bad, "xrobot.report takes numbers, not models:\n" + "\n".join(bad)


def test_reports_load_no_models_baselines_or_torch():
    bad = _describe_loaded(loaded_after_import(_modules_of("xrobot.report"), REPORT_BANNED))
    assert not bad, "xrobot.report takes numbers, not models:\n" + "\n".join(bad)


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
    source = ("import mujoco.viewer\nfrom xrobot import envs\nfrom . import hdf5\n"
              "from ..envs.tasks import block_xy\n"
              "def f():\n    import maze.cli\n    importlib.import_module('robosuite')\n")
    found = [module for _, module in imports(probe, source)]
    for module in ("mujoco.viewer", "xrobot.arm.envs", "xrobot.data.hdf5", "xrobot.arm.envs.tasks.block_xy", "maze.cli",
                   "robosuite"):
        assert module in found, module
    assert _matches("xrobot.arm.envs.layout", PURE_BANNED) == "xrobot.arm.envs"
    assert _matches("xrobot.envsx", PURE_BANNED) is None
    assert import_chain("xrobot.data.dataset", ("h5py",))[-1].endswith("imports h5py")
    # a package's __init__ runs too: every xrobot.data module reaches h5py through xrobot/data/__init__.py
    assert import_chain("xrobot.data.schema", ("h5py",))[0].startswith("xrobot/data/__init__.py:")
    assert import_chain("xrobot.errors", ("h5py",)) is None
    edits = sys_path_edits(ROOT / "scripts" / "probe.py", "import sys\nsys.path.insert(0, '.')\nprint(sys.argv)\n")
    assert edits == ["scripts/probe.py:2 uses sys.path"]
