"""Touching a sticker's face: the geometric reference the field alone cannot give.

A sticker's field fixes where its magnetization is, not where its face is (settled
particles move the magnetic depth by about a twentieth of the thickness). `touch_face`
presses the pad onto the face of a localized disc, down and up, a few times: from the
first touch on, the soft sticker compresses under the pad and |B| at the chip grows more
slowly than on the free approach. `kink` fits each press as

    |B|(s) - |B_free(s)| = a + b s + d h(max(s0 - s, 0)),    h(x) = x - k x^2

(s the pad's height above the localized face, |B_free| the localization's model of the
free approach, k from the nominal disc pressed, `compression_shape`), the face s0 on a
grid. `touch_face` returns a `FaceTouch` or raises `CalibrationError` (too many presses
without contact or without a clear one, presses that disagree). Discs only (the only
shape whose compression is modelled). Lengths m, field T. Why so, and the measured
figures: docs/notes/design-calibrate.md.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import CalibrationError
from ..localize.common import move_in_steps
from ..localize.model.field import StickerFieldModel
from ..localize.scan import Scan, record_scan
from ..physics.compression import PressedDisc, pressed_magnets
from ..robots.base import Arm
from ..robots.pose import facing_rotation
from ..sensors.base import Magnetometer
from ..sensors.geometry import FingertipGeometry
from ..spec.sticker import StickerSpec
from ..units import MM, UT

#: start height of a press above the localized face, m
ABOVE = 0.4 * MM
#: end of a press below the localized face, m (the localization is good to about 0.15 mm;
#: 0.45 mm of a 2 mm elastomer disc is a few newtons at most)
BELOW = 0.45 * MM
#: the later presses are centred on the first's face, at most this far from the localized
#: face, m (so no press ends more than BELOW + this, 0.75 mm, below it: about 9 N on the
#: paper's disc if the localized face is right, and the first press found it wrong); after a
#: search press, up to twice this on the side the search found it (the first press's range
#: saw no clear contact)
RECENTRE_MAX = 0.3 * MM
#: a first press that does not show the contact clearly both ways is followed by one search
#: press shifted this far, m: higher where the field's slope says the pad pressed all along
#: (the face above the localized one, which no hinge shows), else deeper (the face below the
#: first press's reach: the search ends ``BELOW`` + this under the localized face, as a
#: recentred press may)
SEARCH_SHIFT = RECENTRE_MAX
#: press speed, m/s
SPEED = 0.2 * MM
#: a press shows the contact clearly if its hinge term is this many of its sds below zero
MIN_T = 2.0
#: the kink's search grid step, m
GRID_STEP = 2e-6
#: presses whose kinks scatter more than this (sd, m) are refused (the sticker moved)
MAX_SCATTER = 0.2 * MM
#: the arm's repeatability per axis (sd), m: the floor of one touch's sd
ARM_SD = 0.05 * MM
#: the free field's model error, as a shared error of all presses, m (what four presses
#: leave with a perfect arm, see the design note)
MODEL_SD = 0.02 * MM


@dataclass
class Kink:
    """Where one press found the face: ``height`` (m) of the pad above the reference
    face when contact began, its ``sd`` (m), and the hinge's slope (T/m, < 0) with its t."""

    height: float
    sd: float
    slope: float
    t: float


@dataclass
class FaceTouch:
    """The face found by touching: ``height`` (m) above the reference face (the
    localized one) along ``normal``, its ``sd`` (m), each press's `Kink`, and how many
    presses found no face (``missed``; fewer than half are allowed)."""

    height: float
    sd: float
    normal: np.ndarray
    kinks: list[Kink]
    missed: int = 0


def compression_shape(spec: StickerSpec, depth: float, travel: float = 0.6 * MM) -> tuple[float, float]:
    """(a T/m, k 1/m) of the change a h(x), h(x) = x - k x^2, of |B| at a chip ``depth`` m
    behind the pad as the pad compresses the nominal disc ``spec`` by x (its slices thinning
    alike: the force stand's model with no settling and no clumps), fitted over ``travel``."""
    st = PressedDisc(spec.radius, spec.thickness, spec.remanence, 0.0, "top", 1, np.zeros((0, 3)),
                      np.zeros((0, 3)), float(spec.youngs_modulus))
    mech = st.mechanics()
    x = np.linspace(0.0, travel, 7)[1:]
    chip = np.c_[np.zeros((len(x), 2)), depth - x]  # the pad surface at -x, stand frame
    free = np.linalg.norm(pressed_magnets(st, mech, 0.0).field(chip), axis=1)
    pressed = np.array([np.linalg.norm(pressed_magnets(st, mech, xi).field(c[None]))
                        for xi, c in zip(x, chip)])
    d = pressed - free
    # d = a x + b x^2, least squares; k = -b / a
    a, b = np.linalg.lstsq(np.c_[x, x**2], d, rcond=None)[0]
    return float(a), (float(-b / a) if a != 0 else 0.0)


def kink(scan: Scan, center: np.ndarray, normal: np.ndarray, free_field: Callable[[np.ndarray], np.ndarray],
         chip_in_pad: np.ndarray, curvature: float = 0.0) -> Kink:
    """The contact's height in one press ``scan`` (see the module's docstring).

    ``free_field(chip_positions (N, 3)) -> (N, 3)`` T: a model of the free approach;
    ``chip_in_pad`` (3,) m: the chip's position in the pad frame; ``curvature``: k of the
    compression's shape, 1/m (`compression_shape`).
    Raises :class:`CalibrationError` when the press shows no contact."""
    s = (scan.pad_position - center) @ normal
    b = np.linalg.norm(scan.field, axis=1)
    chip = scan.pad_position + scan.pad_rotation @ chip_in_pad
    free = np.linalg.norm(free_field(chip), axis=1)
    base = np.c_[np.ones_like(s), s / MM]
    y = (b - free) / UT
    grid = np.arange(s.min() + 0.05 * MM, s.max() - 0.05 * MM, GRID_STEP)
    if len(s) < 20 or len(grid) < 10:
        raise CalibrationError(f"a press of {len(s)} samples over {np.ptp(s) / MM:.2f} mm is too short to "
                               "find the face")
    sse = np.empty(len(grid))
    fits = []
    for i, s0 in enumerate(grid):
        A = np.c_[base, _hinge(s0 - s, curvature)]
        c, *_ = np.linalg.lstsq(A, y, rcond=None)
        sse[i] = np.sum((A @ c - y) ** 2)
        fits.append((A, c))
    i = int(np.argmin(sse))
    s0 = grid[i]
    A, c = fits[i]
    var = sse[i] / max(len(s) - 4, 1)
    cov = np.linalg.pinv(A.T @ A) * var
    t = c[-1] / np.sqrt(max(cov[-1, -1], 1e-30))
    if not c[-1] < 0 or i in (0, len(grid) - 1):
        raise CalibrationError(
            f"a press saw no contact (the field's slope does not fall anywhere between "
            f"{(s.min() + 0.05 * MM) / MM:+.2f} and {(s.max() - 0.05 * MM) / MM:+.2f} mm of the localized face): "
            "is the sticker there, soft enough, and where the localization put it?")
    # sd from the residual-sum curve: SSE - SSE_min = var at one sd
    near = np.abs(grid - s0) <= 0.05 * MM
    a2 = np.polyfit((grid[near] - s0) / MM, sse[near], 2)[0]
    sd = np.sqrt(var / a2) * MM if a2 > 0 else 0.05 * MM
    return Kink(float(s0), float(sd), float(c[-1] * UT / MM), float(t))


def _free_slope(scan: Scan, center: np.ndarray, normal: np.ndarray,
                free_field: Callable[[np.ndarray], np.ndarray], chip_in_pad: np.ndarray) -> float:
    """d(|B| - |B_free|)/ds over a press, T/m (s the pad's height along ``normal``): about
    zero off the face, minus the compression's slope where the pad presses all along."""
    s = (scan.pad_position - center) @ normal
    chip = scan.pad_position + scan.pad_rotation @ chip_in_pad
    y = np.linalg.norm(scan.field, axis=1) - np.linalg.norm(free_field(chip), axis=1)
    return float(np.polyfit(s, y, 1)[0])


def _clear(kinks: list[Kink]) -> int:
    """How many of ``kinks`` show the contact clearly (hinge ``MIN_T`` sds below zero)."""
    return sum(kk.t <= -MIN_T for kk in kinks)


def _hinge(x: np.ndarray, curvature: float) -> np.ndarray:
    """h(max(x, 0)) in mm: the compression's shape (x in m)."""
    x = np.maximum(x, 0.0)
    return (x - curvature * x**2) / MM


def touch_face(arm: Arm, mag: Magnetometer, spec: StickerSpec, center: np.ndarray,
               geometry: FingertipGeometry | None = None, presses: int = 4, remanence: float | None = None,
               progress: Callable[[int, int], None] | None = None) -> FaceTouch:
    """Press the pad onto the face of the sticker localized at ``center`` (face centre, m,
    arm frame) ``presses`` times, down and up; the face's height above ``center`` along the
    sticker's normal. ``geometry``: the fingertip's (nominal if None); ``remanence``: the
    free approach model's, T (None: the nominal); ``progress(done, total)`` after each
    press down and up. Ends ``ABOVE`` over the face the first press found. If the first
    press does not show the contact clearly both ways, a search press ``SEARCH_SHIFT``
    higher or deeper (the way its field's slope points) takes its place; the presses it
    replaces count in ``missed``, not in the half.

    Raises :class:`CalibrationError` for a sticker that is not a disc, half the presses or
    more without contact, too few showing it clearly, or presses that disagree (the
    sticker moved)."""
    if spec.shape != "disc":
        raise CalibrationError(f"touching the face is supported for disc stickers; {spec.name!r} is a "
                               f"{spec.shape} (its compression is not modelled, so it cannot be checked)")
    geometry = geometry or FingertipGeometry()
    n = spec.normal / np.linalg.norm(spec.normal)
    R = facing_rotation(n)
    model = StickerFieldModel(spec)
    br = spec.remanence if remanence is None else remanence
    free = lambda p: model.field(p, center, spec.frame, br)
    chip = geometry.chip_in_pad().position
    contact_slope, curvature = compression_shape(spec, -chip[2])
    kinks: list[Kink] = []
    missed: list[str] = []  # why each press found no face
    top, bottom = center + n * ABOVE, center - n * BELOW
    move_in_steps(arm, top + n * 2 * MM, 0.02)
    arm.move_to(top, speed=0.005, rotation=R)
    searched: list[str] = []  # the first press's misses and unclear kinks, when a search press followed
    scans: list[Scan] = []

    def press_twice() -> None:  # down to ``bottom``, up to ``top``
        for goal in (bottom, top):
            scans.append(record_scan(arm, mag, goal, speed=SPEED))
            try:
                kinks.append(kink(scans[-1], center, n, free, chip, curvature))
            except CalibrationError as e:  # one noisy press: counted, and the others decide
                missed.append(str(e))

    lo, hi = -RECENTRE_MAX, RECENTRE_MAX  # where the later presses may be centred
    for k in range(presses):
        press_twice()
        if k == 0 and _clear(kinks) < 2:  # the face is not where localized: one search press
            # in contact all along (the face higher: no hinge shows), or never (the face lower)
            higher = all(_free_slope(sc, center, n, free, chip) > -contact_slope / 2 for sc in scans)
            shift = SEARCH_SHIFT if higher else -SEARCH_SHIFT
            searched += missed + [f"an unclear kink at {kk.height / MM:+.2f} mm" for kk in kinks]
            kinks, missed = [], []
            lo, hi = min(2 * shift, 0.0), max(2 * shift, 0.0)  # on the side the search looks
            top, bottom = center + n * (ABOVE + shift), center + n * (shift - BELOW)
            arm.move_to(top, speed=0.005)
            press_twice()
            if not _clear(kinks):
                raise CalibrationError(
                    f"no press saw the face clearly between {(min(shift, 0.0) - BELOW) / MM:+.2f} and "
                    f"{(ABOVE + max(shift, 0.0)) / MM:+.2f} mm of the localized face: is the sticker there, "
                    "soft enough, and where the localization put it?")
        if progress:
            progress(2 * (k + 1), 2 * presses)
        if k == 0:  # centre the later presses on the face the first one found
            found = float(np.clip(np.mean([kk.height for kk in kinks]), lo, hi))
            top, bottom = center + n * (found + ABOVE), center + n * (found - BELOW)
            arm.move_to(top, speed=0.005)
    if len(kinks) <= presses:  # half the 2 * presses or more found no face
        raise CalibrationError(f"{len(missed)} of {2 * presses} presses found no face; the first: {missed[0]}")
    clear = _clear(kinks)
    if 2 * clear < len(kinks):
        raise CalibrationError(f"only {clear} of {len(kinks)} presses show the contact clearly (the field's "
                               f"slope falling by {MIN_T:g} sds): a thin or hard sticker shows too little; "
                               "the registration goes on without a touch only if told (touch=False)")
    h = np.array([kk.height for kk in kinks])
    var = np.array([kk.sd ** 2 for kk in kinks]) + ARM_SD ** 2
    scatter = float(np.std(h, ddof=1)) if len(h) > 1 else 0.0
    if scatter > MAX_SCATTER:
        raise CalibrationError(f"the presses found the face {scatter / MM:.2f} mm apart (sd; allowed "
                               f"{MAX_SCATTER / MM:.2f}): did the sticker move or slip under the pad?")
    w = 1.0 / var
    height = float(np.sum(w * h) / np.sum(w))
    sd = max(float(1.0 / np.sqrt(np.sum(w))), scatter / np.sqrt(len(h)))
    return FaceTouch(height, float(np.hypot(sd, MODEL_SD)), n, kinks, len(searched) + len(missed))
