"""Where the chip sits in the fingertip, as the estimators believe it.

The chip's frame: origin at the Hall plate, z axis pointing *into* the finger
(away from the object the pad faces), x along the pad's x axis. With that
choice a sticker whose magnetization points out of its face toward the pad
reads a positive Bz, as in the paper.

The truth (the chip's real mounting offset and tilt, the scene's
``[sensor.imperfection]``) lives in the simulation; a fingertip calibration
(``magsticker.calibrate.fingertip``) measures it and gives a `FingertipGeometry` with
those corrections, which every estimator applies.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ..robots.pose import Pose

#: chip axes in pad coordinates: x_chip = x_pad, y_chip = -y_pad, z_chip = -z_pad
CHIP_IN_PAD_ROTATION = np.diag([1.0, -1.0, -1.0])
#: how far an uncalibrated chip may sit from its nominal place: sd per axis, m (printing and
#: soldering tolerances of a 3D-printed fingertip: a few tenths of a millimetre)
MOUNT_OFFSET_SD = 0.2e-3
#: and its tilt: sd per axis, rad (a degree or two)
MOUNT_TILT_SD = np.radians(1.0)


@dataclass(frozen=True)
class FingertipGeometry:
    """The chip's pose in the fingertip pad frame.

    Attributes:
        depth: chip centre below the pad surface, m (the paper: 2 mm).
        offset: (3,) correction of the chip position in pad coordinates, m.
        rotation: (3, 3) correction of the chip orientation (applied in the chip frame).
        offset_sd: (3,) how uncertain ``offset`` is, m, pad axes (the nominal mounting
            tolerance without a calibration; with one, its sd and what it cannot see).
        tilt_sd: (3,) how uncertain ``rotation`` is, rad, as a rotation vector.
    """

    depth: float = 0.002
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    offset_sd: np.ndarray = field(default_factory=lambda: np.full(3, MOUNT_OFFSET_SD))
    tilt_sd: np.ndarray = field(default_factory=lambda: np.full(3, MOUNT_TILT_SD))

    def chip_in_pad(self) -> Pose:
        """The chip's pose in the pad frame (m), corrections included."""
        p = np.array([0.0, 0.0, -self.depth]) + np.asarray(self.offset, float)
        return Pose(p, CHIP_IN_PAD_ROTATION @ np.asarray(self.rotation, float))

    def chip_positions(self, pad_positions: ArrayLike, pad_rotation: np.ndarray) -> np.ndarray:
        """Chip positions (N, 3) m in the base frame for pad positions (N, 3) and one rotation."""
        c = self.chip_in_pad()
        return np.asarray(pad_positions, float) + pad_rotation @ c.position

    def chip_rotation(self, pad_rotation: ArrayLike) -> np.ndarray:
        """Chip orientation (3, 3) in the base frame for a pad orientation."""
        return np.asarray(pad_rotation, float) @ self.chip_in_pad().rotation
