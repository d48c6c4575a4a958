"""The live path: a rig file, and localize --rig driving sim serve through franky-control
and the firmware's frames on a pty, with the code a real rig runs."""

from __future__ import annotations

import contextlib
import json
import tomllib

import numpy as np
import pytest

from magsticker.cli import main
from magsticker.errors import SceneError
from magsticker.spec.rig import load_rig, parse_rig

pytest.importorskip("franky")
pytest.importorskip("franky_sim")


def _rig_file(tmp_path, host="127.0.0.1", port="/dev/null-magsticker", robot="", name="rig.toml"):
    text = (f'[robot]\nhost = "{host}"\n{robot}[sensor]\nport = "{port}"\n'
            '[limits]\ntable_height_mm = 5\n')
    p = tmp_path / name
    p.write_text(text)
    return p


#: every live command, as a user types it, less --rig FILE (a sticker near 505, 3, 20 mm)
LIVE = {
    "localize": ["localize", "paper-disc", "--method", "model", "--near", "505,3,20"],
    "calibrate fingertip": ["calibrate", "fingertip", "paper-disc", "--out", "{tmp}/ft.json", "--near", "505,3,20"],
    "register": ["register", "key", "paper-disc", "--catalog", "{tmp}/cat", "--no-touch", "--near", "505,3,20"],
    "grasp": ["grasp", "key", "--width", "10", "--lift", "20"],
    "identify": ["identify", "paper-disc", "--catalog", "{tmp}/idcat", "--near", "505,3,20"],
    "contact": ["contact", "--width", "10", "--object", "key", "--trials", "1"],
    "demo": ["demo", "drawer", "--near", "600,0,0"],
}
#: the live commands that localize a sticker given --near
NEAR_STICKER = ("localize", "calibrate fingertip", "register", "identify")


def _live(name, tmp_path, rig, *more):
    if name == "identify":
        _registered(tmp_path / "idcat")
    return [a.format(tmp=tmp_path) for a in LIVE[name]] + ["--rig", str(rig), *more]


def _registered(cat):
    """A catalog with one registered sticker (the key's disc, as `register` writes it)."""
    cat.mkdir(exist_ok=True)
    payload = {"name": "key", "shape": "disc", "sizes_mm": {"radius": 10.0}, "thickness_mm": 2.0,
               "remanence_uT": 4564.5, "remanence_sd_uT": 2.8, "layers": [1.0], "layers_sd": [0.0006],
               "dipole_positions_mm": [], "dipole_moments": [], "model": "uniform",
               "heldout_rms_uT": {"uniform": 2.04}, "residual_rms_uT": 1.75, "signal_rms_uT": 70.6,
               "motion_time_s": 36.7, "seen_remanence_uT": 4640.4, "seen_remanence_sd_uT": 33.5}
    (cat / "key.json").write_text(json.dumps({"format": "magsticker-calibration", "kind": "sticker", "version": 1,
                                              "payload": payload, "quality": {"score": 0.025}}))


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("magsticker: error: "), err
    return lines[0]


@pytest.fixture
def sensor_port():
    """A virtual fingertip sensor streaming on a pty (the firmware's frames), no robot."""
    from magsticker.sim.live.firmware_device import model_device
    from magsticker.sim.live.world import FixedPose, LiveWorld
    from magsticker.sim.starts import start_pose
    from magsticker.spec.scene import load_scene

    scene = load_scene("paper-disc")
    world = LiveWorld(scene, FixedPose(start_pose(scene)))
    dev = model_device(world).start()
    try:
        yield dev.port
    finally:
        dev.unplug()


@pytest.mark.parametrize("command", sorted(LIVE))
def test_every_live_command_refuses_bad_input_in_one_line_before_any_motion(command, tmp_path, capsys,
                                                                             sensor_port):
    typo = tmp_path / "typo.toml"
    typo.write_text('[robot]\nhots = "127.0.0.1"\n[sensor]\nport = "/dev/null"\n')
    assert main(_live(command, tmp_path, typo, "--yes")) == 2
    assert "unknown key(s): hots" in _one_line(capsys.readouterr().err)
    # the sensor is not there: refused before the arm is connected
    assert main(_live(command, tmp_path, _rig_file(tmp_path), "--yes")) == 2
    assert "cannot open magnetometer port" in _one_line(capsys.readouterr().err)
    # a sensor that streams, a robot address where no robot answers (nothing listens on it)
    unreachable = _rig_file(tmp_path, host="127.0.0.254", port=sensor_port, name="far.toml")
    assert main(_live(command, tmp_path, unreachable, "--yes")) == 2
    assert "could not connect to the Franka arm" in _one_line(capsys.readouterr().err)
    # no one to confirm and no --yes: refused before connecting
    assert main(_live(command, tmp_path, unreachable)) == 2
    assert "pass --yes" in _one_line(capsys.readouterr().err)
    assert main(_live(command, tmp_path, unreachable, "--dry-run")) == 0
    out = capsys.readouterr().out
    assert out.startswith("plan:") and "dry run: nothing moved" in out
    assert not (tmp_path / "ft.json").exists() and not (tmp_path / "cat").exists()


def test_rig_check_connect_refuses_an_unreachable_robot_in_one_line(tmp_path, capsys, sensor_port):
    unreachable = _rig_file(tmp_path, host="127.0.0.254", port=sensor_port, name="far.toml")
    assert main(["rig", "check", str(unreachable), "--connect"]) == 2
    assert "could not connect to the Franka arm" in _one_line(capsys.readouterr().err)


def test_a_port_that_opens_but_does_not_stream_is_refused_before_the_arm_connects(tmp_path, capsys):
    import os
    import pty

    master, slave = pty.openpty()  # a tty nobody writes to: the console port, or a stopped board
    try:
        rig = _rig_file(tmp_path, host="127.0.0.254", port=os.ttyname(slave))
        assert main(_live("localize", tmp_path, rig, "--yes")) == 2
        assert "within 2 s" in _one_line(capsys.readouterr().err)
    finally:
        os.close(master)
        os.close(slave)


@pytest.mark.parametrize("command", NEAR_STICKER)
def test_a_sticker_outside_the_workspace_is_refused_before_connecting(command, tmp_path, capsys):
    rig = _rig_file(tmp_path)
    args = _live(command, tmp_path, rig, "--yes")
    args[args.index("--near") + 1] = "2000,0,20"
    assert main(args) == 2 and "outside the workspace" in _one_line(capsys.readouterr().err)
    args[args.index("--near") + 1] = "500,0,-8"
    assert main(args) == 2 and "below the table plane" in _one_line(capsys.readouterr().err)


def test_grasp_on_a_rig_refuses_what_it_cannot_do_before_connecting(tmp_path, capsys):
    rig = _rig_file(tmp_path)
    for more, what in (([], "--rig needs --width"), (["--width", "90"], "wider than the Franka Hand opens"),
                       (["--width", "10", "--baseline"], "pass --lift 0")):
        assert main(["grasp", "key", "--rig", str(rig), "--yes", *more]) == 2
        assert what in _one_line(capsys.readouterr().err)
    no_hand = _rig_file(tmp_path, robot="gripper = false\n", name="nohand.toml")
    assert main(["grasp", "key", "--rig", str(no_hand), "--width", "10", "--yes"]) == 2
    assert "no hand to grasp with" in _one_line(capsys.readouterr().err)
    panda = _rig_file(tmp_path, robot='backend = "panda"\n', name="panda.toml")
    assert main(["grasp", "key", "--rig", str(panda), "--width", "10", "--yes"]) == 2
    assert "needs backend" in _one_line(capsys.readouterr().err)
    assert main(["grasp", "key", "--dry-run"]) == 2
    assert "go with --rig" in _one_line(capsys.readouterr().err)


def test_a_turn_is_given_the_speed_of_its_rotation_not_of_its_small_translation():
    from magsticker.robots.franky_arm import motion_velocity_factor

    # FR3 limits (1.7 m/s per axis, 2.5 rad/s) under franky's global 0.05: a 5 deg turn of
    # the pad about the chip 2 mm behind it moves the pad 0.17 mm
    angle, delta = np.radians(5.0), np.array([1.7e-4, 0.0, 0.0])
    f = motion_velocity_factor(delta, angle, 0.01, 0.5, 1.7, 2.5, 0.05)
    assert f == 1.0  # as fast as the robot may turn under the global factor (0.125 rad/s)
    # a plain translation keeps its speed: 10 mm/s along x is 0.118 of 85 mm/s
    assert motion_velocity_factor([0.02, 0, 0], 0.0, 0.01, 0.5, 1.7, 2.5, 0.05) == pytest.approx(0.01 / 0.085)
    # a slow turn within a long move: the translation's factor rules
    assert motion_velocity_factor([0.02, 0, 0], np.radians(1.0), 0.01, 0.5, 1.7, 2.5, 0.05) == \
        pytest.approx(0.01 / 0.085)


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
    with pytest.raises(SceneError, match=r"\[robot.dynamics\] must be <= 0.5"):
        parse_rig({"robot": {"host": "h", "dynamics": 0.8}, "sensor": {"port": "p"}}, "rig.toml")
    with pytest.raises(SceneError, match=r"\[robot.dynamics\] must be > 0"):
        parse_rig({"robot": {"host": "h", "dynamics": 0}, "sensor": {"port": "p"}}, "rig.toml")


def test_a_rig_files_dynamics_defaults_to_005_and_survives_a_round_trip():
    from magsticker.spec.rig import rig_toml

    rig = parse_rig({"robot": {"host": "h", "dynamics": 0.2}, "sensor": {"port": "p"}}, "rig.toml")
    assert rig.dynamics == 0.2
    assert parse_rig(tomllib.loads(rig_toml(rig)), "again.toml").dynamics == 0.2
    assert parse_rig({"robot": {"host": "h"}, "sensor": {"port": "p"}}, "rig.toml").dynamics == 0.05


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


@pytest.mark.live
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


def _stop_time(trace, after: float, still: float = 1e-3, window: float = 0.005) -> float:
    """The first time at or after ``after`` from which the traced pad's speed (over
    ``window`` s) stays under ``still`` m/s; inf if it never does."""
    t = trace.t
    v = np.linalg.norm(trace.position_at(t) - trace.position_at(t - window), axis=1) / window
    moving = np.flatnonzero((v >= still) & (t >= after))
    if len(moving) == 0:
        return after
    k = int(moving[-1]) + 1
    return float(t[k]) if k < len(t) else float("inf")


def test_the_stop_time_is_when_the_trace_comes_to_rest():
    from magsticker.robots.base import PoseTrace

    t = np.arange(0.0, 1.0, 0.001)
    x = np.where(t < 0.4, 0.01 * t, 0.004)  # 10 mm/s, then still from 0.4 s
    trace = PoseTrace(t, np.stack([x, 0 * t, 0 * t], axis=1), np.repeat(np.eye(3)[None], len(t), axis=0))
    assert _stop_time(trace, after=0.3) == pytest.approx(0.405, abs=0.002)
    assert _stop_time(trace, after=0.5) == 0.5
    moving = PoseTrace(t, np.stack([0.01 * t, 0 * t, 0 * t], axis=1), trace.rotation)
    assert _stop_time(moving, after=0.3) == float("inf")


def _commanded_trace(samples, tool):
    """The pad's commanded positions, a PoseTrace, from (monotonic time, desired joints)
    samples of the served arm (forward kinematics of each, afterwards)."""
    from magsticker.robots.base import PoseTrace
    from magsticker.sim.live.serve import FR3Kinematics

    kin = FR3Kinematics()
    t = np.array([s[0] for s in samples])
    p = np.array([(kin.ee_pose(q) @ tool).position for _, q in samples])
    return PoseTrace(t, p, np.repeat(np.eye(3)[None], len(t), axis=0))


# the stop is read afterwards off the served arm's own 1 ms stamps (its desired joints for
# the commanded motion, its measured pose for the pad), so the test's own polling, late on a
# loaded machine, does not count against it; a real-time bound, so not in the test command
# (the benchmarks' table records it)
@pytest.mark.slow
def test_ctrl_c_during_a_served_localization_stops_the_arm_within_100_ms(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    from magsticker.cli.sim import write_served_rig
    from magsticker.robots.streamed import fingertip_tool
    from magsticker.sim.live.serve import start_serve
    from magsticker.spec.scene import load_scene

    scene = load_scene("paper-disc")
    with start_serve(scene) as srv:
        rig = tmp_path / "served.toml"
        write_served_rig(rig, scene, srv.host, srv.port)
        desired: list = []  # (monotonic time, the arm's desired joints) after every step
        srv.sim.simulator.register_post_step_callback(
            lambda _s: desired.append((time.monotonic(), np.array(srv.sim.robot.state.q_d))))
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
            time.sleep(0.6)  # the history holds the last 2 s
            at_rest_after = _stop_time(srv.history.ring.trace(t_int - 0.05, t_int + 0.6), t_int) - t_int
            window = [d for d in list(desired) if t_int - 0.05 <= d[0] <= t_int + 0.6]
            commanded_after = _stop_time(_commanded_trace(window, fingertip_tool()), t_int) - t_int
            out, err = proc.communicate(timeout=30)
        finally:
            proc.kill()
    assert commanded_after < 0.1, commanded_after  # the target: the commanded motion stops
    assert at_rest_after < 0.25, at_rest_after  # and the pad comes to rest after it
    # during a motion franky takes the SIGINT itself and stops the robot (the motion is then
    # reported as preempted); between motions our handler stops the arm: non-zero either way
    assert proc.returncode in (2, 130) and ("stopped where it was" in err or "preempted" in err), err


@pytest.mark.live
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


def _served_fingertip(tmp_path, budget_s: int, dynamics: float = 0.05):
    """A fingertip calibration on a served rig with ``budget_s`` of arm time and the rig
    file's ``dynamics``: (its file, the truth)."""
    from magsticker.calibrate.fingertip import FingertipCalibration
    from magsticker.cli.sim import write_served_rig
    from magsticker.sim.fingertip_truth import true_fingertip
    from magsticker.sim.live.serve import start_serve
    from magsticker.spec.scene import load_scene

    scene = load_scene("paper-disc")
    ft = tmp_path / "ft.json"
    with start_serve(scene) as srv:
        rig = tmp_path / "served.toml"
        write_served_rig(rig, scene, srv.host, srv.port, dynamics=dynamics)
        assert main(["calibrate", "fingertip", "paper-disc", "--out", str(ft), "--time", str(budget_s),
                     "--rig", str(rig), "--near", "505,3,20", "--yes"]) == 0
        truth = true_fingertip(srv.world.truth)
    return FingertipCalibration.load(ft), truth


# the hover cut to 90 s of arm time (about 100 s alone): sd 0.037 / 0.020 / 0.043 mm in one run,
# refused in the next (sd 0.055 / 0.038 / 0.050 mm, fewer poses in the budget): not yet steady
# enough for the live stage
@pytest.mark.slow
def test_a_short_fingertip_calibration_on_sim_serve(tmp_path):
    cal, truth = _served_fingertip(tmp_path, 90)
    assert np.all(cal.offset_sd < 0.08e-3)  # fewer poses than the target's (0.05 mm: the full hover below)
    assert np.all(np.abs(cal.offset - truth.offset) < 4 * cal.offset_sd + 0.02e-3), (cal.offset, truth.offset)


# all 200 hover poses in real time: 280 s alone (sd 0.016 / 0.010 / 0.019 mm, within 4 sd of the
# truth); 27 min beside other work, the offset then 0.10 / 0.06 / 0.30 mm off (starved). A served
# (or real) arm's pose takes about 1 s of arm time, the fast world's 0.4 s: a budget the whole
# plan fits in, however loaded the machine
@pytest.mark.slow
def test_calibrate_fingertip_on_sim_serve(tmp_path):
    cal, truth = _served_fingertip(tmp_path, 1500)
    assert np.all(cal.offset_sd < 0.05e-3)
    assert np.all(np.abs(cal.offset - truth.offset) < 4 * cal.offset_sd + 0.02e-3), (cal.offset, truth.offset)


@contextlib.contextmanager
def _served_key_hand(tmp_path):
    """A served rig whose hand holds the key, 15 cm above paper-disc's sticker: (the rig
    file, the server, the key's catalogue entry)."""
    from magsticker.cli.sim import write_served_rig
    from magsticker.sim.grasp_objects import get_object
    from magsticker.sim.live.serve import start_serve
    from magsticker.sim.starts import start_pose
    from magsticker.spec.scene import load_scene

    scene = load_scene("paper-disc")
    with start_serve(scene, start=start_pose(scene, np.array([0.0, 0.0, 0.15])), hold="key") as srv:
        rig = tmp_path / "served.toml"
        write_served_rig(rig, scene, srv.host, srv.port)
        yield rig, srv, get_object("key")


@pytest.mark.live
@pytest.mark.slow  # some 10 s of real-time closing on the served hand, alone
def test_grasp_on_sim_serve_closes_the_rigs_hand_to_minimum_contact(tmp_path):
    out = tmp_path / "grasp.json"
    with _served_key_hand(tmp_path) as (rig, srv, key):
        code = main(["grasp", "key", "--rig", str(rig), "--width", f"{key.width * 1e3:.2f}", "--detector", "step",
                     "--lift", "20", "--yes", "--json", str(out)])
        touched, force = srv.world.load.touched_width, srv.world.load.force
    r = json.loads(out.read_text())
    row = r["objects"]["key"]
    assert code == 0 and row["status"] == "contact" and row["lifted"], row
    # stopped within the step after the first touch, holding the key with a light squeeze
    assert touched - 2.5e-3 < row["width_magnetic_mm"] * 1e-3 < touched and 0 < force < 20.0, (row, touched, force)
    assert "held" not in row and "crushed" not in row and "truth" not in json.dumps(r)


@pytest.mark.live
@pytest.mark.slow  # the step closing and the 20 N grasp on the served hand, in real time: some 10 s
def test_contact_on_a_served_rig_compares_minimum_contact_with_the_20_n_grasp(tmp_path):
    out = tmp_path / "contact.json"
    with _served_key_hand(tmp_path) as (rig, srv, key):
        code = main(["contact", "--rig", str(rig), "--width", f"{key.width * 1e3:.2f}", "--object", "key",
                     "--detector", "step", "--trials", "1", "--yes", "--json", str(out)])
        touched = srv.world.load.touched_width
    r = json.loads(out.read_text())
    pair = r["objects"]["key"]["pairs"][0]
    assert code == 0 and pair["status"] == "contact", pair
    # minimum contact: the fingers stopped within the step after the first touch, not on the
    # way to it (franky-sim's hand reports a move done while its fingers still close: the
    # step rule waits until they stand still, and counts the samples it passed over)
    assert touched - 2.5e-3 < pair["width_magnetic_mm"] * 1e-3 < touched, (pair, touched)
    assert pair["stale_samples"] > 0
    # franky-sim's hand holds a grasp's goal width with a 1000 N/m finger spring, not the real
    # hand's force control: its "20 N" grasp ends where the key's load balances that spring
    # (5.2 mm on the 4 mm key), so the comparison's sign says nothing here; it ran and says so
    assert pair["width_baseline_mm"] > 0 and np.isfinite(pair["difference_mm"]), pair
    assert "truth" not in json.dumps(r)
