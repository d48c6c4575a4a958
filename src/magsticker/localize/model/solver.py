"""A small Levenberg-Marquardt solver: robust (soft-L1) loss, box bounds, a step limit.

`least_squares_lm` minimizes the soft-L1 cost of a residual function, given its Jacobian,
and says whether it converged (`Solution.converged`). Why not scipy's ``least_squares``:
see docs/notes/design-localize.md.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Solution:
    """Where `least_squares_lm` stopped.

    Attributes:
        x: (P,) the parameters.
        fun: (M,) residuals at ``x``.
        jac: (M, P) Jacobian at ``x``.
        cost: robust cost at ``x`` (soft-L1, as scipy defines it).
        nfev, njev: residual and Jacobian evaluations.
        iterations: accepted steps.
        converged: the steps became smaller than the tolerances, or no step lowers the cost
            (a minimum); False when ``max_iter`` steps were taken before either.
    """

    x: np.ndarray
    fun: np.ndarray
    jac: np.ndarray
    cost: float
    nfev: int
    njev: int
    iterations: int
    converged: bool


def soft_l1(r: np.ndarray, f_scale: float) -> tuple[float, np.ndarray]:
    """scipy's soft-L1 cost 0.5 * sum(rho) and the IRLS weights rho'(z) (z = (r/f)^2)."""
    s = np.sqrt(1.0 + (r / f_scale) ** 2)
    return 0.5 * f_scale**2 * float(np.sum(2.0 * (s - 1.0))), 1.0 / s


def least_squares_lm(fun: Callable[[np.ndarray], np.ndarray], jac: Callable[[np.ndarray], np.ndarray],
                     x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, f_scale: float = 2.0, max_iter: int = 50,
                     xtol: float = 1e-4, ftol: float = 1e-6, max_step: np.ndarray | None = None) -> Solution:
    """Minimize the soft-L1 cost of ``fun(x)`` within ``lo <= x <= hi``.

    Args:
        fun: residuals (M,) of parameters (P,); jac: their Jacobian (M, P).
        x0, lo, hi: (P,) start and box, in the parameters' own units.
        f_scale: the soft-L1 scale, in units of the residuals.
        max_iter: accepted steps at most. xtol, ftol: relative step and cost tolerances.
        max_step: (P,) largest step per parameter: a poorly determined direction must not
            throw the fit far away.
    Raises numpy's LinAlgError if a damped normal matrix is singular.
    """
    x = np.clip(np.asarray(x0, float), lo, hi)
    r = fun(x)
    cost, wts = soft_l1(r, f_scale)
    J = jac(x)
    current = True  # J is the Jacobian at x
    lam = 1e-2
    nfev, njev = 1, 1
    converged, iterations = False, 0
    for _ in range(max_iter):
        step, lam, evaluations = _damped_step(fun, J, r, wts, x, cost, lam, lo, hi, f_scale, max_step)
        nfev += evaluations
        if step is None:  # no step lowers the cost: a minimum
            converged = True
            break
        xn, rn, cn, wn = step.x, step.fun, step.cost, step.weights
        dx = np.abs(xn - x)
        dc = cost - cn
        x, r, cost, wts = xn, rn, cn, wn
        iterations += 1
        current = False
        lam = max(lam / 10.0, 1e-9)
        if np.all(dx <= xtol * (np.abs(x) + 1.0)) and dc <= ftol * cost:
            converged = True
            break
        J = jac(x)
        current = True
        njev += 1
    if not current:  # the covariance wants the Jacobian at the solution
        J = jac(x)
        njev += 1
    return Solution(x, r, J, cost, nfev, njev, iterations, converged)


@dataclass(frozen=True)
class _Step:
    """A point that lowered the cost: its parameters, residuals, cost and IRLS weights."""

    x: np.ndarray
    fun: np.ndarray
    cost: float
    weights: np.ndarray


def _damped_step(fun: Callable[[np.ndarray], np.ndarray], J: np.ndarray, r: np.ndarray, wts: np.ndarray,
                 x: np.ndarray, cost: float, lam: float, lo: np.ndarray, hi: np.ndarray, f_scale: float,
                 max_step: np.ndarray | None, tries: int = 12) -> tuple[_Step | None, float, int]:
    """The reweighted Gauss-Newton step with Marquardt damping ``lam``, raised tenfold
    (``tries`` times at most) until the step lowers the cost. Returns the step (None if
    none did), the damping that found it (or the last one tried) and the evaluations."""
    A = J.T @ (J * wts[:, None])
    g = J.T @ (wts * r)
    d = A.diagonal()
    damping = np.diag(np.maximum(d, 1e-9 * d.max() + 1e-300))
    for k in range(tries):
        step = np.linalg.solve(A + lam * damping, -g)
        if max_step is not None:
            step *= min(1.0, float(np.min(max_step / np.maximum(np.abs(step), 1e-300))))
        xn = np.minimum(np.maximum(x + step, lo), hi)  # np.clip, without its overhead
        rn = fun(xn)
        cn, wn = soft_l1(rn, f_scale)
        if cn < cost:
            return _Step(xn, rn, cn, wn), lam, k + 1
        lam *= 10.0
    return None, lam, tries
