"""Options declared once: a dataclass field with its docstring is the option, its CLI flag and its help.

A config class lists its options as dataclass fields, each followed by a docstring (the cleanrl /
tyro idiom). :func:`add_options` turns the fields into argparse flags, :func:`given_options` reads
back only the flags the user typed, so a named bundle (``--quick``, a recipe) can sit between the
field defaults and the command line::

    @dataclass
    class RunOptions:
        seed: int = 0
        '''Seed of training and evaluation.'''
        use_bc: bool = option(True, flag="--no-bc")
        '''Align with the BC term.'''

    add_options(parser, RunOptions)
    cfg = RunOptions(**{**bundle, **given_options(parser.parse_args(argv), RunOptions)})

Flags: ``--field-name`` for every field (a field marked ``option(positional=True)`` is a
positional argument instead: ``xrobot evaluate RUN_DIR``; one typed ``list[...]`` takes one or
more values); a ``bool`` that defaults to True gets ``--no-field-name``
(or the ``flag`` given to :func:`option`), one that defaults to False gets ``--field-name``. The
value is parsed by the field's annotation (``int``, ``float``, ``str``, their ``| None``), or kept
as the typed string where the field says ``parse="str"`` and its config's ``validate`` parses it.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import json
import math
import re
import textwrap
import types
import typing
from functools import lru_cache
from collections.abc import Iterable, Mapping
from typing import Any

__all__ = ["option", "option_methods", "field_docs", "add_options", "add_command", "given_options", "non_default_options", "option_flag",
           "config_differences", "config_from_dict", "int_list"]

_META = "xrobot.option"


def option(default: Any = dataclasses.MISSING, *, flag: str | None = None, metavar: str | None = None,
           cli: bool = True, parse: str | None = None, required: bool = False,
           methods: tuple[str, ...] | None = None, positional: bool = False,
           default_factory: Any = dataclasses.MISSING):
    """A dataclass field with CLI metadata: ``flag`` replaces the generated flag name, ``metavar``
    the value's placeholder, ``cli=False`` keeps the field out of the CLI (Python API only),
    ``parse="str"`` passes the typed text to the config unparsed, ``required`` makes the command
    line name it (the Python API keeps the default), ``methods`` names the only methods that take
    a domain's option (any other given it is refused, :meth:`xrobot.methods.Method.check_options`),
    ``positional`` makes it a positional argument (``metavar`` its name in the usage; a ``list``
    field takes one or more values). A positional field usually has no default: the config is then
    a ``kw_only`` dataclass, so that it may follow fields with defaults."""
    meta = {_META: {"flag": flag, "metavar": metavar, "cli": cli, "parse": parse, "required": required,
                    "methods": tuple(methods) if methods is not None else None, "positional": positional}}
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


@lru_cache(maxsize=None)
def field_docs(cls: type) -> dict[str, str]:
    """``{field: docstring}``: the string literal right after each field's annotation in the class
    body (and its bases'), dedented and joined into one paragraph per blank line."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError):  # no source (frozen or interactive): no help text
            continue
        body = tree.body[0].body
        for node, nxt in zip(body, body[1:]):
            if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
                    and isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant)
                    and isinstance(nxt.value.value, str)):
                docs[node.target.id] = inspect.cleandoc(nxt.value.value)
    return docs


def _meta(f: dataclasses.Field) -> dict:
    return {"flag": None, "metavar": None, "cli": True, "parse": None, "required": False, "methods": None,
            "positional": False, **f.metadata.get(_META, {})}


def option_methods(f: dataclasses.Field) -> tuple[str, ...] | None:
    """The methods that take field ``f`` (:func:`option`'s ``methods``); None: not method-specific."""
    return _meta(f)["methods"]


def option_flag(f: dataclasses.Field) -> str:
    """The CLI flag of field ``f`` (``--target-task``; ``--no-bc`` for a negated boolean)."""
    meta = _meta(f)
    if meta["flag"]:
        return meta["flag"]
    name = f.name.replace("_", "-")
    return f"--no-{name}" if f.default is True else f"--{name}"


def _scalar_type(annotation: Any) -> Any:
    """``int`` for ``int`` or ``int | None``; the annotation itself otherwise."""
    args = [a for a in typing.get_args(annotation) if a is not type(None)]
    optional = typing.get_origin(annotation) in (typing.Union, types.UnionType)
    return args[0] if optional and len(args) == 1 else annotation


def _number(kind: type):
    """argparse ``type=`` for ``int`` / ``float`` whose error names the value (argparse adds the flag)."""
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
        if kind is float and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
        return value
    parse.__name__ = kind.__name__
    return parse


def _plain_text(doc: str) -> str:
    """A docstring's first paragraph as terminal text: reST roles and literals unwrapped."""
    first = doc.split("\n\n")[0].replace("\n", " ")
    first = re.sub(r":\w+:`~?([^`]+)`", r"\1", first)
    return first.replace("``", "").replace("%", "%%")  # argparse formats help with %


def _help(doc: str, default: Any) -> str:
    text = _plain_text(doc)
    if default is True:
        return f"turn off: {text}"
    if default is None or default is False:
        return text
    return f"{text} (default {default})"


def _cli_order(cls: type) -> list[dataclasses.Field]:
    """``cls``'s fields, the most derived class's own first: a command's own options lead its help."""
    inherited = {f.name for base in cls.__mro__[1:] if dataclasses.is_dataclass(base) for f in dataclasses.fields(base)}
    own = [f for f in dataclasses.fields(cls) if f.name not in inherited]
    return own + [f for f in dataclasses.fields(cls) if f not in own]


def add_options(parser: argparse.ArgumentParser, cls: type, skip: tuple[str, ...] = ()) -> None:
    """Add one flag (or positional argument) per CLI field of dataclass ``cls`` (but ``skip``) to
    ``parser``.

    Defaults are :data:`argparse.SUPPRESS`: the namespace holds only what the user typed, read
    back with :func:`given_options`; the field defaults live in the dataclass alone."""
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    fields = [f for f in _cli_order(cls) if _meta(f)["cli"] and f.name not in skip]
    # positionals first, in declaration order: the usage line reads as the command is typed
    for f in [f for f in fields if _meta(f)["positional"]] + [f for f in fields if not _meta(f)["positional"]]:
        meta = _meta(f)
        kind = _scalar_type(hints[f.name])
        if meta["positional"]:
            _add_positional(parser, f, kind, meta, docs.get(f.name, ""))
            continue
        if isinstance(f.default, bool) and bool in typing.get_args(hints[f.name]):
            kind = bool  # ``bool | str``: the flag sets the bool; the API may pass the str
        default = (f.default_factory() if f.default_factory is not dataclasses.MISSING  # type: ignore[misc]
                   else None if f.default is dataclasses.MISSING else f.default)
        kwargs: dict[str, Any] = {"dest": f.name, "default": argparse.SUPPRESS,
                                  "help": _help(docs.get(f.name, ""), None if meta["required"] else default)}
        if meta["required"]:
            kwargs["required"] = True
        if kind is bool:
            kwargs["action"] = "store_false" if f.default is True else "store_true"
        else:
            kwargs["type"] = _value_type(kind, meta)
            if meta["metavar"]:
                kwargs["metavar"] = meta["metavar"]
        parser.add_argument(option_flag(f), **kwargs)


def _value_type(kind: Any, meta: dict):
    """argparse ``type=`` of a value: a number parsed (its error naming the value), else the text."""
    return _number(kind) if kind in (int, float) and meta["parse"] is None else str


def _add_positional(parser: argparse.ArgumentParser, f: dataclasses.Field, kind: Any, meta: dict, doc: str) -> None:
    """Field ``f`` as a positional argument: one value, or one or more for a ``list[...]`` field."""
    kwargs: dict[str, Any] = {"help": _plain_text(doc) if doc else None}
    if typing.get_origin(kind) is list:
        kwargs["nargs"] = "+"
        kind = (typing.get_args(kind) or (str,))[0]
    kwargs["type"] = _value_type(kind, meta)
    if meta["metavar"]:
        kwargs["metavar"] = meta["metavar"]
    parser.add_argument(f.name, **kwargs)


def add_command(subparsers, name: str, cls: type, func, **parser_kwargs) -> argparse.ArgumentParser:
    """Add sub-command ``name`` to argparse ``subparsers``: its options are the fields of dataclass
    ``cls`` (:func:`add_options`), and it runs ``func(args)``; ``parser_kwargs`` (``help``,
    ``description``) go to ``add_parser``. Returns the command's parser."""
    parser = subparsers.add_parser(name, **parser_kwargs)
    add_options(parser, cls)
    parser.set_defaults(func=func)
    parser.options_class = cls  # what the command's options are (tests/test_options.py reads it)
    return parser


def given_options(args: argparse.Namespace, cls: type) -> dict[str, Any]:
    """The fields of ``cls`` the user gave on the command line (see :func:`add_options`)."""
    names = {f.name for f in dataclasses.fields(cls)}
    return {k: v for k, v in vars(args).items() if k in names}


def non_default_options(cfg: Any, names: typing.Iterable[str] | None = None) -> dict[str, Any]:
    """``{field: value}`` of ``cfg``'s fields (or just ``names``) whose value is not the field's default."""
    out = {}
    for f in dataclasses.fields(cfg):
        if names is not None and f.name not in names:
            continue
        default = (f.default_factory() if f.default_factory is not dataclasses.MISSING  # type: ignore[misc]
                   else f.default)
        if getattr(cfg, f.name) != default:
            out[f.name] = getattr(cfg, f.name)
    return out


def config_differences(want: Mapping, have: Mapping, defaults: Mapping | None = None,
                       ignore: Iterable[str] = (), labels: tuple[str, str] = ("run", "wanted")) -> list[str]:
    """``"key: run X, wanted Y"`` (``labels``) for every key of ``want`` (but ``ignore``) whose
    value in a saved config ``have`` differs: how tables, resumed runs and reused alignments tell
    a saved run they may use from one made with other options. A key ``have`` lacks takes
    ``defaults``' value (the run predates the field, which had its default then). Values compare
    as JSON sees them: a tuple equals the list it was saved as."""
    have = {**(defaults or {}), **have}
    skip = set(ignore)
    saved, now = labels
    return [f"{k}: {saved} {have.get(k)!r}, {now} {w!r}" for k, w in want.items()
            if k not in skip and _plain(have.get(k)) != _plain(w)]


def _plain(value):
    return json.loads(json.dumps(value, default=lambda o: o.item() if hasattr(o, "item") else str(o)))


def config_from_dict(cls: type, data: Mapping) -> Any:
    """``cls(**data)`` for a config dataclass saved as a plain dict; unknown keys are an error
    naming the class and its valid fields (a typo must not pass silently)."""
    from xrobot.errors import XRobotError

    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise XRobotError(f"unknown {cls.__name__} field(s) {', '.join(unknown)}; "
                          f"valid fields: {', '.join(sorted(known))}")
    return cls(**data)


def int_list(flag: str, text: str | None) -> list[int] | None:
    """A typed list of integers, ``"0-3"``, ``"0,4,8"`` or ``"0-2,7"``, as the integers (None stays None);
    anything else is an :class:`~xrobot.errors.XRobotError` naming ``flag`` and the value."""
    from xrobot.errors import XRobotError

    if text is None:
        return None
    out: list[int] = []
    try:
        for part in text.split(","):
            lo, dash, hi = part.strip().partition("-")
            first = int(lo)
            last = int(hi) if dash else first  # "0-" is refused, not read as "0"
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
