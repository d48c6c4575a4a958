"""The 3-D view: a recording read back with rerun's own reader holds what a run showed."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest
from rerun.chunk import RrdReader

from magsticker.localize.model import ModelLocalizer
from magsticker.sim.fast_world import FastWorld
from magsticker.spec.scene import load_scene
from magsticker.spec.sticker import user_view
from magsticker.views import RerunView, observe
from magsticker.views.geometry import SCALE_95, ellipsoid_95, quaternion
from magsticker.views.rerun_view import TRUTH_LABEL


def read_rrd(path):
    """entity path -> list of its rows (dicts of column -> value), in the file's order."""
    rows = defaultdict(list)
    for chunk in RrdReader(path).stream().to_chunks():
        batch = chunk.to_record_batch()
        cols = {}
        for name in batch.schema.names:
            col = batch.column(name)
            if name in ("wall_time", "device_time", "log_time"):
                col = col.cast("int64")
            cols[name] = col.to_pylist()
        for i in range(batch.num_rows):
            rows[str(chunk.entity_path)].append({k: v[i] for k, v in cols.items()})
    return rows


def last(rows):
    timed = [r for r in rows if r.get("device_time") is not None]
    return max(timed, key=lambda r: r["device_time"])


def test_ellipsoid_95_holds_95_percent_of_draws():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(3, 3)) * 1e-4
    cov = a @ a.T
    e = ellipsoid_95(np.zeros(3), cov)
    x = rng.multivariate_normal(np.zeros(3), cov, 40_000)
    inside = np.sum(((x @ e.axes) / e.half_sizes) ** 2, axis=1) <= 1
    assert abs(inside.mean() - 0.95) < 0.005
    np.testing.assert_allclose(ellipsoid_95(np.zeros(3), np.diag([1.0, 4.0, 9.0])).half_sizes,
                               SCALE_95 * np.array([1, 2, 3]))
    np.testing.assert_allclose(quaternion(np.eye(3)), [0, 0, 0, 1])


@pytest.fixture(scope="module")
def viewed_localization(tmp_path_factory):
    """One model localization drawn to an .rrd, and the same one without a view."""
    scene = load_scene("paper-disc")
    spec = scene.stickers[0]
    path = tmp_path_factory.mktemp("view") / "loc.rrd"
    world = FastWorld.at_start(scene, trial_seed=7)
    with RerunView("magsticker test", rrd=path, sticker=user_view(spec)) as view:
        arm, mag = observe(world.arm, world.magnetometer, view)
        method = ModelLocalizer()
        method.observer = view
        loc = method.localize(arm, mag, user_view(spec))
        view.log_truth(*world.sticker_truth_in_arm_frame())
        unread = len(world.magnetometer.read_available())  # arrived, never read by the method
    st = world.magnetometer.stats
    plain = FastWorld.at_start(scene, trial_seed=7)
    alone = ModelLocalizer().localize(plain.arm, plain.magnetometer, user_view(spec))
    return path, loc, alone, view, st.received - st.overflowed - unread


def test_a_view_changes_nothing_the_estimator_sees(viewed_localization):
    _, loc, alone, _, _ = viewed_localization
    assert loc.ok and alone.ok
    np.testing.assert_array_equal(loc.center, alone.center)
    np.testing.assert_array_equal(loc.covariance, alone.covariance)


def test_the_recording_holds_every_sample_taken_the_path_the_fits_and_the_truth(viewed_localization):
    path, loc, _, view, taken = viewed_localization
    rows = read_rrd(path)
    assert view.samples == taken > 100
    for axis in ("bx", "by", "bz"):  # one row per sample, plus the series' static style
        assert len([r for r in rows[f"/field/{axis}"] if r.get("device_time") is not None]) == taken
    # every sample is a point (with its field arrow) in the last row of its motion's entity
    points = [len(last(rows[e])["Points3D:positions"]) for e in rows if e.startswith("/world/samples/")]
    arrows = [len(last(rows[e])["Arrows3D:vectors"]) for e in rows if e.startswith("/world/field/")]
    assert sum(points) == sum(arrows) == taken
    assert sum(len(s) for s in loc.scans) <= taken
    paths = [e for e in rows if e.startswith("/world/path/")]
    assert len(paths) == view.passes >= len(loc.scans)
    assert len(rows["/world/pad"]) == view.passes
    # the estimate as each pass's fit landed, with its 95 % ellipsoid, in mm
    fits = rows["/world/sticker/estimate"]
    assert len(fits) >= 2 and len(rows["/world/sticker/estimate_95"]) == len(fits)
    assert [r["Cylinders3D:labels"][0] for r in fits][-1].startswith("fit, ")
    (truth,) = rows["/world/sticker/truth"]
    assert truth["Cylinders3D:labels"] == [TRUTH_LABEL]
    # both timelines: the devices' clock and the host's wall clock (ns)
    bx = [r for r in rows["/field/bx"] if r.get("device_time") is not None]
    dev = np.array([r["device_time"] for r in bx]) / 1e9
    wall = np.array([r["wall_time"] for r in bx]) / 1e9
    np.testing.assert_allclose(wall - dev, view.wall_offset, atol=1e-6)


def test_localize_command_writes_a_view_of_its_first_trial(tmp_path, capsys):
    from magsticker.cli import main

    rrd = tmp_path / "run.rrd"
    assert main(["localize", "paper-disc", "--method", "scan-2d", "--trials", "1", "--jobs", "1",
                 "--rrd", str(rrd)]) == 0
    out = capsys.readouterr().out
    n = int(out.split("view: ")[1].split(" samples")[0])
    rows = read_rrd(rrd)
    assert len([r for r in rows["/field/bz"] if r.get("device_time") is not None]) == n > 50
    assert rows["/world/sticker/truth"][0]["Cylinders3D:labels"] == [TRUTH_LABEL]
    assert rows["/world/sticker/estimate"][-1]["Cylinders3D:labels"] == ["estimate (ok)"]
    texts = [r["TextLog:text"][0] for r in rows["/log"]]
    assert texts[0].startswith("scan-2d: start") and texts[-1] == "result: ok"
    before = rrd.read_bytes()
    assert main(["localize", "paper-disc", "--method", "scan-2d", "--trials", "1", "--rrd", str(rrd)]) == 2
    assert "exists; pass --force" in capsys.readouterr().err and rrd.read_bytes() == before


def samples_in(rows):
    return len([r for r in rows["/field/bx"] if r.get("device_time") is not None])


@pytest.mark.slow  # a registration's dense raster: some 15 s on a shared core
def test_register_command_draws_its_scan_and_says_how_many_samples(tmp_path, capsys):
    from magsticker.cli import main

    rrd = tmp_path / "reg.rrd"
    assert main(["register", "key", "paper-disc", "--catalog", str(tmp_path / "cat"), "--no-touch",
                 "--rrd", str(rrd)]) == 0
    out = capsys.readouterr().out
    n = int(out.split("view: ")[1].split(" samples")[0])
    rows = read_rrd(rrd)
    assert samples_in(rows) == n > 1000
    assert rows["/world/sticker/truth"][0]["Cylinders3D:labels"] == [TRUTH_LABEL]
    texts = [r["TextLog:text"][0] for r in rows["/log"]]
    assert texts[0] == "register: start" and texts[-1].startswith("registered 'key'")


@pytest.mark.slow  # a 60 s fingertip calibration and two identifications in the fast world
def test_calibrate_fingertip_and_identify_commands_draw_their_runs(tmp_path, capsys):
    from magsticker.cli import main

    assert main(["calibrate", "fingertip", "paper-disc", "--out", str(tmp_path / "ft.json"),
                 "--rrd", str(tmp_path / "ft.rrd")]) == 0
    assert main(["register", "key", "paper-disc", "--catalog", str(tmp_path / "cat"), "--no-touch"]) == 0
    assert main(["identify", "paper-disc", "--catalog", str(tmp_path / "cat"), "--trials", "2",
                 "--rrd", str(tmp_path / "id.rrd")]) == 0
    views = [int(part.split(" samples")[0]) for part in capsys.readouterr().out.split("view: ")[1:]]
    for name, n in zip(("ft", "id"), views, strict=True):
        rows = read_rrd(tmp_path / f"{name}.rrd")
        assert samples_in(rows) == n > 100
        assert [e for e in rows if e.startswith("/world/path/")]


@pytest.mark.slow  # franky-sim in real time
def test_sim_serve_and_a_localization_on_it_draw_their_views(tmp_path, capsys):
    from magsticker.cli import main
    from magsticker.cli.sim import write_served_rig
    from magsticker.sim.live.serve import start_serve
    from magsticker.sim.live.view import ServeView

    scene = load_scene("paper-disc")
    with start_serve(scene) as srv:
        rig = tmp_path / "served.toml"
        write_served_rig(rig, scene, srv.host, srv.port)
        with RerunView("magsticker sim serve", rrd=tmp_path / "serve.rrd") as served:
            shown = ServeView(srv, served)
            code = main(["localize", "paper-disc", "--rig", str(rig), "--near", "505,3,20", "--yes",
                         "--method", "model", "--rrd", str(tmp_path / "loc.rrd")])
            shown.update()
    assert code == 0
    n = int(capsys.readouterr().out.split("view: ")[1].split(" samples")[0])
    loc = read_rrd(tmp_path / "loc.rrd")
    assert samples_in(loc) == n > 100
    assert len(loc["/world/sticker/estimate"]) >= 2 and "/world/sticker/truth" not in loc  # a rig has no truth
    serve = read_rrd(tmp_path / "serve.rrd")
    assert samples_in(serve) >= n and serve["/world/sticker/truth"][0]["Cylinders3D:labels"] == [TRUTH_LABEL]
