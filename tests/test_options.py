"""Options declared once (xrobot.options) and methods as a registry (xrobot.methods): the CLI is
generated from the config fields, and a method refuses the options it does not take."""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass

import pytest

from xrobot.errors import XRobotError
from xrobot.options import add_options, field_docs, given_options, int_list, non_default_options, option


@dataclass
class Base:
    seed: int = 0
    """Seed of everything."""
    progress: bool = True
    """Show progress bars."""


@dataclass
class Demo(Base):
    lam: float = 0.5
    """Weight of the term,
    over two lines."""
    use_bc: bool = option(True, flag="--no-bc")
    """Align with the BC term."""
    tasks: list[int] | None = option(None, flag="--proxy-tasks", parse="str")
    """Which tasks, e.g. ``0,8``."""
    hidden: str = option("x", cli=False)
    """Python only."""
    compare: bool = False
    """Also the twin."""
    seed: int = 3


def _parser(cls=Demo) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="demo", exit_on_error=False)
    add_options(p, cls)
    return p


def test_field_docs_follow_each_field_and_inherit():
    docs = field_docs(Demo)
    assert docs["lam"] == "Weight of the term,\nover two lines."
    assert docs["seed"] == "Seed of everything."  # redeclared with a new default, the base's doc kept
    assert set(docs) == {f.name for f in dataclasses.fields(Demo)}


def test_only_typed_flags_come_back_and_fill_the_dataclass():
    p = _parser()
    assert given_options(p.parse_args([]), Demo) == {}
    given = given_options(p.parse_args(["--lam", "2", "--no-bc", "--proxy-tasks", "0,8", "--compare",
                                        "--no-progress", "--seed", "5"]), Demo)
    assert given == {"lam": 2.0, "use_bc": False, "tasks": "0,8", "compare": True, "progress": False, "seed": 5}
    cfg = Demo(**given)
    assert non_default_options(cfg) == given
    assert Demo().seed == 3 and non_default_options(Demo(seed=3)) == {}


def test_help_is_the_docstring_with_its_default():
    text = _parser().format_help()
    assert "--lam LAM" in text and "Weight of the term, over two lines. (default 0.5)" in " ".join(text.split())
    assert "--no-bc" in text and "turn off: Align with the BC term." in text
    assert "--hidden" not in text  # cli=False
    assert "e.g. 0,8" in text  # reST literals unwrapped


@pytest.mark.parametrize("argv", [["--lam", "inf"], ["--lam", "1e400"], ["--lam", "nan"], ["--seed", "1.5"],
                                  ["--seed", "x"]])
def test_numbers_are_parsed_and_non_finite_ones_refused(argv):
    with pytest.raises(argparse.ArgumentError, match=argv[1].replace(".", r"\.")):
        _parser().parse_args(argv)


def test_every_transfer_option_is_a_flag_with_help():
    """A run config's every field is one flag (or Python-only by choice), with its docstring as help."""
    from maze.transfer import MazeTransferConfig
    from xrobot.options import option_flag
    from xrobot.arm.transfer import TransferConfig

    for cls in (TransferConfig, MazeTransferConfig):
        docs = field_docs(cls)
        text = " ".join(_parser(cls).format_help().split())
        for f in dataclasses.fields(cls):
            assert docs.get(f.name), f"{cls.__name__}.{f.name} has no docstring"
            if f.metadata["xrobot.option"]["cli"] if "xrobot.option" in f.metadata else True:
                assert option_flag(f) in text, f"{cls.__name__}.{f.name} has no flag"
            else:  # the recipe's name and its overrides: set by the CLI's --recipe, not flags of their own
                assert f.name in ("recipe", "recipe_overrides")


def test_cli_flags_reach_the_config(monkeypatch):
    import xrobot.cli as cli
    import xrobot.arm.transfer as transfer

    seen = {}
    monkeypatch.setattr(transfer, "run_transfer", lambda cfg: seen.setdefault("cfg", cfg) and {})
    monkeypatch.setattr(transfer, "summary_text", lambda m: "")
    assert cli.main(["transfer", "--method", "ours", "--lam", "0", "--anchor-weight", "1", "--no-bc",
                     "--proxy-tasks", "0,8", "--no-video", "--width", "64"]) == 0
    cfg = seen["cfg"]
    assert (cfg.method, cfg.lam, cfg.anchor_weight, cfg.use_bc, cfg.proxy_tasks_used, cfg.video, cfg.width) == \
        ("ours", 0.0, 1.0, False, "0,8", 0, 64)


def test_run_names_differ_for_every_option_that_changes_the_result():
    from xrobot.arm.transfer import TransferConfig

    default = TransferConfig().validate().out
    assert default == "runs/Sawyer-UR5e_ours-s_lam0.5_task4_seed0"
    names = {TransferConfig(**kw).validate().out for kw in (
        {}, {"align_loss": "mmd"}, {"anchor_weight": 1.0}, {"action_anchor_weight": 1.0}, {"demos": 300},
        {"episodes": 10}, {"disc_grad_penalty": 1.0}, {"lr": 3e-4})}
    assert len(names) == 8
    # options that do not change what is computed keep the name
    assert TransferConfig(device="cpu", threads=2, progress=False, workers=2).validate().out == default


def test_registry_names_methods_and_refuses_unknown_ones():
    import xrobot.arm.transfer  # noqa: F401  (the robot domain registers its own method, retarget, after the built-ins)
    from xrobot.methods import get_method, method_names

    assert method_names() == ("ours", "ours-s", "gama", "shared-features", "cca", "cond", "ifo", "xirl", "target-oracle",
                              "retarget")
    assert get_method("ours") is get_method("ours-s")
    with pytest.raises(XRobotError, match=r"^unknown method 'dail'; valid choices: ours, ours-s, gama, shared-features, cca, cond, ifo, xirl, target-oracle, retarget$"):
        get_method("dail")


def test_a_new_method_is_one_registration(tmp_path, monkeypatch):
    """A method registered from outside the package runs through the pipeline untouched; the
    options it does not declare are refused for it."""
    import xrobot.methods as methods
    from xrobot.methods.latent.method_latent import LatentMethod
    from xrobot.arm.transfer import TransferConfig

    class Narrow(LatentMethod):
        names = ("ours-narrow",)
        option_classes = ()  # none of its own: only the two shared options below
        shared_options = frozenset({"lam", "align_epochs"})
        run_options = frozenset()

        def training_config(self, cfg, domain, **overrides):
            return super().training_config(dataclasses.replace(cfg, method="ours"), domain, **overrides)

    from xrobot.methods import registry

    monkeypatch.setattr(registry, "REGISTRY", dict(registry.REGISTRY))
    methods.method_names()  # the built-in ones first
    methods.register_method(Narrow())
    assert TransferConfig(method="ours-narrow", lam=0.1, out=str(tmp_path / "r")).validate()
    with pytest.raises(XRobotError, match=r"^--adv-form \(adv_form='minimax'\) is not an option of method "
                                          r"'ours-narrow'; its options: --align-epochs, --lam$"):
        TransferConfig(method="ours-narrow", adv_form="minimax").validate()
    with pytest.raises(ValueError, match="registered twice"):
        methods.register_method(Narrow())


def test_a_recipe_keeps_only_its_budget_for_another_method():
    """The default recipe's objective (lambda 0, the anchors) is its method's: with --method gama
    the run keeps the recipe's data and budget and GAMA's own objective."""
    from xrobot.arm.transfer import TransferConfig

    cfg = TransferConfig.from_recipe("default", method="gama").validate()
    assert (cfg.method, cfg.lam, cfg.anchor_weight, cfg.action_anchor_weight) == ("gama", 0.5, 0.0, 0.0)
    assert (cfg.demos, cfg.align_epochs) == (300, 25) and cfg.recipe_overrides == ["method"]
    cfg = TransferConfig.from_recipe("default", method="ours-s", lam=2.0).validate()
    assert (cfg.lam, cfg.anchor_weight, cfg.recipe_overrides) == (2.0, 0.0, ["lam", "method"])


def test_a_latent_option_is_declared_once_and_reaches_every_place():
    """Every option the latent method declares (LatentOptions, AnchorOptions) is, from that one
    declaration, a flag of `xrobot transfer` with the declaration's docstring as help, a field of
    the training config it trains with, taken by ``ours`` and refused by GAMA, naming the flag."""
    import argparse

    from xrobot.arm.transfer import RobotDomain, TransferConfig
    from xrobot.methods import get_method, governed_options
    from xrobot.methods.latent.configuration_latent import AlignConfig, AnchorOptions, LatentOptions
    from xrobot.options import add_options, field_docs, option_flag

    parser = argparse.ArgumentParser()
    add_options(parser, TransferConfig)
    helps = {a.dest: a.help for a in parser._actions}
    align_fields = {f.name for f in dataclasses.fields(AlignConfig)}
    changed = {"align_loss": "mmd", "adv_form": "minimax", "bc_reduction": "sum", "disc_grad_penalty": 1.0,
               "use_bc": False, "lr_schedule": "cosine", "anchor_weight": 2.0, "action_anchor_weight": 3.0}
    for cls in (LatentOptions, AnchorOptions):
        for f in dataclasses.fields(cls):
            first_words = " ".join(field_docs(cls)[f.name].split()[:3])
            assert first_words.replace("``", "") in " ".join(helps[f.name].split()), f.name
            assert f.name in align_fields and f.name in governed_options(TransferConfig)
            assert f.name in get_method("ours").accepts(TransferConfig)
            assert f.name not in get_method("gama").accepts(TransferConfig)
            cfg = TransferConfig(**{f.name: changed[f.name], "lam": 0.5})
            settings = get_method("ours").training_config(cfg, RobotDomain(cfg))
            assert getattr(settings, f.name) == changed[f.name], f.name
            with pytest.raises(XRobotError, match=rf"^{option_flag(f)} \({f.name}=.* is not an option of method 'gama'"):
                get_method("gama").check_options(TransferConfig(method="gama", **{f.name: changed[f.name]}),
                                                 governed_options(TransferConfig))
    assert set(changed) == {f.name for cls in (LatentOptions, AnchorOptions) for f in dataclasses.fields(cls)}


@dataclass(kw_only=True)
class Command(Base):
    run_dir: str = option(positional=True)
    """The run's directory."""
    episodes: int = 50
    """Rollouts."""


@dataclass(kw_only=True)
class ManyRuns:
    run_dirs: list[str] = option(positional=True, metavar="RUN_DIR")
    """The runs, 100% of them."""
    steps: int = 2


def test_a_positional_field_is_an_argument_without_a_flag(capsys):
    p = _parser(Command)
    assert given_options(p.parse_args(["runs/a"]), Command) == {"run_dir": "runs/a"}
    given = given_options(p.parse_args(["--episodes", "3", "runs/a", "--seed", "2"]), Command)
    assert Command(**given) == Command(run_dir="runs/a", episodes=3, seed=2)
    text = p.format_help()
    assert "--run-dir" not in text and "usage: demo [-h]" in text and text.split("\n")[0].endswith("run_dir")
    assert "The run's directory." in text
    with pytest.raises(SystemExit):
        p.parse_args([])  # required: argparse names it
    assert "the following arguments are required: run_dir" in capsys.readouterr().err
    with pytest.raises(TypeError):
        Command()  # and in Python too


def test_a_positional_list_takes_one_or_more_values(capsys):
    p = _parser(ManyRuns)
    assert given_options(p.parse_args(["a", "b", "--steps", "5"]), ManyRuns) == {"run_dirs": ["a", "b"], "steps": 5}
    text = p.format_help()
    assert "RUN_DIR [RUN_DIR ...]" in text and "The runs, 100% of them." in text
    with pytest.raises(SystemExit):
        p.parse_args(["--steps", "5"])
    assert "the following arguments are required: RUN_DIR" in capsys.readouterr().err


def _leaf_parsers(parser: argparse.ArgumentParser, prefix: str = ""):
    """(command, parser) of every command under ``parser`` (``maze collect`` under ``maze``)."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield prefix.strip(), parser
    for action in subs:
        for name, sub in action.choices.items():
            yield from _leaf_parsers(sub, f"{prefix} {name}")


def test_every_command_takes_its_options_from_one_config():
    """No hand-written flag: every argument of every ``xrobot`` command is a field of the config
    class it was generated from (its flag or positional name, with the field's docstring as help),
    beside the transfer commands' run flags (``--recipe``, ``--quick``) and ``--no-video``."""
    from xrobot.cli import build_parser
    from xrobot.options import option_flag

    extras = {"-h", "--recipe", "--quick", "--no-video"}
    commands = dict(_leaf_parsers(build_parser()))
    assert {"collect", "transfer", "evaluate", "diagnose", "outcomes", "table", "export", "maze collect",
            "maze transfer", "maze evaluate", "maze diagnose", "maze proxy-check", "maze expert"} <= set(commands)
    for name, parser in commands.items():
        cls = getattr(parser, "options_class", None)
        assert cls is not None, f"`xrobot {name}` is not generated from a config class"
        docs = field_docs(cls)
        fields = {f.name: f for f in dataclasses.fields(cls)}
        for action in parser._actions:
            if set(action.option_strings) & extras:
                continue
            assert action.dest in fields, f"`xrobot {name}`: {action.option_strings or action.dest} is no field of {cls.__name__}"
            f = fields[action.dest]
            assert action.option_strings in ([option_flag(f)], []), (name, action.option_strings)
            assert docs.get(f.name) and action.help, f"`xrobot {name}`: {f.name} has no help"


def test_int_list_reads_ranges_and_lists_and_refuses_the_rest_naming_the_flag():
    assert int_list("--seeds", None) is None
    assert int_list("--seeds", "0-3") == [0, 1, 2, 3]
    assert int_list("--targets", "0,4,8") == [0, 4, 8]
    assert int_list("--seeds", "0-2, 7") == [0, 1, 2, 7]
    for text, says in (("3-1", "runs downwards"), ("a", "expected integers"), ("0-", "expected integers"),
                       ("0-1000000", "1000001 values")):
        with pytest.raises(XRobotError, match=says) as e:
            int_list("--seeds", text)
        assert str(e.value).startswith(f"--seeds {text!r}")
