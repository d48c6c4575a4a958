"""Force from the fingertip signal: calibration on force-stand cycles, and two estimators.

A :class:`ForceCalibration` holds two monotone curves of force, N, against signal change, T
(from the value at first contact): loading and unloading, since the viscoelastic sticker
pushes harder while loading than while unloading at one signal change. It is saved and
read as versioned JSON (:meth:`ForceCalibration.load` refuses a corrupt file, another
version, or other hardware with :class:`~magsticker.errors.CalibrationError`).
:class:`ForceEstimator` follows the branch the signal moves along. Version 2 files may also
hold :class:`MotionCurves` for :class:`FusedForceEstimator`, which uses the pad's known
motion with the signal (a force stand, a rigid object; on a soft object use
:class:`ForceEstimator`). How the curves are fitted and why: docs/notes/design-contact.md.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.interpolate import PchipInterpolator

from ..errors import CalibrationError, ConfigError

FORMAT = "magsticker.force_calibration"
VERSION = 2
READABLE_VERSIONS = (1, 2)


def isotonic(y, w=None) -> np.ndarray:
    """Non-decreasing least-squares fit to ``y`` (in the given order), pool-adjacent-violators."""
    y = np.asarray(y, float)
    w = np.ones_like(y) if w is None else np.asarray(w, float)
    vals: list[float] = []
    wts: list[float] = []
    cnt: list[int] = []
    for yi, wi in zip(y, w):
        vals.append(yi)
        wts.append(wi)
        cnt.append(1)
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
    knot_s: list[float] = []
    knot_f: list[float] = []
    for a, b in zip(edges[:-1], edges[1:]):
        m = (s >= a) & (s <= b)
        if m.any():
            knot_s.append(s[m].mean())
            knot_f.append(fi[m].mean())
    ks, kf = np.array(knot_s), np.maximum.accumulate(np.array(knot_f))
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
    motion: MotionCurves | None = None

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
        d = {"format": FORMAT, "version": VERSION, "meta": self.meta,
             "loading": br(self.loading), "unloading": br(self.unloading)}
        if self.motion is not None:
            m = self.motion
            d["motion"] = {"loading": {"compression_m": m.loading.signal.tolist(), "force_N": m.loading.force.tolist(),
                                       "residual_sd_N": m.loading.residual_sd},
                           "unloading": {"compression_m": m.unloading.signal.tolist(),
                                         "force_N": m.unloading.force.tolist(),
                                         "residual_sd_N": m.unloading.residual_sd},
                           "position_m": m.position.tolist(), "signal_T": m.signal.tolist(),
                           "transition_m": m.transition}
        return d

    def save(self, path) -> None:
        """Write the calibration as JSON to ``path``."""
        Path(path).write_text(json.dumps(self.to_dict(), indent=1))

    @classmethod
    def load(cls, path, expect: dict | None = None) -> ForceCalibration:
        """Read a calibration; refuses a corrupt file, another version, or one whose meta
        differs from ``expect`` (e.g. ``{"sticker": "pipette"}``) with :class:`CalibrationError`."""
        path = Path(path)
        try:
            d = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise CalibrationError(f"{path}: cannot read a force calibration: {e}") from None
        return cls.from_dict(d, str(path), expect)

    @classmethod
    def from_dict(cls, d, where: str = "<dict>", expect: dict | None = None) -> ForceCalibration:
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise CalibrationError(f"{where}: [format] is not {FORMAT!r}")
        if d.get("version") not in READABLE_VERSIONS:
            raise CalibrationError(f"{where}: [version] is {d.get('version')!r}; this magsticker reads "
                                   f"versions {', '.join(map(str, READABLE_VERSIONS))}")
        meta = d.get("meta", {})
        for k, v in (expect or {}).items():
            if meta.get(k) != v:
                raise CalibrationError(f"{where}: [meta.{k}] is {meta.get(k)!r}, expected {v!r}: "
                                       "this calibration is for other hardware")
        motion = None
        if d["version"] >= 2 and d.get("motion") is not None:
            motion = _motion_from(d["motion"], where)
        return cls(_branch_from(d, "loading", where), _branch_from(d, "unloading", where), meta, motion)


def _motion_from(m, where) -> MotionCurves:
    if not isinstance(m, dict):
        raise CalibrationError(f"{where}: [motion] must be an object")
    lo = _branch_from(m, "loading", f"{where} motion", "compression_m")
    un = _branch_from(m, "unloading", f"{where} motion", "compression_m")
    try:
        x, sig, tr = np.asarray(m["position_m"], float), np.asarray(m["signal_T"], float), float(m["transition_m"])
    except (TypeError, KeyError, ValueError) as e:
        raise CalibrationError(f"{where}: [motion] needs position_m, signal_T lists and transition_m ({e})") from None
    if x.ndim != 1 or x.shape != sig.shape or len(x) < 3 or not (np.all(np.isfinite(x)) and np.all(np.isfinite(sig))):
        raise CalibrationError(f"{where}: [motion] position_m and signal_T must be equal lists of >= 3 finite numbers")
    if np.any(np.diff(x) <= 0) or not (np.isfinite(tr) and tr > 0):
        raise CalibrationError(f"{where}: [motion] position_m must increase and transition_m be > 0")
    return MotionCurves(lo, un, x, sig, tr)


def _branch_from(d, key, where, x_key: str = "signal_T") -> Branch:
    b = d.get(key)
    try:
        s, f = np.asarray(b[x_key], float), np.asarray(b["force_N"], float)
        sd = float(b["residual_sd_N"])
    except (TypeError, KeyError, ValueError) as e:
        raise CalibrationError(f"{where}: [{key}] needs {x_key}, force_N, residual_sd_N lists ({e})") from None
    if s.ndim != 1 or s.shape != f.shape or len(s) < 3:
        raise CalibrationError(f"{where}: [{key}] {x_key} and force_N must be equal lists of >= 3 numbers")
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
        self._s: float | None = None
        self._v = 0.0
        self.branch = "loading"
        self._extreme = -np.inf
        self._rev_s: float | None = None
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


# -- fused with the pad's known motion ---------------------------------------------------
@dataclass
class MotionCurves:
    """What :class:`FusedForceEstimator` needs. SI units.

    Attributes:
        loading, unloading: force N against compression m (the pad's travel past first
            contact), one monotone branch each (:class:`Branch` with compression as its x).
        position: (K,) pad position relative to first contact, m, increasing into the
            sticker (negative: still above it).
        signal: (K,) the chip's Bz minus the ambient at those positions, T (increasing).
        transition: pad travel after a reversal over which the force blends from one
            branch to the other, m.
    """

    loading: Branch
    unloading: Branch
    position: np.ndarray
    signal: np.ndarray
    transition: float

    def __post_init__(self):
        self.position = np.asarray(self.position, float)
        self.signal = np.asarray(self.signal, float)
        k = max(2, len(self.position) // 10)
        self._slope_lo = float(np.polyfit(self.position[:k], self.signal[:k], 1)[0])
        self._slope_hi = float(np.polyfit(self.position[-k:], self.signal[-k:], 1)[0])

    def signal_at(self, x) -> np.ndarray:
        """Expected Bz minus ambient, T, with the pad at ``x`` m from first contact (linear
        beyond the calibrated range)."""
        x = np.asarray(x, float)
        p, s = self.position, self.signal
        y = np.interp(x, p, s)
        y = np.where(x < p[0], s[0] + self._slope_lo * (x - p[0]), y)
        return np.where(x > p[-1], s[-1] + self._slope_hi * (x - p[-1]), y)

    def position_of(self, y: float) -> float:
        """The calibrated position whose signal is ``y`` T (S is increasing)."""
        return float(np.interp(y, np.maximum.accumulate(self.signal), self.position))


@dataclass
class _Candidates:
    """Candidate contact positions, m, and each one's residual sum of squares, T^2, and sum, T."""

    grid: np.ndarray
    sse: np.ndarray
    sum: np.ndarray


class FusedForceEstimator:
    """Force from the pad's known position and the signal (see module docstring).

    Per sample: the pad ``position`` (m, any zero, increasing as the pad moves into the
    sticker) and the chip's Bz (T). The estimator finds the contact position ``p0``
    by least squares of all samples against ``MotionCurves.signal_at(position - p0)``
    (a grid of candidates, ``search`` m either side of a first guess from the signal
    level, refined by a parabola), then gives the force of the branch the pad's motion
    is on at compression ``position - p0``, blended after a reversal.

    Args:
        calibration: a :class:`ForceCalibration` with ``motion``.
        noise_sd: Bz noise of one sample, T.
        ambient: Bz of the ambient field at the chip, T (measured with the sticker away).
        search: half-width of the contact-position search, m.
        step: grid spacing of the search, m.
        ambient_sd: uncertainty of ``ambient``, T. None: taken as exact. Otherwise the
            ambient is fitted with the contact position (profiled out per candidate,
            with ``ambient`` as a Gaussian prior of this sd; ``inf``: no prior). Possible
            because the signal's slope against the pad's position changes at contact.
    """

    def __init__(self, calibration: ForceCalibration, noise_sd: float, ambient: float = 0.0,
                 search: float = 0.5e-3, step: float = 2e-6, ambient_sd: float | None = None):
        if calibration.motion is None:
            raise CalibrationError("this force calibration has no motion curves (a version 1 file or "
                                   "one fitted without the stand's positions): use ForceEstimator")
        if not (noise_sd > 0 and search > 0 and step > 0):
            raise ConfigError(f"noise_sd (T), search and step (m) must be > 0; got {noise_sd}, {search}, {step}")
        self.cal, self.m = calibration, calibration.motion
        self.noise_sd, self.ambient = float(noise_sd), float(ambient)
        self.search, self.step = float(search), float(step)
        if ambient_sd is not None and not ambient_sd > 0:
            raise ConfigError(f"ambient_sd must be > 0 T (or None: ambient exact); got {ambient_sd}")
        self._lam = 0.0 if ambient_sd is None else (self.noise_sd / float(ambient_sd)) ** 2
        self.fit_ambient = ambient_sd is not None
        self.reset()

    def reset(self) -> None:
        self._cand: _Candidates | None = None
        self.ambient_fit = self.ambient
        self._pending: list[tuple[float, float]] = []
        self._p_prev: float | None = None
        self.branch = "loading"
        self._rev: tuple[float, float] | None = None  # (compression, force offset) at the last reversal
        self._last = (0.0, 0.0)  # (compression, force) of the previous sample
        self.contact_position = float("nan")
        self.n_used = 0

    def _add(self, cand: _Candidates, p: float, y: float) -> None:
        x = p - cand.grid
        r = y - self.m.signal_at(x)
        cand.sse += r * r
        cand.sum += r
        self.n_used += 1

    def _objective(self, cand: _Candidates) -> np.ndarray:
        if not self.fit_ambient:
            return cand.sse
        return cand.sse - cand.sum**2 / (self.n_used + self._lam)

    def _p0(self, cand: _Candidates) -> tuple[float, float]:
        obj = self._objective(cand)
        i = int(np.argmin(obj))
        p0 = float(cand.grid[i])
        if self.fit_ambient:
            self.ambient_fit = self.ambient + float(cand.sum[i] / (self.n_used + self._lam))
        if 0 < i < len(obj) - 1:
            a, b, c = obj[i - 1: i + 2]
            den = a - 2 * b + c
            if den > 0:
                p0 += 0.5 * (a - c) / den * self.step
                curv = den / self.step**2  # d2 SSE / dp0^2, 1/m^2 (SSE in T^2)
                return p0, float(np.sqrt(2.0 * self.noise_sd**2 / curv))
        return p0, float("inf")

    def update(self, position: float, bz: float) -> ForceEstimate:
        """Take one sample; the force estimate now."""
        p, b = float(position), float(bz)
        if not (np.isfinite(p) and np.isfinite(b)):
            raise ConfigError(f"position (m) and Bz (T) must be finite; got {position}, {bz}")
        y = b - self.ambient
        # direction from the known motion
        if self._p_prev is not None and p != self._p_prev:
            new = "loading" if p > self._p_prev else "unloading"
            if new != self.branch:
                d_rev, f_rev = self._last
                self._rev = (d_rev, f_rev - float(self._curve(new)(d_rev)))
                self.branch = new
        self._p_prev = p
        if y >= self.m.signal[0]:  # inside the calibrated signal range: informative
            if self._cand is None:
                guess = p - self.m.position_of(y)
                grid = guess + np.arange(-self.search, self.search + self.step / 2, self.step)
                self._cand = _Candidates(grid, np.zeros(len(grid)), np.zeros(len(grid)))
            self._add(self._cand, p, y)
        cand = self._cand
        if cand is None:
            return ForceEstimate(0.0, self.branch, True, 0.0)
        p0, sd_p0 = self._p0(cand)
        edge = min(abs(p0 - cand.grid[0]), abs(cand.grid[-1] - p0))
        self.contact_position = p0
        d = p - p0
        if d <= 0:
            self._last = (0.0, 0.0)
            return ForceEstimate(0.0, self.branch, bool(edge > 2 * self.step), 0.0)
        cur = self._curve(self.branch)
        f = float(cur(d))
        if self._rev is not None:
            f += self._rev[1] * np.exp(-abs(d - self._rev[0]) / self.m.transition)
        f = max(f, 0.0)
        self._last = (d, f)
        in_range = d <= cur.signal[-1] * 1.02 and edge > 2 * self.step
        sd = float(np.hypot(cur.residual_sd, cur.slope(d) * sd_p0)) if np.isfinite(sd_p0) else float("inf")
        return ForceEstimate(f, self.branch, bool(in_range), sd)

    def _curve(self, branch) -> Branch:
        return self.m.loading if branch == "loading" else self.m.unloading
