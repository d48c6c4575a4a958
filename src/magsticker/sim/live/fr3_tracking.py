"""A joint controller for franky-sim's FR3 that ends a motion at its target, as a real one does.

franky-sim 1.0.4 drives its MuJoCo arm with a PD law (no velocity feed-forward, gravity from
a model that is not the simulated one, the joints' friction not compensated), so the hand lags
the commanded pose by the speed times ``kv / kp`` (about 3 mm at franky's default dynamics)
and creeps the last few hundredths of a millimetre in over seconds; a blocking franky
``move`` returns when the command ends, so a client saw the arm stop short. A real FR3 tracks
its command within a few hundredths of a millimetre. :func:`install_tracking` replaces the
joint position law on one robot by computed torque on the simulator's own dynamics (mass
matrix with the rotor armature, bias forces, viscous damping and dry friction) with a
critically damped error loop, keeping the torque limits and franky-sim's reported state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class TrackingGains:
    """The error loop of :class:`JointTracker`.

    Attributes:
        bandwidth: natural frequency of the joint error loop, rad/s (critically damped).
        velocity_filter: time constant of the low-pass on the commanded joint velocity
            (finite differences of the 1 ms commands, which may repeat when a client
            reply is late), s.
        friction_velocity: joint speed at which the dry-friction feed-forward reaches its
            full value, rad/s (a smooth sign: no chatter at rest).
        friction_error: joint error at which it reaches its full value at rest, rad (it
            pushes a stuck joint the last hundredths of a millimetre to its target).
    """

    bandwidth: float = 2 * math.pi * 20.0
    velocity_filter: float = 0.004
    friction_velocity: float = 1e-3
    friction_error: float = 2e-5


class JointTracker:
    """Computed-torque tracking of franky-sim's joint targets on the MuJoCo model it steps.

    Args:
        robot: franky-sim's ``FrankaMujocoRobot`` (attached to its scene: call after the
            simulation started).
        gains: the error loop; :class:`TrackingGains` defaults if None.
        dt: control period, s (franky-sim steps 1 ms).
    """

    def __init__(self, robot, gains: TrackingGains | None = None, dt: float = 1e-3):
        import mujoco

        self._mj = mujoco
        self.robot, self.gains, self.dt = robot, gains or TrackingGains(), float(dt)
        model = robot.model
        self.dofs = np.asarray(robot._dof_addrs, int)
        self.damping = np.asarray(model.dof_damping[self.dofs], float)
        self.friction = np.asarray(model.dof_frictionloss[self.dofs], float)
        self._M = np.zeros((model.nv, model.nv))
        self._target: np.ndarray | None = None
        self._velocity = np.zeros(len(self.dofs))
        self._acceleration = np.zeros(len(self.dofs))
        self._total = np.zeros(len(self.dofs))
        self._pending = False
        self._pose_target: tuple[Any, bool] | None = None  # (pinocchio SE3, elbow pinned)
        self._plain_cartesian = robot.cartesian_position_control
        self._jacobian: tuple[np.ndarray, np.ndarray] | None = None  # (q, pseudo-inverse)
        self._plain_joint_position = robot.joint_position_control

    def torque(self, target_q: np.ndarray) -> np.ndarray:
        """Joint torques (7,) N m, gravity included, that track ``target_q`` (7,) rad."""
        g, data = self.gains, self.robot.data
        q, dq = data.qpos[self.robot._qpos_addrs], data.qvel[self.dofs]
        if self._target is not None:
            a = self.dt / (g.velocity_filter + self.dt)
            v = self._velocity + a * ((target_q - self._target) / self.dt - self._velocity)
            self._acceleration += a * ((v - self._velocity) / self.dt - self._acceleration)
            self._velocity = v
        self._target = np.array(target_q, float)
        w = g.bandwidth
        acc = self._acceleration + w * w * (target_q - q) + 2.0 * w * (self._velocity - dq)
        self._mj.mj_fullM(self.robot.model, data, self._M)
        M = self._M[np.ix_(self.dofs, self.dofs)]
        friction = self.friction * np.tanh(self._velocity / g.friction_velocity
                                           + (target_q - q) / g.friction_error)
        return M @ acc + data.qfrc_bias[self.dofs] + self.damping * self._velocity + friction

    def cartesian(self, target_pose, target_elbow_config, has_new_command: bool = True) -> None:
        """franky-sim's ``cartesian_position_control``, with its IK result refined (below)."""
        import pinocchio as pin

        self._pose_target = (pin.XYZQUATToSE3(np.asarray(target_pose, float)),
                             target_elbow_config is not None)
        try:
            self._plain_cartesian(target_pose, target_elbow_config, has_new_command)
        finally:
            self._pose_target = None

    def refine(self, q: np.ndarray) -> np.ndarray:
        """franky-sim's IK stops within 1e-4 (m and rad mixed): up to 0.1 mm off the commanded
        pose. One more Gauss-Newton step on the TCP pose brings it under a micrometre (the
        Jacobian is reused while the joints move less than a milliradian); the elbow joint
        stays where the client pinned it."""
        import pinocchio as pin

        if self._pose_target is None:
            return q
        target, elbow = self._pose_target
        cur = self.robot.kinematics(q)
        err = np.r_[target.translation - cur.translation, pin.log3(target.rotation @ cur.rotation.T)]
        if np.linalg.norm(err) < 1e-9:
            return q
        if self._jacobian is None or np.max(np.abs(q - self._jacobian[0])) > 1e-3:
            J = np.column_stack([self.robot.d_kinematics(q, e) for e in np.eye(len(q))])
            if elbow:
                J[:, 2] = 0.0
            self._jacobian = (q.copy(), J.T @ np.linalg.inv(J @ J.T + 1e-10 * np.eye(6)))
        return q + self._jacobian[1] @ err

    def joint_position(self, target_q, has_new_command: bool = True) -> None:
        """franky-sim's ``joint_position_control``, with a Cartesian target's IK refined
        first, so the reported ``q_d`` (and the hold after the motion) is the refined one."""
        self._plain_joint_position(self.refine(np.asarray(target_q, float)), has_new_command)

    def control(self, target_q: np.ndarray) -> None:
        """franky-sim's ``_joint_position_control`` hook: the torque goes to the arm through
        ``torque_control`` (limits, reported ``tau_J_d`` = torque minus bias forces)."""
        self._total = self.torque(np.asarray(target_q, float))
        self._pending = True
        self.robot.torque_control(self._total - self.robot.data.qfrc_bias[self.dofs])

    def write(self, torques: np.ndarray) -> None:
        """franky-sim's ``_torque_control`` hook. After :meth:`control` it applies our own
        total (franky-sim added the gravity of its pinocchio model, not the simulated
        arm's); a torque-mode client's ``torques`` go through unchanged."""
        robot = self.robot
        total = self._total if self._pending else np.asarray(torques, float)
        self._pending = False
        clipped = np.clip(total, robot.torque_limit_low, robot.torque_limit_high)
        robot._applied_torques = clipped.copy()
        robot.data.qfrc_applied[self.dofs] = clipped


def install_tracking(robot, gains: TrackingGains | None = None) -> JointTracker:
    """Make ``robot`` (a started franky-sim ``FrankaMujocoRobot``) track joint targets with a
    :class:`JointTracker`: joint and Cartesian position motions and the idle hold all go
    through it; torque-mode clients keep their own torques."""
    tracker = JointTracker(robot, gains)
    robot._joint_position_control = tracker.control
    robot._torque_control = tracker.write
    robot.cartesian_position_control = tracker.cartesian
    robot.joint_position_control = tracker.joint_position
    return tracker
