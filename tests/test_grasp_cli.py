"""``magsticker grasp`` in simulation: one grasp pair of the contact command, its JSON."""

from __future__ import annotations

import json

import pytest

from magsticker.cli import main


def test_the_grasp_command_simulates_one_grasp_pair_and_writes_the_contact_json(tmp_path, capsys):
    out = tmp_path / "grasp.json"
    assert main(["grasp", "key", "--detector", "step", "--baseline", "--json", str(out)]) == 0
    row = json.loads(out.read_text())["objects"]["key"]
    assert row["status"] == "contact" and row["held"] and not row["crushed"]
    assert row["difference_mm"] == pytest.approx(row["width_magnetic_mm"] - row["width_baseline_mm"])
    assert "simulation truth: held True" in capsys.readouterr().out
    assert main(["grasp", "key", "--json", str(out)]) == 2  # kept unless --force
    assert "exists" in capsys.readouterr().err
    assert main(["grasp", "spoon"]) == 2 and "spoon" in capsys.readouterr().err
    assert main(["grasp", "key", "--width", "4"]) == 2 and "--width goes with --rig" in capsys.readouterr().err
