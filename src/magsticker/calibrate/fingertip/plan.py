"""The fingertip calibration's hover plan: where to hold the nominal chip and how to turn
the pad about it, chosen per sticker by the Cramer-Rao sd of the chip's offset and tilt
that the hover would give (`predicted_sd_legs`) in the arm time left (`poses_in`).

`plan_hover` returns a `HoverPlan`: one point off the sticker's axis (on it the offset
along the approach axis is lost), or for a ring two points, over its material and beyond
its rim, each with half of one spiral of tilted pad orientations (`hover_rotations`).
Lengths m, angles rad (degrees where a name says so), field T, times s. Why so, and the
measured figures: docs/notes/design-calibrate.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.spatial.transform import Rotation
from threadpoolctl import threadpool_limits

from ...errors import ConfigError
from ...localize.model.field import StickerFieldModel
from ...robots.pose import facing_rotation
from ...sensors.geometry import CHIP_IN_PAD_ROTATION
from ...spec.sticker import StickerSpec
from ...units import DEG, MM

#: the arm's repeatability (a move ends within this of its target), m; per axis sd half of it
ARM_REPEATABILITY = 0.1 * MM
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
#: on a real arm: the wrist's swing about the approach axis during the hover, deg (half of it
#: either side of facing; a Franka's wrist joint turns about 345 deg in all, from wherever the
#: start left it), and the smallest tilt the hover may be clipped to, deg
RIG_YAW_SPAN = 120.0
MIN_TILT = 10.0
#: on a real arm: the range of directions the pad tilts in, deg, centred on the direction
#: toward the robot's base (a full circle turns a Franka's wrist through its limits when the
#: pad hovers low over a table: its forearm then points down and out, close to the pad's axis)
RIG_AZIMUTH_SPAN = 240.0
#: the nuisances `predicted_sd_legs` can take as known (a diagnosis of what each costs)
KNOWN_NUISANCES = ("gains", "hand", "local")
#: the wrist's turning rate (the kinematic arm's 0.5 rad/s), rad/s, and the fixed cost of a
#: move (command to motion, speed ramp), s, for planning
TURN_RATE = 0.5
MOVE_OVERHEAD = 0.07

#: columns of the hover's information (`predicted_sd_legs`): the chip offset (3), its linear
#: map (9: first as a matrix row by row, then as a symmetric part 6 and a rotation 3), the
#: hand's field (3); then the field's error at each point (3 a leg), each pose's arm error (3)
_OFFSET, _LINEAR, _SYMMETRIC, _ROTATION, _HAND = slice(0, 3), slice(3, 12), slice(3, 9), slice(9, 12), slice(12, 15)
_SHARED = 15


class HoverSd(NamedTuple):
    """What a hover would give: the chip offset's sd (3,) m and its tilt's sd (3,) rad (a
    rotation vector's components); infinite for a component the hover cannot see."""

    offset: np.ndarray
    tilt: np.ndarray


@dataclass
class HoverPlan:
    """Where to hover and how to turn: the nominal chip's ``points`` (base frame, m; one or
    two), the pad orientations at each (``legs``: one spiral, split between the points), the
    spiral's ``tilt`` rad, each point's distance from the sticker's axis (``laterals``, in
    half-sizes), the pad's ``standoff`` m, and what the plan expects from the hover alone
    (``offset_sd`` (3,) m, ``tilt_sd`` (3,) rad; the fit's tilt comes out better: the
    localization's passes, whose field turns through wide angles, pin the chip's gains)."""

    points: list[np.ndarray]
    legs: list[list[np.ndarray]]
    tilt: float
    laterals: tuple[float, ...]
    standoff: float
    offset_sd: np.ndarray
    tilt_sd: np.ndarray

    @property
    def point(self) -> np.ndarray:
        return self.points[0]

    @property
    def rotations(self) -> list[np.ndarray]:
        return [R for leg in self.legs for R in leg]


def hover_rotations(sticker: StickerSpec, n_poses: int = 200, tilt_deg: float = 30.0,
                    azimuth_step_deg: float = 8.0, yaw_step_deg: float = 2.0,
                    yaw_span_deg: float | None = None, azimuth_span_deg: float | None = None,
                    toward: np.ndarray | None = None) -> list[np.ndarray]:
    """Pad orientations of the hover: tilted by ``tilt_deg`` from facing the sticker, the
    tilt's direction stepping round by ``azimuth_step_deg`` and the wrist turning about the
    approach axis by ``yaw_step_deg`` per pose (a slow spiral: the first pose tilted half
    as far, so no move turns by more than about 15 deg). ``yaw_span_deg``: None, the wrist
    keeps turning one way (400 deg over 200 poses: more than a Franka wrist joint turns);
    else it swings back and forth within half of it either side of facing.

    ``azimuth_span_deg``: None, the tilt's direction goes round the full circle; else it
    swings back and forth within half of it either side of ``toward`` (3,) (base frame, its
    part along the sticker's normal ignored): the pad's axis then tips toward that side only,
    starting toward it. Raises `ConfigError` for a span without a direction across the normal."""
    base = facing_rotation(sticker.normal)
    if azimuth_span_deg is not None:
        return _swung_rotations(sticker, base, n_poses, tilt_deg, azimuth_step_deg, yaw_step_deg, yaw_span_deg,
                                azimuth_span_deg, toward)
    out = []
    for k in range(n_poses):
        tilt = np.radians(tilt_deg) * (0.5 if k == 0 else 1.0)
        az = np.radians(azimuth_step_deg * k)
        turn = Rotation.from_euler("z", _yaw_deg(yaw_step_deg * k, yaw_span_deg), degrees=True).as_matrix()
        tip = Rotation.from_rotvec(tilt * np.array([np.cos(az), np.sin(az), 0.0])).as_matrix()
        out.append(base @ turn @ tip)
    return out


def _swung_rotations(sticker: StickerSpec, base: np.ndarray, n_poses: int, tilt_deg: float,
                     azimuth_step_deg: float, yaw_step_deg: float, yaw_span_deg: float | None,
                     azimuth_span_deg: float, toward: np.ndarray | None) -> list[np.ndarray]:
    """`hover_rotations` with the tilt's direction swung within ``azimuth_span_deg`` round
    ``toward`` (base frame): the pad's axis tipped about a base-frame axis across the normal."""
    n = sticker.normal
    e1 = np.zeros(3) if toward is None else np.asarray(toward, float) - n * (n @ np.asarray(toward, float))
    if not np.linalg.norm(e1) > 1e-9:
        raise ConfigError("a hover whose tilt swings within a span needs a direction across the sticker's "
                          f"normal to centre it on; got {toward!r}")
    e1 = e1 / np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    out = []
    for k in range(n_poses):
        tilt = np.radians(tilt_deg) * (0.5 if k == 0 else 1.0)
        az = np.radians(_yaw_deg(azimuth_step_deg * k, azimuth_span_deg))
        tip = np.cross(np.cos(az) * e1 + np.sin(az) * e2, n)  # the pad's axis (-n) tips toward e1 turned by az
        turn = Rotation.from_euler("z", _yaw_deg(yaw_step_deg * k, yaw_span_deg), degrees=True).as_matrix()
        out.append(Rotation.from_rotvec(tilt * tip).as_matrix() @ base @ turn)
    return out


def _yaw_deg(travel: float, span: float | None) -> float:
    """The wrist's yaw (deg) after ``travel`` deg of turning: all of it, or swung back and
    forth (a triangle wave) within +-``span``/2."""
    if span is None:
        return travel
    a = span / 2
    phase = travel % (4 * a)
    return phase if phase <= a else (2 * a - phase if phase <= 3 * a else phase - 4 * a)


def corner_standoff(tilt: float, depth: float) -> float:
    """Pad standoff (m) at which the pad, turned by ``tilt`` (rad) about the nominal chip
    ``depth`` (m) behind it, keeps its lowest corner ``CLEARANCE`` above the face."""
    return CLEARANCE + PAD_CORNER * np.sin(tilt) - depth * (1 - np.cos(tilt))


def poses_in(rotations: list[np.ndarray], duration: float, dwell: float) -> int:
    """How many of ``rotations`` (each a turn, then ``SETTLE`` + ``dwell`` s) fit in ``duration`` s."""
    t = 0.0
    for k in range(1, len(rotations)):
        t += MOVE_OVERHEAD + Rotation.from_matrix(rotations[k - 1].T @ rotations[k]).magnitude() / TURN_RATE
        t += SETTLE + dwell
        if t > duration:
            return k
    return len(rotations)


def predicted_sd(model: StickerFieldModel, sticker: StickerSpec, center: np.ndarray, point: np.ndarray,
                 rotations: list[np.ndarray], sigma: np.ndarray, samples: int,
                 arm_repeatability: float = ARM_REPEATABILITY) -> HoverSd:
    """`predicted_sd_legs` of a hover at one ``point`` through ``rotations``."""
    return predicted_sd_legs(model, sticker, center, [(point, rotations)], sigma, samples, arm_repeatability)


def predicted_sd_legs(model: StickerFieldModel, sticker: StickerSpec, center: np.ndarray,
                      legs: list[tuple[np.ndarray, list[np.ndarray]]], sigma: np.ndarray, samples: int,
                      arm_repeatability: float = ARM_REPEATABILITY, known: tuple[str, ...] = ()) -> HoverSd:
    """The sds a hover would give (Cramer-Rao, linearized), ``legs`` a list of (point (3,)
    m, pad rotations): each pose reads the sticker's field and gradient at its point (the
    nominal ``model`` of the sticker at ``center``), shifted by R_k @ offset and by that
    pose's arm error (prior sd half ``arm_repeatability`` m), with ``samples`` samples of
    noise ``sigma`` (3,) T; unknown besides: any linear map of the chip (gains and rotation),
    the hand's field (chip frame) and the field's error at each point (base frame).

    ``known``: nuisances to treat as known, to see what each costs (a diagnosis): any of
    "gains" (the linear map's symmetric part), "hand", "local" (the field's error at each
    point). A parameter the hover cannot tell from the others gets an infinite sd.
    Raises `ConfigError` for another name in ``known``."""
    unknown = set(known) - set(KNOWN_NUISANCES)
    if unknown:
        raise ConfigError(f"known: {sorted(unknown)} are not nuisances of the hover; choose from {KNOWN_NUISANCES}")
    J = _hover_rows(model, sticker, center, legs, sigma, samples, arm_repeatability)
    J[:, _LINEAR] = J[:, _LINEAR] @ _symmetric_and_rotation()
    keep = np.ones(J.shape[1], bool)
    keep[_SYMMETRIC] = "gains" not in known
    keep[_HAND] = "hand" not in known
    keep[_SHARED:_SHARED + 3 * len(legs)] = "local" not in known
    sd = _observable_sd(J, keep)
    return HoverSd(sd[_OFFSET], sd[_ROTATION])


def _hover_rows(model: StickerFieldModel, sticker: StickerSpec, center: np.ndarray,
                legs: list[tuple[np.ndarray, list[np.ndarray]]], sigma: np.ndarray, samples: int,
                arm_repeatability: float) -> np.ndarray:
    """The hover's weighted Jacobian (6 rows a pose: its field, then its arm error's prior),
    the linear map's columns as a matrix row by row (see the column layout above)."""
    F = sticker.frame
    h = 1e-6

    def b_at(p: np.ndarray) -> np.ndarray:
        return model.field(np.atleast_2d(p), center, F, sticker.remanence)[0]

    L = len(legs)
    K = sum(len(rots) for _, rots in legs)
    w = np.sqrt(samples) / np.asarray(sigma)
    g0 = _SHARED + 3 * L  # the shared columns and each leg's field error
    J = np.zeros((6 * K, g0 + 3 * K))
    k = 0
    for leg, (point, rotations) in enumerate(legs):
        B = b_at(point)
        G = np.stack([(b_at(point + h * e) - b_at(point - h * e)) / (2 * h) for e in np.eye(3)], axis=1)
        for R in rotations:
            Q = R @ CHIP_IN_PAD_ROTATION
            rows = slice(3 * k, 3 * k + 3)
            e = g0 + 3 * k
            J[rows, _OFFSET] = Q.T @ G @ R
            J[rows, _LINEAR] = np.kron(np.eye(3), (Q.T @ B)[None])  # d(M b)/dM, M row by row
            J[rows, _HAND] = np.eye(3)
            J[rows, _SHARED + 3 * leg:_SHARED + 3 + 3 * leg] = Q.T
            J[rows, e:e + 3] = Q.T @ G
            J[rows] *= w[:, None]
            J[3 * K + 3 * k + np.arange(3), e + np.arange(3)] = 2 / arm_repeatability
            k += 1
    return J


def _symmetric_and_rotation() -> np.ndarray:
    """(9, 9): a linear map M (row by row) from a symmetric part (gains 3, cross-axis 3) and a
    rotation (3): M = S - [tilt]x."""
    T = np.zeros((9, 9))
    for a, (i, j) in enumerate(((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))):
        T[3 * i + j, a] = T[3 * j + i, a] = 1.0
    for a in range(3):
        T[:, 6 + a] = -np.cross(np.eye(3)[a], np.eye(3)).T.ravel()  # -[e_a]x, row by row
    return T


def _observable_sd(J: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Each column's sd from the information of the ``keep`` columns of ``J``; infinite for a
    column in the span of the others (the pseudo-inverse alone would report the part of it
    that is seen, which can be small) and for those not kept."""
    Jk = J[:, keep]
    scale = np.maximum(np.linalg.norm(Jk, axis=0), 1e-300)  # unit columns: the cut below is relative
    H = (Jk / scale).T @ (Jk / scale)
    C = np.linalg.pinv(H, rcond=1e-10, hermitian=True)
    seen = np.abs(np.diag(C @ H) - 1.0) < 1e-3  # the parameter is in the row space: observable
    sd = np.full(J.shape[1], np.inf)
    sd[keep] = np.where(seen, np.sqrt(np.clip(np.diag(C), 0, None)) / scale, np.inf)
    return sd


def plan_hover(sticker: StickerSpec, center: np.ndarray, depth: float, sigma: np.ndarray, duration: float,
               dwell: float = 0.1, tilts_deg: tuple[float, ...] = HOVER_TILTS,
               laterals: tuple[float, ...] = HOVER_LATERALS, two_points: bool | None = None,
               yaw_span_deg: float | None = None, azimuth_span_deg: float | None = None) -> HoverPlan:
    """The hover for the sticker localized at ``center`` (face centre, m), the nominal chip
    ``depth`` m behind the pad, noise ``sigma`` (3,) T, ``duration`` s of arm time and
    ``dwell`` s per pose: for each of ``tilts_deg`` (at the standoff its pad corner allows)
    and ``laterals`` (the point's distance from the sticker's axis along u, in half-sizes),
    the spiral that fits in the time; the smallest predicted worst offset axis wins. Then,
    if that point lies inside the sticker's rim and ``two_points`` (None: for a ring), a
    second point beyond the rim takes half the spiral (the one of ``laterals`` beyond it
    with the smallest predicted tilt sd of the pair). ``yaw_span_deg``: the wrist's swing
    (`hover_rotations`; None: unbounded); ``azimuth_span_deg``: the tilt directions' span,
    centred on the direction from the sticker toward the base frame's origin (the robot's
    base; None: the full circle). Raises `ConfigError` for no
    candidates. Runs on one BLAS thread (many small pseudo-inverses, which two threads on
    a busy 2-core machine make many times slower)."""
    with threadpool_limits(1, user_api="blas"):
        model = StickerFieldModel(sticker)
        samples = max(1, int(dwell * 100))
        best = _one_point(model, sticker, center, depth, sigma, duration, dwell, samples, tilts_deg, laterals,
                          yaw_span_deg, azimuth_span_deg)
        if two_points is None:
            two_points = sticker.shape == "ring"
        beyond = [lat for lat in laterals if lat > 1.0]
        if not (two_points and best.laterals[0] < 1.0 and beyond):
            return best
        return _with_a_point_beyond_the_rim(model, sticker, center, depth, sigma, samples, best, beyond)


def _hover_point(sticker: StickerSpec, center: np.ndarray, standoff: float, depth: float,
                 lateral: float) -> np.ndarray:
    """The nominal chip's point: ``lateral`` half-sizes along u, the pad ``standoff`` above the face."""
    u, _, n = sticker.frame.T
    return center + n * (standoff + depth) + u * lateral * sticker.extent


def _one_point(model: StickerFieldModel, sticker: StickerSpec, center: np.ndarray, depth: float,
               sigma: np.ndarray, duration: float, dwell: float, samples: int, tilts_deg: tuple[float, ...],
               laterals: tuple[float, ...], yaw_span_deg: float | None = None,
               azimuth_span_deg: float | None = None) -> HoverPlan:
    """The best single-point plan: the smallest predicted worst offset axis."""
    plans = []
    for tilt_deg in tilts_deg:
        tilt = tilt_deg * DEG
        standoff = corner_standoff(tilt, depth)
        rots = hover_rotations(sticker, tilt_deg=tilt_deg, yaw_span_deg=yaw_span_deg,
                               azimuth_span_deg=azimuth_span_deg, toward=-center)
        rots = rots[:poses_in(rots, duration, dwell)]
        for lat in laterals:
            point = _hover_point(sticker, center, standoff, depth, lat)
            sd, tilt_sd = predicted_sd(model, sticker, center, point, rots, sigma, samples)
            plans.append(HoverPlan([point], [rots], tilt, (lat,), standoff, sd, tilt_sd))
    if not plans:
        raise ConfigError("the hover needs at least one tilt and one lateral distance to choose from")
    return min(plans, key=lambda p: np.max(p.offset_sd))


def _with_a_point_beyond_the_rim(model: StickerFieldModel, sticker: StickerSpec, center: np.ndarray,
                                 depth: float, sigma: np.ndarray, samples: int, best: HoverPlan,
                                 beyond: list[float]) -> HoverPlan:
    """``best``'s point and one of ``beyond`` (laterals past the rim), half the spiral each at
    the same tilt and standoff: the pair with the smallest predicted worst tilt axis."""
    rots = best.legs[0]
    legs = [rots[:len(rots) // 2], rots[len(rots) // 2:]]
    pairs = []
    for lat in beyond:
        points = [best.point, _hover_point(sticker, center, best.standoff, depth, lat)]
        sd, tilt_sd = predicted_sd_legs(model, sticker, center, list(zip(points, legs)), sigma, samples)
        pairs.append(HoverPlan(points, legs, best.tilt, (best.laterals[0], lat), best.standoff, sd, tilt_sd))
    return min(pairs, key=lambda p: np.max(p.tilt_sd))


def hover_envelope(sticker: StickerSpec, center: np.ndarray, depth: float, tilts_deg: tuple[float, ...] = HOVER_TILTS,
                   laterals: tuple[float, ...] = HOVER_LATERALS, yaw_span_deg: float | None = None,
                   azimuth_span_deg: float | None = None) -> list[HoverPlan]:
    """Every hover `plan_hover` may choose for the sticker at ``center`` (m), each with its
    whole spiral (whatever the time allows) and no predicted sds (NaN): what a plan check
    walks before the first motion. ``depth`` m; the rest as `plan_hover`'s."""
    plans = []
    for tilt_deg in tilts_deg:
        standoff = corner_standoff(tilt_deg * DEG, depth)
        rots = hover_rotations(sticker, tilt_deg=tilt_deg, yaw_span_deg=yaw_span_deg,
                               azimuth_span_deg=azimuth_span_deg, toward=-center)
        for lat in laterals:
            point = _hover_point(sticker, center, standoff, depth, lat)
            plans.append(HoverPlan([point], [rots], tilt_deg * DEG, (lat,), standoff, np.full(3, np.nan),
                                   np.full(3, np.nan)))
    return plans


def tilts_within(max_rotation: float, tilts_deg: tuple[float, ...] = HOVER_TILTS) -> tuple[float, ...]:
    """The hover's candidate tilts (deg) clipped to ``max_rotation`` rad (a rig's largest turn
    of one move: no hover pose is then turned further than that from facing the sticker).
    Raises `ConfigError` if that leaves less than `MIN_TILT`."""
    top = round(float(np.degrees(max_rotation)), 6)
    if top < MIN_TILT:
        raise ConfigError(f"max_rotation {top:g} deg leaves the fingertip hover no tilt: it needs the pad "
                          f"tilted at least {MIN_TILT:g} deg from facing the sticker")
    return tuple(sorted({min(t, top) for t in tilts_deg}))
