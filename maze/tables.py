"""The maze's tables (``xrobot table table2 --settings O,OA,D``): the paper's Table 2 (with Table 1's
alignment score beside it), its ablations (Tables 3-5) and this package's comparisons, as a
family of :mod:`xrobot.table`."""

from __future__ import annotations

from typing import Any, Mapping

from maze.envs import DEFAULT_TARGET_GOALS
from xrobot.table.spec import Family, Protocol, Table, Variant, register_family, register_table

__all__ = ["MazeFamily", "PROTOCOLS", "PAPER_T2", "PAPER_T1", "PAPER_T2_RL", "PAPER_T6"]

#: The paper's Table 2 (zero-shot success; nine seeds x three goals) and Table 1 (alignment MSE).
PAPER_T2 = {
    ("O", "umaze"): {"ours": (0.76, 0.33), "ours-s": (0.42, 0.41), "gama": (0.63, 0.35)},
    ("O", "medium"): {"ours": (0.97, 0.07), "ours-s": (0.54, 0.40), "gama": (0.77, 0.24)},
    ("OA", "umaze"): {"ours": (0.40, 0.34), "ours-s": (0.36, 0.36), "gama": (0.77, 0.21)},
    ("OA", "medium"): {"ours": (0.61, 0.32), "ours-s": (0.72, 0.29), "gama": (0.61, 0.42)},
    ("D", "umaze"): {"ours": (0.26, 0.26), "ours-s": (0.50, 0.41), "gama": (0.03, 0.05)},
    ("D", "medium"): {"ours": (0.36, 0.29), "ours-s": (0.72, 0.27), "gama": (0.01, 0.03)},
    ("MR", "umaze"): {"ours": (0.20, 0.26), "ours-s": (0.42, 0.32), "gama": (0.00, 0.00)},
    ("MR", "medium"): {"ours": (0.39, 0.17), "ours-s": (0.48, 0.24), "gama": (0.00, 0.00)},
}
PAPER_T1 = {
    ("O", "umaze"): {"ours": (0.11, 0.06), "ours-s": (1.98, 0.54), "gama": (0.09, 0.04), "cca": (1.99, 2.74),
                     "ifo": (3.60, 1.34)},
    ("O", "medium"): {"ours": (0.21, 0.26), "ours-s": (4.49, 2.49), "gama": (0.08, 0.02), "cca": (0.01, 0.01),
                      "ifo": (4.71, 0.76)},
    ("OA", "umaze"): {"ours": (4.50, 1.75), "ours-s": (1.72, 0.73), "gama": (0.11, 0.03), "cca": (1.99, 2.74),
                      "ifo": (3.60, 1.34)},
    ("OA", "medium"): {"ours": (2.26, 1.89), "ours-s": (2.88, 0.57), "gama": (0.10, 0.05), "cca": (0.01, 0.01),
                       "ifo": (4.71, 0.76)},
}
#: Table 2's CCA and IfO columns: success after RL adaptation in the target domain (not zero-shot).
PAPER_T2_RL = {
    ("O", "umaze"): {"cca": (0.45, 0.35), "ifo": (0.06, 0.11)},
    ("O", "medium"): {"cca": (0.10, 0.14), "ifo": (0.00, 0.01)},
    ("OA", "umaze"): {"cca": (0.45, 0.35), "ifo": (0.02, 0.04)},
    ("OA", "medium"): {"cca": (0.10, 0.14), "ifo": (0.03, 0.08)},
    ("D", "umaze"): {"cca": (1.00, 0.00), "ifo": (0.13, 0.10)},
    ("D", "medium"): {"cca": (0.48, 0.35), "ifo": (0.00, 0.01)},
    ("MR", "umaze"): {"cca": (0.03, 0.07), "ifo": (0.00, 0.00)},
    ("MR", "medium"): {"cca": (0.00, 0.00), "ifo": (0.00, 0.00)},
}
#: Table 6 (App. B.5): XIRL after SAC adaptation, Maze2D-O (equal to OA for XIRL).
PAPER_T6 = {("O", "umaze"): {"ours": (0.76, 0.33), "ours-s": (0.42, 0.41), "xirl": (0.30, 0.33)},
            ("O", "medium"): {"ours": (0.97, 0.07), "ours-s": (0.54, 0.40), "xirl": (0.03, 0.09)}}
#: The baselines that adapt by RL, and the CPU protocol's environment steps for them (the paper:
#: 200k for DDPG, 800k for XIRL's SAC; see the cpu protocol's description).
RL_METHODS = ("cca", "ifo", "xirl")
CPU_ENV_STEPS = 20_000
_LAMBDAS = (0.0, 0.1, 0.5, 2.0, 10.0)
_PAPER_T3 = {  # Table 3: ours-s on the medium mazes against lambda
    "O": (1.00, 0.00, 0.67, 0.40, 0.67, 0.40, 0.07, 0.09, 0.53, 0.33),
    "OA": (0.93, 0.09, 0.93, 0.05, 0.87, 0.05, 0.90, 0.08, 0.67, 0.34),
    "D": (0.13, 0.08, 0.09, 0.09, 0.72, 0.27, 0.89, 0.09, 0.55, 0.35),
    "MR": (0.09, 0.03, 0.61, 0.24, 0.48, 0.25, 0.26, 0.21, 0.47, 0.10),
}
_PAPER_T4 = {("O", "medium"): {"ours": (0.97, 0.07), "ours no BC": (0.03, 0.05), "ours-s": (0.54, 0.40),
                               "ours-s no BC": (0.03, 0.04)},
             ("OA", "medium"): {"ours": (0.61, 0.32), "ours no BC": (0.03, 0.07), "ours-s": (0.72, 0.29),
                                "ours-s no BC": (0.00, 0.00)}}
_PAPER_T5 = {
    ("O", "umaze"): {"ours-s": (0.42, 0.41), "ours-s w/o task": (0.46, 0.42), "gama": (0.63, 0.35), "gama w/o task": (0.69, 0.23)},
    ("O", "medium"): {"ours-s": (0.54, 0.40), "ours-s w/o task": (0.27, 0.27), "gama": (0.77, 0.24), "gama w/o task": (0.78, 0.16)},
    ("OA", "umaze"): {"ours-s": (0.36, 0.36), "ours-s w/o task": (0.47, 0.38), "gama": (0.77, 0.21), "gama w/o task": (0.38, 0.35)},
    ("OA", "medium"): {"ours-s": (0.72, 0.29), "ours-s w/o task": (0.67, 0.24), "gama": (0.61, 0.42), "gama w/o task": (0.48, 0.35)},
}


def _narrow_hard_settings(row: Mapping[str, Any]) -> dict[str, Any]:
    """Maze-D and Maze-MR at width and batch 256 (their presets: 512), so that a run fits a CPU."""
    return {"width": 256, "batch_size": 256} if row.get("setting") in ("D", "MR") else {}


PROTOCOLS = {p.name: p for p in (
    Protocol("paper", "the paper's: ~10k trajectories per domain (scale paper), the settings' presets and epochs, "
                      "50 zero-shot episodes, nine seeds x three target goals per maze",
             {"scale": "paper", "episodes": 50, "video": 2}, tuple(range(9)), 3),
    Protocol("cpu", "this machine's: the small scale (about 1k trajectories per domain), 30 alignment epochs of "
                    "500 steps, 20 adaptation epochs of at least 500 steps, Maze-D / MR at width and batch 256, "
                    f"the RL baselines (cca, ifo, xirl) {CPU_ENV_STEPS // 1000}k environment steps (paper: 200k, "
                    "XIRL 800k), 50 zero-shot episodes, three seeds x one target goal per maze; each method takes "
                    "the options of these it has",
             {"scale": "small", "align_epochs": 30, "max_steps_per_epoch": 500, "adapt_epochs": 20,
              "min_steps_per_epoch": 500, "env_steps": CPU_ENV_STEPS, "episodes": 50, "video": 1, "threads": 1},
             (0, 1, 2), 1, _narrow_hard_settings),
    Protocol("quick", "a smoke test: 2 demos per goal, 1 + 1 epochs of at most 3 steps, 2 zero-shot episodes, no "
                      "score or picture, one seed x one target goal",
             {"demos": 2, "align_epochs": 1, "adapt_epochs": 1, "max_steps_per_epoch": 3, "min_steps_per_epoch": None, "episodes": 2,
              "env_steps": 200, "source_episodes": 1, "video": 0, "score": False, "picture": False,
              "threads": 1}, (0,), 1),
)}


class MazeFamily(Family):
    name = "maze"
    protocols = PROTOCOLS
    module = __name__
    columns = (("alignment MSE", lambda m: (m.get("alignment") or {}).get("alignment_mse")),
               ("paper's alignment MSE (Table 1)", lambda m: _paper_t1(m)),
               ("RL success rise, last quarter of steps", lambda m: _rl_rise(m)),
               ("proxy check, target", lambda m: next(reversed(list(
                   m["proxy_check"]["domains"].values())))["success_rate"] if m.get("proxy_check") else None))

    def targets(self, row: Mapping[str, Any], count: int) -> list[int]:
        return list(DEFAULT_TARGET_GOALS[row["maze"]][:count])

    def row_label(self, row: Mapping[str, Any]) -> str:
        return f"{row['setting']} {row['maze']}"

    def cell_config(self, row, variant: Variant, seed: int, target: int, options: Mapping[str, Any]):
        from maze.recipes import RECIPES
        from maze.transfer import MazeTransferConfig
        from xrobot.pipeline.recipes import apply_recipe

        # a recipe's method is ours or ours-s (the maze's default method is ours): both take the same options
        options = _method_options(options, variant.options.get("method") or "ours")
        given = {**options, **row, **variant.options, "seed": seed, "target_goal": target, "progress": False}
        cfg = (apply_recipe(MazeTransferConfig, RECIPES, variant.recipe, given) if variant.recipe
               else MazeTransferConfig(**given))
        return cfg.validate()

    def domain(self, cfg):
        from maze.transfer import MazeDomain

        return MazeDomain(cfg)

    def run(self, cfg) -> dict:
        from maze.transfer import run_maze_transfer

        return run_maze_transfer(cfg)

    def prepare_data(self, configs: list, jobs: int) -> None:
        """Every domain's demos, once, before the cells start (each file on every goal)."""
        from maze.collect import MazeCollectConfig, collect
        from maze.settings import get_setting

        need: dict[tuple, int] = {}
        for c in configs:
            s = get_setting(c.setting)
            for domain in (s.source, s.target):
                key = (c.maze, domain, c.data_dir, c.expert_noise)
                need[key] = max(need.get(key, 0), c.demos)
        for (maze, domain, data_dir, noise), demos in need.items():
            res = collect(MazeCollectConfig(maze=maze, domain=domain, episodes=demos, data_dir=data_dir,
                                            action_noise=noise, progress=True))
            if res.interrupted:
                raise KeyboardInterrupt


def _rl_rise(metrics: Mapping[str, Any]) -> float | None:
    """An RL-adapted cell's learning curve's rise over its last quarter of environment steps
    (:func:`xrobot.methods.rl.training_rl.curve_rise`; near zero: flattened at the budget); None
    for a zero-shot method."""
    curve = ((metrics.get("phases") or {}).get("adapt") or {}).get("learning_curve")
    if not curve:
        return None
    from xrobot.methods.rl.training_rl import curve_rise

    return curve_rise(curve)


def _paper_t1(metrics: Mapping[str, Any]) -> float | None:
    """The paper's Table 1 mean for a run's setting, maze and method (None where it has none)."""
    c = metrics.get("config") or {}
    ref = PAPER_T1.get((c.get("setting"), c.get("maze")), {}).get(c.get("method"))
    return None if ref is None else ref[0]


def _method_options(options: Mapping[str, Any], method: str) -> dict[str, Any]:
    """A protocol's options less the method-dependent ones ``method`` does not take (the cpu
    protocol's epochs are not CCA's, its environment steps not the method's): one protocol for
    every column, each method reading its own budget from it."""
    from maze.transfer import MazeTransferConfig
    from xrobot.methods import get_method, governed_options

    governed = governed_options(MazeTransferConfig)
    accepts = get_method(method).accepts(MazeTransferConfig)
    return {k: v for k, v in options.items() if k not in governed or k in accepts}


register_family(MazeFamily())

_ROWS = tuple({"setting": s, "maze": m} for s in ("O", "OA", "D", "MR") for m in ("umaze", "medium"))
_METHODS = tuple(Variant(m, {"method": m}) for m in ("ours", "ours-s", "gama"))


def _paper_by_row(table: dict) -> dict:
    return {(f"{s} {m}", v): ref for (s, m), row in table.items() for v, ref in row.items()}


for _table in (
    Table("table2", "maze", "Table 2 (and Table 1's alignment MSE): zero-shot success on the target domain",
          _METHODS + (Variant("default recipe", recipe="default"),), _ROWS, _paper_by_row(PAPER_T2)),
    Table("table3", "maze", "Table 3: ours-s against the adversarial weight lambda",
          tuple(Variant(f"lam={lam:g}", {"method": "ours-s", "lam": lam}) for lam in _LAMBDAS),
          tuple({"setting": s, "maze": "medium"} for s in ("O", "OA", "D", "MR")),
          {(f"{s} medium", f"lam={lam:g}"): (v[2 * i], v[2 * i + 1]) for s, v in _PAPER_T3.items()
           for i, lam in enumerate(_LAMBDAS)}),
    Table("table4", "maze", "Table 4: alignment with and without BC",
          (Variant("ours", {"method": "ours"}), Variant("ours no BC", {"method": "ours", "use_bc": False}),
           Variant("ours-s", {"method": "ours-s"}), Variant("ours-s no BC", {"method": "ours-s", "use_bc": False})),
          tuple({"setting": s, "maze": "medium"} for s in ("O", "OA")), _paper_by_row(_PAPER_T4)),
    Table("table5", "maze", "Table 5: the discriminator with and without the goal id",
          (Variant("ours-s", {"method": "ours-s"}),
           Variant("ours-s w/o task", {"method": "ours-s", "task_conditioned_disc": False}),
           Variant("gama", {"method": "gama"}), Variant("gama w/o task", {"method": "gama", "task_conditioned_disc": False})),
          tuple({"setting": s, "maze": m} for s in ("O", "OA") for m in ("umaze", "medium")), _paper_by_row(_PAPER_T5)),
    Table("maze-mmd", "maze", "MMD in place of the adversarial term (beyond the paper)",
          (Variant("ours", {"method": "ours"}), Variant("ours mmd", {"method": "ours", "align_loss": "mmd"}),
           Variant("ours-s", {"method": "ours-s"}), Variant("ours-s mmd", {"method": "ours-s", "align_loss": "mmd"})),
          tuple({"setting": s, "maze": m} for s in ("O", "OA", "D") for m in ("umaze", "medium")),
          _paper_by_row({k: {m: v for m, v in row.items() if m != "gama"} for k, row in PAPER_T2.items()})),
    Table("table1", "maze", "Table 1: alignment MSE of every method with a state map (the paper's beside it), "
                            "with each run's success (zero-shot; CCA and IfO after RL)",
          tuple(Variant(m, {"method": m}) for m in ("ours", "ours-s", "gama", "cca", "ifo")), _ROWS[:4],
          _paper_by_row({k: {**PAPER_T2[k], **PAPER_T2_RL[k]} for k in PAPER_T1}),
          success="success on the target (zero-shot; cca and ifo after RL)"),
    Table("table2-rl", "maze", "Table 2's CCA and IfO columns: success after RL adaptation in the target domain "
                               "(DDPG on App. C.4's tracking reward; not zero-shot)",
          (Variant("cca", {"method": "cca"}), Variant("ifo", {"method": "ifo"})), _ROWS, _paper_by_row(PAPER_T2_RL),
          success="success after RL in the target domain"),
    Table("table6", "maze", "Table 6: XIRL (TCC embedding, SAC on its goal-distance reward) beside the method, "
                            "Maze2D-O (equal to OA for XIRL)",
          tuple(Variant(m, {"method": m}) for m in ("ours", "ours-s", "xirl")),
          tuple({"setting": "O", "maze": m} for m in ("umaze", "medium")), _paper_by_row(PAPER_T6),
          success="success on the target (zero-shot; xirl after RL)"),
    Table("fig8", "maze", "Figure 8: the demonstration-conditioned Transformer (Cond, zero-shot given the target "
                          "task's source demo) beside the method, Maze2D (the paper gives Fig. 8 as bars only: "
                          "no numbers to print beside ours)",
          tuple(Variant(m, {"method": m}) for m in ("ours", "ours-s", "cond")), _ROWS[:4]),
    Table("maze-mr", "maze", "Maze-MR (point -> ant): the default recipe beside its ceiling, the target oracle "
                             "(the same model and options trained on the ant's own target-goal demos), and the "
                             "paper's ours-s",
          (Variant("target oracle", {"method": "target-oracle"}, recipe="default"),
           Variant("default recipe", recipe="default"), Variant("ours-s", {"method": "ours-s"})),
          tuple({"setting": "MR", "maze": m} for m in ("umaze", "medium")),
          {(f"MR {m}", v): PAPER_T2[("MR", m)]["ours-s"] for m in ("umaze", "medium")
           for v in ("default recipe", "ours-s")},
          success="success on the ant (zero-shot; the oracle on its own target-goal demos)"),
    Table("maze-recipes", "maze", "The recipes: the package's default against the paper's method",
          (Variant("default recipe", recipe="default"), Variant("paper recipe", recipe="paper")), _ROWS[:6]),
):
    register_table(_table)
