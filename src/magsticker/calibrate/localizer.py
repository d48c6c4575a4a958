"""The model localizer as the calibrations use it: the one module of ``calibrate`` that reads
``localize.model`` (the localizer, its binning of a scan, its ambient-gradient basis, its
fit's result) and ``Localization.extras``; the rest of ``calibrate`` imports them from here.

`bins` and `stack_bins` give a localization's scans as arrays with each row's chip pose;
`fit_model` runs the localizer's own fit and returns what the calibrations read of it as a
`ModelFit`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..localize.base import Localization
from ..localize.model import GRADIENT_BASIS, GRADIENT_UNIT, ModelLocalizer, StickerFieldModel, bin_scan
from ..localize.scan import Scan
from ..sensors.geometry import FingertipGeometry
from ..spec.sticker import StickerSpec
from ..units import UT

__all__ = ["GRADIENT_BASIS", "GRADIENT_UNIT", "Bins", "ChipRows", "ModelFit", "ModelLocalizer", "bins",
           "fit_model", "fitted_remanence", "stack_bins"]


@dataclass
class Bins:
    """A scan averaged over groups of consecutive samples: time ``t`` (N,) s, pad position
    ``pos`` (N, 3) m and velocity ``vel`` (N, 3) m/s, ``field`` (N, 3) T (chip frame), and
    the pad's rotation ``rot`` (3, 3) (one per scan)."""

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    field: np.ndarray
    rot: np.ndarray


def bins(scan: Scan, k: int) -> Bins:
    """``scan`` averaged over groups of ``k`` samples, as the model localizer bins it."""
    d = bin_scan(scan, k)
    return Bins(d["t"], d["pos"], d["vel"], d["field"], d["rot"])


@dataclass
class ChipRows:
    """Binned scans stacked, one row a bin: pad position ``pad`` (N, 3) m, its velocity
    ``vel`` (N, 3) m/s, the measured field ``meas`` (N, 3) T, the chip's rotation ``rot``
    (N, 3, 3) and the chip's offset from the pad ``off`` (N, 3) m, both in the arm's frame."""

    pad: np.ndarray
    vel: np.ndarray
    meas: np.ndarray
    rot: np.ndarray
    off: np.ndarray


def stack_bins(data: list[Bins], geometry: FingertipGeometry) -> ChipRows:
    """The rows of the binned scans ``data``, the chip placed by ``geometry``."""
    pad = np.concatenate([d.pos for d in data])
    vel = np.concatenate([d.vel for d in data])
    meas = np.concatenate([d.field for d in data])
    rot = np.concatenate([np.repeat(geometry.chip_rotation(d.rot)[None], len(d.t), 0) for d in data])
    off = np.concatenate([np.repeat((d.rot @ geometry.chip_in_pad().position)[None], len(d.t), 0) for d in data])
    return ChipRows(pad, vel, meas, rot, off)


@dataclass
class ModelFit:
    """What the calibrations read of a `ModelLocalizer.fit`: the face ``center`` (3,) m, the
    sticker's ``tilt`` about u and v (2,) rad, its ``remanence`` T (negative: reversed), the
    ambient field ``ambient_uT`` (3,) and its gradient ``gradient`` (5,) in the fit's own
    units (uT, uT/cm), the ``latency`` s, the fit's ``cost`` and residual ``norm_rms`` (noise
    sds); ``raw``: the localizer's own result, to start another fit from."""

    center: np.ndarray
    tilt: np.ndarray
    remanence: float
    ambient_uT: np.ndarray
    gradient: np.ndarray
    latency: float
    cost: float
    norm_rms: float
    raw: Any


def fit_model(localizer: ModelLocalizer, scans: list[Scan], spec: StickerSpec, model: StickerFieldModel,
              frame: np.ndarray, sigma: np.ndarray, fit_latency: bool,
              start: ModelFit | None = None) -> ModelFit | None:
    """The localizer's fit of ``model`` to ``scans`` (noise ``sigma`` (3,) T, sticker frame
    ``frame``), from its own start or from ``start``; None if it fails."""
    raw = localizer.fit(scans, spec, model, frame, sigma, fit_latency=fit_latency,
                        init=None if start is None else start.raw)
    if raw is None:
        return None
    p = raw.parameters
    return ModelFit(raw.center, p.tilt, raw.remanence, p.ambient, p.gradient, raw.latency, raw.cost,
                    raw.normalized_rms, raw)


def fitted_remanence(loc: Localization) -> float | None:
    """The remanence (T) a `ModelLocalizer.localize` fitted, None if it reports none."""
    br = loc.extras.get("remanence_uT")
    return None if br is None else br * UT
