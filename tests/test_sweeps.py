"""Sweeps: spec errors before any work, designs reproducible from their seed, the same rows
on 1 and 2 workers, a resumed sweep finishing with the same rows, the sticker limits'
physics, and the design tool writing a scene that loads and localizes."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from magsticker.cli import main
from magsticker.errors import ConfigError, MagstickerError
from magsticker.sensors.geometry import FingertipGeometry
from magsticker.spec.scene import load_scene, parse_scene, shipped_scenes
from magsticker.spec.validation import read_toml
from magsticker.sweeps.build import build
from magsticker.sweeps.designs import designs
from magsticker.sweeps.limits import sticker_limits
from magsticker.sweeps.metrics import design_metrics, pareto
from magsticker.sweeps.run import SWEEP_KEY, open_store, plan_units, run_sweep, run_unit
from magsticker.sweeps.scene_file import scene_toml
from magsticker.sweeps.spec import load_sweep, parse_sweep
from magsticker.units import MM

SMALL = {"base": "paper-disc", "method": "model", "rigs": 2, "trials": 1,
         "grid": {"sticker.radius_mm": [7.5, 10.0]}}
TIMING = ("wall_s", "compute_ms", "detail")


def _same(rows):
    """Rows without their timings (the detail JSON holds them too)."""
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


@pytest.mark.parametrize("change, message", [
    ({"grid": {"sticker.colour": [1]}}, r"\[grid.sticker.colour\] is not an axis"),
    ({"grid": {"sticker.radius_mm": []}}, r"\[grid.sticker.radius_mm\] must be a non-empty list"),
    ({"grid": {"sticker.radius_mm": ["big"]}}, r"\[grid.sticker.radius_mm\] values must be numbers"),
    ({"grid": {"sensor.gain_sel": [7.5]}}, r"\[grid.sensor.gain_sel\] values must be whole numbers"),
    ({"grid": {"plan.method": ["laser"]}}, r"\[grid.plan.method\] values must be one of"),
    ({"grid": None, "random": {"designs": 3, "sticker.remanence_uT": [5000.0, 3000.0]}},
     r"\[random.sticker.remanence_uT\] must be a range \[low, high\] with low <= high"),
    ({"grid": {}}, r"\[grid\] names no axis"),
    ({"rigs": 0}, r"\[rigs\] must be >= 1"),
    ({"base": "no-such-scene"}, r"no-such-scene: \[file\] does not exist"),
    ({"colour": "red"}, r"\[scene\] unknown key\(s\): colour"),
    ({"method": "gauss-2d", "grid": {"plan.pass_length_mm": [20.0]}}, r"is a setting of method 'model'"),
    ({"random": {"sticker.radius_mm": [5.0, 10.0]}}, r"sticker.radius_mm also in \[grid\]"),
])
def test_spec_errors_name_the_file_and_the_key(change, message):
    data = {k: v for k, v in {**SMALL, **change}.items() if v is not None}
    with pytest.raises(MagstickerError, match=message):
        parse_sweep(data, "spec.toml")


def test_an_impossible_design_is_refused_with_the_design_and_the_key():
    spec = parse_sweep({**SMALL, "grid": {"sensor.digital_filter": [4, 0], "sensor.oversampling": [0]}}, "s.toml")
    d = designs(spec)
    build(spec, d[0])
    with pytest.raises(ConfigError, match=r"s.toml: design 1 \(digital_filter=0 oversampling=0\): .*\[sensor\]"):
        build(spec, d[1])


def test_a_bad_spec_on_the_command_line_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('base = "paper-disc"\n[grid]\n"sticker.radius_mm" = [-1.0]\n')
    assert main(["sweep", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "radius_mm" in err and "must be > 0" in err
    assert not (tmp_path / "out").exists()


def test_grid_and_random_designs_are_the_same_from_the_same_seed():
    data = {**SMALL, "grid": {"sticker.radius_mm": [5.0, 10.0], "sticker.thickness_mm": [1.0, 2.0]},
            "random": {"designs": 3, "seed": 7, "sticker.remanence_uT": [3000.0, 5000.0],
                       "sensor.gain_sel": [5, 7], "plan.method": ["model"]}}
    a, b = designs(parse_sweep(data)), designs(parse_sweep(data))
    assert a == b and len(a) == 12 and [d.index for d in a] == list(range(12))
    assert [d.get("sticker.radius_mm") for d in a[:6]] == [5.0] * 6  # the last grid axis varies fastest
    rem = [d.get("sticker.remanence_uT") for d in a]
    assert all(3000.0 <= r <= 5000.0 for r in rem) and len(set(rem)) == 12  # own draws per grid point
    assert {d.get("sensor.gain_sel") for d in a} <= {5, 6, 7}
    other = designs(parse_sweep({**data, "random": {**data["random"], "seed": 8}}))
    assert [d.get("sticker.remanence_uT") for d in other] != rem


def test_the_same_rows_on_one_and_two_workers(tmp_path):
    spec = parse_sweep(SMALL)
    one = run_sweep(spec, open_store(spec, tmp_path / "one"), jobs=1)
    two = run_sweep(spec, open_store(spec, tmp_path / "two"), jobs=2)
    assert len(one) == 4 and _same(one) == _same(two)
    assert [tuple(r[k] for k in SWEEP_KEY) for r in one] == [(0, 1000, 0), (0, 1001, 0), (1, 1000, 0), (1, 1001, 0)]
    assert {r["sticker.radius_mm"] for r in one} == {7.5, 10.0} and len({r["run_id"] for r in one}) == 1
    assert one[0]["error_u_mm"] != one[2]["error_u_mm"]  # the designs differ
    # every ok model trial carries its scans' Cramer-Rao bound: tens of micrometres, below the
    # typical rig's error (the chip's noise is not what limits a rig)
    for r in one:
        assert r["status"] == "ok"
        crb = [r[f"crb_{a}_mm"] for a in "uvn"]
        assert all(0.001 < b < 0.1 for b in crb), crb
    assert np.median([r["crb_n_mm"] for r in one]) < np.median([r["error_overall_mm"] for r in one])


def test_an_interrupted_sweep_resumed_finishes_with_the_same_rows(tmp_path):
    spec = parse_sweep(SMALL)
    full = run_sweep(spec, open_store(spec, tmp_path / "full"), jobs=1)
    store = open_store(spec, tmp_path / "cut")
    for u in plan_units(spec, [build(spec, d) for d in designs(spec)])[:3]:  # stopped after 3 of 4 units
        store.append(run_unit(u))
    store.flush()
    with pytest.raises(ConfigError, match="holds a run already"):
        open_store(spec, tmp_path / "cut")
    with pytest.raises(ConfigError, match="that run was"):
        open_store(replace(spec, rigs=3), tmp_path / "cut", resume=True)
    resumed = run_sweep(spec, open_store(spec, tmp_path / "cut", resume=True), jobs=1)
    assert _same(resumed) == _same(full)
    assert [r["wall_s"] for r in resumed[:3]] != [r["wall_s"] for r in full[:3]]  # the first 3 were kept, not rerun


def test_the_sweep_command_writes_rows_summary_and_plots_only_under_out(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text('base = "paper-disc"\nrigs = 2\ntrials = 1\n[grid]\n"sticker.thickness_mm" = [1.0, 2.0]\n')
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--jobs", "1"]) == 0
    names = {p.name for p in (tmp_path / "out").iterdir()}
    assert {"results.parquet", "run.json", "summary.md", "pareto_accuracy_time.png",
            "pareto_force_thickness.png", "pareto_detection_radius.png"} <= names
    assert set(p.name for p in tmp_path.iterdir()) == {"s.toml", "out"}
    summary = (tmp_path / "out" / "summary.md").read_text()
    assert "thickness_mm=1" in summary and "thickness_mm=2" in summary
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2  # never overwritten


def test_the_bound_tightens_with_more_scans_and_loosens_with_more_noise():
    from magsticker.localize.model import ModelLocalizer
    from magsticker.localize.model.bound import chip_noise, cramer_rao_bound
    from magsticker.sim.fast_world import FastWorld
    from magsticker.spec.scene import load_scene
    from magsticker.spec.sticker import user_view

    scene = load_scene("paper-disc")
    spec, world = scene.sticker(), FastWorld.at_start(scene, trial_seed=1)
    loc = ModelLocalizer().localize(world.arm, world.magnetometer, user_view(spec))
    assert loc.ok and loc.scans
    center, _ = world.sticker_truth_in_arm_frame(spec.name)
    sigma = chip_noise(scene.sensor.settings)

    def bound(scans, noise):
        return cramer_rao_bound(scans, user_view(spec), center, world.stickers[spec.name].remanence,
                                world.ambient.field, scene.sensor.settings.conversion_time, noise)

    full = bound(loc.scans, sigma)
    assert np.all(np.isfinite(full)) and np.all(full > 0)
    assert np.all(bound([*loc.scans, loc.scans[0]], sigma) <= full * (1 + 1e-9))  # a scan more never loosens it
    # the bound scales with the noise (all but the remanence prior, which stays as it is)
    assert np.allclose(bound(loc.scans, 2 * sigma), 2 * full, rtol=0.01)


def test_sticker_limits_follow_the_physics():
    scene = load_scene("paper-disc")
    def sized(r, t):
        s = replace(scene.sticker(), radius=r * MM, thickness=t * MM)
        return replace(scene, stickers=(s,))
    small, paper, thick = sticker_limits(sized(5, 2)), sticker_limits(sized(10, 2)), sticker_limits(sized(10, 4))
    assert paper.force_range == pytest.approx(20.0, rel=0.02)  # the calibration: 20 N at 1 mm
    assert small.force_range == pytest.approx(20.0 * 25 / 100, rel=0.05)  # force grows with the pressed area
    assert thick.force_resolution < paper.force_resolution  # a thicker disc reads force finer
    assert small.detection_range < paper.detection_range < thick.detection_range
    drawer = sticker_limits(load_scene("rect-drawer"))
    assert drawer.force_range is None and drawer.detection_range > 0


def test_pareto_keeps_the_designs_nothing_beats_on_both():
    assert pareto([(1, 5), (2, 2), (3, 3), (5, 1), (2, 2.5)]) == [0, 1, 3]


@pytest.mark.parametrize("name", sorted(shipped_scenes()))
def test_a_scene_written_back_loads_as_the_same_scene(name, tmp_path):
    path = shipped_scenes()[name]
    again = tmp_path / "again.toml"
    again.write_text(scene_toml(read_toml(path), ["written back"]))
    a, b = load_scene(path), load_scene(again)
    assert repr(replace(a, source="")) == repr(replace(b, source=""))


def test_design_writes_a_scene_that_loads_and_localizes(tmp_path, capsys):
    out = tmp_path / "d"
    code = main(["design", "--face-mm", "20", "--max-thickness-mm", "2", "--force-n", "20", "--rigs", "2",
                 "--trials", "1", "--time-s", "30", "--jobs", "1", "--out", str(out)])
    text = capsys.readouterr().out
    assert code in (0, 1) and "recommended: disc" in text and "predicted p90 rig error" in text
    scene = load_scene(out / "design.toml")
    st = scene.sticker()
    assert st.radius <= 10 * MM + 1e-12 and st.thickness <= 2 * MM + 1e-12
    assert sticker_limits(scene).force_range >= 20.0 * 0.999
    assert main(["localize", str(out / "design.toml"), "--method", "model", "--trials", "1"]) == 0
    assert parse_scene(read_toml(out / "design.toml")).name.endswith("-design")


def test_load_sweep_reads_the_shipped_example():
    spec = load_sweep(Path(__file__).parents[1] / "docs" / "sweeps" / "disc-size.toml")
    assert len(designs(spec)) == 200 and spec.rigs == 10


def test_each_rig_localizes_with_its_own_fingertip_and_a_failed_calibration_is_said():
    spec = parse_sweep({**SMALL, "fingertip": "calibrated"})
    built = [build(spec, d) for d in designs(spec)]
    tip = FingertipGeometry(offset=np.array([0.1, -0.1, 0.0]) * MM)
    units = plan_units(spec, built, {1000: tip, 1001: "no sticker found"})
    assert [(u.rig_seed, u.fingertip) for u in units[:2]] == [(1000, "calibrated"),
                                                             (1001, "nominal (calibration failed: no sticker found)")]
    assert units[0].method.kwargs["geometry"] is tip and "geometry" not in units[1].method.kwargs
    assert run_unit(units[0])["error_u_mm"] != run_unit(replace(units[0], method=built[0].method))["error_u_mm"]


@pytest.mark.slow
def test_a_calibrated_sweep_calibrates_each_rig_once_and_resumes_with_its_files(tmp_path):
    spec = parse_sweep({**SMALL, "rigs": 1, "fingertip": "calibrated", "grid": {"sticker.radius_mm": [10.0]}})
    rows = run_sweep(spec, open_store(spec, tmp_path / "o"), jobs=1)
    cal = tmp_path / "o" / "fingertips" / "rig-1000.json"
    assert rows[0]["fingertip"] == "calibrated" and cal.exists()
    stamp = cal.stat().st_mtime_ns
    again = run_sweep(spec, open_store(spec, tmp_path / "o", resume=True), jobs=1)
    assert cal.stat().st_mtime_ns == stamp and _same(again) == _same(rows)


@pytest.mark.slow
def test_the_same_rows_on_a_local_ray(tmp_path):
    ray = pytest.importorskip("ray")
    spec = parse_sweep(SMALL)
    one = run_sweep(spec, open_store(spec, tmp_path / "one"), jobs=1)
    try:
        on_ray = run_sweep(spec, open_store(spec, tmp_path / "ray"), jobs=2, ray="auto")
    finally:
        ray.shutdown()
    assert _same(on_ray) == _same(one)


def test_plan_axes_become_the_models_settings_and_scene_axes_the_scenes():
    spec = parse_sweep({**SMALL, "grid": {"plan.pass_length_mm": [20.0], "plan.max_extra_passes": [2],
                                          "sensor.gain_sel": [5], "start.standoff_mm": [15.0]}})
    b = build(spec, designs(spec)[0])
    cfg = b.method.kwargs["config"]
    assert cfg.pass_length == pytest.approx(20 * MM) and cfg.max_extra_passes == 2
    assert b.scene.sensor.settings.gain_sel == 5 and b.scene.start.standoff == pytest.approx(15 * MM)
    assert b.scene.sticker().radius == load_scene("paper-disc").sticker().radius  # the rest is the base's


def test_a_written_scene_keeps_awkward_strings_and_refuses_what_toml_cannot_hold(tmp_path):
    data = {"name": 'a "quoted"\\ name', "sticker": [{"name": "key", "radius_mm": 7.5}]}
    p = tmp_path / "s.toml"
    p.write_text(scene_toml(data))
    assert read_toml(p) == data
    with pytest.raises(TypeError, match="finite"):
        scene_toml({"seed": float("nan")})


def test_design_figures_are_each_rigs_mean_then_the_median_and_p90_rig():
    spec = parse_sweep(SMALL)
    b = build(spec, designs(spec)[0])

    def row(rig, err, status="ok", t=4.0):
        e = None if status != "ok" else err
        return {"design": 0, "rig_seed": rig, "status": status, "error_u_mm": e, "error_v_mm": e, "error_n_mm": e,
                "error_overall_mm": e, "sd_u_mm": 0.1, "sd_v_mm": 0.1, "sd_n_mm": 0.2, "motion_time_s": t,
                "compute_ms": 10.0}

    rows = [row(r, 0.1 * (r - 999)) for r in range(1000, 1010)] + [row(1000, 0.3), row(1001, 9.0, "failed")]
    m = design_metrics(b, rows)
    means = [0.2] + [0.1 * k for k in range(2, 11)]  # rig 1000: (0.1 + 0.3) / 2; the failed trial has no error
    assert m.error.at("median", "u") == pytest.approx(float(np.median(means)))
    assert m.error.at("p90", "overall") == pytest.approx(float(np.percentile(means, 90)))
    assert m.error.at("worst", "n") == pytest.approx(1.0)
    assert m.success == pytest.approx(11 / 12)  # ok and under 2 mm, over all trials
    assert dict(m.statuses) == {"ok": 11, "not_found": 0, "failed": 1} and m.rigs == 10


def test_a_sweep_draws_its_rigs_from_the_typical_truth_unless_told(tmp_path):
    """Like every population, a sweep's rigs carry the typical truth profile by default; the
    spec's ``profile`` chooses another, and the base scene and every design carry it."""
    from magsticker.sweeps.build import build
    from magsticker.sweeps.designs import designs
    from magsticker.sweeps.spec import parse_sweep

    spec = parse_sweep({"base": "paper-disc", "grid": {"sticker.radius_mm": [8.0]}}, "t.toml")
    assert spec.profile == "typical" and spec.base_scene().profile.name == "typical"
    assert build(spec, designs(spec)[0]).scene.profile.name == "typical"
    none = parse_sweep({"base": "paper-disc", "profile": "none", "grid": {"sticker.radius_mm": [8.0]}}, "t.toml")
    assert build(none, designs(none)[0]).scene.profile.name == "none"
    with pytest.raises(MagstickerError, match=r"t\.toml: \[profile\] must be one of"):
        parse_sweep({"base": "paper-disc", "profile": "gentle", "grid": {"sticker.radius_mm": [8.0]}}, "t.toml")
