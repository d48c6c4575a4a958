"""The Cramer-Rao bound of `model`'s face centre: the noise-only limit of a scan design.

Given the scans a localization took and the sticker's true parameters, the bound is the sd
(along the sticker's u, v, n) that no unbiased estimator using those samples and the model's
own unknowns can beat when the chip's white noise and quantization are the only error. A
sweep reports it beside the actual error, so a design's error can be split into what its
noise allows and what the model, the rig and the plan add.
"""

from __future__ import annotations

import numpy as np

from ...sensors.geometry import FingertipGeometry
from ...sensors.mlx90393 import MLX90393Settings
from ...spec.sticker import StickerSpec
from ...units import MM, UT
from ..scan import Scan
from .config import ModelConfig
from .field import StickerFieldModel
from .objective import Objective
from .params import Parameters
from .samples import FitSamples, bin_pass


def cramer_rao_bound(scans: list[Scan], spec: StickerSpec, center: np.ndarray, remanence: float,
                     ambient: np.ndarray, latency: float, sigma: np.ndarray, config: ModelConfig | None = None,
                     geometry: FingertipGeometry | None = None) -> np.ndarray:
    """The bound (3,) m on the face centre along u, v, n.

    Args:
        scans: the localization's scans (binned as the fit bins them).
        spec: the sticker as its user describes it (the model's shape and size).
        center: the true face centre, base frame, m.
        remanence: the true remanence, T.
        ambient: the uniform ambient field, base frame, T.
        latency: the true latency of the samples, s.
        sigma: the chip's noise per axis, T (white noise and quantization).
        config: the fit's settings (the defaults if None).
        geometry: the fingertip's chip as the fit takes it (the nominal if None).
    """
    config = config or ModelConfig()
    geometry = geometry or FingertipGeometry()
    samples = FitSamples.stack([bin_pass(s.valid(), config.bin_size) for s in scans], geometry, sigma,
                               config.bin_size)
    F = spec.frame
    objective = Objective(samples, spec, StickerFieldModel(spec), F, fit_latency=True,
                          fit_gradient=samples.span > config.gradient_span, prior_sd=config.remanence_prior_sd)
    chip_ambient = geometry.chip_rotation(scans[0].pad_rotation).T @ ambient  # uniform: one value per pass
    truth = Parameters(offset=F.T @ (center - samples.origin) / MM, tilt=np.zeros(2),
                       log_strength=float(np.log(remanence / spec.remanence)), ambient=chip_ambient / UT,
                       latency=latency * 1e3, gradient=np.zeros(5))
    J = objective.jacobian(truth.vector())
    cov = np.full((len(objective.free), len(objective.free)), np.nan)
    cov[np.ix_(objective.free, objective.free)] = np.linalg.pinv(J.T @ J)
    return np.sqrt(np.diag(cov)[:3]) * MM


def chip_noise(settings: MLX90393Settings) -> np.ndarray:
    """The chip's noise per axis, T, for ``settings`` (its white noise and its LSB's quantization)."""
    return np.sqrt(settings.noise_sd**2 + settings.lsb**2 / 12)
