"""``xrobot maze ...``: the maze experiments' commands. :func:`add_commands` is this domain's entry
point (``xrobot.domains`` in ``pyproject.toml``); importing this module registers the maze tables.

    xrobot maze collect  --setting OA --maze medium [--scale small | --episodes N] [--goals all]
    xrobot maze transfer --setting OA --maze medium --method ours --target-goal 25 --seed 0
    xrobot maze evaluate RUN_DIR [--domain D] [--goal K] [--episodes N] [--aligned]
    xrobot maze diagnose RUN_DIR   (offline action errors on the target goal, settings O / OA)
    xrobot maze expert   [--maze umaze,medium] [--domain point,point-noinertia] [--episodes 100]

Like the rest of ``xrobot.cli``: a sub-command sets ``func``; ``func(args)`` returns the exit code
and raises :class:`xrobot.errors.XRobotError` for bad input (the main CLI prints it).
"""

from __future__ import annotations

import argparse

import maze.tables  # noqa: F401  (the domain's tables register on import)

__all__ = ["add_commands", "add_maze_commands", "main", "QUICK"]


def add_commands(subparsers) -> None:
    """Add ``xrobot maze ...`` to the ``xrobot`` sub-command parsers (this domain's entry point)."""
    add_maze_commands(subparsers)


#: ``--quick``: a first run in about a minute on a laptop CPU.
#: (no floor on the steps: the default recipe's 500 would exceed the cap)
#: (each method takes the options of these it has: the RL baselines 2000 environment steps)
QUICK = {"scale": "tiny", "align_epochs": 3, "adapt_epochs": 3, "max_steps_per_epoch": 100,
         "min_steps_per_epoch": None, "episodes": 10, "video": 2, "proxy_check_episodes": 5, "env_steps": 2000}


def add_maze_commands(subparsers) -> argparse.ArgumentParser:
    """Add the ``maze`` command (with sub-commands) to an argparse ``subparsers`` object."""
    from maze.collect import MazeCollectCommand
    from maze.diagnostics import MazeDiagnoseConfig, ProxyCheckConfig
    from maze.evaluate import MazeEvaluateConfig
    from maze.experts import ExpertCheckConfig
    from maze.recipes import RECIPES
    from maze.settings import DOMAINS, MAZES, available_settings
    from maze.transfer import MazeTransferConfig
    from xrobot.cli import add_run_flags
    from xrobot.options import add_command

    p = subparsers.add_parser("maze", help="the paper's D4RL maze experiments (Maze2D-O/OA, Maze-D, Maze-MR)",
                              description="Maze experiments on gymnasium-robotics PointMaze and AntMaze: collect "
                                          "demos, transfer zero-shot between domains, evaluate.")
    sub = p.add_subparsers(dest="maze_command", required=True, metavar="SUBCOMMAND")
    add_command(sub, "collect", MazeCollectCommand, _cmd_collect,
                help="collect expert demos of a setting's domains (resumable)",
                description="Collect scripted-expert demos for both domains of a setting (or "
                            "the --domain given) into data/maze/<maze>_<domain>.hdf5. Rerun to resume. "
                            f"Settings: {', '.join(available_settings())}; domains: {', '.join(DOMAINS)}; "
                            f"mazes: {', '.join(MAZES)}.")
    t = add_command(sub, "transfer", MazeTransferConfig, _cmd_transfer,
                    help="align, adapt, evaluate zero-shot on the target domain",
                    description="Zero-shot transfer of one goal between a setting's domains: collects "
                                "missing demos, aligns on the proxy goals of both domains, adapts on "
                                "the source's target-goal demos, evaluates on the target domain, "
                                "scores the alignment, writes a run directory with a report.")
    add_run_flags(t, QUICK, RECIPES)
    add_command(sub, "evaluate", MazeEvaluateConfig, _cmd_evaluate, help="re-evaluate a maze run directory's checkpoint")
    add_command(sub, "diagnose", MazeDiagnoseConfig, _cmd_diagnose,
                help="offline action errors of a run on its target goal (O, OA)",
                description="Action errors of a finished ours / ours-s run on the source's "
                            "target-goal demo states and their target counterparts: source, "
                            "zero-shot, do-nothing, and the target decoder on source latent actions "
                            "(maze.diagnostics.action_transfer). Writes RUN_DIR/action_transfer.json.")
    add_command(sub, "proxy-check", ProxyCheckConfig, _cmd_proxy_check,
                help="the aligned model of finished runs on proxy goals, both domains",
                description="Roll out each run's model as alignment left it (aligned.pt) on a few proxy "
                            "goals in both domains: did the alignment learn the proxy tasks? Runs made "
                            "before the transfer's own proxy check included.")
    add_command(sub, "expert", ExpertCheckConfig, _cmd_expert,
                help="measure the scripted experts' success rate and speed")
    return p


def _cmd_collect(args) -> int:
    from maze.collect import MazeCollectCommand, collect, collect_setting
    from xrobot.options import given_options
    from xrobot.errors import XRobotError

    cfg = MazeCollectCommand(**given_options(args, MazeCollectCommand))
    if (cfg.setting is None) == (cfg.domain is None):
        raise XRobotError("give exactly one of --setting (both its domains) or --domain")
    if cfg.out and not cfg.domain:
        raise XRobotError("--out names one file: use it with --domain")
    if cfg.domain:
        results = [collect(cfg.domain_config())]
    else:
        if cfg.goals != "all":
            raise XRobotError("--goals works with --domain; --setting collects every goal")
        results = collect_setting(cfg.setting, cfg.maze, episodes=cfg.episodes, scale=cfg.scale,
                                  seed=cfg.seed, data_dir=cfg.data_dir, progress=cfg.progress,
                                  video=cfg.video, action_noise=cfg.action_noise)
    for r in results:
        print(r.summary())
    return 130 if any(r.interrupted for r in results) else 0


def _cmd_transfer(args) -> int:
    from maze.recipes import RECIPES
    from maze.transfer import MazeTransferConfig, run_maze_transfer, summary_text
    from xrobot.cli import run_config

    cfg = run_config(args, MazeTransferConfig, QUICK, RECIPES)
    metrics = run_maze_transfer(cfg)
    print(summary_text(metrics))
    print(f"run directory: {cfg.out}  (report: {cfg.out}/report.html)")
    return 0


def _cmd_evaluate(args) -> int:
    from maze.evaluate import MazeEvaluateConfig, evaluate_maze_run
    from xrobot.options import given_options
    from xrobot.report import outcome_text

    cfg = MazeEvaluateConfig(**given_options(args, MazeEvaluateConfig))
    res = evaluate_maze_run(cfg.run_dir, domain=cfg.domain, goal=cfg.goal, episodes=cfg.episodes,
                            video=cfg.video, seed=cfg.seed, progress=cfg.progress, aligned=cfg.aligned)
    print(f"{res['maze']}/{res['domain']} goal {res['task_id']} {tuple(res['goal_cell'])}"
          f"{' (aligned model)' if cfg.aligned else ''}: success rate "
          f"{res['success_rate']:.3f} over {res['num_episodes']} episodes in {res['seconds']:.1f} s; "
          f"episodes: {outcome_text(res['outcomes'])}")
    return 0


def _cmd_diagnose(args) -> int:
    from maze.diagnostics import MazeDiagnoseConfig, diagnose_maze_run
    from xrobot.options import given_options

    r = diagnose_maze_run(MazeDiagnoseConfig(**given_options(args, MazeDiagnoseConfig)).run_dir)
    print(f"action MSE on the target goal ({r['states']} demo states): source {r['source_action_mse']:.4f}, "
          f"zero-shot {r['zero_shot_action_mse']:.4f}, do-nothing {r['zero_action_mse']:.4f}")
    print(f"latent actions: gap {r['latent_action_gap']:.4f} (power {r['latent_action_power']:.4f}); target "
          f"decoder on source latent actions {r['cross_decoded_action_mse']:.4f}")
    return 0


def _cmd_proxy_check(args) -> int:
    from maze.diagnostics import ProxyCheckConfig, proxy_check_table
    from xrobot.cli import print_table
    from xrobot.options import given_options

    cfg = ProxyCheckConfig(**given_options(args, ProxyCheckConfig))
    print_table(proxy_check_table(cfg.run_dirs, cfg.goals, cfg.episodes), cfg.out)
    return 0


def _cmd_expert(args) -> int:
    from maze.experts import ExpertCheckConfig, measure_expert
    from maze.settings import get_domain, get_maze
    from xrobot.options import given_options

    cfg = ExpertCheckConfig(**given_options(args, ExpertCheckConfig))
    mazes = [get_maze(m.strip()).name for m in cfg.maze.split(",")]
    domains = [get_domain(d.strip()).name for d in cfg.domain.split(",")]
    print(f"{'maze':<8} {'domain':<20} {'episodes':>8} {'success':>8} {'fell':>5} {'mean steps':>10} {'max':>5} "
          f"{'steps/s':>8}")
    for m in mazes:
        for d in domains:
            r = measure_expert(m, d, cfg.episodes, cfg.seed, action_noise=cfg.expert_noise)
            print(f"{m:<8} {d:<20} {r['episodes']:>8} {r['success_rate']:>8.1%} {r['fell']:>5} "
                  f"{r['mean_steps']:>10.1f} {r['max_steps']:>5} {r['steps_per_s']:>8.0f}", flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry (``python -m maze.cli maze ...``), the same commands as ``xrobot maze``."""
    import os
    import sys

    from xrobot.errors import XRobotError

    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    from xrobot.cli import CommandParser

    parser = CommandParser(prog="xrobot")
    add_maze_commands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except XRobotError as e:
        print(f"xrobot maze {args.maze_command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
