"""The simulation's one-number paths give np.interp's and np.linspace's numbers exactly."""

import numpy as np
import pytest

from magsticker.sim.grasp_world import GraspWorld
from magsticker.sim.gripper import interp_history
from magsticker.sim.object_load import _linspace_at


def test_history_lookup_of_one_time_is_np_interp_to_the_bit():
    rng = np.random.default_rng(0)
    for trial in range(300):
        t = np.sort(rng.uniform(0.0, 1.0, int(rng.integers(1, 20))))
        if trial % 3 == 0 and len(t) > 2:
            t[1] = t[2]  # a repeated time, as a still hand's history has
        v = rng.normal(size=len(t)) * 1e-3
        for x in np.r_[rng.uniform(-0.1, 1.1, 10), t]:
            assert interp_history(np.array([x]), t.tolist(), v.tolist()) == np.interp([x], t, v)


def test_spaced_points_are_np_linspace_to_the_bit():
    rng = np.random.default_rng(1)
    for _ in range(500):
        lo = rng.uniform(0.0, 2e-3)
        hi = lo + rng.choice([0.0, rng.uniform(0.0, 1e-5)])
        assert [_linspace_at(lo, hi, 65, i) for i in range(65)] == np.linspace(lo, hi, 65).tolist()


@pytest.mark.parametrize("name", ["key", "squeeze_bottle"])
def test_load_table_and_field_table_lookups_are_np_interp_to_the_bit(name):
    w = GraspWorld(name, seed=1, trial_seed=0)
    load, table = w.load, w.field_table
    rng = np.random.default_rng(2)
    for d in np.r_[rng.uniform(-1e-4, 1.1 * load.delta_max, 2000), load._grid[::7]]:
        assert load._fe_at(float(d)) == np.interp(d, load._grid, load._fe)
    assert table is not None
    for q in np.r_[rng.uniform(table.q[0] - 1e-3, table.q[-1] + 1e-3, 2000), table.q[::11]]:
        full = np.stack([np.interp([q], table.q, table.b[:, k]) for k in range(3)], axis=1)
        assert np.array_equal(w.sticker_field_at(np.array([q])), full)
