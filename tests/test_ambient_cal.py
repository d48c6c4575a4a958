"""Earth-field removal on synthetic sweeps with known truth."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from magsticker.errors import CalibrationError, SensorError
from magsticker.sensors.ambient_cal import AmbientCalibration, CalibratedMagnetometer, fit_ambient, fit_from_samples
from magsticker.sensors.base import Sample

UT = 1e-6
EARTH = np.array([20.0, -5.0, 45.0]) * UT
#: ambient gradient, T/m: symmetric and traceless (curl- and divergence-free), ~50 uT/m
GRAD = np.array([[30.0, 10.0, -5.0], [10.0, -40.0, 15.0], [-5.0, 15.0, 10.0]]) * UT
D_TIP = np.array([0.0, 0.0, 0.0])  # chip positions in the fingertip body, m
D_REF = np.array([0.0, 0.02, 0.01])


class TwoChips:
    """Two imperfect chips on one rigid fingertip body, in a non-uniform ambient field."""

    def __init__(self, seed):
        rng = np.random.default_rng(seed)
        self.off_tip = rng.normal(0, 30, 3) * UT  # hard iron: board, arm steel
        self.off_ref = rng.normal(0, 30, 3) * UT
        self.gain_tip = np.diag(1 + rng.normal(0, 0.05, 3)) + rng.normal(0, 0.01, (3, 3))
        mis = Rotation.from_rotvec(np.radians(rng.normal(0, 3, 3))).as_matrix()
        self.gain_ref = np.diag(1 + rng.normal(0, 0.05, 3)) @ mis
        self.noise = 0.3 * UT

    def read(self, rotations, positions, rng, sticker=None):
        """Both chips' readings (N, 3) T for body rotations (N, 3, 3) and positions (N, 3) m."""
        def ambient(d):
            p = positions + np.einsum("nij,j->ni", rotations, d)
            world = EARTH + p @ GRAD.T
            return np.einsum("nji,nj->ni", rotations, world)  # into the body frame
        tip = ambient(D_TIP) if sticker is None else ambient(D_TIP) + sticker
        f = tip @ self.gain_tip.T + self.off_tip + rng.normal(0, self.noise, tip.shape)
        r = ambient(D_REF) @ self.gain_ref.T + self.off_ref + rng.normal(0, self.noise, tip.shape)
        return f, r


def sweep(n, rng):
    rot = Rotation.random(n, random_state=rng).as_matrix()
    pos = rng.uniform(-0.15, 0.15, (n, 3)) + [0.5, 0.0, 0.4]
    return rot, pos


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_residual_ambient_under_2_uT_rms(seed):
    rng = np.random.default_rng(seed)
    chips = TwoChips(seed)
    cal = fit_ambient(*chips.read(*sweep(2000, rng), rng))
    rot, pos = sweep(1000, rng)  # fresh orientations and places, no sticker
    f, r = chips.read(rot, pos, rng)
    before = np.sqrt(np.mean((f - f.mean(axis=0)) ** 2, axis=0))
    res = cal.signal(f, r)
    rms = np.sqrt(np.mean(res ** 2, axis=0))
    assert np.all(rms < 2 * UT), rms / UT
    assert np.all(before > 15 * UT)  # the ambient field really changed by tens of uT
    assert cal.residual_rms < 2 * UT and cal.samples == 2000


def test_sticker_signal_survives_the_calibration():
    rng = np.random.default_rng(5)
    chips = TwoChips(5)
    cal = fit_ambient(*chips.read(*sweep(2000, rng), rng))
    rot, pos = sweep(200, rng)
    sticker = np.array([5.0, -8.0, 300.0]) * UT  # chip frame, what a nearby sticker adds
    f, r = chips.read(rot, pos, rng, sticker=sticker)
    expected = sticker @ chips.gain_tip.T * cal.fingertip_scale  # seen through the chip's gain
    err = cal.signal(f, r) - expected
    assert np.sqrt(np.mean(err ** 2)) < 2.5 * UT


def test_save_load_roundtrip_and_refusals(tmp_path):
    rng = np.random.default_rng(3)
    cal = fit_ambient(*TwoChips(3).read(*sweep(500, rng), rng))
    path = tmp_path / "ambient.json"
    cal.save(path)
    back = AmbientCalibration.load(path)
    for a, b in [(cal.affine, back.affine), (cal.fingertip_offset, back.fingertip_offset),
                 (cal.reference_scale, back.reference_scale)]:
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-18)
    doc = json.loads(path.read_text())
    assert doc["version"] == 1 and doc["units"] == "uT"

    doc["version"] = 2
    path.write_text(json.dumps(doc))
    with pytest.raises(CalibrationError, match=r"\[version\] must be 1"):
        AmbientCalibration.load(path)
    doc["version"] = 1
    doc["affine"] = doc["affine"][:3]
    path.write_text(json.dumps(doc))
    with pytest.raises(CalibrationError, match=r"ambient.json: \[affine\] must be finite numbers of shape \(4, 4\)"):
        AmbientCalibration.load(path)
    path.write_text("{not json")
    with pytest.raises(CalibrationError, match="not a readable JSON"):
        AmbientCalibration.load(path)
    path.write_text(json.dumps({"format": "something else"}))
    with pytest.raises(CalibrationError, match=r"\[format\]"):
        AmbientCalibration.load(path)


def test_a_sweep_without_enough_rotation_is_refused():
    rng = np.random.default_rng(4)
    rot = Rotation.from_rotvec(rng.normal(0, 0.05, (300, 3))).as_matrix()  # barely turned
    pos = np.zeros((300, 3))
    with pytest.raises(CalibrationError, match="does not cover enough orientations"):
        fit_ambient(*TwoChips(4).read(rot, pos, rng))


class ListMag:
    """A test magnetometer serving a fixed list of samples."""

    rate_hz = 100.0

    def __init__(self, samples):
        self.samples = list(samples)

    def read(self, timeout=1.0):
        return self.samples.pop(0)

    def read_available(self):
        out, self.samples = self.samples, []
        return out

    def latest(self):
        return self.samples[-1] if self.samples else None

    def connect(self):
        pass

    def disconnect(self):
        pass

    stats = None

    def now(self):
        return 0.0


def test_calibrated_magnetometer_wraps_samples():
    rng = np.random.default_rng(6)
    chips = TwoChips(6)
    f, r = chips.read(*sweep(800, rng), rng)
    samples = [Sample(t=k * 0.01, field=f[k], reference=r[k], seq=k) for k in range(len(f))]
    cal = fit_from_samples(samples)
    mag = CalibratedMagnetometer(ListMag(samples[:10]), cal)
    s = mag.read()
    np.testing.assert_allclose(s.field, cal.signal(f[0], r[0])[0])
    np.testing.assert_array_equal(s.reference, r[0])
    assert len(mag.read_available()) == 9
    with pytest.raises(SensorError, match="no reference reading"):
        CalibratedMagnetometer(ListMag([Sample(0.0, f[0])]), cal).read()
