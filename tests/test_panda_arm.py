"""PandaArm without a Panda: kinematics conventions, planning, limits, connection errors."""

import numpy as np
import pytest

panda_py = pytest.importorskip("panda_py")
pytest.importorskip("panda_py.constants")

from magsticker.errors import RobotError, UnsafeMotionError  # noqa: E402
from magsticker.robots.base import LinearMotion  # noqa: E402
from magsticker.robots.panda_arm import PandaArm, column_major_to_pose, plan_linear  # noqa: E402
from magsticker.robots.pose import Pose, facing_rotation  # noqa: E402
from magsticker.robots.safety import MotionLimits  # noqa: E402
from magsticker.robots.streamed import fingertip_tool  # noqa: E402

MM = 1e-3
Q_START = np.array(panda_py.constants.JOINT_POSITION_START)


def tcp(q) -> Pose:
    m = panda_py.fk(np.asarray(q, float))
    return Pose(m[:3, 3], m[:3, :3])


def test_fk_start_pose_is_a_pad_facing_down_at_a_table_sticker():
    """At the start pose the hand TCP's z axis points down, x along base x: the pose
    convention of a pad facing a sticker whose normal is +z (robots/pose.py)."""
    p = tcp(Q_START)
    assert np.allclose(p.rotation, facing_rotation([0.0, 0.0, 1.0]), atol=1e-3)
    assert 0.2 < p.position[0] < 0.5 and abs(p.position[1]) < 1e-3 and 0.3 < p.position[2] < 0.6


def test_ik_inverts_fk_for_pad_targets():
    rng = np.random.default_rng(3)
    tool = fingertip_tool(tip=0.005)
    start_pad = tcp(Q_START) @ tool
    for _ in range(10):
        target_pad = start_pad.translated(rng.uniform(-0.03, 0.03, 3))
        ee = target_pad @ tool.inverse()
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = ee.rotation, ee.position
        q = panda_py.ik(m, Q_START)
        assert np.all(np.isfinite(q))
        got = tcp(q) @ tool
        assert np.linalg.norm(got.position - target_pad.position) < 0.5 * MM
        assert got.angle_to(target_pad) < np.radians(0.1)


def test_fk_agrees_with_franky_sims_fr3_model():
    """Panda (panda-python) and FR3 (franky-sim's model) share the TCP convention."""
    sim_robot = pytest.importorskip("franky_sim.mujoco_simulator").FrankaMujocoRobot()
    rng = np.random.default_rng(0)
    q0 = np.array([0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785])
    for _ in range(5):
        q = q0 + rng.uniform(-0.3, 0.3, 7)
        a = panda_py.fk(q)
        b = sim_robot.kinematics(q).homogeneous
        assert np.linalg.norm(a[:3, 3] - b[:3, 3]) < 1 * MM  # measured: 0.4 mm apart
        assert np.allclose(a[:3, :3], b[:3, :3], atol=2e-3)


def test_column_major_state_pose():
    m = np.eye(4)
    m[:3, 3] = [0.1, 0.2, 0.3]
    m[:3, :3] = facing_rotation([0, 1, 0])
    p = column_major_to_pose(m.flatten(order="F"))
    assert np.allclose(p.position, [0.1, 0.2, 0.3]) and np.allclose(p.rotation, m[:3, :3])


@pytest.mark.parametrize("speed", [0.005, 0.01, 0.03])
def test_plan_peak_speed_is_the_commanded_speed(speed):
    tool = fingertip_tool(tip=0.01)
    start = tcp(Q_START) @ tool
    target = start.translated([0.02, -0.01, -0.015])
    plan = plan_linear(start, LinearMotion(target, speed), tool, max_factor=1.0)
    assert plan.peak_speed == pytest.approx(speed, rel=0.02)
    length = np.linalg.norm(target.position - start.position)
    assert plan.duration > length / speed  # accelerating takes time, it never speeds up
    assert np.linalg.norm(plan.pad_pose_at(0.0).position - start.position) < 0.01 * MM
    assert np.linalg.norm(plan.pad_pose_at(plan.duration).position - target.position) < 0.01 * MM
    # a straight line for the pad
    u = (target.position - start.position) / length
    for t in np.linspace(0, plan.duration, 25):
        rel = plan.pad_pose_at(t).position - start.position
        assert np.linalg.norm(rel - (rel @ u) * u) < 0.05 * MM


def test_global_speed_factor_only_lowers():
    start = tcp(Q_START)
    target = start.translated([0.0, 0.0, -0.03])
    free = plan_linear(start, LinearMotion(target, 0.05), fingertip_tool(), max_factor=1.0)
    capped = plan_linear(start, LinearMotion(target, 0.05), fingertip_tool(), max_factor=0.01)
    assert capped.speed_factor == pytest.approx(0.01)
    assert capped.peak_speed < free.peak_speed and capped.duration > free.duration


def test_plan_checks_limits_first():
    arm = PandaArm("127.0.99.1", limits=MotionLimits(max_step=0.02, max_speed=0.01))
    start = tcp(Q_START)
    with pytest.raises(UnsafeMotionError, match="exceeds max_step 20.0 mm"):
        arm.plan(start, LinearMotion(start.translated([0, 0, -0.03]), 0.01))
    plan = arm.plan(start, LinearMotion(start.translated([0, 0, -0.01]), 1.0))
    assert plan.peak_speed == pytest.approx(0.01, rel=0.02)  # capped by max_speed


def test_connection_failure_is_a_clear_robot_error():
    arm = PandaArm("127.0.99.1")
    with pytest.raises(RobotError, match=r"127\.0\.99\.1.*(refused|FCI)"):
        arm.connect()
    with pytest.raises(RobotError, match="not connected"):
        arm.pose()


def test_bad_speed_factor():
    with pytest.raises(RobotError, match="speed_factor"):
        PandaArm("127.0.99.1", speed_factor=1.5)
