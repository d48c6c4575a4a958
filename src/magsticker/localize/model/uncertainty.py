"""What a fit's own covariance leaves out: where the chip really sits in the fingertip.

An error in the chip's place moves every estimate by the same amount: an offset delta of the
chip (pad axes) shifts the estimated face by delta; a tilt theta about a pad axis parallel
to the face turns the field pattern the chip reads, which a fit explains by a source moved
sideways by about h theta, h being the chip's height over the face during the passes. The
covariance a localization reports is the fit's plus these, with the geometry's own sds
(the nominal mounting tolerance without a fingertip calibration, the calibration's sds
with one), plus a floor per axis for the model's own error (``model_floor``, m).
"""

from __future__ import annotations

import numpy as np

from ...sensors.geometry import FingertipGeometry
from ..scan import Scan


def mounting_covariance(geometry: FingertipGeometry, scans: list[Scan], center: np.ndarray,
                        normal: np.ndarray) -> np.ndarray:
    """(3, 3) covariance of the face centre, m^2 (arm frame), from the chip's mounting."""
    if not scans:
        return np.zeros((3, 3))
    rot = scans[-1].pad_rotation  # the passes keep one orientation
    pads = np.concatenate([s.pad_position for s in scans])
    n = normal / np.linalg.norm(normal)
    height = float(np.mean((pads - center) @ n)) + geometry.depth
    cov = rot @ np.diag(np.asarray(geometry.offset_sd, float) ** 2) @ rot.T
    tilt = np.asarray(geometry.tilt_sd, float)
    # a tilt about the pad's x moves the source along the pad's y, and the reverse
    lateral = rot @ np.diag([(height * tilt[1]) ** 2, (height * tilt[0]) ** 2, 0.0]) @ rot.T
    return cov + lateral


def reported_covariance(fit_covariance: np.ndarray, geometry: FingertipGeometry, scans: list[Scan],
                        center: np.ndarray, normal: np.ndarray, frame: np.ndarray,
                        model_floor: np.ndarray) -> np.ndarray:
    """The fit's covariance, the mounting's, and the model floor (sticker axes ``frame``)."""
    floor = frame @ np.diag(np.asarray(model_floor, float) ** 2) @ frame.T
    return fit_covariance + mounting_covariance(geometry, scans, center, normal) + floor
