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
    assert "; held True, crushed False" in capsys.readouterr().out
    assert main(["grasp", "key", "--json", str(out)]) == 2  # kept unless --force
    assert "exists" in capsys.readouterr().err
    assert main(["grasp", "spoon"]) == 2 and "spoon" in capsys.readouterr().err
    assert main(["grasp", "key", "--width", "4"]) == 2 and "--width goes with --rig" in capsys.readouterr().err


def test_the_default_grasp_of_the_key_stops_magnetically_not_at_the_force_fallback(tmp_path, capsys):
    """The key stands where the contact command's first trial puts it, so the default pinch
    closing finds first contact and the pinch (a centred rigid object gives it no kink)."""
    out = tmp_path / "grasp.json"
    assert main(["grasp", "key", "--json", str(out)]) == 0
    row = json.loads(out.read_text())["objects"]["key"]
    assert row["status"] == "contact" and "pinch at about" in row["reason"], row["reason"]
    assert row["held"] and not row["crushed"]
    assert "off the grasp centre" in capsys.readouterr().out
