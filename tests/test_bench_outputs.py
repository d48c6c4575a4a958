"""Every benchmark that writes into a folder refuses, in one line and before any work, to
replace an earlier run's files there unless given ``--force``."""

import pytest

from benchmarks import (
    calibrated_population,
    device_pacing,
    field,
    grasp_population,
    hand_force,
    pipette_baseline,
    population,
    registered_population,
    served_hover,
    served_moves,
    slip,
    truth_sources,
)


@pytest.mark.parametrize(
    ("module", "args", "left"),
    [
        (population, ["--scenes", "paper-disc"], "paper-disc.json"),
        (population, ["--scenes", "paper-disc"], "population.md"),
        (truth_sources, [], "truth_sources.md"),
        (calibrated_population, [], "rows.json"),
        (registered_population, [], "rows.json"),
        (slip, [], "slip.json"),
        (grasp_population, [], "grasp_population.rows.jsonl"),
        (grasp_population, ["--rows", "earlier.jsonl"], "grasp_population.json"),
        (device_pacing, [], "device_pacing.json"),
        (served_hover, [], "served_hover.json"),
        (served_moves, [], "served_moves.json"),
        (hand_force, [], "hand_force.rows.jsonl"),
        (hand_force, ["--rescore", "earlier"], "summary.md"),
        (pipette_baseline, [], "pipette_baseline.json"),
    ],
)
def test_an_earlier_runs_file_is_kept_without_force(module, args, left, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / left).write_text("earlier\n")
    assert module.main([*args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{left} exists" in err and "--force" in err and err.count("\n") == 1
    assert [p.name for p in out.iterdir()] == [left] and (out / left).read_text() == "earlier\n"


def test_the_field_report_is_kept_without_force(tmp_path, capsys):
    report = tmp_path / "field.md"
    report.write_text("earlier\n")
    assert field.main(["--out", str(report)]) == 2
    assert "--force" in capsys.readouterr().err and report.read_text() == "earlier\n"
