"""Fingertip calibration recovers the chip's mounting offset and tilt from a simulated run;
bad data and bad files are refused with their reason."""

import json

import numpy as np
import pytest

from magsticker.calibrate.fingertip import FingertipCalibration, calibrate_fingertip
from magsticker.errors import CalibrationError, ConfigError, SensorError
from magsticker.sim.fast_world import FastWorld
from magsticker.sim.fingertip_truth import true_fingertip
from magsticker.spec.scene import load_scene, parse_scene
from magsticker.spec.sticker import user_view
from magsticker.units import DEG, MM


@pytest.fixture(scope="module")
def calibrated():
    """A fingertip built badly (0.4 mm, 2 deg sd), calibrated once."""
    sc = parse_scene({"sticker": [{"center_mm": [500, 0, 20]}], "seed": 4,
                      "sensor": {"imperfection": {"mount_offset_mm": 0.4, "tilt_deg": 2.0}}})
    w = FastWorld(sc, trial_seed=0)
    w.arm.move_to(sc.sticker().center + np.array([0.003, -0.004, 0.01]))
    cal = calibrate_fingertip(w.arm, w.magnetometer, user_view(sc.sticker()))
    return sc, w, cal


def test_recovers_offset_and_tilt(calibrated):
    sc, w, cal = calibrated
    off, tilt = true_fingertip(w)
    assert np.linalg.norm(off[:2]) > 0.2 * MM  # the fingertip really is off
    np.testing.assert_allclose(cal.offset, off, atol=0.05 * MM)  # the target, on every axis
    np.testing.assert_allclose(cal.tilt, tilt, atol=0.3 * DEG)
    assert cal.motion_time < 60.0
    assert np.all(cal.offset_sd < 0.03 * MM) and np.all(cal.tilt_sd < 0.2 * DEG)
    # the sds include the arm's repeatability (0.05 mm per axis per move), not the noise alone
    assert cal.offset_sd[2] > 0.01 * MM and np.all(cal.offset_sd[:2] > 0.005 * MM)
    # the hover ran at the quietest settings of 100 Hz, and the stream is back as it was
    assert cal.hover_settings.startswith("GAIN_SEL=7 RES=0 OSR=1 DIG_FILT=4") and "100 Hz" in cal.hover_settings
    assert w.magnetometer.settings == sc.sensor.settings
    after = [w.magnetometer.read() for _ in range(50)]
    assert np.median(np.diff([a.t for a in after])) == pytest.approx(0.01, abs=0.002)


def test_plan_avoids_the_axis_where_the_approach_offset_is_lost():
    """On the sticker's axis the chip's sideways shift reads as a scaled field plus a
    constant (gains and the hand's field take it): the Cramer-Rao sd along the approach
    axis is huge there, and the plan hovers off the axis."""
    from magsticker.calibrate.fingertip import hover_rotations, plan_hover, predicted_sd
    from magsticker.localize.model.field import StickerFieldModel
    spec = parse_scene({"sticker": [{"center_mm": [500, 0, 20]}]}).sticker()
    n, u = spec.normal, spec.frame[:, 0]
    rots = hover_rotations(spec)[:100]
    sigma = np.full(3, 2e-6)
    model = StickerFieldModel(spec)
    on, _ = predicted_sd(model, spec, spec.center, spec.center + n * 8 * MM, rots, sigma, 10)
    off, tilt = predicted_sd(model, spec, spec.center, spec.center + n * 8 * MM + u * 12 * MM, rots, sigma, 10)
    assert on[2] > 0.2 * MM and off[2] < 0.04 * MM and np.all(tilt < 0.3 * DEG)
    plan = plan_hover(spec, spec.center, 2 * MM, sigma, 45.0)
    assert np.linalg.norm(np.cross(plan.point - spec.center, n)) > 5 * MM
    assert np.max(plan.offset_sd) < 0.03 * MM and len(plan.rotations) > 60
    # every turn the arm's limits accept (30 deg), the pad's corner above the face
    angles = [np.degrees(np.arccos(np.clip((np.trace(a.T @ b) - 1) / 2, -1, 1)))
              for a, b in zip(plan.rotations[:-1], plan.rotations[1:])]
    assert max(angles) < 30
    assert plan.standoff > 12 * MM * np.sin(plan.tilt) - 2 * MM


def test_ring_plan_splits_between_the_rim_and_the_material():
    """Over a ring's material the field is nearly along the approach axis and the chip's
    tilt about x and y is poorly told from the gains; beyond the rim the wrist's turn sweeps
    the outward field round the chip. The plan hovers at both, and the pair's predicted
    tilt sd is below the single point's at no great cost on the approach axis."""
    from magsticker.calibrate.fingertip import plan_hover, predicted_sd, predicted_sd_legs
    from magsticker.localize.model.field import StickerFieldModel
    spec = load_scene("ring-lock").sticker()
    sigma = np.array([1.4, 1.45, 3.2]) * 1e-6  # the noise its localization measures
    plan = plan_hover(spec, spec.center, 2 * MM, sigma, 42.0)
    assert len(plan.points) == 2 and len(plan.legs[0]) > 30 and len(plan.legs[1]) > 30
    radial = [np.linalg.norm(np.cross(p - spec.center, spec.normal)) for p in plan.points]
    assert min(radial) < spec.outer_radius < max(radial)
    model = StickerFieldModel(spec)
    inner = [p for p, r in zip(plan.points, radial) if r < spec.outer_radius][0]
    one_sd, one_tilt = predicted_sd(model, spec, spec.center, inner, plan.rotations, sigma, 10)
    two_sd, two_tilt = predicted_sd_legs(model, spec, spec.center, list(zip(plan.points, plan.legs)), sigma, 10)
    assert np.max(two_tilt[:2]) < 0.85 * np.max(one_tilt[:2]) and two_sd[2] < 1.5 * one_sd[2]


def test_calibrated_geometry_makes_localization_better(calibrated):
    from magsticker.localize.model import ModelLocalizer
    from magsticker.sim.trials import run_trials
    sc, w, cal = calibrated
    nominal = run_trials(sc, ModelLocalizer(), trials=6, mode="random")
    fixed = run_trials(sc, ModelLocalizer(geometry=cal.geometry()), trials=6, mode="random")
    assert fixed["error_mm"]["overall"]["mean"] < nominal["error_mm"]["overall"]["mean"]
    for ax in ("u", "v"):
        assert fixed["error_mm"][ax]["mean"] < 0.15


def test_file_round_trip_and_never_overwritten_by_a_worse_one(calibrated, tmp_path):
    _, _, cal = calibrated
    p = tmp_path / "fingertip.json"
    cal.save(p)
    back = FingertipCalibration.load(p)
    np.testing.assert_allclose(back.offset, cal.offset, atol=1e-12)
    assert back.hover_settings == cal.hover_settings
    np.testing.assert_allclose(back.rotation, cal.rotation, atol=1e-9)
    worse = FingertipCalibration(cal.depth, cal.offset, cal.rotation, cal.offset_sd * 3, cal.tilt_sd * 3,
                                 cal.residual_rms)
    with pytest.raises(CalibrationError, match="existing fingertip calibration is better"):
        worse.save(p)
    worse.save(p, force=True)
    assert FingertipCalibration.load(p).offset_sd[0] == pytest.approx(cal.offset_sd[0] * 3)


@pytest.mark.parametrize("mutate, words", [
    (lambda d: d.update(version=99), "version 99 is not supported"),
    (lambda d: d.update(kind="force"), "is a 'force' calibration"),
    (lambda d: d["payload"].pop("offset_mm"), "incomplete or malformed"),
    (lambda d: d["payload"].update(offset_mm=[9, 0, 0]), "is not a fingertip"),
])
def test_bad_files_are_refused(calibrated, tmp_path, mutate, words):
    _, _, cal = calibrated
    p = tmp_path / "f.json"
    cal.save(p)
    d = json.loads(p.read_text())
    mutate(d)
    p.write_text(json.dumps(d))
    with pytest.raises(CalibrationError, match=words):
        FingertipCalibration.load(p)
    p.write_text("{not json")
    with pytest.raises(CalibrationError, match="not valid JSON"):
        FingertipCalibration.load(p)


def test_too_short_a_hover_is_refused():
    """A few seconds of hover cannot pin the chip: refused as undetermined, with the sds."""
    sc = parse_scene({"sticker": [{"center_mm": [500, 0, 20]}], "seed": 4})
    w = FastWorld(sc, trial_seed=1)
    w.arm.move_to(sc.sticker().center + np.array([0.0, 0.0, 0.01]))
    with pytest.raises(CalibrationError, match="undetermined"):
        calibrate_fingertip(w.arm, w.magnetometer, user_view(sc.sticker()), time_budget=10.0)


class _Fixed:
    """A magnetometer that streams on but cannot switch its settings (older firmware)."""

    def __init__(self, mag):
        self._mag = mag

    def __getattr__(self, name):
        return getattr(self._mag, name)

    def configure(self, settings, timeout=1.0):
        raise SensorError("no reply to the settings command within 1 s: older firmware?")


def test_the_hover_settings_fall_back_or_refuse_and_are_always_restored():
    """Quiet by default: kept as streamed (and said so) when the magnetometer cannot switch;
    settings asked for explicitly are an error then; an abort mid-hover restores them."""
    from dataclasses import replace

    sc = parse_scene({"sticker": [{"center_mm": [500, 0, 20]}], "seed": 4})
    w = FastWorld(sc, trial_seed=2)
    start = sc.sticker().center + np.array([0.0, 0.0, 0.01])
    w.arm.move_to(start)
    quiet = replace(sc.sensor.settings, oversampling=1)
    with pytest.raises(SensorError, match="older firmware"):
        calibrate_fingertip(w.arm, _Fixed(w.magnetometer), user_view(sc.sticker()), hover_settings=quiet)

    class Abort(Exception):
        pass

    def abort_at_3(done, total):
        assert w.magnetometer.settings == quiet  # the hover runs quiet
        if done == 3:
            raise Abort

    w.arm.move_to(start)
    with pytest.raises(Abort):
        calibrate_fingertip(w.arm, w.magnetometer, user_view(sc.sticker()), hover_settings=quiet,
                            progress=abort_at_3)
    assert w.magnetometer.settings == sc.sensor.settings
    w.arm.move_to(start)
    with pytest.raises(CalibrationError, match="undetermined"):  # a short hover, as streamed
        calibrate_fingertip(w.arm, _Fixed(w.magnetometer), user_view(sc.sticker()), time_budget=12.0)


def test_no_sticker_is_refused_and_nothing_written(tmp_path):
    sc = parse_scene({"sticker": [{"center_mm": [500, 0, 20], "remanence_uT": 0.001}]})
    w = FastWorld(sc)
    with pytest.raises(CalibrationError, match="localized first: not_found"):
        calibrate_fingertip(w.arm, w.magnetometer, user_view(sc.sticker()))


def test_bench_scores_runs_against_the_targets():
    from benchmarks.fingertip import seed_range, summary
    assert seed_range("0-2,5") == [0, 1, 2, 5]
    good = {"seed": 0, "offset_err": np.array([0.01, -0.02, 0.04]) * MM, "tilt_err": np.array([0.1, 0.0, -0.2]) * DEG,
            "offset_sd": np.full(3, 0.01 * MM), "tilt_sd": np.full(3, 0.1 * DEG), "motion": 57.0}
    bad = dict(good, seed=1, offset_err=np.array([0.0, 0.0, -0.06]) * MM, tilt_err=np.array([0.0, 0.31, 0.0]) * DEG)
    s = summary([good, bad, {"seed": 2, "refused": "undetermined"}])
    assert s["runs"] == 3 and s["refused"] == 1 and s["offset_within"] == 1 and s["tilt_within"] == 1
    np.testing.assert_allclose(s["offset_max"], np.array([0.01, 0.02, 0.06]) * MM)


def test_an_offset_the_hover_cannot_see_gets_an_infinite_sd():
    """A pad turned about one fixed axis of its own (the tilt's direction fixed in the pad,
    the wrist turning) loses the approach axis to the hand's field and the gains: the
    pseudo-inverse alone reported a small sd for it, so a planner could have taken it."""
    from magsticker.calibrate.fingertip import hover_rotations, predicted_sd_legs
    from magsticker.localize.model.field import StickerFieldModel
    spec = load_scene("ring-lock").sticker()
    u, _, n = spec.frame.T
    point = spec.center + n * 6.5 * MM + u * 0.7 * spec.extent
    model = StickerFieldModel(spec)
    sigma = np.array([1.7, 1.5, 3.1]) * 1e-6
    cone = hover_rotations(spec, n_poses=60, tilt_deg=20, azimuth_step_deg=0.0, yaw_step_deg=4.0)
    sd, _ = predicted_sd_legs(model, spec, spec.center, [(point, cone)], sigma, 10)
    assert np.isinf(sd[2])
    spiral = hover_rotations(spec, n_poses=60, tilt_deg=20)
    sd, tilt = predicted_sd_legs(model, spec, spec.center, [(point, spiral)], sigma, 10)
    assert np.all(np.isfinite(sd)) and sd[2] < 0.1 * MM and np.all(np.isfinite(tilt))
    # a nuisance taken as known can only help; an unknown name is refused
    known, _ = predicted_sd_legs(model, spec, spec.center, [(point, spiral)], sigma, 10, known=("gains", "hand"))
    assert np.all(known <= sd * (1 + 1e-9)) and known[2] < sd[2]
    with pytest.raises(ConfigError, match="not nuisances"):
        predicted_sd_legs(model, spec, spec.center, [(point, spiral)], sigma, 10, known=("latency",))


def test_crb_bench_reproduces_the_ring_plan():
    """The bench's base row is the plan ring-lock gets (same points, poses and sds)."""
    from benchmarks.fingertip_crb import SIGMA, predict
    from magsticker.calibrate.fingertip import plan_hover
    spec = load_scene("ring-lock").sticker()
    plan = plan_hover(spec, spec.center, 2 * MM, SIGMA, 20.0, tilts_deg=(20.0,), laterals=(0.7, 1.2))
    assert plan.laterals == (0.7, 1.2)
    r = predict("ring-lock", duration=20.0)
    assert r["poses"] == [len(leg) for leg in plan.legs]
    np.testing.assert_allclose(r["offset_sd"], plan.offset_sd, rtol=1e-6)
