"""maze.transfer and maze.cli: a tiny end-to-end transfer writes a complete run directory."""

from __future__ import annotations

import json

import numpy as np
import pytest

from maze.cli import main as maze_main
from maze.diagnostics import action_transfer, diagnose_maze_run
from maze.evaluate import evaluate_maze_run
from maze.transfer import MazeTransferConfig, run_maze_transfer
from frozen import check_frozen
from xrobot.errors import XRobotError


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("maze")
    cfg = MazeTransferConfig(setting="OA", maze="umaze", method="ours-s", target_goal="3,1", demos=2,
                             seed=1, episodes=2, source_episodes=1, video=1, out=str(root / "run"),
                             data_dir=str(root / "data"), device="cpu", align_epochs=1, adapt_epochs=1,
                             max_steps_per_epoch=2, compare_no_adv=True, score_steps=20, embedding="pca",
                             proxy_check_episodes=2, proxy_check_goals=2, threads=1, progress=False)
    return cfg, run_maze_transfer(cfg)


def test_run_directory_is_complete(tiny_run):
    from xrobot.methods.latent import load_checkpoint

    cfg, metrics = tiny_run
    run = cfg.out
    import pathlib

    run = pathlib.Path(run)
    for name in ("config.json", "status.json", "checkpoint.pt", "metrics.json", "report.html", "latent.svg"):
        assert (run / name).is_file(), name
    assert json.loads((run / "status.json").read_text())["state"] == "complete"
    assert cfg.target_goal == 4 and cfg.proxy_goals == [0, 1, 2, 3, 5, 6]
    m = json.loads((run / "metrics.json").read_text())
    assert m["evaluation"]["num_episodes"] == 2 and 0.0 <= m["success_rate"] <= 1.0
    assert sum(m["evaluation"]["outcomes"].values()) == 2
    assert {e["outcome"] for e in m["evaluation"]["episodes"]} <= set(m["evaluation"]["outcomes"])
    assert set(m["phases"]) >= {"data", "align", "adapt", "evaluate", "align_no_adv", "alignment_score",
                                "latent_picture"}
    assert m["phases"]["data"]["samples"]["tgt_proxy"] > 0
    for key in ("alignment", "alignment_no_adv"):
        assert np.isfinite(m[key]["alignment_mse"]) and m[key]["test_states"] > 0
    videos = list((run / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000
    html = (run / "report.html").read_text()
    assert "Latent space" in html and 'src="latent.svg"' in html and "videos/" in html
    assert "alignment score" in html and "<line" in (run / "latent.svg").read_text()
    assert "zero-shot outcomes" in html and "source outcomes" in html
    # the aligned model, before adaptation, on two proxy goals spread over the six, in both domains
    pc = m["proxy_check"]
    assert "proxy_check" in m["phases"] and pc["goals"] == [0, 6] and pc["episodes"] == 2
    assert set(pc["domains"]) == {"point", "point-swap-neg"}
    for d in pc["domains"].values():
        assert set(d["goals"]) == {"0", "6"} and 0.0 <= d["success_rate"] <= 1.0
        assert all(sum(g["outcomes"].values()) == 2 for g in d["goals"].values())
    assert "aligned model on proxy goals" in html
    # the same check from the run directory alone: the aligned model, on a proxy goal
    again = evaluate_maze_run(run, domain="point", goal=6, episodes=2, seed=cfg.seed, progress=False,
                              aligned=True)
    assert again["model"] == "aligned" and again["outcomes"] == pc["domains"]["point"]["goals"]["6"]["outcomes"]
    assert (run / "evaluations" / f"aligned_point_goal6_seed{cfg.seed}.json").is_file()
    # the checkpoint is self-contained and acts in both domains
    policy = load_checkpoint(run / "checkpoint.pt")
    assert policy.meta["domains"] == {"point": 0, "point-swap-neg": 1} and policy.meta["target_goal"] == 4
    a = policy.act(np.zeros((3, 4), np.float32), domain=1, task=4)
    assert a.shape == (3, 2) and np.abs(a).max() <= 1
    # and re-evaluates from the run directory alone, on either domain
    res = evaluate_maze_run(run, domain="point", episodes=1, progress=False)
    assert res["domain"] == "point" and res["num_episodes"] == 1
    assert (run / "evaluations" / "point_goal4_seed0.json").is_file()


def test_frozen_behaviour_of_the_tiny_run(tiny_run):
    """The same command and seed compute the same checkpoint and metrics, bit for bit, as recorded."""
    cfg, _ = tiny_run
    check_frozen("maze OA ours-s", cfg.out)


def test_target_domain_never_sees_target_goal(tiny_run):
    from xrobot.data.hdf5 import DemoFile

    cfg, _ = tiny_run
    with DemoFile(f"{cfg.data_dir}/umaze_point-swap-neg.hdf5") as f:
        assert 4 not in f.count_by_task()
    with DemoFile(f"{cfg.data_dir}/umaze_point.hdf5") as f:
        assert f.count_by_task()[4] == 2


def test_diagnose_records_and_recomputes_the_action_errors(tiny_run, capsys):
    cfg, metrics = tiny_run
    a = metrics["action_transfer"]
    assert a["states"] > 0 and a["zero_action_mse"] > 0
    again = diagnose_maze_run(cfg.out, write=False)
    assert again == pytest.approx(a)  # from the run directory alone, as recorded during the run
    assert maze_main(["maze", "diagnose", cfg.out]) == 0
    assert "zero-shot" in capsys.readouterr().out
    import pathlib
    assert json.loads((pathlib.Path(cfg.out) / "action_transfer.json").read_text()) == pytest.approx(a)
    assert "action MSE on the target goal" in (pathlib.Path(cfg.out) / "report.html").read_text()


def test_align_from_reproduces_the_run_and_refuses_another_goal(tiny_run, tmp_path):
    import dataclasses

    import torch

    from xrobot.report import RunDir

    cfg, first_metrics = tiny_run
    again = dataclasses.replace(cfg, out=str(tmp_path / "again"), align_from=cfg.out, episodes=1,
                                source_episodes=0, video=0, compare_no_adv=False, picture=False)
    m = run_maze_transfer(again)
    first = torch.load(RunDir(cfg.out).checkpoint, weights_only=True)["model_state"]
    second = torch.load(RunDir(again.out).checkpoint, weights_only=True)["model_state"]
    assert first.keys() == second.keys()
    assert all(torch.equal(first[k], second[k]) for k in first)  # adaptation from the same start
    assert m["phases"]["align"]["reused_from"] == cfg.out and m["phases"]["align"]["seconds"] == 0.0
    assert m["action_transfer"] == first_metrics["action_transfer"]  # the same policy on the same demos
    with pytest.raises(XRobotError, match=r"aligned with proxy_goals \[0, 1, 2, 3, 5, 6\], this run has"):
        dataclasses.replace(again, target_goal=3).validate()
    with pytest.raises(XRobotError, match=r"aligned with method 'ours-s', this run has 'ours'"):
        dataclasses.replace(again, method="ours").validate()


def test_action_transfer_of_an_exactly_transferring_model_is_its_source_error():
    """A model whose target encoder undoes OA's x/y swap and whose target head undoes its negation
    acts in the target exactly as in the source: zero-shot error = source error, no latent gap."""
    import torch

    from maze.settings import get_setting
    from xrobot.methods.latent import AlignConfig, LatentPolicyModel
    from xrobot.core.data import Normalizer

    setting = get_setting("OA")
    rng = np.random.default_rng(0)
    states = rng.normal(size=(64, 4)).astype(np.float32) * [1, 2, 0.5, 0.3] + [2, 1, 0, 0]
    actions = np.tanh(rng.normal(size=(64, 2))).astype(np.float32)
    cfg = AlignConfig(method="ours", hidden=16, latent_dim=8, enc_layers=2, policy_layers=2, dec_layers=2)
    torch.manual_seed(0)
    model = LatentPolicyModel([4, 4], [2, 2], 7, cfg)
    norms = [Normalizer.fit(states), Normalizer.fit(setting.corresponding_target_obs(states))]
    before = action_transfer(model, norms, "OA", states, actions, task=4)
    assert before["latent_action_gap"] > 1e-6  # independent input layers: the domains differ
    perm = [1, 0, 3, 2]  # the swap of (x, y) and (vx, vy): W_target[:, j] = W_source[:, perm[j]]
    with torch.no_grad():
        model.encoder.inputs[1].weight.copy_(model.encoder.inputs[0].weight[:, perm])
        model.encoder.inputs[1].bias.copy_(model.encoder.inputs[0].bias)
        model.decoder.inputs[1].load_state_dict(model.decoder.inputs[0].state_dict())
        model.decoder.heads[1].weight.copy_(-model.decoder.heads[0].weight)  # tanh(-x) = -tanh(x)
        model.decoder.heads[1].bias.copy_(-model.decoder.heads[0].bias)
    r = action_transfer(model, norms, "OA", states, actions, task=4)
    assert r["latent_action_gap"] == pytest.approx(0.0, abs=1e-10)
    assert r["zero_shot_action_mse"] == pytest.approx(r["source_action_mse"], rel=1e-5)
    assert r["cross_decoded_action_mse"] == pytest.approx(r["zero_shot_action_mse"], rel=1e-5)
    assert r["zero_action_mse"] == pytest.approx(float(np.mean(actions ** 2)), rel=1e-6)
    assert r["states"] == 64 and r["latent_action_power"] > 0


def test_gama_run_directory_and_reevaluation(tmp_path):
    """GAMA goes through the same command, run directory, report and re-evaluation as the method;
    its alignment score is that of the state map f (GamaModel.encode)."""
    from xrobot.methods.gama import GAMA_KIND
    from xrobot.methods import load_policy

    root = tmp_path
    cfg = MazeTransferConfig(setting="O", maze="umaze", method="gama", target_goal=4, demos=2, seed=0,
                             episodes=2, source_episodes=1, video=1, out=str(root / "run"),
                             data_dir=str(root / "data"), device="cpu", align_epochs=1, adapt_epochs=1,
                             max_steps_per_epoch=2, score_steps=20, embedding="pca",
                             threads=1, progress=False)
    # the lam=0 twin is the latent method's picture: GAMA refuses it, and every other option it does not take
    import dataclasses

    for option, value in (("compare_no_adv", True), ("align_loss", "mmd"), ("use_bc", False),
                          ("align_from", str(root)), ("proxy_check_goals", 2)):
        with pytest.raises(XRobotError, match=f"{option}=.* is not an option of method 'gama'; its options: "):
            dataclasses.replace(cfg, **{option: value}).validate()
    m = run_maze_transfer(cfg)
    run = root / "run"
    check_frozen("maze O gama", run)
    assert json.loads((run / "status.json").read_text())["state"] == "complete"
    assert json.loads((run / "config.json").read_text())["align"]["map_hidden"] == [200, 200]
    assert set(m["phases"]) >= {"data", "align", "adapt", "evaluate", "alignment_score", "latent_picture"}
    assert "align_no_adv" not in m["phases"]  # the lam=0 twin is the method's picture, not GAMA's
    assert set(m["phases"]["align"]["pretraining"]) == {"dynamics", "policy"}
    assert m["evaluation"]["num_episodes"] == 2 and np.isfinite(m["alignment"]["alignment_mse"])
    assert len(list((run / "videos").glob("*.mp4"))) == 1
    assert "gen_loss" in (run / "report.html").read_text()
    policy = load_policy(run / "checkpoint.pt")
    assert policy.kind == GAMA_KIND and policy.meta["method"] == "gama"
    assert "action_transfer" not in m  # no latent action to diagnose
    with pytest.raises(XRobotError, match=r"GAMA run: it has no latent action.*valid methods: ours, ours-s"):
        diagnose_maze_run(run)
    res = evaluate_maze_run(run, episodes=1, progress=False)
    assert res["domain"] == "point-swap" and res["num_episodes"] == 1


def test_gama_config_matches_the_method_budget():
    acfg = MazeTransferConfig(setting="D", maze="umaze", method="ours", align_epochs=7).validate().align_config()
    g = MazeTransferConfig(setting="D", maze="umaze", method="gama", align_epochs=7).validate().align_config()
    assert g.policy_hidden == (acfg.hidden,) * acfg.policy_layers and g.policy_activation == "mish"
    assert g.align_epochs == g.dynamics_epochs == g.policy_epochs == 7 and g.adapt_epochs == acfg.adapt_epochs
    assert g.lr == 1e-4  # GAMA's own (App. C.4), not the Maze-D preset's 2e-4


def test_the_proxy_check_leaves_training_untouched(tiny_run, tmp_path):
    """The check rolls the aligned model out between alignment and adaptation; the adapted
    checkpoint is bit-identical with it skipped (it draws on no training randomness)."""
    import dataclasses

    import torch

    from xrobot.report import RunDir

    cfg, _ = tiny_run
    skipped = dataclasses.replace(cfg, out=str(tmp_path / "skipped"), proxy_check_episodes=0, episodes=1,
                                  source_episodes=0, video=0, compare_no_adv=False, picture=False, score=False)
    m = run_maze_transfer(skipped)
    assert "proxy_check" not in m and "proxy_check" not in m["phases"]
    first = torch.load(RunDir(cfg.out).checkpoint, weights_only=True)["model_state"]
    second = torch.load(RunDir(skipped.out).checkpoint, weights_only=True)["model_state"]
    assert all(torch.equal(first[k], second[k]) for k in first)


def test_proxy_check_command_repeats_the_runs_own_check(tiny_run, tmp_path, capsys):
    """``xrobot maze proxy-check`` on the same goals, episodes and seed as the run's proxy_check
    phase finds the same success rates, from the run directory alone."""
    cfg, metrics = tiny_run
    out = tmp_path / "proxy.md"
    assert maze_main(["maze", "proxy-check", cfg.out, "--goals", "2", "--episodes", "2", "--out", str(out)]) == 0
    row = out.read_text().splitlines()[-1]
    means = [f"**{metrics['proxy_check']['domains'][d]['success_rate']:.2f}**" for d in ("point", "point-swap-neg")]
    assert f"| {cfg.out} | 0, 6 |" in row and all(m in row for m in means)
    assert maze_main(["maze", "proxy-check", str(tmp_path / "nothing")]) == 2
    assert "not a finished ours / ours-s maze run" in capsys.readouterr().err


def test_bad_input_names_value_and_choices(capsys, tmp_path, monkeypatch):
    from maze.experts import default_walker

    with pytest.raises(XRobotError, match=r"unknown method 'dail'; valid choices: ours, ours-s, gama, shared-features"):
        MazeTransferConfig(method="dail").validate()
    # the shared-feature baseline reads a robot's grip site: refused on the maze, before anything runs
    with pytest.raises(XRobotError, match=r"^--method shared-features reads the robots' grip site .* not on this domain$"):
        MazeTransferConfig(method="shared-features", out=str(tmp_path / "sf")).validate()
    assert not (tmp_path / "sf").exists()
    with pytest.raises(XRobotError, match=r"unknown setting 'Q'"):
        MazeTransferConfig(setting="Q").validate()
    with pytest.raises(XRobotError, match=r"free cell of maze 'medium' \(3, 1\)"):
        MazeTransferConfig(maze="medium", target_goal="3,1").validate()
    with pytest.raises(XRobotError, match=r"--proxy-check-goals must be in 1\.\.6 .*got 7"):
        MazeTransferConfig(proxy_check_goals=7).validate()
    with pytest.raises(XRobotError, match=r"--proxy-check-episodes must be >= 0, got -1"):
        MazeTransferConfig(proxy_check_episodes=-1).validate()
    monkeypatch.setenv("XROBOT_ANT_WALKER", str(tmp_path / "no_walker.npz"))
    default_walker.cache_clear()
    assert maze_main(["maze", "transfer", "--setting", "MR", "--data-dir", str(tmp_path / "d"),
                      "--out", str(tmp_path / "r")]) == 2
    default_walker.cache_clear()
    err = capsys.readouterr().err
    assert "no ant walker at" in err and "no_walker.npz" in err and "train_ant_walker.py" in err
    assert not (tmp_path / "d").exists() or not any((tmp_path / "d").iterdir())  # nothing collected
    assert maze_main(["maze", "collect", "--maze", "large", "--domain", "point"]) == 2
    assert "unknown maze 'large'; valid choices: umaze, medium" in capsys.readouterr().err
    assert maze_main(["maze", "evaluate", str(tmp_path / "nothing")]) == 2
    assert "has no checkpoint.pt" in capsys.readouterr().err
    assert maze_main(["maze", "diagnose", str(tmp_path / "nothing")]) == 2
    assert "has no checkpoint.pt" in capsys.readouterr().err


def test_tsne_separates_clusters():
    from maze.analysis import svg_scatter, tsne

    rng = np.random.default_rng(0)
    x = np.concatenate([rng.normal(0, 1, (30, 8)), rng.normal(8, 1, (30, 8))])
    # the default schedule (750 iterations): at 400 the clusters are not yet contracted, and
    # whether one border point's nearest neighbour flips depends on the BLAS build
    y = tsne(x)
    d = np.linalg.norm(y[:, None] - y[None], axis=2)
    np.fill_diagonal(d, np.inf)
    assert (d.argmin(1) // 30 == np.arange(60) // 30).all()  # nearest neighbours stay in their cluster
    assert d[:30, 30:].min() > np.median(d[:30, :30][np.isfinite(d[:30, :30])]) / 4
    centres = y[:30].mean(0), y[30:].mean(0)
    radius = np.mean([np.linalg.norm(y[:30] - centres[0], axis=1).mean(),
                      np.linalg.norm(y[30:] - centres[1], axis=1).mean()])
    assert np.linalg.norm(centres[0] - centres[1]) > 4 * radius
    svg = svg_scatter([{"title": "t", "groups": [("a", "#f00", y[:30]), ("b", "#00f", y[30:])],
                        "pairs": [(0, 30)]}])
    assert svg.count("<circle") == 60 and svg.count("<line") == 1


@pytest.mark.parametrize("phase, epoch", [("align", 2), ("adapt", 1)])
def test_an_interrupted_run_resumes_to_the_uninterrupted_checkpoint(tiny_run, tmp_path, monkeypatch,
                                                                     training_progress, phase, epoch):
    """Ctrl-C in alignment (resumed from align_state.pt) or after it (from aligned.pt): rerunning
    the same command finishes the run with the checkpoint an uninterrupted run makes."""
    import dataclasses

    import torch

    import xrobot.pipeline.run as pipeline_run
    from xrobot.methods.latent import ALIGN_STATE_FILE
    from xrobot.report import RunDir

    cfg, _ = tiny_run
    straight = dataclasses.replace(cfg, out=str(tmp_path / "straight"), align_epochs=3, adapt_epochs=2,
                                   episodes=1, source_episodes=0, video=0, compare_no_adv=False, picture=False)
    run_maze_transfer(straight)
    resumed = dataclasses.replace(straight, out=str(tmp_path / "resumed"))

    monkeypatch.setattr(pipeline_run, "epoch_progress", training_progress.interrupt_after(phase, epoch))
    with pytest.raises(KeyboardInterrupt):
        run_maze_transfer(resumed)
    run = RunDir(resumed.out)
    assert run.read_status()["state"] == "interrupted"
    assert (run.path / ALIGN_STATE_FILE).exists() == (phase == "align")
    with pytest.raises(XRobotError, match=r"other options \(lr: .*now 0.003"):  # refused, nothing lost
        run_maze_transfer(dataclasses.replace(resumed, lr=3e-3))
    assert run.read_status()["state"] == "interrupted"

    monkeypatch.setattr(pipeline_run, "epoch_progress", training_progress.record)
    m = run_maze_transfer(resumed)
    assert [e for d, e in training_progress.seen if d == "align"] == ([3] if phase == "align" else [])
    assert m["phases"]["align"].get("resumed", False) == (phase == "adapt")
    align_phase = m["phases"]["align"]  # the whole alignment's cost, earlier process included
    assert align_phase.get("resumed_after_epoch") == (epoch if phase == "align" else None)
    assert align_phase["seconds"] >= sum(align_phase["history"]["wall_s"])
    assert not (run.path / ALIGN_STATE_FILE).exists() and run.read_status()["state"] == "complete"
    first = torch.load(RunDir(straight.out).checkpoint, weights_only=True)["model_state"]
    second = torch.load(run.checkpoint, weights_only=True)["model_state"]
    assert all(torch.equal(first[k], second[k]) for k in first)
    assert len(m["phases"]["align"]["history"]["bc_loss"]) == 3


def test_target_oracle_reads_the_target_domains_own_target_goal(tiny_run, tmp_path):
    """The target oracle on the maze: the target domain's demos of the target goal are collected and
    trained on; every other run's target-domain data leaves that goal out."""
    from maze.transfer import target_domain_goals
    from xrobot.data.hdf5 import DemoFile

    cfg, _ = tiny_run
    oracle = MazeTransferConfig(setting="OA", maze="umaze", method="target-oracle", target_goal="3,1", demos=2,
                                seed=1, episodes=1, source_episodes=0, video=0, out=str(tmp_path / "oracle"),
                                data_dir=cfg.data_dir, device="cpu", align_epochs=1, adapt_epochs=1,
                                max_steps_per_epoch=2, threads=1, progress=False).validate()
    assert target_domain_goals(oracle) == list(range(7)) and target_domain_goals(cfg) == cfg.proxy_goals
    m = run_maze_transfer(oracle)
    assert m["phases"]["data"]["samples"]["tgt_target"] > 0 and m["evaluation"]["num_episodes"] == 1
    with DemoFile(m["phases"]["data"]["files"]["target"]) as f:
        assert f.count_by_task()[4] == 2
