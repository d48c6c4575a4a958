"""Identification on the arm: `localize_for_identification` (an ordinary localization, and
one more with the polarity reversed for a sticker that seems upside down), then
`identify_sticker` (identify, and up to two more passes while the answer is uncertain).
Lengths m, times s."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ...localize.base import Localization
from ...localize.common import line_scan, move_in_steps, noise_sd
from ...localize.model.field import StickerFieldModel
from ...localize.scan import Scan
from ...robots.base import Arm
from ...sensors.base import Magnetometer
from ...sensors.geometry import FingertipGeometry
from ...spec.sticker import StickerSpec
from ...units import MM
from ..localizer import ModelLocalizer, fit_model
from ..registered import RegisteredSticker
from .answer import Identification, identify

#: sd of the free fit's log strength above which identification takes one more pass (the
#: scans then cannot tell strength from distance well enough for 10 % neighbours); set on
#: held-out trials (seed 11)
MAX_STRENGTH_SD = 0.03


def reversed_spec(spec: StickerSpec) -> StickerSpec:
    """``spec`` with its polarity reversed (the sticker upside down, to first order)."""
    return replace(spec, remanence=-spec.remanence)


@dataclass
class IdentificationScans:
    """What `localize_for_identification` saw: the ``localization`` (the reversed one's if it
    succeeded), the ``scans`` of both, and whether it localized ``reversed``."""

    localization: Localization
    scans: list[Scan]
    reversed: bool


def localize_for_identification(arm: Arm, mag: Magnetometer, spec: StickerSpec,
                                geometry: FingertipGeometry | None = None,
                                latency: float = 0.0) -> IdentificationScans:
    """An ordinary `model` localization; if it refuses and the reversed polarity explains its
    scans better, a second one from the same start with the polarity reversed (so the
    crossing pass runs over an upside-down sticker too). The arm has moved, nothing else."""
    start = arm.pose().position.copy()
    loc = ModelLocalizer(geometry=geometry, latency=latency)
    res = loc.localize(arm, mag, spec)
    scans = list(res.scans)
    if res.ok or res.status == "not_found" or not scans:
        return IdentificationScans(res, scans, False)
    sigma = noise_sd(np.concatenate([s.field for s in scans]))
    fits = {}
    for rev in (False, True):
        sp = reversed_spec(spec) if rev else spec
        fits[rev] = fit_model(loc, scans, sp, StickerFieldModel(sp), spec.frame, sigma, len(scans) > 1)
    right, rev_fit = fits[False], fits[True]
    if rev_fit is None or (right is not None and right.cost <= rev_fit.cost):
        return IdentificationScans(res, scans, False)
    move_in_steps(arm, start, 0.04)
    loc2 = ModelLocalizer(geometry=geometry, latency=latency)
    res2 = loc2.localize(arm, mag, reversed_spec(spec))
    return IdentificationScans(res2 if res2.ok else res, scans + list(res2.scans), True)


@dataclass
class IdentificationRun:
    """What `identify_sticker` found: the ``answer``, the ``scans`` it used and the arm
    ``motion_time`` s it took."""

    answer: Identification
    scans: list[Scan]
    motion_time: float


def identify_sticker(arm: Arm, mag: Magnetometer, spec: StickerSpec, registered: Iterable[RegisteredSticker],
                     geometry: FingertipGeometry | None = None, latency: float = 0.0, min_confidence: float = 0.9,
                     max_strength_sd: float = MAX_STRENGTH_SD, max_extra: int = 2, standoff: float = 6 * MM,
                     **kw: Any) -> IdentificationRun:
    """The whole procedure: `localize_for_identification`, then `identify` (``kw``: its
    options); while the answer is a registered sticker with a probability under
    ``min_confidence`` (two candidates the scans cannot tell apart: a weak pass, a far
    start), or the scans fix the strength only within ``max_strength_sd`` or worse (the
    goodness-of-fit test could not tell a sticker 10 % stronger), one more pass over the
    localized face at ``standoff`` (never on an untrusted estimate: only if the
    localization succeeded), alternately along v and u, up to ``max_extra`` passes."""
    registered = list(registered)
    t0 = arm.now()
    seen = localize_for_identification(arm, mag, spec, geometry, latency)
    res, scans = seen.localization, seen.scans
    ans = identify(scans, spec, registered, geometry, latency, **kw)
    u, v, n = spec.frame.T
    for k in range(max_extra):
        weak = ans.free is not None and ans.free.strength_sd > max_strength_sd
        if not (res.ok and ans.known and (ans.confidence < min_confidence or weak)):
            break
        scans.append(line_scan(arm, mag, res.center + n * standoff, (v, u)[k % 2], 30 * MM, 0.02, latency))
        ans = identify(scans, spec, registered, geometry, latency, **kw)
    return IdentificationRun(ans, scans, arm.now() - t0)
