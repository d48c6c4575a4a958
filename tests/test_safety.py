"""MotionLimits: every refused motion says what and why; accepted ones are only slowed."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from magsticker.errors import ConfigError, UnsafeMotionError
from magsticker.robots.base import LinearMotion
from magsticker.robots.pose import Pose, facing_rotation
from magsticker.robots.safety import MotionLimits

DOWN = facing_rotation([0.0, 0.0, 1.0])  # pad facing a sticker on the table
START = Pose(np.array([0.5, 0.0, 0.2]), DOWN)


def test_defaults_are_conservative():
    lim = MotionLimits()
    assert lim.max_step <= 0.05 and lim.max_speed <= 0.05
    assert lim.max_gripper_force <= 30.0 and lim.max_rotation <= math.radians(30.0)
    assert lim.table_height >= lim.workspace_min[2]


def test_accepted_motion_is_returned_unchanged_below_max_speed():
    lim = MotionLimits()
    m = LinearMotion(START.translated([0.01, 0.0, -0.02]), speed=0.01)
    assert lim.check(START, m) is m


def test_speed_is_capped_not_refused():
    lim = MotionLimits(max_speed=0.02)
    out = lim.check(START, LinearMotion(START.translated([0.0, 0.0, -0.01]), speed=0.5))
    assert out.speed == pytest.approx(0.02)
    assert np.allclose(out.target.position, START.position + [0, 0, -0.01])


def test_step_too_long_names_length_and_limit():
    lim = MotionLimits(max_step=0.05)
    d = np.array([0.048, 0.036, -0.02])  # 63.2 mm
    with pytest.raises(UnsafeMotionError, match=r"move of 63\.2 mm exceeds max_step 50\.0 mm"):
        lim.check(START, LinearMotion(START.translated(d)))


@pytest.mark.parametrize("axis, value, word", [(0, 0.9, "x = 900.0 mm"), (1, -0.5, "y = -500.0 mm"),
                                               (2, 0.75, "z = 750.0 mm")])
def test_target_outside_workspace(axis, value, word):
    lim = MotionLimits(max_step=1.0)
    p = START.position.copy()
    p[axis] = value
    with pytest.raises(UnsafeMotionError, match=word + " is outside the workspace"):
        lim.check(START, LinearMotion(START.with_position(p)))


def test_below_table_plane_is_refused_even_inside_the_box():
    lim = MotionLimits(workspace_min=[0.2, -0.4, -0.1], table_height=0.05)
    with pytest.raises(UnsafeMotionError, match=r"z = 40\.0 mm is below the table plane at 50\.0 mm"):
        lim.check(Pose(np.array([0.5, 0, 0.06]), DOWN),
                  LinearMotion(Pose(np.array([0.5, 0, 0.04]), DOWN)))
    # exactly on the table is allowed
    lim.check(Pose(np.array([0.5, 0, 0.06]), DOWN), LinearMotion(Pose(np.array([0.5, 0, 0.05]), DOWN)))


def test_rotation_too_large():
    lim = MotionLimits(max_rotation=math.radians(10))
    tilted = Pose.from_rotvec(START.position, [math.radians(15), 0, 0]) @ Pose.identity()
    target = Pose(START.position, tilted.rotation @ START.rotation)
    with pytest.raises(UnsafeMotionError, match=r"rotation of 15\.0 deg exceeds max_rotation 10\.0 deg"):
        lim.check(START, LinearMotion(target))


@pytest.mark.parametrize("speed", [0.0, -0.01, float("nan"), float("inf")])
def test_bad_speed(speed):
    with pytest.raises(UnsafeMotionError, match="speed"):
        MotionLimits().check(START, LinearMotion(START.translated([0, 0, -0.01]), speed))


def test_non_finite_target():
    with pytest.raises(UnsafeMotionError, match="not finite"):
        MotionLimits().check(START, LinearMotion(START.with_position([np.nan, 0, 0.2])))


def test_grasp_force():
    lim = MotionLimits(max_gripper_force=25.0)
    assert lim.check_grasp(20.0) == 20.0
    with pytest.raises(UnsafeMotionError, match=r"grasp force 40\.0 N exceeds max_gripper_force 25\.0 N"):
        lim.check_grasp(40.0)
    with pytest.raises(UnsafeMotionError, match="not a positive"):
        lim.check_grasp(0.0)


def test_gripper_width():
    lim = MotionLimits()
    assert lim.check_width(0.03, 0.08) == 0.03
    with pytest.raises(UnsafeMotionError, match=r"width 90\.0 mm is outside \[0, 80\.0\] mm"):
        lim.check_width(0.09, 0.08)


@pytest.mark.parametrize("kw, word", [
    (dict(workspace_min=[0.8, 0, 0], workspace_max=[0.2, 1, 1]), "workspace_min.x"),
    (dict(workspace_min=[0, 0]), "3 finite numbers"),
    (dict(max_step=0.0), "max_step"),
    (dict(max_speed=-1.0), "max_speed"),
    (dict(max_gripper_force=float("nan")), "max_gripper_force"),
    (dict(max_rotation=0.0), "max_rotation"),
    (dict(table_height=0.9), "table_height"),
])
def test_invalid_limits_are_refused(kw, word):
    with pytest.raises(ConfigError, match=word):
        MotionLimits(**kw)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-0.08, 0.08), min_size=3, max_size=3), st.floats(1e-4, 1.0))
def test_accepted_moves_stay_inside_and_never_speed_up(delta, speed):
    """Property: whatever passes is inside the box, above the table, short, and not faster."""
    lim = MotionLimits()
    m = LinearMotion(START.translated(delta), speed)
    try:
        out = lim.check(START, m)
    except UnsafeMotionError:
        assert np.linalg.norm(delta) > lim.max_step - 1e-12  # START + delta - START rounds (0.05 m exactly)
        return
    p = out.target.position
    assert np.all(p >= lim.workspace_min) and np.all(p <= lim.workspace_max)
    assert p[2] >= lim.table_height
    assert np.linalg.norm(p - START.position) <= lim.max_step
    assert out.speed <= min(speed, lim.max_speed)
