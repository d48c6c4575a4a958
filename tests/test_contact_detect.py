"""Minimum-contact detectors on simulated gripper closings (StickerMechanics + magpylib)."""

import magpylib as mp
import numpy as np
import pytest
from scipy.optimize import brentq

from _field import chip_bz
from magsticker.contact.detect import (SlopeChangeDetector, StepGradientDetector,
                                       ThresholdDetector)
from magsticker.errors import SaturationError
from magsticker.physics.mechanics import StickerMechanics, deformed_disc
from magsticker.units import MM, UT

R, BR, DEPTH, AMBIENT = 10 * MM, 4000 * UT, 2 * MM, 60 * UT
W_CONTACT = 30 * MM  # gripper width at first contact


class Closing:
    """Bz at the chip vs gripper width for a disc sticker on an object (hard or soft)."""

    def __init__(self, thickness, object_stiffness=None):
        self.t = thickness
        self.mech = StickerMechanics.disc(R, thickness, settling=0.3)
        self.k = object_stiffness  # N/m, None = rigid
        mag = mp.magnet.Cylinder(dimension=(2 * R, thickness), polarization=(0, 0, BR),
                                 position=(0, 0, -thickness / 2))
        self.gaps = np.linspace(0, 40 * MM, 161)
        self.s_gap = mag.getB(np.column_stack([0 * self.gaps, 0 * self.gaps, DEPTH + self.gaps]))[:, 2]
        self.deltas = np.linspace(0, 0.6 * thickness, 25)
        self.s_delta = np.array([chip_bz(deformed_disc(R, thickness, BR, d, self.mech), DEPTH)
                                 for d in self.deltas])

    def compression(self, squeeze):
        if self.k is None:
            return min(squeeze, self.deltas[-1])
        f = lambda d: self.mech.force_static(d) - self.k * (squeeze - d)  # noqa: E731
        return brentq(f, 0.0, min(squeeze, self.deltas[-1]))

    def signal(self, width):
        gap = (width - W_CONTACT) / 2  # symmetric gripper: each finger moves half
        if gap >= 0:
            return np.interp(gap, self.gaps, self.s_gap) + AMBIENT
        return np.interp(self.compression(-gap), self.deltas, self.s_delta) + AMBIENT

    def continuous(self, rng, noise_sd, speed=4 * MM, start=W_CONTACT + 16 * MM, end=W_CONTACT - 2 * MM):
        t = np.arange(0, (start - end) / speed, 0.01)
        w = start - speed * t
        s = np.array([self.signal(x) for x in w]) + rng.normal(0, noise_sd, len(t))
        return w, s, t

    def stepped(self, rng, noise_sd, step=2 * MM, per_step=20, start=W_CONTACT + 16 * MM,
                end=W_CONTACT - 4 * MM):
        w = np.repeat(np.arange(start, end - 1e-9, -step), per_step)
        s = np.array([self.signal(x) for x in w]) + rng.normal(0, noise_sd, len(w))
        return w, s, np.arange(len(w)) * 0.01


NOISE = 1.0 * UT


@pytest.fixture(scope="module")
def hard_t4():
    return Closing(4 * MM)


@pytest.fixture(scope="module")
def soft_t2():
    return Closing(2 * MM, object_stiffness=2000.0)  # a squeeze bottle: 2 N/mm


@pytest.fixture(scope="module")
def hard_t2():
    return Closing(2 * MM)


def test_authors_threshold_fires_on_the_approach_long_before_contact(hard_t2):
    rng = np.random.default_rng(1)
    w, s, t = hard_t2.continuous(rng, NOISE)
    ev = ThresholdDetector(13 * UT, NOISE).run(w, s, t)
    assert ev is not None and ev.width - W_CONTACT > 10 * MM  # fires with the fingers > 5 mm away


def test_slope_change_detector_finds_contact_on_a_soft_object(soft_t2):
    for seed in range(3):
        w, s, t = soft_t2.continuous(np.random.default_rng(seed), NOISE)
        ev = SlopeChangeDetector(NOISE).run(w, s, t)
        assert ev is not None
        assert -1.5 * MM < ev.width - W_CONTACT < 0.0  # within 1.5 mm of width after contact
        assert ev.confidence > 0.99


def test_slope_change_detector_finds_contact_on_a_hard_object_with_a_thick_sticker(hard_t4):
    w, s, t = hard_t4.continuous(np.random.default_rng(5), NOISE)
    ev = SlopeChangeDetector(NOISE).run(w, s, t)
    assert ev is not None and -1.5 * MM < ev.width - W_CONTACT < 0.0


def test_slope_change_detector_is_quiet_on_the_approach(hard_t2):
    for seed in range(3):
        w, s, t = hard_t2.continuous(np.random.default_rng(10 + seed), NOISE, end=W_CONTACT + 0.5 * MM)
        assert SlopeChangeDetector(NOISE).run(w, s, t) is None


def test_paper_step_rule_stops_at_near_zero_gradient_on_a_soft_object(soft_t2):
    w, s, t = soft_t2.stepped(np.random.default_rng(2), NOISE)
    ev = StepGradientDetector(NOISE).run(w, s, t)
    assert ev is not None and "gradient" in ev.rule
    assert -2.1 * MM <= ev.width - W_CONTACT <= 0.0  # the first step past contact


def test_saturated_sample_raises(soft_t2):
    det = SlopeChangeDetector(NOISE)
    det.reset()
    with pytest.raises(SaturationError):
        det.update(0.04, [0, 0, 1e-3], 0.0, saturated=True)
