"""The pipette baseline's calibration sweep: which displacement a count of drops gets, and
what it refuses before any work."""

from benchmarks import pipette_baseline as pb


def _rows(table):
    return [{"displacement_mm": d, "drops": n} for d, counts in table.items() for n in counts]


def test_each_count_gets_the_middle_of_the_displacements_that_always_gave_it():
    rows = _rows({0.2: [0, 0], 0.3: [1, 1], 0.4: [1, 1], 0.5: [1, 2], 0.6: [2, 2], 0.7: [2, 2], 0.8: [2, 2],
                  0.9: [3, 4]})
    assert pb.choose(rows, [1, 2, 3]) == {1: 0.35, 2: 0.7, 3: None}


def test_a_reported_rig_or_a_bad_range_is_refused_in_one_line(tmp_path, capsys):
    out = tmp_path / "out"
    assert pb.main(["--rig", "1000", "--out", str(out)]) == 2
    assert "reported rig" in capsys.readouterr().err
    assert pb.main(["--from-mm", "1.0", "--to-mm", "0.5", "--out", str(out)]) == 2
    assert capsys.readouterr().err.count("\n") == 1 and not out.exists()
