"""Force from the fingertip signal: calibration on force-stand cycles, and a branch-tracking estimator.

The soft sticker is viscoelastic: at one signal change the force is higher while
loading than while unloading. A calibration therefore holds two monotone curves,
force (N) against signal change (T, from the value at first contact), one per branch,
each fitted by isotonic regression (pool-adjacent-violators) and resampled on knots
at signal quantiles, interpolated with a monotone cubic (PCHIP). The estimator follows
the direction the signal moves, with a switching band so noise does not flip it, and
blends from one branch to the other after a reversal.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.interpolate import PchipInterpolator

from ..errors import CalibrationError, ConfigError

FORMAT = "magsticker.force_calibration"
VERSION = 1


def isotonic(y, w=None) -> np.ndarray:
    """Non-decreasing least-squares fit to ``y`` (in the given order), pool-adjacent-violators."""
    y = np.asarray(y, float)
    w = np.ones_like(y) if w is None else np.asarray(w, float)
    vals, wts, cnt = [], [], []
    for yi, wi in zip(y, w):
        vals.append(yi), wts.append(wi), cnt.append(1)
        while len(vals) > 1 and vals[-2] > vals[-1]:
            v1, w1, c1 = vals.pop(), wts.pop(), cnt.pop()
            vals[-1] = (vals[-1] * wts[-1] + v1 * w1) / (wts[-1] + w1)
            wts[-1] += w1
            cnt[-1] += c1
    return np.repeat(vals, cnt)


@dataclass
class Branch:
    """One monotone force curve: knots of signal change (T) and force (N)."""

    signal: np.ndarray
    force: np.ndarray
    residual_sd: float

    def __post_init__(self):
        self.signal = np.asarray(self.signal, float)
        self.force = np.asarray(self.force, float)
        self._f = PchipInterpolator(self.signal, self.force, extrapolate=False)
        self._df = self._f.derivative()

    def __call__(self, s) -> np.ndarray:
        s = np.clip(s, self.signal[0], self.signal[-1])
        return self._f(s)

    def slope(self, s) -> float:
        """dF/dS, N/T, at signal change ``s`` T."""
        return float(self._df(np.clip(s, self.signal[0], self.signal[-1])))


def _fit_branch(s, f, knots: int) -> Branch:
    order = np.argsort(s)
    s, f = s[order], f[order]
    fi = isotonic(f)
    edges = np.quantile(s, np.linspace(0, 1, knots + 1))
    ks, kf = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        m = (s >= a) & (s <= b)
        if m.any():
            ks.append(s[m].mean()), kf.append(fi[m].mean())
    ks, kf = np.array(ks), np.maximum.accumulate(np.array(kf))
    keep = np.r_[True, np.diff(ks) > 0]
    ks, kf = ks[keep], kf[keep]
    if len(ks) < 3:
        raise CalibrationError(f"a branch needs signal spread over at least 3 knots; got {len(ks)}")
    resid = f - PchipInterpolator(ks, kf)(np.clip(s, ks[0], ks[-1]))
    return Branch(ks, kf, float(np.sqrt(np.mean(resid**2))))


@dataclass
class ForceCalibration:
    """Loading and unloading curves of one sticker on one fingertip.

    Attributes:
        loading, unloading: the two branches.
        meta: what the calibration is for (sticker, sensor, speeds...), compared on load.
    """

    loading: Branch
    unloading: Branch
    meta: dict = field(default_factory=dict)

    @property
    def signal_range(self) -> tuple[float, float]:
        """Calibrated signal change, T (both branches)."""
        return (max(self.loading.signal[0], self.unloading.signal[0]),
                min(self.loading.signal[-1], self.unloading.signal[-1]))

    @property
    def force_range(self) -> tuple[float, float]:
        """Calibrated force, N."""
        return (0.0, float(min(self.loading.force[-1], self.unloading.force[-1])))

    def to_dict(self) -> dict:
        def br(b):
            return {"signal_T": b.signal.tolist(), "force_N": b.force.tolist(), "residual_sd_N": b.residual_sd}
        return {"format": FORMAT, "version": VERSION, "meta": self.meta,
                "loading": br(self.loading), "unloading": br(self.unloading)}

    def save(self, path) -> None:
        """Write the calibration as JSON to ``path``."""
        Path(path).write_text(json.dumps(self.to_dict(), indent=1))

    @classmethod
    def load(cls, path, expect: dict | None = None) -> "ForceCalibration":
        """Read a calibration; refuses a corrupt file, another version, or one whose meta
        differs from ``expect`` (e.g. ``{"sticker": "pipette"}``) with :class:`CalibrationError`."""
        path = Path(path)
        try:
            d = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise CalibrationError(f"{path}: cannot read a force calibration: {e}") from None
        return cls.from_dict(d, str(path), expect)

    @classmethod
    def from_dict(cls, d, where: str = "<dict>", expect: dict | None = None) -> "ForceCalibration":
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise CalibrationError(f"{where}: [format] is not {FORMAT!r}")
        if d.get("version") != VERSION:
            raise CalibrationError(f"{where}: [version] is {d.get('version')!r}; this magsticker reads "
                                   f"version {VERSION} only")
        meta = d.get("meta", {})
        for k, v in (expect or {}).items():
            if meta.get(k) != v:
                raise CalibrationError(f"{where}: [meta.{k}] is {meta.get(k)!r}, expected {v!r}: "
                                       "this calibration is for other hardware")
        return cls(_branch_from(d, "loading", where), _branch_from(d, "unloading", where), meta)


def _branch_from(d, key, where) -> Branch:
    b = d.get(key)
    try:
        s, f = np.asarray(b["signal_T"], float), np.asarray(b["force_N"], float)
        sd = float(b["residual_sd_N"])
    except (TypeError, KeyError, ValueError) as e:
        raise CalibrationError(f"{where}: [{key}] needs signal_T, force_N, residual_sd_N lists ({e})") from None
    if s.ndim != 1 or s.shape != f.shape or len(s) < 3:
        raise CalibrationError(f"{where}: [{key}] signal_T and force_N must be equal lists of >= 3 numbers")
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(f)) and np.isfinite(sd) and sd >= 0):
        raise CalibrationError(f"{where}: [{key}] holds non-finite values")
    if np.any(np.diff(s) <= 0) or np.any(np.diff(f) < 0):
        raise CalibrationError(f"{where}: [{key}] must increase: signal strictly, force not decreasing")
    return Branch(s, f, sd)


def fit_force_calibration(cycles, knots: int = 16, min_force: float = 0.05, meta: dict | None = None
                          ) -> ForceCalibration:
    """Fit the two branches from force-stand cycles.

    Args:
        cycles: sequences of rows (compression m, signal change T, force N, direction),
            direction > 0 while loading, < 0 while unloading; (N, 4) arrays work.
        knots: knots per branch.
        min_force: rows below this force, N, are off contact and ignored.
        meta: stored with the calibration (sticker, sensor, speeds ...).
    """
    rows = [np.asarray(c, float) for c in cycles]
    if not rows or any(r.ndim != 2 or r.shape[1] != 4 for r in rows):
        raise ConfigError("cycles must be a non-empty list of (N, 4) arrays: delta m, signal T, force N, direction")
    a = np.concatenate(rows)
    a = a[np.all(np.isfinite(a), axis=1)]
    branches = []
    for sign, name in ((1, "loading"), (-1, "unloading")):
        m = (np.sign(a[:, 3]) == sign) & (a[:, 2] >= min_force)
        if m.sum() < 3 * knots:
            raise CalibrationError(f"{name}: {int(m.sum())} rows in contact; need at least {3 * knots}")
        s, f = a[m, 1], a[m, 2]
        # force 0 at first contact: anchor each branch there
        branches.append(_fit_branch(np.r_[0.0, s], np.r_[0.0, f], knots))
    return ForceCalibration(branches[0], branches[1], dict(meta or {}))


@dataclass(frozen=True)
class ForceEstimate:
    """Attributes: force_N; branch "loading" | "unloading"; in_range (inside the calibrated
    signal change); sd (N, calibration residual and sensor noise)."""

    force_N: float
    branch: str
    in_range: bool
    sd: float


class ForceEstimator:
    """Force from a stream of signal changes (T, from first contact).

    Args:
        calibration: the sticker's :class:`ForceCalibration`.
        noise_sd: sensor noise of one signal change, T (sets the switching band and sd).
        band: signal reversal, T, needed to switch branch; 6 * noise_sd if None.
        transition: signal span, T, over which the force blends to the other branch after
            a reversal; a tenth of the calibrated signal span if None.
        smoothing: memory, in samples, of a critically damped g-h (alpha-beta) filter on the
            signal (0: none). It follows a ramp without lag, so loading at a steady speed
            is not biased, and trades noise for a short overshoot at reversals.
    """

    def __init__(self, calibration: ForceCalibration, noise_sd: float = 0.0, band: float | None = None,
                 transition: float | None = None, smoothing: float = 0.0):
        self.cal = calibration
        if smoothing < 0 or noise_sd < 0:
            raise ConfigError(f"noise_sd (T) and smoothing (samples) must be >= 0; got {noise_sd}, {smoothing}")
        theta = float(smoothing) / (1.0 + float(smoothing))
        self._g, self._h = 1.0 - theta**2, (1.0 - theta) ** 2
        g, h = self._g, self._h  # steady-state noise gain of the g-h filter (Brookner)
        gain = (2 * g**2 + 2 * h + g * h) / (g * (4 - 2 * g - h)) if smoothing > 0 else 1.0
        self.noise_sd = float(noise_sd) * np.sqrt(gain)
        lo, hi = calibration.signal_range
        self.band = 6.0 * self.noise_sd if band is None else float(band)
        self.transition = 0.1 * (hi - lo) if transition is None else float(transition)
        self.reset()

    def reset(self) -> None:
        self._s = None
        self.branch = "loading"
        self._extreme = -np.inf
        self._rev_s = None
        self._rev_offset = 0.0

    def _curve(self, branch):
        return self.cal.loading if branch == "loading" else self.cal.unloading

    def _raw(self, s) -> float:
        f = float(self._curve(self.branch)(s))
        if self._rev_s is not None and self.transition > 0:
            f += self._rev_offset * np.exp(-abs(s - self._rev_s) / self.transition)
        return f

    def update(self, signal_change: float) -> ForceEstimate:
        """Take one signal change, T; the force estimate now."""
        s = float(signal_change)
        if not np.isfinite(s):
            raise ConfigError(f"signal change must be finite (T); got {signal_change}")
        if self._s is None:
            self._s, self._v = s, 0.0
        else:
            pred = self._s + self._v
            r = s - pred
            self._s, self._v = pred + self._g * r, self._v + self._h * r
        s = self._s
        loading = self.branch == "loading"
        if (s > self._extreme) if loading else (s < self._extreme):
            self._extreme = s
        elif abs(s - self._extreme) > self.band:  # reversed by more than the band
            f_rev = self._raw(self._extreme)
            self.branch = "unloading" if loading else "loading"
            self._rev_s = self._extreme
            self._rev_offset = f_rev - float(self._curve(self.branch)(self._extreme))
            self._extreme = s
        f = max(self._raw(s), 0.0)
        lo, hi = self.cal.signal_range
        in_range = lo - self.band <= s <= hi + self.band
        cur = self._curve(self.branch)
        sd = float(np.hypot(cur.residual_sd, cur.slope(s) * self.noise_sd))
        return ForceEstimate(f, self.branch, bool(in_range), sd)
