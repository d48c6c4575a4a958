"""The key task in the MuJoCo world: the ring with the empty hand, the disc, insert, turn."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("franky_sim")

from magsticker.errors import EstimateError, UnsafeMotionError
from magsticker.repro import demos
from magsticker.repro.demos import key as key_demo
from magsticker.sim.mujoco.magnetometer import WorldClock
from magsticker.spec.perception import Perception
from magsticker.tasks import key

RING_TOL_MM = 0.5  #: the ring's centre in the door plane (the keyway's clearance per side)
GRASP_X_TOL_MM = 0.5  #: the chip across the blade's axis at the grasp (the same clearance)
INSERTION_TOL_MM = 0.5  #: the blade against the keyway's axis before the insertion, x and z
ENTERED_MM = 22.0  #: the tip past the ring's face after the 25 mm insertion
UNLOCKED_DEG = 170.0  #: the plug's turn (the key turns 180 degrees; the slot's play takes a few)
TWO_CM_OFF = Perception(lateral_min=0.020, lateral_max=0.020)  #: the camera 20 mm off in a random direction


def test_a_camera_20_mm_off_still_localizes_inserts_and_unlocks_in_the_physics_world():
    """One magnetic run (model on the ring and the disc) of the demo's first trial, the
    camera 20 mm off on both the key and the lock, the arm reporting its belief; scored from
    the simulation's truth."""
    r = key_demo.run_trial(demos.trial_seed(1, 0), baseline=False, perception=TWO_CM_OFF)
    assert r.status == "ok", r.reason
    m = r.metrics
    assert m["vision_error_mm"] == pytest.approx(20.0) and m["lock_vision_error_mm"] == pytest.approx(20.0, abs=0.1)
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


def test_the_camera_gives_the_ring_on_the_fitted_door_plane_and_the_disc_in_the_table_plane():
    disc, ring = np.array([0.45, 0.27, 0.0043]), np.array([0.45, 0.1315, 0.25])
    for s in range(50):
        seen = key_demo.see_key_and_lock(Perception(), disc, ring, np.random.default_rng(s))
        assert 5e-3 - 1e-9 <= np.linalg.norm((seen.disc - disc)[:2]) <= 20e-3 + 1e-9 and seen.disc[2] == disc[2]
        assert 5e-3 - 1e-3 <= np.linalg.norm((seen.ring - ring)[[0, 2]]) <= 20e-3 + 1e-3
        assert abs(seen.ring[1] - ring[1]) < 4e-3  # the door's depth from the plane fit, not the truth
    a, b = (key_demo.see_key_and_lock(Perception(), disc, ring, np.random.default_rng(7)) for _ in range(2))
    assert np.allclose(a.ring, b.ring) and np.allclose(a.disc, b.disc)
    depths = [key_demo.see_key_and_lock(Perception(), disc, ring, np.random.default_rng(s)).ring[1] for s in range(50)]
    assert np.std(depths) > 1e-5


def test_no_disc_in_sight_refuses_before_any_grasp_and_moves_nothing_toward_a_guess():
    """The key 'seen' 100 mm along the table edge from where it is: the disc's localization
    finds nothing on its own line and the one beyond it, and its next search line, over the
    table, is refused before it starts (it would bring the hand's housing onto the bow); the
    task refuses and neither closes the hand nor goes down toward the key; the key has not
    moved."""
    w, arm, gripper, mag = key_demo.make_world(demos.trial_seed(1, 0))
    disc = w.sticker_poses()["key"].position.copy()
    key0 = w.object_pose("key").position.copy()
    seen = key.disc_scan_start(disc + np.array([-0.10, 0.0, 0.0]))
    gripper.move(0.08, 0.1)
    arm.place(key.disc_scan_pose(seen))
    width0, scan = gripper.width(), key.disc_scan_pose(seen).position
    with pytest.raises(EstimateError) as e:
        key.pick(arm, gripper, mag, WorldClock(w), seen, "model")
    assert e.value.status == "failed" and "bow" in e.value.reason
    here = arm.pose().position
    assert abs(gripper.width() - width0) < 1e-3 and here[2] >= scan[2] - 1e-3
    assert np.linalg.norm(w.object_pose("key").position - key0) < 1e-4


def test_the_axial_view_is_a_rotation_that_hands_the_chips_y_to_the_paper_method_as_bz():
    class _One:
        def read(self, timeout=1.0):
            from magsticker.sensors.base import Sample

            return Sample(t=0.0, field=np.array([1.0, 2.0, 3.0]))

    s = key._AxialAsBz(_One()).read()
    assert s.field[2] == 2.0 and np.linalg.norm(s.field) == pytest.approx(np.linalg.norm([1.0, 2.0, 3.0]))


def test_the_discs_passes_never_bring_the_hands_housing_onto_the_keys_bow():
    """Rig 1019, a camera 15 mm off across the blade: the disc's fit suspects a second
    sticker toward the table and the localizer's look over it would take the pad to
    y = 237 mm, where the hand's housing (37 mm behind the pad) pushes the bow's end
    (edge + 30 mm): the key turned 35 degrees and was grasped askew, 13 mm off the keyway.
    The passes now stay beyond ``DISC_SCAN_MIN_Y``; the key does not move until the grasp."""
    w, arm, gripper, mag = key_demo.make_world(3549136632, 1019)
    disc = w.sticker_poses()["key"].position.copy()
    key0 = w.object_pose("key")
    seen = key.disc_scan_start(disc + np.array([-0.01509, -0.003, 0.0]))
    gripper.move(0.08, 0.1)
    arm.place(key.disc_scan_pose(seen))
    targets: list[float] = []
    move = arm.move

    def logged(motion, asynchronous=False):
        targets.append(float(motion.target.position[1]))
        move(motion, asynchronous)

    arm.move = logged  # type: ignore[method-assign]
    grasp = key.pick(arm, gripper, mag, WorldClock(w), seen, "model")
    assert min(targets) >= key.DISC_SCAN_MIN_Y - 1e-9
    k = w.object_pose("key")
    blade = k.rotation @ np.array([0.0, -1.0, 0.0])
    assert abs(np.degrees(np.arctan2(blade[0], -blade[1]))) < 1.0  # not turned (35 degrees before)
    assert np.linalg.norm((k.position - key0.position)[:2]) < 0.5e-3  # lifted straight up
    assert grasp.held and abs(grasp.chip_xy[0] - disc[0]) < GRASP_X_TOL_MM * 1e-3  # across the blade


def test_the_keep_out_refuses_a_move_toward_the_table_before_the_arm_moves():
    moved = []

    class _Arm:
        default_speed = 0.01

        def pose(self):
            return key.Pose(np.array([0.4, 0.27, 0.014]), key.PAD_DOWN)

        def move(self, motion, asynchronous=False):
            moved.append(motion.target.position.copy())

    guard = key._KeepBeyond(_Arm(), key.DISC_SCAN_MIN_Y)
    guard.move_to([0.4, key.DISC_SCAN_MIN_Y + 1e-3, 0.014])
    with pytest.raises(UnsafeMotionError, match="bow"):
        guard.move_to([0.4, key.DISC_SCAN_MIN_Y - 1e-3, 0.014])
    assert len(moved) == 1 and guard.pose().position[1] == 0.27
