"""Identification from one localization's scans: `identify` scores every registered sticker
in both polarities by its marginal likelihood (Laplace) and answers the best, unless a
goodness-of-fit test against the same sticker with its strength and size free says it is
none of them. `seen_strength`: the strength this model finds for one sticker, which the
registration records. Lengths m, field T."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from ...localize.scan import Scan
from ...sensors.geometry import FingertipGeometry
from ...spec.sticker import StickerSpec
from ...units import MM, UT
from ..registered import RegisteredSticker
from .candidates import SIZE_SD, STRENGTH_FLOOR, Candidate, Rows
from .fit import N_GLOBAL, CandidateFit, StartFits, fit_candidate, start_fits, theta0

#: the arm's repeatability (a move ends within this of its target), m; per axis sd half of it
ARM_REPEATABILITY = 0.1 * MM
#: goodness-of-fit threshold on the likelihood ratio against a free strength and size
#: (in units of the residual scale); set on held-out trials (seed 11)
LR_MAX = 14.0
#: a best fit leaving more than this many noise sds and this fraction of the signal is no match
MAX_NORM_RMS, MAX_RELATIVE_RMS = 4.0, 0.06


@dataclass
class CandidateScore:
    """One registered sticker in one polarity, as identification scored it: ``name``,
    ``flipped``, posterior ``probability``, ``strength_ratio`` (fitted / registered), the
    residual in noise sds ``norm_rms``, ``rms`` T and as a fraction of its field
    ``relative_rms``, and the ``score`` (-2 log marginal likelihood, up to a constant)."""

    name: str
    flipped: bool
    probability: float
    strength_ratio: float
    norm_rms: float
    rms: float
    relative_rms: float
    score: float


@dataclass
class FreeFit:
    """The goodness-of-fit test's fit of the best candidate with strength and size free: its
    ``strength_ratio`` and ``size_change`` (relative), the best candidate's own
    ``strength_ratio_prior`` (under its prior), the free fit's ``norm_rms`` (noise sds) and
    the sd of its log strength ``strength_sd``."""

    strength_ratio: float
    size_change: float
    strength_ratio_prior: float
    norm_rms: float
    strength_sd: float


@dataclass
class Identification:
    """The answer.

    Attributes:
        name: the registered sticker, or None for unknown.
        flipped: True if it lies upside down (reversed polarity).
        confidence: posterior probability of the answer among the registered candidates
            (for unknown: of the best candidate, which was refused).
        reason: why unknown, in words ('' otherwise).
        candidates: every candidate and polarity, best first (`CandidateScore`).
        lr: the goodness-of-fit likelihood ratio of the best candidate (threshold ``LR_MAX``).
        free: the goodness-of-fit test's free fit (None if there was none).
    """

    name: str | None
    flipped: bool
    confidence: float
    reason: str = ""
    candidates: list[CandidateScore] = field(default_factory=list)
    lr: float = float("nan")
    free: FreeFit | None = None

    @property
    def known(self) -> bool:
        return self.name is not None

    def label(self) -> str:
        if self.name is None:
            return "unknown"
        return f"{self.name} (upside down)" if self.flipped else self.name


@dataclass
class _Scored:
    score: CandidateScore
    fit: CandidateFit
    cand: Candidate


def identify(scans: list[Scan], spec: StickerSpec, registered: Iterable[RegisteredSticker],
             geometry: FingertipGeometry | None = None, latency: float = 0.0,
             strength_floor: float = STRENGTH_FLOOR, lr_max: float = LR_MAX,
             arm_repeatability: float = ARM_REPEATABILITY) -> Identification:
    """Identify the sticker seen in ``scans`` (a localization's, e.g. ``Localization.scans``).

    Args:
        scans: list of `Scan`.
        spec: the sticker as its user knows it (its face normal gives the frame).
        registered: the catalog's `RegisteredSticker` entries.
        geometry: the fingertip calibration's geometry. latency: believed latency, s.
        strength_floor: smallest relative sd of a registered strength assumed.
        lr_max: goodness-of-fit threshold on the likelihood ratio.
        arm_repeatability: m; each pass's offset has a prior sd of half of it per axis.
    """
    geometry = geometry or FingertipGeometry()
    registered = list(registered)
    if not registered:
        return Identification(None, False, 1.0, "the catalog is empty")
    scans = [s for s in scans if len(s.valid()) >= 8]
    if not scans:
        return Identification(None, False, 1.0, "no scans to identify from")
    cands = [Candidate(reg, flipped, spec, strength_floor) for reg in registered for flipped in (False, True)]
    start = start_fits(scans, spec, cands, geometry, latency)
    if start.rows is None:
        return Identification(None, False, 1.0, "no candidate fit converged")
    origin = start.rows.pad.mean(axis=0)
    repeat_sd = arm_repeatability / 2
    scored = _scored(start.rows, start, cands, spec.frame, origin, repeat_sd)
    if not scored:
        return Identification(None, False, 1.0, "no candidate fit converged")
    # goodness of fit: the best candidate against itself with strength and size free
    best = scored[0]
    g0 = best.fit
    free = fit_candidate(start.rows, best.cand, spec.frame, origin, g0.x[:N_GLOBAL].copy(), start.tau, None, None,
                         start.fit_latency, repeat_sd)
    lr = max(0.0, (g0.chi2 + g0.prior) - (free.chi2 + free.prior))
    fr = FreeFit(free.strength_ratio, free.size_change, g0.strength_ratio, free.norm_rms, free.strength_sd)
    return _answer([s.score for s in scored], lr, fr, lr_max)


def _scored(rows: Rows, start: StartFits, cands: list[Candidate], F: np.ndarray, origin: np.ndarray,
            repeat_sd: float) -> list[_Scored]:
    """Every candidate whose start fit converged, fitted to ``rows`` under its priors, with
    its posterior probability (equal prior odds), most probable first."""
    out = []
    for c, f in zip(cands, start.fits):
        if f is None:
            continue
        g = fit_candidate(rows, c, F, origin, theta0(f, c, F, origin), start.tau, c.prior, SIZE_SD,
                          start.fit_latency, repeat_sd)
        out.append(_Scored(CandidateScore(c.reg.name, c.flipped, 0.0, g.strength_ratio, g.norm_rms, g.rms,
                                          g.rms / max(g.signal_rms, 1e-30), g.chi2 + g.prior + g.logdet), g, c))
    if not out:
        return out
    s = np.array([r.score.score for r in out])
    p = np.exp(-0.5 * (s - s.min()))
    p /= p.sum()
    for r, pk in zip(out, p):
        r.score.probability = float(pk)
    out.sort(key=lambda r: -r.score.probability)
    return out


def _answer(rows: list[CandidateScore], lr: float, free: FreeFit, lr_max: float) -> Identification:
    """The best of ``rows``, unless no candidate explains the field or the free fit explains
    it better (``lr`` over ``lr_max``)."""
    best = rows[0]
    label = f"{best.name}{' upside down' if best.flipped else ''}"
    if best.norm_rms > MAX_NORM_RMS and best.relative_rms > MAX_RELATIVE_RMS:
        return Identification(None, False, best.probability, f"no registered sticker explains the field (best "
                              f"{label}: residual {best.rms / UT:.1f} uT RMS, {100 * best.relative_rms:.0f} % "
                              "of the signal)", rows, lr, free)
    if lr > lr_max:
        return Identification(None, False, best.probability, f"closest is {label}, but a sticker "
                              f"{100 * (free.strength_ratio - 1):+.1f} % in strength and "
                              f"{100 * free.size_change:+.1f} % in size explains the field better "
                              f"(likelihood ratio {lr:.1f} > {lr_max:g})", rows, lr, free)
    return Identification(best.name, best.flipped, best.probability, "", rows, lr, free)


def seen_strength(scans: list[Scan], spec: StickerSpec, reg: RegisteredSticker,
                  geometry: FingertipGeometry | None = None, latency: float = 0.0,
                  arm_repeatability: float = ARM_REPEATABILITY) -> float | None:
    """The remanence (T) that identification's model of ``reg`` (right side up, strength free)
    finds from an ordinary localization's ``scans`` of it; None if the fit fails."""
    geometry = geometry or FingertipGeometry()
    scans = [s for s in scans if len(s.valid()) >= 8]
    if not scans:
        return None
    c = Candidate(reg, False, spec)
    start = start_fits(scans, spec, [c], geometry, latency)
    f = start.fits[0]
    if start.rows is None or f is None:
        return None
    origin = start.rows.pad.mean(axis=0)
    g = fit_candidate(start.rows, c, spec.frame, origin, theta0(f, c, spec.frame, origin), start.tau, None, SIZE_SD,
                      start.fit_latency, arm_repeatability / 2)
    return float(reg.remanence * g.strength_ratio)
