"""Rig populations: reproducible from their seeds, the same rows on any number of workers."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from magsticker.cli import main
from magsticker.executor import run_units
from magsticker.localize.methods import make
from magsticker.sim.population import MethodSpec, population_stats, rig_draw, run_population
from magsticker.sim.trials import run_trials
from magsticker.spec.scene import load_scene

SCENE = load_scene("paper-disc")


def _rows(result):
    return [{k: v for k, v in d.items() if k not in ("compute_ms", "wall_s")} for d in result["trials_detail"]]


def test_without_rigs_it_is_the_scenes_own_rig_and_the_same_as_run_trials():
    a = run_trials(SCENE, make("gauss-2d"), trials=3)
    b = run_population(SCENE, MethodSpec("gauss-2d"), trials=3, jobs=2)
    assert _rows(a) == _rows(b) and "rigs" not in b


def test_the_same_rows_on_one_and_two_workers_and_a_rig_is_its_seed():
    kw = dict(rig_seeds=[1000, 1001, 1002], trials=2)
    one = run_population(SCENE, MethodSpec("gauss-2d"), jobs=1, **kw)
    two = run_population(SCENE, MethodSpec("gauss-2d"), jobs=2, **kw)
    assert _rows(one) == _rows(two)
    assert [d["rig_seed"] for d in one["trials_detail"]] == [1000, 1000, 1001, 1001, 1002, 1002]
    assert one["rigs"][1]["draw"] == rig_draw(replace(SCENE, seed=1001))
    assert rig_draw(replace(SCENE, seed=1001)) != rig_draw(replace(SCENE, seed=1002))  # rigs differ


def test_population_statistics_are_the_median_p90_and_worst_rig():
    rigs = [{"error_mm": {"u": {"mean": m}, "overall": {"mean": 2 * m}}} for m in (0.1, 0.2, 0.3, 0.4, 1.0)]
    pop = population_stats(rigs, ["u"])
    assert pop["median_rig"]["u"] == 0.3 and pop["worst_rig"]["u"] == 1.0
    assert np.isclose(pop["p90_rig"]["u"], np.percentile([0.1, 0.2, 0.3, 0.4, 1.0], 90))
    assert pop["worst_rig"]["overall"] == 2.0


def test_the_executor_keeps_the_order_of_the_units():
    assert run_units(abs, list(range(-20, 0)), jobs=2) == list(range(20, 0, -1))


def test_localize_rigs_command_writes_rigs_and_population(tmp_path):
    out = tmp_path / "pop.json"
    assert main(["localize", "paper-disc", "--method", "gauss-2d", "--trials", "2", "--rigs", "2",
                 "--rig-seed", "1000", "--jobs", "2", "--json", str(out)]) == 0
    import json

    r = json.loads(out.read_text())
    assert [g["rig_seed"] for g in r["rigs"]] == [1000, 1001]
    assert set(r["population"]) == {"median_rig", "p90_rig", "worst_rig"}
    assert all("draw" in g and "chip_offset_mm" in g["draw"] for g in r["rigs"])
    assert main(["localize", "paper-disc", "--method", "gauss-2d", "--rig-seed", "3"]) == 2


def test_a_population_is_typical_unless_told_and_a_single_rig_keeps_the_scene_truth():
    from magsticker.sim.population import profiled
    from magsticker.spec.truth_profile import truth_profile

    assert profiled(SCENE, None, population=True).profile == truth_profile("typical")
    assert profiled(SCENE, None, population=False) is SCENE
    assert profiled(SCENE, "hostile", population=False).profile == truth_profile("hostile")
    hostile = replace(SCENE, profile=truth_profile("hostile"))
    assert profiled(hostile, None, population=True) is hostile  # the scene's own profile stays
    draw = rig_draw(replace(SCENE, seed=1000, profile=truth_profile("typical")))
    assert draw["profile"] == "typical" and draw["sticker_size_mm"]["radius"] != 10.0
    assert "profile" not in rig_draw(replace(SCENE, seed=1000))


def test_localize_profile_option_is_recorded_and_an_unknown_one_refused(tmp_path):
    import json

    out = tmp_path / "pop.json"
    assert main(["localize", "paper-disc", "--method", "gauss-2d", "--trials", "1", "--rigs", "1",
                 "--profile", "hostile", "--jobs", "1", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["rigs"][0]["draw"]["profile"] == "hostile"
    assert main(["localize", "paper-disc", "--method", "gauss-2d", "--profile", "gentle"]) == 2
