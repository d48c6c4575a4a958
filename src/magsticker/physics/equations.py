"""The paper's equations as plain vectorized functions, SI units.

- Eq. 2: on-axis field of a disc sticker at a distance above its face.
- Eq. 3: the remanence from the field measured on the face.
- Eq. 4: the Gaussian a lateral scan is fitted with.

Eq. 2 is exact for a uniformly magnetized disc: it equals the closed-form
kernel (``kernels.cylinder_axial_B``) on the axis.
"""

from __future__ import annotations

import numpy as np

from ..units import MU0


def bz_on_axis(z, remanence, radius, thickness):
    """Eq. 2: axial field on the axis of a disc, T.

    Bz(z) = Br/2 * ((z + T)/sqrt(R^2 + (z + T)^2) - z/sqrt(R^2 + z^2)).

    Args:
        z: distance above the face, m (array or number; 0 on the face).
        remanence: Br = mu0 * M through the thickness, T.
        radius: disc radius R, m.
        thickness: disc thickness T, m.

    Returns:
        Bz, T, shaped like ``z``.
    """
    z = np.asarray(z, dtype=float)
    zt = z + thickness
    r2 = radius * radius
    return 0.5 * remanence * (zt / np.sqrt(r2 + zt * zt) - z / np.sqrt(r2 + z * z))


def remanence_from_surface(bz0, radius, thickness):
    """Eq. 3: remanence from the field on the face's centre, T.

    Br = 2 sqrt(R^2 + T^2) / T * Bz(0).

    Args:
        bz0: axial field measured on the centre of the face, T.
        radius: disc radius R, m.
        thickness: disc thickness T, m.

    Returns:
        Br, T.
    """
    return 2.0 * np.sqrt(radius * radius + thickness * thickness) / thickness * np.asarray(bz0, dtype=float)


def distance_from_bz(bz, remanence, radius, thickness, tol=1e-12):
    """Eq. 2 inverted: distance above the face (m) at which the axis reads ``bz``.

    Eq. 2 falls strictly with distance, so the inverse is unique. A reading at or
    above the face's value gives 0; a reading at or below zero gives inf.

    Args:
        bz: axial field(s) on the axis, T.
        remanence: Br, T (positive).
        radius: disc radius, m.
        thickness: disc thickness, m.
        tol: bracket width at which bisection stops, m.

    Returns:
        distance(s), m, shaped like ``bz``.
    """
    bz = np.asarray(bz, dtype=float)
    lo = np.zeros(bz.shape)
    hi = np.full(bz.shape, radius + thickness)
    valid = (bz > 0.0) & (bz < bz_on_axis(0.0, remanence, radius, thickness))
    while True:  # widen until the field at hi is below the reading
        grow = valid & (bz_on_axis(hi, remanence, radius, thickness) > bz)
        if not np.any(grow):
            break
        hi = np.where(grow, 2.0 * hi, hi)
    while np.any(valid & (hi - lo > tol)):
        mid = 0.5 * (lo + hi)
        above = bz_on_axis(mid, remanence, radius, thickness) > bz
        lo = np.where(above, mid, lo)
        hi = np.where(above, hi, mid)
    d = 0.5 * (lo + hi)
    d = np.where(bz <= 0.0, np.inf, d)
    return np.where(bz >= bz_on_axis(0.0, remanence, radius, thickness), 0.0, d)


def gaussian(x, bz, mu, sigma, be):
    """Eq. 4: the Gaussian profile of a lateral scan, T.

    B_i = Bz * exp(-0.5 ((x_i - mu)/sigma)^2) + Be.

    Args:
        x: positions along the scan, m.
        bz: peak height above the background, T.
        mu: position of the peak, m.
        sigma: width, m.
        be: background (ambient) field, T.

    Returns:
        B, T, shaped like ``x``.
    """
    u = (np.asarray(x, dtype=float) - mu) / sigma
    return bz * np.exp(-0.5 * u * u) + be


def gaussian_jacobian(x, bz, mu, sigma, be):
    """Derivatives of Eq. 4 with respect to (bz, mu, sigma, be).

    Args: as :func:`gaussian` (x, mu, sigma in m; bz, be in T).

    Returns:
        (N, 4) array: dB/dbz (1), dB/dmu (T/m), dB/dsigma (T/m), dB/dbe (1).
    """
    x = np.atleast_1d(np.asarray(x, dtype=float))
    d = x - mu
    e = np.exp(-0.5 * (d / sigma) ** 2)
    return np.column_stack(
        (e, bz * e * d / sigma**2, bz * e * d * d / sigma**3, np.ones_like(x))
    )


def dipole_moment_disc(remanence, radius, thickness):
    """Magnetic moment of a uniformly magnetized disc, m = Br/mu0 * V, A m^2.

    Args:
        remanence: Br, T.
        radius: m.
        thickness: m.

    Returns:
        |m|, A m^2 (directed along the magnetization).
    """
    return np.asarray(remanence, dtype=float) / MU0 * np.pi * radius * radius * thickness
