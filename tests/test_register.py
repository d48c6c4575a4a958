"""Sticker registration recovers a sticker's remanence, is used by the model localizer, is
stored in a catalog that refuses corrupt, mismatched and worse files, and refuses data
that cannot support it (no signal, a sticker that moved)."""

import json

import numpy as np
import pytest

from magsticker.calibrate import sticker as S
from magsticker.calibrate.catalog import Catalog
from magsticker.calibrate.sticker import RegisteredSticker, register_sticker
from magsticker.calibrate.sticker import fit as F
from magsticker.errors import CalibrationError, ConfigError
from magsticker.localize.model import ModelLocalizer
from magsticker.localize.model.field import FieldProfile, StickerFieldModel, layer_unit
from magsticker.robots.pose import Pose, facing_rotation
from magsticker.sim.fast_world import FastWorld
from magsticker.sim.trials import run_trials
from magsticker.sim.truth import StickerTruth, make_sticker_truth
from magsticker.spec.scene import parse_scene
from magsticker.spec.sticker import user_view
from magsticker.units import MM, UT


def _scene(**sticker):
    """A sticker 7.5 % off its nominal strength; the fingertip as a fingertip calibration
    leaves it (registering with an uncalibrated chip bakes its offset into the sticker)."""
    st = {"name": "key", "center_mm": [500, 0, 20], "remanence_uT": 4300.0, **sticker}
    return parse_scene({"seed": 5, "sticker": [st],
                        "sensor": {"imperfection": {"mount_offset_mm": 0.0, "tilt_deg": 0.0}}})


def _world(sc, seed=0):
    spec = sc.sticker()
    return FastWorld(sc, trial_seed=seed, start=Pose(spec.center + spec.frame @ np.array([3, -2, 10.0]) * MM,
                                                     facing_rotation(spec.normal)))


@pytest.fixture(scope="module")
def registered():
    sc = _scene()
    w = _world(sc)
    reg = register_sticker(w.arm, w.magnetometer, "key", user_view(sc.sticker()))
    return sc, w, reg


def test_uniform_profile_is_the_uniform_model():
    for shape in ({"shape": "disc"}, {"shape": "ring"}, {"shape": "rect"}):
        spec = _scene(**shape).sticker()
        pts = spec.center + np.random.default_rng(0).normal(0, 0.01, (50, 3)) + spec.normal * 0.02
        a = StickerFieldModel(spec).field(pts, spec.center, spec.frame, spec.remanence)
        b = StickerFieldModel(spec, FieldProfile(np.ones(3))).field(pts, spec.center, spec.frame, spec.remanence)
        np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-15)
        f = StickerFieldModel(spec, FieldProfile(np.ones(1)).flipped(spec.thickness))
        np.testing.assert_allclose(f.field(pts, spec.center, spec.frame, spec.remanence), -a, rtol=1e-9, atol=1e-15)


def test_recovers_remanence_with_uncertainty(registered):
    sc, w, reg = registered
    truth = w.stickers["key"].remanence
    assert abs(reg.remanence - truth) < 0.02 * truth  # nominal 4300 is off the truth by the spread
    assert abs(sc.sticker().remanence - truth) > 0.02 * truth  # the truth really differs from nominal
    assert 0 < reg.remanence_sd < 0.01 * truth
    assert reg.model in [c.name for c in S.CANDIDATES] and set(reg.heldout_rms) == {c.name for c in S.CANDIDATES}
    assert abs(np.mean(reg.layers) - 1) < 1e-9 and np.all((reg.layers > 0.2) & (reg.layers < 1.8))
    assert 10.0 < reg.motion_time < 80.0  # raster, three ordinary localizations and the touch
    assert reg.residual_rms < 0.05 * reg.signal_rms
    # the strength identification will see: measured by three localizations, near the raster's
    assert abs(reg.seen_remanence / reg.remanence - 1) < 0.1 and 0 < reg.seen_remanence_sd < 0.05 * reg.remanence


def test_registered_model_localizes_and_refuses_another_sticker(registered):
    sc, _, reg = registered
    r = run_trials(sc, ModelLocalizer(registered=reg), trials=4, mode="random")
    assert r["status_counts"]["ok"] == 4
    for ax in ("u", "v", "n"):
        assert r["error_mm"][ax]["mean"] < 0.2
    rems = [d["remanence_uT"] for d in r["trials_detail"]]
    # the prior holds the strength (softly; a localization's two passes see the clumps that the
    # registered slices take up as a strength a couple of percent off)
    dev = np.abs(np.array(rems) * UT / reg.remanence - 1)
    assert np.median(dev) < 0.025 and np.all(dev < 0.08)
    with pytest.raises(ConfigError, match="register this sticker first"):
        reg.applied_to(_scene(radius_mm=12.0).sticker())
    with pytest.raises(ConfigError, match="is a disc"):
        reg.applied_to(_scene(shape="rect").sticker())


def test_catalog_round_trip_and_never_a_worse_one(registered, tmp_path):
    _, _, reg = registered
    cat = Catalog(tmp_path / "cat")
    cat.add(reg)
    back = cat.get("key")
    assert back.remanence == pytest.approx(reg.remanence) and back.model == reg.model
    assert back.seen_remanence == pytest.approx(reg.seen_remanence)
    assert back.seen_remanence_sd == pytest.approx(reg.seen_remanence_sd)
    np.testing.assert_allclose(back.layers, reg.layers)
    np.testing.assert_allclose(back.dipole_positions, reg.dipole_positions, atol=1e-15)
    assert cat.names() == ["key"] and len(cat.all()) == 1
    worse = RegisteredSticker(**{**reg.__dict__, "residual_rms": reg.residual_rms * 3})
    with pytest.raises(CalibrationError, match="existing sticker calibration is better"):
        cat.add(worse)
    cat.add(worse, force=True)
    assert cat.get("key").residual_rms == pytest.approx(reg.residual_rms * 3)
    with pytest.raises(CalibrationError, match="name 'a/b' is not allowed"):
        cat.path("a/b")
    with pytest.raises(CalibrationError, match="no sticker 'lock' is registered"):
        cat.get("lock")


@pytest.mark.parametrize("mutate, words", [
    (lambda d: d.update(version=2), "version 2 is not supported"),
    (lambda d: d.update(kind="fingertip"), "is a 'fingertip' calibration"),
    (lambda d: d["payload"].pop("remanence_uT"), "incomplete or malformed"),
    (lambda d: d["payload"].update(layers=[3.0, -1.0], layers_sd=[0, 0]), "layers must be"),
    (lambda d: d["payload"].update(name="other"), "records sticker 'other', not 'key'"),
    (lambda d: d["payload"].update(seen_remanence_uT=1.0), "seen_remanence_uT within 0.5x to 2x"),
])
def test_corrupt_or_mismatched_files_refused(registered, tmp_path, mutate, words):
    _, _, reg = registered
    cat = Catalog(tmp_path)
    p = cat.add(reg)
    d = json.loads(p.read_text())
    mutate(d)
    p.write_text(json.dumps(d))
    with pytest.raises(CalibrationError, match=words):
        cat.get("key")
    p.write_text("[1, 2")
    with pytest.raises(CalibrationError, match="not valid JSON"):
        cat.get("key")


def test_the_touch_fixes_the_face_and_the_slices(registered):
    """The disc's face touched: its height within 0.06 mm of the truth, and the fit, holding
    it, takes the settled particles as slices with the truth's dense face first or last."""
    from magsticker.calibrate.quiet import quiet_sensor
    from magsticker.calibrate.touch import touch_face

    sc, _, reg = registered
    assert reg.face_sd is not None and 0 < reg.face_sd < 0.04 * MM
    assert reg.model.startswith("layers") and len(reg.layers) >= 2
    truth = [m.polarization for m in _world(sc).stickers["key"].magnets.magnets if hasattr(m, "polarization")]
    assert (reg.layers[0] > reg.layers[-1]) == (truth[0] > truth[-1])
    w = _world(sc, seed=2)
    spec = user_view(sc.sticker())
    loc = ModelLocalizer().localize(w.arm, w.magnetometer, spec)
    face = (w.sticker_truth_in_arm_frame("key")[0] - loc.center) @ spec.normal
    with quiet_sensor(w.magnetometer):  # as the registration touches
        t = touch_face(w.arm, w.magnetometer, spec, loc.center)
    assert abs(t.height - face) < max(3 * t.sd, 0.03 * MM) and t.sd < 0.05 * MM and len(t.kinks) == 8
    assert all(k.slope < 0 for k in t.kinks)  # the field's slope falls at every touch
    with pytest.raises(CalibrationError, match="no press saw the face|presses found no face"):  # 2 mm lower
        touch_face(w.arm, w.magnetometer, spec, loc.center + spec.normal * 2 * MM)
    ring = _scene(shape="ring", inner_radius_mm=4.0, outer_radius_mm=10.0).sticker()
    with pytest.raises(CalibrationError, match="supported for disc"):
        touch_face(w.arm, w.magnetometer, user_view(ring), loc.center)


def test_a_face_past_the_first_press_is_found_by_one_search_press():
    """A disc stated 0.6 mm thicker than it is, so localized with its face about 0.5 mm too
    high: the first press never clearly reaches it; one search press deeper finds it within
    0.1 mm, and no press compresses the disc more than a press on a well-localized face does
    (``BELOW``, plus the arm's error)."""
    from dataclasses import replace

    from magsticker.calibrate import touch as T
    from magsticker.calibrate.quiet import quiet_sensor
    from magsticker.spec.scene import load_scene

    sc = load_scene("paper-disc")
    w = FastWorld(sc, trial_seed=1)
    truth = sc.sticker()
    spec = replace(user_view(truth), thickness=truth.thickness + 0.6 * MM)
    w.arm.move_to(truth.center + truth.normal * 0.01)
    loc = ModelLocalizer().localize(w.arm, w.magnetometer, spec)
    face = (w.sticker_truth_in_arm_frame(truth.name)[0] - loc.center) @ spec.normal
    assert loc.ok and face < -(T.BELOW - 0.05 * MM), face  # past the first press's reach
    goals = []
    record = T.record_scan

    def spy(arm, mag, goal, **kw):
        goals.append((goal - loc.center) @ spec.normal)
        return record(arm, mag, goal, **kw)

    T.record_scan = spy
    try:
        with quiet_sensor(w.magnetometer):
            t = T.touch_face(w.arm, w.magnetometer, spec, loc.center)
    finally:
        T.record_scan = record
    assert abs(t.height - face) < 0.1 * MM and t.missed >= 2, (t.height, face, t.missed)
    assert len(goals) == 10 and min(goals[:2]) == pytest.approx(-T.BELOW)  # the first press, the search, 3 more
    assert min(goals[2:4]) == pytest.approx(-T.BELOW - T.SEARCH_SHIFT)  # the search went deeper
    assert face - min(goals) < T.BELOW + 0.1 * MM


def test_too_little_signal_refused():
    sc = _scene(remanence_uT=60.0, thickness_mm=0.5, radius_mm=3.0)
    w = _world(sc)
    with pytest.raises(CalibrationError, match="localized first|too little signal"):
        register_sticker(w.arm, w.magnetometer, "weak", user_view(sc.sticker()))


def test_a_sticker_that_moves_is_refused(tmp_path):
    sc = _scene()
    w = _world(sc, seed=3)
    spec = sc.sticker()
    loc = ModelLocalizer().localize(w.arm, w.magnetometer, user_view(spec))
    assert loc.ok

    def bump(done, total):  # someone nudges the sticker by 1 mm after the fourth pass
        if done == 4:
            st = w.stickers["key"]
            other = parse_scene({"seed": 5, "sticker": [{"name": "key", "center_mm": [501, 0, 20],
                                                         "remanence_uT": 4300.0}]})
            w.stickers["key"] = make_sticker_truth(other.sticker(), other.imperfection(),
                                                   np.random.default_rng([5, 0x571C, 0]))
            assert isinstance(st, StickerTruth)

    scans = S.record(w.arm, w.magnetometer, user_view(spec), loc.center, progress=bump)
    with pytest.raises(CalibrationError, match="moved|does not explain"):
        S.fit_registration(scans, "key", user_view(spec), loc.center, ModelLocalizer().geometry)
    assert not (tmp_path / "key.json").exists()


def test_cli_register_and_localize_with_it(tmp_path, capsys):
    from magsticker.cli import main
    assert main(["register", "key", "paper-disc", "--catalog", str(tmp_path)]) == 0
    assert (tmp_path / "key.json").exists()
    assert main(["localize", "paper-disc", "--method", "model", "--trials", "2",
                 "--sticker-model", str(tmp_path / "key.json")]) == 0
    assert main(["register", "bad/name", "paper-disc", "--catalog", str(tmp_path)]) == 2
    assert "is not allowed" in capsys.readouterr().err


def test_linear_solve_matches_the_stacked_least_squares():
    """The normal equations of the scaled system give the SVD's answer, priors included."""
    spec = _scene().sticker()
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(-20, 20, (200, 2)) * MM, rng.choice([3.0, 7.0, 11.0], 200) * MM]
    cells = F.density_cells(spec)
    cols = [layer_unit(spec, pts, k, 2) for k in range(2)] + F.cell_columns(spec, pts, cells)
    A = np.stack(cols + [np.broadcast_to(np.eye(3)[a] * UT, (200, 3)) for a in range(3)], axis=-1)
    y = A @ np.r_[4e-3 * np.array([1.2, 0.8]), rng.normal(0, 2e-4, len(cells.positions)), 20, -5, 45] \
        + rng.normal(0, 0.3 * UT, (200, 3))
    w = rng.uniform(0.5, 2.0, (200, 3)) / (0.3 * UT)
    P = F._prior_rows(A.shape[-1], 0, spec.remanence, None, cells)
    full = np.vstack([(A * w[..., None]).reshape(-1, A.shape[-1]), P])
    want, *_ = np.linalg.lstsq(full, np.r_[(y * w).ravel(), np.zeros(len(P))], rcond=None)
    got = F._solve_linear(A, y, w, 0, spec.remanence, None, cells)
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-9 * spec.remanence)
    assert abs(np.sum(got[2:-3])) < 1e-3 * np.abs(got[2:-3]).sum()  # the cells' sum held at zero


def test_rows_with_more_signal_weigh_less_by_the_model_error():
    """A row's weight is its noise's at most, and falls with the model's error, ``MODEL_REL``
    times the field, where the field is strong (what the model misses grows with it)."""
    sc = _scene()
    w = _world(sc)
    spec = user_view(sc.sticker())
    scans = S.record(w.arm, w.magnetometer, spec, sc.sticker().center)
    prob = F._Problem(scans[:2], spec, ModelLocalizer().geometry)
    signal = np.linalg.norm(prob.meas - np.median(prob.meas, axis=0), axis=1)
    weak, strong = np.argmin(signal), np.argmax(signal)
    assert signal[strong] > 50 * np.max(prob.noise) and 0 < F.MODEL_REL < 0.2
    assert np.all(prob.w[weak] > 2 * prob.w[strong])
    assert np.all(prob.w[strong] * prob.noise < 0.35)  # the model's error, not the noise, sets it
    assert np.all(1 / prob.w[strong] >= F.MODEL_REL * signal[strong])
    assert np.all(prob.w <= 1 / prob.noise)
