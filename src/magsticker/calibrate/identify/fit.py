"""Identification's fit of one candidate: its pose, ambient field (and gradient), latency and
every pass's arm offsets free, its strength and in-plane size under their priors; a
Gauss-Newton fit (Marquardt-damped) returning a `CandidateFit` with what its score needs
(the chi-square, the priors' share, the information's log-determinant). `start_fits`
gives the starting points: the model localizer's own fit of each candidate. Lengths m,
field T."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...localize.common import noise_sd
from ...localize.scan import Scan
from ...sensors.geometry import FingertipGeometry
from ...spec.sticker import StickerSpec
from ...units import MM, UT
from ..localizer import ModelFit, ModelLocalizer, fit_model
from .candidates import Candidate, Rows, unit_field

#: the parameters: face centre in the sticker frame (mm, 3), tilt about u and v (rad, 2),
#: log strength relative to the candidate's registered one (1), ambient (uT, 3), latency
#: (ms, 1), relative in-plane size change (1), ambient gradient (uT/cm, 5; fixed at zero
#: unless the samples span more than ``GRADIENT_SPAN``); then 6 offsets (mm) per pass
CENTER, TILT, STRENGTH, AMBIENT, LATENCY, SIZE, GRADIENT = (slice(0, 3), slice(3, 5), 5, slice(6, 9), 9, 10,
                                                            slice(11, 16))
N_GLOBAL = 16
#: finite-difference steps of the parameters that move the sticker or the samples
STEPS = {0: 1e-3, 1: 1e-3, 2: 1e-3, 3: 1e-5, 4: 1e-5, 9: 1e-2, 10: 1e-4}


@dataclass
class CandidateFit:
    """One candidate fitted: the parameters ``x``; the data's ``chi2`` (scaled by the
    residual scale tau), the priors' share ``prior`` and their sum ``cost``; ``logdet`` of
    the information (infinite if singular); the residual in noise sds ``norm_rms`` and
    ``rms`` T, the candidate's field ``signal_rms`` T; the fitted ``strength_ratio``
    (fitted / registered), its log's sd ``strength_sd``, and the ``size_change`` (relative)."""

    x: np.ndarray
    chi2: float
    prior: float
    cost: float
    logdet: float
    norm_rms: float
    rms: float
    signal_rms: float
    strength_ratio: float
    size_change: float
    strength_sd: float


class _Problem:
    """The residual and Jacobian of one candidate's fit with the pass offsets and the priors
    (``strength_prior``: (log centre, sd) or None for a free strength; ``size_sd``: sd of the
    relative size change, or None for a free size)."""

    def __init__(self, d: Rows, cand: Candidate, F: np.ndarray, origin: np.ndarray, tau: float,
                 strength_prior: tuple[float, float] | None, size_sd: float | None, fit_latency: bool,
                 repeat_sd: float):
        self.d, self.cand, self.F, self.origin = d, cand, F, origin
        self.strength_prior, self.size_sd, self.repeat_sd = strength_prior, size_sd, repeat_sd
        self.P = d.n_pass
        self.n_par = N_GLOBAL + 6 * self.P
        self.free = np.ones(self.n_par, bool)
        self.free[LATENCY] = fit_latency
        self.free[GRADIENT] = d.grad_b is not None
        self.s = np.sqrt(tau)
        self.rem = cand.reg.remanence
        self.ws = d.w / self.s
        # how each pass offset (start/end, per axis, F coordinates) shifts each sample
        self.a_start = (1 - d.frac)
        self.a_end = d.frac

    def shifts(self, x: np.ndarray) -> np.ndarray:
        dl = x[N_GLOBAL:].reshape(self.P, 2, 3)
        d = self.d
        loc = self.a_start[:, None] * dl[d.pass_id, 0] + self.a_end[:, None] * dl[d.pass_id, 1]
        return loc @ self.F.T * MM

    def prior_rows(self, x: np.ndarray) -> np.ndarray:
        r = [x[N_GLOBAL:] * MM / self.repeat_sd]
        if self.strength_prior is not None:
            r.append(np.array([(x[STRENGTH] - self.strength_prior[0]) / self.strength_prior[1]]))
        if self.size_sd is not None:
            r.append(np.array([x[SIZE] / self.size_sd]))
        return np.concatenate([np.ravel(v) for v in r])

    def resid(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The weighted residuals and priors at ``x``, and the unit field there."""
        d = self.d
        u = unit_field(d, self.cand, self.F, self.origin, x, self.shifts(x))
        pred = self.rem * np.exp(x[STRENGTH]) * u + x[AMBIENT] * UT
        if d.grad_b is not None:
            pred = pred + np.tensordot(x[GRADIENT], d.grad_b, axes=1)
        return np.r_[((pred - d.meas) * self.ws).ravel(), self.prior_rows(x)], u

    def jac(self, x: np.ndarray, u0: np.ndarray) -> np.ndarray:
        """The free columns: the pose, latency and size by forward differences, strength and
        ambient analytically; a pass offset moves its samples, the same as moving the sticker
        the other way."""
        d, P, n_par = self.d, self.P, self.n_par
        br = self.rem * np.exp(x[STRENGTH])
        sh = self.shifts(x)
        J = np.zeros((d.n, 3, n_par))
        for i, h in STEPS.items():
            if not self.free[i]:
                continue
            xp = x.copy()
            xp[i] += h
            J[:, :, i] = br * (unit_field(d, self.cand, self.F, self.origin, xp, sh) - u0) / h
        J[:, :, STRENGTH] = br * u0
        for a in range(3):
            J[:, a, 6 + a] = UT
        if d.grad_b is not None:
            J[:, :, GRADIENT] = d.grad_b.transpose(1, 2, 0)
        Jc = -J[:, :, CENTER]
        for p in range(P):
            m = d.pass_id == p
            base = N_GLOBAL + 6 * p
            J[m, :, base:base + 3] = Jc[m] * self.a_start[m, None, None]
            J[m, :, base + 3:base + 6] = Jc[m] * self.a_end[m, None, None]
        J = (J * self.ws[None, :, None]).reshape(d.n * 3, n_par)
        Jp = np.zeros((len(self.prior_rows(x)), n_par))
        Jp[np.arange(6 * P), N_GLOBAL + np.arange(6 * P)] = MM / self.repeat_sd
        k = 6 * P
        if self.strength_prior is not None:
            Jp[k, STRENGTH] = 1.0 / self.strength_prior[1]
            k += 1
        if self.size_sd is not None:
            Jp[k, SIZE] = 1.0 / self.size_sd
        return np.vstack([J, Jp])[:, self.free]


@dataclass
class _Step:
    x: np.ndarray
    r: np.ndarray
    u: np.ndarray
    cost: float
    lam: float


def fit_candidate(d: Rows, cand: Candidate, F: np.ndarray, origin: np.ndarray, th0: np.ndarray, tau: float,
                  strength_prior: tuple[float, float] | None, size_sd: float | None, fit_latency: bool,
                  repeat_sd: float, max_iter: int = 12) -> CandidateFit:
    """Fit ``cand`` to the rows ``d`` from the global parameters ``th0`` (about ``origin``
    (3,) m, sticker frame ``F``), residuals scaled by ``tau``; ``strength_prior``,
    ``size_sd``: see `_Problem`; ``repeat_sd`` m: the prior sd of each pass offset."""
    p = _Problem(d, cand, F, origin, tau, strength_prior, size_sd, fit_latency, repeat_sd)
    x = np.r_[th0, np.zeros(6 * p.P)]
    if d.grad_b is None:
        x[GRADIENT] = 0.0
    r, u = p.resid(x)
    cost = float(r @ r)
    lam = 1e-3
    for _ in range(max_iter):
        J = p.jac(x, u)
        step = _damped_step(p, x, J.T @ J, J.T @ r, cost, lam)
        if step is None:
            break
        dc = cost - step.cost
        x, r, u, cost = step.x, step.r, step.u, step.cost
        lam = max(step.lam / 10, 1e-9)
        if dc < 1e-3 * max(1.0, 1e-6 * cost):
            break
    return _result(p, x, r, u, cost, tau)


def _damped_step(p: _Problem, x: np.ndarray, H: np.ndarray, g: np.ndarray, cost: float, lam: float) -> _Step | None:
    """A Marquardt step from ``x`` that does not raise the cost, the damping ``lam`` raised
    tenfold until one does (8 tries); None if none does."""
    dg = np.maximum(np.diag(H), 1e-12 * np.max(np.diag(H)))
    for _ in range(8):
        try:
            step = np.linalg.solve(H + lam * np.diag(dg), -g)
        except np.linalg.LinAlgError:
            lam *= 10
            continue
        xn = x.copy()
        xn[p.free] += step
        xn[TILT] = np.clip(xn[TILT], -0.35, 0.35)
        xn[SIZE] = np.clip(xn[SIZE], -0.4, 0.4)
        rn, un = p.resid(xn)
        cn = float(rn @ rn)
        if cn <= cost:
            return _Step(xn, rn, un, cn, lam)
        lam *= 10
    return None


def _result(p: _Problem, x: np.ndarray, r: np.ndarray, u: np.ndarray, cost: float, tau: float) -> CandidateFit:
    J = p.jac(x, u)
    H = J.T @ J
    sign, logdet = np.linalg.slogdet(H)
    try:  # sd of the log strength (its column among the free parameters)
        i = int(p.free[:STRENGTH].sum())
        strength_sd = float(np.sqrt(max(np.linalg.inv(H)[i, i], 0.0)))
    except np.linalg.LinAlgError:
        strength_sd = float("inf")
    n_data = p.d.n * 3
    data_r = r[:n_data]
    chi2 = float(data_r @ data_r)
    sig = p.rem * np.exp(x[STRENGTH]) * u
    return CandidateFit(x, chi2, float(r[n_data:] @ r[n_data:]), cost, float(logdet) if sign > 0 else float("inf"),
                        float(np.sqrt(chi2 * tau / n_data)),
                        float(np.sqrt(np.mean(((data_r * p.s).reshape(-1, 3) / p.d.w) ** 2))),
                        float(np.sqrt(np.mean(sig**2))), float(np.exp(x[STRENGTH])), float(x[SIZE]), strength_sd)


@dataclass
class StartFits:
    """The model localizer's fit of each candidate (None where it failed), the scans as
    ``rows`` (None if no fit converged), the residual scale ``tau`` (the best start fit's
    norm_rms squared, at least 1) and whether the latency is fitted."""

    fits: list[ModelFit | None]
    rows: Rows | None
    tau: float
    fit_latency: bool


def start_fits(scans: list[Scan], spec: StickerSpec, cands: list[Candidate], geometry: FingertipGeometry,
               latency: float) -> StartFits:
    """Starting fits of every candidate: the ordinary localization's fit from its own grid
    start, then again from the best candidate's pose (a grid can leave one in a poorer
    minimum), one per key (`Candidate.key`)."""
    F = spec.frame
    sigma = noise_sd(np.concatenate([s.field for s in scans]))
    loc = ModelLocalizer(geometry=geometry, latency=latency)
    fit_latency = len(scans) > 1
    keys = list(dict.fromkeys(c.key() for c in cands))
    first = {c.key(): c for c in reversed(cands)}
    models = {k: first[k].start_model() for k in keys}
    fits = {k: fit_model(loc, scans, *models[k], F, sigma, fit_latency) for k in keys}
    ok = [f for f in fits.values() if f is not None]
    if not ok:
        return StartFits([None] * len(cands), None, 1.0, fit_latency)
    lead = min(ok, key=lambda f: f.cost)
    for k in keys:
        g = fit_model(loc, scans, *models[k], F, sigma, fit_latency, start=lead)
        old = fits[k]
        if g is not None and (old is None or g.cost < old.cost):
            fits[k] = g
    tau = max(1.0, min(f.norm_rms for f in ok) ** 2)
    rows = Rows(scans, geometry, loc.config.bin_size, sigma)
    return StartFits([fits[c.key()] for c in cands], rows, tau, fit_latency)


def theta0(f: ModelFit, cand: Candidate, F: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """The candidate's starting global parameters from a start fit (of it, or of a candidate
    of the same key); the start fit's ambient and gradient are about the mean of the same
    binned samples."""
    strength = np.log(max(abs(f.remanence), 1e-12) / cand.reg.remanence)
    return np.r_[F.T @ (f.center - origin) / MM, f.tilt, strength, f.ambient_uT, f.latency * 1e3, 0.0, f.gradient]
