"""The detection, identify and touch benchmarks on the shared executor: the same rows, to
every digit, on one worker and on two (and, for detection, whatever the batches), and a
one-line refusal of bad arguments before any work."""

import json

import pytest

from benchmarks import detection, identify, touch
from benchmarks.runs import clean, over_rigs
from magsticker.spec.scene import load_scene
from magsticker.units import MM


def _digits(rows) -> str:
    return json.dumps(clean(rows))


def test_over_rigs_takes_the_worse_side():
    hi = over_rigs({1: 1.0, 2: 3.0, 3: 2.0, 4: float("nan")})
    assert (hi["rigs"], hi["median"], hi["worst"]) == (3, 2.0, 3.0) and hi["p90"] == pytest.approx(2.8)
    lo = over_rigs({1: 1.0, 2: 0.5, 3: 0.9}, worse="low")
    assert (lo["median"], lo["worst"]) == (0.9, 0.5) and lo["p90"] == pytest.approx(0.58)


def test_detection_rows_are_the_same_on_one_and_two_workers_and_in_any_batches():
    kw = dict(trials=3, speeds=[0.05 * MM], settings=["fast"], rigs=[1000, 1001], offset_spread=1.75 * MM)
    one = detection.run(**kw, jobs=1, batch=3)
    two = detection.run(**kw, jobs=2, batch=2)
    assert len(one["rows"]) == 3 * 2 * 3 and _digits(one["rows"]) == _digits(two["rows"])
    assert _digits(one["runs"]) == _digits(two["runs"])
    key = next(r for r in one["runs"] if r["object"] == "key")
    assert key["rigs"] == 2 and key["ours"]["over_rigs"]["within_share"]["rigs"] == 2
    # a rig's approaches are run_object's on that rig's truth: the old single-seed figures
    sim = detection.ApproachSim("key", 1001, 4, 0, 240.0)
    errs = detection.approach_errors(sim, range(3), 0.05 * MM, seed=1001, offset_spread=1.75 * MM)
    mine = [r["ours_mm"] for r in one["rows"] if r["object"] == "key" and r["rig"] == 1001]
    assert mine == [e / MM for e, _ in errs["ours"]]


def test_touch_rows_are_the_same_on_one_and_two_workers():
    kw = dict(scene=load_scene("paper-disc"), rig_seeds=[1000, 1001], seeds=[0], presses=1, geometry="true")
    one = touch.run(**kw, jobs=1)
    two = touch.run(**kw, jobs=2)
    assert [(r["rig"], r["seed"]) for r in one] == [(1000, 0), (1001, 0)]
    assert _digits(one) == _digits(two)


@pytest.mark.parametrize(
    ("module", "args", "says"),
    [
        (detection, ["--rigs", "0"], "--rigs must be >= 1"),
        (detection, ["--trials", "0"], "--trials must be > 0"),
        (detection, ["--speeds", "0.05", "-1"], "--speeds must be > 0"),
        (detection, ["--offset-spread", "-1"], "--offset-spread must be >= 0"),
        (identify, ["--jobs", "0"], "--jobs must be >= 1"),
        (identify, ["--trials", "0"], "--trials must be > 0"),
        (touch, ["--rig-seed", "-1"], "--rig-seed must be >= 0"),
        (touch, ["--presses", "0"], "--presses must be > 0"),
        (touch, ["--seeds", "a-b"], "touch: invalid literal"),
        (touch, ["--scene", "no-such-scene"], "no-such-scene"),
    ],
)
def test_bad_arguments_give_one_line_before_any_work(module, args, says, tmp_path, capsys):
    out = tmp_path / "out"
    assert module.main([*args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert says in err and err.count("\n") == 1
    assert not out.exists()


def test_touch_writes_its_rows_as_they_land_and_with_the_summary(tmp_path, capsys):
    out = tmp_path / "out"
    assert (
        touch.main(
            ["--geometry", "true", "--rigs", "1", "--seeds", "0", "--presses", "1", "--jobs", "1", "--out", str(out)]
        )
        == 0
    )
    res = json.loads((out / "touch.json").read_text())
    landed = [json.loads(x) for x in (out / "touch.rows.jsonl").read_text().splitlines()]
    assert landed == res["rows"] and len(landed) == 1 and res["rigs"] == [1000, 1000]
    assert res["jobs"] == 1 and res["wall_s"] > 0 and res["cpu_s"] > 0
    assert "median / p90 / worst" in capsys.readouterr().out
    # run again into the same folder: refused in one line, the earlier files untouched
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert touch.main(["--rigs", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "touch.json exists" in err and "--force" in err and err.count("\n") == 1
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    again = ["--geometry", "true", "--rigs", "1", "--seeds", "1", "--presses", "1", "--jobs", "1"]
    assert touch.main([*again, "--out", str(out), "--force"]) == 0
    assert json.loads((out / "touch.json").read_text())["seeds"] == [1]


def test_detection_refuses_an_earlier_runs_files_and_png_without_force(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "detection.rows.jsonl").write_text("{}\n")
    assert detection.main(["--out", str(out)]) == 2
    assert "detection.rows.jsonl exists" in capsys.readouterr().err
    png = tmp_path / "fig.png"
    png.write_bytes(b"x")
    assert detection.main(["--out", str(tmp_path / "new"), "--png", str(png)]) == 2
    assert "--png" in capsys.readouterr().err and png.read_bytes() == b"x"
    assert not (tmp_path / "new").exists()


@pytest.mark.slow
def test_identify_rows_are_the_same_on_one_and_two_workers():
    """One rig with the simulation's own fingertip and one registration (the costly part,
    about 15 s of CPU), then the same identifications on one worker and on two."""
    cats = identify.catalogs([1000], geometry="true", names=["A"], jobs=1)
    assert [r.name for r in cats[0][2]] == ["A"]
    one = identify.identify_all(cats, trials=2, seed=1, jobs=1)
    two = identify.identify_all(cats, trials=2, seed=1, jobs=2)
    assert [(r["rig"], r["trial"]) for r in one] == [(1000, i) for i in range(4)]
    assert _digits(one) == _digits(two)
    assert all(r["known"] == (r["target"] == "A") for r in one)  # only A is in this catalog
