"""Axially magnetized cylinders and rings in their own frame (Derby & Olbert, Am. J. Phys. 78
(2010) 229, as in magpylib's ``magnet_cylinder_axial_Bfield``); a ring is the outer cylinder
minus the inner one. Points in m, polarization in T, B in T.
"""

from __future__ import annotations

import numpy as np

from .compile import _EDGE_RTOL, _jit
from .special import cel_pair


@_jit
def _cylinder_unit(r, z, z0):
    """(B_rho, B_z) of a cylinder of unit radius and unit polarization.

    r, z: observer's radial and axial coordinates over the radius; z0: half
    height over the radius (all dimensionless). Derby & Olbert 2010.
    """
    zph = z + z0
    zmh = z - z0
    dpr = 1.0 + r
    dmr = 1.0 - r
    sq0 = np.sqrt(zmh * zmh + dpr * dpr)
    sq1 = np.sqrt(zph * zph + dpr * dpr)
    k1 = np.sqrt((zph * zph + dmr * dmr) / (zph * zph + dpr * dpr))
    k0 = np.sqrt((zmh * zmh + dmr * dmr) / (zmh * zmh + dpr * dpr))
    gamma = dmr / dpr
    g2 = gamma * gamma
    r1, z1 = cel_pair(k1, 1.0, 1.0, -1.0, g2, 1.0, gamma)
    r0, z0_ = cel_pair(k0, 1.0, 1.0, -1.0, g2, 1.0, gamma)
    b_rho = (r1 / sq1 - r0 / sq0) / np.pi
    b_z = (zph * z1 / sq1 - zmh * z0_ / sq0) / dpr / np.pi
    return b_rho, b_z


@_jit
def _cylinder_point(x, y, z, radius, half_height, polarization):
    """B (T) at one local point (m) of an axially magnetized cylinder."""
    rho = np.sqrt(x * x + y * y)
    r = rho / radius
    zz = z / radius
    z0 = half_height / radius
    if polarization == 0.0:
        return 0.0, 0.0, 0.0
    if abs(r - 1.0) <= _EDGE_RTOL and abs(abs(zz) - z0) <= _EDGE_RTOL * z0:
        return 0.0, 0.0, 0.0  # on an edge: the field diverges (magpylib returns 0)
    b_rho, b_z = _cylinder_unit(r, zz, z0)
    if rho == 0.0:
        return 0.0, 0.0, b_z * polarization
    f = b_rho * polarization / rho
    return f * x, f * y, b_z * polarization


@_jit
def _ring_point(x, y, z, inner_radius, outer_radius, half_height, polarization):
    bx, by, bz = _cylinder_point(x, y, z, outer_radius, half_height, polarization)
    if inner_radius > 0.0:
        ix, iy, iz = _cylinder_point(x, y, z, inner_radius, half_height, polarization)
        bx -= ix
        by -= iy
        bz -= iz
    return bx, by, bz


@_jit
def cylinder_axial_B(points, radius, height, polarization):
    """B of an axially magnetized cylinder (disc), local frame.

    Args:
        points: (N, 3) observers in the magnet frame (origin at the centre,
            axis z), m.
        radius: cylinder radius, m.
        height: cylinder height (thickness), m.
        polarization: J = mu0 * M along +z, T (the paper's remanence Br).

    Returns:
        (N, 3) flux density, T.
    """
    n = points.shape[0]
    out = np.empty((n, 3))
    h2 = 0.5 * height
    for i in range(n):
        bx, by, bz = _cylinder_point(points[i, 0], points[i, 1], points[i, 2], radius, h2, polarization)
        out[i, 0] = bx
        out[i, 1] = by
        out[i, 2] = bz
    return out


@_jit
def ring_axial_B(points, inner_radius, outer_radius, height, polarization):
    """B of an axially magnetized ring (outer cylinder minus inner), local frame.

    Args:
        points: (N, 3) observers in the magnet frame (origin at the centre,
            axis z), m.
        inner_radius: hole radius, m (0 gives a disc).
        outer_radius: outer radius, m.
        height: ring height (thickness), m.
        polarization: J along +z, T.

    Returns:
        (N, 3) flux density, T.
    """
    n = points.shape[0]
    out = np.empty((n, 3))
    h2 = 0.5 * height
    for i in range(n):
        bx, by, bz = _ring_point(
            points[i, 0], points[i, 1], points[i, 2], inner_radius, outer_radius, h2, polarization
        )
        out[i, 0] = bx
        out[i, 1] = by
        out[i, 2] = bz
    return out
