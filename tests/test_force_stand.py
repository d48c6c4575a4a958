"""The simulated force stand: its sticker is the truth sticker, its deformed model keeps
the particles, its runs have the paper's force shapes, and the calibration command
writes, re-reads and refuses files."""

import json

import numpy as np
import pytest

from magsticker.cli import main
from magsticker.contact.force import ForceCalibration
from magsticker.contact.force_calibration import calibrate, contact_point, cycle_rows
from magsticker.errors import CalibrationError, ConfigError
from magsticker.physics.compression import moved_clumps as _moved_clumps
from magsticker.physics.compression import pressed_magnets as sticker_magnets
from magsticker.physics.equations import bz_on_axis
from magsticker.sim.force_stand import ForceStand
from magsticker.sim.truth import make_sticker_truth
from magsticker.spec.scene import load_scene
from magsticker.units import MM, MM_PER_MIN, UT

SCENE = load_scene("paper-disc")


@pytest.fixture(scope="module")
def stand():
    return ForceStand(SCENE)


def test_stand_sticker_is_the_fast_worlds_truth_sticker(stand):
    truth = make_sticker_truth(SCENE.sticker(), SCENE.imperfection(), np.random.default_rng([SCENE.seed, 0x571C, 0]))
    rng = np.random.default_rng(1)
    pts = rng.normal(0, 10 * MM, (200, 3))
    pts[:, 2] = np.abs(pts[:, 2]) + 1 * MM  # above the face
    ours = sticker_magnets(stand.sticker, stand.sticker.mechanics(), 0.0).field(pts)
    ref = truth.field(truth.face_center + pts @ truth.frame.T) @ truth.frame
    assert np.abs(ours - ref).max() < 1e-9 * np.abs(ref).max()
    assert len(stand.sticker.clump_moments) == SCENE.imperfection().clumps


def test_compression_keeps_the_particles_and_the_clumps_inside(stand):
    st, mech = stand.sticker, stand.sticker.mechanics()
    m0 = sticker_magnets(st, mech, 0.0).moment
    for d in (0.3 * MM, 1.0 * MM):
        g = sticker_magnets(st, mech, d)
        assert g.moment == pytest.approx(m0, rel=1e-9)  # moment conserved: particles stay
        z = _moved_clumps(st, mech, d)[:, 2]
        assert np.all(z > -st.thickness) and np.all(z < -d)  # inside the thinner sticker
        assert np.all(z <= st.clump_positions[:, 2] + 1e-12)  # pressed down with the pad
    # continuity at contact: the in-contact model at zero compression is the free one
    assert stand.chip_field([1e-12], [0.0]) == pytest.approx(stand.chip_field([-1e-12], [0.0]), abs=1e-12)


def test_same_seed_same_run_other_seed_other_noise(stand):
    a, b = stand.run(100 * MM_PER_MIN, start_gap=2 * MM, seed=3), stand.run(100 * MM_PER_MIN, start_gap=2 * MM, seed=3)
    assert np.array_equal(a.field, b.field) and np.array_equal(a.force, b.force)
    c = stand.run(100 * MM_PER_MIN, start_gap=2 * MM, seed=4)
    n = min(len(a.t), len(c.t))
    assert not np.array_equal(a.field[:n], c.field[:n])
    assert np.abs(a.bz[:n] - c.bz[:n]).mean() < 10 * UT  # same sticker, only noise differs


def test_run_has_the_papers_force_shape(stand):
    r = stand.run(50 * MM_PER_MIN, start_gap=1 * MM, seed=0)
    free = r.gap > 0
    assert np.all(r.force_true[free] == 0)
    assert np.all(np.diff(r.gap[r.direction > 0]) < 0) and np.all(np.diff(r.gap[r.direction < 0]) > 0)
    peak = r.force_true.max()
    assert 18.0 < peak < 26.0  # about 20 N at 1 mm (half the thickness)
    d = 0.6 * MM
    load = np.interp(d, r.compression[r.direction > 0], r.force_true[r.direction > 0])
    unl = np.interp(d, r.compression[r.direction < 0][::-1], r.force_true[r.direction < 0][::-1])
    assert load > 1.15 * unl  # loading above unloading
    assert not r.saturated.any()


def test_far_field_follows_eq2_and_rises_steeply(stand):
    """On its axis the stand's sticker is close to Eq. 2 of a uniform disc (settling and
    clumps make the difference), and its field rises steeply toward the face."""
    g = np.array([2, 5, 10, 20, 40]) * MM
    bz = stand._undeformed.field(np.column_stack([0 * g, 0 * g, g + SCENE.sensor.depth]))[:, 2]
    s = stand.sticker
    eq2 = bz_on_axis(g + SCENE.sensor.depth, s.remanence, s.radius, s.thickness)
    assert np.all(np.abs(bz - eq2) < 0.1 * eq2 + 2 * UT)
    assert bz[0] > 3 * bz[2] > 9 * bz[4]


def test_stand_refuses_bad_motion_and_other_shapes(stand):
    with pytest.raises(ConfigError, match="depth"):
        stand.run(50 * MM_PER_MIN, depth=2 * MM)
    with pytest.raises(ConfigError, match="speed"):
        stand.run(0.0)
    with pytest.raises(ConfigError, match="disc"):
        ForceStand(load_scene("rect-drawer"))


def test_contact_point_and_rows_from_instruments_only(stand):
    r = stand.run(100 * MM_PER_MIN, start_gap=2 * MM, seed=1)
    i0, g0 = contact_point(r)
    assert abs(g0) < 0.05 * MM  # the load places contact within 50 um of the surface
    c = cycle_rows(r)
    assert c.rows[:, 0].min() >= -1e-12 and c.rows[:, 0].max() == pytest.approx(1 * MM + g0, abs=0.02 * MM)
    assert abs(c.contact_bz - stand.chip_field([0.0], [0.0])[0, 2]) < 3 * UT


def test_calibration_rejects_overlapping_speeds(stand):
    with pytest.raises(ConfigError, match="held-out"):
        calibrate(stand, speeds=[50 * MM_PER_MIN], held_out=[50 * MM_PER_MIN])


def test_calibrate_force_command_round_trip_refusal_and_rms(tmp_path, capsys):
    out = tmp_path / "cal.json"
    assert main(["calibrate-force", "--out", str(out), "--cycles", "2", "--held-out-cycles", "1"]) == 0
    text = capsys.readouterr().out
    line = [x for x in text.splitlines() if x.startswith("held-out RMS force error")][0]
    rms = float(line.split()[4])
    assert 0.0 < rms < 10.0 and "target 0.5 N" in line
    cal = ForceCalibration.load(out, expect={"sticker": "key", "scene": "paper-disc"})
    assert cal.loading(5 * UT) >= cal.unloading(5 * UT)
    assert main(["calibrate-force", "--check", str(out)]) == 0
    d = json.loads(out.read_text())
    d["unloading"]["signal_T"] = d["unloading"]["signal_T"][::-1]
    out.write_text(json.dumps(d))
    assert main(["calibrate-force", "--check", str(out)]) == 2
    assert "increase" in capsys.readouterr().err
    out.write_text("{corrupt")
    assert main(["calibrate-force", "--check", str(out)]) == 2
    assert "cannot read" in capsys.readouterr().err
    with pytest.raises(CalibrationError):
        ForceCalibration.load(out)
    assert main(["calibrate-force", "--digital-filter", "0", "--out", str(out)]) == 2  # forbidden setting


# -- the force fused with the crosshead's known motion -----------------------------------
from magsticker.contact.force import FusedForceEstimator  # noqa: E402


@pytest.fixture(scope="module")
def report(stand):
    return calibrate(stand, cycles=2, held_out_cycles=1, smoothing=(0,))


def test_fused_estimator_meets_half_a_newton_on_held_out_speeds_at_the_papers_settings(report):
    fu = report.evaluation["fused"]
    assert fu["samples"] > 300
    assert fu["rms_N"] < 0.5 and fu["loading_rms_N"] < 0.5 and fu["unloading_rms_N"] < 0.5
    assert all(abs(e) < 0.05 for e in fu["contact_position_error_mm"])  # contact found from the signal
    assert report.evaluation["best"]["rms_N"] > fu["rms_N"]  # the signal alone does far worse here


def test_fused_estimator_does_not_depend_on_where_the_position_zero_is(stand, report):
    cal = report.calibration
    r = stand.run(50 * MM_PER_MIN, start_gap=2 * MM, seed=77)
    noise = float(report.evaluation["noise_z_uT"]) * UT
    out = []
    for offset in (0.0, 3.7 * MM):
        est = FusedForceEstimator(cal, noise, ambient=report.meta["ambient_bz_T"])
        out.append([est.update(offset - g, b).force_N for g, b in zip(r.gap, r.bz)])
    assert np.allclose(out[0], out[1], atol=1e-6)
    f, ft = np.array(out[0]), r.force_true
    m = (ft > 0) & (ft <= 20.0)
    assert np.sqrt(np.mean((f[m] - ft[m]) ** 2)) < 0.6 and f[0] == 0.0


def test_motion_curves_round_trip_and_refusals(tmp_path, report):
    cal = report.calibration
    p = tmp_path / "force.json"
    cal.save(p)
    back = ForceCalibration.load(p)
    x = np.linspace(-1 * MM, 1 * MM, 9)
    assert np.allclose(back.motion.signal_at(x), cal.motion.signal_at(x))
    assert back.motion.transition == cal.motion.transition
    d = json.loads(p.read_text())
    d["motion"]["position_m"] = d["motion"]["position_m"][::-1]
    p.write_text(json.dumps(d))
    with pytest.raises(CalibrationError, match="position_m must increase"):
        ForceCalibration.load(p)
    d = json.loads(cal.save(p) or p.read_text())
    del d["motion"]
    d["version"] = 1  # an older, signal-only file still loads, and the fused estimator says why not
    p.write_text(json.dumps(d))
    old = ForceCalibration.load(p)
    assert old.motion is None
    with pytest.raises(CalibrationError, match="no motion curves"):
        FusedForceEstimator(old, 3e-6)
