"""The model fit's unknowns: where each sits in the solver's vector, its unit, its box.

The solver works in scaled units (mm, rad, log, uT, ms, uT/cm) so that every parameter
moves by about one per step; `Parameters` names the entries of that vector.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: the face centre relative to the samples' mean pad position, sticker frame (u, v, n), mm
OFFSET = slice(0, 3)
#: the face's tilt about the nominal u and v axes, rad
TILT = slice(3, 5)
#: log of the remanence over the nominal
STRENGTH = 5
#: the ambient field in the chip frame at the samples' mean position, uT
AMBIENT = slice(6, 9)
#: the sensor's latency, ms (fixed unless fitted)
LATENCY = 9
#: the ambient field's gradient in `GRADIENT_BASIS`, uT/cm (fixed unless fitted)
GRADIENT = slice(10, 15)
N_PARAMETERS = 15

#: largest step of one iteration per parameter, in the units above
MAX_STEP = np.array([5.0, 5.0, 5.0, 0.1, 0.1, 0.3, 50.0, 50.0, 50.0, 10.0, 2.0, 2.0, 2.0, 2.0, 2.0])
#: the parameters' box, in the units above
LOWER = np.r_[-80, -80, -80, -0.35, -0.35, np.log(0.3), -2000, -2000, -2000, -20.0, -np.full(5, 5.0)]
UPPER = np.r_[80, 80, 80, 0.35, 0.35, np.log(3.0), 2000, 2000, 2000, 80.0, np.full(5, 5.0)]
#: forward-difference steps of the parameters that move the sticker or the samples
DIFFERENCE_STEPS = {0: 1e-3, 1: 1e-3, 2: 1e-3, 3: 1e-5, 4: 1e-5, LATENCY: 1e-2}
#: the parameters that make a compiled kernel's set (`fast_field.sensed_sets`): centre, tilts, latency
SET_OF = np.array([0, 1, 2, 3, 4, LATENCY])

#: a basis of the symmetric traceless 3 x 3 matrices: the gradient of a curl- and
#: divergence-free field (the ambient, away from its sources) has five degrees of freedom
GRADIENT_BASIS = np.array([
    [[1, 0, 0], [0, 0, 0], [0, 0, -1]], [[0, 0, 0], [0, 1, 0], [0, 0, -1]],
    [[0, 1, 0], [1, 0, 0], [0, 0, 0]], [[0, 0, 1], [0, 0, 0], [1, 0, 0]],
    [[0, 0, 0], [0, 0, 1], [0, 1, 0]]], float)
#: the unit of the gradient parameters, T/m per unit (1 uT/cm)
GRADIENT_UNIT = 1e-4


@dataclass(frozen=True)
class Parameters:
    """One point of the fit, in the solver's units (see the layout above).

    Attributes:
        offset: (3,) face centre relative to the fit's origin, sticker frame, mm.
        tilt: (2,) about u and v, rad.
        log_strength: log of the remanence over the nominal.
        ambient: (3,) chip-frame ambient field at the origin, uT.
        latency: ms.
        gradient: (5,) ambient gradient in `GRADIENT_BASIS`, uT/cm.
    """

    offset: np.ndarray
    tilt: np.ndarray
    log_strength: float
    ambient: np.ndarray
    latency: float
    gradient: np.ndarray

    def vector(self) -> np.ndarray:
        """(N_PARAMETERS,) the solver's vector."""
        return np.r_[self.offset, self.tilt, self.log_strength, self.ambient, self.latency, self.gradient]

    @classmethod
    def from_vector(cls, x: np.ndarray) -> Parameters:
        x = np.array(x, float)
        return cls(x[OFFSET], x[TILT], float(x[STRENGTH]), x[AMBIENT], float(x[LATENCY]), x[GRADIENT])
