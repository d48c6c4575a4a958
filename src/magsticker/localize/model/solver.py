"""A small Levenberg-Marquardt solver with a robust (soft-L1) loss and box bounds.

scipy's ``least_squares`` is general, and its overhead per iteration (bounds handling,
scaling, an SVD) is several times the cost of our compiled residual and Jacobian. This
solver does what the model estimator needs and no more: iteratively reweighted Gauss-
Newton steps with Marquardt damping, parameters clipped to their box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Solution:
    x: np.ndarray
    fun: np.ndarray  #: residuals at x
    jac: np.ndarray  #: Jacobian at x
    cost: float  #: robust cost at x (soft-L1, as scipy defines it)
    nfev: int
    njev: int
    success: bool


def soft_l1(r: np.ndarray, f_scale: float) -> tuple[float, np.ndarray]:
    """scipy's soft-L1 cost 0.5 * sum(rho) and the IRLS weights rho'(z) (z = (r/f)^2)."""
    s = np.sqrt(1.0 + (r / f_scale) ** 2)
    return 0.5 * f_scale**2 * float(np.sum(2.0 * (s - 1.0))), 1.0 / s


def least_squares_lm(fun, jac, x0, lo, hi, f_scale: float = 2.0, max_iter: int = 50,
                     xtol: float = 1e-4, ftol: float = 1e-6, max_step=None) -> Solution:
    """Minimize the soft-L1 cost of ``fun(x)`` within ``lo <= x <= hi``.

    ``max_step`` (per parameter, in its own units) bounds every step: a poorly determined
    direction (one pass alone barely fixes some of them) must not throw the fit far away."""
    x = np.clip(np.asarray(x0, float), lo, hi)
    r = fun(x)
    cost, wts = soft_l1(r, f_scale)
    J = jac(x)
    current = True  # J is the Jacobian at x
    lam = 1e-2
    nfev, njev = 1, 1
    for _ in range(max_iter):
        A = J.T @ (J * wts[:, None])
        g = J.T @ (wts * r)
        d = A.diagonal()
        damping = np.diag(np.maximum(d, 1e-9 * d.max() + 1e-300))
        improved = False
        for _ in range(12):
            step = np.linalg.solve(A + lam * damping, -g)
            if max_step is not None:
                step *= min(1.0, float(np.min(max_step / np.maximum(np.abs(step), 1e-300))))
            xn = np.minimum(np.maximum(x + step, lo), hi)  # np.clip, without its overhead
            rn = fun(xn)
            nfev += 1
            cn, wn = soft_l1(rn, f_scale)
            if cn < cost:
                improved = True
                break
            lam *= 10.0
        if not improved:
            break
        dx = np.abs(xn - x)
        dc = cost - cn
        x, r, cost, wts = xn, rn, cn, wn
        current = False
        lam = max(lam / 10.0, 1e-9)
        if np.all(dx <= xtol * (np.abs(x) + 1.0)) and dc <= ftol * cost:
            break
        J = jac(x)
        current = True
        njev += 1
    if not current:  # the covariance wants the Jacobian at the solution
        J = jac(x)
        njev += 1
    return Solution(x, r, J, cost, nfev, njev, True)
