"""The model estimator's trust gate: does a fit explain the data (`explains`), and is the
final fit good enough to return (`judge`)? A fit is refused (``failed``) when its solver
did not converge, when it does not explain the data, or when it leaves a position sd over
``max_sd``; the reason names each that applies (`doubt`).
"""

from __future__ import annotations

import numpy as np

from ...sensors.geometry import FingertipGeometry
from ...units import MM, UT
from ..base import Localization
from ..common import Stopwatch
from ..scan import Scan
from .config import ModelConfig
from .fit import ModelFit
from .uncertainty import reported_covariance


def explains(fit: ModelFit | None, config: ModelConfig) -> bool:
    """Does the fit explain the data: a residual within ``max_residual`` noise sds, or within
    ``max_relative_residual`` of the signal (real stickers are not uniform magnets)?"""
    return fit is not None and (fit.normalized_rms <= config.max_residual
                                or fit.residual_rms <= config.max_relative_residual * fit.signal_rms)


def judge(fit: ModelFit, config: ModelConfig, axes: tuple[str, ...], stopwatch: Stopwatch,
          scans: list[Scan], geometry: FingertipGeometry | None = None) -> Localization:
    """The localization of the final ``fit``: ``ok`` with its centre, normal, covariance
    and residual, or ``failed`` with the reasons; ``stopwatch``: the fits' times,
    ``scans``: the passes it fitted. The covariance is the fit's plus what it cannot see:
    the chip's mounting (``geometry``'s sds) and ``config.model_floor`` (`uncertainty`)."""
    times, cpu_times = stopwatch.times, stopwatch.cpu_times
    why = doubt(fit, config)
    if not fit.converged:
        why = f"the fit did not converge in {fit.iterations} iterations" + (f"; {why}" if why else "")
    if why:
        return Localization.refuse("failed", why, axes=axes, scans=scans, compute_s=times, compute_cpu_s=cpu_times,
                                   residual_rms=None if explains(fit, config) else fit.residual_rms)
    normal = fit.normal if fit.normal is not None else fit.frame[:, 2]
    cov = reported_covariance(fit.covariance, geometry or FingertipGeometry(), scans, fit.center, normal,
                              fit.frame, np.asarray(config.model_floor))
    return Localization("ok", fit.center, axes=axes, normal=fit.normal, covariance=cov,
                        residual_rms=fit.residual_rms, scans=scans, compute_s=times, compute_cpu_s=cpu_times,
                        extras={"remanence_uT": fit.remanence / UT, "latency_ms": fit.latency * 1e3,
                                "latency_sd_ms": fit.latency_sd * 1e3, "ambient_uT": (fit.ambient / UT).tolist()})


def doubt(fit: ModelFit, config: ModelConfig) -> str:
    """Why the fit's answer cannot be trusted, whether or not its solver converged: it does
    not explain the data, or it leaves a position sd over ``max_sd``; "" if neither."""
    if not explains(fit, config):
        return (f"the model does not explain the data (residual {fit.residual_rms / UT:.1f} uT RMS, "
                f"{fit.normalized_rms:.1f} noise sds; wrong shape or a disturbed field?)")
    if not np.all(fit.sd < config.max_sd):
        return f"position poorly determined (sd {np.round(fit.sd / MM, 2).tolist()} mm)"
    return ""
