"""Minimum-contact detectors on simulated gripper closings (StickerMechanics + magpylib)."""

import magpylib as mp
import numpy as np
import pytest
from _field import chip_bz
from scipy.optimize import brentq

from magsticker.contact.detectors import SlopeChangeDetector, StepGradientDetector, ThresholdDetector
from magsticker.errors import ConfigError, SaturationError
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
        f = lambda d: self.mech.force_static(d) - self.k * (squeeze - d)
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


# -- KinkDetector (ours): the slope-change test at a few lags from running sums ----------
from benchmarks.detection import ApproachSim, run_object  # noqa: E402
from magsticker.contact.detectors import KinkDetector  # noqa: E402
from magsticker.contact.kink import KinkPlan, hinge_statistics, kink_threshold, last_hinge_statistics  # noqa: E402


def test_hinge_statistic_is_the_least_squares_t_value_of_a_hinge_over_a_quadratic():
    rng = np.random.default_rng(0)
    u = np.linspace(0.0, 3.0, 900)
    s = 5 + 13 * u - 2 * u**2 + rng.normal(0, 3.0, len(u))
    window, lags = 400, (50, 150)
    z = hinge_statistics(u, s, window, lags, 3.0)
    assert np.isnan(z[: window - 1]).all() and np.isfinite(z[window - 1:]).all()
    for i in (window - 1, 700, len(u) - 1):
        uu, ss = u[i - window + 1: i + 1], s[i - window + 1: i + 1]
        for j, m in enumerate(lags):
            x = np.column_stack([np.ones(window), uu, uu**2, np.maximum(0, uu - uu[window - m])])
            b = np.linalg.lstsq(x, ss, rcond=None)[0]
            t = b[3] / (3.0 * np.sqrt(np.linalg.inv(x.T @ x)[3, 3]))
            assert z[i, j] == pytest.approx(t, rel=1e-6, abs=1e-8)


def test_hinge_statistic_is_standard_normal_on_noise_and_grows_with_a_slope_change():
    rng = np.random.default_rng(3)
    u = np.linspace(0.0, 20.0, 40000)
    z = hinge_statistics(u, 7 * u + rng.normal(0, 2.0, len(u)), 800, (100,), 2.0)[:, 0]
    z = z[np.isfinite(z)]
    assert abs(z.mean()) < 0.1 and 0.9 < z.std() < 1.1
    kinked = 7 * u - 100.0 * np.maximum(0, u - 10.0)  # noise-free, slope 7 -> -93 at u = 10
    zk = hinge_statistics(u, kinked, 800, (100,), 2.0)[:, 0]
    i = np.searchsorted(u, 10.0) + 99  # the window whose lag-100 kink sits at u = 10
    assert zk[i] < -5 and abs(zk[i - 2000]) < 1e-6


@pytest.mark.parametrize("degree", [1, 2, 3])
def test_the_online_test_is_the_last_row_of_the_full_one(degree):
    rng = np.random.default_rng(degree)
    for n, lags in ((600, (40, 90, 130)), (7200, (480, 720, 960, 1200))):
        u = np.cumsum(rng.uniform(0.0, 1e-6, n))
        for kink in (0.0, 0.02):
            s = 1e-5 * np.sin(3e3 * u) + kink * np.maximum(u - u[n // 2], 0.0) + rng.normal(0, 1e-6, n)
            full = hinge_statistics(u, s, n, lags, 1e-6, degree=degree)[-1]
            last = last_hinge_statistics(u, s, lags, 1e-6, degree=degree)
            assert last.shape == (len(lags),)
            np.testing.assert_allclose(last, full, rtol=1e-8, atol=1e-8)
    with pytest.raises(ConfigError):
        last_hinge_statistics(u[:100], s[:100], (120,), 1e-6)


def test_kink_threshold_follows_bonferroni():
    assert kink_threshold(1e-4, 1) == pytest.approx(3.891, abs=1e-3)
    assert kink_threshold(1e-4, 1000) > kink_threshold(1e-4, 10)
    with pytest.raises(ConfigError):
        kink_threshold(0.0, 10)


@pytest.fixture(scope="module")
def bottle_sim():
    return ApproachSim("squeeze_bottle", seed=1, digital_filter=4, rate_hz=240.0)


def test_kink_detector_online_equals_recorded_trace_and_finds_the_bottle_within_0_3_mm(bottle_sim):
    rng = np.random.default_rng(4)
    wc, _, g = bottle_sim.draw(rng)
    w, bz, t, _ = bottle_sim.continuous(rng, wc, g, 0.05 * MM)
    window, lags = KinkPlan().samples(0.05 * MM, 240.0)
    det = KinkDetector(bottle_sim.noise_z, window=window, lags=lags, looks=len(w))
    ev = det.run(w, bz, t)
    assert ev is not None and -0.3 * MM <= ev.width - wc <= 0.0
    assert ev.confidence > 0.999 and "slope change down" in ev.rule
    det.reset()  # online: fed sample by sample from a full window before the event on
    k0 = ev.index - window - 20
    online = None
    for k in range(k0, len(w)):
        online = det.update(w[k], bz[k], t[k])
        if online is not None:
            break
    assert online is not None and k == ev.index and online.width == ev.width


def test_kink_detector_bench_no_false_detection_and_rigid_contact_is_invisible_here(bottle_sim):
    r = run_object(bottle_sim, 4, 0.05 * MM, stepped=True)
    assert r["ours"]["false_detections"] == 0 and r["ours"]["within_0.3mm"] == 4
    assert r["threshold"]["false_detections"] == 4  # the authors' rule fires on the approach
    key = ApproachSim("key", seed=1, digital_filter=4, rate_hz=240.0)
    rk = run_object(key, 3, 0.05 * MM, stepped=False)
    assert rk["ours"]["false_detections"] == 0  # never before contact (it misses it instead)


def test_kink_detector_quiet_on_noise_alone_and_refuses_saturation():
    rng = np.random.default_rng(8)
    det = KinkDetector(3e-6, window=300, lags=(40, 80), looks=5000)
    w = np.linspace(0.07, 0.06, 5000)
    assert det.run(w, 50e-6 + rng.normal(0, 3e-6, len(w)), np.arange(len(w)) * 0.01) is None
    det.reset()
    with pytest.raises(SaturationError):
        det.update(0.04, [0, 0, 1e-3], 0.0, saturated=True)
    with pytest.raises(ConfigError):
        KinkDetector(3e-6, window=50, lags=(60,))


def test_hinge_statistic_degree_1_is_the_t_value_of_a_hinge_over_a_line():
    rng = np.random.default_rng(1)
    u = np.linspace(0.0, 2.0, 600)
    s = 3 + 4 * u + rng.normal(0, 2.0, len(u))
    window, lags = 300, (40, 120)
    z = hinge_statistics(u, s, window, lags, 2.0, degree=1)
    for i in (window - 1, len(u) - 1):
        uu, ss = u[i - window + 1: i + 1], s[i - window + 1: i + 1]
        for j, m in enumerate(lags):
            x = np.column_stack([np.ones(window), uu, np.maximum(0, uu - uu[window - m])])
            b = np.linalg.lstsq(x, ss, rcond=None)[0]
            assert z[i, j] == pytest.approx(b[2] / (2.0 * np.sqrt(np.linalg.inv(x.T @ x)[2, 2])), rel=1e-6)
    with pytest.raises(ConfigError):
        hinge_statistics(u, s, window, lags, 2.0, degree=4)


def test_hinge_statistic_degree_3_is_the_t_value_of_a_hinge_over_a_cubic():
    rng = np.random.default_rng(5)
    u = np.linspace(0.0, 6.0, 3000)
    s = 3 + 13 * u - 1.2 * u**2 + 0.1 * u**3 + rng.normal(0, 3.0, len(u))
    window, lags = 1200, (100, 300)
    z = hinge_statistics(u, s, window, lags, 3.0, degree=3)
    for i in (window - 1, 2100, len(u) - 1):
        uu, ss = u[i - window + 1: i + 1], s[i - window + 1: i + 1]
        for j, m in enumerate(lags):
            x = np.column_stack([uu**p for p in range(4)] + [np.maximum(0, uu - uu[window - m])])
            b = np.linalg.lstsq(x, ss, rcond=None)[0]
            assert z[i, j] == pytest.approx(b[4] / (3.0 * np.sqrt(np.linalg.inv(x.T @ x)[4, 4])), rel=1e-5)


def test_kink_detector_sign_and_stride():
    rng = np.random.default_rng(2)
    w = np.linspace(0.010, 0.008, 4000)  # 2 mm of closing
    u = w[0] - w
    bz = 13e-3 * u - 13e-3 * np.maximum(0, u - 1e-3) + rng.normal(0, 1e-6, len(u))  # slope falls to 0
    t = np.arange(len(w)) * 0.01
    kw = dict(window=1500, lags=(100, 200), looks=4000)
    down = KinkDetector(1e-6, sign=-1, **kw).run(w, bz, t)
    assert down is not None and "down" in down.rule and abs(w[2000] - down.width) < 0.2e-3
    n = 2600  # up to 0.3 mm past the kink: no slope increase (later, the quadratic base's misfit of
    # the aged kink shows as one: why the pinch search uses the samples after the first kink only)
    assert KinkDetector(1e-6, sign=+1, **kw).run(w[:n], bz[:n], t[:n]) is None
    strided = KinkDetector(1e-6, stride=8, **kw).run(w, bz, t)
    assert strided.index % 8 == 0 and 0 <= strided.index - down.index < 8
    with pytest.raises(ConfigError):
        KinkDetector(1e-6, sign=2, **kw)


def test_hinge_fit_places_a_kink_between_coarse_lags_and_gives_the_signal_there():
    from magsticker.contact.kink import hinge_fit

    rng = np.random.default_rng(11)
    u = np.linspace(0.0, 1.0e-3, 4800)  # 1 mm of closing at 0.05 mm/s, 240 Hz
    c0 = 0.63e-3  # full-rate approach (26 uT/mm, curved), then compression (11.7 uT/mm)
    clean = 380e-6 + 26e-3 * u - 2.0 * u**2 - 14.3e-3 * np.maximum(u - c0, 0.0)
    c, at, a = hinge_fit(u, clean + rng.normal(0, 3.04e-6, len(u)), degree=2, step=24)
    assert abs(c - c0) < 0.03e-3
    b0 = 380e-6 + 26e-3 * c0 - 2.0 * c0**2
    assert abs(at - b0) < 0.6e-6 and a == pytest.approx(-14.3e-3, rel=0.2)
    with pytest.raises(ConfigError):
        hinge_fit(u[:10], clean[:10])
    with pytest.raises(ConfigError):
        hinge_fit(u, clean, degree=4)


def test_long_plan_cubic_detector_quiet_on_noise_alone_and_refuses_saturation_and_bad_degree():
    from benchmarks.detection import START_MARGIN, start_margin
    from magsticker.contact.kink import LONG_PLAN

    window, lags = LONG_PLAN.samples(0.05 * MM, 240.0)
    rng = np.random.default_rng(9)
    w = np.linspace(0.070, 0.062, 2 * window)  # 8 mm of a curved approach, noise only on it
    u = w[0] - w
    bz = 300e-6 + 13e-3 * u - 1.5 * u**2 + 60.0 * u**3 + rng.normal(0, 3e-6, len(u))
    det = KinkDetector(3e-6, window=window, lags=lags, looks=len(w), degree=LONG_PLAN.degree, stride=24)
    assert det.run(w, bz, np.arange(len(w)) / 240.0) is None
    det.reset()
    with pytest.raises(SaturationError):
        det.update(0.04, [0, 0, 1e-3], 0.0, saturated=True)
    with pytest.raises(ConfigError):
        KinkDetector(3e-6, window=window, lags=lags, degree=4)
    # the closing starts far enough out that the long window is full at the earliest contact
    assert start_margin(KinkPlan(), 1.75 * MM) == pytest.approx(START_MARGIN + 3.5 * MM)
    assert start_margin(LONG_PLAN, 1.75 * MM) == pytest.approx(5.5 * MM + 3.5 * MM)


def test_long_plan_sees_the_glass_bottle_loading_to_its_sliding_force_the_default_barely():
    """Noise-free statistic 0.3 mm past first contact, sensing finger pushing (slope 12.3 -> 5.9
    uT/mm): the noncentrality against the per-approach threshold
    (docs/notes/2026-12-16-grasp-fitted-kink-and-long-plan.md)."""
    from benchmarks.detection import FALSE_ALARM
    from magsticker.contact.kink import LONG_PLAN

    sim = ApproachSim("glass_bottle", seed=1, digital_filter=4, rate_hz=240.0)
    v, e = 0.05 * MM, 0.9 * MM
    wc = sim.width + 2 * e
    w = np.arange(wc + 6 * MM, wc - 0.3 * MM, -v / 240.0)
    bz = sim.field(w, sim.width, 1.0, v, e)[:, 2]
    zmax = {}
    for name, plan in (("default", KinkPlan()), ("long", LONG_PLAN)):
        window, lags = plan.samples(v, 240.0)
        z = hinge_statistics(w[0] - w, bz, window, lags, sim.noise_z, degree=plan.degree)
        before = w > wc
        thr = kink_threshold(FALSE_ALARM, 50000 * len(lags))
        zmax[name] = (np.nanmax(np.abs(z[~before])) / thr, np.nanmax(np.abs(z[before])))
    # the default plan is at the threshold (about half the noisy approaches are seen there);
    # the long plan well above it
    assert 0.9 < zmax["default"][0] < 1.1 and zmax["long"][0] > 1.3 * zmax["default"][0]
    assert zmax["long"][1] < 0.5  # the cubic follows the approach: no bias before contact
