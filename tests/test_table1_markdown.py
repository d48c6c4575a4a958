"""table1.md: two tables a reader can take in, with unique headers that carry their units."""

from __future__ import annotations

from magsticker.repro import table1


def _result(axes):
    e = {a: {"mean": 0.3, "sd": 0.1} for a in axes}
    e["overall"] = {"mean": 0.5, "sd": 0.2, "p95": 1.0, "max": 1.0}
    return {"axes": axes, "error_mm": e, "success_rate": 0.9, "motion": {"time_s": 12.0}}


def _tables(md: str) -> list[list[list[str]]]:
    tables, current = [], []
    for line in md.splitlines() + [""]:
        if line.startswith("|"):
            current.append([c.strip() for c in line.strip("|").split("|")])
        elif current:
            tables.append(current)
            current = []
    return tables


def test_table1_markdown_has_two_narrow_tables_with_unique_headers_and_units():
    results = {f"{m} {s}": _result(["u", "n", "v"] if "3d" in m else ["u", "v"]) for m, s in table1.PAPER}
    results["model random"] = _result(["u", "v", "n"])
    md = table1._markdown(results, "paper-plate", 2, 3.0)
    tables = _tables(md)
    assert len(tables) == 2
    for header, rule, *rows in tables:
        assert len(header) <= 9 and len(set(header)) == len(header), header
        assert all(set(c) == {"-"} for c in rule) and len(rule) == len(header)
        assert all(len(r) == len(header) for r in rows) and len(rows) == len(results)
        figures = [h for h in header if h not in ("method", "start") and not h.startswith("ratio")]
        assert all("," in h for h in figures), figures  # "name, unit"
    overall = dict(zip(tables[1][0], tables[1][2]))  # scan-1d constant: paper 0.6, ours 0.3
    assert overall["paper overall, mm"] == "0.6 +- 0.4" and overall["ratio, mean of axes"] == "0.50"
    assert "met for scan-1d constant (0.50)" in md


def test_bench_table1_refuses_to_replace_its_files_without_force(tmp_path, capsys):
    from magsticker.cli.main import main

    (tmp_path / "table1.md").write_text("mine")
    assert main(["bench", "table1", "--trials", "1", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "table1.md" in err[0] and "--force" in err[0]
    assert (tmp_path / "table1.md").read_text() == "mine"
