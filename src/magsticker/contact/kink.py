"""The kink test: a slope change ("hinge") of the signal against the closing distance.

:func:`hinge_statistics` gives, for every sample and lag, the z statistic of a slope change
that many samples back over a polynomial approach fitted to the window; :func:`kink_threshold`
sets the |z| a declaration needs from a false-alarm rate; :func:`first_kink` finds the first
row that reaches it; :func:`hinge_fit` places one declared kink by least squares.
:class:`KinkPlan` gives a window and lags as closing distances, m, for any speed and rate.
Why these choices, and their numbers: docs/notes/design-contact.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import norm

from ..errors import ConfigError


def _cumsum0(x: np.ndarray) -> np.ndarray:
    """``[0, cumsum(x)]`` along the last axis: sums over any run of samples as differences of
    two entries (each row of a 2-D ``x`` summed as on its own)."""
    out = np.zeros((*x.shape[:-1], x.shape[-1] + 1))
    np.cumsum(x, axis=-1, out=out[..., 1:])
    return out


def _sums_at(c: np.ndarray, window: int, rows: np.ndarray) -> np.ndarray:
    """Sum over the last ``window`` samples ending at each index in ``rows`` (each
    >= window - 1), from ``c = _cumsum0(x)`` (per row of a 2-D ``c``)."""
    return c[..., rows + 1] - c[..., rows + 1 - window]


def _moments(u: np.ndarray, s: np.ndarray, top: int, k: int) -> np.ndarray:
    """Rows ``u**0 .. u**top`` (by repeated products: a float power is ~100x slower), then
    ``s * u**p`` for p = 0 .. k - 1."""
    out = np.empty((top + 1 + k, len(u)))
    out[0] = 1.0
    out[1] = u
    for p in range(2, top + 1):
        np.multiply(out[p - 1], u, out=out[p])
    np.multiply(s, out[:k], out=out[top + 1:])
    return out


def _hinge_inputs(closing, signal, window: int, lags, noise_sd: float,
                  degree: int) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """The inputs of :func:`hinge_statistics` as float arrays and int lags; ConfigError if bad."""
    u = np.asarray(closing, float)
    s = np.asarray(signal, float)
    lags = [int(m) for m in lags]
    if u.shape != s.shape or u.ndim != 1:
        raise ConfigError("closing and signal must be equal-length 1-D arrays")
    if min(lags) < 3 or window <= max(lags) + 3:
        raise ConfigError(f"lags must be >= 3 and window ({window}) > max lag + 3; got lags {lags}")
    if not noise_sd > 0:
        raise ConfigError(f"noise_sd must be > 0; got {noise_sd}")
    if degree not in (1, 2, 3):
        raise ConfigError(f"degree must be 1, 2 or 3; got {degree}")
    return u, s, lags


@dataclass(frozen=True)
class _Approach:
    """The polynomial approach fitted over every full window at once (normal equations)."""

    rows: np.ndarray  #: indices of the samples whose window is full
    cu: np.ndarray  #: rows ``_cumsum0(u**p)``, p = 0..2 degree (u the centred, scaled closing)
    cs: np.ndarray  #: rows ``_cumsum0(s * u**p)``, p = 0..degree
    normal: np.ndarray  #: (rows, k, k) normal matrices of the polynomial, k = degree + 1
    solved: np.ndarray  #: (rows, k) the normal matrices' inverse applied to the signal's moments


def _approach(u: np.ndarray, s: np.ndarray, window: int, degree: int) -> _Approach:
    n, k = len(u), degree + 1
    c = _cumsum0(_moments(u, s, 2 * degree, k))
    cu, cs = c[: 2 * degree + 1], c[2 * degree + 1:]
    rows = np.arange(window - 1, n)
    S = _sums_at(cu, window, rows)  # S_p, p = 0..2 degree
    A = np.empty((len(rows), k, k))
    for a in range(k):
        A[:, a, :] = S[a: a + k].T
    e0 = _sums_at(cs, window, rows).T
    A_inv_e0 = np.linalg.solve(A, e0[..., None])[..., 0]
    return _Approach(rows, cu, cs, A, A_inv_e0)


def _lag_z(fit: _Approach, u: np.ndarray, m: int) -> np.ndarray:
    """z of a ramp starting ``m`` samples back, the approach profiled out, on ``fit.rows``."""
    k, rows = fit.normal.shape[1], fit.rows
    P = _sums_at(fit.cu[: k + 1], m, rows)  # sub-window sums, p = 0..degree + 1
    Q = _sums_at(fit.cs[:2], m, rows)
    uk = u[rows - m + 1]  # closing at the kink sample k = i - m + 1
    c = (P[1: k + 1] - uk * P[:k]).T
    d = P[2] - 2 * uk * P[1] + uk**2 * P[0]
    f = Q[1] - uk * Q[0]
    A_inv_c = np.linalg.solve(fit.normal, c[..., None])[..., 0]
    num = f - np.einsum("ij,ij->i", c, fit.solved)
    den = d - np.einsum("ij,ij->i", c, A_inv_c)
    return num / np.sqrt(np.maximum(den, 1e-300))


def hinge_statistics(closing, signal, window: int, lags, noise_sd: float, degree: int = 2) -> np.ndarray:
    """Signed z statistics of a slope change ("hinge") in signal vs closing distance.

    For each sample ``i`` and each lag ``m`` in ``lags``: over the last ``window`` samples
    (ending at ``i``) the signal is a polynomial of ``degree`` in the closing distance (the
    free approach, coefficients unknown) plus, from sample ``k = i - m + 1`` on, a ramp
    ``a * (closing - closing[k])``. Returns ``z = a_hat / sd(a_hat)`` with the polynomial
    profiled out: exactly N(0, 1) under white noise of sd ``noise_sd`` on such an approach.
    All windows at once from cumulative sums (O(N) per lag): the same numbers for a recorded
    trace and for an online detector's buffer.

    Args:
        closing: (N,) closing distance, increasing with time (e.g. start width - width), any unit.
        signal: (N,) channel values, same unit as ``noise_sd``.
        window: samples per window (> max lag + 3).
        lags: samples since the hypothesized kink (each >= 3).
        noise_sd: sd of one sample.
        degree: of the approach polynomial: 1 (a straight stretch, e.g. a pushed object),
            2 (the default) or 3 (a window long enough for the approach's curvature to change).

    Returns (N, len(lags)) z, NaN where the window is not full yet.
    """
    u, s, lags = _hinge_inputs(closing, signal, window, lags, noise_sd, degree)
    n = len(u)
    out = np.full((n, len(lags)), np.nan)
    if n < window:
        return out
    # centre and scale for conditioning (the statistic is invariant to both)
    scale = max(np.ptp(u[-window:]), 1e-12)
    u = (u - u.mean()) / scale
    s = (s - s.mean()) / noise_sd
    fit = _approach(u, s, window, degree)
    for j, m in enumerate(lags):
        out[fit.rows, j] = _lag_z(fit, u, m)
    return out


def last_hinge_statistics(closing, signal, lags, noise_sd: float, degree: int = 2) -> np.ndarray:
    """The last row of :func:`hinge_statistics` over one window (all of ``closing`` and
    ``signal``): the test an online detector makes at its newest sample, from plain sums
    instead of cumulative ones (the same statistics to rounding, several times faster).

    Returns (len(lags),) z; ConfigError for inputs :func:`hinge_statistics` refuses.
    """
    u, s, lags = _hinge_inputs(closing, signal, len(np.asarray(closing)), lags, noise_sd, degree)
    scale = max(np.ptp(u), 1e-12)
    u = (u - u.mean()) / scale
    s = (s - s.mean()) / noise_sd
    k, top = degree + 1, 2 * degree
    x = _moments(u, s, top, k)
    total = x.sum(axis=1)
    A = total[np.add.outer(np.arange(k), np.arange(k))]  # the normal matrix (a Hankel one)
    tails = np.stack([x[:, -m:].sum(axis=1) for m in lags], axis=1)  # (moments, lags)
    P, Q = tails[: k + 1], tails[top + 1: top + 3]
    uk = u[-np.asarray(lags)]  # closing at each hypothesized kink sample
    c = P[1: k + 1] - uk * P[:k]  # (k, lags)
    d = P[2] - 2 * uk * P[1] + uk**2 * P[0]
    f = Q[1] - uk * Q[0]
    solved = np.linalg.solve(A, np.column_stack([total[top + 1:], c]))
    num = f - c.T @ solved[:, 0]
    den = d - np.einsum("ij,ij->j", c, solved[:, 1:])
    return num / np.sqrt(np.maximum(den, 1e-300))


def hinge_fit(closing, signal, degree: int = 2, step: int = 1, edge: int = 8,
              sign: int = 0, line_after: bool = False) -> tuple[float, float, float]:
    """Least-squares position of one slope change in ``signal`` against ``closing``: a
    polynomial of ``degree`` plus a ramp ``a * (closing - c)`` from ``c`` on, with ``c``
    tried at every ``step``-th sample (keeping ``edge`` samples on each side); the ``c``
    with the least residual (the maximum-likelihood change point under white noise).
    ``sign`` +1 or -1: only candidates whose fitted ``a`` has that sign (all if none has).
    ``line_after``: the polynomial holds only up to ``c``, a straight line from there on
    (continuous at ``c``; ``a`` its slope less the polynomial's there): an approach whose
    curvature ends at the kink, as the sensing pad's does when it touches the sticker.

    Places a kink that a hinge test declared at one of a few coarse lags. Returns (c, the
    fitted signal at ``c``, the slope change ``a``), in the units of the inputs."""
    u = np.asarray(closing, float)
    s = np.asarray(signal, float)
    if u.shape != s.shape or u.ndim != 1:
        raise ConfigError("closing and signal must be equal-length 1-D arrays")
    if degree not in (1, 2, 3) or step < 1 or edge < degree + 2 or sign not in (-1, 0, 1):
        raise ConfigError(f"hinge_fit needs degree 1 to 3, step >= 1, edge >= degree + 2, sign -1, 0 "
                          f"or +1; got {degree}, {step}, {edge}, {sign}")
    if len(u) < 2 * edge + 1:
        raise ConfigError(f"hinge_fit needs at least {2 * edge + 1} samples; got {len(u)}")
    u0, sc = u.mean(), max(np.ptp(u), 1e-300)
    x = (u - u0) / sc
    base = np.column_stack([x**p for p in range(degree + 1)])
    best = (np.inf, 0.0, 0.0, 0.0)
    signed = (np.inf, 0.0, 0.0, 0.0)
    for k in range(edge, len(u) - edge, step):
        ramp = np.maximum(x - x[k], 0.0)
        held = np.column_stack([np.minimum(x, x[k]) ** p for p in range(degree + 1)]) if line_after else base
        X = np.column_stack([held, ramp])
        b, *_ = np.linalg.lstsq(X, s, rcond=None)
        rss = float(np.sum((s - X @ b) ** 2))
        change = b[-1] - (sum(p * b[p] * x[k] ** (p - 1) for p in range(1, degree + 1)) if line_after else 0.0)
        fit = (rss, float(u[k]), float(base[k] @ b[:-1]), float(change / sc))
        if rss < best[0]:
            best = fit
        if sign and change * sign > 0 and rss < signed[0]:
            signed = fit
    if np.isfinite(signed[0]):
        best = signed
    return best[1], best[2], best[3]


def first_kink(z: np.ndarray, threshold: float, stride: int = 1) -> int | None:
    """Index of the first row of hinge statistics ``z`` (N, lags) whose largest |z| reaches
    ``threshold``, testing only every ``stride``-th row (as :class:`KinkDetector` does
    online); None if none does. NaN (a window not yet full) never fires. ``z`` is changed in
    place where the stride skips a row."""
    if stride > 1:
        z[np.arange(len(z)) % stride != 0] = np.nan
    hit = np.flatnonzero(np.nanmax(np.abs(np.nan_to_num(z)), axis=1) >= threshold)
    return int(hit[0]) if len(hit) else None


def kink_threshold(false_alarm: float, looks: int) -> float:
    """|z| threshold so that ``looks`` two-sided N(0, 1) tests together false-alarm with
    probability at most ``false_alarm`` (Bonferroni; conservative for correlated looks)."""
    if not 0 < false_alarm < 1 or looks < 1:
        raise ConfigError(f"false_alarm must be in (0, 1) and looks >= 1; got {false_alarm}, {looks}")
    return float(norm.isf(false_alarm / (2.0 * looks)))


@dataclass(frozen=True)
class KinkPlan:
    """A kink test's window and lags as closing distances, m, and the degree of its approach
    polynomial: by default 1.5 mm of window, a quadratic, kinks 0.1 to 0.25 mm back
    (:data:`LONG_PLAN`: a longer window and a cubic, for more power)."""

    window: float = 1.5e-3
    lags: tuple[float, ...] = (0.1e-3, 0.15e-3, 0.2e-3, 0.25e-3)
    degree: int = 2

    def samples(self, speed: float, rate: float) -> tuple[int, tuple[int, ...]]:
        """(window, lags) in samples at closing ``speed`` m/s of width and ``rate`` Hz."""
        per = speed / rate  # m of closing per sample
        return int(round(self.window / per)), tuple(max(3, int(round(m / per))) for m in self.lags)

    def leading(self) -> KinkPlan:
        """The plan for a closing led by the sensing finger: that finger travels the whole
        closing, not half of it, so the window is halved to span the same approach of the
        chip; the lags stay, as closing past contact."""
        return KinkPlan(self.window / 2, self.lags, self.degree)


#: more power for a small slope change at the price of a longer approach: a cubic over 4 mm
#: and kinks up to 0.3 mm back (docs/notes/design-contact.md)
LONG_PLAN = KinkPlan(window=4.0e-3, lags=(0.1e-3, 0.2e-3, 0.3e-3), degree=3)
