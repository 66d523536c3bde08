"""The joint-control probes of scripts/bc_reference.py: their arithmetic (balanced rows, action
chunks, the last gripper command, ACT's temporal ensembling, joint angles) on tiny arrays, and the
demo-consistency probe's nearest-neighbour search."""

from __future__ import annotations


import numpy as np
from conftest import load_script as _load




bc = _load("bc_reference")


def test_balanced_rows_give_every_task_the_largest_tasks_count_and_keep_each_row():
    tasks = np.array([0] * 5 + [1] * 2 + [2] * 3)
    rows = bc.balanced_rows(tasks, np.random.default_rng(0))
    counts = np.bincount(tasks[rows])
    assert counts.tolist() == [5, 5, 5]
    assert set(rows.tolist()) == set(range(len(tasks)))  # no row is dropped
    # task 1's two rows: repeated twice whole, plus one more: neither appears more than 3 times
    assert np.bincount(rows, minlength=len(tasks))[5:7].tolist() in ([3, 2], [2, 3])


def test_chunks_are_the_next_actions_of_the_same_episode_padded_with_its_last():
    actions = np.arange(10, dtype=np.float32).reshape(5, 2)  # rows 0-2 one episode, 3-4 another
    out = bc.chunk_actions(actions, np.array([0, 3]), 3)
    assert out.shape == (5, 6)
    np.testing.assert_array_equal(out[0], [0, 1, 2, 3, 4, 5])
    np.testing.assert_array_equal(out[2], [4, 5, 4, 5, 4, 5])  # the episode's last action repeats
    np.testing.assert_array_equal(out[3], [6, 7, 8, 9, 8, 9])  # never the previous episode's


def test_previous_grip_is_the_last_command_and_open_at_each_start():
    actions = np.array([[0, -1], [0, 1], [0, 1], [0, -1], [0, 1]], dtype=np.float32)
    np.testing.assert_array_equal(bc.previous_grip(actions, np.array([0, 3])), [-1, -1, 1, -1, -1])


def test_temporal_ensemble_weights_the_oldest_prediction_most():
    ens = bc.TemporalEnsemble(horizon=3, m=np.log(2.0))  # weights 1, 1/2, 1/4
    ens.step(0, np.array([[0.0], [10.0], [20.0]]))
    ens.step(1, np.array([[4.0], [40.0], [80.0]]))
    out = ens.step(2, np.array([[7.0], [70.0], [0.0]]))
    # predictions for step 2: 20 (from t=0), 40 (t=1), 7 (t=2)
    np.testing.assert_allclose(out, [(20 * 1 + 40 * 0.5 + 7 * 0.25) / 1.75])
    out = ens.step(3, np.array([[1.0], [0.0], [0.0]]))  # the t=0 chunk has expired
    np.testing.assert_allclose(out, [(80 * 1 + 70 * 0.5 + 1 * 0.25) / 1.75])
    ens.reset()
    np.testing.assert_allclose(ens.step(0, np.array([[3.0], [0.0], [0.0]])), [3.0])


def test_joint_positions_invert_the_states_cos_sin_blocks():
    q = np.array([[0.3, -2.5, 3.0]])
    states = np.concatenate([np.cos(q), np.sin(q), np.ones((1, 4))], axis=1)
    np.testing.assert_allclose(bc.joint_positions(states, 3), q, atol=1e-12)


def test_nearest_neighbour_is_searched_in_other_episodes_only():
    stats = _load("joint_demo_stats")
    x = np.array([[0.0], [0.1], [1.0], [5.0]])
    episode = np.array([0, 0, 1, 1])
    # row 0's nearest row overall is row 1, but it is in the same episode
    assert stats.nearest_other_episode(x, episode).tolist() == [2, 2, 1, 1]


def test_bad_probe_options_are_refused_with_status_2(capsys):
    assert bc.main(["--extra-obs", "cube_rel,wrist_cam"]) == 2
    assert "wrist_cam" in capsys.readouterr().err
    assert bc.main(["--chunk", "0"]) == 2


def test_probes_train_on_real_demos_and_evaluate_every_named_task(small_collection, tmp_path):
    import json

    out = tmp_path / "bc.json"
    assert bc.main(["--robot", "UR5e", "--train-tasks", "0,4", "--eval-tasks", "0,4", "--demos", "2",
                    "--steps", "5", "--episodes", "1", "--fast", "--extra-obs", "cube_rel,grip_cmd,cube_xy",
                    "--chunk", "3", "--balanced", "--data-dir", str(small_collection.path.parent),
                    "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert sorted(res["per_task"]) == ["0", "4"]
    assert res["steps"] == 5 and res["options"]["chunk"] == 3 and res["options"]["balanced"]
    for row in res["per_task"].values():
        assert sum(row["outcomes"].values()) == 1  # one episode, one outcome
    # the absolute-goal targets are a joint-control option
    assert bc.main(["--robot", "UR5e", "--actions", "absolute", "--demos", "2", "--steps", "1",
                    "--data-dir", str(small_collection.path.parent)]) == 2


def test_small_action_weights_favour_the_small_corrections_and_average_one():
    actions = np.array([[1.0, -0.2, -1], [0.05, 0.0, 1], [0.0, 0.0, 1], [0.5, 0.5, -1]], dtype=np.float32)
    w = bc.small_action_weights(actions, floor=0.1)  # raw 1, 10 (0.05 -> the floor), 10, 2
    np.testing.assert_allclose(w, np.array([1, 10, 10, 2]) / 5.75, rtol=1e-6)
    assert bc.main(["--small-action-weight", "0.1"]) == 2  # needs --fast
