"""Identification: which registered sticker is this (or none of them), from the scans of an
ordinary `model` localization, with no extra motion for a sticker the right side up (issue 8).

A likelihood ratio between the registered models, with a noise and mismatch model that
says what really limits one localization's scans:

* the sensor's white noise (measured from the data, as the localization does), its scale
  inflated by the best candidate's residual (model mismatch the candidates share);
* the arm's repeatability: each move ends within about 0.1 mm of where it was sent, so
  every pass carries its own small offset, changing linearly along the pass from the
  error left by the move before it to its own (6 nuisance parameters per pass, prior sd
  half the repeatability per axis). A 0.05 mm error of the depth at 7 mm is 2 % of the
  field: this, not the noise, is why one localization's strength scatters;
* each registered sticker's strength *as an ordinary localization sees it*: a uniform or
  sliced model fitted to two passes sees a sticker's clumps and settling as a strength
  2 % lower to 8 % higher than the registration's raster does (measured on the five
  stickers of the benchmark), so the registration also localizes the sticker three times
  and records that strength (``RegisteredSticker.seen_remanence``, prior sd its scatter,
  at least ``STRENGTH_FLOOR``; 3 % for an older file without it);
* its in-plane size, nominal within ``SIZE_SD`` (a fit sees it 1 to 2 % off).
* the ambient field's gradient (5 parameters) when the samples span over ``GRADIENT_SPAN``,
  as the localization fits it: left out, a wide localization reads it as another strength.

Every registered sticker is fitted twice, right side up and upside down (the field flips
and the far face, with its own slices, faces the sensor): its pose, ambient field,
latency and the pass offsets free, strength and size under their priors. Each
candidate's score is the Laplace approximation of its marginal likelihood (the chi-square
with the priors at the best fit plus the log-determinant of the information); the scores
give each candidate's posterior probability (equal prior). The best candidate is the
answer unless a goodness-of-fit test says the sticker is none of them: the likelihood
ratio ``lr`` of the best candidate against the same sticker with its strength and
in-plane size free (for a true match about a chi-square of 2 degrees of freedom). Its
threshold ``LR_MAX`` was set on held-out trials (seed 11, not the scored seed-1 trials;
docs/benchmarks/register.md).

A sticker lying upside down is refused by the ordinary localization (its remanence is
positive): :func:`localize_for_identification` then localizes once more with the
polarity reversed, so that its crossing pass also runs over the sticker (about 15 s more
arm motion, for an upside-down sticker only).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..localize.common import line_scan, move_in_steps, noise_sd
from ..localize.model import GRADIENT_BASIS, GRADIENT_UNIT, ModelLocalizer, bin_scan
from ..localize.model.field import StickerFieldModel, tilted_frame
from ..sensors.geometry import FingertipGeometry
from ..spec.sticker import StickerSpec
from ..units import MM, UT
from .sticker import stack_binned

#: relative sd of the strength a localization sees, at least assumed (the registration's
#: localizations of one sticker scatter by about 1 %)
STRENGTH_FLOOR = 0.015
#: relative sd assumed when the registration did not measure the strength a localization
#: sees (an older file), or for a sticker upside down (the far face towards the sensor): a
#: localization's view differs from the raster's by -2 to +5 % (measured, five stickers)
UNSEEN_STRENGTH_SD = 0.03
#: relative sd for a sticker upside down, at least: the registration saw it right side up only
FLIPPED_STRENGTH_SD = 0.025
#: relative sd of the in-plane size a fit of the registered model finds: the sticker is its
#: nominal size, but clumps and settling make a fit see it 1 to 2 % larger or smaller
#: (measured on held-out trials, seed 11)
SIZE_SD = 0.02
#: the arm's repeatability (a move ends within this of its target), m; per axis sd half of it
ARM_REPEATABILITY = 0.1 * MM
#: goodness-of-fit threshold on the likelihood ratio against a free strength and size
#: (in units of the residual scale); set on held-out trials (seed 11)
LR_MAX = 14.0
#: sd of the free fit's log strength above which identification takes one more pass (the
#: scans then cannot tell strength from distance well enough for 10 % neighbours); set on
#: held-out trials (seed 11)
MAX_STRENGTH_SD = 0.03
#: a best fit leaving more than this many noise sds and this fraction of the signal is no match
MAX_NORM_RMS, MAX_RELATIVE_RMS = 4.0, 0.06

#: samples spanning more than this (m) fit the ambient field's gradient, as the localization
#: does: over 50 mm a table's or motor's gradient changes the ambient by a few uT
GRADIENT_SPAN = 50 * MM

#: parameters: face centre in the sticker frame (mm, 3), tilt about u and v (rad, 2),
#: log strength relative to the candidate's registered one (1), ambient (uT, 3),
#: latency (ms, 1), relative in-plane size change (1), ambient gradient (uT/cm, 5; fixed at
#: zero unless the samples span more than ``GRADIENT_SPAN``); then 6 offsets (mm) per pass
N_GLOBAL = 16
STEPS = {0: 1e-3, 1: 1e-3, 2: 1e-3, 3: 1e-5, 4: 1e-5, 9: 1e-2, 10: 1e-4}


@dataclass
class Identification:
    """The answer.

    Attributes:
        name: the registered sticker, or None for unknown.
        flipped: True if it lies upside down (reversed polarity).
        confidence: posterior probability of the answer among the registered candidates
            (for unknown: of the best candidate, which was refused).
        reason: why unknown, in words ('' otherwise).
        lr: the goodness-of-fit likelihood ratio of the best candidate (threshold ``LR_MAX``).
        candidates: per candidate and polarity, best first: name, flipped, probability,
            strength_ratio (fitted / registered), norm_rms (noise sds), rms_uT, score.
    """

    name: str | None
    flipped: bool
    confidence: float
    reason: str = ""
    candidates: list = field(default_factory=list)
    lr: float = float("nan")
    free: dict = field(default_factory=dict)

    @property
    def known(self) -> bool:
        return self.name is not None

    def label(self) -> str:
        if self.name is None:
            return "unknown"
        return f"{self.name} (upside down)" if self.flipped else self.name


def reversed_spec(spec: StickerSpec) -> StickerSpec:
    """``spec`` with its polarity reversed (the sticker upside down, to first order)."""
    return replace(spec, remanence=-spec.remanence)


def localize_for_identification(arm, mag, spec: StickerSpec, geometry: FingertipGeometry | None = None,
                                latency: float = 0.0):
    """An ordinary `model` localization; if it refuses and the reversed polarity explains its
    scans better, a second one from the same start with the polarity reversed (so the
    crossing pass runs over an upside-down sticker too).

    Returns (localization, scans of both, reversed: bool); the arm has moved, nothing else."""
    start = arm.pose().position.copy()
    loc = ModelLocalizer(geometry=geometry, latency=latency)
    res = loc.localize(arm, mag, spec)
    scans = list(res.scans)
    if res.ok or res.status == "not_found" or not scans:
        return res, scans, False
    sigma = noise_sd(np.concatenate([s.field for s in scans]))
    upright, flipped = (loc.fit(scans, sp, StickerFieldModel(sp), spec.frame, sigma, fit_latency=len(scans) > 1)
                        for sp in (spec, reversed_spec(spec)))
    if flipped is None or (upright is not None and upright.cost <= flipped.cost):
        return res, scans, False
    move_in_steps(arm, start, 0.04)
    loc2 = ModelLocalizer(geometry=geometry, latency=latency)
    res2 = loc2.localize(arm, mag, reversed_spec(spec))
    return (res2 if res2.ok else res), scans + list(res2.scans), True


class _Data:
    """The scans as binned arrays, with the pass of each sample and its fraction along it."""

    def __init__(self, scans, geometry: FingertipGeometry, bin_size: int, sigma):
        data = [bin_scan(s.valid(), bin_size) for s in scans]
        data = [d for d in data if len(d["t"]) >= 2]
        self.pad, self.vel, self.meas, self.rot, self.off = stack_binned(data, geometry)
        self.pass_id = np.concatenate([np.full(len(d["t"]), k) for k, d in enumerate(data)])
        self.frac = np.concatenate([(d["t"] - d["t"][0]) / max(d["t"][-1] - d["t"][0], 1e-9) for d in data])
        self.n_pass = len(data)
        #: the ambient gradient's five basis fields in the chip frames (5, N, 3), T per unit,
        #: about the samples' mean position (None when the span is under GRADIENT_SPAN)
        self.grad_b = None
        if np.linalg.norm(np.ptp(self.pad, axis=0)) > GRADIENT_SPAN:
            rel = self.pad - self.pad.mean(axis=0)
            self.grad_b = np.stack([np.einsum("nj,nji->ni", rel @ E.T, self.rot) for E in GRADIENT_BASIS]) \
                * GRADIENT_UNIT
        self.w = 1.0 / (np.asarray(sigma) / np.sqrt(bin_size))
        self.n = len(self.pad)


class _Candidate:
    """One registered sticker in one polarity: its field model and the fit of it."""

    def __init__(self, reg, flipped: bool, spec: StickerSpec, floor: float = STRENGTH_FLOOR):
        self.reg, self.flipped = reg, flipped
        # the strength prior: (log centre relative to the registered remanence, sd), centred
        # on the strength the registration's own localizations saw when it measured that
        if reg.seen_remanence is not None:
            sd = max(float(reg.seen_remanence_sd or 0.0) / reg.seen_remanence, floor)
            self.prior = (float(np.log(reg.seen_remanence / reg.remanence)),
                          max(sd, FLIPPED_STRENGTH_SD) if flipped else sd)
        else:
            self.prior = (0.0, max(reg.remanence_sd / reg.remanence, UNSEEN_STRENGTH_SD))
        self.spec = reg.as_spec(spec)
        self.profile = reg.profile(flipped, dipoles=False)
        self.sign = float(self.profile.polarity)
        #: one slice: the uniform magnet, which the localization's compiled path evaluates
        self.uniform = len(self.profile.layers) == 1
        self._models = {}

    def key(self):
        """Candidates of one key have the same field up to the strength (one start fit each)."""
        s = self.spec
        return (s.shape, s.radius, s.inner_radius, s.outer_radius, s.length, s.width, s.thickness,
                tuple(np.round(self.profile.layers, 9)), self.flipped)

    def start_model(self):
        """(spec, model) for the localization's fit: the polarity in the spec's sign if uniform."""
        if self.uniform:
            sp = replace(self.spec, remanence=self.sign * self.spec.remanence)
            return sp, StickerFieldModel(sp)
        return self.spec, StickerFieldModel(self.spec, self.profile)

    def model(self, eps: float) -> StickerFieldModel:
        """The field model with every in-plane size scaled by (1 + eps)."""
        key = round(float(eps), 12)
        if key not in self._models:
            if len(self._models) > 8:
                self._models.clear()
            s = self.spec
            sizes = {k: getattr(s, k) * (1 + eps) for k in ("radius", "inner_radius", "outer_radius", "length",
                                                               "width") if getattr(s, k, None) is not None}
            self._models[key] = StickerFieldModel(replace(s, **sizes), None if self.uniform else self.profile)
        return self._models[key]


def _unit(d: _Data, cand: _Candidate, F, origin, th, shift=None):
    """Chip-frame field (N, 3) of the candidate at unit strength for parameters ``th``;
    ``shift`` (N, 3) m: the pass offsets of each sample, in the base frame."""
    c = origin + F @ (th[0:3] * MM)
    frame = tilted_frame(F, th[3], th[4])
    pts = d.pad - d.vel * th[9] * 1e-3 + d.off
    if shift is not None:
        pts = pts + shift
    b = cand.model(th[10]).local_unit(np.ascontiguousarray((pts - c) @ frame)) @ frame.T
    if cand.uniform:
        b = b * cand.sign
    return np.einsum("nj,nji->ni", b, d.rot)


def _fit(d: _Data, cand: _Candidate, F, origin, th0, tau: float, strength_prior, size_sd: float | None,
         fit_latency: bool, repeat_sd: float, max_iter: int = 12):
    """Gauss-Newton (Marquardt-damped) fit of one candidate with the pass offsets and the
    priors (``strength_prior``: (log centre, sd) or None for a free strength; ``size_sd``:
    sd of the relative size change, or None for a free size); returns dict(x, chi2 (data,
    scaled by tau), prior, logdet, ...)."""
    P = d.n_pass
    n_par = N_GLOBAL + 6 * P
    free = np.ones(n_par, bool)
    free[9] = fit_latency
    free[11:16] = d.grad_b is not None
    x = np.r_[th0, np.zeros(6 * P)]
    if d.grad_b is None:
        x[11:16] = 0.0
    s = np.sqrt(tau)
    rem = cand.reg.remanence
    ws = d.w / s
    # (N, 6P): how each pass offset (start/end, per axis, F coordinates) shifts each sample
    a_start = (1 - d.frac)
    a_end = d.frac

    def shifts(x):
        dl = x[N_GLOBAL:].reshape(P, 2, 3)
        loc = a_start[:, None] * dl[d.pass_id, 0] + a_end[:, None] * dl[d.pass_id, 1]
        return loc @ F.T * MM

    def prior_rows(x):
        r = [x[N_GLOBAL:] * MM / repeat_sd]
        if strength_prior is not None:
            r.append([(x[5] - strength_prior[0]) / strength_prior[1]])
        if size_sd is not None:
            r.append([x[10] / size_sd])
        return np.concatenate([np.ravel(v) for v in r])

    def resid(x, unit=None):
        sh = shifts(x)
        u = _unit(d, cand, F, origin, x, sh) if unit is None else unit
        pred = rem * np.exp(x[5]) * u + x[6:9] * UT
        if d.grad_b is not None:
            pred = pred + np.tensordot(x[11:16], d.grad_b, axes=1)
        return np.r_[((pred - d.meas) * ws).ravel(), prior_rows(x)], u

    def jac(x, u0):
        br = rem * np.exp(x[5])
        sh = shifts(x)
        J = np.zeros((d.n, 3, n_par))
        for i, h in STEPS.items():
            if not free[i]:
                continue
            xp = x.copy()
            xp[i] += h
            J[:, :, i] = br * (_unit(d, cand, F, origin, xp, sh) - u0) / h
        J[:, :, 5] = br * u0
        for a in range(3):
            J[:, a, 6 + a] = UT
        if d.grad_b is not None:
            J[:, :, 11:16] = d.grad_b.transpose(1, 2, 0)
        # a pass offset moves its samples: the same as moving the sticker the other way
        Jc = -J[:, :, 0:3]
        for p in range(P):
            m = d.pass_id == p
            base = N_GLOBAL + 6 * p
            J[m, :, base:base + 3] = Jc[m] * a_start[m, None, None]
            J[m, :, base + 3:base + 6] = Jc[m] * a_end[m, None, None]
        J = (J * ws[None, :, None]).reshape(d.n * 3, n_par)
        Jp = np.zeros((len(prior_rows(x)), n_par))
        Jp[np.arange(6 * P), N_GLOBAL + np.arange(6 * P)] = MM / repeat_sd
        k = 6 * P
        if strength_prior is not None:
            Jp[k, 5] = 1.0 / strength_prior[1]
            k += 1
        if size_sd is not None:
            Jp[k, 10] = 1.0 / size_sd
        return np.vstack([J, Jp])[:, free]

    r, u = resid(x)
    cost = float(r @ r)
    lam = 1e-3
    for _ in range(max_iter):
        J = jac(x, u)
        H = J.T @ J
        g = J.T @ r
        dg = np.maximum(np.diag(H), 1e-12 * np.max(np.diag(H)))
        done = False
        for _ in range(8):
            try:
                step = np.linalg.solve(H + lam * np.diag(dg), -g)
            except np.linalg.LinAlgError:
                lam *= 10
                continue
            xn = x.copy()
            xn[free] += step
            xn[3:5] = np.clip(xn[3:5], -0.35, 0.35)
            xn[10] = np.clip(xn[10], -0.4, 0.4)
            rn, un = resid(xn)
            cn = float(rn @ rn)
            if cn <= cost:
                break
            lam *= 10
        else:
            done = True
        if done:
            break
        dc = cost - cn
        x, r, u, cost = xn, rn, un, cn
        lam = max(lam / 10, 1e-9)
        if dc < 1e-3 * max(1.0, 1e-6 * cost):
            break
    J = jac(x, u)
    H = J.T @ J
    sign, logdet = np.linalg.slogdet(H)
    try:  # sd of the log strength (its column among the free parameters)
        strength_sd = float(np.sqrt(max(np.linalg.inv(H)[int(free[:5].sum()), int(free[:5].sum())], 0.0)))
    except np.linalg.LinAlgError:
        strength_sd = float("inf")
    n_data = d.n * 3
    data_r = r[:n_data]
    chi2 = float(data_r @ data_r)
    sig = rem * np.exp(x[5]) * u
    return {"x": x, "chi2": chi2, "prior": float(r[n_data:] @ r[n_data:]), "cost": cost,
            "logdet": float(logdet) if sign > 0 else float("inf"),
            "norm_rms": float(np.sqrt(chi2 * tau / n_data)),
            "rms": float(np.sqrt(np.mean(((data_r * s).reshape(-1, 3) / d.w) ** 2))),
            "signal_rms": float(np.sqrt(np.mean(sig**2))), "strength_ratio": float(np.exp(x[5])),
            "size_change": float(x[10]), "strength_sd": strength_sd}


def _start(scans, spec, cands, geometry, latency):
    """Starting fits of every candidate (the ordinary localization's fit from its own grid
    start, then again from the best candidate's pose: a grid can leave one in a poorer
    minimum); returns (fits, data, residual scale tau, fit_latency), data None if none converged."""
    F = spec.frame
    sigma = noise_sd(np.concatenate([s.field for s in scans]))
    loc = ModelLocalizer(geometry=geometry, latency=latency)
    fit_latency = len(scans) > 1
    keys = list(dict.fromkeys(c.key() for c in cands))
    first = {c.key(): c for c in reversed(cands)}
    models = {k: first[k].start_model() for k in keys}
    fits = {k: loc.fit(scans, *models[k], F, sigma, fit_latency=fit_latency) for k in keys}
    ok = [f for f in fits.values() if f is not None]
    if not ok:
        return [None] * len(cands), None, 1.0, fit_latency
    lead = min(ok, key=lambda f: f.cost)
    for k in keys:
        g = loc.fit(scans, *models[k], F, sigma, fit_latency=fit_latency, init=lead)
        if g is not None and (fits[k] is None or g.cost < fits[k].cost):
            fits[k] = g
    tau = max(1.0, min(f.normalized_rms for f in ok) ** 2)
    return [fits[c.key()] for c in cands], _Data(scans, geometry, loc.config.bin_size, sigma), tau, fit_latency


def _theta0(f, cand, F, origin):
    """The candidate's starting parameters from a start fit (of it, or of a candidate of the same key)."""
    strength = np.log(max(abs(f.remanence), 1e-12) / cand.reg.remanence)
    p = f.parameters
    # the start fit's ambient and gradient are about the mean of the same binned samples
    return np.r_[F.T @ (f.center - origin) / MM, p.tilt, strength, p.ambient, f.latency * 1e3, 0.0, p.gradient]


def seen_strength(scans, spec: StickerSpec, reg, geometry: FingertipGeometry | None = None,
                  latency: float = 0.0, arm_repeatability: float = ARM_REPEATABILITY) -> float | None:
    """The remanence (T) that identification's model of ``reg`` (right side up, strength free)
    finds from an ordinary localization's ``scans`` of it; None if the fit fails."""
    geometry = geometry or FingertipGeometry()
    scans = [s for s in scans if len(s.valid()) >= 8]
    if not scans:
        return None
    c = _Candidate(reg, False, spec)
    fits, d, tau, fit_latency = _start(scans, spec, [c], geometry, latency)
    if d is None or fits[0] is None:
        return None
    origin = d.pad.mean(axis=0)
    g = _fit(d, c, spec.frame, origin, _theta0(fits[0], c, spec.frame, origin), tau, None, SIZE_SD, fit_latency,
             arm_repeatability / 2)
    return float(reg.remanence * g["strength_ratio"])


def identify(scans, spec: StickerSpec, registered, geometry: FingertipGeometry | None = None,
             latency: float = 0.0, strength_floor: float = STRENGTH_FLOOR, lr_max: float = LR_MAX,
             arm_repeatability: float = ARM_REPEATABILITY) -> Identification:
    """Identify the sticker seen in ``scans`` (a localization's, e.g. ``Localization.scans``).

    Args:
        scans: list of `Scan`.
        spec: the sticker as its user knows it (its face normal gives the frame).
        registered: the catalog's `RegisteredSticker` entries.
        geometry: the fingertip calibration's geometry. latency: believed latency, s.
        strength_floor: smallest relative sd of a registered strength assumed.
        lr_max: goodness-of-fit threshold (see the module docstring).
        arm_repeatability: m; each pass's offset has a prior sd of half of it per axis.
    """
    geometry = geometry or FingertipGeometry()
    registered = list(registered)
    if not registered:
        return Identification(None, False, 1.0, "the catalog is empty")
    scans = [s for s in scans if len(s.valid()) >= 8]
    if not scans:
        return Identification(None, False, 1.0, "no scans to identify from")
    F = spec.frame
    cands = [_Candidate(reg, flipped, spec, strength_floor) for reg in registered for flipped in (False, True)]
    fits, d, tau, fit_latency = _start(scans, spec, cands, geometry, latency)
    if d is None:
        return Identification(None, False, 1.0, "no candidate fit converged")
    origin = d.pad.mean(axis=0)
    repeat_sd = arm_repeatability / 2
    rows = []
    for c, f in zip(cands, fits):
        if f is None:
            continue
        g = _fit(d, c, F, origin, _theta0(f, c, F, origin), tau, c.prior, SIZE_SD, fit_latency, repeat_sd)
        rows.append({"name": c.reg.name, "flipped": c.flipped, "strength_ratio": g["strength_ratio"],
                     "norm_rms": g["norm_rms"], "rms_uT": g["rms"] / UT,
                     "relative_rms": g["rms"] / max(g["signal_rms"], 1e-30),
                     "score": g["chi2"] + g["prior"] + g["logdet"], "_fit": g, "_cand": c})
    if not rows:
        return Identification(None, False, 1.0, "no candidate fit converged")
    s = np.array([r["score"] for r in rows])
    p = np.exp(-0.5 * (s - s.min()))
    p /= p.sum()
    for r, pk in zip(rows, p):
        r["probability"] = float(pk)
    rows.sort(key=lambda r: -r["probability"])
    best = rows[0]
    # goodness of fit: the best candidate against itself with strength and size free
    g0, c0 = best["_fit"], best["_cand"]
    free = _fit(d, c0, F, origin, g0["x"][:N_GLOBAL].copy(), tau, None, None, fit_latency, repeat_sd)
    lr = max(0.0, (g0["chi2"] + g0["prior"]) - (free["chi2"] + free["prior"]))
    public = [{k: v for k, v in r.items() if not k.startswith("_")} for r in rows]
    fr = {"strength_ratio": free["strength_ratio"], "size_change": free["size_change"],
          "strength_ratio_prior": g0["strength_ratio"], "norm_rms": free["norm_rms"],
          "strength_sd": free["strength_sd"]}
    label = f"{best['name']}{' upside down' if best['flipped'] else ''}"
    if best["norm_rms"] > MAX_NORM_RMS and best["relative_rms"] > MAX_RELATIVE_RMS:
        return Identification(None, False, best["probability"], f"no registered sticker explains the field (best "
                              f"{label}: residual {best['rms_uT']:.1f} uT RMS, {100 * best['relative_rms']:.0f} % "
                              "of the signal)", public, lr, fr)
    if lr > lr_max:
        return Identification(None, False, best["probability"], f"closest is {label}, but a sticker "
                              f"{100 * (free['strength_ratio'] - 1):+.1f} % in strength and "
                              f"{100 * free['size_change']:+.1f} % in size explains the field better "
                              f"(likelihood ratio {lr:.1f} > {lr_max:g})", public, lr, fr)
    return Identification(best["name"], best["flipped"], best["probability"], "", public, lr, fr)


def identify_sticker(arm, mag, spec: StickerSpec, registered, geometry: FingertipGeometry | None = None,
                     latency: float = 0.0, min_confidence: float = 0.9, max_strength_sd: float = MAX_STRENGTH_SD,
                     max_extra: int = 2, standoff: float = 6 * MM, **kw):
    """The whole procedure: :func:`localize_for_identification`, then :func:`identify`; while
    the answer is a registered sticker with a probability under ``min_confidence`` (two
    candidates the scans cannot tell apart: a weak pass, a far start), or the scans fix
    the strength only within ``max_strength_sd`` or worse (the goodness-of-fit test could
    not tell a sticker 10 % stronger), one more pass over the localized face at
    ``standoff`` (never on an untrusted estimate: only if the localization succeeded),
    alternately along v and u, up to ``max_extra`` passes.

    Returns (Identification, scans, arm motion s)."""
    registered = list(registered)
    t0 = arm.now()
    res, scans, _ = localize_for_identification(arm, mag, spec, geometry, latency)
    ans = identify(scans, spec, registered, geometry, latency, **kw)
    u, v, n = spec.frame.T
    for k in range(max_extra):
        weak = ans.free.get("strength_sd", 0.0) > max_strength_sd
        if not (res.ok and ans.known and (ans.confidence < min_confidence or weak)):
            break
        scans.append(line_scan(arm, mag, res.center + n * standoff, (v, u)[k % 2], 30 * MM, 0.02, latency))
        ans = identify(scans, spec, registered, geometry, latency, **kw)
    return ans, scans, arm.now() - t0
