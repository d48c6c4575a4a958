"""The model estimator's inner loop in one compiled call: the unit-remanence field of a
uniform sticker, seen by the chip, for several parameter sets at once (the point and its
finite-difference neighbours), with the observers shifted by the latency and rotated into
each sample's chip frame. Shapes: disc, axial ring, rectangle (the tube ring stays on the
object path of field_model.py)."""

from __future__ import annotations

import numpy as np
from numba import njit

from ..physics.kernels import _cuboid_point, _cylinder_point, _ring_point

DISC, RING, RECT = 0, 1, 2


@njit(cache=True, error_model="numpy")
def _tilted(F, a, b):
    """F rotated by a (rad) about its u axis and b (rad) about its v axis (Rodrigues)."""
    w0 = a * F[0, 0] + b * F[0, 1]
    w1 = a * F[1, 0] + b * F[1, 1]
    w2 = a * F[2, 0] + b * F[2, 1]
    th = np.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    if th < 1e-15:
        return F.copy()
    k0, k1, k2 = w0 / th, w1 / th, w2 / th
    s, c = np.sin(th), np.cos(th)
    K = np.array([[0.0, -k2, k1], [k2, 0.0, -k0], [-k1, k0, 0.0]])
    R = np.eye(3) + s * K + (1.0 - c) * (K @ K)
    return R @ F


@njit(cache=True, error_model="numpy")
def sensed_sets(pad, vel, off, rot_i, origin, F, sets, shape, d1, d2, d3):
    """(K, N, 3) chip-frame field for remanence 1 T.

    Args:
        pad, vel, off: (N, 3) pad positions m, velocities m/s, chip offsets m (base frame).
        rot_i: (N, 3, 3) chip orientations (chip to base).
        origin: (3,) m. F: (3, 3) nominal sticker frame (columns u, v, n).
        sets: (K, 6) face-centre offset (m, sticker frame), tilts a, b (rad), latency (s).
        shape: DISC (d1 radius, d2 thickness), RING (d1 inner, d2 outer, d3 thickness),
            RECT (d1 length, d2 width, d3 thickness).
    """
    K, N = sets.shape[0], pad.shape[0]
    out = np.empty((K, N, 3))
    T = d2 if shape == DISC else d3
    for k in range(K):
        frame = _tilted(F, sets[k, 3], sets[k, 4])
        c = origin + F[:, 0] * sets[k, 0] + F[:, 1] * sets[k, 1] + F[:, 2] * sets[k, 2]
        tau = sets[k, 5]
        for i in range(N):
            p0 = pad[i, 0] - vel[i, 0] * tau + off[i, 0] - c[0]
            p1 = pad[i, 1] - vel[i, 1] * tau + off[i, 1] - c[1]
            p2 = pad[i, 2] - vel[i, 2] * tau + off[i, 2] - c[2]
            x = frame[0, 0] * p0 + frame[1, 0] * p1 + frame[2, 0] * p2
            y = frame[0, 1] * p0 + frame[1, 1] * p1 + frame[2, 1] * p2
            z = frame[0, 2] * p0 + frame[1, 2] * p1 + frame[2, 2] * p2 + 0.5 * T
            if shape == DISC:
                bx, by, bz = _cylinder_point(x, y, z, d1, 0.5 * d2, 1.0)
            elif shape == RING:
                bx, by, bz = _ring_point(x, y, z, d1, d2, 0.5 * d3, 1.0)
            else:
                bx, by, bz = _cuboid_point(x, y, z, 0.5 * d1, 0.5 * d2, 0.5 * d3, 0.0, 0.0, 1.0)
            g0 = frame[0, 0] * bx + frame[0, 1] * by + frame[0, 2] * bz
            g1 = frame[1, 0] * bx + frame[1, 1] * by + frame[1, 2] * bz
            g2 = frame[2, 0] * bx + frame[2, 1] * by + frame[2, 2] * bz
            R = rot_i[i]
            out[k, i, 0] = R[0, 0] * g0 + R[1, 0] * g1 + R[2, 0] * g2
            out[k, i, 1] = R[0, 1] * g0 + R[1, 1] * g1 + R[2, 1] * g2
            out[k, i, 2] = R[0, 2] * g0 + R[1, 2] * g1 + R[2, 2] * g2
    return out


def shape_code(spec):
    """(code, d1, d2, d3) for the compiled path, or None for shapes it does not cover."""
    if spec.shape == "disc":
        return DISC, spec.radius, spec.thickness, 0.0
    if spec.shape == "rect":
        return RECT, spec.length, spec.width, spec.thickness
    if spec.shape == "ring" and spec.magnetization == "axial":
        return RING, spec.inner_radius, spec.outer_radius, spec.thickness
    return None
