"""Homogeneously magnetized cuboids in their own frame: the surface-charge closed form
(Yang 1990, Engel-Herbert 2005, Camacho 2013), evaluated in one octant by symmetry to avoid
indeterminate forms along edge extensions (Cichon 2019), as magpylib does.
"""

from __future__ import annotations

import numpy as np

from .compile import _EDGE_RTOL, _jit


@_jit
def _cuboid_octant(x, y, z, a, b, c, px, py, pz):  # 61 lines: one closed form, kept whole as published
    """B of a cuboid for an observer with x >= 0, y <= 0, z <= 0 (half sides a, b, c)."""
    xma, xpa = x - a, x + a
    ymb, ypb = y - b, y + b
    zmc, zpc = z - c, z + c
    xma2, xpa2 = xma * xma, xpa * xpa
    ymb2, ypb2 = ymb * ymb, ypb * ypb
    zmc2, zpc2 = zmc * zmc, zpc * zpc
    mmm = np.sqrt(xma2 + ymb2 + zmc2)
    pmp = np.sqrt(xpa2 + ymb2 + zpc2)
    pmm = np.sqrt(xpa2 + ymb2 + zmc2)
    mmp = np.sqrt(xma2 + ymb2 + zpc2)
    mpm = np.sqrt(xma2 + ypb2 + zmc2)
    ppp = np.sqrt(xpa2 + ypb2 + zpc2)
    ppm = np.sqrt(xpa2 + ypb2 + zmc2)
    mpp = np.sqrt(xma2 + ypb2 + zpc2)

    ff2x = np.log((xma + mmm) * (xpa + ppm) * (xpa + pmp) * (xma + mpp)) - np.log(
        (xpa + pmm) * (xma + mpm) * (xma + mmp) * (xpa + ppp)
    )
    ff2y = np.log((-ymb + mmm) * (-ypb + ppm) * (-ymb + pmp) * (-ypb + mpp)) - np.log(
        (-ymb + pmm) * (-ypb + mpm) * (ymb - mmp) * (ypb - ppp)
    )
    ff2z = np.log((-zmc + mmm) * (-zmc + ppm) * (-zpc + pmp) * (-zpc + mpp)) - np.log(
        (-zmc + pmm) * (zmc - mpm) * (-zpc + mmp) * (zpc - ppp)
    )
    ff1x = (
        np.arctan2(ymb * zmc, xma * mmm)
        - np.arctan2(ymb * zmc, xpa * pmm)
        - np.arctan2(ypb * zmc, xma * mpm)
        + np.arctan2(ypb * zmc, xpa * ppm)
        - np.arctan2(ymb * zpc, xma * mmp)
        + np.arctan2(ymb * zpc, xpa * pmp)
        + np.arctan2(ypb * zpc, xma * mpp)
        - np.arctan2(ypb * zpc, xpa * ppp)
    )
    ff1y = (
        np.arctan2(xma * zmc, ymb * mmm)
        - np.arctan2(xpa * zmc, ymb * pmm)
        - np.arctan2(xma * zmc, ypb * mpm)
        + np.arctan2(xpa * zmc, ypb * ppm)
        - np.arctan2(xma * zpc, ymb * mmp)
        + np.arctan2(xpa * zpc, ymb * pmp)
        + np.arctan2(xma * zpc, ypb * mpp)
        - np.arctan2(xpa * zpc, ypb * ppp)
    )
    ff1z = (
        np.arctan2(xma * ymb, zmc * mmm)
        - np.arctan2(xpa * ymb, zmc * pmm)
        - np.arctan2(xma * ypb, zmc * mpm)
        + np.arctan2(xpa * ypb, zmc * ppm)
        - np.arctan2(xma * ymb, zpc * mmp)
        + np.arctan2(xpa * ymb, zpc * pmp)
        + np.arctan2(xma * ypb, zpc * mpp)
        - np.arctan2(xpa * ypb, zpc * ppp)
    )
    k = 1.0 / (4.0 * np.pi)
    bx = (px * ff1x + py * ff2z + pz * ff2y) * k
    by = (px * ff2z + py * ff1y - pz * ff2x) * k
    bz = (px * ff2y - py * ff2x + pz * ff1z) * k
    return bx, by, bz


@_jit
def _on_cuboid_edge(x, y, z, a, b, c):
    """True where the observer lies on an edge of the cuboid (half sides a, b, c)."""
    dx, dy, dz = abs(x) - a, abs(y) - b, abs(z) - c
    sx, sy, sz = abs(dx) < _EDGE_RTOL * a, abs(dy) < _EDGE_RTOL * b, abs(dz) < _EDGE_RTOL * c
    ix, iy, iz = dx < _EDGE_RTOL * a, dy < _EDGE_RTOL * b, dz < _EDGE_RTOL * c
    return (sy and sz and ix) or (sx and sz and iy) or (sx and sy and iz)


@_jit
def _cuboid_point(x, y, z, a, b, c, px, py, pz):
    """B (T) at one local point (m) of a cuboid with half sides a, b, c (m)."""
    if px == 0.0 and py == 0.0 and pz == 0.0:
        return 0.0, 0.0, 0.0
    if a * b * c == 0.0 or _on_cuboid_edge(x, y, z, a, b, c):
        return 0.0, 0.0, 0.0
    # mirror into the octant x >= 0, y <= 0, z <= 0; the field mirrors back
    fx = -1.0 if x < 0.0 else 1.0
    fy = -1.0 if y > 0.0 else 1.0
    fz = -1.0 if z > 0.0 else 1.0
    bx, by, bz = _cuboid_octant(fx * x, fy * y, fz * z, a, b, c, fx * px, fy * py, fz * pz)
    return fx * bx, fy * by, fz * bz


@_jit
def cuboid_B(points, a, b, c, polarization):
    """B of a homogeneously polarized cuboid, local frame.

    Args:
        points: (N, 3) observers in the cuboid frame (origin at the centre,
            sides along x, y, z), m.
        a, b, c: full side lengths along local x, y, z, m.
        polarization: (3,) J in the local frame, T.

    Returns:
        (N, 3) flux density, T.
    """
    n = points.shape[0]
    out = np.empty((n, 3))
    px, py, pz = polarization[0], polarization[1], polarization[2]
    for i in range(n):
        bx, by, bz = _cuboid_point(
            points[i, 0], points[i, 1], points[i, 2], 0.5 * a, 0.5 * b, 0.5 * c, px, py, pz
        )
        out[i, 0] = bx
        out[i, 1] = by
        out[i, 2] = bz
    return out
