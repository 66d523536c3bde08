"""The robot's tables (Sawyer -> UR5e): the paper's Table 7, the ablations it runs on the maze
(Tables 3-5, Figs. 9-11) as ``xrobot transfer`` options, and this package's own comparisons."""

from __future__ import annotations

from typing import Any, Mapping

from xrobot.arm.matrix import pair_rows
from xrobot.table.spec import Family, Protocol, Table, Variant, register_family, register_table

__all__ = ["RobotFamily", "PROTOCOLS"]

#: The Table 7 target tasks: two opposite corners and the centre of the 3 x 3 grid.
TARGET_TASKS = (0, 4, 8)
#: The calibration row every robot table with ``calibration`` carries.
SHARED_FEATURE_LABEL = "shared-feature BC (no alignment)"
#: The joint-control calibration column: kinematic retargeting (:mod:`xrobot.arm.retarget`), whose
#: source policy sees the cube's full state as the shadow builds it.
RETARGET = Variant("kinematic retargeting", {"method": "retarget", "cube_state": "full"})

def _matrix_row_options(row: Mapping[str, Any]) -> dict[str, Any]:
    """The matrix protocol's joint-control pairs: the 100-demos protocol's training."""
    if row.get("controller") == "joint":
        return {"align_epochs": 25, "adapt_epochs": 20, "max_steps_per_epoch": None, "min_steps_per_epoch": None}
    return {}


PROTOCOLS = {p.name: p for p in (
    Protocol("paper", "the paper's: 600 demos per task and robot, 20 + 20 epochs (the preset's), 50 zero-shot and "
                      "20 source episodes per cell, nine seeds x three target tasks (0, 4, 8)",
             {"demos": 600, "episodes": 50, "source_episodes": 20, "video": 2}, tuple(range(9)), 3),
    Protocol("cpu", "this machine's: 100 demos per task and robot, 10 alignment epochs of at most 300 steps and 10 "
                    "adaptation epochs, 30 zero-shot and 10 source episodes per cell, four seeds x three target "
                    "tasks (0, 4, 8)",
             {"demos": 100, "align_epochs": 10, "adapt_epochs": 10, "max_steps_per_epoch": 300, "episodes": 30,
              "source_episodes": 10, "video": 1}, (0, 1, 2, 3), 3),
    Protocol("quick", "a smoke test: 3 demos per task and robot, 2 + 2 epochs of at most 5 steps, 2 zero-shot and 1 "
                      "source episode per cell, one seed x one target task (4)",
             {"demos": 3, "align_epochs": 2, "adapt_epochs": 2, "max_steps_per_epoch": 5, "episodes": 2,
              "source_episodes": 1, "video": 0}, (0,), 1),
    # Under OSC the --quick run's training (xrobot.arm.cli.QUICK), which transferred Sawyer -> UR5e
    # on task 4, over the 100-demo files. Under joint control that scale leaves the source robot's
    # own imitation at 0.0-0.4 (docs/results-robots.md), so joint pairs train at the 100-demos
    # protocol's scale, where the joint default transferred Sawyer -> UR5e (docs/results-joint.md).
    Protocol("matrix", "the robot matrix's on this machine: 100 demos per task and robot; under OSC the --quick "
                       "run's training (30 alignment epochs of at most 150 steps, 20 adaptation epochs of 30 to 150 "
                       "steps), under joint control the 100-demos protocol's (25 alignment and 20 adaptation epochs, "
                       "every epoch a full pass); 20 zero-shot and 10 source episodes per cell, one seed x one "
                       "target task (4) per ordered pair",
             {"demos": 100, "align_epochs": 30, "adapt_epochs": 20, "max_steps_per_epoch": 150,
              "min_steps_per_epoch": 30, "episodes": 20, "source_episodes": 10, "video": 0}, (0,), 1,
             row_options=_matrix_row_options),
    Protocol("100-demos", "the joint-control tables' scale: 100 demos per task and robot, 25 alignment and 20 "
                          "adaptation epochs (every epoch a full pass over the data), 30 zero-shot and 20 source "
                          "episodes per cell, four seeds x three target tasks (0, 4, 8)",
             {"demos": 100, "align_epochs": 25, "adapt_epochs": 20, "episodes": 30, "source_episodes": 20, "video": 1},
             (0, 1, 2, 3), 3),
    Protocol("150-demos", "the ablations' scale of docs/results-paper.md: 150 demos per task and robot, 25 alignment and "
                          "20 adaptation epochs, 30 zero-shot and 20 source episodes per cell, four seeds x three "
                          "target tasks (0, 4, 8)",
             {"demos": 150, "align_epochs": 25, "adapt_epochs": 20, "episodes": 30, "source_episodes": 20, "video": 1},
             (0, 1, 2, 3), 3),
)}


def _last_align(key: str):
    """The last alignment epoch's ``key`` of a cell's metrics (None for a method without one)."""
    def read(metrics: dict) -> float | None:
        values = (metrics.get("phases", {}).get("align", {}).get("history") or {}).get(key)
        return values[-1] if values else None
    return read


def _gradient_ratio(metrics: dict) -> float | None:
    """The encoder's gradient from lambda * L_align over its gradient from BC, last alignment epoch."""
    bc, term = _last_align("encoder_grad_bc")(metrics), _last_align("encoder_grad_align")(metrics)
    return term / bc if bc else None


class RobotFamily(Family):
    name = "robot"
    protocols = PROTOCOLS
    module = __name__
    columns = (("discriminator accuracy", _last_align("disc_accuracy")),
               ("encoder gradient, lambda L_align / BC", _gradient_ratio),
               ("latent norm", _last_align("latent_norm")))

    def row_label(self, row: Mapping[str, Any]) -> str:
        """A pair row's ``"osc Panda -> IIWA"`` (:mod:`xrobot.arm.matrix`); the other tables' one row: none."""
        from xrobot.arm.matrix import pair_label

        return pair_label(row) if "src" in row and "tgt" in row else ""

    def row_variants(self, row: Mapping[str, Any], variants: tuple[Variant, ...]) -> tuple[Variant, ...]:
        """A pair row's calibration is its controller's: under joint control kinematic retargeting
        (the shared-feature baseline runs one command on both robots, which joint control does not
        have), under OSC the shared features (retargeting follows joint-position commands only)."""
        if "src" not in row:
            return variants
        drop = SHARED_FEATURE_LABEL if row.get("controller") == "joint" else RETARGET.label
        return tuple(v for v in variants if v.label != drop)

    def report_sections(self, run) -> list[tuple[str, str]]:
        """The pair tables' matrices and heatmaps (:func:`xrobot.arm.matrix.matrix_sections`)."""
        from xrobot.arm.matrix import matrix_sections

        return matrix_sections(run.cells) if any("src" in c.row for c in run.cells) else []

    def targets(self, row: Mapping[str, Any], count: int) -> list[int]:
        order = (4, 0, 8) if count == 1 else TARGET_TASKS  # one target: the centre
        return list(order[:count])

    def cell_config(self, row, variant: Variant, seed: int, target: int, options: Mapping[str, Any]):
        from xrobot.pipeline.recipes import apply_recipe
        from xrobot.arm.recipes import RECIPES
        from xrobot.arm.transfer import TransferConfig

        given = {**options, **row, **variant.options, "seed": seed, "target_task": target, "progress": False}
        cfg = (apply_recipe(TransferConfig, RECIPES, variant.recipe, given) if variant.recipe
               else TransferConfig(**given))
        return cfg.validate()

    def domain(self, cfg):
        from xrobot.arm.transfer import RobotDomain

        return RobotDomain(cfg)

    def run(self, cfg) -> dict:
        from xrobot.arm.transfer import run_transfer

        return run_transfer(cfg)

    def calibration_variants(self) -> tuple[Variant, ...]:
        """The shared-feature baseline: BC on the grip site's position and the gripper's opening,
        run unchanged on the target robot (:mod:`xrobot.methods.shared_features.modeling_shared_features`)."""
        return (Variant(SHARED_FEATURE_LABEL, {"method": "shared-features"}),)

    def prepare_data(self, configs: list, jobs: int) -> None:
        """Each robot's demos, once, with ``jobs`` collection workers: the most demos and the union
        of the tasks any cell reads of that robot, controller and data directory."""
        from xrobot.arm.collect import CollectConfig, collect, default_demo_path
        from xrobot.arm.envs.tasks import NUM_TASKS
        from xrobot.arm.transfer import target_robot_tasks

        need: dict[tuple, dict] = {}
        for c in configs:
            for robot, tasks in ((c.src, range(NUM_TASKS)), (c.tgt, target_robot_tasks(c))):
                key = (robot, c.controller, c.data_dir)
                entry = need.setdefault(key, {"demos": 0, "tasks": set(), "seed": c.seed})
                entry["demos"] = max(entry["demos"], c.demos)
                entry["tasks"] |= set(tasks)
        for (robot, controller, data_dir), e in need.items():
            out = default_demo_path(robot, controller, data_dir)
            res = collect(CollectConfig(robot=robot, tasks=sorted(e["tasks"]), episodes=e["demos"],
                                        controller=controller, workers=jobs, seed=0, out=str(out), progress=True))
            if res.interrupted:
                raise KeyboardInterrupt



register_family(RobotFamily())

_T7 = (Variant("ours", {"method": "ours"}), Variant("ours-s lam=0", {"method": "ours-s", "lam": 0.0}),
       Variant("ours-s lam=0.5", {"method": "ours-s", "lam": 0.5}), Variant("gama", {"method": "gama"}))
_PAPER_T7 = {("", "ours"): (0.00, 0.00), ("", "ours-s lam=0"): (0.61, 0.33), ("", "ours-s lam=0.5"): (0.86, 0.22),
             ("", "gama"): (0.18, None)}
_OURS_S = Variant("ours-s", {"method": "ours-s"})
_MINIMAX = {"method": "ours-s", "lam": 0.5, "adv_form": "minimax"}
#: The joint table's column of the joint ``default`` recipe (:mod:`xrobot.arm.recipes`), and its options.
_JOINT_DEFAULT = "ours-s mmd + cube relative"
_JOINT_DEFAULT_OPTIONS = {"method": "ours-s", "align_loss": "mmd", "cube_state": "relative"}

for _table in (
    Table("table7", "robot", "Table 7: Sawyer -> UR5e zero-shot success", _T7 + (Variant("default recipe", recipe="default"),),
          paper=_PAPER_T7, calibration=True),
    Table("lambda", "robot", "Table 3 on the robot: ours-s against lambda",
          tuple(Variant(f"lam={lam:g}", {"method": "ours-s", "lam": lam}) for lam in (0.0, 0.1, 0.5, 2.0, 10.0))),
    Table("bc", "robot", "Table 4 on the robot: alignment without BC",
          (_OURS_S, Variant("ours-s no BC", {"method": "ours-s", "use_bc": False}))),
    Table("task-conditioning", "robot", "Table 5 on the robot: the discriminator without the task id",
          (_OURS_S, Variant("ours-s w/o task", {"method": "ours-s", "task_conditioned_disc": False}),
           Variant("gama", {"method": "gama"}), Variant("gama w/o task", {"method": "gama", "task_conditioned_disc": False}))),
    Table("proxy-tasks", "robot", "Fig. 9-10 on the robot: fewer proxy tasks (mid-edge targets excluded)",
          (_OURS_S, Variant("ours-s 4 proxies", {"method": "ours-s", "proxy_tasks_used": [1, 3, 5, 7]}),
           Variant("ours-s 2 proxies", {"method": "ours-s", "proxy_tasks_used": [1, 7]}))),
    Table("demos", "robot", "Fig. 11 on the robot: fewer demonstrations",
          tuple(Variant(f"ours-s {n} demos", {"method": "ours-s", "demos": n}) for n in (600, 300, 100))),
    Table("mmd", "robot", "MMD in place of the discriminator (beyond the paper)",
          (_OURS_S, Variant("ours-s mmd", {"method": "ours-s", "align_loss": "mmd"}), Variant("ours", {"method": "ours"}),
           Variant("ours mmd", {"method": "ours", "align_loss": "mmd"}))),
    Table("anchors", "robot", "The additions beyond the paper, each on top of the one before",
          (Variant("ours-s", {"method": "ours-s"}),
           Variant("+ R1 penalty", {"method": "ours-s", "disc_grad_penalty": 1.0}),
           Variant("+ state anchor", {"method": "ours-s", "disc_grad_penalty": 1.0, "anchor_weight": 1.0}),
           Variant("+ action anchor", {"method": "ours-s", "disc_grad_penalty": 1.0, "anchor_weight": 1.0,
                                       "action_anchor_weight": 1.0}),
           Variant("ours, both anchors, lam=0", {"method": "ours", "lam": 0.0, "anchor_weight": 1.0,
                                                 "action_anchor_weight": 1.0}))),
    Table("paper-readings", "robot", "The paper's objective, read four ways: ours-s lambda 0.5, no addition of this "
          "package's, one reading changed at a time from eq. (2)'s minimax form",
          (Variant("confusion (package default)", {"method": "ours-s", "adv_form": "confusion"}),
           Variant("minimax (eq. 2)", _MINIMAX),
           Variant("probability (App. A)", {"method": "ours-s", "adv_form": "probability"}),
           Variant("minimax + tanh latents", {**_MINIMAX, "tanh_latents": True}),
           Variant("minimax + BC summed over actions", {**_MINIMAX, "bc_reduction": "sum"}),
           Variant("minimax + R1 penalty (not in the paper)", {**_MINIMAX, "disc_grad_penalty": 1.0}),
           Variant("ours-s lam=0 (no adversarial term)", {"method": "ours-s", "lam": 0.0}))),
    Table("joint", "robot", "Table 7's layout under joint-position control: no command the robots share "
          "(Sawyer 8-D, UR5e 7-D joint deltas); ours-s mmd + cube relative, 300 demos is the default recipe there",
          (Variant("ours-s lam=0", {"method": "ours-s", "lam": 0.0}), Variant("ours-s lam=0.5", {"method": "ours-s", "lam": 0.5}),
           Variant("ours-s mmd", {"method": "ours-s", "align_loss": "mmd"}),
           Variant(_JOINT_DEFAULT, _JOINT_DEFAULT_OPTIONS),
           Variant(f"{_JOINT_DEFAULT}, 100 adaptation epochs", {**_JOINT_DEFAULT_OPTIONS, "adapt_epochs": 100},
                   align_from=_JOINT_DEFAULT),
           Variant(f"{_JOINT_DEFAULT}, lr 3e-4", {**_JOINT_DEFAULT_OPTIONS, "lr": 3e-4}),
           Variant(f"{_JOINT_DEFAULT}, adaptation on a cosine schedule", {**_JOINT_DEFAULT_OPTIONS,
                   "lr_schedule": "cosine"}, align_from=_JOINT_DEFAULT),
           # three times the demos in the alignment steps of 100 (8 epochs of 2210 steps, against 25 of 737)
           Variant(f"{_JOINT_DEFAULT}, 300 demos", {**_JOINT_DEFAULT_OPTIONS, "demos": 300, "align_epochs": 8}),
           Variant("target oracle (mmd + cube relative)",
                   {"method": "target-oracle", "align_loss": "mmd", "cube_state": "relative"}),
           RETARGET,
           Variant("gama", {"method": "gama"}),
           Variant("ours-s lam=0 + state and motion anchors", {"method": "ours-s", "lam": 0.0, "anchor_weight": 1.0,
                                                                "motion_anchor_weight": 1.0}),
           Variant("ours-s lam=0 + source target task in alignment", {"method": "ours-s", "lam": 0.0,
                                                                       "align_on_source_target": True})),
          rows=({"controller": "joint"},)),
    Table("robots", "robot", "Any arm to any other: the default recipe's zero-shot success per ordered pair "
          "(source down, target across; the diagonal the source's own success), beside the calibration: "
          "the shared features under OSC, kinematic retargeting under joint; --controller osc|joint picks one matrix",
          (Variant("default recipe", recipe="default"), RETARGET), rows=pair_rows(), calibration=True),
    Table("recipes", "robot", "The recipes: the package's default against the paper's method",
          (Variant("default recipe", recipe="default"), Variant("paper recipe", recipe="paper")), calibration=True),
):
    register_table(_table)

