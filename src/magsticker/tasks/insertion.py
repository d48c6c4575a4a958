"""A compliant peg-in-hole insertion with a small search (the key task's keyway).

:func:`insert_with_search` pushes the held peg along -y (the door's normal) at low speed
and watches the fingertip: a peg that meets the door beside the hole slides in the grasp,
and the magnet on it moves over the chip (the field changes by ``CONTACT_CHANGE``); or
the pad stalls (no progress for ``STALL_TIME``). The push is stopped at once, backed out to
the pre-insertion gap and tried again at the next offset of :func:`search_offsets`, a grid
in the door's plane (x, z) whose extent follows the estimate's covariance (at least
``MIN_REACH``) and whose pitch is the hole's clearance. A field change counts only once the
peg's tip is within ``ARM_GAP`` of the surface (nothing is there to touch before); a push
that ends within ``REACHED_TOL`` of its target went in, whatever stopped it (a door contact
stops it at least a peg's depth short). The arm never pushes on the door for longer than a
stall takes to see; the centre that went in is the one the turn uses.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..clock import Clock
from ..errors import SensorError
from ..robots.base import Arm, LinearMotion
from ..robots.pose import Pose
from ..sensors.base import Magnetometer
from ..units import MM
from .grip import phase_log

CLEARANCE = 0.5 * MM  #: the keyway's clearance per side: the search's pitch
MIN_REACH = 1.0 * MM  #: the search reaches at least this far from the estimate, each way
SIGMAS = 3.0  #: ... and this many of the estimate's sds
MAX_TRIES = 9  #: offsets tried at most
STALL_TIME = 0.3  #: s without progress that means the peg has met the door
STALL_PROGRESS = 0.5 * MM  #: less progress than this over ``STALL_TIME`` is a stall
CONTACT_CHANGE = 12e-6  #: T: the held magnet moved over the chip (noise about 3 uT a sample, 1.3 on a mean of 5)
MEAN_OF = 5  #: samples averaged for the contact test
SEARCH_SLOWDOWN = 0.5  #: the pushes after a contact run at this fraction of the speed (less slide per contact)
MAX_SLIDE = 10 * MM  #: the compensation for the peg's slide in the grasp is capped at this
REACHED_TOL = 2.0 * MM  #: the push ended within this of its target along y: the peg went in
#: the field test arms once the tip is this near the surface it may meet (the door's depth is known to 1.6 mm)
ARM_GAP = 3.0 * MM
PadAt = Callable[[np.ndarray, float], Pose]  #: ``pad_at(center (3,) m, tip_gap m)``: the pad's pose


def search_offsets(covariance: np.ndarray | None, pitch: float = CLEARANCE,
                   max_tries: int = MAX_TRIES) -> list[np.ndarray]:
    """Offsets (3,) m in the door's plane (x, z; y = 0) to try, nearest first: a grid of
    ``pitch`` m within ``max(SIGMAS sd, MIN_REACH)`` of the estimate on each axis, from its
    (3, 3) ``covariance`` m^2 (None: ``MIN_REACH``), scaled by the sds (the likelier first)."""
    sd = np.full(3, MIN_REACH / SIGMAS) if covariance is None else np.sqrt(np.clip(np.diag(covariance), 0, None))
    reach = np.maximum(SIGMAS * sd, MIN_REACH)
    nx, nz = (int(np.floor(reach[i] / pitch + 1e-9)) for i in (0, 2))
    grid = [np.array([i * pitch, 0.0, k * pitch]) for i in range(-nx, nx + 1) for k in range(-nz, nz + 1)]
    scale = np.maximum(sd, 1e-6)
    grid.sort(key=lambda o: float(np.sum((o / scale)[[0, 2]] ** 2)))
    return grid[:max_tries]


@dataclass(frozen=True)
class InsertResult:
    """How the insertion went: whether the peg went in, the offset (3,) m from the
    estimate it went in at (the last one tried if not), how many offsets were tried, and
    how much further than the commanded depth the pad went to make up the peg's slide, m."""

    entered: bool
    offset: np.ndarray
    tries: int
    slide: float = 0.0


def insert_with_search(arm: Arm, mag: Magnetometer, clock: Clock, pad_at: PadAt, center: np.ndarray,
                       offsets: list[np.ndarray], pre: float, depth: float, speed: float,
                       settle: float, surface: float = 0.0) -> InsertResult:
    """From the pre-insertion pose of ``center`` (3,) m (``pad_at(center, pre)``), push to
    ``pad_at(c, -depth)`` at ``speed`` m/s for ``c = center + offset``, each of ``offsets``
    in turn, until one goes in; between tries back out to ``pad_at(c, pre)`` and move to the
    next one's. ``settle`` s held still after each push; ``mag`` is the fingertip over the
    held peg's magnet; ``surface`` m is the tip gap at which the peg meets the surface round
    the hole (negative: behind ``center``'s face, e.g. a ring in front of the door)."""
    offset = np.zeros(3)
    contacts: list[float] = []  # how far past the surface the pad was at each contact: the peg's slide so far, m
    for k, offset in enumerate(offsets):
        c = np.asarray(center, float) + offset
        if k > 0:
            arm.move(LinearMotion(pad_at(c, pre), speed * 2))
            clock.sleep(settle)
        target = pad_at(c, -depth)
        face_y = float(pad_at(c, surface).position[1])  # the pad's y where the tip meets the surface, no slide
        clear = _push(arm, mag, target, speed if k == 0 else speed * SEARCH_SLOWDOWN,
                      armed_y=float(pad_at(c, surface + ARM_GAP).position[1]))
        clock.sleep(settle)
        y = float(arm.pose().position[1])
        phase_log.info("insertion try %d at (%+.2f, %+.2f) mm: %s, %.1f mm from the target", k + 1,
                       offset[0] * 1e3, offset[2] * 1e3, "clear" if clear else "contact",
                       abs(y - target.position[1]) * 1e3)
        if abs(y - target.position[1]) <= REACHED_TOL:
            slide = _make_up_slide(arm, mag, clock, target, contacts, speed * SEARCH_SLOWDOWN, settle)
            return InsertResult(True, offset, k + 1, slide)
        contacts.append(face_y - y)
        arm.move(LinearMotion(pad_at(c, pre), speed * 2))
    return InsertResult(False, offset, len(offsets))


def _make_up_slide(arm: Arm, mag: Magnetometer, clock: Clock, target: Pose, contacts: list[float], speed: float,
                   settle: float) -> float:
    """After an entry that followed contacts, push on by the peg's slide in the grasp: how
    far past the surface (along -y) the pad was at the last contact, m (``contacts``: that
    for each contact; the slide only grows), capped at ``MAX_SLIDE``. Returns that slide, m."""
    if not contacts:
        return 0.0
    slide = min(max(contacts[-1], 0.0), MAX_SLIDE)
    if slide > 0:
        phase_log.info("insertion: on by %.1f mm (the key's slide in the grasp)", slide * 1e3)
        _push(arm, mag, Pose(target.position - [0.0, slide, 0.0], target.rotation), speed)
        clock.sleep(settle)
    return slide


def _push(arm: Arm, mag: Magnetometer, target: Pose, speed: float, armed_y: float | None = None) -> bool:
    """Move to ``target`` at ``speed``; stop when the field moves ``CONTACT_CHANGE`` from its
    value at the start (``MEAN_OF``-sample means) or the pad stalls (``STALL_PROGRESS`` in
    ``STALL_TIME``). With ``armed_y`` m the field test waits until the pad's y is at or
    below it (moving -y), and then starts from the field there. True if it ran to its end
    without either."""
    mag.clear()
    start = np.mean([mag.read().field for _ in range(5)], axis=0)
    arm.move(LinearMotion(target, speed), asynchronous=True)
    history: list[tuple[float, float]] = []
    recent: list[np.ndarray] = []
    clear, armed = True, armed_y is None
    while arm.is_moving:
        with contextlib.suppress(SensorError):  # a missed sample only delays the next check
            recent = [*recent[-(MEAN_OF - 1):], np.asarray(mag.read(timeout=0.2).field, float)]
        t, y = arm.now(), float(arm.pose().position[1])
        history.append((t, y))
        old = [h for h in history if h[0] <= t - STALL_TIME]
        stalled = bool(old) and abs(y - old[-1][1]) < STALL_PROGRESS and t - history[0][0] > 2 * STALL_TIME
        if not armed and armed_y is not None and y <= armed_y and len(recent) == MEAN_OF:
            # the peg may touch from here on: the field test starts from the field here
            # (the held peg can shift in the grasp as the push starts, with nothing touched)
            armed, start = True, np.mean(recent, axis=0)
        moved = float(np.linalg.norm(np.mean(recent, axis=0) - start)) if len(recent) == MEAN_OF else 0.0
        touched = armed and moved > CONTACT_CHANGE
        if stalled or touched:
            arm.stop()
            clear = False
            phase_log.info("insertion: %s %.1f mm short of the target (field moved %.1f uT)",
                           "stalled" if stalled else "touched", abs(y - target.position[1]) * 1e3, moved * 1e6)
            break
    arm.wait()
    return clear
