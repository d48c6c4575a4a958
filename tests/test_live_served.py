"""The live path on a served rig (franky-sim's FR3 over the real libfranka protocol, the
firmware's frames on a pseudo-terminal), with the code a real rig runs: ``rig check
--connect``, one short localization, a short fingertip calibration and ``demo drawer``, all
on one served rig. Not beside other tests (``slow``), but alone (``pytest -m live``): franky-sim
paces itself by the wall clock and needs most of a core to keep it, so on a loaded machine
it runs many times slower than real time (the short localization took 112 s at a load
average of 20 on 2 cores)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from magsticker.cli import main

pytest.importorskip("franky")
pytest.importorskip("franky_sim")

pytestmark = [pytest.mark.slow, pytest.mark.live]

#: the served fingertip calibration's arm time, s: the localization before it, then the hover,
#: in this budget. At 60 s, on a host where the served simulator kept 83 % of real time,
#: the hover's few poses left the offset's sd at 0.051 to 0.095 mm and the command refused it
#: (its bound is 0.05 mm) four times in four; at 120 s the sd was 0.022 / 0.015 / 0.030 mm
FINGERTIP_TIME = 120.0


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """A served rig over paper-disc: (its rig file, the served world's truth of the sticker,
    the server)."""
    from magsticker.cli.sim import write_served_rig
    from magsticker.sim.live.serve import start_serve
    from magsticker.spec.scene import load_scene

    scene = load_scene("paper-disc")
    with start_serve(scene) as srv:
        rig = tmp_path_factory.mktemp("served") / "served.toml"
        write_served_rig(rig, scene, srv.host, srv.port)
        truth, _ = srv.world.truth.sticker_truth_in_arm_frame("key")
        yield rig, truth, srv


@pytest.fixture(scope="module")
def turning_rig(served, tmp_path_factory):
    """A second rig file for the same served rig that lets the pad turn at 0.5 rad/s
    (``dynamics = 0.2``)."""
    from magsticker.cli.sim import write_served_rig
    from magsticker.spec.scene import load_scene

    _, _, srv = served
    rig = tmp_path_factory.mktemp("served") / "turning.toml"
    write_served_rig(rig, load_scene("paper-disc"), srv.host, srv.port, dynamics=0.2)
    return rig


def test_rig_check_connect_on_a_served_rig(served, capsys):
    rig, _, _ = served
    code = main(["rig", "check", str(rig), "--connect"])
    out = capsys.readouterr().out
    # connected to both; each check reported (on a starved machine the virtual board may
    # drop frames, and the doctor then says so: exit status 1, a FAIL line with its fix)
    checks = [line for line in out.splitlines() if line.startswith(("ok   ", "FAIL "))]
    assert [c.split()[1] for c in checks] == ["rate", "drops", "noise", "saturation", "ambient", "arm"], out
    assert code == (0 if all(c.startswith("ok") for c in checks) else 1)


def test_one_short_localization_on_a_served_rig(served, tmp_path):
    rig, truth, _ = served
    out = tmp_path / "live.json"
    code = main(["localize", "paper-disc", "--rig", str(rig), "--near", "505,3,20", "--yes", "--method", "scan-1d",
                 "--json", str(out)])
    r = json.loads(out.read_text())
    assert code == 0 and r["status"] == "ok" and r["axes"] == ["u"], r
    # the paper's 1D scan: the pad goes to the largest Bz of its passes, along u (x here)
    assert abs(r["estimate_mm"][0] - truth[0] * 1e3) < 3.0, (r, truth)
    assert "truth" not in json.dumps(r)


# the localization and the hover in two minutes of arm time, on a rig that lets the pad turn at
# 0.5 rad/s (``dynamics = 0.2``; all 200 poses: offset within 0.017 mm of the truth, sd 0.019 /
# 0.012 / 0.023 mm)
def test_a_short_fingertip_calibration_on_a_served_rig_finds_the_chips_offset(served, turning_rig, tmp_path):
    from magsticker.calibrate.fingertip import FingertipCalibration
    from magsticker.sim.fingertip_truth import true_fingertip

    _, _, srv = served
    rig, out = turning_rig, tmp_path / "fingertip.toml"
    code = main(["calibrate", "fingertip", "paper-disc", "--rig", str(rig), "--near", "505,3,20", "--yes",
                 "--time", f"{FINGERTIP_TIME:g}", "--out", str(out)])
    assert code == 0  # else it refused its result: too few poses (a starved simulator's slow turns)
    cal = FingertipCalibration.load(out)
    offset, _ = true_fingertip(srv.world.truth)
    # the budget holds the turn back to facing; the fit's own time counts too (seconds on a busy machine)
    assert cal.motion_time <= FINGERTIP_TIME + 10.0, cal
    # within 3 sd (the command refuses an sd over 0.05 mm) and the arm's 0.02 mm
    assert np.all(np.abs(cal.offset - offset) < 3 * cal.offset_sd + 0.02e-3), (cal.offset, offset, cal.offset_sd)


# the way to the start and an 80 mm push at 10 mm/s, in real time: half a minute, on the rig the
# tests above used (a second served simulator beside this one would take the core it keeps
# real time with). The toolbox stands on the table beside the served sticker, so the way to the
# start is short (up 50 mm over the higher end, the turn to face +x, down), and the rig lets the
# pad turn at 0.5 rad/s (``dynamics = 0.2``); from a shelf 100 mm up at 0.05 it took 70 to 92 s
def test_demo_drawer_on_a_served_rig_pushes_and_backs_off(served, turning_rig, tmp_path):
    import time

    from magsticker.tasks import drawer

    _, _, srv = served
    rig, out = turning_rig, tmp_path / "drawer.json"
    # a toolbox 100 mm to the side of the served sticker, clear of its field: there is no
    # drawer, so the stop never arms and the whole push runs
    code = main(["demo", "drawer", "--rig", str(rig), "--near", "665,100,0", "--yes", "--json", str(out)])
    end = srv.history.pad_pose(time.monotonic())
    r = json.loads(out.read_text())
    start = drawer.start_pose(np.array([0.665, 0.1, 0.0]), 1)
    assert code == 0 and not r["stopped"] and r["pushed_mm"] == pytest.approx(drawer.PUSH * 1e3, abs=1.0), r
    back = start.position + [drawer.PUSH - drawer.RETREAT, 0, 0]
    assert np.linalg.norm(end.position - back) < 3e-3 and end.angle_to(start) < np.radians(2.0)  # the arm error
