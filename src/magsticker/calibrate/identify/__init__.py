"""Identification: which registered sticker is this (or none of them), from the scans of an
ordinary `model` localization, with no extra motion for a sticker the right side up.

`identify(scans, spec, registered)` fits every registered sticker twice (right side up and
upside down) with its pose, ambient field, latency and each pass's arm offsets free, its
strength and in-plane size under their priors, and scores each by its marginal
likelihood; the best is the answer unless a goodness-of-fit test (the likelihood ratio
against a free strength and size, over ``LR_MAX``) says it is none of them. It returns an
`Identification`. `identify_sticker(arm, mag, spec, registered)` localizes (once more with
the polarity reversed for a sticker upside down), identifies, and adds passes while the
answer is uncertain.

Modules: `candidates`, `fit` (one candidate's fit), `answer` (the scores and the test),
`procedure` (the motion). Why so, and the measured figures: docs/notes/design-calibrate.md.
"""

from .answer import ARM_REPEATABILITY, LR_MAX, CandidateScore, FreeFit, Identification, identify, seen_strength
from .candidates import SIZE_SD, STRENGTH_FLOOR
from .procedure import (
    MAX_STRENGTH_SD,
    IdentificationRun,
    IdentificationScans,
    identify_sticker,
    localize_for_identification,
    reversed_spec,
)

__all__ = ["ARM_REPEATABILITY", "LR_MAX", "MAX_STRENGTH_SD", "SIZE_SD", "STRENGTH_FLOOR", "CandidateScore", "FreeFit",
           "Identification", "IdentificationRun", "IdentificationScans", "identify", "identify_sticker",
           "localize_for_identification", "reversed_spec", "seen_strength"]
