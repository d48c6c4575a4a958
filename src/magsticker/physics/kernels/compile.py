"""How every kernel is compiled (numba, IEEE semantics, cached on disk) and the tolerances they share.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ...units import MU0

_CEL_TOL = 1e-8  # AGM convergence is quadratic: this gives full double precision


_CEL_MAX_ITER = 64  # a bound on the AGM rounds, so no input can loop forever


_EDGE_RTOL = 1e-15  # relative distance to count as "on an edge" (magpylib's choice)


_DIPOLE_K = MU0 / (4.0 * np.pi)  # T m / A


# IEEE semantics (x/0 -> inf, no Python exception checks), compiled once, cached on disk
_jit = njit(cache=True, error_model="numpy")
