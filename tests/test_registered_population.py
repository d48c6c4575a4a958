"""A registered sticker's density field: the registration fits it, so the registered model
puts the face centre where it is, not at the magnetic centre a uniform model reads; and the
population benchmark's bookkeeping."""

from dataclasses import replace

import numpy as np
import pytest

from benchmarks.calibrated_population import centroid_offset, true_geometry
from benchmarks.registered_population import calibrated, registered_centroid, registration, summary
from magsticker.calibrate import sticker as S
from magsticker.calibrate.sticker import RegisteredSticker
from magsticker.calibrate.sticker import fit as F
from magsticker.calibrate.sticker.fit import DENSITY_SD, _prior_rows, density_cells
from magsticker.localize.model import ModelLocalizer
from magsticker.sim.fast_world import FastWorld
from magsticker.sim.fingertip_truth import true_fingertip
from magsticker.sim.population import MethodSpec
from magsticker.sim.starts import start_offsets
from magsticker.sim.trials import run_trial
from magsticker.spec.scene import load_scene
from magsticker.spec.sticker import StickerSpec, user_view
from magsticker.spec.truth_profile import TYPICAL
from magsticker.units import MM

TUNING_RIG = 6  #: a tuning rig of paper-disc whose magnetic centre sits 0.22 mm off in u


def test_density_cells_fill_the_footprint_and_their_prior_is_the_smooth_field():
    disc = StickerSpec("d", "disc", thickness=2 * MM, radius=10 * MM)
    cells = density_cells(disc)
    r = np.hypot(cells.positions[:, 0], cells.positions[:, 1])
    assert np.all(r <= 10 * MM) and len(cells.positions) > 30
    np.testing.assert_allclose(cells.positions[:, 2], -1 * MM)  # mid-depth
    np.testing.assert_allclose(np.mean(cells.positions[:, :2], axis=0), 0, atol=1e-12)
    # whitening: a smooth field of the prior's sd scores about one sd per cell, a rough one far more
    x = cells.positions[:, 0]
    smooth = DENSITY_SD * x / 10e-3
    rough = DENSITY_SD * np.sign(np.sin(x / 1.3e-3))
    assert np.linalg.norm(cells.whiten @ smooth) < 0.3 * np.linalg.norm(cells.whiten @ rough)
    # the prior rows: the cells' sum (net moment) is held at zero, the ambient columns free
    L = 2 + len(x) + 3
    P = _prior_rows(L, 0, 1.0, None, cells)
    assert P.shape[0] == 1 + len(x) + 1 and np.all(P[:, -3:] == 0)
    shift = np.r_[0.0, 0.0, np.full(len(x), 0.01), 0, 0, 0]  # every cell 1 % denser: a change of strength
    assert np.linalg.norm(P[-1] @ shift) > 100 * np.linalg.norm(P[:-1] @ shift)


def test_summary_counts_success_and_coverage_per_axis():
    def rig(e, sd=0.1):
        return {"errors_mm": e, "sd_mm": [[sd] * 3] * len(e), "statuses": ["ok"] * len(e),
                "registration_s": 30.0, "registration_arm_s": 70.0, "trials_s": 1.0}

    rows = [rig([[0.1, -0.1, 0.0], [0.3, 0.1, 0.0]]), rig([[0.5, 0.0, 0.2], [-2.5, 0.0, 0.2]]),
            {"rig_seed": 3, "refused": "too little signal"}]
    s = summary(rows)
    assert s["rigs"] == 3 and s["refused"] == 1
    np.testing.assert_allclose(s["worst"], [1.5, 0.1, 0.2])
    np.testing.assert_allclose(s["coverage"], [0.25, 1.0, 0.5])  # |e| <= 1.96 x 0.1 mm
    assert s["success"] == pytest.approx(0.75)  # the 2.5 mm trial is ok but not a success
    assert summary([rows[2]])["refused"] == 1


def test_registered_centroid_is_the_dipoles_first_moment():
    reg = RegisteredSticker("k", "disc", {"radius": 10 * MM}, 2 * MM, 4e-3, 1e-5, np.ones(1), np.zeros(1),
                            np.array([[2e-3, 0, -1e-3], [-2e-3, 1e-3, -1e-3]]), np.array([0.03, -0.01]))
    np.testing.assert_allclose(registered_centroid(reg), [0.03 * 2e-3 + 0.01 * 2e-3, -0.01e-3])


def _density_rig():
    """Tuning rig 6 of paper-disc with the typical truth's density field as its only
    sticker source; the world, the user's sticker and the true fingertip's geometry."""
    prof = TYPICAL.without("mould").without("dome").without("placement")
    scene = replace(replace(load_scene("paper-disc"), profile=prof), seed=TUNING_RIG)
    w = FastWorld(scene, trial_seed=7)
    spec = scene.sticker()
    w.arm.move_to(spec.center + spec.normal * 0.01)
    return scene, w, user_view(spec), true_geometry(scene, true_fingertip(w))


def test_the_density_fit_moves_the_face_centre_off_the_magnetic_centre():
    scene, w, spec, geometry = _density_rig()
    off = centroid_offset(scene)
    assert abs(off[0]) > 0.15 * MM  # the rig's magnetic centre really is off in u
    loc = ModelLocalizer(geometry=geometry).localize(w.arm, w.magnetometer, spec)
    scans = S.record(w.arm, w.magnetometer, spec, loc.center)
    prob = F._Problem(scans, spec, geometry)
    main = prob.pass_id < len(prob.sizes) - 1
    truth = w.sticker_truth_in_arm_frame(spec.name)[0]
    err = {}
    for cand in (F.ModelCandidate("layers-2", 2, False), F.ModelCandidate("layers-2+density", 2, False, True)):
        f = F.fit_candidate(prob, cand, np.zeros(6), loc.center, main)
        err[cand.name] = spec.frame.T @ (loc.center + spec.frame @ (f.theta[:3] * MM) - truth)
        if cand.density:
            p, m = F._dipoles(f, float(f.coef[:2].mean()))
            fitted = m @ p[:, :2]
    # without the density field the fit puts the face at (or beyond) the magnetic centre
    assert np.sign(err["layers-2"][0]) == np.sign(off[0]) and abs(err["layers-2"][0]) > 0.7 * abs(off[0])
    # with it, the fitted field carries most of the offset, and the face is found well inside it
    assert np.sign(fitted[0]) == np.sign(off[0]) and abs(fitted[0]) > 0.5 * abs(off[0])
    assert abs(err["layers-2+density"][0]) < 0.5 * abs(err["layers-2"][0])


@pytest.fixture(scope="module")
def rig_registered():
    """Tuning rig 6 of paper-disc on the typical truth: its fingertip calibrated, its sticker
    registered, as the population benchmark does."""
    scene = replace(replace(load_scene("paper-disc"), profile=TYPICAL), seed=TUNING_RIG)
    cal = calibrated(scene)
    reg = registration(scene, cal.geometry(), None)
    return scene, cal, reg


@pytest.mark.slow
def test_the_registration_finds_the_magnetic_centre_off_the_face(rig_registered):
    scene, _, reg = rig_registered
    truth = centroid_offset(scene)
    assert abs(truth[0]) > 0.15 * MM  # the rig really is off
    assert reg.model.endswith("density")
    got = registered_centroid(reg)
    assert np.sign(got[0]) == np.sign(truth[0]) and abs(got[0]) > 0.5 * abs(truth[0])


@pytest.mark.slow
def test_registered_localization_beats_the_uniform_one_in_plane(rig_registered):
    scene, cal, reg = rig_registered
    spec = scene.sticker()
    errs = {}
    sds = []
    for name, kw in (("uniform", {"geometry": cal.geometry()}),
                     ("registered", {"geometry": cal.geometry(reg.unseen_sd()), "registered": reg})):
        method = MethodSpec("model", kw)
        e = []
        for i, off in enumerate(start_offsets(scene, 3, 5, scene.start.mode)):
            d = run_trial(scene, method.make(), off, 5 * 100_003 + i)
            assert d["status"] == "ok"
            e.append(spec.frame.T @ (np.array(d["estimate_mm"]) - np.array(d["truth_mm"])))
            if name == "registered":
                sds.append(d["sd_mm"])
        errs[name] = np.mean(np.abs(e), axis=0)
    assert errs["uniform"][0] > 0.15  # the uniform model reads the magnetic centre (mm)
    assert errs["registered"][0] < 0.5 * errs["uniform"][0]
    # in the plane as a whole (this rig's v, 0.2 mm, is no better than the uniform model's)
    assert np.hypot(*errs["registered"][:2]) < 0.6 * np.hypot(*errs["uniform"][:2])
    # the reported sd is the covariance's, computed: it covers the error along the offset (u)
    assert np.all(np.abs(e)[:, 0] <= 1.96 * np.array(sds)[:, 0])
    assert isinstance(ModelLocalizer(registered=reg).registered, RegisteredSticker)
