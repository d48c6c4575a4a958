"""Fingertip calibration: where the chip really sits in the fingertip (issue 8).

Nobody knows exactly where the MLX90393 sits in a 3D-printed fingertip: a few tenths of
a millimetre and a degree or two off (print and solder tolerances). No fit of a single
orientation can tell: a chip offset shifts every estimate the same way. But the offset
turns with the wrist and the sticker does not.

"Hover and turn": localize one sticker (its passes stay in the fit: they pin the sticker's
position, tilt and strength, hence the field and its gradient), then hold the *nominal*
chip at one point near the sticker and turn the pad about that point: 130 to 150 poses,
each tilted 20 to 30 deg from facing the sticker, the tilt's direction stepping round and
the wrist turning about the approach axis a little each pose; 0.1 s of still samples after
each turn, at the chip's quietest settings for its rate (`calibrate.quiet`: at 100 Hz the
noise / sqrt 2; the tilt's sd fell from 0.12 to 0.09 deg over a ring). The nominal chip
never moves, so the sticker model's error there is one constant (fitted); only the true
chip moves, by R_k @ offset. Each pose carries the one
repeatability error of the move that brought it there (sd 0.05 mm per axis), a nuisance
with that prior, and no latency (the arm is still). One fit of everything: the sticker,
the chip's offset and rotation, the ambient field in the base frame (Earth, room) and in
the chip frame (the hand's steel), the chip's gains, the latency (the passes), the field's
error at each hover point, the sticker's turn about its normal (a rectangle), and the arm
offsets of every pass and pose.

Why so, measured: the arm's repeatability, not the sensor's noise, limits it. The offset
along the approach axis is seen through the tilt (the chip moves sideways by sin(tilt) of
it), so about 0.05 mm / (sin(tilt) sqrt(N)) over N poses, and short turns between steeply
tilted poses buy the most poses per second (the wrist turns at 0.5 rad/s). The point must
be off the sticker's axis: on it, field and gradient are symmetric about the axis, and the
chip's sideways shift reads exactly as a scaled field plus a constant in the chip frame,
which the gains and the hand's field take (a Cramer-Rao computation,
`predicted_sd`, gives an sd of about 0.5 mm there). Tilt and point are chosen per sticker
by that computation (`plan_hover`), the standoff by the pad's corner: the tilted pad keeps
0.5 mm above the face. The earlier design (two crossing passes at each of ten orientations,
55 s) reached 0.038 mm on the approach axis; most of its motion was repositioning whose
arm errors the fit then had to discard.

Two points where one cannot do both (a ring): the chip's tilt about its x and y axes is
told from the gains' cross-axis terms by how the field turns in the chip frame. Over a
ring's material the field is nearly along the approach axis, so only the pad's own tilt
turns it (tilt sd 0.15 deg on ring-lock, the same with a flawless ring in the simulation:
not the ring model's error); beyond its rim the field turns outward and the wrist's turn
sweeps it round the chip (0.09 deg), but the gradient there sees the approach axis less.
The plan then splits the spiral between the two (half each, no turn between them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation
from threadpoolctl import threadpool_limits

from ..errors import CalibrationError, SensorError
from ..localize.common import move_in_steps, noise_sd, pooled_noise_sd
from ..localize.model import ModelLocalizer, bin_scan
from ..localize.model.field import StickerFieldModel, tilted_frame
from ..localize.scan import Scan, scan_from_samples
from ..robots.base import Arm
from ..robots.pose import facing_rotation
from ..sensors.base import Magnetometer
from ..sensors.geometry import CHIP_IN_PAD_ROTATION, FingertipGeometry
from ..spec.sticker import StickerSpec
from ..units import DEG, MM, UT
from . import files
from .quiet import quiet_sensor

KIND = "fingertip"
#: the arm's repeatability (a move ends within this of its target), m; per axis sd half of it
ARM_REPEATABILITY = 0.1 * MM
#: global parameters of the fit: sticker 6, chip offset 3 and rotation 3, ambient 6 (base and
#: chip frame), latency 1, gains 6, the field's correction at the hover point 3, the
#: sticker's turn about its normal 1, the passes' own turn of the field 3; then the arm's
#: offsets: 6 per pass (its start and end), 3 per still pose
N_FIT = 32
#: where the passes' own small turn of the field in the chip frame starts (3 values, a
#: rotation vector; a disc's and a ring's only, see `fit`)
PASS_TURN = 29
#: where in the fit's parameters the field's correction at the first hover point starts (3
#: values; the other points' follow the N_FIT globals)
LOCAL_FIELD = 25
#: prior sd of the sticker's turn about its normal (it is placed by hand), rad
SPIN_PRIOR_SD = 5 * DEG
#: time after a move before a still pose's samples count: the MLX90393's conversion plus the
#: USB latency (about 20 ms here), so that no sample was measured while the arm still moved, s
SETTLE = 0.03
#: half-diagonal of the fingertip pad (17 x 17 mm), m, and the clearance its lowest corner
#: keeps above the sticker's face while tilted, m
PAD_CORNER = 12 * MM
CLEARANCE = 0.5 * MM
#: the hover's candidates: tilts (deg) and distances of the hover point from the sticker's
#: axis (in units of its lateral half-size, ``StickerSpec.extent``)
HOVER_TILTS = (20.0, 25.0, 30.0)
HOVER_LATERALS = (0.7, 1.0, 1.2)
#: the nuisances `predicted_sd_legs` can take as known (a diagnosis of what each costs)
KNOWN_NUISANCES = ("gains", "hand", "local")
#: the calibration's targets (issue 8): every offset axis within, every tilt component within
OFFSET_TARGET = 0.05 * MM
TILT_TARGET = 0.3 * DEG
#: the wrist's turning rate (robots/kinematic.py: 0.5 rad/s) and the fixed cost of a move
#: (command to motion, speed ramp), for planning
TURN_RATE = 0.5
MOVE_OVERHEAD = 0.07
#: arm motion the whole calibration may take (the target: under 60 s), s
TIME_BUDGET = 58.0


@dataclass
class FingertipCalibration:
    """The chip's pose in the pad frame, as measured.

    Attributes:
        depth: nominal chip depth below the pad surface, m.
        offset: (3,) chip position correction in pad coordinates, m.
        rotation: (3, 3) chip orientation correction (chip frame).
        offset_sd: (3,) m. tilt_sd: (3,) rad (rotation vector components).
        residual_rms: T. motion_time: s of arm motion the calibration took.
    """

    depth: float
    offset: np.ndarray
    rotation: np.ndarray
    offset_sd: np.ndarray
    tilt_sd: np.ndarray
    residual_rms: float
    motion_time: float = 0.0
    hover_settings: str = ""  #: the chip settings the hover ran at (a description)

    def geometry(self) -> FingertipGeometry:
        return FingertipGeometry(self.depth, np.asarray(self.offset), np.asarray(self.rotation))

    @property
    def tilt(self) -> np.ndarray:
        """(3,) rotation vector of the correction, rad."""
        return Rotation.from_matrix(self.rotation).as_rotvec()

    def save(self, path, force: bool = False):
        payload = {"depth_mm": self.depth / MM, "offset_mm": (self.offset / MM).tolist(),
                   "tilt_rotvec_deg": (self.tilt / DEG).tolist(),
                   "offset_sd_mm": (self.offset_sd / MM).tolist(), "tilt_sd_deg": (self.tilt_sd / DEG).tolist(),
                   "residual_rms_uT": self.residual_rms / UT, "motion_time_s": self.motion_time,
                   "hover_settings": self.hover_settings}
        score = float(np.linalg.norm(self.offset_sd) / MM + np.linalg.norm(self.tilt_sd) / DEG * 0.1)
        return files.save(path, KIND, payload, {"score": score}, force=force)

    @classmethod
    def load(cls, path) -> FingertipCalibration:
        p = files.load(path, KIND)["payload"]
        try:
            depth = float(p["depth_mm"]) * MM
            off = np.array(p["offset_mm"], float) * MM
            rv = np.array(p["tilt_rotvec_deg"], float) * DEG
            osd = np.array(p["offset_sd_mm"], float) * MM
            tsd = np.array(p["tilt_sd_deg"], float) * DEG
        except (KeyError, TypeError, ValueError) as e:
            raise CalibrationError(f"{path}: [payload] is incomplete or malformed ({e})") from None
        if off.shape != (3,) or rv.shape != (3,) or not np.all(np.isfinite(np.r_[off, rv])):
            raise CalibrationError(f"{path}: [payload] offset_mm and tilt_rotvec_deg must be 3 finite numbers")
        if np.linalg.norm(off) > 5 * MM or np.linalg.norm(rv) > 20 * DEG:
            raise CalibrationError(f"{path}: an offset of {np.linalg.norm(off) / MM:.2f} mm or a tilt of "
                                   f"{np.linalg.norm(rv) / DEG:.1f} deg is not a fingertip (max 5 mm, 20 deg)")
        return cls(depth, off, Rotation.from_rotvec(rv).as_matrix(), osd, tsd,
                   float(p.get("residual_rms_uT", 0.0)) * UT, float(p.get("motion_time_s", 0.0)),
                   str(p.get("hover_settings", "")))


def hover_rotations(sticker: StickerSpec, n_poses: int = 200, tilt_deg: float = 30.0,
                    azimuth_step_deg: float = 8.0, yaw_step_deg: float = 2.0) -> list[np.ndarray]:
    """Pad orientations of the hover: tilted by ``tilt_deg`` from facing the sticker, the
    tilt's direction stepping round by ``azimuth_step_deg`` and the wrist turning about the
    approach axis by ``yaw_step_deg`` per pose (a slow spiral: the first pose tilted half
    as far, so no move turns by more than about 15 deg).

    Why: each pose sees the chip offset as R_k @ offset plus that move's own arm error
    (sd 0.05 mm per axis); only the differences between poses are seen (the sticker's
    position takes their mean). The offset along the approach axis moves the chip sideways
    by sin(tilt) of itself, so its sd is about 0.05 mm / (sin(tilt) sqrt(N)): many poses,
    all steeply tilted, and small turns between them (the wrist turns at 0.5 rad/s; a pose
    costs about 0.3 s with its 0.1 s dwell). The turning wrist (260 to 300 deg over the
    hover) makes the lateral offset, and the chip's rotation about the approach axis, seen."""
    base = facing_rotation(sticker.normal)
    out = []
    for k in range(n_poses):
        tilt = np.radians(tilt_deg) * (0.5 if k == 0 else 1.0)
        az = np.radians(azimuth_step_deg * k)
        turn = Rotation.from_euler("z", yaw_step_deg * k, degrees=True).as_matrix()
        tip = Rotation.from_rotvec(tilt * np.array([np.cos(az), np.sin(az), 0.0])).as_matrix()
        out.append(base @ turn @ tip)
    return out


def turn_about(arm: Arm, point: np.ndarray, nominal: np.ndarray, rotation: np.ndarray, speed: float,
               max_angle: float = 25 * DEG) -> None:
    """Turn the pad to ``rotation`` keeping the nominal chip (``nominal``, pad coordinates) at
    ``point`` (base frame), in steps the motion limits accept."""
    cur = arm.pose()
    rel = Rotation.from_matrix(cur.rotation.T @ rotation)
    n = max(1, int(np.ceil(rel.magnitude() / max_angle)))
    for k in range(1, n + 1):
        R = cur.rotation @ Rotation.from_rotvec(rel.as_rotvec() * k / n).as_matrix()
        arm.move_to(point - R @ nominal, speed=speed, rotation=R)


def still_scan(arm: Arm, mag: Magnetometer, dwell: float, settle: float = SETTLE) -> Scan:
    """The samples of ``dwell`` s with the arm at rest, from ``settle`` s after now."""
    rot = arm.pose().rotation
    mag.clear()
    t0 = arm.now()
    samples = []
    while arm.now() < t0 + settle + dwell:
        try:
            samples.append(mag.read(timeout=max(t0 + settle + dwell - arm.now(), 1e-3)))
        except SensorError:
            break
    samples = [s for s in samples if s.t >= t0 + settle]
    return scan_from_samples(samples, arm, t0, arm.now(), rot)


@dataclass
class HoverPlan:
    """Where to hover and how to turn: the nominal chip's points (base frame, m; one or
    two), the pad orientations at each (one spiral, split between the points), and what
    the plan expects from the hover alone (offset sd (3,) m, tilt sd (3,) rad; the tilt
    comes out better in the fit, where the localization's passes, whose field turns through
    wide angles, pin the chip's gains)."""

    points: list
    legs: list
    tilt: float
    laterals: tuple
    standoff: float
    offset_sd: np.ndarray
    tilt_sd: np.ndarray

    @property
    def point(self) -> np.ndarray:
        return self.points[0]

    @property
    def rotations(self) -> list:
        return [R for leg in self.legs for R in leg]


def corner_standoff(tilt: float, depth: float) -> float:
    """Pad standoff (m) at which the pad, turned by ``tilt`` (rad) about the nominal chip
    ``depth`` behind it, keeps its lowest corner ``CLEARANCE`` above the face."""
    return CLEARANCE + PAD_CORNER * np.sin(tilt) - depth * (1 - np.cos(tilt))


def poses_in(rotations, duration: float, dwell: float) -> int:
    """How many of ``rotations`` (each a turn, then ``SETTLE`` + ``dwell``) fit in ``duration`` s."""
    t = 0.0
    for k in range(1, len(rotations)):
        t += MOVE_OVERHEAD + Rotation.from_matrix(rotations[k - 1].T @ rotations[k]).magnitude() / TURN_RATE
        t += SETTLE + dwell
        if t > duration:
            return k
    return len(rotations)


def predicted_sd(model: StickerFieldModel, sticker: StickerSpec, center, point, rotations, sigma,
                 samples: int, arm_repeatability: float = ARM_REPEATABILITY) -> np.ndarray:
    """The chip offset's sd (3,) m and tilt's sd (3,) rad a hover at ``point`` through
    ``rotations`` would give; see `predicted_sd_legs`."""
    return predicted_sd_legs(model, sticker, center, [(point, rotations)], sigma, samples, arm_repeatability)


def predicted_sd_legs(model: StickerFieldModel, sticker: StickerSpec, center, legs, sigma, samples: int,
                      arm_repeatability: float = ARM_REPEATABILITY, known: tuple = ()) -> np.ndarray:
    """The chip offset's sd (3,) m and tilt's sd (3,) rad a hover would give (Cramer-Rao,
    linearized), ``legs`` a list of (point, rotations): each pose
    reads the sticker's field B and gradient G at its point (the nominal model), shifted by
    R_k @ offset and by that pose's arm error (prior sd half ``arm_repeatability``), with
    ``samples`` samples of noise ``sigma`` (3,); unknown besides: any linear map of the chip
    (gains and rotation, 9), the hand's field (chip frame) and the field's error at the
    point (base frame, one per leg). On the sticker's axis B and G are symmetric about it and
    the offset along the approach axis is lost in the gains and the hand's field (the chip's
    sideways shift reads as a scaled field plus a constant): the point must be off the axis.
    Where the field is nearly along the approach axis, the chip's tilt about its x and y
    axes is told from the gains' cross-axis terms only through the field's sideways part
    (sin(tilt) of it); where the field turns sideways (beyond a ring's rim), the wrist's
    turn sweeps it round the chip and separates them.

    ``known``: nuisances to treat as known, to see what each costs (a diagnosis, not a
    plan): any of "gains" (the symmetric part of the linear map: gains and cross-axis),
    "hand" (the hand's field), "local" (the field's error at each point, which is the
    same as one shift of all of a point's poses). A parameter the hover cannot tell
    apart from the others (its column in the span of theirs) gets an infinite sd: the
    pseudo-inverse alone would report the part of it that is seen, which can be small
    (a pad turned about one fixed axis of its own loses the approach axis entirely).
    Arm time and the plan's other options are the caller's (`plan_hover`)."""
    unknown = set(known) - set(KNOWN_NUISANCES)
    if unknown:
        raise ValueError(f"known: {sorted(unknown)} are not nuisances of the hover; choose from {KNOWN_NUISANCES}")
    F = sticker.frame
    h = 1e-6

    def b_at(p):
        return model.field(np.atleast_2d(p), center, F, sticker.remanence)[0]

    L = len(legs)
    K = sum(len(rots) for _, rots in legs)
    w = np.sqrt(samples) / np.asarray(sigma)
    g0 = 15 + 3 * L  # the shared columns (offset 3, linear map 9, hand 3) and each leg's field error
    J = np.zeros((6 * K, g0 + 3 * K))
    k = 0
    for leg, (point, rotations) in enumerate(legs):
        B = b_at(point)
        G = np.stack([(b_at(point + h * e) - b_at(point - h * e)) / (2 * h) for e in np.eye(3)], axis=1)
        for R in rotations:
            Q = R @ CHIP_IN_PAD_ROTATION
            rows = slice(3 * k, 3 * k + 3)
            e = g0 + 3 * k
            J[rows, 0:3] = Q.T @ G @ R
            J[rows, 3:12] = np.kron(np.eye(3), (Q.T @ B)[None])  # d(M b)/dM, M row by row
            J[rows, 12:15] = np.eye(3)
            J[rows, 15 + 3 * leg:18 + 3 * leg] = Q.T
            J[rows, e:e + 3] = Q.T @ G
            J[rows] *= w[:, None]
            J[3 * K + 3 * k + np.arange(3), e + np.arange(3)] = 2 / arm_repeatability
            k += 1
    # the linear map as a symmetric part (gains, cross-axis) and a rotation: M = S - [tilt]x
    T = np.zeros((9, 9))
    for a, (i, j) in enumerate(((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))):
        T[3 * i + j, a] = T[3 * j + i, a] = 1.0
    for a in range(3):
        T[:, 6 + a] = -np.cross(np.eye(3)[a], np.eye(3)).T.ravel()  # -[e_a]x, row by row
    J[:, 3:12] = J[:, 3:12] @ T
    keep = np.ones(J.shape[1], bool)
    keep[3:9] = "gains" not in known
    keep[12:15] = "hand" not in known
    keep[15:g0] = "local" not in known
    Jk = J[:, keep]
    scale = np.maximum(np.linalg.norm(Jk, axis=0), 1e-300)  # unit columns: the cut below is relative
    H = (Jk / scale).T @ (Jk / scale)
    C = np.linalg.pinv(H, rcond=1e-10, hermitian=True)
    seen = np.abs(np.diag(C @ H) - 1.0) < 1e-3  # the parameter is in the row space: observable
    sd = np.full(J.shape[1], np.inf)
    sd[keep] = np.where(seen, np.sqrt(np.clip(np.diag(C), 0, None)) / scale, np.inf)
    return sd[:3], sd[9:12]


def plan_hover(sticker: StickerSpec, center: np.ndarray, depth: float, sigma, duration: float,
               dwell: float = 0.1, tilts_deg=HOVER_TILTS, laterals=HOVER_LATERALS,
               two_points: bool | None = None) -> HoverPlan:
    """:func:`_plan_hover` on one BLAS thread: its pseudo-inverses are small, and two threads
    on a 2-core machine whose other core is busy make each many times slower (as the fit's,
    docs/benchmarks/fit-speed.md)."""
    with threadpool_limits(1, user_api="blas"):
        return _plan_hover(sticker, center, depth, sigma, duration, dwell, tilts_deg, laterals, two_points)


def _plan_hover(sticker: StickerSpec, center: np.ndarray, depth: float, sigma, duration: float,
                dwell: float = 0.1, tilts_deg=HOVER_TILTS, laterals=HOVER_LATERALS,
                two_points: bool | None = None) -> HoverPlan:
    """Choose the hover by information: for each candidate tilt (at the standoff its pad
    corner allows) and distance of the point from the sticker's axis (along u), the spiral
    of poses that fits in ``duration`` s and its predicted offset sd; keep the smallest
    worst axis. A steeper tilt sees the approach axis better (sin(tilt)) but must hover
    higher (weaker gradient); which wins depends on the sticker (a ring's field is
    strongest inside its rim).

    Then, if that point lies inside the sticker's rim (``two_points``, by default for a
    ring), a second point beyond the rim, at the same tilt and standoff, takes half the
    spiral (the one of ``laterals`` beyond the rim with the smallest predicted tilt sd of
    the pair). Why: over a ring's material the field is strong and along the axis, its
    gradient large: the approach axis is seen best, but the chip's tilt about x and y only
    through the sideways part the pad's tilt gives the field (tilt sd 0.15 deg on
    ring-lock, with the same lean on a flawless ring). Beyond the rim the field turns
    outward: the wrist's turn sweeps a large sideways field round the chip, which tells
    its tilt from the gains' cross-axis terms (0.09 deg there alone), but the gradient is
    weaker (approach axis 0.031 instead of 0.023 mm). Half the poses at each: 0.11 deg and
    0.026 mm. A disc's or rectangle's best point is already beyond its edge (1.2 half-sizes)
    and sees both. (Choosing by the pair's own offset and tilt sds against their targets
    picked worse designs: the hover's tilt sd alone is pessimistic, the passes pin the
    gains as well.)"""
    model = StickerFieldModel(sticker)
    u, _, n = sticker.frame.T
    samples = max(1, int(dwell * 100))
    best = None
    for tilt_deg in tilts_deg:
        tilt = tilt_deg * DEG
        standoff = corner_standoff(tilt, depth)
        rots = hover_rotations(sticker, tilt_deg=tilt_deg)
        rots = rots[:poses_in(rots, duration, dwell)]
        for lat in laterals:
            point = center + n * (standoff + depth) + u * lat * sticker.extent
            sd, tilt_sd = predicted_sd(model, sticker, center, point, rots, sigma, samples)
            if best is None or np.max(sd) < np.max(best.offset_sd):
                best = HoverPlan([point], [rots], tilt, (lat,), standoff, sd, tilt_sd)
    if two_points is None:
        two_points = sticker.shape == "ring"
    beyond = [lat for lat in laterals if lat > 1.0]
    if not (two_points and best.laterals[0] < 1.0 and beyond):
        return best
    rots = best.legs[0]
    legs = [rots[:len(rots) // 2], rots[len(rots) // 2:]]
    pair = None
    for lat in beyond:
        points = [best.point, center + n * (best.standoff + depth) + u * lat * sticker.extent]
        sd, tilt_sd = predicted_sd_legs(model, sticker, center, list(zip(points, legs)), sigma, samples)
        if pair is None or np.max(tilt_sd) < np.max(pair.tilt_sd):
            pair = HoverPlan(points, legs, best.tilt, (best.laterals[0], lat), best.standoff, sd, tilt_sd)
    return pair


def record(arm: Arm, mag: Magnetometer, sticker: StickerSpec, plan: HoverPlan, depth: float,
           deadline: float = np.inf, dwell: float = 0.1, speed: float = 0.01, progress=None,
           reposition_speed: float = 0.04) -> list[list[Scan]]:
    """Hover the nominal chip at each of ``plan.points`` in turn and turn the pad about it
    through that leg's orientations, as many as end (back facing the sticker) by the arm
    time ``deadline``, the time shared evenly between the legs; one still scan of ``dwell``
    s after each turn. Between points the pad keeps its orientation (the standoff allows
    the tilt at both). Returns the still scans of each leg."""
    nominal = np.array([0.0, 0.0, -depth])
    base = facing_rotation(sticker.normal)
    move_in_steps(arm, plan.points[0] - base @ nominal, reposition_speed)
    turn_about(arm, plan.points[0], nominal, base, speed)
    start = arm.now()
    out = []
    done, total = 0, len(plan.rotations)
    for j, (point, rotations) in enumerate(zip(plan.points, plan.legs)):
        if j:
            move_in_steps(arm, point - arm.pose().rotation @ nominal, reposition_speed)
        leg_end = start + (deadline - start) * (j + 1) / len(plan.legs) if np.isfinite(deadline) else deadline
        poses = []
        last = 0.0
        for R in rotations:
            back = Rotation.from_matrix(R.T @ base).magnitude() / TURN_RATE + 2 * MOVE_OVERHEAD  # the turn back, s
            if arm.now() + last + back > leg_end:
                break
            t = arm.now()
            turn_about(arm, point, nominal, R, speed)
            poses.append(still_scan(arm, mag, dwell))
            last = arm.now() - t
            done += 1
            if progress:
                progress(done, total)
        out.append(poses)
    turn_about(arm, plan.points[-1], nominal, base, speed)
    return out


def _rows(passes, legs, bin_size: int) -> dict:
    """Every row of the fit (a bin of a pass, or a still pose's mean), stacked, with the
    weights of each row on the arm offsets it carries: a pass's offset changes linearly
    along it from the error the move before left (its start) to its own (its end); a still
    pose has the one error of the move that brought it there. ``legs``: the still poses of
    each hover point; a row's ``leg`` is 0 for a pass, l + 1 for a pose of leg l."""
    groups = []
    for s in passes:
        d = bin_scan(s.valid(), bin_size)
        if len(d["t"]) >= 2:
            f = (d["t"] - d["t"][0]) / max(d["t"][-1] - d["t"][0], 1e-9)
            groups.append((d, np.full(len(d["t"]), float(bin_size)), 0, [1 - f, f]))
    for leg, poses in enumerate(legs):
        for s in poses:
            s = s.valid()
            if len(s):
                d = {"t": s.t.mean(keepdims=True), "pos": s.pad_position.mean(axis=0, keepdims=True),
                     "vel": np.zeros((1, 3)), "field": s.field.mean(axis=0, keepdims=True), "rot": s.pad_rotation}
                groups.append((d, np.array([float(len(s))]), leg + 1, [np.ones(1)]))
    n_blocks = sum(len(g[3]) for g in groups)
    rows = sum(len(g[0]["t"]) for g in groups)
    A = np.zeros((rows, n_blocks))  # row -> weight on each arm-offset block (3 parameters)
    r = b = 0
    for d, _, _, weights in groups:
        m = len(d["t"])
        for wgt in weights:
            A[r:r + m, b] = wgt
            b += 1
        r += m
    cat = lambda key: np.concatenate([g[0][key] for g in groups])
    rot = np.concatenate([np.repeat(g[0]["rot"][None], len(g[0]["t"]), 0) for g in groups])
    return {"t": cat("t"), "pos": cat("pos"), "vel": cat("vel"), "field": cat("field"), "rot": rot,
            "count": np.concatenate([g[1] for g in groups]), "A": A, "n_passes": sum(not g[2] for g in groups),
            "leg": np.concatenate([np.full(len(g[0]["t"]), g[2]) for g in groups])}


def fit(passes, legs, sticker: StickerSpec, depth: float, center0: np.ndarray, bin_size: int = 2,
        arm_repeatability: float = ARM_REPEATABILITY):
    """Joint fit of the sticker, the chip's pose in the pad frame and the ambient fields to
    the localization's ``passes`` and the hover's still poses (``legs``: a list of each
    hover point's poses; a flat list of scans is one point).

    Every pass and pose also gets the arm's offsets of its moves (prior sd of half
    ``arm_repeatability`` per axis, see `_rows`): that error, not the sensor's noise, is
    what limits the calibration. The passes pin the sticker (position, tilt, strength) and
    the field's gradient; the poses, all with the nominal chip at one point, see the chip's
    offset (R_k @ offset moves the true chip) and rotation (the field turns in the chip
    frame with R_k). A free base-frame field at each point (3 parameters) takes the
    sticker model's error there (clumps, settling: a few percent of the field), which
    would otherwise read as a tilt.

    Over an axisymmetric sticker (a disc, a ring) the passes do not measure the chip's
    rotation: they get their own small turn of the field in the chip frame (3 parameters,
    no prior), and the rotation is the hover's. Why: along a pass the sticker model's
    error is not one constant. Clumps make a field that no axisymmetric model has (its
    sideways part is radial), a sideways part that turns with the azimuth round the
    sticker, and to a pass facing the sticker that reads as the chip turned about its
    normal; the sticker's turn about its normal, which takes it for a rectangle, changes
    nothing in an axisymmetric model. On ring-lock (seed 32) the shared rotation was off
    by -0.26 deg about z, -0.16 with the passes' own turn, -0.11 with a flawless sticker.
    A rectangle keeps one rotation: its passes see the chip's turn in a pattern the
    sticker's turn cannot mimic (without them its tilt sd about z grew from 0.12 to 0.18
    deg). The passes still pin the sticker, the field's gradient, the gains and the
    latency."""
    F = sticker.frame
    model = StickerFieldModel(sticker)
    if legs and isinstance(legs[0], Scan):
        legs = [legs]
    D = _rows(passes, legs, bin_size)
    A, leg = D["A"], D["leg"]
    n_blocks = A.shape[1]
    # the global parameters: N_FIT, then the field's error (3) at each point after the first
    extra = 3 * max(len(legs) - 1, 0)
    n_glob = N_FIT + extra
    cols = [LOCAL_FIELD] + [N_FIT + 3 * j for j in range(len(legs) - 1)]
    repeat_sd = arm_repeatability / 2
    # each part's own noise: the hover may run quieter chip settings than the passes
    sigma_pass = noise_sd(np.concatenate([s.field for s in passes])) if passes else np.full(3, UT)
    sigma_pose = pooled_noise_sd([p.valid().field for poses in legs for p in poses])
    W = np.sqrt(D["count"])[:, None] / np.where((leg > 0)[:, None], sigma_pose, sigma_pass)  # (rows, 3)
    origin = center0
    nominal = np.array([0.0, 0.0, -depth])
    meas = D["field"]
    n_meas = meas.size

    def unpack(x):
        c = origin + F @ (x[0:3] * MM)
        # the sticker's turn about its normal: nothing for a disc or a ring, but a rectangle's
        # pattern turned by its clumps would otherwise be explained by turning the chip
        spin = Rotation.from_rotvec([0.0, 0.0, x[28]]).as_matrix()
        frame = tilted_frame(F, x[3], x[4]) @ spin
        br = sticker.remanence * np.exp(x[5])
        off = x[6:9] * MM
        rot = Rotation.from_rotvec(x[9:12]).as_matrix()
        return c, frame, br, off, rot, x[12:15] * UT, x[15:18] * UT, x[18] * 1e-3, x[LOCAL_FIELD:LOCAL_FIELD + 3] * UT

    def base_field(x):
        """The ambient field in the base frame at each row (Earth's and the room's) and, at
        the hover points, the sticker model's error there."""
        local = np.zeros((len(leg), 3))
        for j, c in enumerate(cols):
            local[leg == j + 1] = x[c:c + 3]
        return x[12:15] * UT + local * UT

    def gain(x):
        """The chip's sensitivity: per-axis gains and a symmetric cross-axis part (the
        antisymmetric part of a small cross-axis matrix is a rotation, fitted as such)."""
        g = np.diag(np.exp(x[19:22]))
        g[0, 1] = g[1, 0] = x[22]
        g[0, 2] = g[2, 0] = x[23]
        g[1, 2] = g[2, 1] = x[24]
        return g

    # the rows whose chip orientation takes the passes' own turn (none for a rectangle)
    pass_rows = (leg == 0) if sticker.shape in ("disc", "ring") else np.zeros(len(leg), bool)

    def chip_rotations(x, rot):
        """Each row's chip orientation in the base frame: the hover's rotation, and on an
        axisymmetric sticker's passes their own turn after it."""
        out = D["rot"] @ (CHIP_IN_PAD_ROTATION @ rot)
        turn = Rotation.from_rotvec(x[PASS_TURN:PASS_TURN + 3]).as_matrix()
        out[pass_rows] = out[pass_rows] @ turn
        return out

    def ambient(x):
        """The field the rows would read without the sticker's model (chip frame, with gains)."""
        c, frame, br, off, rot, earth, hand, tau, local = unpack(x)
        chip_rot = chip_rotations(x, rot)
        b = base_field(x)
        return (np.einsum("nji,nj->ni", chip_rot, b) + hand) @ gain(x).T

    def predict(x):
        c, frame, br, off, rot, earth, hand, tau, local = unpack(x)
        chip_rot = chip_rotations(x, rot)
        shift = (A @ x[n_glob:].reshape(n_blocks, 3) * MM) @ F.T
        pts = D["pos"] - D["vel"] * tau + D["rot"] @ (nominal + off) + shift
        b = model.field(pts, c, frame, br) + base_field(x)
        return (np.einsum("nji,nj->ni", chip_rot, b) + hand) @ gain(x).T

    last = {}  # the solver asks for the Jacobian where it last evaluated the residual

    def resid(x):
        key = x.tobytes()
        if last.get("key") != key:
            r = np.r_[((predict(x) - meas) * W).ravel(), x[28] / SPIN_PRIOR_SD, x[n_glob:] * MM / repeat_sd]
            last.update(key=key, r=r)
        return last["r"].copy()

    steps = np.r_[[1e-4] * 3, [1e-5] * 2, 1e-5, [1e-4] * 3, [1e-5] * 3, [1e-3] * 6, 1e-3, [1e-5] * 6, [1e-3] * 3, 1e-5,
                  [1e-5] * 3, [1e-3] * extra]
    lo = np.r_[[-10] * 3, [-0.2] * 2, np.log(0.3), [-3] * 3, [-0.2] * 3, [-2000] * 6, -20, [-0.2] * 3, [-0.1] * 3,
               [-500] * 3, -0.2, [-0.2] * 3, [-500] * extra, [-2.0] * (3 * n_blocks)]
    hi = np.r_[[10] * 3, [0.2] * 2, np.log(3.0), [3] * 3, [0.2] * 3, [2000] * 6, 80, [0.2] * 3, [0.1] * 3,
               [500] * 3, 0.2, [0.2] * 3, [500] * extra, [2.0] * (3 * n_blocks)]

    # the parameters that act: over a rectangle the passes' own turn does nothing (see
    # pass_rows), so it leaves the solve instead of costing 3 model evaluations a Jacobian
    free = np.ones(n_glob + 3 * n_blocks, bool)
    if not pass_rows.any():
        free[PASS_TURN:PASS_TURN + 3] = False

    def full(xf):
        x = np.zeros(len(free))
        x[free] = xf
        return x

    def jac(x):
        """Finite differences for the global parameters; an arm offset moves its rows'
        samples, the same as moving the sticker the other way (columns from the centre's)."""
        f0 = resid(x)[:n_meas]
        J = np.zeros((n_meas + 1 + 3 * n_blocks, len(x)))
        for i in np.flatnonzero(free[:n_glob]):
            xp = x.copy()
            h = steps[i] if xp[i] + steps[i] <= hi[i] else -steps[i]
            xp[i] += h
            J[:n_meas, i] = (resid(xp)[:n_meas] - f0) / h
        Jc = -J[:n_meas, 0:3].reshape(-1, 3, 3)  # d(row's 3 components)/d(centre in F, mm)
        J[:n_meas, n_glob:] = np.einsum("rb,rik->ribk", A, Jc).reshape(n_meas, 3 * n_blocks)
        J[n_meas, 28] = 1 / SPIN_PRIOR_SD
        J[n_meas + 1 + np.arange(3 * n_blocks), n_glob + np.arange(3 * n_blocks)] = MM / repeat_sd
        return J

    x0 = np.zeros(n_glob + 3 * n_blocks)  # the sticker where the localization put it, the chip nominal
    # One BLAS thread: the solver's SVD of a Jacobian of some 400 columns is the fit's cost,
    # and on a machine whose other core is busy two BLAS threads took it 6 to 25 times longer
    # (0.9 to 3.6 s instead of 0.14 s a call), so that the fit's time was the machine's load.
    with threadpool_limits(1, user_api="blas"):
        r = least_squares(lambda xf: resid(full(xf)), x0[free],
                          jac=lambda xf: jac(full(xf)) if free.all() else jac(full(xf))[:, free],
                          bounds=(lo[free], hi[free]), loss="soft_l1", f_scale=2.0, x_scale="jac", max_nfev=100)
        xr = full(r.x)
        Jf = jac(xr)  # all columns (the idle ones zero), as the sds below are indexed
        res = r.fun[:n_meas].reshape(-1, 3)
        norm_rms = float(np.sqrt(np.mean(res**2)))
        cov = np.linalg.pinv(Jf.T @ Jf) * max(norm_rms**2, 1.0)
    sd = np.sqrt(np.clip(np.diag(cov), 0, None))
    pred = predict(xr)
    c, frame, br, off, rot, earth, hand, tau, local = unpack(xr)
    return {"offset": off, "rotation": rot, "offset_sd": sd[6:9] * MM, "tilt_sd": sd[9:12],
            "rms": float(np.sqrt(np.mean((res / W) ** 2))), "norm_rms": norm_rms,
            "signal_rms": float(np.sqrt(np.mean((pred - ambient(xr)) ** 2))), "center": c, "remanence": br,
            "latency": tau, "earth": earth, "hand": hand, "local": local, "gain": gain(xr),
            "poses": int(np.sum(leg > 0)), "passes": D["n_passes"]}


def calibrate_fingertip(arm: Arm, mag: Magnetometer, sticker: StickerSpec,
                        geometry: FingertipGeometry | None = None, progress=None,
                        time_budget: float = TIME_BUDGET, hover_settings="quiet",
                        **hover) -> FingertipCalibration:
    """The whole procedure: localize, hover and turn, fit, check, in ``time_budget`` s of
    arm time. ``hover``: ``dwell`` (s per pose) and the options of `plan_hover`.

    ``hover_settings``: the chip settings for the still hover. "quiet" (the default): the
    quietest the sample rate allows (`quietest_at_rate`; at the paper's 100 Hz the noise
    falls by sqrt(2)), if the magnetometer can switch while streaming (the result says when
    it could not); an ``MLX90393Settings``: those (an error if the magnetometer cannot);
    None: as it streams. The magnetometer is switched back afterwards, whatever happens.

    Raises :class:`CalibrationError` when the data cannot support a calibration (no
    sticker, a fit that does not explain the data, an offset left undetermined)."""
    geometry = geometry or FingertipGeometry()
    t0 = arm.now()
    localizer = ModelLocalizer(geometry=geometry)
    loc = localizer.localize(arm, mag, sticker)
    if not loc.ok:
        raise CalibrationError(f"fingertip calibration needs the sticker localized first: {loc.status}, {loc.reason}")
    passes = list(loc.scans)
    dwell = hover.pop("dwell", 0.1)
    sigma = noise_sd(np.concatenate([s.field for s in passes]))
    streamed = mag.settings
    with quiet_sensor(mag, hover_settings) as used:
        if used.switched:
            sigma = sigma * mag.settings.noise_sd / streamed.noise_sd
        left = t0 + time_budget - arm.now() - 2.0  # the move to the point and the turn back
        plan = plan_hover(sticker, loc.center, geometry.depth, sigma, left, dwell=dwell, **hover)
        legs = record(arm, mag, sticker, plan, geometry.depth, deadline=t0 + time_budget, dwell=dwell,
                      progress=progress)
    f = fit(passes, legs, sticker, geometry.depth, loc.center)
    motion = arm.now() - t0
    if f["norm_rms"] > 4.0 and f["rms"] > 0.06 * f["signal_rms"]:
        raise CalibrationError(
            f"the fit does not explain the data (residual {f['rms'] / UT:.1f} uT RMS, {f['norm_rms']:.1f} noise "
            "sds): did the sticker move, or is something magnetic nearby? Nothing was written")
    if np.max(f["offset_sd"]) > OFFSET_TARGET or np.max(f["tilt_sd"]) > TILT_TARGET:
        raise CalibrationError(
            f"the data leave the chip's pose undetermined (sd {np.round(f['offset_sd'] / MM, 3).tolist()} mm, "
            f"{np.round(f['tilt_sd'] / DEG, 2).tolist()} deg): use a stronger sticker, or allow more time")
    return FingertipCalibration(geometry.depth, f["offset"], f["rotation"], f["offset_sd"], f["tilt_sd"],
                                f["rms"], motion, used.description)


def true_fingertip(world) -> tuple[np.ndarray, np.ndarray]:
    """The simulation's truth in the calibration's terms, for scoring only: the chip's offset
    (3,) m and its effective tilt (3,) rad as the sensor senses (the antisymmetric part of
    its cross-axis sensitivity is indistinguishable from a rotation, so it counts as tilt)."""
    from scipy.linalg import polar

    st = world.sensor_truth
    U, _ = polar(st.gain_matrix, side="left")  # gain = P @ U
    off = st.chip_in_pad.position - np.array([0.0, 0.0, -world.scene.sensor.depth])
    rot = CHIP_IN_PAD_ROTATION.T @ st.chip_in_pad.rotation @ U.T
    return off, Rotation.from_matrix(rot).as_rotvec()
