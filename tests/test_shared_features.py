"""The shared-feature baseline's maths on synthetic data: the gripper's opening, the feature maps
from normalised states, one standardisation for both robots, and an exact checkpoint round trip."""

import numpy as np
import pytest
import torch

from xrobot.core.data import Normalizer
from xrobot.methods.shared_features.modeling_shared_features import (FEATURES, LoadedSharedFeatures,
                                                                     SharedFeatureConfig, SharedFeatureModel,
                                                                     feature_map, gripper_opening_map,
                                                                     load_shared_features, save_shared_features,
                                                                     standardised_maps)
from xrobot.data.layout import StateLayout
from xrobot.errors import XRobotError


def _fingers(rng, episodes=6, steps=30, open_pose=(0.011, -0.011, 0.3), held=(0.001, -0.002, 0.3)):
    """Demos of a gripper that starts at its limit, settles open, then closes on the block: joints
    0 and 1 move in opposite directions, joint 2 never moves."""
    q, command, starts = [], [], []
    for _ in range(episodes):
        starts.append(len(q))
        for t in range(steps):
            if t == 0:
                pose = (0.0208, -0.0208, 0.3)  # the limit a robot may start at
            elif t < steps // 2:
                pose = open_pose
            else:
                pose = held
            q.append(np.asarray(pose) + rng.normal(0, 1e-5, 3) * (np.arange(3) < 2))
            command.append(-1.0 if t < steps // 2 else 1.0)
    return np.asarray(q), np.asarray(command), np.asarray(starts)


def test_opening_is_one_at_rest_open_and_zero_holding():
    rng = np.random.default_rng(0)
    q, command, starts = _fingers(rng)
    w, c = gripper_opening_map(q, command, starts)
    assert w[2] == 0.0  # a joint that never moves is left out
    opening = q @ w + c
    settled = (command < 0) & ~np.isin(np.arange(len(q)), starts)  # open, after each start's transient
    assert np.allclose(opening[settled], 1.0, atol=5e-3)
    assert np.allclose(opening[command > 0], 0.0, atol=5e-3)  # holding the block
    # halfway between the rest poses is half open, whichever sign each joint closes with
    half = (np.array([0.011, -0.011, 0.3]) + np.array([0.001, -0.002, 0.3])) / 2
    assert half @ w + c == pytest.approx(0.5, abs=1e-3)


def test_opening_refuses_demos_it_cannot_calibrate_on():
    q, command, starts = _fingers(np.random.default_rng(1))
    with pytest.raises(XRobotError, match="no demo step commands the gripper open"):
        gripper_opening_map(q, np.ones_like(command), starts)
    with pytest.raises(XRobotError, match="no finger joint moves"):
        gripper_opening_map(np.ones_like(q), command, starts)


def _layout(n_joints, n_fingers):
    keys = ("robot0_joint_pos_cos", "robot0_eef_pos", "robot0_gripper_qpos")
    return StateLayout(keys, (n_joints, 3, n_fingers))


def test_feature_map_reads_position_and_opening_from_the_normalised_state():
    rng = np.random.default_rng(2)
    layout = _layout(7, 2)
    raw = rng.normal(size=(50, layout.dim))
    norm = Normalizer.fit(raw)
    opening = (np.array([20.0, -30.0]), 0.25)
    w, b = feature_map(layout, norm, opening)
    got = norm.normalize(raw).astype(np.float64) @ w.T + b
    sl = layout.slices()
    want = np.column_stack([raw[:, sl["robot0_eef_pos"]], raw[:, sl["robot0_gripper_qpos"]] @ opening[0] + opening[1]])
    assert got.shape == (50, len(FEATURES))
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)


def test_feature_map_needs_the_grip_site_and_the_fingers():
    layout = StateLayout(("robot0_joint_pos_cos",), (7,))
    with pytest.raises(XRobotError, match="needs 'robot0_eef_pos' in the state"):
        feature_map(layout, Normalizer(np.zeros(7), np.ones(7)), (np.zeros(0), 0.0))


def test_one_standardisation_keeps_equal_features_equal_across_robots():
    """Two robots with different states but the same grip position and opening get the same
    standardised features; the source's are zero-mean and unit-variance."""
    rng = np.random.default_rng(3)
    layouts = [_layout(7, 2), _layout(6, 6)]
    pos = rng.uniform(-0.2, 0.3, (200, 3))
    opening = rng.uniform(0, 1, 200)
    openings = [(np.array([10.0, -10.0]), 0.0), (np.full(6, 1 / 6), 0.0)]
    raws = []
    for lay, (w, _) in zip(layouts, openings):
        raw = rng.normal(size=(200, lay.dim))
        sl = lay.slices()
        raw[:, sl["robot0_eef_pos"]] = pos
        fingers = rng.normal(size=(200, w.size))
        fingers += ((opening - fingers @ w) / (w @ w))[:, None] * w  # fingers @ w == opening
        raw[:, sl["robot0_gripper_qpos"]] = fingers
        raws.append(raw)
    norms = [Normalizer.fit(r) for r in raws]
    normalised = [n.normalize(r).astype(np.float64) for n, r in zip(norms, raws)]
    maps = standardised_maps(layouts, norms, openings, normalised[0])
    feats = [s @ w.T + b for s, (w, b) in zip(normalised, maps)]
    np.testing.assert_allclose(feats[0], feats[1], atol=1e-4)
    np.testing.assert_allclose(feats[0].mean(0), 0.0, atol=1e-6)
    np.testing.assert_allclose(feats[0].std(0), 1.0, atol=1e-6)


def test_checkpoint_round_trip_acts_identically(tmp_path):
    from xrobot.methods import load_policy

    torch.manual_seed(0)
    cfg = SharedFeatureConfig(hidden=16, layers=2, device="cpu").validate()
    model = SharedFeatureModel([5, 7], [4, 4], 9, cfg)
    rng = np.random.default_rng(4)
    model.set_feature_maps([(rng.normal(size=(4, 5)), rng.normal(size=4)), (rng.normal(size=(4, 7)), rng.normal(size=4))])
    norms = [Normalizer(rng.normal(size=5), rng.uniform(0.5, 2, 5)), Normalizer(rng.normal(size=7), rng.uniform(0.5, 2, 7))]
    path = save_shared_features(tmp_path / "checkpoint.pt", model, cfg, norms, {"robots": ["A", "B"]})
    before = LoadedSharedFeatures(model, cfg, norms, {}, "cpu")
    for loaded in (load_shared_features(path), load_policy(path)):
        assert isinstance(loaded, LoadedSharedFeatures) and loaded.meta == {"robots": ["A", "B"]}
        for domain, dim in ((0, 5), (1, 7)):
            s = rng.normal(size=(3, dim)).astype(np.float32)
            np.testing.assert_array_equal(loaded.act(s, domain=domain, task=4), before.act(s, domain=domain, task=4))


def test_one_command_for_both_robots():
    with pytest.raises(XRobotError, match=r"action sizes differ \(\[8, 7\]\): use --controller osc"):
        SharedFeatureModel([32, 37], [8, 7], 9, SharedFeatureConfig())
