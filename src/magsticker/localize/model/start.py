"""Where the model fit starts when no earlier fit is given: a grid of face centres around
the strongest sample, each candidate's remanence and constant ambient field solved
linearly (variable projection, `project`), the best candidate kept.
"""

from __future__ import annotations

import numpy as np

from ...spec.sticker import StickerSpec
from ...units import MM, UT
from .fast_field import grid_misfit, sensed_sets, shape_code
from .field import StickerFieldModel
from .samples import FitSamples

#: candidate depths of the face below the strongest sample's pad, m
DEPTHS = np.array([5, 8, 12, 17, 24, 34, 45]) * MM


def project(f: np.ndarray, y: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Variable projection of the grid start: per candidate g, the measured field y (N, 3) T
    ~ a * f[g] + b with f (G, N, 3) T the candidate's field, a its remanence scale and b (3,)
    a constant ambient, weighted per axis by w (3,) 1/T. Returns a (G,), b (G, 3) and the
    weighted misfit (G,), inf where a <= 0 (fast_field.grid_misfit ranks the same way)."""
    fw = f * w
    yw = y * w
    sff = np.einsum("gij,gij->g", fw, fw)
    sfw = np.einsum("gij,j->gj", fw, w)  # sum_i f_ij w_j
    sfy = np.einsum("gij,ij->g", fw, yw)
    sw2 = len(y) * w**2
    syw = (yw * w).sum(axis=0)
    # normal equations of [a, b1, b2, b3]: eliminate b analytically
    denom = sff - np.sum(sfw**2 / sw2, axis=1)
    a = (sfy - np.sum(sfw * syw / sw2, axis=1)) / np.where(denom > 0, denom, np.inf)
    b = (syw[None, :] - a[:, None] * sfw) / sw2
    pred = a[:, None, None] * f + b[:, None, :]
    err = np.sum(((pred - y[None]) * w) ** 2, axis=(1, 2))
    err[a <= 0] = np.inf
    return a, b, err


def candidates(samples: FitSamples, sticker: StickerSpec, frame: np.ndarray) -> np.ndarray:
    """(G, 3) candidate face centres, m. One pass: along-track near its peak, across-track
    +-20 mm (+-45 mm for a weak field). Several passes: a square of +-12 mm (a ring: its
    outer radius plus 4 mm) around the strongest sample. Depths `DEPTHS`."""
    u, v, n = frame.T
    pad, meas, origin = samples.pad, samples.field, samples.origin
    dev = np.linalg.norm(meas - np.median(meas, axis=0), axis=1)
    p_peak = pad[int(np.argmax(dev))]
    if len(samples.sizes) == 1:
        du = ((p_peak - origin) @ u) + np.array([-3.0, 0.0, 3.0]) * MM
        # a strong field is near the pass; a weak one may be far to either side
        reach: float = 20 if dev.max() > 40 * UT else 45
        dv = ((p_peak - origin) @ v) + np.arange(-reach, reach + 0.1, 5.0) * MM
    else:
        # a ring has no material at its centre: its strongest sample may lie over the
        # annulus, an outer radius from the centre; reach that far and 4 mm more
        reach = max(12.0, sticker.extent / MM + 4.0) if sticker.shape == "ring" else 12.0
        steps = np.linspace(-reach, reach, 2 * int(np.ceil(reach / 4.0)) + 1) * MM
        du = ((p_peak - origin) @ u) + steps
        dv = ((p_peak - origin) @ v) + steps
    dn = DEPTHS + ((origin - p_peak) @ n)
    G = np.stack(np.meshgrid(du, dv, dn, indexing="ij"), -1).reshape(-1, 3)
    return origin + G[:, 0:1] * u + G[:, 1:2] * v - G[:, 2:3] * n


def grid_start(samples: FitSamples, sticker: StickerSpec, model: StickerFieldModel, frame: np.ndarray,
               stride: int) -> np.ndarray:
    """(9,) the start's offset (mm), tilts (0), log remanence scale and ambient (uT), in the
    layout of `params`; all zero if no candidate fits with a positive remanence. The
    compiled path ranks the candidates on every ``stride``-th sample."""
    centers = candidates(samples, sticker, frame)
    # the compiled path knows the uniform magnet only: a registered profile takes the model's
    code = shape_code(sticker) if model.profile is None else None
    if code is not None:
        g, a, b = _best_compiled(samples, sticker, frame, centers, code, stride)
    else:
        g, a, b = _best_by_model(samples, sticker, model, frame, centers)
    if g is None:
        return np.zeros(9)
    return np.r_[frame.T @ (centers[g] - samples.origin) / MM, 0.0, 0.0, np.log(np.clip(a, 0.31, 2.9)), b / UT]


def _best_compiled(samples: FitSamples, sticker: StickerSpec, frame: np.ndarray, centers: np.ndarray,
                   code: tuple[int, float, float, float], stride: int
                   ) -> tuple[int | None, float, np.ndarray]:
    """The best candidate (its index, remanence scale, ambient T) by the compiled kernels:
    ranked without a (G, N, 3) array of fields (allocating and sweeping it took longer than
    the kernel), then the best one's field projected as in `project`."""
    origin = samples.origin
    sets = np.zeros((len(centers), 6))
    sets[:, 0:3] = (centers - origin) @ frame
    # every second sample is plenty to rank candidates 4 mm apart (the fit uses all)
    sub = slice(None, None, stride)
    pad, off_i, rot_i, y = (np.ascontiguousarray(a[sub]) for a in (samples.pad, samples.chip_offset,
                                                                    samples.chip_rotation, samples.field))
    w = samples.weight
    g = int(np.argmin(grid_misfit(pad, off_i, rot_i, origin, frame, sets, *code, sticker.remanence, y, w)))
    f = sticker.remanence * sensed_sets(pad, np.zeros_like(pad), off_i, rot_i, origin, frame, sets[g:g + 1], *code)
    a, b, err = project(f, y, w)
    return (g if np.isfinite(err[0]) else None), a[0], b[0]


def _best_by_model(samples: FitSamples, sticker: StickerSpec, model: StickerFieldModel, frame: np.ndarray,
                   centers: np.ndarray) -> tuple[int | None, float, np.ndarray]:
    """The best candidate (its index, remanence scale, ambient T) by the field model's
    object API: every candidate's field, one pass at a time."""
    f_all, i0 = [], 0
    origin = samples.origin
    for k, n_k in enumerate(samples.sizes):
        pts = samples.pad[i0:i0 + n_k] + samples.pass_offsets[k]
        # the field is translation invariant: shift the observers instead of the sticker
        rel = (pts[None, :, :] - centers[:, None, :]).reshape(-1, 3) + origin
        f_all.append(model.field(rel, origin, frame, sticker.remanence).reshape(len(centers), n_k, 3)
                     @ samples.pass_rotations[k])
        i0 += n_k
    a, b, err = project(np.concatenate(f_all, axis=1), samples.field, samples.weight)
    g = int(np.argmin(err))
    return (g if np.isfinite(err[g]) else None), a[g], b[g]
