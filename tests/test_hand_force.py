"""The grip force in the hand: the stand's curves in series with the hand, the estimator, the benchmark."""

import json

import numpy as np
import pytest

from magsticker.contact.force import Branch, ForceCalibration, MotionCurves
from magsticker.contact.grip_stop import HAND_STIFFNESS
from magsticker.contact.hand_force import HandForceEstimator, Hardware, hand_curves
from magsticker.errors import CalibrationError, ConfigError
from magsticker.units import MM

NOISE = 1.1e-6  #: T, the grasp chip's Bz noise at 240 Hz
HW = Hardware(10 * MM, 2 * MM, "test chip")


def _force(d):
    return 20.0 * (np.asarray(d) / MM) ** 2 + 2.0 * np.asarray(d) / MM  # N: 22 N at 1 mm


def _signal(x):
    """Bz less the ambient, T, with the pad at x m past contact (< 0: a gap)."""
    x = np.asarray(x, float)
    gap = np.maximum(-x, 0.0)
    return np.where(x < 0, 400e-6 - 30e-3 * gap + 3.0 * gap**2, 400e-6 + 11e-3 * x - 2.0 * x**2)


def _calibration(**meta) -> ForceCalibration:
    d = np.linspace(0.0, 1.0 * MM, 41)
    lo = Branch(d, _force(d), 0.05)
    un = Branch(d, 0.8 * _force(d), 0.05)
    x = np.linspace(-2 * MM, 1 * MM, 151)
    motion = MotionCurves(lo, un, x, _signal(x), 0.02 * MM)
    m = {"radius_mm": 10.0, "thickness_mm": 2.0, "sensor_settings": "test chip"}
    m.update(meta)
    return ForceCalibration(Branch(np.linspace(0, 1e-5, 5), np.linspace(0, 20, 5), 0.1),
                            Branch(np.linspace(0, 1e-5, 5), np.linspace(0, 16, 5), 0.1), m, motion)


def _grasp(bare: bool, rng, ambient=-6e-6, pinch=62e-3, slide=0.02 * MM, speed_per_sample=0.2e-6):
    """A model grasp: the approach, a push by one finger, the pinch, loading to about 18 N
    and back (widths m, Bz T, true grip N), first contact and pinch widths, m."""
    k = HAND_STIFFNESS
    first = pinch + 1.0 * MM
    w_app = np.arange(pinch + 3 * MM, first, -speed_per_sample)
    if bare:  # half-rate approach until the bare finger touches, then the pad closes on the sticker
        gap = (w_app - first) / 2 + (first - pinch)
        w_push = np.arange(first, pinch, -speed_per_sample)
        x_push = -(w_push - pinch)
        f_push = np.full(len(w_push), 0.5)  # the hand pushes the object; the sticker does not feel it
        d0, f0 = 0.0, 0.0
    else:  # the sensing finger touches first and presses the sticker by ``slide``
        gap = (w_app - first) / 2
        w_push = np.arange(first, pinch, -speed_per_sample)
        x_push = np.full(len(w_push), slide)
        d0, f0 = slide, float(_force(slide))
        f_push = np.full(len(w_push), f0)
    # past the pinch: d + F(d) / k = closing past the virtual contact
    dd = np.linspace(0, 1 * MM, 2001)
    c_load = dd + _force(dd) / k
    c0 = d0 + f0 / k
    w_in = np.arange(pinch, pinch - 1.3 * MM, -4 * speed_per_sample)
    c = c0 + (pinch - w_in)
    d_in = np.interp(c, c_load, dd)
    f_in = _force(d_in)
    # back out on the unloading branch to half the travel
    c_un = dd + 0.8 * _force(dd) / k
    w_out = np.arange(w_in[-1], pinch - 0.6 * MM, 4 * speed_per_sample)
    d_out = np.interp(c0 + (pinch - w_out), c_un, dd)
    f_out = 0.8 * _force(d_out)
    widths = np.r_[w_app, w_push, w_in, w_out]
    x = np.r_[-gap, x_push, d_in, d_out]
    truth = np.r_[np.zeros(len(w_app)), f_push, f_in, f_out]
    bz = ambient + _signal(x) + rng.normal(0.0, NOISE, len(x))
    return widths, bz, truth, first, pinch, len(w_app) + len(w_push), len(w_app) + len(w_push) + len(w_in)


def test_the_hand_curves_put_the_hand_in_series_with_the_sticker():
    cal = _calibration()
    h = hand_curves(cal.motion, 40e3)
    d = np.array([0.1, 0.4, 0.8]) * MM
    for branch, scale in ((h.loading, 1.0), (h.unloading, 0.8)):
        c = d + scale * _force(d) / 40e3
        assert branch(c) == pytest.approx(scale * _force(d), rel=1e-3)
    # the signal at a closing is the sticker's at the compression that closing gives on loading
    c = 0.5 * MM + _force(0.5 * MM) / 40e3
    assert float(h.signal_at(c)) == pytest.approx(float(_signal(0.5 * MM)), abs=0.05e-6)
    assert float(h.signal_at(-1 * MM)) == pytest.approx(float(_signal(-1 * MM)), abs=0.05e-6)
    assert h.transition > cal.motion.transition  # more closing per compression in the hand


@pytest.mark.parametrize("bare", [True, False])
def test_the_estimator_follows_a_model_grasp_over_0_to_20_n(bare):
    rng = np.random.default_rng(4)
    widths, bz, truth, first, pinch, ip, turn = _grasp(bare, rng)
    est = HandForceEstimator(_calibration(), NOISE, widths[:ip], bz[:ip], first, pinch, hardware=HW)
    assert est.bare_pushed == bare
    f = est.run(widths, bz)
    # the model's branch switch is instant, the estimator's blended: the first 0.1 mm of opening not scored
    i = np.arange(len(widths))
    past = (i >= ip) & ((i < turn) | (widths > widths[turn] + 0.1 * MM))
    err = (f - truth)[past & (truth > 0)]
    assert truth[past].max() > 15.0
    # a model grasp (the stand's curves are the hand's): the fit leaves the noise's share, well
    # inside the 0.5 N target; after a sensing-finger push (no approach to fit) the contact
    # is found on the loading alone, a few tenths of a newton low on its way (0.2 N RMS here)
    assert np.sqrt(np.mean(err**2)) < (0.1 if bare else 0.3)
    virtual = pinch + (0.0 if bare else 0.02 * MM + float(_force(0.02 * MM)) / HAND_STIFFNESS)
    assert est.contact_width == pytest.approx(virtual, abs=5e-6)
    # a signal-level error the size of the prior's sd moves the result little
    est2 = HandForceEstimator(_calibration(), NOISE, widths[:ip], bz[:ip] + 0.5e-6, first, pinch)
    f2 = est2.run(widths, bz + 0.5e-6)
    assert np.sqrt(np.mean(((f2 - truth)[past & (truth > 0)]) ** 2)) < 0.5


def test_a_first_contact_placed_far_too_early_is_caught_by_the_bz_at_the_pinch():
    rng = np.random.default_rng(4)
    widths, bz, truth, first, pinch, ip, turn = _grasp(False, rng)
    # 0.6 mm early on the half-rate approach: the Bz "at first contact" 9 uT low, more than the
    # sticker at 5 N could rise by the pinch: the ambient's prior comes from the pinch instead
    est = HandForceEstimator(_calibration(), NOISE, widths[:ip], bz[:ip], first + 0.6 * MM, pinch)
    assert not est.touch_consistent
    f = est.run(widths, bz)
    i = np.arange(len(widths))
    past = (i >= ip) & ((i < turn) | (widths > widths[turn] + 0.1 * MM)) & (truth > 0)
    assert np.sqrt(np.mean((f - truth)[past] ** 2)) < 1.0  # 0.59 N; 2.7 N at 0.3 mm early (not caught)
    assert HandForceEstimator(_calibration(), NOISE, widths[:ip], bz[:ip], first, pinch).touch_consistent


def test_refuses_other_hardware_no_motion_curves_and_no_contact():
    rng = np.random.default_rng(1)
    widths, bz, _, first, pinch, ip, _ = _grasp(True, rng)
    with pytest.raises(CalibrationError, match=r"meta.radius_mm.*other hardware"):
        HandForceEstimator(_calibration(radius_mm=7.5), NOISE, widths[:ip], bz[:ip], first, pinch, hardware=HW)
    with pytest.raises(CalibrationError, match="sensor_settings"):
        HandForceEstimator(_calibration(sensor_settings="OSR=3"), NOISE, widths[:ip], bz[:ip], first, pinch,
                           hardware=HW)
    cal = _calibration()
    cal.motion = None
    with pytest.raises(CalibrationError, match="no motion curves"):
        HandForceEstimator(cal, NOISE, widths[:ip], bz[:ip], first, pinch)
    for f, p in ((float("nan"), pinch), (first, float("nan")), (None, pinch)):
        with pytest.raises(ConfigError, match="no contact was found"):
            HandForceEstimator(_calibration(), NOISE, widths[:ip], bz[:ip], f, p)
    with pytest.raises(ConfigError, match="equal lists"):
        HandForceEstimator(_calibration(), NOISE, widths[:ip - 1], bz[:ip], first, pinch)


def _row(rig, obj, rms, status="pinch", hold=0.1):
    from benchmarks.hand_force import Row

    nan = float("nan")
    ok = status == "pinch"
    return Row(rig, obj, 0, 0.0, status, rms if ok else nan, rms if ok else nan, 3.0 if ok else nan, 0.0,
               hold if ok else nan, 3.0, 20.0, 100, 0.2, 1.0)


def test_the_summary_takes_each_rigs_worst_grasp():
    from benchmarks.hand_force import markdown, summary

    rows = [_row(1000 + g, "key", 0.1 * (g + 1)) for g in range(10)]
    rows += [_row(1000 + g, "glass_bottle", 0.2, hold=-0.4 if g == 3 else 0.1) for g in range(10)]
    s = summary(rows)
    assert s["all"]["rms_N"]["worst_rig"] == pytest.approx(1.0)
    assert s["all"]["rms_N"]["median_rig"] == pytest.approx(np.median(np.maximum(0.1 * np.arange(1, 11), 0.2)))
    assert s["objects"]["glass_bottle"]["hold_abs_error_N"]["worst_rig"] == pytest.approx(0.4)
    assert not s["met"]  # p90 rig above 0.5 N
    good = summary([_row(1000 + g, "key", 0.2) for g in range(5)])
    assert good["met"]
    missed = summary([_row(1000 + g, "key", 0.2) for g in range(4)] + [_row(1004, "key", 0.2, "no pinch")])
    assert missed["all"]["no_pinch"] == 1 and not missed["met"]  # a grasp with no estimate fails the target
    assert "NOT met" in markdown(missed) and "| key | 5 (1) |" in markdown(missed)


@pytest.mark.slow
def test_the_benchmark_on_one_tuning_rig(tmp_path):
    from benchmarks.hand_force import main

    assert main(["--rigs", "1", "--rig-seed", "2", "--objects", "key", "--peak-n", "10", "--hold-s", "0.5",
                 "--speed-mm-s", "0.5", "--out", str(tmp_path)]) == 0
    out = json.loads((tmp_path / "hand_force.json").read_text())
    (row,) = out["rows"]
    assert row["status"] == "pinch" and 9.5 < row["peak_true_N"] < 12.0
    # tuning rig 2's key: the bare finger pushed, the approach pins the ambient (0.08 N RMS to 20 N)
    assert row["rms_N"] < 0.5 and abs(row["hold_error_N"]) < 0.5
    assert row["rms_signal_only_N"] > row["rms_N"]
    assert (tmp_path / "summary.md").read_text().startswith("| object |")
    assert (tmp_path / "traces" / "key_2_0.npz").exists()
