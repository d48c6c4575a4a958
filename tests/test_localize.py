"""Localization methods on synthetic scans with known truth, through the Arm and
Magnetometer interfaces of the fast world."""

import json

import numpy as np
import pytest

from magsticker.cli import main
from magsticker.localize.methods import make
from magsticker.sim.trials import run_trials
from magsticker.spec.scene import load_scene, parse_scene
from magsticker.spec.sticker import user_view
from magsticker.units import MM

QUIET = {"settling": 0, "remanence_spread": 0, "clumps": 0, "tilt_deg": 0}


def _quiet_scene(shape="disc", **sticker):
    st = {"shape": shape, "center_mm": [500, 0, 20], "imperfection": QUIET, **sticker}
    return parse_scene({"sticker": [st], "sensor": {"imperfection": {
        "mount_offset_mm": 0, "tilt_deg": 0, "gain_error": 0, "cross_axis": 0, "latency_ms": 0,
        "latency_jitter_ms": 0}}, "arm": {"repeatability_mm": 0, "accuracy_mm": 0},
        "ambient": {"gradient_uT_per_m": 0, "drift_uT_per_min": 0}})


@pytest.mark.parametrize("method, tol_mm", [("scan-1d", 2.0), ("scan-2d", 3.0), ("gauss-1d", 0.6),
                                            ("gauss-2d", 0.8), ("gauss-3d", 1.5), ("model", 0.25)])
def test_each_method_recovers_a_known_centre(method, tol_mm):
    r = run_trials(_quiet_scene(), make(method), trials=3, mode="constant")
    assert r["status_counts"]["ok"] == 3
    assert r["error_mm"]["overall"]["max"] < tol_mm, r["error_mm"]


def test_user_view_hides_the_position_and_the_truth():
    spec = load_scene("paper-disc").sticker()
    v = user_view(spec)
    assert np.all(np.isnan(v.center))
    assert not hasattr(v, "imperfection")  # the spec type cannot carry the truth
    np.testing.assert_allclose(v.normal, spec.normal)


def test_model_on_the_paper_scene_beats_the_paper_methods():
    sc = load_scene("paper-disc")
    model = run_trials(sc, make("model"), trials=8, mode="random")
    g3 = run_trials(sc, make("gauss-3d"), trials=8, mode="random")
    assert model["success_rate"] == 1.0
    for ax in ("u", "v", "n"):
        assert model["error_mm"][ax]["mean"] < 0.35
    assert model["error_mm"]["overall"]["mean"] < g3["error_mm"]["overall"]["mean"]
    assert model["motion"]["time_s"] < g3["motion"]["time_s"] / 3
    # the estimate comes with its uncertainty and an estimated tilt
    d = model["trials_detail"][0]
    assert len(d["sd_mm"]) == 3 and all(0 < s < 1 for s in d["sd_mm"])
    assert model["tilt_error_deg"]["mean"] < 3.0 and "tilt_deg" not in model["error_mm"]


def test_no_sticker_is_not_found_and_the_arm_never_goes_to_an_estimate():
    sc = parse_scene({"sticker": [{"center_mm": [500, 0, 20], "remanence_uT": 0.001}]})
    for method in ("model", "gauss-2d", "scan-2d", "gauss-3d"):
        r = run_trials(sc, make(method), trials=2)
        assert r["status_counts"]["not_found"] == 2, (method, r["status_counts"])
        assert r["success_rate"] == 0.0
        for d in r["trials_detail"]:
            assert all(x is None for x in d["estimate_mm"])


def test_model_refuses_data_from_the_wrong_shape():
    # A 40 x 6 mm rectangle's field fitted as a disc must not come back as a confident answer
    # when the passes cross the sticker. (Known limit: from a start whose passes see only one
    # end of the rectangle, a disc can explain the data at noise level: a known limit of the
    # shape check, not yet measured as a benchmark.)
    from magsticker.robots.pose import Pose, facing_rotation
    from magsticker.sim.fast_world import FastWorld
    rect = _quiet_scene("rect", length_mm=40, width_mm=6, thickness_mm=3)
    spec = rect.sticker()
    wrong = user_view(load_scene("paper-disc").sticker())
    for i, off in enumerate(np.array([[5, 5, 10], [-3, 2, 10], [0, -4, 12]]) * MM):
        w = FastWorld(rect, trial_seed=i, start=Pose(spec.center + spec.frame @ off, facing_rotation(spec.normal)))
        loc = make("model").localize(w.arm, w.magnetometer, wrong)
        assert loc.status == "failed", (off, loc.status, loc.center)
        assert "does not explain" in loc.reason or "poorly determined" in loc.reason


def test_same_seed_same_json(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    for f in (a, b):
        assert main(["localize", "paper-disc", "--method", "gauss-2d", "--trials", "2", "--seed", "7",
                     "--json", str(f)]) == 0
    ja, jb = json.loads(a.read_text()), json.loads(b.read_text())
    for j in (ja, jb):
        for d in j["trials_detail"]:
            d.pop("wall_s"), d.pop("compute_ms")
        j.pop("compute_ms")
    assert ja == jb
    assert ja["method"] == "gauss-2d" and ja["axes"] == ["u", "v"] and ja["trials"] == 2
    assert set(ja["error_mm"]["overall"]) >= {"mean", "sd", "p95", "max"}


def test_unknown_method_is_a_clear_error(capsys):
    assert main(["localize", "paper-disc", "--method", "magic"]) == 2
    assert "--method must be one of" in capsys.readouterr().err


def test_an_unknown_method_name_lists_the_allowed_ones():
    from magsticker.errors import ConfigError
    from magsticker.localize.methods import names
    assert names() == ["scan-1d", "scan-2d", "gauss-1d", "gauss-2d", "gauss-3d", "gauss-3d-code", "model"]
    with pytest.raises(ConfigError) as e:
        make("magic")
    assert all(n in str(e.value) for n in names()) and "'magic'" in str(e.value)


def test_a_broken_estimator_fails_the_import_instead_of_vanishing(monkeypatch):
    import importlib
    import sys

    from magsticker.localize import methods
    monkeypatch.setitem(sys.modules, "magsticker.localize.model", None)  # importing it raises ImportError
    try:
        with pytest.raises(ImportError):
            importlib.reload(methods)
    finally:
        monkeypatch.undo()
        importlib.reload(methods)
    assert "model" in methods.names()


def test_table1_is_generated(tmp_path):
    from magsticker.repro import table1
    r = table1.run(trials=2, out=tmp_path)
    md = (tmp_path / "table1.md").read_text()
    assert md == r["markdown"]
    assert md.count("\n| ") == 2 * 13  # per axis and overall: header + 12 rows each
    assert "| gauss-3d | random | 0.3 +- 0.3 |" in md
    assert "| gauss-3d-code | random | 0.3 +- 0.3 |" in md  # compared with the paper's 3D row
    assert (tmp_path / "fig5.png").stat().st_size > 1000
    j = json.loads((tmp_path / "table1.json").read_text())
    assert set(j) >= {"model random", "scan-1d constant"}


def test_authors_code_radius_biases_the_approach_axis():
    """The scripts' R = 7.5 mm on an R = 10 mm disc misplaces the surface along n by about a
    millimetre in every trial (a bias, the paper's Y error), while the lateral axes are the
    same method's."""
    from magsticker.localize.paper import AUTHORS_CODE_RADIUS, Gauss3D, Gauss3DCode
    from magsticker.units import MM
    scene = load_scene("paper-disc")
    text = run_trials(scene, Gauss3D(), trials=3, seed=1, mode="constant")
    code = run_trials(scene, Gauss3DCode(), trials=3, seed=1, mode="constant")
    assert Gauss3DCode().approach_radius == AUTHORS_CODE_RADIUS == 7.5 * MM
    assert code["success_rate"] == 1.0
    n_code = [t["error_mm"]["n"] for t in code["trials_detail"]]
    assert min(n_code) > 0.7 and max(n_code) < 1.5, n_code
    assert abs(code["error_mm"]["u"]["mean"] - text["error_mm"]["u"]["mean"]) < 1e-9
    from magsticker.errors import ConfigError
    with pytest.raises(ConfigError, match="approach_radius"):
        Gauss3D(approach_radius=0.0)


def test_detector_stays_quiet_on_noise_and_sees_a_sticker():
    from magsticker.localize.common import detect, line_scan, noise_sd
    from magsticker.sim.fast_world import FastWorld
    none = parse_scene({"sticker": [{"center_mm": [500, 0, 20], "remanence_uT": 0.001}]})
    vals = []
    for seed in range(30):
        w = FastWorld(none, seed)
        s = line_scan(w.arm, w.magnetometer, w.arm.pose().position, [1, 0, 0], 0.03, 0.02)
        vals.append(detect(s, noise_sd(s.field)))
    assert max(vals) < 0.8, vals
    w = FastWorld(load_scene("paper-disc"), 0)
    c = w.scene.sticker().center
    s = line_scan(w.arm, w.magnetometer, c + [0, 0.01, 0.02], [1, 0, 0], 0.03, 0.02)
    assert detect(s, noise_sd(s.field)) > 1.0  # 2 cm up and 1 cm aside it is still seen


def test_model_is_efficient_on_an_ideal_scene():
    """With only sensor noise left, the error is of the size of the Cramer-Rao bound."""
    from benchmarks.crb import run
    r = run(trials=8, seed=3)
    assert r["trials_ok"] == 8
    for k in range(3):
        assert 0.3 < r["ratio"][k] < 2.0, r
        assert r["crb_median_mm"][k] < 0.1  # tens of micrometres: noise is not what limits us


@pytest.mark.parametrize("trial, offset_mm", [(53, [37.1, 17.6, 30.0]), (190, [16.04, -10.76, 30.0])])
def test_model_from_far_finds_the_sticker_without_touching_it(trial, offset_mm):
    # Two far starts of paper-disc-far that once failed: one planned a pass 1 mm into the face
    # (a weak fit traded remanence for depth), one fitted the ambient gradient as a sticker
    # 10 cm away. Now: found, and the pad stays well clear of the face all the way.
    from magsticker.robots.pose import Pose, facing_rotation
    from magsticker.sim.fast_world import FastWorld
    sc = load_scene("paper-disc-far")
    spec = sc.sticker()
    start = Pose(spec.center + spec.frame @ (np.array(offset_mm) * MM), facing_rotation(spec.normal))
    w = FastWorld(sc, trial_seed=sc.seed * 100_003 + trial, start=start)
    loc = make("model").localize(w.arm, w.magnetometer, user_view(spec))
    truth, normal = w.sticker_truth_in_arm_frame(spec.name)
    assert loc.status == "ok", loc.reason
    assert np.linalg.norm(loc.center - truth) < 1 * MM
    heights = (w.arm.pose_trace(0.0, w.arm.now()).position - truth) @ normal
    assert heights.min() > 3 * MM, heights.min() / MM


def test_model_finds_a_ring_whose_strongest_sample_lies_over_its_annulus():
    # ring-lock trial 117: the first pass runs 13 mm off the centre, along the annulus; a start
    # grid of +-12 mm around the strongest sample missed the centre and every fit converged
    # 15 mm off (refused). The ring's grid now reaches its outer radius plus 4 mm.
    from magsticker.robots.pose import Pose, facing_rotation
    from magsticker.sim.fast_world import FastWorld
    sc = load_scene("ring-lock")
    spec = sc.sticker()
    start = Pose(spec.center + spec.frame @ (np.array([-13.405, 0.5418, 10.0]) * MM), facing_rotation(spec.normal))
    w = FastWorld(sc, trial_seed=sc.seed * 100_003 + 117, start=start)
    loc = make("model").localize(w.arm, w.magnetometer, user_view(spec))
    truth, _ = w.sticker_truth_in_arm_frame(spec.name)
    assert loc.status == "ok", loc.reason
    assert np.linalg.norm(loc.center - truth) < 1 * MM


def test_an_arm_settling_off_its_targets_biases_a_paper_method_once_not_per_move():
    # A settle offset along v: the paper methods' measured scans are right, their last
    # commanded move lands off by the offset (once, however many moves they made); u and
    # the model estimate are untouched.
    base = _quiet_scene()
    shifted = _quiet_scene()
    from dataclasses import replace
    shifted = replace(shifted, arm=replace(shifted.arm, settle_offset=np.array([0.0, 0.5 * MM, 0.0])))
    for method in ("gauss-2d", "gauss-3d"):
        r0 = run_trials(base, make(method), trials=2, mode="constant")
        r1 = run_trials(shifted, make(method), trials=2, mode="constant")
        for d0, d1 in zip(r0["trials_detail"], r1["trials_detail"]):
            dv = (d1["estimate_mm"][1] - d1["truth_mm"][1]) - (d0["estimate_mm"][1] - d0["truth_mm"][1])
            assert dv == pytest.approx(0.5, abs=0.1), method
            assert abs(d1["estimate_mm"][0] - d0["estimate_mm"][0]) < 0.1
    m = run_trials(shifted, make("model"), trials=2, mode="constant")
    assert m["error_mm"]["v"]["mean"] < 0.1


def test_a_gaussian_fit_that_finds_a_dip_is_refused_not_followed(monkeypatch):
    # curve_fit can converge on a narrow negative dip of the noise at a pass edge (seen on
    # 10 mm passes: -13 uT, sigma 1.4 mm); the method must refuse it, not move there
    from magsticker.localize import paper
    from magsticker.units import UT
    spec = _quiet_scene().sticker()
    s = np.linspace(-5, 5, 300) * MM
    monkeypatch.setattr(paper, "fit_gaussian", lambda s, bz, st: (4.6 * MM, np.array([-13.0, 4.6, 1.4, 80.0])))
    mu, why = paper.Gauss1D().peak(s, np.full(s.size, 80 * UT), spec, 10 * MM)
    assert mu is None and "dip" in why
    monkeypatch.undo()
    rng = np.random.default_rng(3)
    bump = 80 * UT + 300 * UT * np.exp(-0.5 * ((s - 1 * MM) / (8 * MM)) ** 2) + rng.normal(0, 1.5 * UT, s.size)
    mu, why = paper.Gauss1D().peak(s, bump, spec, 10 * MM)
    assert mu == pytest.approx(1 * MM, abs=0.3 * MM) and why == ""


def test_noise_sd_recovers_white_noise_through_steps_and_ramps():
    from magsticker.localize.common import noise_sd
    from magsticker.units import UT
    rng = np.random.default_rng(5)
    white = rng.normal(0, 2 * UT, (4000, 3))
    np.testing.assert_allclose(noise_sd(white), 2 * UT, rtol=0.06)
    still = white[:, 0] + np.where(np.arange(4000) > 2000, 50 * UT, 0.0)  # a step of 50 uT
    assert noise_sd(still, order=1) == pytest.approx(2 * UT, rel=0.06)
    ramp = white + np.linspace(0, 5000 * UT, 4000)[:, None]  # a scan's steady rise
    np.testing.assert_allclose(noise_sd(ramp), 2 * UT, rtol=0.06)
    assert noise_sd(white[:3]).shape == (3,) and noise_sd(white[:2, 0], order=1, default=7.0) == 7.0


def test_the_solver_says_when_it_did_not_converge():
    from magsticker.localize.model.solver import least_squares_lm

    def fun(x):  # Rosenbrock's valley as residuals: minimum at (1, 1)
        return np.array([10 * (x[1] - x[0] ** 2), 1 - x[0]])

    def jac(x):
        return np.array([[-20 * x[0], 10.0], [-1.0, 0.0]])

    lo, hi = np.full(2, -5.0), np.full(2, 5.0)
    done = least_squares_lm(fun, jac, np.array([-1.2, 1.0]), lo, hi)
    assert done.converged and 2 < done.iterations < 50
    np.testing.assert_allclose(done.x, 1.0, atol=1e-3)
    cut = least_squares_lm(fun, jac, np.array([-1.2, 1.0]), lo, hi, max_iter=2)
    assert not cut.converged and cut.iterations == 2


def test_a_fit_whose_solver_did_not_converge_is_refused():
    from dataclasses import replace

    from magsticker.localize.common import Stopwatch
    from magsticker.localize.model import ModelConfig, ModelFit, Parameters
    from magsticker.localize.model.gate import judge
    fit = ModelFit(center=np.array([0.5, 0.0, 0.02]), frame=np.eye(3), remanence=0.4, ambient=np.zeros(3),
                   latency=0.0, covariance=np.eye(3) * 1e-10, sd=np.full(3, 1e-5), latency_sd=np.inf,
                   residual_rms=1e-6, normalized_rms=1.0, signal_rms=1e-4, cost=1.0, converged=True, iterations=7,
                   tube=False, origin=np.zeros(3), parameters=Parameters.from_vector(np.zeros(15)))
    ok = judge(fit, ModelConfig(), ("u", "v", "n"), Stopwatch(), [])
    assert ok.ok and np.array_equal(ok.center, fit.center) and np.array_equal(ok.normal, [0, 0, 1])
    refused = judge(replace(fit, converged=False, iterations=50), ModelConfig(), ("u", "v", "n"), Stopwatch(), [])
    assert refused.status == "failed" and "did not converge in 50 iterations" in refused.reason
    assert np.all(np.isnan(refused.center))


def test_a_model_localization_carries_its_passes_and_they_refit_to_the_same_answer():
    from magsticker.localize.common import noise_sd
    from magsticker.localize.model import ModelFit, ModelLocalizer, StickerFieldModel
    from magsticker.robots.pose import Pose, facing_rotation
    from magsticker.sim.fast_world import FastWorld
    sc = load_scene("paper-disc")
    spec = sc.sticker()
    w = FastWorld(sc, trial_seed=4, start=Pose(spec.center + spec.frame @ np.array([3, -4, 10]) * MM,
                                               facing_rotation(spec.normal)))
    m, seen = ModelLocalizer(), user_view(spec)
    loc = m.localize(w.arm, w.magnetometer, seen)
    assert loc.ok and len(loc.scans) >= 2 and len(loc.compute_cpu_s) == len(loc.compute_s) >= 2
    sigma = noise_sd(np.concatenate([s.field for s in loc.scans]))
    fit = m.fit(loc.scans, seen, StickerFieldModel(seen), seen.frame, sigma, fit_latency=True)
    assert isinstance(fit, ModelFit) and fit.converged
    assert np.linalg.norm(fit.center - loc.center) < 0.05 * MM
    again = m.fit(loc.scans, seen, StickerFieldModel(seen), seen.frame, sigma, fit_latency=True, init=fit)
    assert again is not None and again.cost <= fit.cost * (1 + 1e-6)


def test_impossible_model_settings_are_refused():
    from magsticker.errors import ConfigError
    from magsticker.localize.model import ModelConfig, ModelLocalizer
    for bad in ({"scan_speed": 0.0}, {"bin_size": 0}, {"bin_size": 1.5}, {"approach_fraction": 1.5},
                {"remanence_prior_sd": -0.1}, {"max_extra_passes": -1}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            ModelConfig(**bad)
    assert ModelLocalizer(ModelConfig(remanence_prior_sd=None, scan_speed=0.005)).config.scan_speed == 0.005


def test_the_reported_covariance_includes_the_chips_mounting_and_shrinks_with_a_calibration():
    from dataclasses import replace as _replace

    from magsticker.localize.model.uncertainty import mounting_covariance
    from magsticker.localize.scan import Scan
    from magsticker.sensors.geometry import MOUNT_OFFSET_SD, MOUNT_TILT_SD, FingertipGeometry

    pads = np.c_[np.linspace(-0.01, 0.01, 5), np.zeros(5), np.full(5, 0.010)]  # 10 mm over the face
    rot = np.diag([1.0, -1.0, -1.0])  # the pad facing down
    scan = Scan(np.zeros(5), pads, rot, np.zeros((5, 3)), np.zeros(5, bool))
    geo = FingertipGeometry()
    cov = mounting_covariance(geo, [scan], np.zeros(3), np.array([0.0, 0.0, 1.0]))
    h = 0.010 + geo.depth
    np.testing.assert_allclose(np.diag(cov), [MOUNT_OFFSET_SD**2 + (h * MOUNT_TILT_SD) ** 2] * 2 + [MOUNT_OFFSET_SD**2])
    calibrated = _replace(geo, offset_sd=np.full(3, 0.01e-3), tilt_sd=np.full(3, np.radians(0.1)))
    assert np.all(np.diag(mounting_covariance(calibrated, [scan], np.zeros(3), np.array([0.0, 0.0, 1.0])))
                  < np.diag(cov) / 50)


def test_model_reports_an_sd_that_covers_the_mounting_it_cannot_see():
    r = run_trials(load_scene("paper-disc"), make("model"), trials=4)
    sds = np.array([d["sd_mm"] for d in r["trials_detail"]])
    assert np.all(sds[:, :2] > 0.2) and np.all(sds[:, 2] > 0.25)  # mounting 0.2 mm + tilt, n floor 0.18 mm


def test_a_rects_own_floor_widens_its_sd_along_its_length_only():
    from magsticker.errors import ConfigError
    from magsticker.localize.model import ModelConfig, ModelLocalizer

    cfg = ModelConfig()
    assert cfg.floor_for("disc") == cfg.model_floor and cfg.floor_for("rect")[0] > cfg.model_floor[0]
    scene = load_scene("rect-drawer")
    with_floor = run_trials(scene, ModelLocalizer(), trials=2)["trials_detail"]
    without = run_trials(scene, ModelLocalizer(ModelConfig(shape_floors=())), trials=2)["trials_detail"]
    for a, b in zip(with_floor, without, strict=True):
        assert a["estimate_mm"] == b["estimate_mm"]  # the same fit: only the reported sd differs
        # the floor lies along the fit's own (slightly tilted) axes, the sd along the sticker's
        assert a["sd_mm"][0] ** 2 == pytest.approx(b["sd_mm"][0] ** 2 + (cfg.floor_for("rect")[0] * 1e3) ** 2,
                                                   rel=1e-2)
        assert a["sd_mm"][1:] == pytest.approx(b["sd_mm"][1:], rel=1e-2)
    with pytest.raises(ConfigError, match=r"shape_floors\['rect'\] must be three sds"):
        ModelConfig(shape_floors=(("rect", (0.1e-3, -1.0, 0.0)),))


def test_frames_that_arrive_in_a_burst_give_a_finite_pad_velocity():
    from magsticker.localize.model.samples import bin_pass
    from magsticker.localize.scan import Scan

    n = 12
    t_arrival = np.repeat([1.0, 1.03, 1.06], 4)  # USB delivered four frames at a time
    t_measured = 1.0 + np.arange(n) * 0.01  # the device clock: 100 Hz
    pos = np.c_[t_measured * 0.01, np.zeros(n), np.full(n, 0.02)]  # 10 mm/s along x
    scan = Scan(t_arrival, pos, np.eye(3), np.zeros((n, 3)), np.zeros(n, bool), t_measured=t_measured)
    vel = bin_pass(scan, 2).vel
    assert np.all(np.isfinite(vel)) and np.allclose(vel[:, 0], 0.01)
