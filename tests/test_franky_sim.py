"""FrankyArm and FrankyGripper against franky-sim: the real libfranka protocol, a MuJoCo FR3.

franky-sim runs at about real time, so moves are short. Tolerances are in mm and in
fractions of the commanded speed; timing checks allow for a loaded 2-core machine.
"""

import time

import numpy as np
import pytest

pytest.importorskip("franky")
pytest.importorskip("franky_sim")

from magsticker.errors import RobotError, UnsafeMotionError
from magsticker.robots.base import LinearMotion
from magsticker.robots.franky_arm import FrankyArm, FrankyGripper, affine_to_pose
from magsticker.robots.streamed import fingertip_tool
from magsticker.sim.live.franky_server import start_franky_sim

MM = 1e-3


@pytest.fixture(scope="module")
def sim():
    handle = start_franky_sim()
    yield handle
    handle.stop()


@pytest.fixture(scope="module")
def arm(sim):
    with FrankyArm(sim.host) as a:
        yield a


@pytest.fixture(scope="module")
def gripper(sim):
    with FrankyGripper(sim.host) as g:
        yield g


def speeds_along(trace, direction):
    """Speed along ``direction`` (m/s) over 20 ms windows of a pose trace."""
    u = np.asarray(direction, float) / np.linalg.norm(direction)
    s = trace.position @ u
    grid = np.arange(trace.t[0], trace.t[-1], 0.02)
    return np.diff(np.interp(grid, trace.t, s)) / 0.02


def test_cartesian_move_reaches_target_within_1mm(arm):
    start = arm.pose()
    target = start.translated([0.015, -0.01, -0.01])
    arm.move(LinearMotion(target, speed=0.03))
    assert not arm.is_moving
    end = arm.pose()
    assert np.linalg.norm(end.position - target.position) < 1 * MM
    assert end.angle_to(target) < np.radians(0.5)


def test_unsafe_move_is_refused_and_arm_stays(arm):
    start = arm.pose()
    with pytest.raises(UnsafeMotionError, match="exceeds max_step 50.0 mm"):
        arm.move(LinearMotion(start.translated([0.0, 0.0, -0.06]), 0.01))
    with pytest.raises(UnsafeMotionError, match="outside the workspace"):
        arm.move(LinearMotion(start.with_position([0.9, 0.0, start.position[2]]), 0.01))
    assert not arm.is_moving
    t0 = arm.now()
    arm.pose()  # the newest sample is after t0
    trace = arm.pose_trace(t0, arm.now())
    drift = np.linalg.norm(trace.position - start.position, axis=1).max()
    assert drift < 0.1 * MM


def test_move_until_stops_short_after_crossing_a_plane(arm):
    start = arm.pose()
    plane_z = start.position[2] - 8 * MM
    target = start.translated([0.0, 0.0, -0.03])
    stopped = arm.move_until(LinearMotion(target, 0.02), lambda: arm.pose().position[2] < plane_z)
    end = arm.pose()
    assert stopped
    assert not arm.is_moving
    assert end.position[2] < plane_z  # it crossed the plane...
    assert end.position[2] > plane_z - 2 * MM  # ...and stopped within 2 mm of it
    assert end.position[2] - target.position[2] > 15 * MM  # well short of the target
    # the arm is at rest after the stop
    later = arm.pose()
    assert np.linalg.norm(later.position - end.position) < 0.2 * MM
    # a condition that never fires lets the motion end
    back = arm.move_until(LinearMotion(start, 0.03), lambda: False)
    assert not back and np.linalg.norm(arm.pose().position - start.position) < 1 * MM
    # the stop braked at the arm's stop dynamics and gave the moves their own back
    factor = arm._robot.relative_dynamics_factor
    assert arm.stop_dynamics == 0.3 and (factor.velocity, factor.acceleration, factor.jerk) == (0.05, 0.05, 0.05)


def test_stop_dynamics_out_of_range_is_refused_before_connecting():
    with pytest.raises(RobotError, match="stop_dynamics must be in"):
        FrankyArm("127.0.0.1", stop_dynamics=1.5)
    assert FrankyArm("127.0.0.1", relative_dynamics=0.5, stop_dynamics=0.3).stop_dynamics == 0.5  # never gentler


def test_pose_trace_is_monotonic_and_follows_the_motion(arm):
    start = arm.pose()
    delta = np.array([0.012, 0.012, -0.006])  # diagonal: franky limits each axis
    speed = 0.02
    t0 = arm.now()
    arm.move(LinearMotion(start.translated(delta), speed))
    t1 = arm.now()
    trace = arm.pose_trace(t0, t1)
    assert trace.t[0] <= t0 and trace.t[-1] <= t1
    assert np.all(np.diff(trace.t) > 0)
    dt = np.diff(trace.t)
    assert len(trace.t) / (t1 - t0) > 200  # the stream runs near the 1 kHz state rate
    assert np.percentile(dt, 99) < 0.02
    # progress along the line is monotonic, positions stay on the line
    u = delta / np.linalg.norm(delta)
    rel = trace.position - start.position
    along = rel @ u
    assert np.all(np.diff(along) > -0.05 * MM)
    off_line = np.linalg.norm(rel - np.outer(along, u), axis=1)
    assert off_line.max() < 0.2 * MM
    # the pad's speed along the line is the commanded one: per-axis scaling is right. The
    # stream is stamped with wall time and franky-sim falls below real time on a loaded
    # 2-core machine (0.75x seen; below 0.5x with benchmarks running beside the tests), so
    # only "never faster" is tight; the floor only says the pad moved at all.
    v = speeds_along(trace, u)
    assert 0.25 * speed < v.max() < 1.15 * speed
    # and the trace interpolates: half the way is reached between t0 and t1
    half = start.position + delta / 2
    t_half = trace.t[np.argmin(np.linalg.norm(trace.position - half, axis=1))]
    assert t0 < t_half < t1
    assert np.linalg.norm(trace.position_at([t_half])[0] - half) < 0.5 * MM
    arm.move(LinearMotion(start, 0.03))


def test_tool_frame_moves_the_pad_not_the_flange(arm):
    tool = fingertip_tool(tip=0.01, side=0.02)
    arm.tool = tool
    pad_arm = arm
    try:
        ee = affine_to_pose(pad_arm._robot.current_pose.end_effector_pose)
        pad = pad_arm.pose()
        assert np.linalg.norm(pad.position - (ee @ tool).position) < 0.1 * MM
        target = pad.translated([0.0, 0.0, -0.008])
        pad_arm.move(LinearMotion(target, 0.03))
        assert np.linalg.norm(pad_arm.pose().position - target.position) < 1 * MM
        # the TCP frame of the default arm moved by the same translation
        assert np.linalg.norm(affine_to_pose(pad_arm._robot.current_pose.end_effector_pose).position
                              - (ee.position + [0, 0, -0.008])) < 1 * MM
        pad_arm.move(LinearMotion(pad, 0.03))
    finally:
        arm.tool = fingertip_tool()


def test_gripper_move_and_grasp(gripper):
    assert gripper.max_width == pytest.approx(0.08, abs=1e-3)
    assert gripper.move(0.06, 0.05)
    # franky-sim's finger PD settles about 1.6 mm short of the goal (its steady-state
    # error, not ours); the real hand is within a fraction of a mm
    assert gripper.width() == pytest.approx(0.06, abs=2.5 * MM)
    # franky-sim closes to the grasp width (there is nothing between its fingers)
    assert gripper.grasp(0.0, 0.05, force=20.0, epsilon_outer=0.01)
    assert gripper.width() < 0.01
    assert gripper.is_grasped()
    before = gripper.width()
    with pytest.raises(UnsafeMotionError, match="exceeds max_gripper_force 30.0 N"):
        gripper.grasp(0.0, 0.05, force=60.0)
    with pytest.raises(UnsafeMotionError, match="outside"):
        gripper.move(0.2)
    assert gripper.width() == pytest.approx(before, abs=0.2 * MM)
    assert gripper.move(0.04, 0.05)


def test_errors_are_clear_when_the_robot_goes_away():
    with pytest.raises(RobotError, match="not connected"):
        FrankyArm("127.0.0.1").pose()
    own = start_franky_sim()
    arm = FrankyArm(own.host)
    arm.connect()
    arm.pose()
    own.stop()
    # the stream thread sees the lost connection and the next call re-raises it
    deadline = time.monotonic() + 10.0
    with pytest.raises(RobotError, match=own.host):
        while time.monotonic() < deadline:
            arm.pose()
    arm._streamer.stop()
