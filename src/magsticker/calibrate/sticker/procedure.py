"""The registration on the arm, `register_sticker`: an ordinary localization, a raster of
passes at two standoffs (`raster`, `record`), two more ordinary localizations from other
starts (the strength identification will see), for a disc a touch of its face
(`calibrate.touch`), then the fit (`sticker.fit`). Lengths m, times s."""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from ...errors import CalibrationError
from ...localize.common import line_scan, move_in_steps
from ...localize.scan import Scan
from ...robots.base import Arm
from ...sensors.base import Magnetometer
from ...sensors.geometry import FingertipGeometry
from ...sensors.mlx90393 import MLX90393Settings
from ...spec.sticker import StickerSpec
from ...units import MM
from ..identify import seen_strength
from ..localizer import ModelLocalizer, fitted_remanence
from ..quiet import quiet_sensor
from ..registered import RegisteredSticker
from ..touch import FaceTouch, touch_face
from .fit import fit_registration

#: lateral start offsets (u, v) of the registration's extra ordinary localizations, m, at
#: the first localization's standoff
VIEW_STARTS = ((6 * MM, -6 * MM), (-6 * MM, 6 * MM))


class Pass(NamedTuple):
    """One registration pass: its ``middle`` (3,) m and ``direction`` (3,), unit."""

    middle: np.ndarray
    direction: np.ndarray


def raster(spec: StickerSpec, center: np.ndarray, standoffs: tuple[float, float] = (5 * MM, 9 * MM)) -> list[Pass]:
    """The registration passes over the face centred at ``center`` (3,) m, in order,
    serpentine: five along u at the first of ``standoffs`` (m, pad above the face) over
    +-0.7 of the sticker's half-size, three along v at the second over +-0.6, then the
    first again (a sticker that moved shows as a shift of it)."""
    u, v, n = spec.frame.T
    E = spec.extent
    out = []
    for k, off in enumerate(np.linspace(-0.7, 0.7, 5) * E):
        out.append(Pass(center + n * standoffs[0] + v * off, u * (1 if k % 2 == 0 else -1)))
    for k, off in enumerate(np.linspace(-0.6, 0.6, 3) * E):
        out.append(Pass(center + n * standoffs[1] + u * off, v * (1 if k % 2 == 0 else -1)))
    out.append(out[0])  # the repeat: did the sticker move?
    return out


def record(arm: Arm, mag: Magnetometer, spec: StickerSpec, center: np.ndarray, speed: float = 0.025,
           latency: float = 0.0, progress: Callable[[int, int], None] | None = None) -> list[Scan]:
    """Run `raster` over ``center`` at ``speed`` m/s, each pass 2 half-sizes + 20 mm long;
    returns the scans (the last one repeats the first)."""
    plan = raster(spec, center)
    length = 2 * spec.extent + 20 * MM
    scans = []
    for i, (mid, d) in enumerate(plan):
        scans.append(line_scan(arm, mag, mid, d, length, speed, latency, reposition_speed=0.04))
        if progress:
            progress(i + 1, len(plan))
    return scans


def register_sticker(arm: Arm, mag: Magnetometer, name: str, spec: StickerSpec,
                     geometry: FingertipGeometry | None = None, latency: float = 0.0,
                     progress: Callable[[int, int], None] | None = None, max_shift: float = 0.3 * MM,
                     views: tuple[tuple[float, float], ...] = VIEW_STARTS, touch: bool | None = None,
                     sensor_settings: str | MLX90393Settings | None = "quiet") -> RegisteredSticker:
    """The whole procedure: localize, record the raster, localize from the other ``views``,
    touch the face, choose and fit the personal model.

    Args:
        name: the catalog name.
        spec: the sticker as its user knows it (shape, sizes, nominal remanence, face normal).
        geometry: the fingertip calibration's geometry (nominal if None).
        latency: believed sensor latency, s (a starting value; the fit refines it).
        progress: ``progress(done, total)`` after each raster pass.
        max_shift: largest accepted shift between the first pass and its repeat, m.
        views: start offsets (u, v) m of the extra ordinary localizations after the raster;
            with the first one, they measure the strength identification will see
            (``seen_remanence``). Empty: not measured.
        touch: press the pad onto the face to fix its height (`calibrate.touch`); None:
            for a disc (the only shape whose compression the simulation models).
        sensor_settings: the chip's settings for the touch's slow presses (see
            `calibrate.quiet.quiet_sensor`; "quiet" by default, switched back after).
    Raises:
        CalibrationError when the data cannot support a registration; nothing is written.
    """
    if spec.shape == "ring" and spec.magnetization == "radial":
        raise CalibrationError("registration supports discs, axial rings and rectangles, not a ring around a "
                               "tube (radial magnetization)")
    geometry = geometry or FingertipGeometry()
    t0 = arm.now()
    start = arm.pose().position.copy()
    first = ModelLocalizer(geometry=geometry, latency=latency)
    loc = first.localize(arm, mag, spec)
    if not loc.ok:
        raise CalibrationError(f"registration needs the sticker localized first: {loc.status}, {loc.reason}")
    scans = record(arm, mag, spec, loc.center, latency=latency, progress=progress)
    view_scans = [list(loc.scans)] + _other_views(arm, mag, spec, loc.center, start, views, geometry,
                                                         latency)
    if touch is None:
        touch = spec.shape == "disc"
    face: FaceTouch | None = None
    if touch:
        with quiet_sensor(mag, sensor_settings):
            face = touch_face(arm, mag, spec, loc.center, geometry, remanence=fitted_remanence(loc))
    reg = fit_registration(scans, name, spec, loc.center, geometry, arm.now() - t0, max_shift, face=face)
    if views:
        _measure_seen_strength(reg, view_scans, spec, geometry, latency)
    return reg


def _other_views(arm: Arm, mag: Magnetometer, spec: StickerSpec, center: np.ndarray, start: np.ndarray,
                 views: tuple[tuple[float, float], ...], geometry: FingertipGeometry,
                 latency: float) -> list[list[Scan]]:
    """The scans of an ordinary localization from each of ``views`` (offsets (u, v) m from
    the face ``center``, at the first start's height above it, at least 5 mm); those that
    fail are left out."""
    u, v, n = spec.frame.T
    height = max((start - center) @ n, 5 * MM)
    out = []
    for du, dv in views:
        move_in_steps(arm, center + n * height + u * du + v * dv, 0.04)
        other = ModelLocalizer(geometry=geometry, latency=latency).localize(arm, mag, spec)
        if other.ok:
            out.append(list(other.scans))
    return out


def _measure_seen_strength(reg: RegisteredSticker, view_scans: list[list[Scan]], spec: StickerSpec,
                           geometry: FingertipGeometry, latency: float) -> None:
    """Set ``reg``'s ``seen_remanence`` (and its sd) from two or more localizations' scans."""
    seen = [x for x in (seen_strength(vs, spec, reg, geometry, latency) for vs in view_scans) if x is not None]
    if len(seen) >= 2:
        reg.seen_remanence = float(np.mean(seen))
        reg.seen_remanence_sd = float(np.std(seen, ddof=1))
