"""A live command's whole plan checked against the rig's limits before the first motion:
the plan helpers, the fingertip hover on a rig, contact and demo on a rig, and the
refusals of ``rig check --connect``; no served arm needed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from magsticker.calibrate.fingertip.hover import planned_moves
from magsticker.calibrate.fingertip.plan import RIG_AZIMUTH_SPAN, RIG_YAW_SPAN, hover_envelope, tilts_within
from magsticker.cli import main
from magsticker.errors import ConfigError, UnsafeMotionError
from magsticker.robots.pose import Pose, facing_rotation
from magsticker.robots.safety import MotionLimits, check_plan, straight_moves, twists
from magsticker.spec.scene import load_scene

NEAR = np.array([0.505, 0.003, 0.020])


def _rig(tmp_path, limits="", host="127.0.0.254", port="/dev/null-magsticker", name="rig.toml"):
    p = tmp_path / name
    p.write_text(f'[robot]\nhost = "{host}"\n[sensor]\nport = "{port}"\n[limits]\ntable_height_mm = 5\n{limits}')
    return p


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("magsticker: error: "), err
    return lines[0]


def _hover(yaw_span, tilts=(30.0,), azimuth_span=None):
    spec = load_scene("paper-disc").sticker()
    start = Pose(NEAR + spec.normal * 0.01, facing_rotation(spec.normal))
    plan = hover_envelope(spec, NEAR, 0.002, tilts, yaw_span_deg=yaw_span, azimuth_span_deg=azimuth_span)[0]
    return start, planned_moves(spec, plan, 0.002, start)


def test_the_unbounded_hover_turns_the_wrist_further_than_a_franka_can_and_is_refused_before_it_starts():
    start, moves = _hover(None)
    # every single move is small: the gate alone would pass each, until the wrist ran out
    assert max(a.angle_to(b) for a, b in zip([start, *moves], moves)) < math.radians(25.1)
    assert np.degrees(np.max(twists(start, moves))) > 350
    with pytest.raises(UnsafeMotionError, match=r"hover, move \d+ of \d+ \(to \[.*\] mm.*about its approach axis, "
                                                 r"more than max_twist 120.0 deg"):
        check_plan(MotionLimits(), start, moves, "hover")
    start, moves = _hover(RIG_YAW_SPAN)  # the wrist swings +-60 deg
    assert np.degrees(np.max(np.abs(twists(start, moves)))) == pytest.approx(60.0, abs=0.5)
    check_plan(MotionLimits(), start, moves, "hover")
    start, moves = _hover(RIG_YAW_SPAN, azimuth_span=RIG_AZIMUTH_SPAN)  # what a rig runs: tilts on the base's side
    assert np.degrees(np.max(np.abs(twists(start, moves)))) == pytest.approx(60.0, abs=0.5)
    check_plan(MotionLimits(), start, moves, "hover")


def test_check_plan_names_the_first_move_the_gate_would_refuse():
    start = Pose(NEAR + [0, 0, 0.01], facing_rotation([0, 0, 1.0]))
    far = Pose(start.position + [0.2, 0, 0], start.rotation)
    with pytest.raises(UnsafeMotionError, match=r"move 1 of 1 \(to \[705.0, 3.0, 30.0\] mm.*exceeds max_step"):
        check_plan(MotionLimits(), start, [far], "the plan")
    moves = straight_moves(start, far, 0.05, math.radians(25))
    assert len(moves) == 5 and np.allclose(moves[-1].position, far.position)
    check_plan(MotionLimits(), start, moves)
    turned = Pose(far.position, facing_rotation([1.0, 0, 0]))
    with pytest.raises(UnsafeMotionError, match=r"move 1 of 1 .*rotation of 120.0 deg exceeds max_rotation 30.0"):
        check_plan(MotionLimits(), far, [turned])
    check_plan(MotionLimits(), far, straight_moves(far, turned, 0.05, math.radians(25)))


def test_the_hover_tilts_are_clipped_to_the_rigs_max_rotation():
    assert tilts_within(math.radians(30)) == (20.0, 25.0, 30.0)
    assert tilts_within(math.radians(22)) == (20.0, 22.0)
    with pytest.raises(ConfigError, match="leaves the fingertip hover no tilt"):
        tilts_within(math.radians(5))


CALIBRATE = ["calibrate", "fingertip", "paper-disc", "--near", "505,3,20", "--out"]


def test_calibrate_fingertip_on_a_rig_checks_its_whole_hover_before_any_motion(tmp_path, capsys):
    out = str(tmp_path / "ft.json")
    assert main([*CALIBRATE, out, "--rig", str(_rig(tmp_path)), "--dry-run"]) == 0
    plan = capsys.readouterr().out
    assert "tilted 30 deg, the wrist swinging at most 60 deg either way, the tilt's direction at most 120 deg " \
        "either way from toward the arm's base" in plan and "clipped" not in plan
    small = _rig(tmp_path, "max_rotation_deg = 12\n", name="small.toml")
    assert main([*CALIBRATE, out, "--rig", str(small), "--dry-run"]) == 0
    assert "tilted 12 deg (clipped to the rig's max_rotation 12 deg)" in capsys.readouterr().out
    tiny = _rig(tmp_path, "max_rotation_deg = 5\n", name="tiny.toml")
    assert main([*CALIBRATE, out, "--rig", str(tiny), "--dry-run"]) == 2
    assert "tiny.toml: [limits] max_rotation 5 deg leaves the fingertip hover no tilt" in \
        _one_line(capsys.readouterr().err)
    stiff = _rig(tmp_path, "max_twist_deg = 40\n", name="stiff.toml")  # a wrist that turns +-40 deg
    assert main([*CALIBRATE, out, "--rig", str(stiff), "--yes"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "the fingertip hover (20 deg tilt" in line and "about its approach axis, more than max_twist 40.0" in line
    edge = _rig(tmp_path, "workspace_min_mm = [495, -400, 0]\n", name="edge.toml")
    assert main([*CALIBRATE, out, "--rig", str(edge), "--yes"]) == 2
    assert "the localization's search reaches [465.0, -47.0, 25.0] mm" in _one_line(capsys.readouterr().err)
    assert not (tmp_path / "ft.json").exists()


def test_demo_drawer_on_a_rig_prints_and_checks_its_plan(tmp_path, capsys):
    rig = _rig(tmp_path)
    assert main(["demo", "drawer", "--rig", str(rig), "--near", "600,0,0", "--drawer", "2", "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "[440.5, 0.0, 122.0] mm, 70 mm in front of drawer 2" in out and "dry run: nothing moved" in out
    short = _rig(tmp_path, "max_step_mm = 50\n", name="short.toml")
    assert main(["demo", "drawer", "--rig", str(short), "--near", "600,0,0", "--yes"]) == 2
    assert "the push, move 1 of 2 (to [520.5, 0.0, 58.0] mm" in _one_line(capsys.readouterr().err)
    for args, what in ((["key", "--rig", str(rig), "--near", "600,0,0"], "demo key does not run on a rig"),
                       (["drawer", "--rig", str(rig)], "--rig needs --near"),
                       (["drawer", "--rig", str(rig), "--near", "600,0,0", "--trials", "3"], "--trials is for"),
                       (["drawer", "--rig", str(rig), "--near", "2000,0,0"], "outside the workspace"),
                       (["drawer", "--near", "600,0,0"], "go with --rig")):
        assert main(["demo", *args, "--yes"]) == 2
        assert what in _one_line(capsys.readouterr().err)


def test_contact_on_a_rig_is_the_comparison_on_the_object_in_the_hand(tmp_path, capsys):
    rig = _rig(tmp_path)
    assert main(["contact", "--rig", str(rig), "--width", "10", "--trials", "2", "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "grasp at 20 N (the comparison)" in out and "2 time(s) in all" in out
    for more, what in (([], "--rig needs --width"), (["--width", "10", "--lead"], "--lead is for the simulated"),
                       (["--width", "90"], "wider than the Franka Hand opens")):
        assert main(["contact", "--rig", str(rig), "--yes", *more]) == 2
        assert what in _one_line(capsys.readouterr().err)
    assert main(["contact", "--width", "10"]) == 2 and "go with --rig" in _one_line(capsys.readouterr().err)


def test_rig_check_connect_refuses_in_one_line(tmp_path, capsys):
    import os
    import pty

    typo = tmp_path / "typo.toml"
    typo.write_text('[robot]\nhost = "127.0.0.1"\n[sensr]\nport = "/dev/null"\n')
    assert main(["rig", "check", str(typo), "--connect"]) == 2
    assert "unknown table(s): sensr" in _one_line(capsys.readouterr().err)
    assert main(["rig", "check", str(_rig(tmp_path)), "--connect"]) == 2
    assert "cannot open magnetometer port '/dev/null-magsticker'" in _one_line(capsys.readouterr().err)
    master, slave = pty.openpty()  # a port that opens and stays silent: not the sensor's data port
    try:
        assert main(["rig", "check", str(_rig(tmp_path, port=os.ttyname(slave), name="quiet.toml")),
                     "--connect"]) == 2
        assert "within 2 s" in _one_line(capsys.readouterr().err)
    finally:
        os.close(master)
        os.close(slave)


def test_the_drawer_start_is_reached_over_the_table_in_moves_the_gate_accepts(tmp_path):
    from magsticker.cli.demo_live import CLEARANCE, approach
    from magsticker.spec.rig import load_rig
    from magsticker.tasks import drawer

    rig = load_rig(_rig(tmp_path))
    here = Pose(NEAR + [0, 0, 0.01], facing_rotation([0, 0, 1.0]))  # facing down over a sticker
    start = drawer.start_pose(np.array([0.6, 0.0, 0.0]), 1)
    moves = approach(here, start, rig)
    check_plan(rig.limits, here, moves)
    assert np.allclose(moves[-1].position, start.position) and moves[-1].angle_to(start) < 1e-9
    # it turns only once it is up: nothing turns near the table
    top = max(here.position[2], start.position[2]) + CLEARANCE
    assert all(m.angle_to(here) < 1e-9 for m in moves if m.position[2] < top - 1e-9 and
               np.allclose(m.position[:2], here.position[:2]))
    assert max(m.position[2] for m in moves) == pytest.approx(top)


def _hand_rig(tmp_path, stiffness):
    p = tmp_path / "hand.toml"
    p.write_text(f'[robot]\nhost = "127.0.0.254"\nhand_stiffness_N_per_mm = {stiffness}\n'
                 '[sensor]\nport = "/dev/null-magsticker"\n')
    return p


def test_a_rig_file_with_the_hands_stiffness_closes_to_a_grip_in_newtons(tmp_path, capsys):
    from magsticker.spec.rig import describe_rig, load_rig, parse_rig, rig_toml
    from magsticker.spec.validation import read_toml

    rig = load_rig(_hand_rig(tmp_path, 38.5))
    assert rig.hand_stiffness == pytest.approx(38.5e3)
    assert "hand stiffness 38.5 N/mm" in describe_rig(rig)
    back = tmp_path / "back.toml"
    back.write_text(rig_toml(rig))
    assert parse_rig(read_toml(back), str(back)).hand_stiffness == pytest.approx(38.5e3)
    assert load_rig(_rig(tmp_path)).hand_stiffness is None

    assert main(["grasp", "key", "--rig", str(_hand_rig(tmp_path, 38.5)), "--width", "2", "--dry-run"]) == 0
    assert "close to a 3 N grip, read from the sticker's compression with the rig's hand stiffness (38.5 N/mm)" \
        in capsys.readouterr().out
    assert main(["contact", "--rig", str(_rig(tmp_path)), "--width", "2", "--dry-run"]) == 0
    assert "a fixed rise: the rig file gives no hand_stiffness_N_per_mm" in capsys.readouterr().out
    for bad, what in (("0", "must be > 0 N/mm"), ("2000", "must be <= 1000 N/mm"), ('"stiff"', "must be a number")):
        assert main(["grasp", "key", "--rig", str(_hand_rig(tmp_path, bad)), "--width", "2", "--dry-run"]) == 2
        err = _one_line(capsys.readouterr().err)
        assert "hand_stiffness_N_per_mm" in err and what in err
