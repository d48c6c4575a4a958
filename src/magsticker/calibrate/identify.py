"""Identification: which registered sticker is this (or none of them), from the scans of an
ordinary `model` localization, with no extra motion (issue 8).

Every registered sticker is fitted to the scans twice, right side up and upside down
(polarity reversed: the field flips and the far face, with its own slices, faces the
sensor), with its own shape, sizes and slices through the thickness, its pose and the ambient field
free and its strength free. Each candidate scores the fit's chi-square plus how far its
fitted strength is from its registered one (in units of the run-to-run scatter of a
localization's remanence). The scores give a probability per candidate (a quasi-
likelihood: chi-squares scaled by the best fit's excess residual). The best candidate
is the answer unless its strength is off by more than ``strength_tol`` or its fit does
not explain the data: then the sticker is unknown.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.stats import norm

from ..localize.common import noise_sd
from ..localize.field_model import StickerFieldModel
from ..localize.model import ModelLocalizer
from ..sensors.geometry import FingertipGeometry
from ..world.scene import StickerSpec

#: run-to-run relative scatter of a localization's fitted remanence (measured: about 2 %
#: on paper-disc with the fingertip calibration; see docs/benchmarks/register.md)
STRENGTH_SCATTER = 0.03
#: binned samples per correlation length of the residual a model mismatch leaves (a smooth
#: misfit along a scan, several mm long, at 0.4 mm per binned sample): chi-square
#: differences are divided by it, or thousands of correlated residuals would outvote
#: the strength
MISMATCH_CORRELATION = 10.0
#: a sticker whose fitted strength is off its best match by more than this is unknown
STRENGTH_TOL = 0.07


@dataclass
class Identification:
    """The answer.

    Attributes:
        name: the registered sticker, or None for unknown.
        flipped: True if it lies upside down (reversed polarity).
        confidence: probability of the answer (0 to 1).
        reason: why unknown, in words ('' otherwise).
        candidates: per candidate and polarity: name, flipped, probability, strength_ratio,
            norm_rms (noise sds), rms_uT, score.
    """

    name: str | None
    flipped: bool
    confidence: float
    reason: str = ""
    candidates: list = field(default_factory=list)

    @property
    def known(self) -> bool:
        return self.name is not None

    def label(self) -> str:
        if self.name is None:
            return "unknown"
        return f"{self.name} (upside down)" if self.flipped else self.name


def identify(scans, spec: StickerSpec, registered, geometry: FingertipGeometry | None = None,
             latency: float = 0.0, strength_tol: float = STRENGTH_TOL,
             strength_scatter: float = STRENGTH_SCATTER) -> Identification:
    """Identify the sticker seen in ``scans`` (a localization's, e.g. ``ModelLocalizer.last_scans``).

    Args:
        scans: list of `Scan`.
        spec: the sticker as its user knows it (its face normal gives the frame).
        registered: the catalog's `RegisteredSticker` entries.
        geometry: the fingertip calibration's geometry. latency: believed latency, s.
        strength_tol: largest accepted relative strength difference from the best match.
        strength_scatter: relative sd of a localization's fitted remanence.
    """
    geometry = geometry or FingertipGeometry()
    registered = list(registered)
    if not registered:
        return Identification(None, False, 1.0, "the catalog is empty")
    F = spec.frame
    sigma = noise_sd(np.concatenate([s.field for s in scans]))
    loc = ModelLocalizer(geometry=geometry, latency=latency)
    # every candidate from its own grid start, then again from the best candidate's pose
    # (a start grid can leave one candidate in a poorer minimum): the better of the two
    cands = [(reg, flipped, reg.as_spec(spec)) for reg in registered for flipped in (False, True)]
    # slices only: refinement dipoles describe any sticker's small misfit about as well as
    # their own (measured: another sticker's dipoles fitted better), so they would vote
    # for flexibility, not identity; size, polarity and strength decide
    models = [StickerFieldModel(c, reg.profile(fl, dipoles=False)) for reg, fl, c in cands]
    fits = [loc.fit(scans, c, m, F, sigma, fit_latency=len(scans) > 1) for (_, _, c), m in zip(cands, models)]
    ok = [f for f in fits if f is not None]
    if ok:
        lead = min(ok, key=lambda f: f["cost"])
        for i, ((_, _, c), m) in enumerate(zip(cands, models)):
            g = loc.fit(scans, c, m, F, sigma, fit_latency=len(scans) > 1, init=lead)
            if g is not None and (fits[i] is None or g["cost"] < fits[i]["cost"]):
                fits[i] = g
    rows = []
    for (reg, flipped, cand), f in zip(cands, fits):
        if True:
            if f is None:
                continue
            n_res = sum(len(s.valid()) // loc.bin_size for s in scans) * 3
            ratio = f["remanence"] / reg.remanence
            z = np.log(ratio) / strength_scatter
            chi2 = f["norm_rms"] ** 2 * n_res
            rows.append({"name": reg.name, "flipped": flipped, "strength_ratio": float(ratio),
                         "norm_rms": f["norm_rms"], "rms_uT": f["rms"] * 1e6, "relative_rms": f["rms"] / f["signal_rms"],
                         "chi2": chi2, "z": z, "fit": f})
    if not rows:
        return Identification(None, False, 1.0, "no candidate fit converged")
    best_norm = min(r["norm_rms"] for r in rows)
    temp = max(best_norm**2, 1.0) * MISMATCH_CORRELATION
    chi = np.array([r["chi2"] for r in rows])
    s = 0.5 * ((chi - chi.min()) / temp + np.array([r["z"] for r in rows]) ** 2)
    for r, sk in zip(rows, s):
        r["score"] = float(sk)
    p = np.exp(-(s - s.min()))
    p /= p.sum()
    for r, pk in zip(rows, p):
        r["probability"] = float(pk)
    order = np.argsort(-p)
    rows = [rows[i] for i in order]
    best = rows[0]
    public = [{k: v for k, v in r.items() if k != "fit"} for r in rows]
    off = abs(np.log(best["strength_ratio"]))
    if off > np.log1p(strength_tol):
        conf = float(1 - 2 * norm.sf((off - np.log1p(strength_tol)) / strength_scatter))
        return Identification(None, False, max(conf, 0.0), f"closest is {best['name']}"
                              f"{' upside down' if best['flipped'] else ''} but {100 * (best['strength_ratio'] - 1):+.1f} % "
                              f"in strength (allowed +-{100 * strength_tol:.0f} %)", public)
    if best["norm_rms"] > 4.0 and best["relative_rms"] > 0.06:
        return Identification(None, False, 1.0, f"no registered sticker explains the field (best {best['name']}: "
                              f"residual {best['rms_uT']:.1f} uT RMS, {100 * best['relative_rms']:.0f} % of the signal)",
                              public)
    return Identification(best["name"], best["flipped"], best["probability"], "", public)
