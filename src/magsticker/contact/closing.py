"""The closings a minimum-contact grasp is made of, on the `Gripper` and `Magnetometer` only.

A :class:`Closing` holds one closing's devices, detector, limits and trace. The fingers
close continuously (:func:`close_continuous`) or in steps (:func:`close_stepped`) until the
detector declares contact, the sticker shows no signal on the approach, or the fingers reach
the closing's end; each returns how it :class:`Ended`. :func:`close_until_rise` closes on
until Bz has risen by a given amount. A saturated or non-finite sample stops the fingers and
raises :class:`~magsticker.errors.SaturationError`; a sensor that stalls or fails stops them
and raises its :class:`~magsticker.errors.SensorError`. :class:`Lead` is the arm's part of a
closing led by the sensing finger. Why: docs/notes/design-contact.md.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError, MagstickerError, RobotError, SaturationError, SensorError
from ..robots.base import Arm, ArmFault, Gripper, LinearMotion
from ..robots.pose import Pose
from ..sensors.base import Magnetometer, Sample
from .detectors import ContactEvent, Detector, StepGradientDetector
from .rules import Channel

#: s without a sample (or 5 sample periods, if longer) that is a stalled sensor while the
#: fingers close: they close at most ``speed * STALL_TIMEOUT`` past the last sample
STALL_TIMEOUT = 0.5
#: m: a stepped closing's fingers stand still once the width changes less than this between two samples
SETTLED_WIDTH = 5e-6


class Stop(enum.Enum):
    """Why a minimum-contact closing ended."""

    CONTACT = "contact"  #: the detector declared contact (kink, slope, step, threshold)
    PINCH = "pinch"  #: pinch: first contact, the pinch, then the grip's rise in Bz
    SOFT_SQUEEZE = "soft_squeeze"  #: pinch: a near-zero gradient after first contact (a soft object)
    NO_STICKER = "no_sticker"  #: no rise of Bz on the approach: the hand's force grasp instead
    NO_CONTACT = "no_contact"  #: no contact down to the closing's end: the force grasp instead
    NO_PINCH = "no_pinch"  #: pinch: first contact but no pinch: the force grasp instead

    @property
    def fell_back(self) -> bool:
        """True if the closing found no contact and the hand's force grasp is used."""
        return self in (Stop.NO_STICKER, Stop.NO_CONTACT, Stop.NO_PINCH)


@dataclass(frozen=True)
class Ended:
    """How one closing ended. Widths m.

    Attributes:
        stop: why.
        event: the event that stopped the fingers (None when falling back).
        reason: why it fell back, in words ("" otherwise).
        first_contact_width: pinch only: where the first slope change was placed (NaN: none).
        pinch_width: pinch only: where the pinch was placed (NaN: none).
        grip_force: pinch with a newton stop only: the grip estimated at the stop, N (NaN: none).
    """

    stop: Stop
    event: ContactEvent | None = None
    reason: str = ""
    first_contact_width: float = float("nan")
    pinch_width: float = float("nan")
    grip_force: float = float("nan")


class ClosingTrace:
    """Every sample of a closing: gripper width m, Bz T, time s, appended in order.

    ``w``, ``s`` and ``t`` are read-only array views of the samples so far (a closing
    reads its recent window at every test: no copy of the whole history)."""

    def __init__(self) -> None:
        self._data = np.empty((3, 1024))
        self._n = 0

    def add(self, w: float, s: float, t: float) -> None:
        if self._n == self._data.shape[1]:
            self._data = np.concatenate([self._data, np.empty_like(self._data)], axis=1)
        self._data[:, self._n] = (w, s, t)
        self._n += 1

    def _view(self, row: int) -> np.ndarray:
        v = self._data[row, : self._n]
        v.flags.writeable = False
        return v

    @property
    def w(self) -> np.ndarray:
        return self._view(0)

    @property
    def s(self) -> np.ndarray:
        return self._view(1)

    @property
    def t(self) -> np.ndarray:
        return self._view(2)

    def __len__(self) -> int:
        return self._n

    def rise(self, n: int = 10) -> float:
        """Mean of the last n signals minus the mean of the first n, T."""
        if self._n < 2 * n:
            return 0.0
        return float(np.mean(self.s[-n:]) - np.mean(self.s[:n]))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(widths m, Bz T, times s) as arrays (copies)."""
        return self.w.copy(), self.s.copy(), self.t.copy()


class Lead:
    """The arm's part of a closing led by the sensing finger: along the sensing pad's outward
    normal at half the closing speed (m/s), for half the closing (``start - stop_at``, m), so
    the bare finger stands still."""

    def __init__(self, arm: Arm, start: float, stop_at: float, speed: float):
        self.arm, self.travel, self.speed = arm, 0.5 * (start - stop_at), 0.5 * speed
        self.moving = False

    def begin(self) -> None:
        p = self.arm.pose()
        target = Pose(p.position + p.rotation[:, 2] * self.travel, p.rotation)
        self.arm.move(LinearMotion(target, self.speed), asynchronous=True)
        self.moving = True

    def stop(self) -> None:
        if self.moving:
            self.moving = False
            self.arm.stop()
            self.arm.wait()

    def check(self) -> None:
        """Raise the arm's error if its motion failed (a reflex: the backend raises it when
        asked whether the arm still moves)."""
        if self.moving:
            _ = self.arm.is_moving


class TravelEnd:
    """Whether the fingers reached the closing's end (``stop_at`` m) or stood still (within
    0.1 um) for more than 20 samples: something blocks them."""

    def __init__(self, stop_at: float):
        self.stop_at, self.still = stop_at, 0
        self.last: float | None = None

    def reached(self, w: float) -> bool:
        self.still = self.still + 1 if self.last is not None and abs(w - self.last) < 1e-7 else 0
        self.last = w
        return w <= self.stop_at + 1e-6 or self.still > 20


@dataclass
class Closing:
    """One closing: the devices, the detector, and its limits.

    Attributes:
        gripper, mag: the hand and the fingertip magnetometer.
        detector: a fresh detector (reset).
        stop_at: the fingers never close past this opening, m.
        speed: closing speed, m/s of width.
        presence_at: by this opening, m, Bz must have risen ``presence_rise`` T, or the
            sticker is missing.
        leader: the arm's part of a led closing (None: the hand stands still).
        trace: every sample read.
        stale: samples a stepped closing passed over (measured before the fingers stopped).
    """

    gripper: Gripper
    mag: Magnetometer
    detector: Detector
    stop_at: float
    speed: float
    presence_at: float
    presence_rise: float
    leader: Lead | None = None
    trace: ClosingTrace = field(default_factory=ClosingTrace)
    channel: Channel = field(default_factory=Channel.bz)
    stale: int = 0

    def halt(self) -> None:
        """Stop the fingers (and the arm leading them) where they are."""
        self.gripper.stop()
        if self.leader is not None:
            self.leader.stop()

    def read(self) -> tuple[Sample, float]:
        """One sample and the gripper width read after it, m; both added to the trace. A sensor
        that fails or stalls (no sample within STALL_TIMEOUT s) stops the fingers and raises it."""
        try:
            s = self.mag.read(timeout=max(STALL_TIMEOUT, 5.0 / self.mag.rate_hz))
            if self.leader is not None:
                self.leader.check()
        except (SensorError, RobotError) as e:
            self.gripper.stop()
            w = self.gripper.width()
            raise self._stopped(e, w) from e
        w = self.gripper.width()
        if s.saturated or not np.all(np.isfinite(s.field)):
            self.halt()
            raise SaturationError(f"the fingertip sensor saturated at gripper width {w * 1e3:.2f} mm "
                                  f"(t = {s.t:.3f} s): a saturated reading is not the field, so no "
                                  "contact can be judged; the fingers were stopped")
        self.trace.add(w, self.channel(s.field), s.t)
        return s, w

    def _stopped(self, e: SensorError | RobotError, w: float) -> MagstickerError:
        """``e`` again, saying where the fingers were stopped (``w`` m); the arm leading them
        is stopped too, unless it failed itself."""
        if self.leader is not None and isinstance(e, SensorError):
            self.leader.stop()
        elif self.leader is not None:
            self.leader.moving = False  # its motion failed: nothing left to stop
        where = f"the fingers were stopped at {w * 1e3:.2f} mm, no contact was judged"
        if isinstance(e, ArmFault):
            return ArmFault(f"the arm leading the closing failed ({e}); {where}", e.state)
        return type(e)(f"the {'fingertip sensor' if isinstance(e, SensorError) else 'arm'} failed while "
                       f"the fingers closed ({e}); {where}")

    def no_sticker(self) -> Ended:
        return Ended(Stop.NO_STICKER, reason=(
            f"no sticker signal: Bz rose {self.trace.rise() * 1e6:.1f} uT (< "
            f"{self.presence_rise * 1e6:.0f} uT) on the approach; used the force grasp instead"))


def close_continuous(c: Closing, stop: bool = True, detector: Detector | None = None) -> Ended:
    """Close at ``c.speed`` (the arm leading, if ``c.leader``) until the first event of
    ``detector`` (None: ``c.detector``; either freshly reset); ``stop``: stop the fingers there
    (else they go on closing)."""
    det = c.detector if detector is None else detector
    if c.leader is not None:
        c.leader.begin()
    c.gripper.move_async(c.stop_at, c.speed)
    checked = False
    travel_end = TravelEnd(c.stop_at)
    while True:
        s, w = c.read()
        if not checked and w <= c.presence_at:
            checked = True
            if c.trace.rise() < c.presence_rise:
                c.gripper.stop()
                return c.no_sticker()
        ev = det.update(w, s.field, s.t)
        if ev is not None:
            if c.leader is not None:
                c.leader.stop()
            if stop:
                c.gripper.stop()
            return Ended(Stop.CONTACT, ev)
        if travel_end.reached(w):
            c.gripper.stop()
            return Ended(Stop.NO_CONTACT,
                         reason=f"no contact detected down to {w * 1e3:.2f} mm; used the force grasp instead")


def close_stepped(c: Closing, start: float, step: float, per_step: int, latency: float = 0.0) -> Ended:
    """Close from ``start`` m in steps of ``step`` m of width, reading ``per_step`` samples
    measured once the fingers stand at each (the paper's protocol; ``c.detector`` the step
    rule). A sample measured before the fingers stopped is passed over and counted in
    ``c.stale``: one still on its way when the move ended (``latency`` s believed where the
    sensor gives no measured time), or read while the width still changed by more than
    `SETTLED_WIDTH` from the sample before (a hand that reports a move done early)."""
    det = c.detector
    if not isinstance(det, StepGradientDetector):
        raise ConfigError(f"a stepped closing needs the step detector; got {type(det).__name__}")
    for target in np.arange(start, c.stop_at - 1e-9, -step):
        c.gripper.move(float(target))
        still, last = c.mag.now(), c.gripper.width()
        c.mag.clear()
        taken = 0
        while taken < int(per_step):
            s, w = c.read()
            measured = s.t_measured if np.isfinite(s.t_measured) else s.t - latency
            settled = taken > 0 or abs(w - last) <= SETTLED_WIDTH
            last = w
            if measured < still or not settled:
                c.stale += 1
                continue
            taken += 1
            ev = det.update(w, s.field, s.t)
            if ev is not None:
                return Ended(Stop.CONTACT, ev)
        ev = det.end_step()
        if ev is not None:
            return Ended(Stop.CONTACT, ev)
        if target <= c.presence_at and c.trace.rise() < c.presence_rise:
            return c.no_sticker()
    return Ended(Stop.NO_CONTACT,
                 reason=f"no contact detected down to {c.stop_at * 1e3:.2f} mm; used the force grasp instead")


def settled_width(gripper: Gripper, mag: Magnetometer, limit: int = 500) -> float:
    """The hand's opening once it stands still, m: read until it changes by at most
    `SETTLED_WIDTH` from one fingertip sample to the next (a hand that reports a move or a
    grasp done early), at most ``limit`` samples."""
    last = gripper.width()
    for _ in range(int(limit)):
        mag.read(timeout=max(STALL_TIMEOUT, 5.0 / mag.rate_hz))
        w = gripper.width()
        if abs(w - last) <= SETTLED_WIDTH:
            return w
        last = w
    return last


def close_until_rise(c: Closing, ref: float, rise: float, n: int) -> None:
    """Read on while the fingers close until the mean Bz of the last ``n`` samples is ``rise``
    T above ``ref`` T (or the closing's end, or until something blocks them), then stop them."""
    end = TravelEnd(c.stop_at)
    while True:
        _, w = c.read()
        if np.mean(c.trace.s[-n:]) - ref >= rise or end.reached(w):
            c.gripper.stop()
            return


def hold(c: Closing, rise: float, n: int = 10) -> None:
    """After contact, close on until Bz has risen ``rise`` T more (mean of ``n`` samples)."""
    ref = float(np.mean(c.trace.s[-n:]))
    c.gripper.move_async(c.stop_at, c.speed)
    close_until_rise(c, ref, rise, n)
