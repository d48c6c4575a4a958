"""The fast world's gripper: series springs, the 20 N force grasp, lifting, the chip's field."""

from dataclasses import replace

import numpy as np
import pytest

from magsticker.clock import SimClock
from magsticker.errors import ConfigError, UnsafeMotionError
from magsticker.sim.grasp_world import GLASS_BOTTLE, KEY, SOLID_STIFFNESS, SQUEEZE_BOTTLE, GraspWorld, ObjectLoad
from magsticker.sim.gripper import HAND_STIFFNESS, SimGripper
from magsticker.units import MM, UT

FORCE_TOL = 1.0  # N: the grasp ends within this of its force (relaxation while it stands)


@pytest.fixture(scope="module")
def key_world():
    return GraspWorld("key", seed=1, trial_seed=0)


def test_field_is_continuous_at_first_contact_and_rises_with_compression(key_world):
    b = key_world.sticker_field_at(np.array([1e-6, 0.0, -1e-6, -0.5 * MM]))[:, 1]  # along the normal
    assert abs(b[0] - b[2]) < 0.05 * UT  # deformed truth at 0 compression = undeformed truth
    assert b[3] - b[1] > 3 * UT  # the T = 2 mm disc's signal rises with compression (paper)


def test_force_grasp_of_a_rigid_key_compresses_the_sticker_about_a_millimetre():
    w = GraspWorld("key", seed=1, trial_seed=0)
    assert w.gripper.grasp(KEY.width, force=20.0)
    assert abs(w.gripper.force() - 20.0) < FORCE_TOL
    # StickerMechanics: 20 N at 1 mm for T = 2 mm; loading runs 12 % above the backbone
    assert 0.85 * MM < w.load.delta < 1.0 * MM
    assert w.load.deformation == pytest.approx(w.gripper.force() / SOLID_STIFFNESS, rel=1e-3)  # rigid
    # the width the hand reports is short of the pads' by the hand's own deflection
    travel = w.load.delta + w.load.deformation + w.gripper.force() / HAND_STIFFNESS
    assert abs((KEY.width - w.gripper.width()) - travel) < 1e-6


def test_the_hand_deflects_in_series_and_a_rigid_hand_does_not():
    """A rigid block (the key without its sticker): the reported width at 20 N is short of
    the block by force / HAND_STIFFNESS, which is how a user measures it on a real hand
    (two forces, one block); with ``hand_stiffness=inf`` the old rigid hand."""
    block = replace(KEY, sticker=False)
    for k in (HAND_STIFFNESS, np.inf):
        load = ObjectLoad(block, None, hand_stiffness=k)
        g = SimGripper(SimClock(), load, width=block.width + 1 * MM)
        g.grasp(block.width, force=20.0)
        f = g.force()
        assert abs(f - 20.0) < 0.1
        assert (block.width - g.width()) == pytest.approx(f / k + f / SOLID_STIFFNESS, abs=1e-7)
    with pytest.raises(ConfigError, match="hand_stiffness"):
        ObjectLoad(block, None, hand_stiffness=0.0)


def test_squeeze_bottle_deforms_long_before_its_sticker_and_the_20N_grasp_crushes_it():
    w = GraspWorld("squeeze_bottle", seed=1, trial_seed=0)
    w.gripper.grasp(SQUEEZE_BOTTLE.width, force=20.0, epsilon_inner=0.05)
    d, delta, f = w.load.deformation, w.load.delta, w.gripper.force()
    assert abs(f - 20.0) < FORCE_TOL
    assert d == pytest.approx(f / SQUEEZE_BOTTLE.stiffness, rel=0.02)  # same force through both
    travel = d + delta + f / HAND_STIFFNESS  # bottle, sticker and hand in series
    assert abs(travel - (SQUEEZE_BOTTLE.width - w.gripper.width())) < 1e-6
    assert d > 10 * delta
    o = w.lift()
    assert o.held and o.crushed


def test_force_floor_the_hand_cannot_grasp_gently():
    w = GraspWorld("squeeze_bottle", seed=1, trial_seed=0)
    w.gripper.grasp(SQUEEZE_BOTTLE.width, force=5.0, epsilon_inner=0.05)
    assert w.gripper.force() > 19.0  # cannot feel below 20 N


def test_lift_slips_when_friction_is_below_weight():
    w = GraspWorld("glass_bottle", seed=1, trial_seed=0)
    w.gripper.move(GLASS_BOTTLE.width + 2 * MM)
    w.gripper.move(GLASS_BOTTLE.width - 0.1 * MM)  # about 0.5 N: 2 * 0.8 * F < 0.3 kg * g
    o = w.lift()
    assert o.lifted and not o.held and o.friction < o.weight


def test_hysteresis_unloading_force_is_lower_at_the_same_width():
    load = ObjectLoad(KEY, GraspWorld("key", seed=1).mechanics)
    clock = SimClock()
    g = SimGripper(clock, load, 6 * MM)
    g.move(KEY.width - 0.8 * MM, speed=0.001)
    f_load = g.force()
    g.move(KEY.width - 1.0 * MM, speed=0.001)
    g.move(KEY.width - 0.8 * MM, speed=0.001)
    assert g.force() < 0.9 * f_load


def test_bad_input_is_refused_and_changes_nothing(key_world):
    w = GraspWorld("key", seed=1)
    before = w.gripper.width()
    with pytest.raises(ConfigError):
        w.gripper.move(float("nan"))
    with pytest.raises(UnsafeMotionError):
        w.gripper.grasp(KEY.width, force=-1.0)
    assert w.gripper.width() == before
    with pytest.raises(ConfigError):
        GraspWorld("teapot")
    with pytest.raises(ConfigError):
        GraspWorld(GLASS_BOTTLE, open_width=0.05)


def test_continuous_closing_moves_the_fingers_as_the_magnetometer_is_read():
    w = GraspWorld(replace(KEY, sticker=False), seed=1)
    w.gripper.move_async(10 * MM, speed=0.01)
    widths = []
    for _ in range(20):
        w.magnetometer.read()
        widths.append(w.gripper.width())
    assert np.all(np.diff(widths) < 0)
    assert w.gripper.width() == pytest.approx(0.08 - 0.01 * w.clock.now(), abs=0.2 * MM)


# -- objects off the grasp centre: the first finger pushes them across the table ----------
from benchmarks.detection import ApproachSim  # noqa: E402


def _slow_closing(world, end, speed=0.5 * MM):
    g = world.gripper
    t0 = world.clock.now()
    g.move(end, speed)
    ts = np.linspace(t0, world.clock.now(), 3000)
    return g.width_at(ts), world.load.q_at(ts)


@pytest.mark.parametrize("offset", [0.6 * MM, -0.6 * MM])
def test_off_centre_key_is_pushed_by_the_first_finger_then_pinched(offset):
    w = GraspWorld("key", seed=1, offset=offset)
    W = w.object.width
    assert w.load.contact_width == pytest.approx(W + 1.2 * MM)
    w.gripper.move(W + 2 * MM, 0.02)
    assert not w.load.pinched
    wid, q = _slow_closing(w, W + 0.3 * MM)
    assert not w.load.pinched and w.lift().held is False  # one finger cannot lift it
    near = np.abs(wid - (W + 0.6 * MM)) < 0.01 * MM  # between first contact and the pinch
    if offset > 0:  # the sensing finger pushes: the sticker stays at the pad, barely compressed
        assert np.all(q[near] < 0) and np.all(q[near] > -0.05 * MM)
    else:  # the bare finger pushes the object toward the chip: the gap closes at the full rate
        assert np.allclose(q[near], wid[near] - W, atol=2e-6)


def test_off_centre_squeeze_bottle_is_held_once_pinched():
    w = GraspWorld("squeeze_bottle", seed=1, offset=0.5 * MM)
    w.gripper.move(w.object.width + 2 * MM, 0.02)
    w.gripper.grasp(w.object.width, force=20.0, epsilon_inner=0.05, epsilon_outer=0.05)
    assert w.load.pinched and w.lift().held


@pytest.mark.parametrize("name, offset", [("key", 0.4 * MM), ("squeeze_bottle", 0.7 * MM),
                                          ("glass_bottle", -0.5 * MM), ("glass_bottle", 0.0)])
def test_detection_bench_pad_position_is_the_worlds(name, offset):
    """The vectorized bench's closed form equals the world's stateful load on a slow closing."""
    w = GraspWorld(name, seed=1, offset=offset)
    W = w.object.width
    w.gripper.move(W + 2 * abs(offset) + 1 * MM, 0.02)
    wid, q = _slow_closing(w, W - 0.8 * MM)
    sim = ApproachSim(name, seed=1)
    qb = sim.pad_position(wid, W, offset, 0.5 * MM)
    assert np.max(np.abs(qb - q)) < 0.02 * MM


# -- a closing led by the sensing finger (the arm carries the hand at half the speed) ------
from magsticker.robots.base import LinearMotion  # noqa: E402
from magsticker.robots.pose import Pose  # noqa: E402


def _led_closing(world, end, speed=0.5 * MM):
    """Close to ``end`` while the arm carries the hand along the sensing pad's outward
    normal at half the closing speed (minimum_contact_grasp's ``lead``)."""
    g, arm = world.gripper, world.arm
    start = g.width()
    p = arm.pose()
    arm.move(LinearMotion(Pose(p.position + p.rotation[:, 2] * (start - end) / 2, p.rotation), speed / 2),
             asynchronous=True)
    return _slow_closing(world, end, speed)


@pytest.mark.parametrize("name, offset", [("key", 0.0), ("key", -1.0 * MM), ("glass_bottle", 1.2 * MM),
                                          ("squeeze_bottle", 0.0)])
def test_led_closing_the_sensing_finger_touches_first_wherever_the_object_stands(name, offset):
    """Centred, a symmetric closing touches with both fingers at once; led, the bare finger
    stands still, so the sensing finger closes its gap at the full rate and touches first,
    then pushes the object (the gap constant) to the bare finger: the bench's closed form
    for it is the world's."""
    w = GraspWorld(name, seed=1, offset=offset)
    W = w.object.width
    start = W + 4 * MM
    w.gripper.move(start, 0.02)
    x_bare = (w.arm.pose().position - w.center) @ w.normal - start / 2  # the bare finger's face
    wid, q = _led_closing(w, W - 0.8 * MM)
    # (the arm starts 50 ms after the fingers: KinematicArm.START_DELAY, 0.0125 mm here)
    assert w.load.touched_width == pytest.approx((start + W) / 2 + offset, abs=0.03 * MM)
    assert w.load.pinched and w.load.u < 0  # pushed toward the bare finger, then held
    # the bare finger stood still (but for the arm's 50 ms start: 0.0125 mm at this speed)
    assert (w.arm.pose().position - w.center) @ w.normal - w.gripper.width() / 2 == pytest.approx(x_bare, abs=0.02 * MM)
    free = (wid > w.load.touched_width + 0.01 * MM) & (wid < start - 0.05 * MM)  # the arm under way
    assert np.polyfit(wid[free], q[free], 1)[0] == pytest.approx(1.0, abs=1e-3)  # the full rate (not 0.5)
    sim = ApproachSim(name, seed=1)
    qb = sim.pad_position(wid, W, offset, 0.5 * MM, lead_start=start)
    assert np.max(np.abs(qb - q)) < 0.02 * MM


def test_an_arm_move_along_the_table_is_not_a_lift():
    w = GraspWorld("key", seed=1)
    p = w.arm.pose().position
    w.arm.move_to(p + np.array([0.0, 0.002, 0.0]), speed=0.01)
    assert w.outcome().lifted is False
    assert w.lift().lifted is True


def test_history_interpolation_reads_only_the_recent_part_and_gives_the_same_numbers():
    from magsticker.sim.gripper import interp_history

    rng = np.random.default_rng(0)
    t = list(np.cumsum(rng.uniform(0.0, 1.0, 1000)))
    t[400] = t[401]  # a repeated time, as a standing finger's history may have
    v = list(rng.normal(size=1000))
    for q in (np.array([t[500] + 0.3]), np.array([t[0] - 5.0, t[10]]), np.array([t[-1] + 9.0]),
              np.array([t[401]]), rng.uniform(-10.0, t[-1] + 10.0, 50), np.zeros(0)):
        assert np.array_equal(interp_history(q, t, v), np.interp(q, t, v))
