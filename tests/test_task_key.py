"""The key task in the MuJoCo world: the ring with the empty hand, the disc, insert, turn."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("franky_sim")

from magsticker.errors import EstimateError
from magsticker.repro import demos
from magsticker.repro.demos import key as key_demo
from magsticker.tasks import key

RING_TOL_MM = 0.5  #: the ring's centre in the door plane (the keyway's clearance per side)
GRASP_X_TOL_MM = 0.5  #: the chip across the blade's axis at the grasp (the same clearance)
INSERTION_TOL_MM = 0.5  #: the blade against the keyway's axis before the insertion, x and z
ENTERED_MM = 22.0  #: the tip past the ring's face after the 25 mm insertion
UNLOCKED_DEG = 170.0  #: the plug's turn (the key turns 180 degrees; the slot's play takes a few)


def test_one_trial_localizes_inserts_and_unlocks_in_the_physics_world():
    """One magnetic run (model on the ring and the disc) of the demo's first trial, scored
    from the simulation's truth."""
    r = key_demo.run_trial(demos.trial_seed(1, 0), baseline=False)
    assert r.status == "ok", r.reason
    m = r.metrics
    assert m["ring_error_mm"] < RING_TOL_MM
    assert m["held"] and m["grasp_error_x_mm"] < GRASP_X_TOL_MM
    assert m["insertion_error_x_mm"] < INSERTION_TOL_MM and m["insertion_error_z_mm"] < INSERTION_TOL_MM
    assert m["tip_depth_mm"] >= ENTERED_MM and m["entered"] and r.success
    assert m["turned_deg"] == pytest.approx(180.0) and m["plug_turn_deg"] >= UNLOCKED_DEG and m["unlocked"]
    assert set(r.trace.signals) == {"Bx", "By", "Bz"} and len(r.trace.x) > 500


def test_no_ring_in_sight_refuses_and_the_arm_stays_at_the_scan():
    """A lock 'seen' 120 mm from where it is: the ring's localization finds nothing and the
    task refuses (not_found); the arm is not sent anywhere after it."""
    w, arm, gripper, mag = key_demo.make_world(demos.trial_seed(1, 0))
    ring = w.sticker_poses()["lock"].position.copy()
    seen = ring + np.array([0.12, 0.0, 0.0])
    gripper.move(key.RING_SCAN_WIDTH, 0.1)
    arm.place(key.ring_scan_pose(seen))
    with pytest.raises(EstimateError) as e:
        key.locate_lock(arm, mag, seen, "model")
    assert e.value.status == "not_found"
    # the search passes stay within +-50 mm of the start in the door plane, at its standoff
    here = arm.pose().position
    start = key.ring_scan_pose(seen).position
    assert abs(here[1] - start[1]) < 1e-3 and np.all(np.abs((here - start)[[0, 2]]) <= 0.05 + 1e-3)


def test_vision_errors_are_within_their_stated_ranges_and_seeded():
    for fn, rng_range in ((key_demo.vision_error, key_demo.VISION_ERROR),
                          (key_demo.lock_vision_error, key_demo.LOCK_VISION_ERROR)):
        errs = [np.linalg.norm(fn(np.random.default_rng(s))) for s in range(200)]
        assert min(errs) >= rng_range[0] and max(errs) <= rng_range[1]
        a, b = (fn(np.random.default_rng(7)) for _ in range(2))
        assert np.allclose(a, b)
    assert key_demo.lock_vision_error(np.random.default_rng(3))[1] == 0.0  # in the door plane


def test_the_axial_view_is_a_rotation_that_hands_the_chips_y_to_the_paper_method_as_bz():
    class _One:
        def read(self, timeout=1.0):
            from magsticker.sensors.base import Sample

            return Sample(t=0.0, field=np.array([1.0, 2.0, 3.0]))

    s = key._AxialAsBz(_One()).read()
    assert s.field[2] == 2.0 and np.linalg.norm(s.field) == pytest.approx(np.linalg.norm([1.0, 2.0, 3.0]))
