"""What the Franka backends share: the fingertip tool, franky's and libfranka's errors as
``RobotError``, and an arm whose poses a reader thread streams into a ring with their host
times, so any past pose can be looked up (``pose_trace``) to pair with a sample. A motion
that fails inside the robot becomes an :class:`~.base.ArmFault` carrying the arm's last
state, and the arm then refuses every motion until the fault is cleared.
"""

from __future__ import annotations

import abc
import contextlib
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from ..errors import MagstickerError, RobotError
from .base import Arm, ArmFault, ArmState, PoseTrace
from .pose import Pose


def fingertip_tool(tip: float = 0.0, side: float = 0.0) -> Pose:
    """Pose of the fingertip pad in franky's end-effector frame (the Franka hand TCP).

    The hand TCP lies between the fingertips, 103.4 mm from the flange along its z
    axis, z pointing out of the hand. The default pad (``tip = side = 0``) is the TCP
    itself, its z axis the approach direction: the end face of closed fingers, as the
    paper approaches stickers from above. Measure your printed fingertip and set
    ``tip`` (further along z, m) and ``side`` (along the TCP's y axis, toward one
    finger, m; half the opening plus half the finger for an open hand).
    """
    return Pose(np.array([0.0, float(side), float(tip)]), np.eye(3))


@contextlib.contextmanager
def robot_errors(what: str, host: str) -> Iterator[None]:
    """Turn any non-magsticker exception inside the block into a :class:`RobotError`."""
    try:
        yield
    except MagstickerError:
        raise
    except Exception as e:
        raise RobotError(f"{what} on {host}: {type(e).__name__}: {e}") from e


class PoseRing:
    """Fixed-size ring of measured poses with timestamps, safe across threads."""

    def __init__(self, capacity: int):
        """Room for ``capacity`` poses; the oldest are overwritten."""
        self._t = np.zeros(capacity)
        self._p = np.zeros((capacity, 3))
        self._r = np.zeros((capacity, 3, 3))
        self._n = 0  # samples written in total
        self._cond = threading.Condition()

    def __len__(self) -> int:
        return min(self._n, len(self._t))

    def append(self, t: float, pose: Pose) -> None:
        with self._cond:
            i = self._n % len(self._t)
            self._t[i], self._p[i], self._r[i] = t, pose.position, pose.rotation
            self._n += 1
            self._cond.notify_all()

    def latest(self) -> tuple[float, Pose] | None:
        """The newest ``(stamp_s, pose)``, None before the first."""
        with self._cond:
            if self._n == 0:
                return None
            i = (self._n - 1) % len(self._t)
            return float(self._t[i]), Pose(self._p[i].copy(), self._r[i].copy())

    def wait_newer(self, t: float, timeout: float) -> tuple[float, Pose] | None:
        """The first sample stamped after ``t`` (s), waiting up to ``timeout`` s."""
        with self._cond:
            self._cond.wait_for(lambda: self._n and self._t[(self._n - 1) % len(self._t)] > t,
                                timeout)
        last = self.latest()
        return last if last is not None and last[0] > t else None

    def trace(self, t0: float, t1: float) -> PoseTrace:
        """Samples in ``[t0, t1]`` s plus the last one at or before ``t0``."""
        with self._cond:
            n, cap = self._n, len(self._t)
            order = (np.arange(max(0, n - cap), n)) % cap
            t, p, r = self._t[order].copy(), self._p[order].copy(), self._r[order].copy()
        first = max(int(np.searchsorted(t, t0, side="right")) - 1, 0)
        last = int(np.searchsorted(t, t1, side="right"))
        sel = slice(first, max(last, first + 1))
        return PoseTrace(t[sel], p[sel], r[sel])


class PoseStreamer:
    """Background thread that reads the pad pose and stamps it with ``time.monotonic()``.

    ``read()`` returns ``(robot_time_s, pose)``; a sample is stored only when the
    robot's own time has advanced, so a repeated state is not counted twice. An
    exception in the thread ends it and is re-raised by :meth:`check`.
    """

    def __init__(self, read: Callable[[], tuple[float, Pose]], period: float, history: float,
                 name: str):
        self.ring = PoseRing(max(int(history / period), 16))
        self.period = period
        self._read = read
        self._stop = threading.Event()
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        last = None
        try:
            while not self._stop.is_set():
                robot_t, pose = self._read()
                stamp = time.monotonic()
                if robot_t != last:
                    self.ring.append(stamp, pose)
                    last = robot_t
                self._stop.wait(self.period)
        except BaseException as e:
            self.error = e
        with self.ring._cond:
            self.ring._cond.notify_all()

    def check(self, where: str) -> None:
        if self.error is not None:
            raise RobotError(f"pose stream of {where} failed: {type(self.error).__name__}: "
                             f"{self.error}") from self.error
        if not self._thread.is_alive() and not self._stop.is_set():
            raise RobotError(f"pose stream of {where} is not running")

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(2.0)


class StreamedPoseArm(Arm):
    """An `Arm` whose measured poses come from a background `PoseStreamer`.

    Subclasses set ``self._streamer`` (None while disconnected), ``self.host``, ``_arm_name``
    (for messages) and implement ``_require()`` (raise if not connected, return the robot handle).
    """

    #: s a pose stream may be silent before pose() is an error (a real arm streams at 1 kHz)
    pose_timeout: float = 0.2

    _arm_name = "the Franka arm"
    host: str
    _streamer: PoseStreamer | None
    #: the state of the arm when a motion failed inside it; None while no fault stands
    fault: ArmState | None = None

    @abc.abstractmethod
    def _require(self) -> Any:
        """The robot handle; :class:`RobotError` if not connected or the pose stream failed."""

    def _reported(self) -> tuple[str, tuple[str, ...]]:
        """The robot's own mode and active error names (default: unknown, none)."""
        return "unknown", ()

    def _state_now(self) -> ArmState:
        """The last streamed pose with the robot's mode and errors; reading them may fail
        (the connection lost): then "unknown"."""
        got = None if self._streamer is None else self._streamer.ring.latest()
        try:
            mode, errors = self._reported()
        except Exception:  # the robot cannot say: the state is what the stream last saw
            mode, errors = "unknown", ()
        return ArmState(None if got is None else got[1], float("nan") if got is None else got[0], mode, errors)

    @contextlib.contextmanager
    def motion_errors(self, what: str) -> Iterator[None]:
        """Turn an error of the robot inside the block into :class:`ArmFault` with the arm's
        state, and remember the fault (see :meth:`refuse_if_faulted`)."""
        try:
            yield
        except MagstickerError:
            raise
        except Exception as e:
            self.fault = state = self._state_now()
            said = " ".join(str(e).split())  # libfranka appends state lines: one line here
            raise ArmFault(f"{what} on {self.host}: {type(e).__name__}: {said}; {state.describe()}; no "
                           "further motion until recover()", state) from e

    def move_to(self, position, speed: float | None = None, rotation=None) -> None:
        """:meth:`Arm.move_to`, refused first (before reading the pose) while a fault stands."""
        self.refuse_if_faulted()
        super().move_to(position, speed, rotation)

    def refuse_if_faulted(self) -> None:
        """:class:`ArmFault` if a motion failed inside the arm and was not recovered from."""
        if self.fault is not None:
            raise ArmFault(f"{self._arm_name} at {self.host} stopped itself during an earlier motion "
                           f"({self.fault.describe()}); no motion until recover() clears it", self.fault)

    def _stream(self) -> PoseStreamer:
        """The running pose stream; :class:`RobotError` if not connected."""
        self._require()
        if self._streamer is None:
            raise RobotError(f"{self._arm_name} at {self.host} is not connected; call connect()")
        return self._streamer

    def now(self) -> float:
        return time.monotonic()

    def pose(self) -> Pose:
        """The first pad pose measured after this call (waits about one stream period; a
        stream silent for ``pose_timeout`` s is an error)."""
        streamer = self._stream()
        got = streamer.ring.wait_newer(time.monotonic(), self.pose_timeout)
        if got is None:
            streamer.check(self.host)
            raise RobotError(f"no new pose from {self._arm_name} at {self.host} within "
                             f"{self.pose_timeout * 1e3:.0f} ms")
        return got[1]

    def pose_trace(self, t0: float, t1: float) -> PoseTrace:
        streamer = self._stream()
        if len(streamer.ring) == 0:
            raise RobotError(f"no poses recorded yet from {self.host}")
        return streamer.ring.trace(t0, t1)
