"""The model fit's inner loop in compiled calls: the unit-remanence field of a uniform
sticker (disc, axial ring, rectangle) as the chip sees it, for several parameter sets at
once, the observers shifted by the latency and rotated into each sample's chip frame.

`sensed_sets` returns the fields; `residual` writes the fit's weighted residual,
`difference_columns` the finite-difference columns of its Jacobian, and `grid_misfit`
ranks the grid start's candidates, none of them making a (K, N, 3) array. All evaluate a
sample with the same `_sensed_point`, so their fields agree to the last bit. A ring
around a tube stays on the object path (`field.StickerFieldModel`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ...physics.kernels import _cuboid_point, _cylinder_point, _ring_point
from ...spec.sticker import StickerSpec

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


@njit(cache=True, error_model="numpy", inline="always")
def _set_pose(F, origin, s):
    """Frame (tilted by s[3], s[4]) and face centre (origin + F @ s[0:3]) of one set ``s``."""
    frame = _tilted(F, s[3], s[4])
    c = origin + F[:, 0] * s[0] + F[:, 1] * s[1] + F[:, 2] * s[2]
    return frame, c


@njit(cache=True, error_model="numpy", inline="always")
def _sensed_point(pad, vel, off, rot_i, i, c, frame, tau, shape, d1, d2, d3):
    """Chip-frame field (3 floats, remanence 1 T) of sample ``i`` for a sticker at face
    centre ``c`` with ``frame``, the observer shifted by the latency ``tau``."""
    T = d2 if shape == DISC else d3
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
    return (rot_i[i, 0, 0] * g0 + rot_i[i, 1, 0] * g1 + rot_i[i, 2, 0] * g2,
            rot_i[i, 0, 1] * g0 + rot_i[i, 1, 1] * g1 + rot_i[i, 2, 1] * g2,
            rot_i[i, 0, 2] * g0 + rot_i[i, 1, 2] * g1 + rot_i[i, 2, 2] * g2)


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
    for k in range(K):
        frame, c = _set_pose(F, origin, sets[k])
        for i in range(N):
            out[k, i, 0], out[k, i, 1], out[k, i, 2] = _sensed_point(pad, vel, off, rot_i, i, c, frame,
                                                                     sets[k, 5], shape, d1, d2, d3)
    return out


@njit(cache=True, error_model="numpy")
def residual(pad, vel, off, rot_i, origin, F, s, shape, d1, d2, d3, br, amb, meas, w, f, r):
    """The fit's weighted residual for one set ``s`` (6,) (as in `sensed_sets`), in place:
    ``f`` (N, 3) gets the unit-remanence field and r[3 i + a] = (br * f[i, a] + amb[i, a] -
    meas[i, a]) * w[a], with br the remanence (T), ``amb`` the ambient field (N, 3) or (1, 3)
    (one for every sample) T, ``meas`` (N, 3) T, ``w`` (3,) 1/T; ``r`` may be longer (the
    rest is left alone)."""
    N = pad.shape[0]
    frame, c = _set_pose(F, origin, s)
    each = amb.shape[0] > 1
    for i in range(N):
        f[i, 0], f[i, 1], f[i, 2] = _sensed_point(pad, vel, off, rot_i, i, c, frame, s[5], shape, d1, d2, d3)
        k = i if each else 0
        for a in range(3):
            r[3 * i + a] = (br * f[i, a] + amb[k, a] - meas[i, a]) * w[a]


@njit(cache=True, error_model="numpy")
def difference_columns(pad, vel, off, rot_i, origin, F, s0, entry, moved, shape, d1, d2, d3, f0, br, steps, w,
                       J, cols, col_br):
    """The fit's Jacobian columns that need the field, written into ``J`` in place.

    Forward differences: the point's set ``s0`` (6,) (as in `sensed_sets`) with entry
    ``entry[k]`` replaced by ``moved[k]`` is the point moved by ``steps[k]`` along one
    parameter; row 3 i + a of column ``cols[k]`` gets br * (b_k - f0) / steps[k] * w[a] for
    sample i, axis a: the remanence ``br`` (T) times the unit field's change over the step,
    weighted (``f0`` (N, 3): the unit field at the point, ``w`` (3,) 1/T). Column ``col_br``
    (if >= 0) gets br * f0 * w, the derivative by the log remanence. The fields go straight
    into the Jacobian: no (K, N, 3) array, no copy."""
    N = pad.shape[0]
    if col_br >= 0:
        for i in range(N):
            for a in range(3):
                J[3 * i + a, col_br] = br * f0[i, a] * w[a]
    for k in range(len(cols)):
        sk = s0.copy()
        sk[entry[k]] = moved[k]
        frame, c = _set_pose(F, origin, sk)
        h, col = steps[k], cols[k]
        for i in range(N):
            b0, b1, b2 = _sensed_point(pad, vel, off, rot_i, i, c, frame, sk[5], shape, d1, d2, d3)
            J[3 * i, col] = br * (b0 - f0[i, 0]) / h * w[0]
            J[3 * i + 1, col] = br * (b1 - f0[i, 1]) / h * w[1]
            J[3 * i + 2, col] = br * (b2 - f0[i, 2]) / h * w[2]


@njit(cache=True, error_model="numpy")
def grid_misfit(pad, off, rot_i, origin, F, sets, shape, d1, d2, d3, remanence, y, w):
    """(G,) weighted misfit of each candidate set (latency 0, observers not shifted) after
    fitting its remanence scale a >= 0 and a constant field b (3,) linearly: the grid start's
    variable projection (`start.project`), one candidate at a time, so that no (G, N, 3)
    array is ever made. inf where a <= 0. ``y`` (N, 3) measured field T, ``w`` (3,) 1/T."""
    G, N = sets.shape[0], pad.shape[0]
    zero = np.zeros((N, 3))
    f = np.empty((N, 3))
    sw2 = N * w**2
    syw = np.zeros(3)
    for i in range(N):
        for j in range(3):
            syw[j] += y[i, j] * w[j] * w[j]
    err = np.empty(G)
    for g in range(G):
        frame, c = _set_pose(F, origin, sets[g])
        sff, sfy = 0.0, 0.0
        sfw = np.zeros(3)
        for i in range(N):
            f[i, 0], f[i, 1], f[i, 2] = _sensed_point(pad, zero, off, rot_i, i, c, frame, 0.0, shape, d1, d2, d3)
            for j in range(3):
                f[i, j] *= remanence
                fw = f[i, j] * w[j]
                sff += fw * fw
                sfw[j] += fw * w[j]
                sfy += fw * y[i, j] * w[j]
        denom = sff
        num = sfy
        for j in range(3):
            denom -= sfw[j] ** 2 / sw2[j]
            num -= sfw[j] * syw[j] / sw2[j]
        a = num / (denom if denom > 0 else np.inf)
        if not a > 0:
            err[g] = np.inf if a <= 0 else np.nan
            continue
        e = 0.0
        for j in range(3):
            b = (syw[j] - a * sfw[j]) / sw2[j]
            for i in range(N):
                d = (a * f[i, j] + b - y[i, j]) * w[j]
                e += d * d
        err[g] = e
    return err


def shape_code(spec: StickerSpec) -> tuple[int, float, float, float] | None:
    """(code, d1, d2, d3) for the compiled path (see `sensed_sets`), or None for the shapes
    it does not cover (a ring around a tube)."""
    if spec.shape == "disc":
        return DISC, spec.radius, spec.thickness, 0.0
    if spec.shape == "rect":
        return RECT, spec.length, spec.width, spec.thickness
    if spec.shape == "ring" and spec.magnetization == "axial":
        return RING, spec.inner_radius, spec.outer_radius, spec.thickness
    return None
