"""Point dipoles: moments in A m^2, points in m, B in T.
"""

from __future__ import annotations

import numpy as np

from .compile import _DIPOLE_K, _jit


@_jit
def _dipole_point(x, y, z, mx, my, mz):
    """B (T) at (x, y, z) (m, relative to the dipole) of a moment (A m^2)."""
    r2 = x * x + y * y + z * z
    if r2 == 0.0:
        # magpylib's convention: infinite along non-zero moment components
        return (
            np.inf * np.sign(mx) if mx != 0.0 else 0.0,
            np.inf * np.sign(my) if my != 0.0 else 0.0,
            np.inf * np.sign(mz) if mz != 0.0 else 0.0,
        )
    r = np.sqrt(r2)
    inv3 = 1.0 / (r2 * r)
    mr = 3.0 * (mx * x + my * y + mz * z) / r2
    return (
        _DIPOLE_K * (mr * x - mx) * inv3,
        _DIPOLE_K * (mr * y - my) * inv3,
        _DIPOLE_K * (mr * z - mz) * inv3,
    )


@_jit
def dipole_B(points, moment):
    """B of a point dipole at the origin.

    Args:
        points: (N, 3) observers relative to the dipole, m.
        moment: (3,) magnetic moment, A m^2.

    Returns:
        (N, 3) flux density, T (infinite at the dipole itself).
    """
    n = points.shape[0]
    out = np.empty((n, 3))
    for i in range(n):
        bx, by, bz = _dipole_point(points[i, 0], points[i, 1], points[i, 2], moment[0], moment[1], moment[2])
        out[i, 0] = bx
        out[i, 1] = by
        out[i, 2] = bz
    return out
