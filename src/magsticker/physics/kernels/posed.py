"""Kernels on base-frame points: one posed magnet, or many summed. Each takes the body
centre (3,) in the base frame and a rotation (3, 3) mapping magnet-local vectors to base
vectors, and returns base-frame B in T.
"""

from __future__ import annotations

import numpy as np

from .compile import _jit
from .cuboid import _cuboid_point, cuboid_B
from .cylinder import _cylinder_point, _ring_point, cylinder_axial_B, ring_axial_B
from .dipole import _dipole_point, dipole_B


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
