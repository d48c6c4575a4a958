"""The command line refuses bad input in one line, exit status 2, before any work, and
writes nothing it was not told to."""

from __future__ import annotations

import subprocess
import sys

import pytest

from magsticker import __version__
from magsticker.cli import main

BAD = [
    ["localize", "paper-disc", "--method", "model", "--trials", "-3"],
    ["localize", "paper-disc", "--method", "model", "--trials", "0"],
    ["localize", "paper-disc", "--method", "model", "--seed", "-1"],
    ["localize", "paper-disc", "--method", "model", "--trials", "many"],
    ["localize", "paper-disc", "--method", "no-such-method"],
    ["localize", "no-such-scene", "--method", "model"],
    ["bench", "table1", "--trials", "0"],
    ["bench", "table1", "--trials", "-3"],
    ["identify", "paper-disc", "--trials", "0"],
    ["contact", "--jobs", "0"],
    ["contact", "--detector", "magic"],
    ["characterize", "--trials", "0"],
    ["calibrate", "fingertip", "paper-disc"],
    ["calibrate-force", "--cycles", "0", "--out", "x.json"],
    ["calibrate-force"],
    ["sim", "sensor", "paper-disc", "--duration", "-1"],
    ["sim", "serve", "paper-disc", "--dynamics", "0.9", "--rig-file", "rig.toml"],
    ["demo", "key", "--toolbox", "light", "--json", "d.json"],
    ["stream", "--port", "loop://", "--duration", "0"],
]


@pytest.mark.parametrize("argv", BAD, ids=[" ".join(a) for a in BAD])
def test_bad_input_is_one_line_and_exit_2(argv, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as e:
        sys.exit(main(argv))
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err and "error:" in err[-1], err
    assert "Traceback" not in "\n".join(err)
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_existing_outputs_are_refused_without_force_before_any_work(tmp_path, capsys):
    existing = tmp_path / "result.json"
    existing.write_text("keep me")
    for argv in (["localize", "paper-disc", "--method", "model", "--json", str(existing)],
                 ["characterize", "--json", str(existing)],
                 ["calibrate", "fingertip", "paper-disc", "--out", str(existing)],
                 ["contact", "--json", str(existing)],
                 ["record", "--port", "loop://", "--out", str(existing)]):
        assert main(argv) == 2, argv
        assert "exists; pass --force" in capsys.readouterr().err
    assert existing.read_text() == "keep me"


def test_a_folder_given_for_a_file_and_a_file_for_a_folder_are_refused(tmp_path, capsys):
    afile = tmp_path / "a.txt"
    afile.write_text("")
    assert main(["characterize", "--json", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert main(["characterize", "--out", str(afile)]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    assert main(["bench", "table1", "--out", str(afile / "sub")]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err


def test_a_toml_syntax_error_says_not_valid_toml_with_the_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[sensor\n')
    assert main(["scene", "check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "not valid TOML" in err and "line 2" in err and "[syntax]" not in err


def test_version():
    out = subprocess.run([sys.executable, "-m", "magsticker", "--version"], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == f"magsticker {__version__}"


def test_localize_writes_only_the_json_it_was_told(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["localize", "paper-disc", "--method", "scan-1d", "--trials", "1",
                 "--json", "sub/r.json"]) == 0
    assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*")) == ["sub", "sub/r.json"]


def test_stream_off_a_terminal_prints_one_parsable_line_per_sample():
    import numpy as np

    from magsticker.sim.live.virtual import VirtualSensorDevice, constant_source

    with VirtualSensorDevice(constant_source(np.array([10e-6, 20e-6, -30e-6])), rate_hz=100) as dev:
        out = subprocess.run([sys.executable, "-m", "magsticker", "stream", "--port", dev.port, "--duration", "0.8"],
                             capture_output=True, text=True, timeout=30).stdout.splitlines()
    assert out[0].startswith("# t_s x_uT y_uT z_uT")
    rows = [line.split() for line in out if not line.startswith("#")]
    assert len(rows) >= 40
    x, y, z = (float(v) for v in rows[-1][1:4])
    assert abs(x - 10) < 1 and abs(y - 20) < 1 and abs(z + 30) < 1
    assert out[-1].startswith("# received ")
