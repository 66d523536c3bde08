import numpy as np
import pytest

from xrobot.arm.envs.layout import PROPRIO_KEYS, StateLayout
from xrobot.arm.envs.tasks import NUM_TASKS, TASK_GRID, block_xy, parse_tasks
from xrobot.errors import XRobotError


def test_nine_tasks_on_a_grid():
    xy = np.array([block_xy(k) for k in range(NUM_TASKS)])
    assert xy.shape == (9, 2)
    assert len({tuple(p) for p in xy}) == 9
    assert set(xy[:, 0]) == set(TASK_GRID) and set(xy[:, 1]) == set(TASK_GRID)
    np.testing.assert_allclose(block_xy(4), [0.0, 0.0])


@pytest.mark.parametrize("spec,want", [("0-8", list(range(9))), ("0,4,8", [0, 4, 8]),
                                       ("2-3,7", [2, 3, 7]), ("4", [4]), ([8, 1, 1], [1, 8])])
def test_parse_tasks(spec, want):
    assert parse_tasks(spec) == want


@pytest.mark.parametrize("spec", ["9", "0-9", "a", "3-1", "-1"])
def test_parse_tasks_rejects_bad_ids(spec):
    with pytest.raises(XRobotError, match="0-8"):
        parse_tasks(spec)


def test_layout_round_trip_and_slices():
    obs = {k: np.arange(i + 2, dtype=float) for i, k in enumerate(PROPRIO_KEYS)}
    layout = StateLayout.from_obs(obs)
    assert StateLayout.from_json(layout.to_json()) == layout
    flat = layout.flatten(obs)
    assert flat.shape == (layout.dim,) and flat.dtype == np.float32
    for key, sl in layout.slices().items():
        np.testing.assert_array_equal(flat[sl], obs[key])
    # batched [T, size] obs flatten to [T, dim]
    batched = {k: np.stack([v, v]) for k, v in obs.items()}
    assert layout.flatten(batched).shape == (2, layout.dim)
