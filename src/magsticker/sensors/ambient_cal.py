"""Earth-field removal with a reference chip, as in the authors' setup.

A second MLX90393 on the fingertip board, away from the pad, sees the ambient field (Earth,
the arm's steel) but hardly the sticker. From a free-motion sweep (the fingertip turned
through many orientations for about 45 s, far from any sticker):

1. hard-iron offsets ``(max + min) / 2`` and per-axis scales ``mean(half range) /
   half range`` for each chip, so each reads a sphere about zero;
2. a least-squares affine map (4 x 4, homogeneous) from the calibrated reference to the
   calibrated fingertip;
3. ``signal = calibrated fingertip - map(calibrated reference)``: what the sticker adds.

`AmbientCalibration` is saved as versioned JSON (uT at the edge), refused with a
`CalibrationError` naming the file and key when corrupt; `CalibratedMagnetometer` wraps any
`Magnetometer` so every sample's field is the signal. Figures: docs/notes/2026-12-14-serial.md.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
from numpy.typing import ArrayLike

from ..errors import CalibrationError, SensorError
from .base import Magnetometer, Sample, SensorStats

FORMAT = "magsticker.ambient_calibration"
VERSION = 1
#: Earth's field is 25 to 65 uT everywhere, so turning a chip through all orientations
#: swings each axis by at least this much either side of its centre, T
MIN_HALF_RANGE = 10e-6
#: after hard-iron correction a sweep lies on a sphere: largest relative spread of radii
MAX_RADIUS_SPREAD = 0.3


@dataclass(frozen=True)
class AmbientCalibration:
    """Hard-iron offsets, per-axis scales and the reference-to-fingertip affine map.

    Attributes:
        fingertip_offset: (3,) T.
        fingertip_scale: (3,) dimensionless.
        reference_offset: (3,) T.
        reference_scale: (3,) dimensionless.
        affine: (4, 4) homogeneous map, calibrated reference -> calibrated fingertip
            (linear part dimensionless, translation column T).
        residual_rms: RMS of the signal over the sweep itself, T (per component).
        samples: number of sweep samples it was fitted on.
    """

    fingertip_offset: np.ndarray
    fingertip_scale: np.ndarray
    reference_offset: np.ndarray
    reference_scale: np.ndarray
    affine: np.ndarray
    residual_rms: float = float("nan")
    samples: int = 0

    def signal(self, fingertip: ArrayLike, reference: ArrayLike) -> np.ndarray:
        """Signal (N, 3) T from raw fingertip and reference fields (N, 3) T."""
        f = (np.atleast_2d(fingertip) - self.fingertip_offset) * self.fingertip_scale
        r = (np.atleast_2d(reference) - self.reference_offset) * self.reference_scale
        return f - (r @ self.affine[:3, :3].T + self.affine[:3, 3])

    def apply(self, sample: Sample) -> np.ndarray:
        """The sample's signal (3,) T: its fingertip field minus the mapped ambient field."""
        if sample.reference is None:
            raise SensorError("ambient calibration needs the reference chip, but the sample "
                              f"(seq {sample.seq}) has no reference reading")
        return self.signal(sample.field, sample.reference)[0]

    # ------------------------------------------------------------ files
    def to_json(self) -> dict[str, Any]:
        """The calibration file's contents (uT at the edge), a JSON object."""
        uT = 1e6
        return {
            "format": FORMAT, "version": VERSION, "units": "uT",
            "fingertip": {"offset_uT": (self.fingertip_offset * uT).tolist(),
                          "scale": self.fingertip_scale.tolist()},
            "reference": {"offset_uT": (self.reference_offset * uT).tolist(),
                          "scale": self.reference_scale.tolist()},
            "affine": [list(row[:3]) + [row[3] * uT] for row in self.affine[:3].tolist()]
                      + [[0.0, 0.0, 0.0, 1.0]],
            "fit": {"samples": self.samples, "residual_rms_uT": self.residual_rms * uT,
                    "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")},
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the calibration file (:meth:`to_json`) to ``path``."""
        Path(path).write_text(json.dumps(self.to_json(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> AmbientCalibration:
        """Read a calibration file; :class:`CalibrationError` names the file and the bad key."""
        path = str(path)
        try:
            doc = json.loads(Path(path).read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise CalibrationError(f"{path}: not a readable JSON calibration file ({e})") from e
        return cls.from_json(doc, path)

    @classmethod
    def from_json(cls, doc: object, path: str = "<json>") -> AmbientCalibration:
        """A calibration from a parsed file; :class:`CalibrationError` names ``path`` and the bad key."""
        def bad(key: str, msg: str) -> NoReturn:
            raise CalibrationError(f"{path}: [{key}] {msg}")

        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            bad("format", f"must be {FORMAT!r}; this is not an ambient calibration")
        if doc.get("version") != VERSION:
            bad("version", f"must be {VERSION}; instead received {doc.get('version')!r}")

        def arr(keys: Sequence[str], shape: tuple[int, ...]) -> np.ndarray:
            v: Any = doc
            try:
                for k in keys:
                    v = v[k]
                a = np.asarray(v, dtype=float)
            except (KeyError, TypeError, ValueError):
                bad(".".join(keys), f"missing or not numbers (expected shape {shape})")
            if a.shape != shape or not np.all(np.isfinite(a)):
                bad(".".join(keys), f"must be finite numbers of shape {shape}; instead received {v!r}")
            return a

        aff = arr(["affine"], (4, 4))
        if not np.allclose(aff[3], [0, 0, 0, 1]):
            bad("affine", "last row must be [0, 0, 0, 1]")
        aff[:3, 3] *= 1e-6
        scales = [arr([chip, "scale"], (3,)) for chip in ("fingertip", "reference")]
        for chip, s in zip(("fingertip", "reference"), scales):
            if np.any(s <= 0):
                bad(f"{chip}.scale", f"must be positive; instead received {s.tolist()}")
        fit = doc.get("fit", {}) if isinstance(doc.get("fit", {}), dict) else {}
        return cls(arr(["fingertip", "offset_uT"], (3,)) * 1e-6, scales[0],
                   arr(["reference", "offset_uT"], (3,)) * 1e-6, scales[1], aff,
                   float(fit.get("residual_rms_uT", float("nan"))) * 1e-6, int(fit.get("samples", 0)))


def hard_iron(field: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Offset (3,) T and scale (3,) of one chip's sweep (N, 3) T: (max + min) / 2 and
    mean(half range) / half range per axis."""
    lo, hi = field.min(axis=0), field.max(axis=0)
    half = (hi - lo) / 2
    return (hi + lo) / 2, half.mean() / half


def _check_coverage(name: str, x: np.ndarray) -> None:
    half = (x.max(axis=0) - x.min(axis=0)) / 2
    spread = float("inf")
    if np.all(half > 0):
        offset, scale = hard_iron(x)
        radius = np.linalg.norm((x - offset) * scale, axis=1)
        spread = radius.std() / radius.mean()
    if np.any(half < MIN_HALF_RANGE) or spread > MAX_RADIUS_SPREAD:
        raise CalibrationError(
            f"the sweep does not cover enough orientations: the {name} chip's half range is "
            f"{np.round(half * 1e6, 1).tolist()} uT (need >= {MIN_HALF_RANGE * 1e6:g} uT on "
            f"every axis) and its radii spread {spread:.0%} (need <= {MAX_RADIUS_SPREAD:.0%}); "
            "turn the fingertip through every orientation, far from stickers")


def fit_ambient(fingertip: ArrayLike, reference: ArrayLike) -> AmbientCalibration:
    """Fit the calibration on a free-motion sweep: fingertip and reference fields (N, 3) T,
    paired sample by sample, taken far from any sticker."""
    f = np.asarray(fingertip, float)
    r = np.asarray(reference, float)
    if f.ndim != 2 or f.shape[1] != 3 or f.shape != r.shape or len(f) < 20:
        raise CalibrationError(f"an ambient sweep needs paired (N, 3) fields with N >= 20; "
                               f"instead received {f.shape} and {r.shape}")
    for name, x in (("fingertip", f), ("reference", r)):
        _check_coverage(name, x)
    fo, fs = hard_iron(f)
    ro, rs = hard_iron(r)
    fc, rc = (f - fo) * fs, (r - ro) * rs
    design = np.hstack([rc, np.ones((len(rc), 1))])
    m, *_ = np.linalg.lstsq(design, fc, rcond=None)
    affine = np.eye(4)
    affine[:3, :] = m.T
    cal = AmbientCalibration(fo, fs, ro, rs, affine, samples=len(f))
    res = cal.signal(f, r)
    return replace(cal, residual_rms=float(np.sqrt(np.mean(res ** 2))))


def fit_from_samples(samples: list[Sample]) -> AmbientCalibration:
    """:func:`fit_ambient` on samples with a reference reading; saturated ones are skipped."""
    good = [(s.field, s.reference) for s in samples if s.reference is not None and not s.saturated]
    if len(good) < len(samples) // 2 or not good:
        raise CalibrationError(f"only {len(good)} of {len(samples)} sweep samples have an "
                               "unsaturated reference reading; is the reference chip connected?")
    return fit_ambient(np.stack([f for f, _ in good]), np.stack([r for _, r in good]))


def record_sweep(mag: Magnetometer, duration: float = 45.0) -> list[Sample]:
    """Collect ``duration`` s of samples while someone turns the fingertip through every
    orientation, far from stickers (the authors: 45 s)."""
    end = mag.now() + duration
    out: list[Sample] = []
    while mag.now() < end:
        out.append(mag.read(timeout=1.0))
    return out


class CalibratedMagnetometer(Magnetometer):
    """Wraps a magnetometer so every sample's ``field`` is the ambient-free signal.

    The raw reference reading stays in ``sample.reference``.
    """

    def __init__(self, inner: Magnetometer, calibration: AmbientCalibration):
        self.inner, self.calibration = inner, calibration
        self.rate_hz = inner.rate_hz

    def connect(self) -> None:
        self.inner.connect()

    def disconnect(self) -> None:
        self.inner.disconnect()

    def _fix(self, s: Sample) -> Sample:
        return replace(s, field=self.calibration.apply(s))

    def read(self, timeout: float = 1.0) -> Sample:
        return self._fix(self.inner.read(timeout))

    def read_available(self) -> list[Sample]:
        return [self._fix(s) for s in self.inner.read_available()]

    def latest(self) -> Sample | None:
        s = self.inner.latest()
        return None if s is None else self._fix(s)

    @property
    def stats(self) -> SensorStats:
        """The wrapped magnetometer's counts."""
        return self.inner.stats

    def now(self) -> float:
        return self.inner.now()


__all__ = ["AmbientCalibration", "CalibratedMagnetometer", "fit_ambient", "fit_from_samples",
           "hard_iron", "record_sweep"]
