"""Exact magnet field kernels: compiled (numba), SI, no validation.

Every function takes float64 arrays in SI units (points in m, polarization J = mu0 * M in
T, dipole moments in A m^2) and returns the flux density B in T. Nothing is checked: the
object API in ``physics/magnets.py`` validates, the hot loops of estimators call these
directly. Closed forms: an axially magnetized cylinder (a ring is the outer cylinder minus
the inner one), a cuboid, a point dipole; a point exactly on an edge gives (0, 0, 0).

Frames: a "local" kernel wants points in the magnet's own frame (origin at the body centre,
cylinder axis = z, magnetization +z for discs and rings). A ``*_pose`` kernel wants
base-frame points, the body centre (3,) in the base frame and ``rotation`` (3, 3) mapping
magnet-local vectors to base vectors; it returns base-frame B.

See docs/notes/2026-12-14-field-kernels.md for the closed forms' sources, their precision
near edges and far away, and the speed against magpylib.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..units import MU0

_CEL_TOL = 1e-8  # AGM convergence is quadratic: this gives full double precision
_CEL_MAX_ITER = 64  # a bound on the AGM rounds, so no input can loop forever
_EDGE_RTOL = 1e-15  # relative distance to count as "on an edge" (magpylib's choice)
_DIPOLE_K = MU0 / (4.0 * np.pi)  # T m / A

# IEEE semantics (x/0 -> inf, no Python exception checks), compiled once, cached on disk
_jit = njit(cache=True, error_model="numpy")


# ----------------------------------------------------------------- special function
@_jit
def _cel_prepare(kc, p, c, s):
    """Bulirsch's first step: (p, c, s) made ready for the AGM loop."""
    if p > 0.0:
        p = np.sqrt(p)
        return p, c, s / p
    f = kc * kc
    q = 1.0 - f
    g = 1.0 - p
    f = f - p
    q = q * (s - c * p)
    p = np.sqrt(f / g)
    c = (c - s) / g
    return p, c, -q / (g * g * p) + c * p


@_jit
def cel(kc, p, c, s):
    """Bulirsch's complete elliptic integral, dimensionless.

    cel(kc, p, c, s) = int_0^{pi/2} (c cos^2 t + s sin^2 t) /
    ((cos^2 t + p sin^2 t) sqrt(cos^2 t + kc^2 sin^2 t)) dt.
    Returns NaN for kc == 0 (the integral diverges) and for a non-finite argument (the AGM
    runs at most ``_CEL_MAX_ITER`` rounds; it converges in under 10 for any finite modulus).
    """
    if kc == 0.0 or not (np.isfinite(kc) and np.isfinite(p) and np.isfinite(c) and np.isfinite(s)):
        return np.nan
    p, c, s = _cel_prepare(kc, p, c, s)
    em = 1.0
    qc = abs(kc)
    kk = qc
    for _ in range(_CEL_MAX_ITER):
        g = kk / p
        c, s = c + s / p, 2.0 * (s + c * g)
        p = p + g
        g = em
        em = em + qc
        if abs(g - qc) <= g * _CEL_TOL:
            break
        qc = 2.0 * np.sqrt(kk)
        kk = em * qc
    return 0.5 * np.pi * (s + c * em) / (em * (em + p))


@_jit
def cel_pair(kc, p1, c1, s1, p2, c2, s2):
    """cel(kc, p1, c1, s1) and cel(kc, p2, c2, s2) in one pass.

    The AGM sequence of Bulirsch's algorithm depends on kc alone, so two
    integrals with the same modulus share it (half the square roots).
    """
    if kc == 0.0 or not (np.isfinite(kc) and np.isfinite(p1) and np.isfinite(c1) and np.isfinite(s1)
                         and np.isfinite(p2) and np.isfinite(c2) and np.isfinite(s2)):
        return np.nan, np.nan
    p1, c1, s1 = _cel_prepare(kc, p1, c1, s1)
    p2, c2, s2 = _cel_prepare(kc, p2, c2, s2)
    em = 1.0
    qc = abs(kc)
    kk = qc
    for _ in range(_CEL_MAX_ITER):
        g1 = kk / p1
        c1, s1 = c1 + s1 / p1, 2.0 * (s1 + c1 * g1)
        p1 = p1 + g1
        g2 = kk / p2
        c2, s2 = c2 + s2 / p2, 2.0 * (s2 + c2 * g2)
        p2 = p2 + g2
        g = em
        em = em + qc
        if abs(g - qc) <= g * _CEL_TOL:
            break
        qc = 2.0 * np.sqrt(kk)
        kk = em * qc
    h = 0.5 * np.pi
    return h * (s1 + c1 * em) / (em * (em + p1)), h * (s2 + c2 * em) / (em * (em + p2))


# ------------------------------------------------------------------ cylinder (disc)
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


# -------------------------------------------------------------------------- cuboid
@_jit
def _cuboid_octant(x, y, z, a, b, c, px, py, pz):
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


# -------------------------------------------------------------------------- dipole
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


# ------------------------------------------------------------- fused base-frame kernels
@_jit
def _to_local(p, center, rot):
    """Base point p (3,) to the local frame: rot^T (p - center)."""
    dx, dy, dz = p[0] - center[0], p[1] - center[1], p[2] - center[2]
    return (
        rot[0, 0] * dx + rot[1, 0] * dy + rot[2, 0] * dz,
        rot[0, 1] * dx + rot[1, 1] * dy + rot[2, 1] * dz,
        rot[0, 2] * dx + rot[1, 2] * dy + rot[2, 2] * dz,
    )


@_jit
def _add_to_base(out, i, rot, bx, by, bz):
    """out[i] += rot @ (bx, by, bz)."""
    out[i, 0] += rot[0, 0] * bx + rot[0, 1] * by + rot[0, 2] * bz
    out[i, 1] += rot[1, 0] * bx + rot[1, 1] * by + rot[1, 2] * bz
    out[i, 2] += rot[2, 0] * bx + rot[2, 1] * by + rot[2, 2] * bz


@_jit
def disc_B_pose(points, center, rotation, radius, height, polarization):
    """B of one disc placed in the base frame.

    Args:
        points: (N, 3) observers, base frame, m.
        center: (3,) disc body centre, base frame, m.
        rotation: (3, 3) magnet-local to base rotation (local z = magnetization axis).
        radius: m. height: thickness, m. polarization: J along local +z, T.

    Returns:
        (N, 3) flux density in the base frame, T.
    """
    n = points.shape[0]
    out = np.zeros((n, 3))
    h2 = 0.5 * height
    for i in range(n):
        x, y, z = _to_local(points[i], center, rotation)
        bx, by, bz = _cylinder_point(x, y, z, radius, h2, polarization)
        _add_to_base(out, i, rotation, bx, by, bz)
    return out


@_jit
def ring_B_pose(points, center, rotation, inner_radius, outer_radius, height, polarization):
    """B of one ring placed in the base frame.

    Args:
        points: (N, 3) observers, base frame, m.
        center: (3,) ring body centre, base frame, m.
        rotation: (3, 3) magnet-local to base rotation (local z = ring axis).
        inner_radius, outer_radius: m. height: thickness, m.
        polarization: J along local +z, T.

    Returns:
        (N, 3) flux density in the base frame, T.
    """
    n = points.shape[0]
    out = np.zeros((n, 3))
    h2 = 0.5 * height
    for i in range(n):
        x, y, z = _to_local(points[i], center, rotation)
        bx, by, bz = _ring_point(x, y, z, inner_radius, outer_radius, h2, polarization)
        _add_to_base(out, i, rotation, bx, by, bz)
    return out


@_jit
def cuboid_B_pose(points, center, rotation, a, b, c, polarization_local):
    """B of one cuboid placed in the base frame.

    Args:
        points: (N, 3) observers, base frame, m.
        center: (3,) cuboid body centre, base frame, m.
        rotation: (3, 3) magnet-local to base rotation.
        a, b, c: full side lengths along local x, y, z, m.
        polarization_local: (3,) J in the cuboid's own frame, T.

    Returns:
        (N, 3) flux density in the base frame, T.
    """
    n = points.shape[0]
    out = np.zeros((n, 3))
    px, py, pz = polarization_local[0], polarization_local[1], polarization_local[2]
    for i in range(n):
        x, y, z = _to_local(points[i], center, rotation)
        bx, by, bz = _cuboid_point(x, y, z, 0.5 * a, 0.5 * b, 0.5 * c, px, py, pz)
        _add_to_base(out, i, rotation, bx, by, bz)
    return out


# ---------------------------------------------------------- many elements, summed
@_jit
def discs_B_pose(points, centers, rotations, radii, heights, polarizations):
    """Summed B of K discs placed in the base frame (layers, clumps of a sticker).

    A ring is a disc plus a coaxial disc of the hole's radius with the opposite
    polarization, so rings sum here too.

    Args:
        points: (N, 3) observers, base frame, m.
        centers: (K, 3) body centres, base frame, m.
        rotations: (K, 3, 3) local-to-base rotations.
        radii: (K,) m. heights: (K,) m. polarizations: (K,) J along each local +z, T.

    Returns:
        (N, 3) total flux density in the base frame, T.
    """
    n = points.shape[0]
    out = np.zeros((n, 3))
    for k in range(centers.shape[0]):
        rot = rotations[k]
        h2 = 0.5 * heights[k]
        for i in range(n):
            x, y, z = _to_local(points[i], centers[k], rot)
            bx, by, bz = _cylinder_point(x, y, z, radii[k], h2, polarizations[k])
            _add_to_base(out, i, rot, bx, by, bz)
    return out


@_jit
def cuboids_B_pose(points, centers, rotations, sides, polarizations_local):
    """Summed B of K cuboids placed in the base frame.

    Args:
        points: (N, 3) observers, base frame, m.
        centers: (K, 3) body centres, base frame, m.
        rotations: (K, 3, 3) local-to-base rotations.
        sides: (K, 3) full side lengths along each local x, y, z, m.
        polarizations_local: (K, 3) J in each cuboid's own frame, T.

    Returns:
        (N, 3) total flux density in the base frame, T.
    """
    n = points.shape[0]
    out = np.zeros((n, 3))
    for k in range(centers.shape[0]):
        rot = rotations[k]
        a, b, c = 0.5 * sides[k, 0], 0.5 * sides[k, 1], 0.5 * sides[k, 2]
        px, py, pz = polarizations_local[k, 0], polarizations_local[k, 1], polarizations_local[k, 2]
        for i in range(n):
            x, y, z = _to_local(points[i], centers[k], rot)
            bx, by, bz = _cuboid_point(x, y, z, a, b, c, px, py, pz)
            _add_to_base(out, i, rot, bx, by, bz)
    return out


@_jit
def dipoles_B(points, positions, moments):
    """Summed B of K point dipoles, base frame.

    Args:
        points: (N, 3) observers, m.
        positions: (K, 3) dipole positions, m.
        moments: (K, 3) moments in the base frame, A m^2.

    Returns:
        (N, 3) total flux density, T.
    """
    n = points.shape[0]
    out = np.zeros((n, 3))
    for k in range(positions.shape[0]):
        for i in range(n):
            bx, by, bz = _dipole_point(
                points[i, 0] - positions[k, 0],
                points[i, 1] - positions[k, 1],
                points[i, 2] - positions[k, 2],
                moments[k, 0],
                moments[k, 1],
                moments[k, 2],
            )
            out[i, 0] += bx
            out[i, 1] += by
            out[i, 2] += bz
    return out


# ------------------------------------------------------------------------- warm-up
def warmup() -> None:
    """Compile every kernel once for float64 C arrays (cached on disk afterwards)."""
    p = np.array([[0.001, 0.002, 0.003], [0.0, 0.0, 0.004]])
    c = np.zeros(3)
    r = np.eye(3)
    cylinder_axial_B(p, 0.01, 0.002, 0.4)
    ring_axial_B(p, 0.008, 0.013, 0.0015, 0.4)
    cuboid_B(p, 0.025, 0.008, 0.003, np.array([0.0, 0.0, 0.4]))
    dipole_B(p, np.array([0.0, 0.0, 0.1]))
    disc_B_pose(p, c, r, 0.01, 0.002, 0.4)
    ring_B_pose(p, c, r, 0.008, 0.013, 0.0015, 0.4)
    cuboid_B_pose(p, c, r, 0.025, 0.008, 0.003, np.array([0.0, 0.0, 0.4]))
    discs_B_pose(p, c[None], r[None], np.array([0.01]), np.array([0.002]), np.array([0.4]))
    cuboids_B_pose(p, c[None], r[None], np.array([[0.025, 0.008, 0.003]]), np.array([[0.0, 0.0, 0.4]]))
    dipoles_B(p, c[None], np.array([[0.0, 0.0, 0.1]]))
