"""The detection benchmark: the touch bound, and an object filter."""

import numpy as np

from benchmarks.detection import PLANS, ApproachSim, main, touch_bound
from magsticker.units import MM


def test_the_touch_bound_orders_the_tests_and_the_objects():
    """Profiling out the approach polynomial can only lose power (the plan's z at most the
    known-approach z on Bz, that at most the three axes'); the glass bottle's touch (the
    sticker loads to its 1.47 N sliding force, the slope halves) is the hardest of the three,
    the key's (10 g: the slope falls to about 0) the easiest."""
    b = {name: touch_bound(ApproachSim(name, 11, 4, 0, 240.0), 0.05 * MM, PLANS["long"])
         for name in ("key", "glass_bottle")}
    for r in b.values():
        assert 0 < r["z_plan"] < r["z_known_bz"] <= r["z_known_3axes"] + 1e-9
        assert np.isfinite(r["threshold_z"]) and r["approach_uT_per_mm"] > 0
    assert b["glass_bottle"]["touch_uT_per_mm"] > 0.3 * b["glass_bottle"]["approach_uT_per_mm"]
    assert b["key"]["touch_uT_per_mm"] < 0.2 * b["key"]["approach_uT_per_mm"]
    assert b["glass_bottle"]["z_plan"] < b["glass_bottle"]["threshold_z"] < b["key"]["z_plan"]


def test_the_bound_writes_where_told(tmp_path, capsys):
    assert main(["--bound", "--rigs", "1", "--rig-seed", "3", "--speeds", "0.05", "--settings", "fast",
                 "--plan", "long", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "detection_bound.json").exists()
    assert capsys.readouterr().out.count("| fast |") == 3
    args = ["--bound", "--rigs", "1", "--rig-seed", "3", "--out", str(tmp_path)]
    assert main(args) == 2  # an earlier bound is not replaced without --force
    assert "detection_bound.json exists" in capsys.readouterr().err


def test_an_object_filter_runs_the_same_approaches_as_a_full_run():
    from benchmarks.detection import plan_units, run

    units = plan_units(50, [0.05 * MM], ["fast"], [1], objects=("glass_bottle",))
    assert {u.object for u in units} == {"glass_bottle"} and len(units) == 2
    kw = dict(trials=2, speeds=[0.2 * MM], settings=["fast"], rigs=[3], steps=False, jobs=1)
    alone = run(objects=("glass_bottle",), **kw)["rows"]
    full = [r for r in run(**kw)["rows"] if r["object"] == "glass_bottle"]
    assert repr(alone) == repr(full) and len(alone) == 2  # repr: NaN (not declared) equals itself
