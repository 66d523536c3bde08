"""How the evaluated episodes of some runs ended: outcome counts and how close they came.

For every run directory given, every evaluation it holds (the run's own in ``metrics.json`` and each
re-evaluation in ``evaluations/*.json``, as ``xrobot evaluate`` writes them) with the episode
measures of ``xrobot.arm.evaluate`` becomes one row: robot, episodes, the count of each outcome
(the evaluation's own outcome names, ``xrobot.arm.evaluate.OUTCOMES``) and the median closest approach of the grip site to the cube centre
(cm) over the successful and over the failed episodes, and where the failed ones were at that
closest approach: the grip site's median height above the cube centre and median distance beside
it, with the signed medians of its x and y offsets (cm; world frame, the robot's base at -x). A last row per robot pools all of them.

Maze runs (``xrobot maze transfer`` / ``xrobot maze evaluate``) get a table of their own: domain,
episodes, the count of each maze outcome, and for the failed
episodes the median distance from the goal in cells of the maze's shortest paths at the start, at
the closest approach and at the end.

    xrobot outcomes runs/t300/*/task4_seed*
    xrobot outcomes runs/t300/*/task4_seed* --out runs/t300/outcomes.md
    xrobot outcomes runs/maze/table15k_gp1_min500/O_medium_*

Evaluations made before the measures existed are skipped, and counted.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from xrobot.errors import XRobotError
from xrobot.report.rundir import RunsTableOptions
from xrobot.safeio import read_json

__all__ = ["OutcomesConfig", "evaluations", "outcome_tables"]


@dataclass(kw_only=True)
class OutcomesConfig(RunsTableOptions):
    """Options of ``xrobot outcomes`` (:func:`outcome_tables` of the runs, robot or maze)."""


def evaluations(run_dir: Path) -> list[tuple[str, dict]]:
    """(label, evaluation dict) of every evaluation in ``run_dir`` that has episodes. A
    re-evaluation of the same episodes as an earlier one (same robot, task and episode seeds: the
    rollouts are deterministic) replaces it, so nothing is counted twice and the newer measures
    win."""
    found: dict[tuple, tuple[str, dict]] = {}
    metrics = run_dir / "metrics.json"
    if metrics.exists():
        ev = read_json(metrics, what="metrics.json").get("evaluation")
        if ev and ev.get("episodes"):
            found[_episodes_key(ev)] = ("run", ev)
    for path in sorted((run_dir / "evaluations").glob("*.json")):
        ev = read_json(path, what="evaluation")
        if ev.get("episodes"):
            found.pop(_episodes_key(ev), None)  # re-inserted last: the newer evaluation's place
            found[_episodes_key(ev)] = (path.stem, ev)
    return list(found.values())


def _episodes_key(ev: dict) -> tuple:
    # a maze run's aligned model (``xrobot maze evaluate --aligned``) is another policy on the same episodes
    return (ev.get("robot"), ev.get("task_id"), ev.get("model", "checkpoint"),
            tuple(e.get("seed") for e in ev["episodes"]))


def _median_cm(episodes: list[dict]) -> str:
    return f"{100 * np.median([e['closest_approach'] for e in episodes]):.1f}" if episodes else "-"


def _offsets_cm(episodes: list[dict]) -> str:
    """Median height above and distance beside the cube centre at the closest approach (cm)."""
    off = np.array([e["closest_offset"] for e in episodes if e.get("closest_offset") is not None])
    if not len(off):
        return "- | -"
    x, y, z = 100 * np.median(off, axis=0)
    return f"{z:.1f} | {100 * np.median(np.hypot(off[:, 0], off[:, 1])):.1f} (x {x:.1f}, y {y:.1f})"


def _row(name: str, robot: str, episodes: list[dict], names: list[str]) -> str:
    counts = [sum(e["outcome"] == o for e in episodes) for o in names]
    won = [e for e in episodes if e["outcome"] == "success"]
    lost = [e for e in episodes if e["outcome"] not in ("success", "unstable")]
    return (f"| {name} | {robot} | {len(episodes)} | " + " | ".join(map(str, counts)) +
            f" | {_median_cm(won)} | {_median_cm(lost)} | {_offsets_cm(lost)} |")


def _maze_row(name: str, domain: str, episodes: list[dict], names: list[str]) -> str:
    counts = [sum(e["outcome"] == o for e in episodes) for o in names]
    lost = [e for e in episodes if not e["success"]]
    cells = [f"{np.median([e[k] for e in lost]):g}" if lost else "-"
             for k in ("start_cells_to_goal", "closest_cells_to_goal", "end_cells_to_goal")]
    return f"| {name} | {domain} | {len(episodes)} | " + " | ".join(map(str, counts + cells)) + " |"


def outcome_tables(runs: list[str | Path]) -> str:
    """Markdown: one row per evaluation of the ``runs`` (robot runs, then maze runs, each pooled per
    robot or domain); the outcome columns are those the evaluations record, in their order."""
    runs = [Path(r) for r in runs]
    missing = [str(r) for r in runs if not r.is_dir()]
    if missing:
        raise XRobotError(f"not a run directory: {', '.join(missing)}")
    robot_evals, maze_evals, skipped = [], [], 0
    for run in runs:
        for label, ev in evaluations(run):
            if "outcome" not in ev["episodes"][0]:
                skipped += 1
            else:
                (maze_evals if "maze" in ev else robot_evals).append((f"{run} / {label}", ev))
    # the outcome names in the order the evaluations list them (those that record no counts: their
    # episodes' outcomes, as they come)
    names = lambda evs: list(dict.fromkeys(k for _, ev in evs for k in
                                           (ev.get("outcomes") or [e["outcome"] for e in ev["episodes"]])))
    lines: list[str] = []
    if robot_evals:
        outcomes = names(robot_evals)
        lines = ["| run / evaluation | robot | episodes | " + " | ".join(outcomes) +
                 " | closest approach, successes (cm, median) | closest approach, failures (cm, median) "
                 "| failures: grip site above the cube (cm, median) | failures: beside it (cm, median; x, y: "
                 "signed world-frame medians) |",
                 "|---|---|---|" + "---|" * len(outcomes) + "---|---|---|---|"]
        pooled: dict[str, list[dict]] = {}
        for name, ev in robot_evals:
            lines.append(_row(name, ev["robot"], ev["episodes"], outcomes))
            pooled.setdefault(ev["robot"], []).extend(ev["episodes"])
        lines += [_row("**all**", robot, episodes, outcomes) for robot, episodes in pooled.items()]
    if maze_evals:
        outcomes = names(maze_evals)
        lines += ([""] if lines else []) + [
            "| maze run / evaluation | domain | episodes | " + " | ".join(outcomes) +
            " | failures: cells from the goal at the start (median) | at the closest | at the end |",
            "|---|---|---|" + "---|" * len(outcomes) + "---|---|---|"]
        pooled = {}
        for name, ev in maze_evals:
            lines.append(_maze_row(name, ev["domain"], ev["episodes"], outcomes))
            # the aligned model before adaptation (`--aligned`) is another policy: pooled apart
            key = f"{ev['maze']}/{ev['domain']}" + (" (aligned model)" if ev.get("model") == "aligned" else "")
            pooled.setdefault(key, []).extend(ev["episodes"])
        lines += [_maze_row("**all**", domain, episodes, outcomes) for domain, episodes in pooled.items()]
    if skipped:
        lines += ["", f"{skipped} evaluation(s) without the episode measures skipped (re-evaluate them "
                      f"with `xrobot evaluate RUN_DIR` or `xrobot maze evaluate RUN_DIR`)."]
    return "\n".join(lines)
