"""Force calibration on a force stand, and its held-out evaluation.

As a bench operator would: press the sticker through loading / unloading cycles at several
crosshead speeds; from each cycle take what the instruments give (crosshead position, load
cell, the fingertip's Bz) and turn it into rows of :func:`~.force.fit_force_calibration`
(:func:`cycle_rows`): first contact is the first loading sample whose load exceeds
``CONTACT_FORCE``; compression the crosshead's travel past it; the signal change Bz minus
the approach curve's value at the contact point (a quadratic over the last
``APPROACH_WINDOW`` before contact: one noisy sample would bias the whole cycle). Then fit,
and score the estimator on held-out cycles at speeds not used for fitting: RMS force error
against the stand's force over 0 to 20 N, per branch and overall (:func:`calibrate`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import CalibrationError, ConfigError
from ..units import MM, MM_PER_MIN
from .force import (
    ForceCalibration,
    ForceEstimator,
    FusedForceEstimator,
    MotionCurves,
    _fit_branch,
    fit_force_calibration,
)

#: load, N, that marks first contact on the stand
CONTACT_FORCE = 0.05
#: crosshead travel before contact fitted for the contact signal, m
APPROACH_WINDOW = 0.5 * MM
#: calibration and held-out speeds (the paper's four, split outer / inner), m/s
CAL_SPEEDS = (25 * MM_PER_MIN, 100 * MM_PER_MIN)
HELD_OUT_SPEEDS = (50 * MM_PER_MIN, 75 * MM_PER_MIN)
#: force range the target is stated over, N
FORCE_RANGE = (0.0, 20.0)


def contact_value(gap, bz, g0: float, window: float = APPROACH_WINDOW) -> float:
    """Bz, T, at crosshead position ``g0`` m from the approach just before it.

    A quadratic least-squares fit of ``bz`` (N,) T against ``gap`` (N,) m over
    ``g0 <= gap <= g0 + window``, evaluated at ``g0``.
    """
    gap, bz = np.asarray(gap, float), np.asarray(bz, float)
    m = (gap >= g0) & (gap <= g0 + window)
    if m.sum() < 5:
        raise CalibrationError(f"only {int(m.sum())} samples in the {window / MM:g} mm before contact; "
                               "need at least 5 (start the cycle higher or sample faster)")
    c = np.polyfit(gap[m] - g0, bz[m], 2)
    return float(c[-1])


@dataclass(frozen=True)
class CycleRows:
    """One cycle as the instruments give it: rows (compression m, signal change T,
    load N, direction) from first contact, the true force N (scoring only), and the
    contact point (crosshead m, Bz T)."""

    rows: np.ndarray
    force_true: np.ndarray
    contact_gap: float
    contact_bz: float
    #: the whole run as the instruments give it (crosshead gap m, Bz T, load N), and the
    #: true force N (scoring only): for the motion curves and the fused estimator
    gap: np.ndarray | None = None
    bz: np.ndarray | None = None
    load: np.ndarray | None = None
    force_true_run: np.ndarray | None = None


def contact_point(run, contact_force: float = CONTACT_FORCE, upto: float = 3.0) -> tuple[int, float]:
    """First contact of a run: (index of the first loading sample over ``contact_force`` N,
    crosshead position m where the load extrapolates to zero).

    The load rises about linearly from contact, so a line through the loading samples
    between ``contact_force`` and ``upto`` N, extended to zero load, places contact
    between samples (one sample at 100 mm/min and 18 Hz is 0.09 mm of travel).
    """
    load = run.direction > 0
    touched = np.flatnonzero(load & (run.force > contact_force))
    if len(touched) == 0:
        raise CalibrationError(f"no load above {contact_force} N in the run at "
                               f"{run.speed / MM_PER_MIN:g} mm/min: the pad never touched the sticker")
    i0 = int(touched[0])
    m = load & (run.force > contact_force) & (run.force < upto)
    g0 = float(run.gap[i0])
    if m.sum() >= 2:
        a, b = np.polyfit(run.gap[m], run.force[m], 1)
        if a < 0:  # load grows as the gap closes
            g0 = float(np.clip(-b / a, run.gap[i0], run.gap[i0] + run.speed / 1.0))
    return i0, g0


def cycle_rows(run, contact_force: float = CONTACT_FORCE, window: float = APPROACH_WINDOW) -> CycleRows:
    """Rows of one force-stand run (``sim.force_stand.StandRun``'s fields) from first contact on.

    The approach window grows to hold at least 10 samples at slow chip rates."""
    i0, g0 = contact_point(run, contact_force)
    dt = float(np.median(np.diff(run.t))) if len(run.t) > 1 else 0.0
    window = max(window, 10 * run.speed * dt)
    approach = (run.direction > 0) & (np.arange(len(run.t)) < i0)
    s0 = contact_value(run.gap[approach], run.bz[approach], g0, window)
    sel = (np.arange(len(run.t)) >= i0) & ~run.saturated & (run.gap <= g0)  # in contact (crosshead)
    rows = np.column_stack([g0 - run.gap[sel], run.bz[sel] - s0, run.force[sel], run.direction[sel]])
    ok = ~run.saturated
    return CycleRows(rows, run.force_true[sel], g0, s0, run.gap[ok], run.bz[ok], run.force[ok],
                     run.force_true[ok])


def signal_on_compression(cycles, degree: int = 4) -> list[np.ndarray]:
    """The calibration rows with each measured signal change replaced by its branch's
    least-squares polynomial in compression (pooled over the cycles, through 0 at contact).

    The crosshead knows the compression far better than the chip's noisy signal does;
    fitting force against the noisy signal directly would flatten the curve (errors in
    the regressor), so the curve is fitted as force against the expected signal."""
    rows = [c.rows.copy() for c in cycles]
    a = np.concatenate(rows)
    for sign in (1.0, -1.0):
        m = np.sign(a[:, 3]) == sign
        d, s = a[m, 0], a[m, 1]
        powers = np.column_stack([d**k for k in range(1, degree + 1)])
        coef, *_ = np.linalg.lstsq(powers, s, rcond=None)
        for r in rows:
            mm_ = np.sign(r[:, 3]) == sign
            r[mm_, 1] = np.column_stack([r[mm_, 0] ** k for k in range(1, degree + 1)]) @ coef
    return rows


def force_errors(cal: ForceCalibration, cycles, noise_sd: float, smoothing: float = 0.0,
                 force_range=FORCE_RANGE) -> dict:
    """RMS force error, N, of :class:`ForceEstimator` on ``cycles`` (CycleRows), per branch.

    Each cycle's samples run through a fresh estimator from first contact; errors count
    where the true force is inside ``force_range`` (N) and above 0.
    """
    err: dict[str, list[float]] = {"loading": [], "unloading": []}
    for c in cycles:
        est = ForceEstimator(cal, noise_sd=noise_sd, smoothing=smoothing)
        for row, f in zip(c.rows, c.force_true):
            e = est.update(row[1])
            if force_range[0] < f <= force_range[1]:
                err["loading" if row[3] > 0 else "unloading"].append(e.force_N - f)

    def rms(x):
        return float(np.sqrt(np.mean(np.square(x)))) if len(x) else float("nan")

    both = err["loading"] + err["unloading"]
    return {"rms_N": rms(both), "loading_rms_N": rms(err["loading"]),
            "unloading_rms_N": rms(err["unloading"]), "samples": len(both),
            "bias_N": float(np.mean(both)) if both else float("nan")}


#: bin width of the signal-against-position curve, m
SIGNAL_BIN = 0.02 * MM
#: candidate blend travels after a reversal, m (the one that fits the calibration cycles best is kept)
TRANSITIONS = tuple(x * MM for x in (0.01, 0.02, 0.04, 0.08))


def fit_motion_curves(cycles, ambient: float, noise_sd: float, knots: int = 16,
                      min_force: float = CONTACT_FORCE) -> MotionCurves:
    """:class:`MotionCurves` from calibration cycles (CycleRows with their whole runs).

    Force against compression per branch from the load cell (compression = crosshead
    travel past the load-cell contact point); the signal against position from the
    binned mean Bz (minus ``ambient``) of every sample of every cycle, made increasing
    (pool-adjacent-violators); the reversal blend travel from :data:`TRANSITIONS`, the one
    whose estimator fits the calibration cycles' load cell best.
    """
    a = np.concatenate([c.rows for c in cycles])
    branches = []
    for sign, name in ((1, "loading"), (-1, "unloading")):
        m = (np.sign(a[:, 3]) == sign) & (a[:, 2] >= min_force)
        if m.sum() < 3 * knots:
            raise CalibrationError(f"motion {name}: {int(m.sum())} rows in contact; need at least {3 * knots}")
        branches.append(_fit_branch(np.r_[0.0, a[m, 0]], np.r_[0.0, a[m, 2]], knots))
    if any(c.gap is None for c in cycles):
        raise CalibrationError("motion curves need the whole runs (CycleRows from cycle_rows)")
    x = np.concatenate([c.contact_gap - c.gap for c in cycles])  # + into the sticker
    y = np.concatenate([c.bz for c in cycles]) - ambient
    lo = max(min(c.contact_gap - c.gap.max() for c in cycles), -10 * MM)
    hi = min(x.max(), min((c.contact_gap - c.gap).max() for c in cycles))
    edges = np.arange(lo, hi + SIGNAL_BIN / 2, SIGNAL_BIN)
    idx = np.digitize(x, edges) - 1
    keep = (idx >= 0) & (idx < len(edges) - 1)
    cnt = np.bincount(idx[keep], minlength=len(edges) - 1)
    xs = np.bincount(idx[keep], x[keep], minlength=len(edges) - 1)
    ys = np.bincount(idx[keep], y[keep], minlength=len(edges) - 1)
    ok = cnt > 0
    px, py, w = xs[ok] / cnt[ok], ys[ok] / cnt[ok], cnt[ok]
    py = isotonic_weighted(py, w)
    keep2 = np.r_[True, np.diff(px) > 0]
    curves = MotionCurves(branches[0], branches[1], px[keep2], py[keep2], TRANSITIONS[0])
    best, best_err = TRANSITIONS[0], np.inf
    for tr in TRANSITIONS:
        curves.transition = tr
        cal = ForceCalibration(branches[0], branches[1], {}, curves)
        err = []
        for c in cycles:  # against the load cell, all calibration data
            est = FusedForceEstimator(cal, noise_sd, ambient)
            for g, b, f in zip(c.gap, c.bz, c.load):
                e = est.update(-g, b)
                if f > min_force:
                    err.append(e.force_N - f)
        rms = float(np.sqrt(np.mean(np.square(err))))
        if rms < best_err:
            best, best_err = tr, rms
    curves.transition = best
    return curves


def isotonic_weighted(y, w):
    from .force import isotonic

    return isotonic(y, w)


def fused_errors(cal: ForceCalibration, cycles, noise_sd: float, ambient: float, rng,
                 force_range=FORCE_RANGE, ambient_sd: float | None = None) -> dict:
    """RMS force error, N, of :class:`FusedForceEstimator` on held-out ``cycles``.

    Each cycle's crosshead positions get an unknown random offset (the estimator must find
    contact from the signal); errors count where the true force is in ``force_range``."""
    err: dict[str, list[float]] = {"loading": [], "unloading": []}
    p0_err = []
    for c in cycles:
        est = FusedForceEstimator(cal, noise_sd, ambient, ambient_sd=ambient_sd)
        offset = float(rng.uniform(-5 * MM, 5 * MM))
        prev = None
        for g, b, f in zip(c.gap, c.bz, c.force_true_run):
            p = offset - g
            e = est.update(p, b)
            loading = prev is None or p >= prev
            prev = p
            if force_range[0] < f <= force_range[1]:
                err["loading" if loading else "unloading"].append(e.force_N - f)
        p0_err.append(est.contact_position - (offset - c.contact_gap))

    def rms(x):
        return float(np.sqrt(np.mean(np.square(x)))) if len(x) else float("nan")

    both = err["loading"] + err["unloading"]
    return {"rms_N": rms(both), "loading_rms_N": rms(err["loading"]),
            "unloading_rms_N": rms(err["unloading"]), "samples": len(both),
            "bias_N": float(np.mean(both)) if both else float("nan"),
            "contact_position_error_mm": [round(float(v) / MM, 4) for v in p0_err]}


@dataclass
class CalibrationReport:
    """A calibration and how well it does on held-out cycles."""

    calibration: ForceCalibration
    evaluation: dict
    meta: dict = field(default_factory=dict)


def stand_cycles(stand, speeds, cycles: int, depth: float | None, start_gap: float, seed0: int,
                 progress=None, done0: int = 0, total: int | None = None) -> list[CycleRows]:
    """``cycles`` runs at each of ``speeds`` (m/s), as rows."""
    out: list[CycleRows] = []
    k = done0
    for v in speeds:
        for j in range(cycles):
            run = stand.run(v, start_gap=start_gap, depth=depth, seed=seed0 + 1000 * len(out) + j)
            out.append(cycle_rows(run))
            k += 1
            if progress:
                progress(k, total)
    return out


def calibrate(stand, speeds=CAL_SPEEDS, held_out=HELD_OUT_SPEEDS, cycles: int = 3,
              held_out_cycles: int = 2, depth: float | None = None, start_gap: float = 2 * MM,
              smoothing=(0, 2, 4, 8, 16), denoise: bool = False, progress=None) -> CalibrationReport:
    """Calibrate one sticker on ``stand`` (a ``sim.force_stand.ForceStand`` or a real one like it).

    Args:
        speeds: crosshead speeds used for fitting, m/s.
        held_out: speeds used only for evaluation, m/s (must differ from ``speeds``).
        cycles, held_out_cycles: cycles per speed.
        depth: compression of each cycle, m (default half the thickness).
        start_gap: crosshead start above the sticker, m (the approach gives the contact signal).
        smoothing: estimator smoothing settings (samples) to evaluate; the best is reported.
        denoise: fit force against the signal expected at each compression
            (:func:`signal_on_compression`) rather than against the raw noisy signal.
    """
    speeds, held_out = tuple(float(v) for v in speeds), tuple(float(v) for v in held_out)
    if not speeds or not held_out:
        raise ConfigError("calibration needs at least one calibration speed and one held-out speed")
    if set(np.round(np.array(speeds) / MM_PER_MIN, 6)) & set(np.round(np.array(held_out) / MM_PER_MIN, 6)):
        raise ConfigError("held-out speeds must differ from the calibration speeds (mm/min): "
                          f"{[v / MM_PER_MIN for v in speeds]} vs {[v / MM_PER_MIN for v in held_out]}")
    total = cycles * len(speeds) + held_out_cycles * len(held_out)
    train = stand_cycles(stand, speeds, cycles, depth, start_gap, 0, progress, 0, total)
    test = stand_cycles(stand, held_out, held_out_cycles, depth, start_gap, 500_000, progress,
                        len(train), total)
    s = stand.settings
    meta = {"sticker": stand.spec.name, "shape": stand.spec.shape,
            "radius_mm": stand.spec.radius / MM, "thickness_mm": stand.spec.thickness / MM,
            "scene": stand.scene.name, "sensor": "mlx90393", "sensor_settings": s.describe(),
            "speeds_mm_min": [v / MM_PER_MIN for v in speeds], "cycles": cycles,
            "signal": "Bz change from first contact, T", "denoised": bool(denoise)}
    rows = signal_on_compression(train) if denoise else [c.rows for c in train]
    cal = fit_force_calibration(rows, meta=meta)
    noise_z = float(np.hypot(s.noise_sd[2], s.lsb[2] / np.sqrt(12.0)))  # noise + quantization
    ambient_cal = float(stand.baseline(seed=1)[2])  # sticker off the plate, before calibrating
    cal.motion = fit_motion_curves(train, ambient_cal, noise_z)
    meta["ambient_bz_T"] = ambient_cal
    evals = {str(k): force_errors(cal, test, noise_z, smoothing=k) for k in smoothing}
    best = min(evals, key=lambda k: evals[k]["rms_N"])
    ambient_test = float(stand.baseline(seed=2)[2])  # measured again before the held-out cycles
    fused = fused_errors(cal, test, noise_z, ambient_test, np.random.default_rng([7, len(test)]))
    # the same with the ambient fitted too and only a loose prior (10 uT): no baseline needed
    fused_free = fused_errors(cal, test, noise_z, ambient_test + 5e-6, np.random.default_rng([7, len(test)]),
                              ambient_sd=10e-6)
    evaluation = {"held_out_speeds_mm_min": [v / MM_PER_MIN for v in held_out],
                  "fused": fused, "fused_ambient_fitted": fused_free,
                  "transition_mm": cal.motion.transition / MM,
                  "held_out_cycles": held_out_cycles, "denoised": bool(denoise), "noise_z_uT": noise_z * 1e6,
                  "by_smoothing": evals, "best_smoothing": float(best), "best": evals[best],
                  "force_range_N": list(FORCE_RANGE)}
    return CalibrationReport(cal, evaluation, meta)
