"""The served FR3 ends a motion at its target, as a real one does (franky-sim's own PD law
stops millimetres short)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("franky_sim")

from magsticker.sim.live.fr3_tracking import install_tracking
from magsticker.units import MM


def _started_robot(tracking: bool):
    from franky_sim.mujoco_simulator import MujocoSimulator

    sim = MujocoSimulator()
    sim.init()
    robot = sim.add_robot()
    sim.start()
    if tracking:
        install_tracking(robot)
    return sim, robot


def _drive(sim, robot, targets, command) -> None:
    for target in targets:
        command(robot, target)
        sim.step()


def _minimum_jerk(start, end, steps: int):
    s = np.linspace(0.0, 1.0, steps)[:, None]
    return start + (end - start) * (10 * s**3 - 15 * s**4 + 6 * s**5)


def _cartesian_move(tracking: bool, dz: float = 10 * MM, steps: int = 300):
    """Pad positions (m) when a 10 mm Cartesian command (300 ms, minimum jerk) ends, then
    20 ms later; and the target."""
    import pinocchio as pin

    sim, robot = _started_robot(tracking)
    try:
        _drive(sim, robot, [robot.inner_state.q] * 20, lambda r, q: r.joint_position_control(q))
        start = robot.kinematics(np.array(robot.inner_state.q)).copy()
        quat = pin.SE3ToXYZQUAT(start)[3:]
        end = start.translation + [0.0, 0.0, dz]
        poses = [np.r_[p, quat] for p in _minimum_jerk(start.translation, end, steps)]
        _drive(sim, robot, poses, lambda r, p: r.cartesian_position_control(p, None))
        at_end = robot.kinematics(np.array(robot.inner_state.q)).translation.copy()
        hold = np.array(robot.state.q_d)  # what franky-sim holds once the motion ends
        _drive(sim, robot, [hold] * 20, lambda r, q: r.joint_position_control(q))
        later = robot.kinematics(np.array(robot.inner_state.q)).translation.copy()
        return at_end, later, end
    finally:
        sim.cleanup()


def test_tracking_ends_a_cartesian_motion_at_its_target():
    at_end, later, target = _cartesian_move(tracking=True)
    assert np.linalg.norm(at_end - target) < 0.05 * MM
    assert np.linalg.norm(later - target) < 0.005 * MM


def test_franky_sims_own_controller_stops_short_which_tracking_fixes():
    at_end, later, target = _cartesian_move(tracking=False)
    assert np.linalg.norm(at_end - target) > 1 * MM  # the lag a franky client used to see


def test_tracking_holds_still_and_keeps_torque_clients_torques():
    sim, robot = _started_robot(tracking=True)
    try:
        q0 = np.array(robot.inner_state.q)
        _drive(sim, robot, [q0] * 200, lambda r, q: r.joint_position_control(q))
        assert np.max(np.abs(np.array(robot.inner_state.q) - q0)) < 1e-6  # rad
        robot.torque_control(np.zeros(7))  # a torque-mode client: franky-sim's own path
        assert np.all(np.isfinite(robot.data.qfrc_applied))
        assert not np.allclose(robot.data.qfrc_applied[robot._dof_addrs], 0.0)  # its gravity compensation
    finally:
        sim.cleanup()


@pytest.mark.slow  # a served rig in real time
def test_an_outside_franky_clients_blocking_move_returns_at_the_target():
    import franky

    from magsticker.sim.live.serve import start_serve
    from magsticker.spec.scene import load_scene

    with start_serve(load_scene("paper-disc"), engine="model") as srv:
        robot = franky.Robot(srv.host, realtime_config=franky.RealtimeConfig.Ignore,
                             relative_dynamics_factor=0.05)
        for dz in (10 * MM, -10 * MM):
            p0 = np.array(robot.state.O_T_EE.translation)
            target = p0 + [0.0, 0.0, dz]
            robot.move(franky.CartesianMotion(franky.Affine(list(target), robot.state.O_T_EE.quaternion)))
            assert np.linalg.norm(np.array(robot.state.O_T_EE.translation) - target) < 0.1 * MM
        srv.check()
