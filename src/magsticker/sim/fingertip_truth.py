"""The simulated fingertip's truth in the fingertip calibration's terms, for scoring it (the
benchmarks) and for printing it beside the result (``magsticker calibrate fingertip`` in
simulation). No estimator may import this module."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.linalg import polar
from scipy.spatial.transform import Rotation

from ..sensors.geometry import CHIP_IN_PAD_ROTATION
from .fast_world import FastWorld


class FingertipTruth(NamedTuple):
    """The chip's true ``offset`` (3,) m from its nominal place in the pad frame, and its
    effective ``tilt`` (3,) rad (a rotation vector), as `FingertipCalibration` reports them."""

    offset: np.ndarray
    tilt: np.ndarray


def true_fingertip(world: FastWorld) -> FingertipTruth:
    """The chip's offset and its effective tilt as the sensor senses it: the antisymmetric
    part of its cross-axis sensitivity cannot be told from a rotation, so it counts as tilt."""
    st = world.sensor_truth
    U, _ = polar(st.gain_matrix, side="left")  # gain = P @ U
    off = st.chip_in_pad.position - np.array([0.0, 0.0, -world.scene.sensor.depth])
    rot = CHIP_IN_PAD_ROTATION.T @ st.chip_in_pad.rotation @ U.T
    return FingertipTruth(off, Rotation.from_matrix(rot).as_rotvec())
