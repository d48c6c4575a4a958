"""Unit conversions at the edges.

Everything inside magsticker is SI: metres, tesla, newtons, seconds, radians.
Human units (mm, uT, degrees, kPa, mm/min) appear only in scene files, on the
command line, in JSON reports and in plots, and are converted here, once.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

MM = 1e-3  #: one millimetre in metres
UT = 1e-6  #: one microtesla in tesla
MT = 1e-3  #: one millitesla in tesla
KPA = 1e3  #: one kilopascal in pascal
DEG = np.pi / 180.0  #: one degree in radians
MM_PER_MIN = 1e-3 / 60.0  #: one mm/min in m/s
MU0 = 4e-7 * np.pi  #: vacuum permeability, T m / A (the classical value; CODATA differs by 5.5e-10)


def mm(x: ArrayLike) -> np.ndarray:
    """Millimetres to metres."""
    return np.asarray(x, dtype=np.float64) * MM


def to_mm(x: ArrayLike) -> np.ndarray:
    """Metres to millimetres."""
    return np.asarray(x, dtype=np.float64) / MM


def ut(x: ArrayLike) -> np.ndarray:
    """Microtesla to tesla."""
    return np.asarray(x, dtype=np.float64) * UT


def to_ut(x: ArrayLike) -> np.ndarray:
    """Tesla to microtesla."""
    return np.asarray(x, dtype=np.float64) / UT
