"""The model fit's weighted residual and its Jacobian (`Objective`), in the layout of
`params`: the sticker's exact field (compiled kernels for the uniform magnet, the field
model's object API for a registered profile or a tube), plus the ambient field and its
gradient, against every binned sample; a prior on the remanence as one more row.
"""

from __future__ import annotations

import numpy as np

from ...spec.sticker import StickerSpec
from ...units import MM, UT
from .fast_field import difference_columns, residual, sensed_sets, shape_code
from .field import StickerFieldModel, tilted_frame
from .params import (
    AMBIENT,
    DIFFERENCE_STEPS,
    GRADIENT,
    GRADIENT_BASIS,
    GRADIENT_UNIT,
    LATENCY,
    N_PARAMETERS,
    SET_OF,
    STRENGTH,
)
from .samples import FitSamples


def is_tube(sticker: StickerSpec) -> bool:
    """A sticker wrapped around a tube (a radially magnetized ring)."""
    return sticker.shape == "ring" and sticker.magnetization == "radial"


class Objective:
    """Residual (M,) and Jacobian (M, P free) of the fit at parameters x (N_PARAMETERS,).

    Args:
        samples: the data. sticker: the nominal sticker (its remanence scales x[STRENGTH]).
        model: its field. frame: (3, 3) the nominal sticker frame the offsets are in.
        fit_latency: the latency is free (else 0 and fixed).
        fit_gradient: the ambient gradient is free (else 0 and fixed).
        prior_sd: sd of the prior on x[STRENGTH] (one more residual row); None: no prior.
    A ring around a tube looks the same turned about its axis: its tilt about u is fixed.
    """

    def __init__(self, samples: FitSamples, sticker: StickerSpec, model: StickerFieldModel, frame: np.ndarray,
                 fit_latency: bool, fit_gradient: bool, prior_sd: float | None):
        self.samples, self.sticker, self.model, self.frame = samples, sticker, model, frame
        self.fit_latency, self.fit_gradient, self.prior_sd = fit_latency, fit_gradient, prior_sd
        s = samples
        # the ambient gradient's five basis fields in the chip frames (5, N, 3), T per unit
        self.gradient_fields = (np.stack([np.einsum("nj,nji->ni", (s.pad - s.origin) @ E.T, s.chip_rotation)
                                          for E in GRADIENT_BASIS]) * GRADIENT_UNIT if fit_gradient else None)
        # the compiled path knows the uniform magnet only: a registered profile takes the model's
        self.code = shape_code(sticker) if model.profile is None else None
        # the compiled kernels' set (face centre m, tilts rad, latency s) of parameters x:
        # x[SET_OF] * set_scale (the latency's scale 0 while it is not fitted)
        self.set_scale = np.array([MM, MM, MM, 1.0, 1.0, 1e-3 if fit_latency else 0.0])
        self.free = np.ones(N_PARAMETERS, bool)
        self.free[LATENCY] = fit_latency
        self.free[GRADIENT] = fit_gradient
        self.free[3] = not is_tube(sticker)  # the tilt about u
        self._columns()
        self._last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # x, its unit field, its set

    def _columns(self) -> None:
        """The Jacobian's layout: a column per free parameter, which of them the finite
        differences take, and the columns that do not depend on x (the ambient, its
        gradient, the prior), column-major as the solver always had them (its products
        then round the same way)."""
        free, n_pts = self.free, len(self.samples)
        self.n_free = int(free.sum())
        self.col = np.cumsum(free) - 1  # a parameter's column
        self.fd_idx = np.array([i for i in DIFFERENCE_STEPS if free[i]], int)
        self.fd_steps = np.array([DIFFERENCE_STEPS[i] for i in self.fd_idx])
        self.fd_cols = self.col[self.fd_idx]
        # where each step lands in the compiled kernels' set and in its units
        self.fd_entry = np.searchsorted(SET_OF, self.fd_idx)
        self.fd_scale = self.set_scale[self.fd_entry]
        w, col = self.samples.weight, self.col
        J = np.zeros((n_pts * 3 + (self.prior_sd is not None), self.n_free), order="F")
        J[:n_pts * 3].reshape(n_pts, 3, self.n_free)[:, :, col[6]:col[6] + 3] = np.diag(UT * w)
        if self.gradient_fields is not None:
            J[:n_pts * 3].reshape(n_pts, 3, self.n_free)[:, :, col[10]:col[10] + 5] = \
                self.gradient_fields.transpose(1, 2, 0) * w[None, :, None]
        if self.prior_sd is not None:
            J[-1, col[STRENGTH]] = 1.0 / self.prior_sd
        self.J_fixed = J

    # ------------------------------------------------------------------ the model at x
    def pose(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Face centre (3,) m, frame (3, 3) and latency s at x."""
        c = self.samples.origin + self.frame @ (x[0:3] * MM)
        frame = tilted_frame(self.frame, x[3], x[4])
        tau = x[LATENCY] * 1e-3 if self.fit_latency else 0.0
        return c, frame, tau

    def remanence(self, x: np.ndarray) -> float:
        """T at x."""
        return self.sticker.remanence * np.exp(x[STRENGTH])

    def ambient(self, x: np.ndarray) -> np.ndarray:
        """The ambient field (3,) T, or (N, 3) T per sample with the gradient, at x."""
        if self.gradient_fields is None:
            return x[AMBIENT] * UT
        return x[AMBIENT] * UT + np.tensordot(x[GRADIENT], self.gradient_fields, axes=1)

    def kernel_sets(self, xs: np.ndarray) -> np.ndarray:
        """(K, 6) sets of the compiled kernels for parameter sets xs (K, P)."""
        return xs[:, SET_OF] * self.set_scale

    def sensed(self, xs: np.ndarray) -> np.ndarray:
        """Unit-remanence field in the chip frames (K, N, 3) for parameter sets xs (K, P):
        every set in one kernel call (shift and rotate the observers, not the sticker)."""
        s = self.samples
        if self.code is not None:
            return sensed_sets(s.pad, s.vel, s.chip_offset, s.chip_rotation, s.origin, self.frame,
                               self.kernel_sets(xs), *self.code)
        local = []
        frames = []
        for x in xs:
            c, frame, tau = self.pose(x)
            pts = s.pad - s.vel * tau + s.chip_offset
            local.append((pts - c) @ frame)
            frames.append(frame)
        bl = self.model.local_unit(np.concatenate(local)).reshape(len(xs), len(s), 3)
        out = np.empty_like(bl)
        for k, frame in enumerate(frames):
            out[k] = np.einsum("nj,nji->ni", bl[k] @ frame.T, s.chip_rotation)
        return out

    def unit_field(self, x: np.ndarray) -> np.ndarray:
        """The unit-remanence field (N, 3) at x, from the last evaluation when it was at x
        (the solver asks for the Jacobian where it last evaluated the residual)."""
        if self._last is None or not np.array_equal(self._last[0], x):
            self._last = (x.copy(), self.sensed(x[None])[0], self.kernel_sets(x[None])[0])
        return self._last[1]

    def predict(self, x: np.ndarray) -> np.ndarray:
        """The field (N, 3) T the chip would have measured at x."""
        return self.remanence(x) * self.unit_field(x) + self.ambient(x)

    # ------------------------------------------------------------------ what the solver calls
    def residual(self, x: np.ndarray) -> np.ndarray:
        """(M,) weighted residual at x: 3 rows a sample, then the prior's row if any."""
        s = self.samples
        if self.code is None:
            r = ((self.predict(x) - s.field) * s.weight).ravel()
            return r if self.prior_sd is None else np.append(r, x[STRENGTH] / self.prior_sd)
        # compiled: the same numbers in one call, the field kept for the Jacobian
        r = np.empty(len(s) * 3 + (self.prior_sd is not None))
        f0 = np.empty((len(s), 3))
        s0 = x[SET_OF] * self.set_scale
        residual(s.pad, s.vel, s.chip_offset, s.chip_rotation, s.origin, self.frame, s0, *self.code,
                 self.remanence(x), self.ambient(x).reshape(-1, 3), s.field, s.weight, f0, r)
        self._last = (x.copy(), f0, s0)
        if self.prior_sd is not None:
            r[-1] = x[STRENGTH] / self.prior_sd
        return r

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """d residual / d x (M, n_free), the free columns only: sticker and latency parameters
        by forward differences (one kernel call for all of them), remanence and ambient
        analytically."""
        s, col = self.samples, self.col
        br = self.remanence(x)
        f0 = self.unit_field(x)
        assert self._last is not None
        J = self.J_fixed.copy(order="F")
        if self.code is not None:  # straight into J
            difference_columns(s.pad, s.vel, s.chip_offset, s.chip_rotation, s.origin, self.frame, self._last[2],
                               self.fd_entry, (x[self.fd_idx] + self.fd_steps) * self.fd_scale, *self.code, f0, br,
                               self.fd_steps, s.weight, J, self.fd_cols, col[STRENGTH])
        else:
            xs = np.repeat(x[None], len(self.fd_idx), 0)
            xs[np.arange(len(self.fd_idx)), self.fd_idx] += self.fd_steps
            Jp = J[:len(s) * 3].reshape(len(s), 3, self.n_free)  # a view: rows 3 i + a
            Jp[:, :, self.fd_cols] = (br * (self.sensed(xs) - f0) / self.fd_steps[:, None, None]
                                      * s.weight).transpose(1, 2, 0)
            Jp[:, :, col[STRENGTH]] = br * f0 * s.weight
        return J
