"""Franka Research 3 (and franky-sim) through franky-control.

`FrankyArm` moves the fingertip pad in straight lines with franky's ``CartesianMotion``
and streams the measured pose into a ring buffer stamped with ``time.monotonic()``, the
clock the serial magnetometer stamps its samples with, so `localize.scan.record_scan` can
pair them. `FrankyGripper` drives the Franka hand.

Speeds only go down the layers: franky scales the robot's own limits (FR3: 1.7 m/s per
translational axis) by a global ``relative_dynamics`` (default 0.05: at most 85 mm/s per
axis, 0.65 m/s^2), and each motion multiplies that by its own factor <= 1, chosen so the
pad's speed along the line does not exceed the (already capped) ``LinearMotion.speed``;
franky limits each axis separately, so a diagonal is scaled by its largest component.
:meth:`FrankyArm.move_until` stops on a magnetometer condition by replacing an
asynchronous move with a jerk-limited ``CartesianStopMotion`` (franky's own reactions
fire on force and time only). See docs/robots.md for set-up and the first moves.
"""

from __future__ import annotations

import contextlib
import logging
import math
import time
from collections.abc import Callable
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._extras import require
from ..errors import RobotError
from .base import ArmFault, ExternalWrench, Gripper, LinearMotion
from .pose import Pose
from .safety import MotionLimits
from .streamed import PoseStreamer, StreamedPoseArm, fingertip_tool, robot_errors

#: flange to Franka hand TCP along the flange z axis, m (libfranka's default NE frame)
FRANKA_HAND_TCP_OFFSET = 0.1034


def import_franky() -> ModuleType:
    """franky, or :class:`MissingExtraError` naming the extra that installs it."""
    franky = require("franky")
    return franky


def motion_velocity_factor(delta: ArrayLike, angle: float, speed: float, turn_rate: float, axis_limit: float,
                           rotation_limit: float, global_factor: float) -> float:
    """Relative velocity factor of a move that also turns, in (0, 1]: as fast as the
    slower of ``speed`` m/s along the line (``delta`` (3,) m) and ``turn_rate`` rad/s
    through ``angle`` rad allows, never faster than either. ``axis_limit`` m/s and
    ``rotation_limit`` rad/s: the robot's limits, scaled by ``global_factor``.

    franky scales its translational and rotational limits by one factor and keeps them in
    phase: a turn given the factor of its (small) translation alone crawls (a 5 deg turn
    about the chip 2 mm behind the pad took 7 s at 10 mm/s)."""
    length = float(np.linalg.norm(delta))
    duration = max(length / speed, angle / turn_rate)
    if duration <= 0.0:
        return 1.0
    need_t = float(np.max(np.abs(np.asarray(delta, float)))) / (duration * axis_limit * global_factor)
    need_r = angle / (duration * rotation_limit * global_factor)
    return float(min(1.0, max(need_t, need_r, 1e-6)))


def affine_to_pose(affine: Any) -> Pose:
    """A franky ``Affine`` (its 4x4 ``matrix``, m) as a Pose."""
    m = np.asarray(affine.matrix, float)
    return Pose(m[:3, 3], m[:3, :3])


def pose_to_affine(franky: ModuleType, pose: Pose) -> Any:
    """``pose`` as a franky ``Affine`` (franky ships no type information)."""
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = pose.rotation, pose.position
    return franky.Affine(m)


logger = logging.getLogger(__name__)

#: s; a blocking wait checks for Ctrl-C this often
WAIT_SLICE = 0.02


class FrankyArm(StreamedPoseArm):
    """A Franka arm (FR3, or franky-sim) whose pose is the fingertip pad frame.

    Args:
        host: FCI address of the robot (franky-sim: ``start_franky_sim().host``).
        limits: motion limits checked before every move.
        relative_dynamics: global franky factor on the robot's velocity, acceleration
            and jerk limits, in (0, 1]; every motion can only lower it further.
        stop_dynamics: the global factor while the arm stops (Ctrl-C between motions, a
            stop condition), in (0, 1], never below ``relative_dynamics``: a stop brakes
            harder than a move speeds up.
        tool: pose of the fingertip pad in franky's end-effector frame (the hand TCP);
            :func:`fingertip_tool` by default.
        realtime: True to demand a realtime kernel (recommended on the real robot);
            False ignores it (franky-sim, or a desktop for slow moves).
        stream_period: period of the pose stream, s (1 kHz is the robot's rate).
        history: length of pose history kept for :meth:`pose_trace`, s.
    """

    def __init__(self, host: str, limits: MotionLimits | None = None,
                 relative_dynamics: float = 0.05, tool: Pose | None = None, stop_dynamics: float = 0.3,
                 realtime: bool = False, stream_period: float = 0.001, history: float = 120.0,
                 settle_tolerance: float = 2e-6, settle_timeout: float = 1.0):
        if not 0.0 < relative_dynamics <= 1.0:
            raise RobotError(f"relative_dynamics must be in (0, 1]; got {relative_dynamics!r}")
        if not 0.0 < stop_dynamics <= 1.0:
            raise RobotError(f"stop_dynamics must be in (0, 1]; got {stop_dynamics!r}")
        self.host = str(host)
        self.limits = MotionLimits() if limits is None else limits
        self.relative_dynamics = float(relative_dynamics)
        self.stop_dynamics = max(float(stop_dynamics), self.relative_dynamics)
        self._tool = fingertip_tool() if tool is None else tool
        self.realtime = bool(realtime)
        self.stream_period = float(stream_period)
        self.history = float(history)
        #: a synchronous move returns once the measured pad moves less than this per 10 ms, m
        #: (or after ``settle_timeout`` s): the motion generator finishing is not the arm
        #: arriving, and a localization reads the pose right after its last move
        self.settle_tolerance = float(settle_tolerance)
        self.settle_timeout = float(settle_timeout)
        self.default_speed = min(0.01, self.limits.max_speed)
        self._robot: Any | None = None  # a franky.Robot once connected (franky ships no types)
        self._franky: ModuleType | None = None
        self._streamer: PoseStreamer | None = None
        self._axis_limit = math.nan  #: the robot's velocity limit per translational axis, m/s
        self._rotation_limit = math.nan  #: the robot's rotational velocity limit, rad/s
        #: the fastest a move turns the pad, rad/s (the kinematic arm's rate), within franky's limits
        self.turn_rate = 0.5

    # -- connection -------------------------------------------------------------------
    def connect(self) -> None:
        if self._robot is not None:
            return
        franky = self._franky = import_franky()
        cfg = franky.RealtimeConfig.Enforce if self.realtime else franky.RealtimeConfig.Ignore
        with robot_errors("could not connect to the Franka arm (FCI)", self.host):
            self._robot = robot = franky.Robot(self.host, relative_dynamics_factor=self.relative_dynamics,
                                               realtime_config=cfg)
            self._axis_limit = float(robot.translation_velocity_limit.max)
            self._rotation_limit = float(robot.rotation_velocity_limit.max)
        self._streamer = PoseStreamer(self._read_state, self.stream_period, self.history,
                                      f"franky pose stream {self.host}")
        self._streamer.start()
        if self._streamer.ring.wait_newer(-math.inf, 2.0) is None:
            self._streamer.check(self.host)
            raise RobotError(f"no state from the Franka arm at {self.host} within 2 s")

    def disconnect(self) -> None:
        if self._robot is None:
            return
        try:
            if self.is_moving:
                self.stop()
        except RobotError:
            pass
        finally:
            if self._streamer is not None:
                self._streamer.stop()
            self._robot = None

    @property
    def tool(self) -> Pose:
        """Pose of the fingertip pad in franky's end-effector frame (m)."""
        return self._tool

    @tool.setter
    def tool(self, tool: Pose) -> None:
        """Change the pad frame (after a fingertip calibration); not while moving."""
        if self._robot is not None and self.is_moving:
            raise RobotError("cannot change the tool frame while the arm moves")
        self._tool = tool

    def _read_state(self) -> tuple[float, Pose]:
        robot = self._robot
        if robot is None:
            raise RobotError(f"FrankyArm({self.host!r}) is not connected")
        state = robot.state
        ee = affine_to_pose(state.O_T_EE)
        return state.time.to_sec(), ee @ self._tool

    def external_wrench(self) -> ExternalWrench:
        """libfranka's estimate ``O_F_ext_hat_K`` (the wrench on the stiffness frame, base
        frame, from the joint torques), stamped with :meth:`now`; it sits a few N off zero
        at rest and changes with the pose and the joints' friction: tare it before use."""
        robot = self._require()
        with robot_errors("reading the external-force estimate failed", self.host):
            w = np.asarray(robot.state.O_F_ext_hat_K, float)
        return ExternalWrench(self.now(), w[:3].copy(), w[3:6].copy())

    def _require(self) -> Any:
        if self._robot is None or self._streamer is None:
            raise RobotError(f"FrankyArm({self.host!r}) is not connected; call connect() or use "
                             "it as a context manager")
        self._streamer.check(self.host)
        return self._robot

    def _franky_module(self) -> ModuleType:
        """franky as imported by :meth:`connect`; :class:`RobotError` before."""
        if self._franky is None:
            raise RobotError(f"FrankyArm({self.host!r}) is not connected; call connect()")
        return self._franky

    # -- state: now(), pose(), pose_trace() from StreamedPoseArm ---------------------

    @property
    def is_moving(self) -> bool:
        robot = self._require()
        if self.fault is not None:  # the failed motion is over (and franky must not be polled again)
            return False
        with self.motion_errors("motion failed"):
            # franky's poll_motion returns True once no motion is running (and raises
            # the motion's exception, if any)
            return not robot.poll_motion()

    # -- motion -----------------------------------------------------------------------
    def franky_motion(self, current: Pose, motion: LinearMotion) -> Any:
        """The franky ``CartesianMotion`` that executes an already checked ``motion``."""
        franky = self._franky_module()
        factor = motion_velocity_factor(motion.target.position - current.position, current.angle_to(motion.target),
                                        motion.speed, self.turn_rate, self._axis_limit, self._rotation_limit,
                                        self.relative_dynamics)
        return franky.CartesianMotion(pose_to_affine(franky, motion.target),
                                      franky.ReferenceType.Absolute,
                                      franky.RelativeDynamicsFactor(factor, 1.0, 1.0),
                                      ee_frame=pose_to_affine(franky, self._tool))

    def move(self, motion: LinearMotion, asynchronous: bool = False) -> None:
        """Check ``motion`` against the limits and start it; ArmFault (nothing moves) while
        an earlier motion's fault stands, or if the robot aborts this one."""
        self.refuse_if_faulted()
        robot = self._require()
        current = self.pose()
        motion = self.limits.check(current, motion)
        fm = self.franky_motion(current, motion)
        with self.motion_errors("move failed"):
            robot.move(fm, asynchronous=True)
        if not asynchronous:
            self.wait()
            self.settle()

    def settle(self) -> bool:
        """Wait until the measured pad stops moving; True if it did within the timeout.

        Reads the newest streamed pose (no wait for a fresh one: a slow stream must not turn
        a settled arm into an error)."""
        deadline = time.monotonic() + self.settle_timeout
        ring = self._stream().ring
        got = ring.latest()
        if got is None:
            return False
        last = got[1].position
        while time.monotonic() < deadline:
            time.sleep(0.01)
            got = ring.latest()
            if got is None:  # the ring never empties once written
                return False
            now = got[1].position
            if np.linalg.norm(now - last) < self.settle_tolerance:
                return True
            last = now
        return False

    def wait(self, timeout: float | None = None) -> bool:
        """Wait for the motion to end (True) or ``timeout`` s (False), in short slices, so
        that Ctrl-C reaches Python at once and can stop the arm."""
        robot = self._require()
        if self.fault is not None:
            return True
        end = None if timeout is None else time.monotonic() + timeout
        with self.motion_errors("motion failed"):
            while True:
                slice_s = WAIT_SLICE if end is None else max(0.0, min(WAIT_SLICE, end - time.monotonic()))
                if robot.join_motion(slice_s):
                    return True
                if end is not None and time.monotonic() >= end:
                    return False

    def stop(self) -> None:
        """Replace the running motion by a jerk-limited stop at ``stop_dynamics`` and wait for
        it (at most 5 s)."""
        robot = self._require()
        if self.fault is not None:  # the arm stopped itself
            return
        with robot_errors("stop failed", self.host):
            if robot.poll_motion():
                return
            robot.relative_dynamics_factor = self.stop_dynamics
        try:
            with robot_errors("stop failed", self.host):
                robot.move(self._franky_module().CartesianStopMotion(), asynchronous=True)
            try:
                robot.join_motion(5.0)
            except Exception as e:  # the preempted motion reports here; the arm's state says whether it stopped
                logger.info("stopping the arm at %s: %s", self.host, e)
        finally:
            with robot_errors("could not restore the arm's dynamics after a stop", self.host):
                robot.relative_dynamics_factor = self.relative_dynamics
        if not self.settle():
            raise RobotError(f"the Franka arm at {self.host} did not stop within 5 s")

    def move_until(self, motion: LinearMotion, condition: Callable[[], bool],
                   poll: float = 0.002, timeout: float | None = None) -> bool:
        """Move asynchronously; stop as soon as ``condition()`` is true.

        Args:
            motion: the move, checked against the limits like any other.
            condition: polled every ``poll`` s while the arm moves (e.g. a field threshold).
            poll: polling period, s.
            timeout: stop and raise :class:`RobotError` after this many seconds.

        Returns:
            True if the condition stopped the motion early, False if it ran to its end.
        """
        self.move(motion, asynchronous=True)
        deadline = None if timeout is None else time.monotonic() + timeout
        try:
            while self.is_moving:
                if condition():
                    self.stop()
                    return True
                if deadline is not None and time.monotonic() > deadline:
                    self.stop()
                    raise RobotError(f"move_until on {self.host} did not finish in {timeout} s")
                time.sleep(poll)
        except BaseException:
            with contextlib.suppress(Exception):
                self.stop()
            raise
        self.wait()
        return False

    def recover(self) -> bool:
        """Run the robot's automatic error recovery (after a reflex); True on success, which
        also clears the fault that refused motions (:attr:`fault`)."""
        robot = self._require()
        with robot_errors("error recovery failed", self.host):
            ok = bool(robot.recover_from_errors())
        if ok:
            self.fault = None
        return ok

    def _reported(self) -> tuple[str, tuple[str, ...]]:
        """franky's robot mode and the names of the active and last motion's error flags."""
        state = self._require().state
        errors = []
        for flags in (state.current_errors, state.last_motion_errors):
            errors += [n for n in dir(flags) if not n.startswith("_") and getattr(flags, n) is True]
        return str(state.robot_mode).removeprefix("RobotMode."), tuple(dict.fromkeys(errors))


class FrankyGripper(Gripper):
    """The Franka hand through franky. Widths in m, speeds in m/s, forces in N.

    Args:
        host: FCI address of the robot the hand is mounted on.
        limits: the grasp force is checked against ``limits.max_gripper_force``.
        arm: the arm the hand is mounted on; while that arm's fault stands (a reflex, a lost
            connection: :class:`~.base.ArmFault`) the hand refuses to move or grasp, so
            what it holds is neither squeezed further nor dropped. ``stop`` still works.
    """

    def __init__(self, host: str, limits: MotionLimits | None = None, arm: FrankyArm | None = None):
        self.host = str(host)
        self.limits = MotionLimits() if limits is None else limits
        self.arm = arm
        self._gripper: Any | None = None  # a franky.Gripper once connected (franky ships no types)
        self._future: Any = None  # franky's future of the last move_async

    def connect(self) -> None:
        if self._gripper is not None:
            return
        franky = import_franky()
        with robot_errors("could not connect to the Franka hand", self.host):
            self._gripper = gripper = franky.Gripper(self.host)
            self.max_width = float(gripper.max_width)

    def disconnect(self) -> None:
        self._gripper = None

    def _require(self) -> Any:
        if self._gripper is None:
            raise RobotError(f"FrankyGripper({self.host!r}) is not connected; call connect()")
        return self._gripper

    def _require_for_motion(self) -> Any:
        """The hand, once the arm it is tied to has no standing fault."""
        g = self._require()
        if self.arm is not None and self.arm.fault is not None:
            raise ArmFault(f"the Franka hand at {self.host} stays as it is: its arm stopped itself "
                           f"({self.arm.fault.describe()}); recover the arm first", self.arm.fault)
        return g

    @staticmethod
    def _check_speed(speed: float) -> float:
        s = float(speed)
        if not (math.isfinite(s) and 0 < s <= 0.1):
            raise RobotError(f"gripper speed {speed!r} m/s must be in (0, 0.1] m/s")
        return s

    def width(self) -> float:
        g = self._require()
        with robot_errors("reading the hand width failed", self.host):
            return float(g.width)

    def move(self, width: float, speed: float = 0.02) -> bool:
        g = self._require_for_motion()
        width = self.limits.check_width(width, self.max_width)
        speed = self._check_speed(speed)
        with robot_errors("hand move failed", self.host):
            return bool(g.move(width, speed))

    def move_async(self, width: float, speed: float = 0.02) -> None:
        g = self._require_for_motion()
        width = self.limits.check_width(width, self.max_width)
        speed = self._check_speed(speed)
        with robot_errors("hand move failed", self.host):
            self._future = g.move_async(width, speed)

    def grasp(self, width: float, speed: float = 0.02, force: float = 20.0,
              epsilon_inner: float = 0.005, epsilon_outer: float = 0.005) -> bool:
        g = self._require_for_motion()
        width = self.limits.check_width(width, self.max_width)
        force = self.limits.check_grasp(force)
        speed = self._check_speed(speed)
        if epsilon_inner < 0 or epsilon_outer < 0:
            raise RobotError(f"grasp epsilons must be >= 0 m; got {epsilon_inner}, {epsilon_outer}")
        with robot_errors("grasp failed", self.host):
            return bool(g.grasp(width, speed, force, epsilon_inner, epsilon_outer))

    def stop(self) -> None:
        g = self._require()
        with robot_errors("hand stop failed", self.host):
            g.stop()

    def is_grasped(self) -> bool:
        g = self._require()
        with robot_errors("reading the hand state failed", self.host):
            return bool(g.is_grasped)
