"""Unlocking a door with a key (the paper's Section VI.C, Figure 8).

A key with a disc sticker on its bow lies across the table edge, the bow overhanging; a
lock with a ring sticker round its keyway stands on a door facing the robot (+y). From
positions a camera gives (the key's in the table plane, the lock's in the door plane,
whose y is known) the task, on any `Arm`, `Gripper`, `Magnetometer` and `Clock`:

1. :func:`locate_lock`: localizes the ring with the *empty* hand, fingers at the door,
   and keeps the estimate in the robot's frame (the lock does not move);
2. :func:`go_to_key`, :func:`pick`: localizes the disc, grasps the key at 20 N and lifts it;
3. :func:`approach_keyway`, :func:`insert_and_turn`: the blade in front of the stored ring
   centre plus the key-in-hand offset, in 25 mm along -y (compliant: a push that stalls
   on the door is tried again beside it, within the estimate's uncertainty), then a
   180-degree turn.

A localization that is not ok stops the task before any move on it (EstimateError). Why
the ring comes first, with the empty hand, and the methods' numbers: docs/notes/design-tasks.md.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from ..clock import Clock
from ..errors import EstimateError, MagstickerError, UnsafeMotionError
from ..localize.model import ModelConfig, ModelLocalizer
from ..localize.paper import Gauss2D
from ..robots.base import Arm, Gripper, LinearMotion
from ..robots.pose import Pose
from ..sensors.base import Magnetometer, Sample
from ..sensors.geometry import FingertipGeometry
from ..spec.sticker import StickerSpec
from ..units import MM, UT
from .grip import phase_log
from .insertion import insert_with_search, search_offsets

PAD_DOWN = np.diag([1.0, -1.0, -1.0])  #: pad facing down, hand horizontal pointing -y (at the door, off the table edge)
DISC_FACE_Z = 0.0043  #: m, nominal height of the disc's face (bow 2.3 mm + disc 2 mm on the table)
KEY_MID_Z = 0.00215  #: m, nominal middle of the key's thickness at the bow
SCAN_STANDOFF = 0.010  #: m, pad above the face while localizing the disc
TABLE_EDGE_Y = 0.25  #: m, the table's edge the key lies across (the set-up, which vision sees)
EDGE_MARGIN = 0.015  #: m, the disc's localization starts at least this far beyond the edge
BOW_END_Y = TABLE_EDGE_Y + 0.030  #: m, the bow's end (the key's drawing: it overhangs the edge by 30 mm)
HOUSING_REACH = 0.037  #: m, the hand's housing reaches this far behind the pad (+y, the fingers pointing -y)
#: m, the pad's y never goes below this while it localizes the disc: the housing stays 4 mm clear of the bow's end
DISC_SCAN_MIN_Y = BOW_END_Y - HOUSING_REACH + 0.004
APPROACH_BACK = 0.05  #: m, the hand comes down this far beyond the key (+y, off the table) and slides in
GRASP_FORCE = 20.0  #: N, the paper's grasp
LIFT = 0.03  #: m
DISC_METHODS = {"gauss-2d": Gauss2D, "model": ModelLocalizer}
RING_METHODS = ("model", "gauss-2d")
KEY_OFFSET = 4 * MM  #: chip to the blade's mid-plane along the pad normal (chip depth 2 + key and magnet 2, the paper)
#: chip to the blade's tip along the fingers (the key's drawing: disc centre 18 mm past the bow's end, blade 50 mm)
BLADE_REACH = 68 * MM
FINGER_REACH = 9.4 * MM  #: chip (and pad centre) to the fingertip's end along the fingers (the FR3 finger mesh)
LOCK_STANDOFF = 3 * MM  #: fingertips to the ring's face while localizing it with the empty hand
RING_SCAN_DISTANCE = FINGER_REACH + LOCK_STANDOFF  #: chip to the ring's face while localizing it, m
PRE_INSERT = 10 * MM  #: blade tip to the ring face before the insertion
INSERT_DEPTH = 25 * MM  #: how far the blade tip goes past the ring's face (ring 1.5 + door 20 + 3.5 into the plug)
INSERT_SPEED = 0.01  #: m/s
TURN_STEPS = 4  #: the 180-degree turn in this many moves (the pad follows the arc closely)
RING_ROUNDS = 2  #: model localizations of the ring, each started on the last estimate
RING_SCAN_WIDTH = 0.01  #: m, the hand's opening while it localizes the ring
RING_CLOSE_STANDOFF = 0.05  #: m, the ring's passes stay at the start's standoff (no descent toward the door)
RING_SCAN_SPEED = 0.005  #: m/s of the ring's passes
SETTLE = 0.1  #: s the hand is held still at the disc's scan pose before localizing
LIFTED_SETTLE = 0.3  #: s after the lift
INSERT_SETTLE = 0.2  #: s held still before, during and after the insertion and the turn
CHIP_DEPTH_DOWN = np.array([0.0, 0.0, FingertipGeometry().depth])  #: chip minus pad, pad facing down, m

#: the key's disc (R 10, T 2 mm) as its user knows it; its centre is set where vision sees it
KEY_DISC = StickerSpec(name="key", shape="disc", radius=10 * MM, thickness=2 * MM, remanence=4000 * UT,
                       normal=np.array([0.0, 0.0, 1.0]))
#: the lock's ring (ID 16, OD 26, T 1.5 mm) as its user knows it, facing +y
LOCK_RING = StickerSpec(name="lock", shape="ring", inner_radius=8 * MM, outer_radius=13 * MM, thickness=1.5 * MM,
                        remanence=4000 * UT, normal=np.array([0.0, 1.0, 0.0]))
MODEL_RING = ModelConfig(close_standoff=RING_CLOSE_STANDOFF, scan_speed=RING_SCAN_SPEED)  #: the ring's passes


def at(sticker: StickerSpec, center: np.ndarray | list[float]) -> StickerSpec:
    """``sticker`` with its face centre at ``center`` (3,) m."""
    return dataclasses.replace(sticker, center=np.asarray(center, float))


def chip_position(pose: Pose) -> np.ndarray:
    """(3,) m: the chip's centre for the pad at ``pose`` (2 mm inside the pad)."""
    return pose.position + pose.rotation @ FingertipGeometry().chip_in_pad().position


class _AxialAsBz:
    """The magnetometer turned so the ring's axial field reads as Bz, for the paper's gauss-2d.

    The hand points at the door: the ring's axis is the chip's y, in the pad's plane. The
    paper's method fits a Gaussian to the component along the magnet's axis (its Bz, the
    chip facing the magnet); here that is the chip's y. This view rotates the reading by
    90 degrees about the chip's x, (x, y, z) -> (x, -z, y), a proper rotation: Bz' = By.
    """

    def __init__(self, mag: Magnetometer):
        self._mag = mag

    def __getattr__(self, name: str) -> Any:
        return getattr(self._mag, name)

    @staticmethod
    def _turn(s: Sample) -> Sample:
        f = np.asarray(s.field, float)
        return dataclasses.replace(s, field=np.array([f[0], -f[2], f[1]]))

    def read(self, timeout: float = 1.0) -> Sample:
        return self._turn(self._mag.read(timeout))

    def read_available(self) -> list[Sample]:
        return [self._turn(s) for s in self._mag.read_available()]


# ---------------------------------------------------------------------------- the lock's ring
def ring_scan_pose(center: np.ndarray) -> Pose:
    """Pad pose, fingers at the door: the chip on the ring's axis through ``center`` (3,) m
    (the ring's face centre), ``RING_SCAN_DISTANCE`` in front of the face."""
    chip = np.asarray(center, float) + np.array([0.0, RING_SCAN_DISTANCE, 0.0])
    return Pose(chip - CHIP_DEPTH_DOWN, PAD_DOWN)


@dataclass(frozen=True)
class RingEstimate:
    """The lock ring's face centre (3,) m in the robot's frame, and its (3, 3) covariance,
    m^2 (None when the method reports none)."""

    center: np.ndarray
    covariance: np.ndarray | None


def locate_lock(arm: Arm, mag: Magnetometer, seen: np.ndarray, method: str,
                ring: StickerSpec = LOCK_RING) -> np.ndarray:
    """The face centre (3,) m of :func:`locate_ring` (same arguments)."""
    return locate_ring(arm, mag, seen, method, ring).center


def locate_ring(arm: Arm, mag: Magnetometer, seen: np.ndarray, method: str,
                ring: StickerSpec = LOCK_RING) -> RingEstimate:
    """Localize the lock's ``ring`` with the empty hand at :func:`ring_scan_pose` of its
    vision position ``seen`` (3,) m (face centre; its y, the door's plane, is known), with
    ``method`` in ``RING_METHODS``. Returns its estimate in the robot's frame. Raises
    EstimateError when the localization is not ok (no move is made on it)."""
    if method not in RING_METHODS:
        raise MagstickerError(f"key: unknown ring method {method!r}; allowed: {', '.join(RING_METHODS)}")
    phase_log.info("localizing the lock's ring (%s)", method)
    start = np.asarray(seen, float)
    cov = None
    for k in range(RING_ROUNDS if method == "model" else 1):
        if k > 0:  # start the next round on the (trusted) estimate, at the same standoff
            arm.move(LinearMotion(ring_scan_pose(start), 0.02))
        sticker = at(ring, start)
        if method == "model":
            loc = ModelLocalizer(MODEL_RING).localize(arm, mag, sticker)
        else:
            loc = Gauss2D().localize(arm, _AxialAsBz(mag), sticker)
        if not loc.ok:
            raise EstimateError(loc.status, f"lock's ring ({method}, round {k + 1}): {loc.reason}")
        centre = chip_position(arm.pose()) if method == "gauss-2d" else np.asarray(loc.center, float)
        start = np.array([centre[0], seen[1], centre[2]])  # the door's plane is known
        cov = None if loc.covariance is None else np.asarray(loc.covariance, float)
    return RingEstimate(start, cov)


# ---------------------------------------------------------------------------- the key's disc
class _KeepBeyond:
    """The arm, refusing (UnsafeMotionError, before any motion) a move whose pad target
    lies below ``min_y`` m: the region the disc's localization may use (a half-space, so
    straight moves between allowed targets stay in it). Everything else passes through."""

    def __init__(self, arm: Arm, min_y: float):
        self._arm, self._min_y = arm, float(min_y)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._arm, name)

    def move(self, motion: LinearMotion, asynchronous: bool = False) -> None:
        y = float(motion.target.position[1])
        if y < self._min_y - 1e-9:
            phase_log.info("a move of the disc's localization to y = %.1f mm refused (the key's bow)", y / MM)
            raise UnsafeMotionError(f"key: a move of the pad to y = {y / MM:.1f} mm would bring the hand's housing "
                                    f"onto the key's bow (the disc's passes stay at y >= {self._min_y / MM:.1f} mm)")
        self._arm.move(motion, asynchronous)

    def move_to(self, position: ArrayLike, speed: float | None = None, rotation: ArrayLike | None = None) -> None:
        cur = self._arm.pose()
        target = Pose(np.asarray(position, float), cur.rotation if rotation is None else np.asarray(rotation, float))
        self.move(LinearMotion(target, self._arm.default_speed if speed is None else speed))


def disc_scan_start(seen: np.ndarray) -> np.ndarray:
    """Where the disc's localization starts: the vision position ``seen`` (3,) m, but at
    least ``EDGE_MARGIN`` beyond the table's edge (the bow overhangs it: that is the set-up;
    the hand's housing pushes the bow if a pass comes nearer the edge)."""
    out = np.asarray(seen, float).copy()
    out[1] = max(out[1], TABLE_EDGE_Y + EDGE_MARGIN)
    return out


def disc_scan_pose(seen: np.ndarray) -> Pose:
    """The pad ``SCAN_STANDOFF`` above the disc's face at the vision position ``seen`` (3,) m."""
    return Pose(np.array([seen[0], seen[1], DISC_FACE_Z + SCAN_STANDOFF]), PAD_DOWN)


def go_to_key(arm: Arm, gripper: Gripper, seen: np.ndarray) -> None:
    """From anywhere in front of the door to :func:`disc_scan_pose` of ``seen`` (3,) m: back
    off the door, come down beyond the table edge (the open hand's lower finger passes
    below the table top there), slide in under the bow."""
    phase_log.info("going to the key")
    here = arm.pose().position
    arm.move(LinearMotion(Pose(here + [0, 0.06, 0], PAD_DOWN), 0.05))
    scan = disc_scan_pose(seen).position
    above = scan + [0, APPROACH_BACK, 0.10]
    _segments(arm, above, 0.05)
    gripper.move(0.08, 0.1)  # the pad rises with the finger as the hand opens
    _segments(arm, scan + [0, APPROACH_BACK, 0], 0.05)
    arm.move(LinearMotion(Pose(scan, PAD_DOWN), 0.03))


def _segments(arm: Arm, target: np.ndarray | list[float], speed: float, step: float = 0.1) -> None:
    """Pad down, to ``target`` (3,) m at ``speed`` m/s in straight moves of at most ``step`` m."""
    start = arm.pose().position
    d = np.asarray(target, float) - start
    n = max(int(np.ceil(np.linalg.norm(d) / step)), 1)
    for k in range(1, n + 1):
        arm.move(LinearMotion(Pose(start + d * k / n, PAD_DOWN), speed))


@dataclass(frozen=True)
class KeyGrasp:
    """How the key was picked: the chip's (x, y) at the grasp, m; whether the gripper
    reports it held; its opening, m; and the time of the grasp, s."""

    chip_xy: np.ndarray
    held: bool
    width: float
    t: float


def pick(arm: Arm, gripper: Gripper, mag: Magnetometer, clock: Clock, seen: np.ndarray, method: str | None,
         disc: StickerSpec = KEY_DISC) -> KeyGrasp:
    """From :func:`disc_scan_pose` of ``seen`` (3,) m, localize the ``disc`` with ``method``
    (a key of ``DISC_METHODS``; None: vision alone), go over its estimated centre (model),
    grasp at ``GRASP_FORCE`` and lift ``LIFT``. The localization's passes keep the pad at
    y >= ``DISC_SCAN_MIN_Y`` (a pass planned nearer the table is refused; the method then
    crosses at its start). Raises EstimateError when the localization is not ok, or when it
    could only go on nearer the table."""
    phase_log.info("localizing the key's disc and picking the key (%s)", method or "vision alone")
    clock.sleep(SETTLE)
    if method is not None:
        try:
            loc = DISC_METHODS[method]().localize(cast(Arm, _KeepBeyond(arm, DISC_SCAN_MIN_Y)), mag,
                                                  at(disc, [seen[0], seen[1], DISC_FACE_Z]))
        except UnsafeMotionError as e:
            raise EstimateError("failed", f"key's disc ({method}): {e}") from e
        if not loc.ok:
            raise EstimateError(loc.status, f"key's disc ({method}): {loc.reason}")
        if method == "model":  # go over the estimated centre (trusted: the fit is ok)
            c = np.asarray(loc.center, float)
            arm.move(LinearMotion(Pose(np.array([c[0], c[1], arm.pose().position[2]]), PAD_DOWN), 0.02))
    here = arm.pose().position
    chip_xy = chip_position(arm.pose())[:2]
    # centre the hand on the key's thickness, then close on it at 20 N
    arm.move(LinearMotion(Pose(np.array([here[0], here[1], KEY_MID_Z + gripper.width() / 2]), PAD_DOWN), 0.02))
    held = gripper.grasp(0.005, 0.02, GRASP_FORCE)
    grasp_t = arm.now()
    arm.move(LinearMotion(arm.pose().translated([0, 0, LIFT]), 0.02))
    clock.sleep(LIFTED_SETTLE)
    return KeyGrasp(chip_xy, bool(held), gripper.width(), grasp_t)


# ---------------------------------------------------------------------------- insert and turn
def insertion_pad_pose(center: np.ndarray, tip_gap: float) -> Pose:
    """Pad pose (pad down, fingers -y) that puts the blade's tip ``tip_gap`` m in front of
    the ring face at ``center`` (3,) m, the chip ``KEY_OFFSET`` above the keyway's axis."""
    chip = np.asarray(center, float) + np.array([0.0, BLADE_REACH + tip_gap, KEY_OFFSET])
    return Pose(chip - CHIP_DEPTH_DOWN, PAD_DOWN)


def approach_keyway(arm: Arm, clock: Clock, center: np.ndarray) -> None:
    """Carry the held key to ``PRE_INSERT`` in front of the ring centre ``center`` (3,) m
    (face centre, estimated or seen) plus the key-in-hand offset, and hold still there."""
    phase_log.info("carrying the key to the keyway")
    here = arm.pose().position
    pre = insertion_pad_pose(center, PRE_INSERT)
    _segments(arm, [here[0], here[1], pre.position[2]], 0.05)
    _segments(arm, pre.position + [0, 0.03, 0], 0.05)
    arm.move(LinearMotion(pre, 0.02))
    clock.sleep(INSERT_SETTLE)


@dataclass(frozen=True)
class Insertion:
    """The insertion and turn: how far the key turned, rad; why the turn broke off ("" if
    it did not); when the insertion and the turn started, s; how many insertion offsets
    were tried."""

    turned: float
    turn_error: str
    t_insert: float
    t_turn: float
    tries: int = 1


def insert_and_turn(arm: Arm, clock: Clock, center: np.ndarray, mag: Magnetometer | None = None,
                    covariance: np.ndarray | None = None) -> Insertion:
    """From :func:`approach_keyway`, insert ``INSERT_DEPTH`` past the ring face along -y (the
    door's normal) and turn the key 180 degrees about the keyway's axis through ``center``
    (3,) m in ``TURN_STEPS`` moves. With ``mag`` the insertion is compliant: a push that
    stalls on the door is backed out and tried again beside it, over a search sized by the
    ring's (3, 3) ``covariance`` m^2 (`insertion.insert_with_search`); the turn is about the
    centre that went in; when none went in the key stays in front of the door, unturned
    (reported). A move the arm refuses ends the turn (reported)."""
    phase_log.info("inserting and turning the key")
    t_insert = arm.now()
    tries, slide = 1, 0.0
    if mag is None:
        arm.move(LinearMotion(insertion_pad_pose(center, -INSERT_DEPTH), INSERT_SPEED))
        clock.sleep(INSERT_SETTLE)
    else:
        got = insert_with_search(arm, mag, clock, insertion_pad_pose, center, search_offsets(covariance),
                                 PRE_INSERT, INSERT_DEPTH, INSERT_SPEED, INSERT_SETTLE,
                                 surface=-LOCK_RING.thickness)  # the door, behind the ring
        center, tries, slide = np.asarray(center, float) + got.offset, got.tries, got.slide
        if not got.entered:  # backed out in front of the door: no turn
            return Insertion(0.0, f"the key met the door at all {got.tries} offsets tried", t_insert, arm.now(),
                             tries)
    p0 = insertion_pad_pose(center, -INSERT_DEPTH - slide)
    t_turn = arm.now()
    turned, error = 0.0, ""
    try:  # anticlockwise as the robot sees it (+y)
        for k in range(1, TURN_STEPS + 1):
            a = np.pi * k / TURN_STEPS
            r = _about_y(a)
            p = center + r @ (p0.position - center)
            p[1] = p0.position[1]
            arm.move(LinearMotion(Pose(p, r @ PAD_DOWN), 0.01))
            turned = a
    except MagstickerError as e:
        error = str(e)
    clock.sleep(INSERT_SETTLE)
    return Insertion(turned, error, t_insert, t_turn, tries)


def _about_y(a: float) -> np.ndarray:
    """Rotation by ``a`` rad about world +y (the keyway's axis, out of the door): the way
    the lock's plug turns, and the way this arm can roll its hand from the insertion pose
    (its last joint has about 45 degrees left the other way)."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
