"""The offline diagnosis of xrobot.arm.diagnose on synthetic demos: the probe learns what it
is shown, the gripper belief's sign and units, and the action error against a direct computation."""

import numpy as np
import pytest

from xrobot.methods.latent import AlignConfig, LatentPolicyModel
from xrobot.core.checkpoint import LoadedPolicy
from xrobot.core.data import Normalizer
from xrobot.data.dataset import DemoArrays
from xrobot.arm.envs.layout import StateLayout
from xrobot.arm.diagnose import NEAR_CUBE, action_error, fit_latent_probe, gripper_belief, summary_row

# a proprio part the model sees (joint features, eef position) and the cube's offset after it
LAYOUT = StateLayout(("robot0_joint_pos_cos", "robot0_eef_pos", "gripper_to_cube_pos"), (2, 3, 3))
PROPRIO_DIM = 5
EEF = slice(2, 5)


def synthetic_demos(robot: str, episodes: int = 36, length: int = 12, seed: int = 0) -> DemoArrays:
    """Straight-line approaches from random starts to a cube on a 3 x 3 grid (task = cube cell)."""
    rng = np.random.default_rng(seed)
    states, actions, tasks = [], [], []
    for e in range(episodes):
        task = e % 9
        cube = np.array([0.1 * (task // 3 - 1), 0.1 * (task % 3 - 1), 0.82])
        start = cube + rng.uniform([-0.2, -0.15, 0.1], [0.05, 0.15, 0.25])
        eef = start + np.linspace(0, 1, length)[:, None] * (cube - start)
        joints = np.c_[np.cos(eef[:, 0] * 3), np.sin(eef[:, 1] * 3)]
        states.append(np.c_[joints, eef, cube - eef])
        actions.append(np.c_[np.clip(20 * np.diff(np.r_[eef, eef[-1:]], axis=0), -1, 1),
                             np.where(np.arange(length) > length - 3, 1.0, -1.0)])
        tasks.append(np.full(length, task))
    return DemoArrays(np.concatenate(states).astype(np.float32), np.concatenate(actions).astype(np.float32),
                      np.concatenate(tasks).astype(np.int64), np.concatenate(states).astype(np.float32),
                      np.arange(episodes) * length, LAYOUT, robot, "osc")


def twin_policy(source: DemoArrays, target_shift: np.ndarray) -> LoadedPolicy:
    """Two domains with the same encoder weights, the target's normaliser shifted by
    ``target_shift`` on its proprio features: a target state ``s + shift`` has exactly the latent
    of the source state ``s``."""
    cfg = AlignConfig(hidden=32, latent_dim=8, enc_layers=1, policy_layers=1, dec_layers=1, disc_hidden=16,
                      device="cpu")
    model = LatentPolicyModel([PROPRIO_DIM, PROPRIO_DIM], [4, 4], 9, cfg)
    enc = model.component("encoder")
    enc.inputs[1].load_state_dict(enc.inputs[0].state_dict())
    norm = Normalizer.fit(source.states[:, :PROPRIO_DIM])
    shifted = Normalizer(norm.mean + target_shift, norm.std)
    return LoadedPolicy(model, cfg, [norm, shifted], meta={"domains": {"Sawyer": 0, "UR5e": 1}})


def shifted(arrays: DemoArrays, robot: str, shift: np.ndarray) -> DemoArrays:
    states = arrays.states.copy()
    states[:, EEF] += shift
    states[:, 5:8] -= shift  # the cube stays put
    return DemoArrays(states, arrays.actions, arrays.tasks, states, arrays.episode_starts, LAYOUT, robot, "osc")


def test_probe_learns_a_linear_map():
    rng = np.random.default_rng(0)
    z = rng.normal(size=(2000, 8)).astype(np.float32)
    y = z @ rng.normal(size=(8, 3)).astype(np.float32) / 3
    predict = fit_latent_probe(z[:1600], y[:1600], rng, steps=1500)
    rmse = np.sqrt(((predict(z[1600:]) - y[1600:]) ** 2).mean())
    assert rmse < 0.1 * y.std()


def test_gripper_belief_reads_a_target_offset_with_its_sign_and_units():
    source = synthetic_demos("Sawyer")
    shift = np.array([0.02, 0.0, 0.0], np.float32)  # the UR5e's gripper 2 cm further along +x
    full_shift = np.r_[0.0, 0.0, shift].astype(np.float32)
    policy = twin_policy(source, full_shift)
    # same latents as the source's, true positions 2 cm further: the belief lags by -2 cm in x
    moved = gripper_belief(policy, source, shifted(source, "UR5e", shift), steps=200)
    policy_same = twin_policy(source, np.zeros(PROPRIO_DIM, np.float32))
    same = gripper_belief(policy_same, source, shifted(source, "UR5e", np.zeros(3, np.float32)), steps=200)
    for task in map(str, range(9)):
        delta = np.subtract(moved["UR5e"][task]["all"]["bias"], same["UR5e"][task]["all"]["bias"])
        np.testing.assert_allclose(delta, [-2.0, 0.0, 0.0], atol=2e-3)
        assert moved["UR5e"][task]["all"]["states"] == 4 * 12
    # the source rows are its held-out episodes only, and identical across the two calls
    assert sum(moved["Sawyer"][t]["all"]["states"] for t in moved["Sawyer"]) == int(0.2 * 36) * 12
    assert moved["Sawyer"] == same["Sawyer"]


def test_action_error_matches_a_direct_computation():
    demos = synthetic_demos("UR5e", seed=1)
    policy = twin_policy(demos, np.zeros(PROPRIO_DIM, np.float32))
    out = action_error(policy, demos, task=4)
    m = demos.tasks == 4
    err = policy.act(demos.states[m][:, :PROPRIO_DIM], 1, 4) - demos.actions[m]
    np.testing.assert_allclose(out["all"]["bias"], err.mean(0), atol=1e-4)
    np.testing.assert_allclose(out["all"]["rmse"], np.sqrt((err ** 2).mean(0)), atol=1e-4)
    near = np.linalg.norm(demos.states[m][:, 5:8], axis=1) < NEAR_CUBE
    assert 0 < out["near_cube"]["states"] == near.sum() < m.sum()
    np.testing.assert_allclose(out["near_cube"]["zero_rmse"], np.sqrt((demos.actions[m][near] ** 2).mean(0)),
                               atol=1e-4)
    assert action_error(policy, demos.select_tasks([0, 1]), task=4)["all"]["states"] == 0


def test_summary_row_of_a_diagnosis_without_target_task_demos():
    demos = synthetic_demos("Sawyer")
    policy = twin_policy(demos, np.zeros(PROPRIO_DIM, np.float32))
    target = shifted(demos, "UR5e", np.zeros(3, np.float32)).select_tasks([0, 1, 2, 3, 5, 6, 7, 8])
    diag = {"run": "r", "src": "Sawyer", "tgt": "UR5e", "target_task": 4,
            "gripper_belief_cm": gripper_belief(policy, demos, target, steps=20),
            "action_error": {"UR5e": action_error(policy, target, 4)}}
    row = summary_row(diag, 0.5)
    assert row["target_belief_bias_cm"] is None and row["target_action_bias"] is None
    assert row["source_belief_rmse_cm"] is not None and row["success_rate"] == 0.5


@pytest.mark.parametrize("bad", [0, -3])
def test_diagnose_run_refuses_bad_demo_and_step_counts(bad, tmp_path):
    from xrobot.errors import XRobotError
    from xrobot.arm.diagnose import diagnose_run

    with pytest.raises(XRobotError, match=f"--demos must be >= 1, got {bad}"):
        diagnose_run(tmp_path, demos=bad)
    with pytest.raises(XRobotError, match=f"--steps must be >= 1, got {bad}"):
        diagnose_run(tmp_path, steps=bad)
