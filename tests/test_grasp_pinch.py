"""The pinch closing's first contact and pinch search: a gradual flattening, either sign."""

import numpy as np
import pytest

from magsticker.contact.closing import ClosingTrace
from magsticker.contact.detectors import KinkDetector
from magsticker.contact.kink import KinkPlan
from magsticker.contact.minimum_contact import MinimumContactConfig, Stop, minimum_contact_grasp
from magsticker.contact.pinch import FLAT_SPAN, FirstContact, _Pinch, _place_pinch
from magsticker.repro import fig3
from magsticker.sim.grasp_world import KEY, PLACEMENT_HALF_WIDTH, GraspWorld, placement_offset
from magsticker.units import MM, UT

SPEED, RATE, NOISE = 0.05 * MM, 240.0, 3.0 * UT  # Figure 3's closing and the chip's noise at that rate


def _approach(u: np.ndarray) -> np.ndarray:
    """A free approach: Bz rising ever faster as the sticker nears the chip (12 uT/mm at u = 4 mm)."""
    return 300 * UT + 1.1e-9 / (6.5 * MM - 0.5 * u) ** 2


def _first_contact(signal: np.ndarray, widths: np.ndarray) -> FirstContact:
    window, lags = KinkPlan().samples(SPEED, RATE)
    det = FirstContact(
        KinkDetector(NOISE, window=window, lags=lags, looks=len(widths), stride=32),
        ClosingTrace(),
        int(round(FLAT_SPAN / SPEED * RATE)),
    )
    for k, (w, s) in enumerate(zip(widths, signal)):
        det.trace.add(w, s, k / RATE)
        if det.update(w, np.array([0.0, 0.0, s]), k / RATE) is not None:
            break
    return det


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_touch_spread_over_a_millimetre_is_declared_as_a_slope_drop_near_it(seed):
    """The sensing finger's touch as the traces show it: the slope falls from the approach's
    to 0 over 1 mm (the sticker loads to the object's sliding force), then the push."""
    rng = np.random.default_rng(seed)
    u = np.arange(0, 7 * MM, SPEED / RATE)
    touch = 4 * MM
    slope = np.gradient(_approach(u), u)
    taper = np.clip(1 - (u - touch) / (1.0 * MM), 0, 1)  # 1 before the touch, 0 a millimetre after
    s = _approach(u[0]) + np.concatenate(
        [[0.0], np.cumsum(0.5 * (slope * taper)[1:] + 0.5 * (slope * taper)[:-1]) * np.diff(u)]
    )
    det = _first_contact(s + rng.normal(0, NOISE, len(u)), 70 * MM - u)
    assert det.kink_sign == -1  # by the kink test or, where too gradual for it, the flattening
    assert 70 * MM - (touch + 1.0 * MM) < det.kink_width < 70 * MM - (touch - 0.5 * MM)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_free_approach_declares_nothing(seed):
    rng = np.random.default_rng(seed)
    u = np.arange(0, 7 * MM, SPEED / RATE)
    det = _first_contact(_approach(u) + rng.normal(0, NOISE, len(u)), 70 * MM - u)
    assert det.kink_sign == 0 and not det.flattened


@pytest.mark.slow
def test_a_weak_sticker_pushed_by_the_bare_finger_stops_at_the_pinch():
    """Tuning rig 12, trial 0: the key stands 1.57 mm toward the bare finger, which pushes it
    toward the chip at the full closing rate (about 31 uT/mm); past the pinch this weak
    sticker's compression gives about 10 uT/mm, the slope falling over 0.6 mm. It used to
    fall back to the 20 N grasp (no pinch); now the pinch is found. The flattening declares
    it about 0.8 mm past it, so the window runs well into that bend: a quadratic up to the
    pinch and a line past it placed it 0.35 mm late and the grip was read low (7.3 N). A line
    and a ramp, which place it over a stretch before the window's end, land within 0.1 mm."""
    rig, trial = 12, 0
    offset = placement_offset(rig, trial, PLACEMENT_HALF_WIDTH)
    assert offset < -1.5 * MM  # the bare finger touches first
    w = GraspWorld(KEY, seed=rig, trial_seed=trial, rate_hz=fig3.PINCH_RATE_HZ, offset=offset)
    closing = fig3.default_closing("pinch", PLACEMENT_HALF_WIDTH, grip_force=fig3.GRIP_FORCE)
    r = minimum_contact_grasp(w.gripper, w.magnetometer, KEY.width, closing.for_width(KEY.width), arm=w.arm)
    o = w.outcome()
    assert r.stop is Stop.PINCH, r.reason
    assert abs(r.pinch_width - KEY.width) < 0.1 * MM  # the second finger touches at the key's width
    assert o.held and not o.crushed and o.grip_force < 5.0


@pytest.mark.parametrize("seed", range(4))
def test_a_flattening_declared_well_past_the_pinch_is_placed_with_a_line_and_a_ramp(seed):
    """A pinch 0.4 mm into the flattening's 1.2 mm window: the bare finger's push nears the pad
    at a gradient falling from 31 to 12 uT/mm, then the sticker's compression gives 10 uT/mm
    bending to 4 as it stiffens. A quadratic up to the pinch and a line past it absorbs that
    bend and places the pinch over 0.25 mm late; the line and ramp, which place it more than
    a stretch before the window's end, within 0.15 mm."""
    from magsticker.contact.kink import hinge_fit

    u = np.arange(0, 2 * FLAT_SPAN, SPEED / RATE)
    pinch, step = 0.4 * MM, int(round(5e-6 / SPEED * RATE))
    g = np.where(u < pinch, 12 + 19 * np.clip((pinch - u) / MM, 0, 1),
                 10 - 6 * np.clip((u - pinch) / (0.8 * MM), 0, 1)) * UT / MM
    s = 300 * UT + np.concatenate([[0.0], np.cumsum(0.5 * (g[1:] + g[:-1]) * np.diff(u))])
    s = s + np.random.default_rng(seed).normal(0, NOISE, len(u))
    c, _ = _place_pinch(_Pinch(len(u) - 1, 70 * MM - u[-1], 0.0, 1.0, 70 * MM - u, s, 1), step, True)
    assert abs(c - pinch) < 0.15 * MM
    quadratic, _, _ = hinge_fit(u, s, degree=2, step=step, line_after=True)
    assert quadratic - pinch > 0.25 * MM


def test_a_closing_on_nothing_finds_no_contact_and_crushes_nothing():
    """No object and the sticker's presence not asked (``presence_rise`` 0): the whole closing
    runs; the first-contact tests see only the ambient field and declare nothing, the grasp
    falls back to the hand's own, which closes on nothing."""
    w = GraspWorld("key", seed=1, trial_seed=0, open_width=0.02, rate_hz=fig3.PINCH_RATE_HZ, empty=True)
    cfg = MinimumContactConfig(
        "pinch",
        speed=0.5e-3,
        start_width=0.012,
        detector_options={"stride": 8},
        presence_rise=0.0,
        presence_margin=3e-3,
    )
    r = minimum_contact_grasp(w.gripper, w.magnetometer, w.object.width, cfg, arm=w.arm)
    assert r.stop is Stop.NO_CONTACT and r.used_baseline and "no contact detected" in r.reason
    o = w.outcome()
    assert not o.held and not o.crushed
    assert w.gripper.force() == 0.0


def test_hinge_fit_held_to_a_drop_places_a_two_stage_touch_near_it():
    """The sensing finger's touch as a flattening leaves it: the slope halves as the sticker
    loads (0.54 mm of closing), then falls to 0 as the object slides. One free hinge over a
    quadratic takes the bend for a slope rise 0.5 mm or more early; held to a drop
    (``sign=-1``) it lands between the two stages, within 0.3 mm after the touch."""
    from magsticker.contact.kink import hinge_fit
    from magsticker.errors import ConfigError

    u = np.arange(0, 2.1 * MM, SPEED / RATE)
    c1 = 1.2 * MM
    clean = 300 * UT + 10e-3 * u - 5e-3 * np.maximum(u - c1, 0) - 5e-3 * np.maximum(u - c1 - 0.54 * MM, 0)
    for seed in range(3):
        s = clean + np.random.default_rng(seed).normal(0, NOISE, len(u))
        c, _, a = hinge_fit(u, s, degree=2, step=24)
        assert a > 0 and c < c1 - 0.4 * MM
        c, _, a = hinge_fit(u, s, degree=2, step=24, sign=-1)
        assert a < 0 and 0 <= c - c1 < 0.3 * MM
    with pytest.raises(ConfigError, match="sign"):
        hinge_fit(u, clean, sign=2)


def test_the_pads_approach_gradient_from_the_closing_before_the_touch():
    from magsticker.contact.pinch import APPROACH_SPAN, approach_gradient

    tr = ClosingTrace()
    u = np.arange(0, 3.0 * MM, SPEED / RATE)
    for k, x in enumerate(u):  # 20 uT per mm of closing, then flat past 2 mm
        tr.add(70 * MM - x, 300 * UT + 20e-3 * min(x, 2.0 * MM), k / RATE)
    touch = 68 * MM
    assert approach_gradient(tr, touch, np.inf, 1.0) == pytest.approx(20e-3, rel=1e-6)
    assert approach_gradient(tr, touch, np.inf, 0.5) == pytest.approx(40e-3, rel=1e-6)  # the pad's half
    assert approach_gradient(tr, touch, touch + APPROACH_SPAN, 1.0) == pytest.approx(20e-3, rel=1e-6)
    assert np.isnan(approach_gradient(tr, touch, touch + 0.1 * MM, 1.0))  # too little approach between the kinks


def test_a_soft_bodys_low_slope_no_longer_reads_as_the_target_grip():
    """Past the pinch of the squeeze bottle the wall takes about three quarters of the closing:
    the slope alone makes the sticker's gain a quarter of what it is and the grip 3 N too
    early; with the gain held at the floor the same rise reads as the smaller grip it is."""
    from magsticker.contact.grip_stop import GripForce, _force_from

    g = GripForce(3.0)
    gain = 20 * UT / MM
    delta = g.compression(0.6)  # a rise that is only 0.6 N of the sticker's compression
    force, est = _force_from(gain * delta, 0.25 * gain, g)
    assert force > 2.5 and est < 0.35 * gain  # over four times the grip it is
    force, est = _force_from(gain * delta, 0.25 * gain, g, min_gain=gain)
    assert force == pytest.approx(0.6, abs=0.05) and est == pytest.approx(gain)


@pytest.mark.slow
def test_a_flattening_touch_is_placed_near_it_and_the_glass_bottle_held():
    """Tuning rig 19, trial 0: the glass bottle stands 1.32 mm toward the sensing finger; its
    touch bends the slope too gradually for the kink test and the flattening fires about
    0.4 mm past it. Placed on the kink window alone (a quadratic) it was 0.54 mm early, the
    rise from there counted the approach too and the 3 N stop eased to 2.1 N."""
    rig, trial = 19, 0
    offset = placement_offset(rig, trial, PLACEMENT_HALF_WIDTH)
    assert offset > 1.0 * MM
    w = GraspWorld("glass_bottle", seed=rig, trial_seed=trial, rate_hz=fig3.PINCH_RATE_HZ, offset=offset)
    closing = fig3.default_closing("pinch", PLACEMENT_HALF_WIDTH, grip_force=fig3.GRIP_FORCE)
    r = minimum_contact_grasp(w.gripper, w.magnetometer, w.object.width, closing.for_width(w.object.width),
                              arm=w.arm)
    o = w.outcome()
    assert r.stop is Stop.PINCH and "gradually" in r.reason, r.reason
    assert abs(r.first_contact_width - w.load.contact_width) < 0.15 * MM
    assert o.held and 2.5 < o.grip_force < 5.0


@pytest.mark.slow
def test_the_newton_stop_holds_the_squeeze_bottle_pushed_by_the_bare_finger():
    """Tuning rig 7's strong sticker, the squeeze bottle 1.1 mm toward the bare finger: past
    the pinch the wall takes most of the closing, and the slope there made the 3 N stop end
    at 0.49 N (it needs 0.92). The gain floor from the pad's own approach keeps it closing."""
    rig, offset = 7, -1.1 * MM
    w = GraspWorld("squeeze_bottle", seed=rig, trial_seed=0, rate_hz=fig3.PINCH_RATE_HZ, offset=offset)
    closing = fig3.default_closing("pinch", PLACEMENT_HALF_WIDTH, grip_force=fig3.GRIP_FORCE)
    r = minimum_contact_grasp(w.gripper, w.magnetometer, w.object.width, closing.for_width(w.object.width),
                              arm=w.arm)
    o = w.outcome()
    assert r.stop is Stop.PINCH, r.reason
    assert o.held and not o.crushed and o.grip_force > 1.2, r.reason


def test_a_pinch_after_the_full_rate_approach_is_placed_with_a_line_past_it():
    """Tuning rig 1's sticker as the sensing pad nears it at the full closing rate (the bare
    finger pushed), then compressed (0.8 of the closing): the pinch 1 mm into the window,
    which ends 0.05 mm past it. A quadratic carried on past the kink places it 0.5 mm or more
    early on some noise draws, its Bz low by over 10 uT (a grip read several times what it
    is); a quadratic up to the kink and a line past it (``line_after``) within 0.06 mm, its
    Bz within 1.2 uT, on every draw."""
    from magsticker.contact.kink import hinge_fit

    w = GraspWorld(KEY, seed=1, trial_seed=0, rate_hz=RATE)
    rot = w.arm.pose().rotation @ w.sensor_truth.chip_in_pad.rotation
    table = w.field_table
    assert table is not None
    bz = (table.b @ rot)[:, 2]
    u = np.arange(0, 1.05 * MM, SPEED / RATE)  # closing since the window's start
    pinch = 1.0 * MM
    clean = np.interp(np.where(u < pinch, pinch - u, -0.8 * (u - pinch)), table.q, bz)
    at_pinch = float(np.interp(0.0, table.q, bz))
    early = []
    for seed in range(8):
        s = clean + np.random.default_rng(seed).normal(0, NOISE, len(u))
        c, at, _ = hinge_fit(u, s, degree=2, step=24)
        early.append((pinch - c, at_pinch - at))
        c, at, _ = hinge_fit(u, s, degree=2, step=24, line_after=True)
        assert abs(c - pinch) < 0.06 * MM and abs(at - at_pinch) < 1.2 * UT, seed
    assert any(d > 0.5 * MM and e > 10 * UT for d, e in early)


@pytest.mark.slow
def test_a_sticker_blind_to_its_compression_is_gripped_not_released():
    """Tuning rig 5's sticker: Bz changes by under 1 uT per mm of its compression, and its
    field flattens near the chip. The key 0.83 mm toward the bare finger: the pinch placed
    0.52 mm early counted the approach's last 4 uT as compression, the 3 N stop fired before
    the pads met and released the key (0 N). Placed with a line past it, no rise comes; the
    fallback's wait ends where the nominal sticker would reach 20 N."""
    w = GraspWorld(KEY, seed=5, trial_seed=0, rate_hz=fig3.PINCH_RATE_HZ, offset=-0.83 * MM)
    closing = fig3.default_closing("pinch", PLACEMENT_HALF_WIDTH, grip_force=fig3.GRIP_FORCE)
    r = minimum_contact_grasp(w.gripper, w.magnetometer, KEY.width, closing.for_width(KEY.width), arm=w.arm)
    o = w.outcome()
    assert r.stop is Stop.PINCH and "20 N" in r.reason, r.reason
    assert r.pinch_width - KEY.width < 0.4 * MM  # 0.52 mm early before
    assert o.held and not o.crushed and 3.0 < o.grip_force < 20.0
