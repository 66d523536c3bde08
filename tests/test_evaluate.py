"""Evaluation's episode measures: how far a failed episode got (reach, grasp, lift), checked on
real rollouts of the scripted expert with parts of its behaviour taken away."""

import math

import numpy as np
import pytest

from xrobot.arm.evaluate import OUTCOMES, REACH_RADIUS, EpisodeResult, EvalConfig, EvalResult, evaluate_policy


def episode(**kw) -> EpisodeResult:
    base = dict(index=0, seed=0, success=False, unstable=False, length=10, closest_approach=0.5,
                grasped=False, max_cube_height=0.02)
    return EpisodeResult(**{**base, **kw})


def test_outcome_is_decided_in_order():
    assert episode(unstable=True, success=False, grasped=True).outcome == "unstable"
    assert episode(success=True, closest_approach=0.001, grasped=True, max_cube_height=0.05).outcome == "success"
    assert episode(closest_approach=REACH_RADIUS + 1e-6).outcome == "missed"
    assert episode(closest_approach=REACH_RADIUS).outcome == "no_grasp"
    assert episode(closest_approach=0.04, touched=True).outcome == "no_grasp"  # held high on the cube
    assert episode(closest_approach=0.04, touched=True, grasped=True).outcome == "not_lifted"
    assert episode(closest_approach=0.004, grasped=True, max_cube_height=0.03).outcome == "not_lifted"
    assert episode(closest_approach=math.nan).outcome == "missed"  # not measured


def test_outcome_counts_cover_every_episode():
    res = EvalResult("UR5e", 4, [episode(index=0, success=True, closest_approach=0.0, grasped=True),
                                 episode(index=1), episode(index=2, unstable=True)])
    assert res.outcomes == {"success": 1, "missed": 1, "no_grasp": 0, "not_lifted": 0, "unstable": 1}
    d = res.to_dict()
    assert list(d["outcomes"]) == list(OUTCOMES)
    assert [e["outcome"] for e in d["episodes"]] == ["success", "missed", "unstable"]


def _expert_policy(monkeypatch, change):
    """A policy fn that runs the scripted expert on the env ``evaluate_policy`` builds (caught at
    ``make_env``), its action passed through ``change(expert, action)``."""
    import xrobot.arm.envs.lift as lift  # evaluation builds its env through lift.make_env
    from xrobot.arm.experts import LiftExpert

    make_env = lift.make_env

    live = {}

    def make_and_watch(spec):
        env = make_env(spec)
        reset = env.reset

        def reset_with_expert(seed=None):
            obs = reset(seed=seed)
            live["expert"] = LiftExpert(env)
            live["expert"].reset()
            return obs

        env.reset = reset_with_expert
        return env

    monkeypatch.setattr(lift, "make_env", make_and_watch)
    return lambda state: change(live["expert"], live["expert"].act())


def _open_gripper(expert, action):
    return np.concatenate([action[:-1], [-1.0]])  # OSC: the last action closes the gripper at +1


def _no_lift(expert, action):
    return np.concatenate([[0.0, 0.0, min(action[2], 0.0)], action[3:]]) if expert.phase in ("lift", "hold") else action


@pytest.mark.sim
@pytest.mark.parametrize("robot", ["Sawyer", "UR5e"])
def test_episode_measures_tell_where_an_expert_with_a_part_missing_fails(monkeypatch, robot):
    from xrobot.arm.envs.layout import StateLayout
    from xrobot.arm.envs.lift import EnvSpec, make_env

    spec = EnvSpec(robot=robot, task_id=4)
    probe = make_env(spec)
    layout = StateLayout.from_obs(probe.reset(seed=0), object_state=True)
    probe.close()
    cfg = EvalConfig(episodes=1, video=0, progress=False, horizon=90)

    def run(change):
        return evaluate_policy(_expert_policy(monkeypatch, change), spec, layout, cfg).episodes[0]

    whole = run(lambda expert, a: a)
    assert whole.outcome == "success" and whole.touched and whole.grasped and whole.closest_approach < 0.01
    assert np.linalg.norm(whole.closest_offset) == pytest.approx(whole.closest_approach)
    assert whole.max_cube_height > 0.04  # robosuite's success: the cube's centre 4 cm above the table
    never_closes = run(_open_gripper)
    assert never_closes.outcome == "no_grasp" and never_closes.closest_approach < REACH_RADIUS
    assert not never_closes.grasped and never_closes.max_cube_height < 0.03
    holds_still = run(_no_lift)
    assert holds_still.outcome == "not_lifted" and holds_still.grasped and holds_still.max_cube_height < 0.03
    stays_put = evaluate_policy(lambda state: np.zeros(4), spec, layout, cfg).episodes[0]
    assert stays_put.outcome == "missed" and stays_put.closest_approach > REACH_RADIUS
    assert stays_put.closest_offset[2] > 0.1  # the start poses are 15-30 cm above the table
    assert not (stays_put.touched or stays_put.grasped) and abs(stays_put.max_cube_height - 0.02) < 3e-3  # at rest
    # a diverged policy's non-finite action is never stepped: the episode is unstable, not a failure
    diverged = evaluate_policy(lambda state: np.full(4, np.nan), spec, layout, cfg)
    assert diverged.episodes[0].outcome == "unstable" and diverged.num_unstable == 1 and diverged.episodes[0].length == 0
