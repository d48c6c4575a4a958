"""The key task in the MuJoCo world: grasp the key, then line its blade up with the keyway."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("franky_sim")

from magsticker.tasks import common, key  # noqa: E402

GRASP_TOL_MM = 0.5  #: the MuJoCo keyway's clearance per side
KEYWAY_TOL_MM = 0.5  #: the same clearance, for the blade against the keyway's axis


def test_grasp_then_blade_lines_up_with_the_keyway_given_the_rings_true_centre():
    """The chain after localization: with the ring's true centre (test only: a perfect
    localization), the paper's 4 mm offset puts the blade within the keyway's clearance."""
    w, arm, gripper, mag = key.make_world(common.trial_seed(1, 0))
    disc = w.sticker_poses()["key"].position.copy()
    ring = w.sticker_poses()["lock"].position.copy()
    z0 = w.object_pose("key").position[2]
    run = key.pick(w, arm, gripper, mag, disc, "gauss-2d")
    run["disc_at_grasp"] = disc
    s = key.score(w, mag, run, z0)
    assert s["held"] and s["grasp_error_mm"] < GRASP_TOL_MM
    u = key.unlock(w, arm, mag, ring, None, lambda: key.key_tip_error(w))
    assert u["insertion_error_x_mm"] < KEYWAY_TOL_MM and u["insertion_error_z_mm"] < KEYWAY_TOL_MM
    assert u["inserted"] and u["turned_deg"] == pytest.approx(180.0)


def test_vision_errors_are_within_their_stated_ranges_and_seeded():
    for fn, rng_range in ((key.vision_error, key.VISION_ERROR), (key.lock_vision_error, key.LOCK_VISION_ERROR)):
        errs = [np.linalg.norm(fn(np.random.default_rng(s))) for s in range(200)]
        assert min(errs) >= rng_range[0] and max(errs) <= rng_range[1]
        a, b = (fn(np.random.default_rng(7)) for _ in range(2))
        assert np.allclose(a, b)
    assert key.lock_vision_error(np.random.default_rng(3))[1] == 0.0  # in the door plane
