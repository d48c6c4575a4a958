"""Bulirsch's generalized complete elliptic integral ``cel`` (Numer. Math. 13 (1969) 305).
"""

from __future__ import annotations

import numpy as np

from .compile import _CEL_MAX_ITER, _CEL_TOL, _jit


@_jit
def _cel_prepare(kc, p, c, s):
    """Bulirsch's first step: (p, c, s) made ready for the AGM loop."""
    if p > 0.0:
        p = np.sqrt(p)
        return p, c, s / p
    f = kc * kc
    q = 1.0 - f
    g = 1.0 - p
    f = f - p
    q = q * (s - c * p)
    p = np.sqrt(f / g)
    c = (c - s) / g
    return p, c, -q / (g * g * p) + c * p


@_jit
def cel(kc, p, c, s):
    """Bulirsch's complete elliptic integral, dimensionless.

    cel(kc, p, c, s) = int_0^{pi/2} (c cos^2 t + s sin^2 t) /
    ((cos^2 t + p sin^2 t) sqrt(cos^2 t + kc^2 sin^2 t)) dt.
    Returns NaN for kc == 0 (the integral diverges) and for a non-finite argument (the AGM
    runs at most ``_CEL_MAX_ITER`` rounds; it converges in under 10 for any finite modulus).
    """
    if kc == 0.0 or not (np.isfinite(kc) and np.isfinite(p) and np.isfinite(c) and np.isfinite(s)):
        return np.nan
    p, c, s = _cel_prepare(kc, p, c, s)
    em = 1.0
    qc = abs(kc)
    kk = qc
    for _ in range(_CEL_MAX_ITER):
        g = kk / p
        c, s = c + s / p, 2.0 * (s + c * g)
        p = p + g
        g = em
        em = em + qc
        if abs(g - qc) <= g * _CEL_TOL:
            break
        qc = 2.0 * np.sqrt(kk)
        kk = em * qc
    return 0.5 * np.pi * (s + c * em) / (em * (em + p))


@_jit
def cel_pair(kc, p1, c1, s1, p2, c2, s2):
    """cel(kc, p1, c1, s1) and cel(kc, p2, c2, s2) in one pass.

    The AGM sequence of Bulirsch's algorithm depends on kc alone, so two
    integrals with the same modulus share it (half the square roots).
    """
    if kc == 0.0 or not (np.isfinite(kc) and np.isfinite(p1) and np.isfinite(c1) and np.isfinite(s1)
                         and np.isfinite(p2) and np.isfinite(c2) and np.isfinite(s2)):
        return np.nan, np.nan
    p1, c1, s1 = _cel_prepare(kc, p1, c1, s1)
    p2, c2, s2 = _cel_prepare(kc, p2, c2, s2)
    em = 1.0
    qc = abs(kc)
    kk = qc
    for _ in range(_CEL_MAX_ITER):
        g1 = kk / p1
        c1, s1 = c1 + s1 / p1, 2.0 * (s1 + c1 * g1)
        p1 = p1 + g1
        g2 = kk / p2
        c2, s2 = c2 + s2 / p2, 2.0 * (s2 + c2 * g2)
        p2 = p2 + g2
        g = em
        em = em + qc
        if abs(g - qc) <= g * _CEL_TOL:
            break
        qc = 2.0 * np.sqrt(kk)
        kk = em * qc
    h = 0.5 * np.pi
    return h * (s1 + c1 * em) / (em * (em + p1)), h * (s2 + c2 * em) / (em * (em + p2))
