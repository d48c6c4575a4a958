"""Force calibration on synthetic force-stand cycles (StickerMechanics + magpylib field)."""

import json

import numpy as np
import pytest
from _field import chip_bz

from magsticker.contact.force import ForceCalibration, ForceEstimator, fit_force_calibration, isotonic
from magsticker.errors import CalibrationError
from magsticker.physics.mechanics import StickerMechanics, deformed_disc
from magsticker.units import MM, MM_PER_MIN, UT

R, T, BR = 10 * MM, 2 * MM, 4000 * UT
MECH = StickerMechanics.disc(R, T, settling=0.3)
_D = np.linspace(0, 1.2 * MM, 25)
_S = np.array([chip_bz(deformed_disc(R, T, BR, d, MECH)) for d in _D])
SIGNAL = lambda d: np.interp(d, _D, _S - _S[0])


def force_stand(speed, noise_sd, rng, depth=1.0 * MM, rate=100.0, trials=1):
    """Rows (delta m, signal change T, force N, direction) of load/unload cycles at ``speed`` m/s."""
    out = []
    for _ in range(trials):
        n = int(round(depth / speed * rate))
        d = np.r_[np.linspace(0, depth, n + 1), np.linspace(depth, 0, n + 1)[1:]]
        MECH.reset()
        f = np.array([MECH.step(x, 1 / rate) for x in d])
        s = SIGNAL(d) + rng.normal(0, noise_sd, d.shape)
        direction = np.where(np.arange(len(d)) <= n, 1.0, -1.0)
        out.append(np.column_stack([d, s, f + rng.normal(0, 0.02, d.shape), direction]))
    return out


def rms_error(cal, cycles, noise_sd, fmax=20.0, smoothing=0.0):
    err = []
    for c in cycles:
        est = ForceEstimator(cal, noise_sd=noise_sd, smoothing=smoothing)
        for row in c:
            e = est.update(row[1])
            true_f = row[2]
            if 0 < true_f <= fmax:
                err.append(e.force_N - true_f)
    return float(np.sqrt(np.mean(np.square(err))))


def test_isotonic_is_monotone_least_squares():
    y = np.array([1.0, 3.0, 2.0, 4.0, 3.5, 5.0])
    fit = isotonic(y)
    assert np.all(np.diff(fit) >= 0)
    assert np.allclose(fit, [1, 2.5, 2.5, 3.75, 3.75, 5])


@pytest.mark.parametrize("noise_ut, smoothing, limit", [(0.1, 0, 0.5), (1.0, 4, 1.5)])
def test_held_out_speeds_rms_force_error(noise_ut, smoothing, limit):
    """0.5 N needs a quiet sensor: the T = 2 mm disc changes the signal by only ~16 uT over 0-20 N."""
    rng = np.random.default_rng(7)
    sd = noise_ut * UT
    train = [c for v in (25, 100) for c in force_stand(v * MM_PER_MIN, sd, rng, trials=3)]
    cal = fit_force_calibration(train, meta={"sticker": "disc-R10-T2"})
    test = [c for v in (50, 75) for c in force_stand(v * MM_PER_MIN, sd, rng, trials=2)]
    err = rms_error(cal, test, sd, smoothing=smoothing)
    print(f"noise {noise_ut} uT, smoothing {smoothing}: RMS force error 0-20 N, held-out speeds {err:.3f} N")
    assert err < limit


def test_branches_loading_above_unloading_and_estimator_switches_with_a_band():
    rng = np.random.default_rng(2)
    sd = 0.2 * UT
    cal = fit_force_calibration([c for v in (25, 100) for c in force_stand(v * MM_PER_MIN, sd, rng, trials=2)])
    mid = 0.5 * (cal.signal_range[0] + cal.signal_range[1])
    assert cal.loading(mid) > cal.unloading(mid)
    est = ForceEstimator(cal, noise_sd=sd)
    c = force_stand(50 * MM_PER_MIN, sd, rng)[0]
    branches = [est.update(s).branch for s in c[:, 1]]
    flips = sum(a != b for a, b in zip(branches, branches[1:]))
    assert flips == 1  # one reversal, not noise chatter
    k = int(np.argmax(c[:, 0]))
    assert branches[k - 5] == "loading" and branches[-10] == "unloading"


def test_outside_the_calibrated_range_is_flagged():
    rng = np.random.default_rng(3)
    cal = fit_force_calibration(force_stand(50 * MM_PER_MIN, 0.1 * UT, rng, trials=2))
    est = ForceEstimator(cal, noise_sd=0.1 * UT)
    assert est.update(0.5 * cal.signal_range[1]).in_range
    e = est.update(2 * cal.signal_range[1])
    assert not e.in_range and e.force_N == pytest.approx(cal.loading.force[-1])
    assert e.sd > 0


def test_save_load_round_trip_and_refusals(tmp_path):
    rng = np.random.default_rng(4)
    cal = fit_force_calibration(force_stand(50 * MM_PER_MIN, 0.1 * UT, rng, trials=2),
                                meta={"sticker": "pipette"})
    p = tmp_path / "force.json"
    cal.save(p)
    back = ForceCalibration.load(p, expect={"sticker": "pipette"})
    assert np.allclose(back.loading.force, cal.loading.force)
    s = np.linspace(*cal.signal_range, 7)
    assert np.allclose(back.unloading(s), cal.unloading(s))
    with pytest.raises(CalibrationError, match="other hardware"):
        ForceCalibration.load(p, expect={"sticker": "key"})
    d = json.loads(p.read_text())
    d["version"] = 3
    p.write_text(json.dumps(d))
    with pytest.raises(CalibrationError, match="version"):
        ForceCalibration.load(p)
    d["version"] = 1
    d["loading"]["force_N"] = d["loading"]["force_N"][::-1]
    p.write_text(json.dumps(d))
    with pytest.raises(CalibrationError, match="increase"):
        ForceCalibration.load(p)
    p.write_text("{not json")
    with pytest.raises(CalibrationError, match="cannot read"):
        ForceCalibration.load(p)
