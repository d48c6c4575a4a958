"""The model fit: the sticker's exact field (all three axes) fitted to every binned sample
of every pass at once, by robust (soft-L1) least squares weighted by the measured noise.

`fit_model` returns a `ModelFit` (the estimate, its covariance, how well it explains the
data, whether the solver converged), or None when the solver fails numerically.
Unknowns and their units: `params`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...sensors.geometry import FingertipGeometry
from ...spec.sticker import StickerSpec
from ...units import MM, UT
from .config import ModelConfig
from .field import StickerFieldModel
from .objective import Objective, is_tube
from .params import AMBIENT, GRADIENT, GRADIENT_BASIS, GRADIENT_UNIT, LATENCY, LOWER, MAX_STEP, UPPER, Parameters
from .samples import BinnedPass, FitSamples
from .solver import Solution, least_squares_lm
from .start import grid_start


@dataclass(frozen=True)
class ModelFit:
    """One fit of the sticker model.

    Attributes:
        center: (3,) face centre in the arm's frame, m.
        frame: (3, 3) the fitted sticker frame (columns u, v, n; n the face's outward normal).
        remanence: T.
        ambient: (3,) the ambient field in the chip frame at ``origin``, T.
        latency: the fitted latency, s: each sample's pad position moved back along its
            motion by it, beyond the scans' own pairing (0 when not fitted).
        covariance: (3, 3) of ``center``, m^2 (scaled by the residual when it exceeds the noise).
        sd: (3,) sd of ``center`` along the nominal u, v, n, m.
        latency_sd: s; inf when the latency was not fitted.
        residual_rms: RMS of the residual, T.
        normalized_rms: the same in noise sds.
        signal_rms: RMS of the fitted sticker's field over the samples, T.
        cost: the solver's robust cost.
        converged: the solver converged (see `solver.Solution`). iterations: its steps.
        tube: a ring around a tube: ``center`` stands for the tube's axis; no normal.
        origin: (3,) the samples' mean pad position, m.
        parameters: the solver's own parameters, from which a later fit may continue.
    """

    center: np.ndarray
    frame: np.ndarray
    remanence: float
    ambient: np.ndarray
    latency: float
    covariance: np.ndarray
    sd: np.ndarray
    latency_sd: float
    residual_rms: float
    normalized_rms: float
    signal_rms: float
    cost: float
    converged: bool
    iterations: int
    tube: bool
    origin: np.ndarray
    parameters: Parameters

    @property
    def normal(self) -> np.ndarray | None:
        """(3,) the fitted face normal; None for a ring around a tube (not observable)."""
        return None if self.tube else self.frame[:, 2]


def fit_model(passes: list[BinnedPass], sticker: StickerSpec, model: StickerFieldModel, frame: np.ndarray,
              sigma: np.ndarray, *, config: ModelConfig, geometry: FingertipGeometry, latency: float,
              fit_latency: bool, prior_sd: float | None, init: ModelFit | None = None) -> ModelFit | None:
    """Fit ``model`` of ``sticker`` to ``passes``.

    Args:
        passes: the binned passes (`bin_pass` by ``config.bin_size``).
        sticker: the nominal sticker; frame: (3, 3) the nominal frame the tilts are about.
        sigma: (3,) noise sd of one sample per axis, T.
        config: its ``bin_size``, ``gradient_span`` and ``grid_stride`` apply.
        geometry: the fingertip's chip.
        latency: s, where the fitted latency starts.
        fit_latency: fit the latency (else it is 0). prior_sd: sd of the prior on the log remanence; None: none.
        init: continue from this fit; None: start from a grid (`start.grid_start`).
    Returns None when the solver fails numerically (a singular system, a non-finite step).
    """
    samples = FitSamples.stack(passes, geometry, sigma, config.bin_size)
    objective = Objective(samples, sticker, model, frame, fit_latency, samples.span > config.gradient_span, prior_sd)
    if init is None:
        x0 = np.r_[grid_start(samples, sticker, model, frame, config.grid_stride), 0.0, np.zeros(5)]
    else:
        x0 = continued(init, samples, frame)
    x0[LATENCY] = latency * 1e3 if fit_latency else 0.0
    x0 = _fixed_where_not_free(objective, x0)
    try:
        solution = _solve(objective, x0)
    except (ValueError, np.linalg.LinAlgError):
        return None
    if not np.all(np.isfinite(solution.x)):
        return None
    return _summary(objective, solution, x0)


def continued(init: ModelFit, samples: FitSamples, frame: np.ndarray) -> np.ndarray:
    """(N_PARAMETERS,) the start from a previous fit: its centre is absolute (the origin
    moved), its ambient gradient about its own origin (moved here)."""
    p = init.parameters
    x0 = np.r_[frame.T @ (init.center - samples.origin) / MM, p.tilt, p.log_strength, p.ambient, 0.0, p.gradient]
    x0[AMBIENT] += np.tensordot(p.gradient, GRADIENT_BASIS, axes=1) @ (samples.origin - init.origin) \
        @ samples.chip_rotation[0] * GRADIENT_UNIT / UT
    return x0


def _fixed_where_not_free(objective: Objective, x0: np.ndarray) -> np.ndarray:
    """``x0`` inside the box, with the gradient (when not fitted) and a tube's tilt about
    its axis at zero."""
    if not objective.fit_gradient:
        x0[GRADIENT] = 0.0
    x0 = np.clip(x0, LOWER + 1e-9, UPPER - 1e-9)
    if not objective.free[3]:
        x0[3] = 0.0
    return x0


def _solve(objective: Objective, x0: np.ndarray) -> Solution:
    """The solver on the free parameters, the others held at ``x0``."""
    free = objective.free

    def full(xf: np.ndarray) -> np.ndarray:
        x = x0.copy()
        x[free] = xf
        return x

    return least_squares_lm(lambda xf: objective.residual(full(xf)), lambda xf: objective.jacobian(full(xf)),
                            x0[free], LOWER[free], UPPER[free], f_scale=2.0, max_step=MAX_STEP[free])


def _summary(objective: Objective, r: Solution, x0: np.ndarray) -> ModelFit | None:
    """The `ModelFit` at the solver's answer; None if its covariance cannot be computed."""
    free, F, w = objective.free, objective.frame, objective.samples.weight
    xr = x0.copy()
    xr[free] = r.x
    res = (r.fun if objective.prior_sd is None else r.fun[:-1]).reshape(-1, 3)
    norm_rms = float(np.sqrt(np.mean(res**2)))
    J = np.zeros((len(r.fun), len(x0)))
    J[:, free] = r.jac
    try:
        cov_x = np.linalg.pinv(J.T @ J) * max(norm_rms**2, 1.0)
    except np.linalg.LinAlgError:
        return None
    c, frame, tau = objective.pose(xr)
    cov = F @ cov_x[:3, :3] @ F.T * MM**2
    return ModelFit(
        center=c, frame=frame, remanence=objective.remanence(xr), ambient=xr[AMBIENT] * UT, latency=tau,
        covariance=cov, sd=np.sqrt(np.clip(np.diag(F.T @ cov @ F), 0, None)),
        latency_sd=float(np.sqrt(max(cov_x[LATENCY, LATENCY], 0.0))) * 1e-3 if objective.fit_latency else np.inf,
        residual_rms=float(np.sqrt(np.mean((res / w) ** 2))), normalized_rms=norm_rms,
        signal_rms=float(np.sqrt(np.mean((objective.predict(xr) - objective.ambient(xr)) ** 2))),
        cost=float(r.cost), converged=r.converged, iterations=r.iterations, tube=is_tube(objective.sticker),
        origin=objective.samples.origin, parameters=Parameters.from_vector(xr))

