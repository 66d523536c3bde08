import subprocess
import sys



def _run(*args):
    return subprocess.run([sys.executable, "-m", "xrobot.cli", *args], capture_output=True, text=True)


def test_unknown_robot_is_one_line_error():
    r = _run("collect", "--robot", "Robby", "--episodes", "1")
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1] == (
        "xrobot collect: error: unknown robot 'Robby'; valid choices: Sawyer, UR5e, Panda, IIWA, Jaco, Kinova3")


def test_task_out_of_range():
    r = _run("collect", "--robot", "UR5e", "--tasks", "12")
    assert r.returncode == 2 and "task id 12 out of range; valid task ids: 0-8" in r.stderr


def test_help_lists_commands():
    r = _run("--help")
    assert r.returncode == 0 and "collect" in r.stdout


def test_quick_transfer_defaults_and_run_dir(monkeypatch):
    import xrobot.cli as cli
    from xrobot.arm.cli import QUICK
    import xrobot.arm.transfer as transfer

    seen = {}

    def fake_run(cfg):
        seen["cfg"] = cfg.validate()
        return {"config": {}, "phases": {}}

    monkeypatch.setattr(transfer, "run_transfer", fake_run)
    assert cli.main(["transfer", "--quick", "--no-progress"]) == 0
    cfg = seen["cfg"]
    assert cfg.demos == QUICK["demos"] and cfg.episodes == QUICK["episodes"]
    # the default recipe, at the quick values: a directory of its own
    assert cfg.recipe == "default" and cfg.method == "ours" and cfg.action_anchor_weight == 1.0
    assert cfg.out.startswith("runs/Sawyer-UR5e_default_task4_seed0_")
    assert cli.main(["transfer", "--quick", "--no-progress", "--episodes", "7"]) == 0
    assert seen["cfg"].episodes == 7 and seen["cfg"].demos == QUICK["demos"]  # a flag overrides --quick
    assert seen["cfg"].out != cfg.out
    assert seen["cfg"].recipe_overrides == ["align_epochs", "demos"]  # the recipe's values --quick replaced


def test_no_flag_runs_the_default_recipe_and_paper_the_papers(monkeypatch):
    import xrobot.cli as cli
    import xrobot.arm.transfer as transfer

    seen = []
    monkeypatch.setattr(transfer, "run_transfer", lambda cfg: seen.append(cfg.validate()) or {"config": {}, "phases": {}})
    assert cli.main(["transfer", "--src", "Sawyer", "--tgt", "UR5e"]) == 0
    assert cli.main(["transfer", "--recipe", "paper", "--lam", "2"]) == 0
    assert cli.main(["transfer", "--controller", "joint"]) == 0
    best, paper, joint = seen
    assert (best.recipe, best.method, best.lam, best.anchor_weight, best.action_anchor_weight, best.demos) == \
        ("default", "ours", 0.0, 1.0, 1.0, 300)
    assert best.out == "runs/Sawyer-UR5e_default_task4_seed0" and best.recipe_overrides is None
    assert (paper.recipe, paper.method, paper.adv_form, paper.demos, paper.lam) == ("paper", "ours-s", "probability", 600, 2.0)
    assert paper.recipe_overrides == ["lam"] and paper.out.startswith("runs/Sawyer-UR5e_paper_task4_seed0_")
    # no shared command under joint control: the default recipe is the best measured there, ours-s
    # with the MMD term and the cube relative to the grip site, at the scale it was chosen at, and
    # none of the anchors
    assert (joint.method, joint.align_loss, joint.lam, joint.cube_state, joint.action_anchor_weight,
            joint.motion_anchor_weight, joint.anchor_weight, joint.demos, joint.align_epochs) == \
        ("ours-s", "mmd", 0.5, "relative", 0.0, 0.0, 0.0, 300, 8)
    # the OSC default's state is the robot's alone (its shared features transfer without the cube)
    assert best.cube_state == "none"


def test_bad_training_options_fail_before_anything_is_written(tmp_path):
    out = tmp_path / "run"
    r = _run("transfer", "--lr", "-1", "--out", str(out), "--data-dir", str(tmp_path / "data"))
    assert r.returncode == 2 and "lr must be > 0, got -1" in r.stderr
    r = _run("transfer", "--source-episodes", "-2", "--out", str(out), "--data-dir", str(tmp_path / "data"))
    assert r.returncode == 2 and "--source-episodes must be >= 0, got -2" in r.stderr
    assert not out.exists() and not (tmp_path / "data").exists()


def test_maze_quick_resolves_under_every_rows_default_recipe(monkeypatch):
    """--quick caps the steps per epoch; the default recipe's floor of 500 must give way to it."""
    import maze.transfer as mt
    import xrobot.cli as cli

    seen = []
    monkeypatch.setattr(mt, "run_maze_transfer", lambda cfg: seen.append(cfg.validate()) or {"config": {}, "phases": {}})
    for setting, maze in (("O", "umaze"), ("OA", "medium"), ("D", "umaze"), ("D", "medium")):
        assert cli.main(["maze", "transfer", "--setting", setting, "--maze", maze, "--quick"]) == 0
    assert all(c.max_steps_per_epoch == 100 and c.min_steps_per_epoch is None and c.recipe == "default"
               for c in seen)
    assert seen[3].expert_noise == 0.3 and seen[2].width == 256


def test_a_sigterm_that_lands_in_a_finalizer_still_stops_the_command():
    """Python drops an exception raised inside ``__del__`` or a weakref callback; `kill` must not
    be lost when its signal arrives there (a collection once ran to its end after one did)."""
    import signal
    import time

    import pytest

    from xrobot.interrupt import terminate_as_interrupt

    class SignalledWhileCollected:
        def __del__(self):
            signal.raise_signal(signal.SIGTERM)

    before = signal.signal(signal.SIGTERM, terminate_as_interrupt)
    try:
        with pytest.raises(KeyboardInterrupt):
            SignalledWhileCollected()  # collected at once: the signal arrives in its __del__
            time.sleep(5)  # the stop lands here, after the finalizer
    finally:
        signal.signal(signal.SIGTERM, before)
