"""A tiny real transfer end to end (collect -> align -> adapt -> evaluate with video -> report),
re-evaluation from the run directory, interruption, and bad input."""

import json
from pathlib import Path

import pytest

from frozen import check_frozen
from xrobot.errors import XRobotError
from xrobot.arm.transfer import RunDir, TransferConfig, evaluate_run, run_transfer

pytestmark = pytest.mark.sim

TINY = dict(demos=2, align_epochs=2, adapt_epochs=2, max_steps_per_epoch=5, episodes=2, video=1,
            progress=False, device="cpu")


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("transfer")
    cfg = TransferConfig(src="Sawyer", tgt="UR5e", target_task=4, method="ours-s", seed=1,
                         data_dir=str(root / "data"), out=str(root / "run"), **TINY)
    metrics = run_transfer(cfg)
    return cfg, metrics


def test_run_directory_is_complete(tiny_run):
    cfg, metrics = tiny_run
    run = RunDir(cfg.out)
    assert run.read_status()["state"] == "complete"
    for path in (run.config, run.checkpoint, run.metrics, run.report):
        assert path.exists(), path
    saved = json.loads(run.metrics.read_text())
    ev = saved["evaluation"]
    assert ev["num_episodes"] == 2 and 0.0 <= saved["success_rate"] <= 1.0
    assert len(saved["phases"]["align"]["history"]["bc_loss"]) == 2
    assert {"data", "align", "adapt", "evaluate"} <= set(saved["phases"])
    videos = [e["video"] for e in ev["episodes"] if e["video"]]
    assert len(videos) == 1 and videos[0].endswith(".mp4")
    # every episode says how far it got; the counts add up and show in the report
    assert sum(ev["outcomes"].values()) == ev["num_episodes"]
    assert all(ev["outcomes"][e["outcome"]] >= 1 for e in ev["episodes"])
    html = run.report.read_text()
    assert "<video" in html and "<svg" in html and "zero-shot success rate" in html
    assert "zero-shot outcomes" in html


def test_frozen_behaviour_of_the_tiny_run(tiny_run):
    """The same command and seed compute the same checkpoint and metrics, bit for bit, as recorded."""
    cfg, _ = tiny_run
    check_frozen("robot ours-s", cfg.out)


@pytest.mark.parametrize("recipe", ["default", "paper"])
def test_a_recipe_runs_end_to_end_and_says_what_it_took(tiny_run, tmp_path, recipe):
    """A recipe's values under the tiny budget: the resolved config, the record of which recipe
    values were overridden, and the report's recipe row."""
    cfg, _ = tiny_run
    run_cfg = TransferConfig.from_recipe(recipe, data_dir=cfg.data_dir, out=str(tmp_path / recipe),
                                         **{**TINY, "episodes": 1, "video": 0})
    metrics = run_transfer(run_cfg)
    saved = json.loads(RunDir(run_cfg.out).config.read_text())
    want = {"default": {"method": "ours", "lam": 0.0, "anchor_weight": 1.0, "action_anchor_weight": 1.0},
            "paper": {"method": "ours-s", "lam": 0.5, "adv_form": "probability", "anchor_weight": 0.0}}[recipe]
    assert {k: saved["transfer"][k] for k in want} == want and saved["transfer"]["recipe"] == recipe
    assert saved["align"]["method"] == want["method"] and saved["align"]["lam"] == want["lam"]
    overridden = {"default": ["align_epochs", "demos"], "paper": ["adapt_epochs", "align_epochs", "demos"]}
    assert saved["transfer"]["recipe_overrides"] == overridden[recipe]  # the tiny budget replaced them
    assert "history" in metrics["phases"]["align"]
    assert f"<th>recipe</th><td>{recipe} (overridden: " in RunDir(run_cfg.out).report.read_text()


def test_target_robot_never_gets_target_task_demos(tiny_run):
    from xrobot.data.hdf5 import DemoFile

    cfg, _ = tiny_run
    with DemoFile(f"{cfg.data_dir}/UR5e_osc.hdf5") as f:
        assert 4 not in f.count_by_task() and len(f.count_by_task()) == 8
    with DemoFile(f"{cfg.data_dir}/Sawyer_osc.hdf5") as f:
        assert f.count_by_task() == {k: 2 for k in range(9)}


def test_align_from_reuses_the_alignment_and_reproduces_the_run(tiny_run, tmp_path):
    """Adapting the saved alignment again, with the run's own options, gives its checkpoint
    bit for bit: aligned.pt is the model exactly as alignment left it."""
    import torch

    cfg, metrics = tiny_run
    again = TransferConfig(**{**cfg.__dict__, "out": str(tmp_path / "again"), "align_from": cfg.out,
                              "episodes": 1, "video": 0})
    m = run_transfer(again)
    first = torch.load(RunDir(cfg.out).checkpoint, weights_only=True)["model_state"]
    second = torch.load(RunDir(again.out).checkpoint, weights_only=True)["model_state"]
    assert first.keys() == second.keys() and all(torch.equal(first[k], second[k]) for k in first)
    align = m["phases"]["align"]
    assert align["seconds"] == 0.0 and align["reused_from"] == cfg.out and align["config"]["lam"] == cfg.lam
    assert align["history"] == json.loads(RunDir(cfg.out).metrics.read_text())["phases"]["align"]["history"]
    assert "reused from" in RunDir(again.out).report.read_text()
    assert not RunDir(again.out).aligned.exists()  # nothing new was aligned


def test_align_from_refuses_what_the_alignment_cannot_serve(tiny_run, tmp_path):
    cfg, _ = tiny_run
    base = {**cfg.__dict__, "out": str(tmp_path / "x")}
    for change, needle in (({"target_task": 3}, r"aligned on tasks \[0, 1, 2, 3, 5, 6, 7, 8\], target task 3 "
                                                r"among them.*valid target tasks: \[4\]"),
                           ({"method": "ours"}, r"aligned with method 'ours-s', this run has 'ours'"),
                           ({"method": "gama"}, r"--align-from .* is not an option of method 'gama'"),
                           ({"proxy_tasks_used": [0, 1]}, r"--proxy-tasks \[0, 1\]: the alignment"),
                           ({"align_from": str(tmp_path / "none")}, r"neither a run directory holding aligned.pt")):
        with pytest.raises(XRobotError, match=needle):
            TransferConfig(**{**base, "align_from": cfg.out, **change}).validate()
    assert not (tmp_path / "x").exists()


def test_the_source_target_task_joins_the_alignment_of_the_source_robot_only(tiny_run, tmp_path):
    """--align-on-source-target: the source robot's target-task demos are in the alignment's data
    (the target robot's are not: it has none), the alignment records it, and --align-from reuses
    that alignment for its own target task and flag only."""
    cfg, metrics = tiny_run
    base = {**cfg.__dict__, "lam": 0.0, "episodes": 1, "video": 0}
    with pytest.raises(XRobotError, match=r"--align-on-source-target needs --lam 0, got --lam 0.5"):
        TransferConfig(**{**base, "lam": 0.5, "align_on_source_target": True, "out": str(tmp_path / "x")}).validate()
    run_cfg = TransferConfig(**{**base, "align_on_source_target": True, "out": str(tmp_path / "cotrained")})
    m = run_transfer(run_cfg)
    plain, joined = metrics["phases"]["data"]["samples"], m["phases"]["data"]["samples"]
    assert joined["src_proxy"] == plain["src_proxy"] + plain["src_target"]
    assert joined["tgt_proxy"] == plain["tgt_proxy"] and joined["src_target"] == plain["src_target"]
    from xrobot.methods.latent import check_alignment

    _, meta = check_alignment(run_cfg.out, {})
    assert meta["source_tasks"] == list(range(9)) and meta["proxy_tasks"] == [0, 1, 2, 3, 5, 6, 7, 8]
    again = TransferConfig(**{**base, "align_on_source_target": True, "align_from": run_cfg.out,
                              "out": str(tmp_path / "again")}).validate()
    assert again.source_alignment_tasks == list(range(9))
    for change, needle in (({"align_on_source_target": False}, r"aligned on the source robot's demos of target task 4"),
                           ({"align_from": cfg.out}, r"did not align on the target task")):
        with pytest.raises(XRobotError, match=needle):
            TransferConfig(**{**base, "align_on_source_target": True, "align_from": run_cfg.out,
                              "out": str(tmp_path / "y"), **change}).validate()


def test_evaluate_from_run_directory_alone(tiny_run, tmp_path):
    import shutil

    cfg, _ = tiny_run
    moved = tmp_path / "moved_run"
    shutil.copytree(cfg.out, moved)
    res = evaluate_run(moved, robot="Sawyer", task=0, episodes=1, video=0, progress=False)
    assert res.robot == "Sawyer" and res.task_id == 0 and len(res.episodes) == 1
    assert (moved / "evaluations" / "Sawyer_task0_seed0.json").exists()
    with pytest.raises(XRobotError, match="valid choices: Sawyer, UR5e"):
        evaluate_run(moved, robot="Panda", episodes=1)


def test_diagnose_from_run_directory(tiny_run, capsys):
    from xrobot.cli import main
    from xrobot.arm.diagnose import DIAGNOSIS_FILE, diagnose_run

    cfg, _ = tiny_run
    diag = diagnose_run(cfg.out, steps=20)
    belief = diag["gripper_belief_cm"]
    # the target robot has no target-task demos (zero-shot): its proxy tasks only
    assert sorted(belief["UR5e"]) == ["0", "1", "2", "3", "5", "6", "7", "8"]
    assert diag["action_error"]["UR5e"]["all"]["states"] == 0
    assert diag["action_error"]["Sawyer"]["all"]["states"] > 0
    assert json.loads((RunDir(cfg.out).path / DIAGNOSIS_FILE).read_text())["target_task"] == 4
    assert main(["diagnose", cfg.out, "--steps", "20"]) == 0
    out = capsys.readouterr().out
    assert f"| {cfg.out} | " in out and "target belief bias" in out
    with pytest.raises(XRobotError, match="does not exist; collect it with `xrobot collect --robot Sawyer`"):
        diagnose_run(cfg.out, data_dir=str(RunDir(cfg.out).path / "nowhere"), write=False)


def test_diagnose_refuses_swapped_demo_files_and_a_single_source_demo(tiny_run, tmp_path):
    import shutil

    from xrobot.arm.diagnose import diagnose_run

    cfg, _ = tiny_run
    swapped = tmp_path / "swapped"
    swapped.mkdir()
    shutil.copy(f"{cfg.data_dir}/UR5e_osc.hdf5", swapped / "Sawyer_osc.hdf5")
    shutil.copy(f"{cfg.data_dir}/Sawyer_osc.hdf5", swapped / "UR5e_osc.hdf5")
    with pytest.raises(XRobotError, match=r"holds UR5e / osc demos, not Sawyer / osc \(the run's source\)"):
        diagnose_run(cfg.out, data_dir=str(swapped), write=False)
    with pytest.raises(XRobotError, match=r"--seed must be >= 0, got -1"):
        diagnose_run(cfg.out, seed=-1, write=False)


def test_interrupted_run_says_so(tmp_path, monkeypatch, tiny_run):
    import xrobot.methods.latent as align_pkg

    cfg, _ = tiny_run

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(align_pkg, "align", boom)
    run_cfg = TransferConfig(src="Sawyer", tgt="UR5e", data_dir=cfg.data_dir, out=str(tmp_path / "r"), **TINY)
    with pytest.raises(KeyboardInterrupt):
        run_transfer(run_cfg)
    run = RunDir(run_cfg.out)
    assert run.read_status()["state"] == "interrupted"
    assert json.loads(run.metrics.read_text())["incomplete"] is True
    with pytest.raises(XRobotError, match="no checkpoint.pt .*interrupted"):
        evaluate_run(run.path)


@pytest.mark.parametrize("phase, epoch", [("align", 1), ("adapt", 1)])
def test_rerunning_an_interrupted_run_resumes_it(tmp_path, monkeypatch, tiny_run, training_progress,
                                                 phase, epoch):
    """Ctrl-C in alignment (continued from align_state.pt) or after it (from aligned.pt): the same
    command again finishes the run with the uninterrupted run's checkpoint, aligning no epoch twice."""
    import torch

    import xrobot.pipeline.run as pipeline_run
    from xrobot.methods.latent import ALIGN_STATE_FILE

    cfg, _ = tiny_run
    again = TransferConfig(**{**cfg.__dict__, "out": str(tmp_path / "r"), "episodes": 1, "video": 0})

    monkeypatch.setattr(pipeline_run, "epoch_progress", training_progress.interrupt_after(phase, epoch))
    with pytest.raises(KeyboardInterrupt):
        run_transfer(again)
    run = RunDir(again.out)
    assert run.read_status()["state"] == "interrupted"
    assert (run.path / ALIGN_STATE_FILE).exists() == (phase == "align")
    before = run.config.read_text()
    with pytest.raises(XRobotError, match=r"other options \(lam: .*now 2.0"):
        run_transfer(TransferConfig(**{**again.__dict__, "lam": 2.0}))
    assert run.config.read_text() == before  # refused before anything was overwritten

    monkeypatch.setattr(pipeline_run, "epoch_progress", training_progress.record)
    m = run_transfer(again)
    assert [e for d, e in training_progress.seen if d == "align"] == ([2] if phase == "align" else [])
    assert m["phases"]["align"].get("resumed", False) == (phase == "adapt")
    align_phase = m["phases"]["align"]  # the whole alignment's cost, earlier process included
    assert align_phase.get("resumed_after_epoch") == (epoch if phase == "align" else None)
    assert align_phase["seconds"] >= sum(align_phase["history"]["wall_s"])
    assert run.read_status()["state"] == "complete" and not (run.path / ALIGN_STATE_FILE).exists()
    first = torch.load(RunDir(cfg.out).checkpoint, weights_only=True)["model_state"]
    second = torch.load(run.checkpoint, weights_only=True)["model_state"]
    assert all(torch.equal(first[k], second[k]) for k in first)


@pytest.mark.parametrize("kwargs,match", [
    ({"src": "UR5e", "tgt": "UR5e"}, "both 'UR5e'"),
    ({"method": "magic"}, "unknown method 'magic'; valid choices: ours, ours-s, gama, shared-features"),
    ({"target_task": 9}, "task id 9 out of range"),
    ({"tgt": "R2D2"}, "unknown robot 'R2D2'"),
    ({"lam": -1.0}, "--lam must be >= 0"),
    ({"align_loss": "kl"}, "unknown align_loss 'kl'; valid choices: adversarial, mmd"),
    ({"cube_state": "xyz"}, "unknown cube-state 'xyz'; valid choices: none, relative, full"),
    ({"proxy_tasks_used": "3,4", "target_task": 4}, "subset of the tasks other than the target task 4"),
    ({"anchor_weight": -1.0}, "--anchor-weight must be >= 0, got -1.0"),
    ({"anchor_weight": 1.0, "method": "gama"}, r"--anchor-weight \(anchor_weight=1.0\) is not an option of method "
                                               r"'gama'; its options: --adapt-epochs, "),
    ({"action_anchor_weight": -2.0}, "--action-anchor-weight must be >= 0, got -2.0"),
    ({"action_anchor_weight": 1.0, "method": "gama"}, "--action-anchor-weight .* not an option of method 'gama'"),
    ({"align_loss": "mmd", "method": "gama"}, "--align-loss .* not an option of method 'gama'"),
    ({"use_bc": False, "method": "gama"}, "--no-bc .* not an option of method 'gama'"),
    ({"disc_grad_penalty": 1.0, "method": "gama"}, "--disc-grad-penalty .* not an option of method 'gama'"),
    ({"action_anchor_weight": 1.0, "controller": "joint"}, "needs one command for both robots: --controller osc .* "
                                                           "got --controller joint"),
    ({"motion_anchor_weight": -1.0}, "--motion-anchor-weight must be >= 0, got -1.0"),
    ({"motion_anchor_weight": 1.0, "action_anchor_weight": 1.0}, "--action-anchor-weight 1.0 and --motion-anchor-weight "
                                                                 "1.0: both anchor the latent action; give one of them"),
    ({"motion_anchor_weight": 1.0, "method": "gama"}, "--motion-anchor-weight .* not an option of method 'gama'"),
    ({"method": "shared-features", "controller": "joint"}, "--method shared-features runs one command on both "
                                                           "robots: --controller osc, got --controller joint"),
    ({"method": "shared-features", "lam": 0.0}, r"--lam \(lam=0.0\) is not an option of method 'shared-features'"),
])
def test_bad_input(kwargs, match, tmp_path):
    with pytest.raises(XRobotError, match=match):
        run_transfer(TransferConfig(out=str(tmp_path / "r"), **{**TINY, **kwargs}))


def test_demo_file_of_other_controller_is_refused(tiny_run, tmp_path):
    import shutil

    cfg, _ = tiny_run
    data = tmp_path / "data"
    data.mkdir()
    # a joint-controller file under the osc name: caught before any training
    shutil.copy(f"{cfg.data_dir}/Sawyer_osc.hdf5", data / "Sawyer_osc.hdf5")
    import h5py

    with h5py.File(data / "Sawyer_osc.hdf5", "a") as f:
        f["data"].attrs["controller"] = "joint"
    with pytest.raises(XRobotError, match="holds 'joint' demos, not 'osc'"):
        run_transfer(TransferConfig(data_dir=str(data), out=str(tmp_path / "r"), **TINY))


@pytest.mark.parametrize("kwargs", [{"method": "gama", "source_episodes": 1},
                                    {"align_loss": "mmd", "use_bc": False, "proxy_tasks_used": [0, 8],
                                     "anchor_weight": 1.0, "action_anchor_weight": 1.0}])
def test_baseline_and_ablation_runs(tiny_run, tmp_path, kwargs):
    """GAMA and the MMD / no-BC / fewer-proxy-task / both-anchors variants write the same run directory."""
    cfg, _ = tiny_run
    run_cfg = TransferConfig(data_dir=cfg.data_dir, out=str(tmp_path / "r"), **{**TINY, "video": 0, "episodes": 1},
                             **kwargs)
    metrics = run_transfer(run_cfg)
    run = RunDir(run_cfg.out)
    assert run.read_status()["state"] == "complete" and run.report.exists()
    assert metrics["evaluation"]["num_episodes"] == 1
    assert metrics["phases"]["align"]["history"]["samples_per_s"]
    if "proxy_tasks_used" in kwargs:
        assert metrics["phases"]["data"]["samples"]["tgt_proxy"] < 2 * 3 * 150
    if kwargs.get("anchor_weight"):  # both robots' gripper positions pulled into z[:, :3]
        assert len(metrics["phases"]["align"]["history"]["anchor_loss"]) == TINY["align_epochs"]
    if kwargs.get("action_anchor_weight"):  # both robots' commands pulled into a_z[:, :4], both phases
        assert len(metrics["phases"]["align"]["history"]["action_anchor_loss"]) == TINY["align_epochs"]
        assert len(metrics["phases"]["adapt"]["history"]["action_anchor_loss"]) == TINY["adapt_epochs"]
        assert all(f"{phase}: {name} loss" in run.report.read_text()
                   for phase, name in (("alignment", "gripper-position anchor"), ("alignment", "action anchor"),
                                       ("adaptation", "action anchor")))
    if kwargs.get("source_episodes"):  # the reference evaluation on the source robot
        assert metrics["source_evaluation"]["robot"] == "Sawyer"
        assert metrics["source_evaluation"]["num_episodes"] == 1
        assert "success on the source robot (Sawyer)" in run.report.read_text()
    check_frozen("robot " + kwargs.get("method", "ours-s") + " " + kwargs.get("align_loss", "adversarial"), run.path)
    res = evaluate_run(run.path, robot="UR5e", episodes=1, video=0, progress=False)
    assert len(res.episodes) == 1
    if kwargs.get("method") == "gama":
        from xrobot.arm.diagnose import diagnose_run

        with pytest.raises(XRobotError, match="GAMA run: it has no shared latent space.*valid methods: ours, ours-s"):
            diagnose_run(run.path)


def test_shared_feature_baseline_runs_end_to_end(tiny_run, tmp_path):
    """The calibration baseline: BC on the grip site and the opening, trained on the Sawyer's
    target-task demos for the method's two phases' epochs, evaluated on both robots from its
    self-contained checkpoint."""
    from xrobot.methods import checkpoint_kind, policy_from_run

    cfg, _ = tiny_run
    run_cfg = TransferConfig(data_dir=cfg.data_dir, out=str(tmp_path / "r"), method="shared-features",
                             **{**TINY, "video": 0, "episodes": 1, "source_episodes": 1})
    metrics = run_transfer(run_cfg)
    run = RunDir(run_cfg.out)
    assert run.read_status()["state"] == "complete" and run.report.exists()
    assert checkpoint_kind(run.checkpoint) == "xrobot.baselines.shared_features"
    assert len(metrics["phases"]["bc"]["history"]["bc_loss"]) == TINY["align_epochs"] + TINY["adapt_epochs"]
    assert "align" not in metrics["phases"]
    assert metrics["evaluation"]["num_episodes"] == 1 and metrics["source_evaluation"]["robot"] == "Sawyer"
    policy = policy_from_run(run.path)
    assert policy.meta["domains"] == {"Sawyer": 0, "UR5e": 1}
    again = evaluate_run(run.path, episodes=1, video=0, progress=False, write=False)
    assert [e["success"] for e in again.to_dict()["episodes"]] == [e["success"] for e in metrics["evaluation"]["episodes"]]


def test_joint_control_transfers_end_to_end_across_action_sizes(tmp_path):
    """Under joint-position control the robots share no command (Sawyer 8-D, UR5e 7-D actions):
    collect, align with the state anchor and the grip-site motion anchor on states that carry the
    cube relative to the grip site, adapt, evaluate with video, and a checkpoint that acts as the
    in-memory policy did, on both robots."""
    import numpy as np

    from xrobot.arm.envs.layout import StateLayout
    from xrobot.methods import policy_from_run

    cfg = TransferConfig(controller="joint", method="ours-s", anchor_weight=1.0, motion_anchor_weight=1.0, seed=2,
                         cube_state="relative",
                         data_dir=str(tmp_path / "data"), out=str(tmp_path / "run"), **{**TINY, "source_episodes": 1})
    metrics = run_transfer(cfg)
    run = RunDir(cfg.out)
    assert run.read_status()["state"] == "complete" and list(run.videos.glob("*.mp4"))
    policy = policy_from_run(run.path)
    assert policy.action_dims == [8, 7] and policy.meta["controller"] == "joint"
    assert metrics["evaluation"]["num_episodes"] == TINY["episodes"] and metrics["source_evaluation"]["robot"] == "Sawyer"
    history = {phase: metrics["phases"][phase]["history"] for phase in ("align", "adapt")}
    assert len(history["align"]["anchor_loss"]) == TINY["align_epochs"]
    assert len(history["align"]["action_anchor_loss"]) == TINY["align_epochs"]  # the motion, both phases
    assert len(history["adapt"]["action_anchor_loss"]) == TINY["adapt_epochs"]
    again = evaluate_run(run.path, episodes=TINY["episodes"], video=0, progress=False, write=False)
    assert [e["success"] for e in again.to_dict()["episodes"]] == [e["success"] for e in metrics["evaluation"]["episodes"]]
    for robot in ("Sawyer", "UR5e"):
        layout = StateLayout.from_json(policy.meta["state_layouts"][robot])
        assert layout.keys[-1] == "gripper_to_cube_pos" and layout.sizes[-1] == 3
    for domain, dim in ((0, 32 + 3), (1, 37 + 3)):
        action = policy.act(np.zeros(dim, np.float32), domain=domain, task=4)
        assert action.shape == (policy.action_dims[domain],) and np.all(np.abs(action) <= 1)


def test_motion_anchor_targets_are_grip_site_motion_on_one_scale_and_the_gripper_closing():
    """The targets of --motion-anchor-weight: each step's grip-site displacement, standardised by
    one map pooled over both robots' arrays (so equal motions get equal targets), then +1 where
    the gripper command closes and -1 where it opens or holds (0)."""
    import numpy as np

    from xrobot.data.dataset import DemoArrays
    from xrobot.arm.envs.layout import ANCHOR_KEY, StateLayout
    from xrobot.arm.transfer import _shared_motion

    rng = np.random.default_rng(0)

    def arrays(joints: int, n: int, robot: str) -> DemoArrays:
        layout = StateLayout(("robot0_joint_pos_cos", ANCHOR_KEY), (joints, 3))
        states = rng.normal(size=(n, joints + 3)).astype(np.float32)
        next_states = states.copy()
        next_states[:, joints:] += rng.normal(0.0, 0.01, size=(n, 3)).astype(np.float32)
        actions = rng.uniform(-1, 1, size=(n, joints + 1)).astype(np.float32)
        actions[:3, -1] = (0.0, 0.5, -0.5)
        return DemoArrays(states, actions, np.zeros(n, np.int64), next_states, np.array([0]), layout, robot, "joint")

    sawyer, ur5e = arrays(7, 50, "Sawyer"), arrays(6, 30, "UR5e")
    motion = _shared_motion(sawyer, ur5e)
    moved = lambda a: (a.next_states - a.states)[:, -3:].astype(np.float64)
    pooled = np.concatenate([moved(sawyer), moved(ur5e)])
    for a in (sawyer, ur5e):
        targets = motion(a)
        assert targets.shape == (len(a), 4) and targets.dtype == np.float32
        np.testing.assert_allclose(targets[:, :3], (moved(a) - pooled.mean(0)) / pooled.std(0), rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(targets[:, 3], np.where(a.actions[:, -1] > 0, 1.0, -1.0))
        assert list(targets[:3, 3]) == [-1.0, 1.0, -1.0]
    both = np.concatenate([motion(sawyer), motion(ur5e)])[:, :3]
    np.testing.assert_allclose(both.mean(0), 0.0, atol=1e-5)
    np.testing.assert_allclose(both.std(0), 1.0, atol=1e-5)


def test_a_run_made_before_an_option_existed_is_the_same_run(tiny_run, tmp_path):
    """A complete run whose config.json predates an option (its field missing) took that option's
    default then: it stays complete for the same command, not a run 'made with other options'."""
    import shutil

    from xrobot.pipeline import run_state
    from xrobot.arm.transfer import RobotDomain

    cfg, _ = tiny_run
    old = tmp_path / "old"
    shutil.copytree(cfg.out, old)
    saved = json.loads((old / "config.json").read_text())
    for section in ("transfer", "align"):
        for field in ("bc_reduction", "tanh_latents"):
            saved[section].pop(field, None)
    (old / "config.json").write_text(json.dumps(saved))
    same = TransferConfig(**{**{f: getattr(cfg, f) for f in cfg.__dataclass_fields__}, "out": str(old)}).validate()
    assert run_state(same, RobotDomain(same)) == "complete"


def test_a_third_pair_transfers_with_its_own_layouts_and_reevaluates_from_its_checkpoint(tmp_path):
    """Panda -> IIWA under OSC (neither robot is Sawyer or UR5e): each robot's own state layout
    (7 joints, Panda's 2-joint gripper, IIWA's 6-joint Robotiq 140) lands in the checkpoint, the
    loaded policy acts in each robot's sizes, and re-evaluating the run directory reproduces the run."""
    import numpy as np

    from xrobot.arm.envs.layout import StateLayout
    from xrobot.methods import policy_from_run

    cfg = TransferConfig(src="Panda", tgt="IIWA", method="ours-s", seed=1, data_dir=str(tmp_path / "data"),
                         out=str(tmp_path / "run"), **{**TINY, "video": 0, "source_episodes": 1})
    metrics = run_transfer(cfg)
    policy = policy_from_run(RunDir(cfg.out).path)
    layouts = {r: StateLayout.from_json(policy.meta["state_layouts"][r]) for r in ("Panda", "IIWA")}
    sizes = {r: dict(zip(lay.keys, lay.sizes)) for r, lay in layouts.items()}
    assert sizes["Panda"]["robot0_joint_pos_cos"] == sizes["IIWA"]["robot0_joint_pos_cos"] == 7
    assert (sizes["Panda"]["robot0_gripper_qpos"], sizes["IIWA"]["robot0_gripper_qpos"]) == (2, 6)
    assert policy.meta["domains"] == {"Panda": 0, "IIWA": 1} and policy.action_dims == [4, 4]
    assert metrics["source_evaluation"]["robot"] == "Panda" and metrics["evaluation"]["robot"] == "IIWA"
    for robot, domain in policy.meta["domains"].items():
        action = policy.act(np.zeros(layouts[robot].dim, np.float32), domain=domain, task=4)
        assert action.shape == (4,) and np.all(np.abs(action) <= 1)
    again = evaluate_run(cfg.out, episodes=TINY["episodes"], video=0, progress=False, write=False)
    assert [e["success"] for e in again.to_dict()["episodes"]] == [e["success"] for e in metrics["evaluation"]["episodes"]]


def test_target_oracle_trains_on_the_target_robots_own_target_demos(tiny_run, tmp_path):
    """The target oracle (a calibration row): the target robot's target-task demos are collected,
    join its proxy tasks in the alignment's BC, and are what the common policy adapts on; the
    checkpoint is the ours-s model; a domain without those demos refuses it before writing."""
    from xrobot.data.hdf5 import DemoFile
    from xrobot.methods import policy_from_run

    cfg, _ = tiny_run
    run_cfg = TransferConfig(method="target-oracle", data_dir=cfg.data_dir, out=str(tmp_path / "oracle"),
                             **{**TINY, "episodes": 1, "video": 0})
    metrics = run_transfer(run_cfg)
    with DemoFile(Path(cfg.data_dir) / "UR5e_osc.hdf5") as f:
        assert f.count_by_task()[4] == TINY["demos"]  # collected for the oracle alone
    samples = metrics["phases"]["data"]["samples"]
    assert samples["tgt_target"] > 0
    assert policy_from_run(run_cfg.out).config.method == "ours-s"
    assert RunDir(run_cfg.out).read_status()["state"] == "complete"
    with pytest.raises(XRobotError, match="--align-from"):
        TransferConfig(method="target-oracle", align_from=str(tmp_path / "oracle"), data_dir=cfg.data_dir,
                       out=str(tmp_path / "again"), **TINY).validate()
