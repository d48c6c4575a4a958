"""The fingertip calibration on the arm, `calibrate_fingertip`: localize the sticker, hover
and turn (`plan`, `hover`), fit (`joint_fit`), check against the targets, in a budget of arm
time. Lengths m, angles rad, times s."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ...errors import CalibrationError
from ...localize.common import noise_sd
from ...localize.scan import Scan
from ...robots.base import Arm
from ...sensors.base import Magnetometer
from ...sensors.geometry import FingertipGeometry
from ...sensors.mlx90393 import MLX90393Settings
from ...spec.sticker import StickerSpec
from ...units import DEG, MM, UT
from ..localizer import ModelLocalizer
from ..quiet import quiet_sensor
from .calibration import FingertipCalibration
from .hover import record
from .joint_fit import FingertipFit, fit
from .plan import HOVER_LATERALS, HOVER_TILTS, plan_hover

#: the calibration's targets: every offset axis within (m), every tilt component within (rad)
OFFSET_TARGET = 0.05 * MM
TILT_TARGET = 0.3 * DEG
#: arm motion the whole calibration may take (the target: under 60 s), s
TIME_BUDGET = 58.0
#: arm time kept for the move to the hover's first point and the turn back at its end, s
HOVER_MARGIN = 2.0


def calibrate_fingertip(arm: Arm, mag: Magnetometer, sticker: StickerSpec,
                        geometry: FingertipGeometry | None = None,
                        progress: Callable[[int, int], None] | None = None, time_budget: float = TIME_BUDGET,
                        hover_settings: str | MLX90393Settings | None = "quiet", dwell: float = 0.1,
                        tilts_deg: tuple[float, ...] = HOVER_TILTS, laterals: tuple[float, ...] = HOVER_LATERALS,
                        two_points: bool | None = None, yaw_span_deg: float | None = None,
                        azimuth_span_deg: float | None = None) -> FingertipCalibration:
    """The whole procedure in ``time_budget`` s of arm time, over the one ``sticker`` the pad
    starts near; ``geometry``: the nominal fingertip's (default `FingertipGeometry()`);
    ``progress(done, total)`` after each pose; ``dwell`` s per pose; ``tilts_deg``,
    ``laterals``, ``two_points``: the hover's candidates, ``yaw_span_deg`` its wrist swing and
    ``azimuth_span_deg`` the span of its tilt directions (`plan_hover`).

    ``hover_settings``: the chip settings of the still hover (`calibrate.quiet.quiet_sensor`):
    "quiet" (the quietest the sample rate allows, if the magnetometer can switch while
    streaming; the result says when it could not), an ``MLX90393Settings`` (an error if it
    cannot), or None (as it streams). Switched back afterwards, whatever happens.

    Raises `CalibrationError` when the data cannot support a calibration (no sticker, a fit
    that does not explain the data, an offset left undetermined); nothing is written."""
    geometry = geometry or FingertipGeometry()
    t0 = arm.now()
    localizer = ModelLocalizer(geometry=geometry)
    loc = localizer.localize(arm, mag, sticker)
    if not loc.ok:
        raise CalibrationError(f"fingertip calibration needs the sticker localized first: {loc.status}, {loc.reason}")
    passes = list(loc.scans)
    sigma = noise_sd(np.concatenate([s.field for s in passes]))
    streamed = mag.settings
    with quiet_sensor(mag, hover_settings) as used:
        if used.switched and streamed is not None and mag.settings is not None:
            sigma = sigma * mag.settings.noise_sd / streamed.noise_sd
        left = t0 + time_budget - arm.now() - HOVER_MARGIN
        plan = plan_hover(sticker, loc.center, geometry.depth, sigma, left, dwell=dwell, tilts_deg=tilts_deg,
                          laterals=laterals, two_points=two_points, yaw_span_deg=yaw_span_deg,
                          azimuth_span_deg=azimuth_span_deg)
        legs: list[list[Scan]] = record(arm, mag, sticker, plan, geometry.depth, deadline=t0 + time_budget,
                                        dwell=dwell, progress=progress)
    f = fit(passes, legs, sticker, geometry.depth, loc.center)
    motion = arm.now() - t0
    _check(f)
    return FingertipCalibration(geometry.depth, f.offset, f.rotation, f.offset_sd, f.tilt_sd, f.rms, motion,
                                used.description)


def _check(f: FingertipFit) -> None:
    """Refuse a fit that does not explain the data, or leaves the chip's pose undetermined
    (any sd over the targets)."""
    if f.norm_rms > 4.0 and f.rms > 0.06 * f.signal_rms:
        raise CalibrationError(
            f"the fit does not explain the data (residual {f.rms / UT:.1f} uT RMS, {f.norm_rms:.1f} noise "
            "sds): did the sticker move, or is something magnetic nearby? Nothing was written")
    if np.max(f.offset_sd) > OFFSET_TARGET or np.max(f.tilt_sd) > TILT_TARGET:
        raise CalibrationError(
            f"the data leave the chip's pose undetermined (sd {np.round(f.offset_sd / MM, 3).tolist()} mm, "
            f"{np.round(f.tilt_sd / DEG, 2).tolist()} deg): use a stronger sticker, or allow more time")
