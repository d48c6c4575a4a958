"""What every localization method shares: its inputs, its result, its contract.

A method runs against an `Arm` and a `Magnetometer` only, knowing the sticker as its
user knows it (shape, size, nominal remanence: a `StickerSpec` with no imperfection)
and where to start (vision's guess, 1 to 2 cm off). It may move the arm; it must never
send the arm to an estimate it does not trust. It returns a `Localization`.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..robots.base import Arm
from ..sensors.base import Magnetometer
from ..sensors.geometry import FingertipGeometry
from ..spec.sticker import StickerSpec
from .observer import FitObserver
from .scan import Scan

STATUSES = ("ok", "not_found", "failed")


@dataclass
class Localization:
    """The result of one localization.

    Attributes:
        status: 'ok', 'not_found' (no sticker signal) or 'failed' (not trustworthy).
        center: (3,) estimated face centre in the arm's frame, m (NaN when not ok).
        axes: the sticker-frame axes this method localizes ('u', 'v', 'n').
        reason: why, in words, when not ok.
        normal: (3,) estimated outward face normal, or None if not estimated.
        covariance: (3, 3) covariance of ``center``, m^2, or None.
        residual_rms: RMS of the fit residual, T, or None.
        compute_s: wall-clock time of each fit, s; compute_cpu_s: its CPU time, s (empty
            for a method that does not time its fits that way).
        scans: the passes the method recorded and used (empty for a method that keeps none).
        extras: method-specific figures (remanence, ambient field, fits...).
    """

    status: str
    center: np.ndarray
    axes: tuple[str, ...] = ("u", "v")
    reason: str = ""
    normal: np.ndarray | None = None
    covariance: np.ndarray | None = None
    residual_rms: float | None = None
    compute_s: list[float] = field(default_factory=list)
    compute_cpu_s: list[float] = field(default_factory=list)
    scans: list[Scan] = field(default_factory=list)
    extras: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def refuse(cls, status: str, reason: str, axes: tuple[str, ...] = ("u", "v"), **kw: Any) -> Localization:
        """A result with no estimate (``center`` NaN): ``status`` 'not_found' or 'failed';
        ``kw``: the other attributes."""
        return cls(status=status, center=np.full(3, np.nan), axes=axes, reason=reason, **kw)

    @property
    def ok(self) -> bool:
        return self.status == "ok"


class Localizer(abc.ABC):
    """A localization method. Subclasses set ``name`` and ``axes``.

    Args:
        geometry: the fingertip's chip (a fingertip calibration's, or the nominal).
        latency: believed sensor latency, s (0: uncalibrated, as the paper).
    """

    name: str = "?"
    axes: tuple[str, ...] = ("u", "v")
    #: told of every fit as it is made (a live view); None: nobody watches
    observer: FitObserver | None = None

    def __init__(self, geometry: FingertipGeometry | None = None, latency: float = 0.0):
        self.geometry = geometry or FingertipGeometry()
        self.latency = latency

    @abc.abstractmethod
    def localize(self, arm: Arm, mag: Magnetometer, sticker: StickerSpec) -> Localization:
        """Localize ``sticker`` starting from the arm's current pose (near it, facing it)."""
