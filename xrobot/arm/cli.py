"""The robot domain's commands: ``xrobot collect``, ``transfer``, ``evaluate``, ``diagnose`` and
``outcomes``. :func:`add_commands` is this domain's entry point (``xrobot.domains`` in
``pyproject.toml``): the ``xrobot`` command calls it, and it registers the domain's tables."""

from __future__ import annotations

import xrobot.arm.tables  # noqa: F401  (the domain's tables register on import)
from xrobot.cli import add_no_video_flag, add_run_flags, command_config, print_table, run_config
from xrobot.options import add_command, given_options

__all__ = ["add_commands", "QUICK"]


def add_commands(sub) -> None:
    """Add the robot domain's commands to the ``xrobot`` sub-command parsers ``sub``."""
    _add_collect(sub)
    _add_transfer(sub)
    _add_evaluate(sub)
    _add_diagnose(sub)
    _add_outcomes(sub)


def _add_collect(sub) -> None:
    from xrobot.arm.collect import CollectConfig

    add_command(sub, "collect", CollectConfig, _cmd_collect, help="collect scripted expert demonstrations for one robot",
                description="Collect successful scripted-expert Block Lifting demonstrations "
                            "into one HDF5 file (robomimic layout). Rerun to resume.")


def _cmd_collect(args) -> int:
    from xrobot.arm.collect import CollectConfig, collect

    result = collect(CollectConfig(**given_options(args, CollectConfig)))
    print(result.summary())
    return 130 if result.interrupted else 0


#: ``--quick``: small values for a first run (the README's first command), chosen by measurement
#: (docs/results-performance.md, "The quick run"); explicit flags override them.
QUICK = {"demos": 30, "align_epochs": 30, "adapt_epochs": 20, "max_steps_per_epoch": 150,
         "min_steps_per_epoch": 30, "episodes": 10, "video": 1}


def _add_transfer(sub) -> None:
    from xrobot.arm.recipes import RECIPES
    from xrobot.arm.transfer import TransferConfig

    p = add_command(sub, "transfer", TransferConfig, _cmd_transfer,
                    help="align, adapt and evaluate zero-shot on the target robot",
                    description="Zero-shot transfer of one Block Lifting task from --src to --tgt: "
                                "collects missing demos, aligns on the eight proxy tasks of both "
                                "robots, adapts on the source robot's target-task demos, evaluates "
                                "on the target robot, writes a run directory with a report.")
    add_run_flags(p, QUICK, RECIPES)


def _cmd_transfer(args) -> int:
    from xrobot.arm import transfer
    from xrobot.arm.recipes import RECIPES

    cfg = run_config(args, transfer.TransferConfig, QUICK, RECIPES)
    metrics = transfer.run_transfer(cfg)
    print(transfer.summary_text(metrics))
    print(f"run directory: {cfg.out}  (report: {cfg.out}/report.html)")
    return 0


def _add_evaluate(sub) -> None:
    from xrobot.arm.evaluate import EvaluateRunConfig

    p = add_command(sub, "evaluate", EvaluateRunConfig, _cmd_evaluate, help="re-evaluate a run directory's checkpoint",
                    description="Evaluate a transfer run from its directory alone.")
    add_no_video_flag(p)


def _cmd_evaluate(args) -> int:
    from xrobot.arm.evaluate import EvaluateRunConfig
    from xrobot.arm.transfer import evaluate_run
    from xrobot.report import outcome_text

    cfg = EvaluateRunConfig(**command_config(args, EvaluateRunConfig))
    res = evaluate_run(cfg.run_dir, robot=cfg.robot, task=cfg.task, episodes=cfg.episodes, video=cfg.video,
                       seed=cfg.seed, progress=cfg.progress)
    print(f"{res.robot} task {res.task_id}: success rate {res.success_rate:.3f} over "
          f"{len(res.stable)} stable episodes ({res.num_unstable} unstable) in {res.seconds:.1f} s; "
          f"episodes: {outcome_text(res.outcomes)}")
    return 0


def _add_diagnose(sub) -> None:
    from xrobot.arm.diagnose import DiagnoseConfig

    add_command(sub, "diagnose", DiagnoseConfig, _cmd_diagnose,
                help="offline: where a run's latent space puts the target gripper",
                description="Fit a probe from the source robot's latent states to its gripper "
                            "position, read it on the target robot's latents (the gripper belief), "
                            "and compare the adapted policy's actions with the expert's on the target "
                            "task (xrobot.arm.diagnose). Writes RUN_DIR/diagnosis.json.")


def _cmd_diagnose(args) -> int:
    from xrobot.arm.diagnose import DIAGNOSIS_FILE, NEAR_CUBE, DiagnoseConfig, diagnose_run, summary_row
    from xrobot.report import RunDir
    from xrobot.safeio import read_json

    cfg = DiagnoseConfig(**given_options(args, DiagnoseConfig))
    fmt = lambda v, sign="+": "-" if v is None else " ".join(f"{x:{sign}.1f}" for x in v)
    print("| run | zero-shot success | target belief bias x y z (cm) | its RMSE (cm) | source floor RMSE "
          "(cm) | target action bias, first 3 components (OSC: x y z; joint: joints 1-3) |")
    print("|---|---|---|---|---|---|")
    for run_dir in cfg.run_dirs:
        diag = diagnose_run(run_dir, demos=cfg.demos, seed=cfg.seed, steps=cfg.steps, data_dir=cfg.data_dir)
        metrics = RunDir(run_dir).metrics
        rate = read_json(metrics, what="metrics.json").get("success_rate") if metrics.exists() else None
        row = summary_row(diag, rate)
        act = row["target_action_bias"]
        print(f"| {run_dir} | {'-' if rate is None else f'{rate:.2f}'} | {fmt(row['target_belief_bias_cm'])} | "
              f"{fmt(row['target_belief_rmse_cm'], '')} | {fmt(row['source_belief_rmse_cm'], '')} | "
              f"{'-' if act is None else ' '.join(f'{x:+.3f}' for x in act)} |", flush=True)
    print(f"near the cube (< {100 * NEAR_CUBE:.0f} cm) on the target task; each run's {DIAGNOSIS_FILE} has all tasks")
    return 0


def _add_outcomes(sub) -> None:
    from xrobot.report.outcomes import OutcomesConfig

    add_command(sub, "outcomes", OutcomesConfig, _cmd_outcomes, help="how the evaluated episodes of some runs ended",
                description="One row per evaluation of the runs (their own and every re-evaluation): "
                            "outcome counts and how close the failures came (xrobot.report.outcomes).")


def _cmd_outcomes(args) -> int:
    from xrobot.report.outcomes import OutcomesConfig, outcome_tables

    cfg = OutcomesConfig(**given_options(args, OutcomesConfig))
    print_table(outcome_tables(cfg.run_dirs), cfg.out)
    return 0
