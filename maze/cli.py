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
    from maze.collect import SCALES
    from maze.settings import DOMAINS, MAZES, available_settings
    from maze.recipes import RECIPES
    from maze.transfer import MazeTransferConfig
    from xrobot.cli import add_run_flags
    from xrobot.options import add_options

    settings, mazes = ", ".join(available_settings()), ", ".join(MAZES)
    p = subparsers.add_parser("maze", help="the paper's D4RL maze experiments (Maze2D-O/OA, Maze-D, Maze-MR)",
                              description="Maze experiments on gymnasium-robotics PointMaze and AntMaze: collect "
                                          "demos, transfer zero-shot between domains, evaluate.")
    sub = p.add_subparsers(dest="maze_command", required=True, metavar="SUBCOMMAND")

    c = sub.add_parser("collect", help="collect expert demos of a setting's domains (resumable)",
                       description="Collect scripted-expert demos for both domains of a setting (or "
                                   "the --domain given) into data/maze/<maze>_<domain>.hdf5. Rerun to resume.")
    c.add_argument("--setting", default=None, help=f"one of {settings}: collect its two domains")
    c.add_argument("--domain", default=None, help=f"collect this domain only: {', '.join(DOMAINS)}")
    c.add_argument("--maze", default="umaze", help=f"one of {mazes} (default umaze)")
    c.add_argument("--goals", default="all", help="goal ids: 'all', '0-5', '0,4' (default all)")
    c.add_argument("--scale", default="small", help=f"{', '.join(SCALES)}: demos per goal when "
                   "--episodes is not given (paper ~10k trajectories; small a tenth; tiny 5/goal)")
    c.add_argument("--episodes", type=int, default=None, help="kept demos per goal")
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--data-dir", default="data/maze")
    c.add_argument("--out", default=None, help="output file (only with --domain)")
    c.add_argument("--video", type=int, default=0, metavar="N", help="videos of the first N demos")
    c.add_argument("--expert-noise", type=float, default=None, metavar="STD",
                   help="DART noise std on the executed expert action, recorded clean (default: ant 0.1, point 0)")
    c.add_argument("--no-progress", action="store_true")
    c.set_defaults(func=_cmd_collect)

    t = sub.add_parser("transfer", help="align, adapt, evaluate zero-shot on the target domain",
                       description="Zero-shot transfer of one goal between a setting's domains: collects "
                                   "missing demos, aligns on the proxy goals of both domains, adapts on "
                                   "the source's target-goal demos, evaluates on the target domain, "
                                   "scores the alignment, writes a run directory with a report.")
    add_options(t, MazeTransferConfig)
    add_run_flags(t, QUICK, RECIPES)
    t.set_defaults(func=_cmd_transfer)

    e = sub.add_parser("evaluate", help="re-evaluate a maze run directory's checkpoint")
    e.add_argument("run_dir")
    e.add_argument("--domain", default=None, help="domain to run on (default the run's target)")
    e.add_argument("--goal", default=None, help="goal id or cell (default the run's target goal)")
    e.add_argument("--episodes", type=int, default=50)
    e.add_argument("--video", type=int, default=0, metavar="N")
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--aligned", action="store_true",
                   help="the model as alignment left it (aligned.pt, before adaptation), e.g. on a proxy --goal")
    e.add_argument("--no-progress", action="store_true")
    e.set_defaults(func=_cmd_evaluate)

    g = sub.add_parser("diagnose", help="offline action errors of a run on its target goal (O, OA)",
                       description="Action errors of a finished ours / ours-s run on the source's "
                                   "target-goal demo states and their target counterparts: source, "
                                   "zero-shot, do-nothing, and the target decoder on source latent actions "
                                   "(maze.diagnostics.action_transfer). Writes RUN_DIR/action_transfer.json.")
    g.add_argument("run_dir")
    g.set_defaults(func=_cmd_diagnose)

    c2 = sub.add_parser("proxy-check", help="the aligned model of finished runs on proxy goals, both domains",
                        description="Roll out each run's model as alignment left it (aligned.pt) on a few proxy "
                                    "goals in both domains: did the alignment learn the proxy tasks? Runs made "
                                    "before the transfer's own proxy check included.")
    c2.add_argument("run_dirs", nargs="+", metavar="RUN_DIR")
    c2.add_argument("--goals", type=int, default=3, help="proxy goals per run (default 3)")
    c2.add_argument("--episodes", type=int, default=30, help="episodes per goal and domain (default 30)")
    c2.add_argument("--out", default=None, help="also write the table here (markdown)")
    c2.set_defaults(func=_cmd_proxy_check)

    x = sub.add_parser("expert", help="measure the scripted experts' success rate and speed")
    x.add_argument("--maze", default="umaze,medium")
    x.add_argument("--domain", default="point,point-noinertia")
    x.add_argument("--episodes", type=int, default=100)
    x.add_argument("--seed", type=int, default=0)
    x.add_argument("--expert-noise", type=float, default=0.0, metavar="STD",
                   help="DART noise on the executed action (default 0)")
    x.set_defaults(func=_cmd_expert)
    return p


def _cmd_collect(args) -> int:
    from maze.collect import MazeCollectConfig, collect, collect_setting
    from xrobot.errors import XRobotError

    if (args.setting is None) == (args.domain is None):
        raise XRobotError("give exactly one of --setting (both its domains) or --domain")
    if args.out and not args.domain:
        raise XRobotError("--out names one file: use it with --domain")
    if args.domain:
        results = [collect(MazeCollectConfig(maze=args.maze, domain=args.domain, goals=args.goals,
                                             episodes=args.episodes, scale=args.scale, seed=args.seed,
                                             out=args.out, data_dir=args.data_dir, video=args.video,
                                             action_noise=args.expert_noise,
                                             progress=not args.no_progress))]
    else:
        if args.goals != "all":
            raise XRobotError("--goals works with --domain; --setting collects every goal")
        results = collect_setting(args.setting, args.maze, episodes=args.episodes, scale=args.scale,
                                  seed=args.seed, data_dir=args.data_dir, progress=not args.no_progress,
                                  video=args.video, action_noise=args.expert_noise)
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
    from maze.evaluate import evaluate_maze_run
    from xrobot.report import outcome_text

    res = evaluate_maze_run(args.run_dir, domain=args.domain, goal=args.goal, episodes=args.episodes,
                            video=args.video, seed=args.seed, progress=not args.no_progress,
                            aligned=args.aligned)
    print(f"{res['maze']}/{res['domain']} goal {res['task_id']} {tuple(res['goal_cell'])}"
          f"{' (aligned model)' if args.aligned else ''}: success rate "
          f"{res['success_rate']:.3f} over {res['num_episodes']} episodes in {res['seconds']:.1f} s; "
          f"episodes: {outcome_text(res['outcomes'])}")
    return 0


def _cmd_diagnose(args) -> int:
    from maze.diagnostics import diagnose_maze_run

    r = diagnose_maze_run(args.run_dir)
    print(f"action MSE on the target goal ({r['states']} demo states): source {r['source_action_mse']:.4f}, "
          f"zero-shot {r['zero_shot_action_mse']:.4f}, do-nothing {r['zero_action_mse']:.4f}")
    print(f"latent actions: gap {r['latent_action_gap']:.4f} (power {r['latent_action_power']:.4f}); target "
          f"decoder on source latent actions {r['cross_decoded_action_mse']:.4f}")
    return 0


def _cmd_proxy_check(args) -> int:
    from maze.diagnostics import proxy_check_table
    from xrobot.cli import print_table

    print_table(proxy_check_table(args.run_dirs, args.goals, args.episodes), args.out)
    return 0


def _cmd_expert(args) -> int:
    from maze.experts import measure_expert
    from maze.settings import get_domain, get_maze

    mazes = [get_maze(m.strip()).name for m in args.maze.split(",")]
    domains = [get_domain(d.strip()).name for d in args.domain.split(",")]
    print(f"{'maze':<8} {'domain':<20} {'episodes':>8} {'success':>8} {'fell':>5} {'mean steps':>10} {'max':>5} "
          f"{'steps/s':>8}")
    for m in mazes:
        for d in domains:
            r = measure_expert(m, d, args.episodes, args.seed, action_noise=args.expert_noise)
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
