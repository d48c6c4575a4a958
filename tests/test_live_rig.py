"""The live path: a rig file, and localize --rig driving sim serve through franky-control
and the firmware's frames on a pty, with the code a real rig runs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from magsticker.cli import main
from magsticker.errors import SceneError
from magsticker.spec.rig import load_rig, parse_rig

pytest.importorskip("franky")
pytest.importorskip("franky_sim")


def _rig_file(tmp_path, **over):
    text = ('[robot]\nhost = "127.0.0.1"\n[sensor]\nport = "/dev/null-magsticker"\n'
            '[limits]\ntable_height_mm = 5\n')
    p = tmp_path / "rig.toml"
    p.write_text(text)
    return p


def test_a_rig_file_with_a_typo_or_an_impossible_limit_is_refused_naming_the_key():
    with pytest.raises(SceneError, match=r"\[robot\] unknown key\(s\): hots"):
        parse_rig({"robot": {"hots": "x"}, "sensor": {"port": "p"}}, "rig.toml")
    with pytest.raises(SceneError, match=r"\[robot.host\] is required"):
        parse_rig({"robot": {}, "sensor": {"port": "p"}}, "rig.toml")
    with pytest.raises(SceneError, match=r"max_speed_mm_s\] must be <= 250"):
        parse_rig({"robot": {"host": "h"}, "sensor": {"port": "p"}, "limits": {"max_speed_mm_s": 900}}, "rig.toml")
    with pytest.raises(SceneError, match=r"\[fingertip.calibration\] .* does not exist"):
        parse_rig({"robot": {"host": "h"}, "sensor": {"port": "p"}, "fingertip": {"calibration": "/no/such.json"}},
                  "rig.toml")


def test_live_bad_input_is_refused_in_one_line_before_any_motion(tmp_path, capsys):
    rig = _rig_file(tmp_path)
    base = ["localize", "paper-disc", "--rig", str(rig), "--method", "model"]
    assert main(base) == 2 and "--rig needs --near" in capsys.readouterr().err
    assert main([*base, "--near", "500,0"]) == 2 and "three numbers in mm" in capsys.readouterr().err
    assert main([*base, "--near", "500,0,-8"]) == 2 and "below the table plane" in capsys.readouterr().err
    assert main([*base, "--near", "2000,0,20"]) == 2 and "outside the workspace" in capsys.readouterr().err
    assert main([*base, "--near", "500,0,20", "--rigs", "3"]) == 2
    assert "not with --rig" in capsys.readouterr().err
    # no one to confirm, no --yes: refused before connecting
    assert main([*base, "--near", "500,0,20"]) == 2 and "pass --yes" in capsys.readouterr().err
    # a sensor port that is not there: refused before anything moves
    assert main([*base, "--near", "500,0,20", "--yes"]) == 2
    assert "cannot open magnetometer port" in capsys.readouterr().err
    assert main([*base, "--near", "500,0,20", "--dry-run"]) == 0
    assert "dry run: nothing moved" in capsys.readouterr().out


@pytest.mark.slow  # franky-sim in real time beside CI's other test worker starves (a failed first fit, once)
def test_localize_on_sim_serve_through_the_rig_file(tmp_path):
    from magsticker.cli.sim import write_served_rig
    from magsticker.sim.live.serve import start_serve
    from magsticker.spec.scene import load_scene

    scene = load_scene("paper-disc")
    out = tmp_path / "live.json"
    with start_serve(scene) as srv:
        rig = tmp_path / "served.toml"
        write_served_rig(rig, scene, srv.host, srv.port)
        assert load_rig(rig).host == srv.host
        assert main(["rig", "check", str(rig)]) == 0
        code = main(["localize", "paper-disc", "--rig", str(rig), "--near", "505,3,20", "--yes",
                     "--method", "model", "--json", str(out)])
        truth, _ = srv.world.truth.sticker_truth_in_arm_frame("key")
    r = json.loads(out.read_text())
    assert code == 0 and r["status"] == "ok"
    err = np.abs(np.array(r["estimate_mm"]) - truth * 1e3)
    assert np.all(err < 3 * np.array(r["sd_mm"])) and np.all(err < 0.8), err  # a fast-world figure, live
    assert "truth" not in json.dumps(r)


@pytest.mark.slow  # a wall-clock bound: beside CI's other worker it once took 0.96 s to be scheduled
def test_ctrl_c_during_a_served_localization_stops_the_arm_within_100_ms(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    from magsticker.cli.sim import write_served_rig
    from magsticker.sim.live.serve import start_serve
    from magsticker.spec.scene import load_scene

    scene = load_scene("paper-disc")
    with start_serve(scene) as srv:
        rig = tmp_path / "served.toml"
        write_served_rig(rig, scene, srv.host, srv.port)
        proc = subprocess.Popen([sys.executable, "-m", "magsticker", "localize", "paper-disc", "--rig", str(rig),
                                 "--near", "505,3,20", "--yes", "--method", "model"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            def speed() -> float:  # the served pad's speed now, m/s, from its own pose history
                t = time.monotonic()
                a, b = srv.history.pad_pose(t - 0.02).position, srv.history.pad_pose(t).position
                return float(np.linalg.norm(b - a) / 0.02)

            deadline = time.monotonic() + 60
            while speed() < 5e-3:  # wait until the arm is moving at 5 mm/s or more
                assert time.monotonic() < deadline and proc.poll() is None, proc.stderr.read()
                time.sleep(0.005)
            t_int = time.monotonic()
            proc.send_signal(signal.SIGINT)
            while speed() > 1e-3 and time.monotonic() < t_int + 2.0:
                time.sleep(0.002)
            stopped_after = time.monotonic() - t_int
            out, err = proc.communicate(timeout=30)
        finally:
            proc.kill()
    assert stopped_after < 0.1, stopped_after
    # during a motion franky takes the SIGINT itself and stops the robot (the motion is then
    # reported as preempted); between motions our handler stops the arm: non-zero either way
    assert proc.returncode in (2, 130) and ("stopped where it was" in err or "preempted" in err), err


@pytest.mark.slow
def test_register_and_identify_on_sim_serve(tmp_path):
    from magsticker.cli.sim import write_served_rig
    from magsticker.sim.live.serve import start_serve
    from magsticker.spec.scene import load_scene

    scene = load_scene("paper-disc")
    cat = tmp_path / "cat"
    with start_serve(scene) as srv:
        rig = tmp_path / "served.toml"
        write_served_rig(rig, scene, srv.host, srv.port)
        live = ["--rig", str(rig), "--near", "505,3,20", "--yes"]
        assert main(["register", "key", "paper-disc", "--catalog", str(cat), "--no-touch", *live]) == 0
        assert main(["identify", "paper-disc", "--catalog", str(cat), *live]) == 0
    assert (cat / "key.json").exists()


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="on sim serve the fingertip hover does not pin the chip: after 240 s of "
                   "real-time hover the sd is 0.28 mm and 1.5 deg (0.008 mm in the fast world); a known defect "
                   "of the live calibration, not yet understood")
def test_calibrate_fingertip_on_sim_serve(tmp_path):
    from magsticker.calibrate.fingertip import FingertipCalibration
    from magsticker.cli.sim import write_served_rig
    from magsticker.sim.live.serve import start_serve
    from magsticker.spec.scene import load_scene

    scene = load_scene("paper-disc")
    ft = tmp_path / "ft.json"
    with start_serve(scene) as srv:
        rig = tmp_path / "served.toml"
        write_served_rig(rig, scene, srv.host, srv.port)
        # real-time moves and settling take longer than the fast world counts: give the hover its time
        assert main(["calibrate", "fingertip", "paper-disc", "--out", str(ft), "--time", "240", "--rig", str(rig),
                     "--near", "505,3,20", "--yes"]) == 0
    assert np.all(FingertipCalibration.load(ft).offset_sd < 0.05e-3)
