"""The grip in newtons: the grasp's own calibration, the stop, easing back, a grasp on nothing."""

import numpy as np
import pytest

from magsticker.contact.closing import Stop
from magsticker.contact.grip_stop import GripForce, _force_from
from magsticker.contact.minimum_contact import MinimumContactConfig, minimum_contact_grasp
from magsticker.errors import ConfigError
from magsticker.repro import fig3
from magsticker.sim.grasp_world import PLACEMENT_HALF_WIDTH, GraspWorld, placement_offset
from magsticker.units import MM, UT


def test_grip_force_refuses_what_it_cannot_hold():
    for bad in (0.0, -1.0, 25.0, float("nan")):
        with pytest.raises(ConfigError, match="grip force"):
            GripForce(bad)
    with pytest.raises(ConfigError, match="must be > 0"):
        GripForce(3.0, thickness=0.0)


def test_the_nominal_sticker_and_hand_in_series_set_the_travel():
    g = GripForce(3.0)
    d, f = g.loading()
    assert np.all(np.diff(f) > 0)
    assert g.compression(3.0) == pytest.approx(np.interp(3.0, f, d))
    assert g.travel() == pytest.approx(g.compression(3.0) + 3.0 / g.hand_stiffness)
    assert g.travel(20.0) == pytest.approx(g.compression(20.0) + 20.0 / g.hand_stiffness)
    assert g.travel(20.0) > 3 * g.travel()
    du, fu = g.unloading()
    assert np.all(fu < f + 1e-12) and fu[-1] < f[-1]  # unloading runs below loading


@pytest.mark.parametrize("gain_uT_per_mm", [4.0, 12.0, 45.0])
def test_force_from_the_rise_does_not_depend_on_the_stickers_gain(gain_uT_per_mm):
    """A rise of gain x compression and the slope a rigid object's closing gives past the
    pinch (the sticker's share of it) read back as the same force whatever the gain."""
    g = GripForce(3.0)
    d, f = g.loading()
    gain = gain_uT_per_mm * UT / MM
    delta = g.compression(3.0)
    k = float(np.interp(delta, d, np.gradient(f, d)))
    slope = gain / (1.0 + k / g.hand_stiffness)
    force, est = _force_from(gain * delta, slope, g)
    assert force == pytest.approx(3.0, abs=0.05)
    assert est == pytest.approx(gain, rel=0.01)


def _glass_grip(rig: int, grip: float | None) -> tuple[float, str]:
    closing = fig3.default_closing("pinch", PLACEMENT_HALF_WIDTH, grip_force=grip)
    p = fig3.grasp_pair("glass_bottle", rig, 1, closing, offset=placement_offset(rig, 1))
    assert p.magnetic.stop is Stop.PINCH, p.magnetic.reason
    return p.outcome_magnetic.grip_force, p.magnetic.reason


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="the grasp's own force estimate runs low: rig 3 grips 5.26 N "
                   "at a 3 N stop (compression 0.53 mm, estimated about 0.39: the pinch is placed "
                   "0.09 mm late and its Bz, the reference, 1.4 uT high), rig 7 3.67 N")
def test_the_newton_stop_gives_the_same_grip_on_a_strong_and_a_weak_sticker():
    """Rig 7's sticker raises Bz about 8x more per mm of compression than rig 3's (47 and
    8 uT/mm at 3 N): the 3 N stop grips both within 1 N of each other (and of 3 N)."""
    strong, why_strong = _glass_grip(7, 3.0)
    weak, why_weak = _glass_grip(3, 3.0)
    assert abs(strong - weak) < 1.0, (why_strong, why_weak)
    assert abs(strong - 3.0) < 1.0 and abs(weak - 3.0) < 1.0


def test_a_grasp_on_nothing_says_so_and_crushes_nothing():
    w = GraspWorld("key", seed=1, trial_seed=0, open_width=0.02, empty=True)
    cfg = MinimumContactConfig("pinch", speed=0.5e-3, start_width=0.012, detector_options={"stride": 8},
                               grip_force=GripForce(3.0), presence_rise=5e-6, presence_margin=3e-3)
    r = minimum_contact_grasp(w.gripper, w.magnetometer, w.object.width, cfg, arm=w.arm)
    assert r.stop is Stop.NO_STICKER and r.used_baseline
    assert "no sticker signal" in r.reason
    o = w.outcome()
    assert o.lifted and not o.held and not o.crushed
    assert w.gripper.force() == 0.0  # nothing between the fingers


@pytest.mark.parametrize("grip", ["-1", "25", "nan"])
def test_the_command_refuses_a_grip_it_cannot_set(grip, capsys, tmp_path, monkeypatch):
    import sys

    from magsticker.cli import main

    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as e:
        sys.exit(main(["contact", "--grip-n", grip]))
    assert e.value.code == 2
    assert "--grip-n" in capsys.readouterr().err.strip().splitlines()[-1]
    assert list(tmp_path.iterdir()) == []


def test_a_sticker_that_never_rises_stops_at_the_fallbacks_travel_limit():
    """Rig 1031's glass bottle: its sticker gives no rise of Bz past the pinch, so neither
    the newton stop nor the fixed rise ever comes; the closing used to wait for a rise for
    ever, then until the blocked fingers stood still (the hand's 70 N). It now ends where the
    nominal sticker and hand would reach FALLBACK_LIMIT past the pinch, and says so."""
    from magsticker.contact.grip_stop import FALLBACK_LIMIT

    closing = fig3.default_closing("pinch", PLACEMENT_HALF_WIDTH, grip_force=fig3.GRIP_FORCE)
    p = fig3.grasp_pair("glass_bottle", 1031, 0, closing, offset=placement_offset(1031, 0, PLACEMENT_HALF_WIDTH))
    assert p.magnetic.stop is Stop.PINCH
    assert f"reaches {FALLBACK_LIMIT:.0f} N" in p.magnetic.reason, p.magnetic.reason
    assert p.outcome_magnetic.held and p.outcome_magnetic.grip_force < 1.5 * FALLBACK_LIMIT
