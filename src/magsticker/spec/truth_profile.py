"""Truth profiles: the sources of a simulated rig's truth that no localization model has.

A profile names each source with the spread it is drawn from per rig: the sticker as a
moulded, hand-glued part, the chip's temperature drift and 1/f noise, the conversion's
time averaging, mains interference and motor transients, a neighbour sticker. ``none``
(the default) adds nothing, so a scene keeps its own rig; ``typical`` is what a lab rig
sees; ``hostile`` about twice the ranges. Each range and its source: docs/scenes.md.
Simulation truth only: no estimator reads it.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any

from ..errors import ConfigError
from ..units import DEG, MM, UT

#: ISO 3302-1 moulding tolerances by class: (nominal size up to, +- fixed by the mould
#: (F), +- across the mould's closure (C; a sticker's thickness)), m; M2 "fine", M3
#: "middle" (the class for technical moulded rubber parts)
ISO3302 = {
    "M2": ((4.0 * MM, 0.10 * MM, 0.15 * MM), (6.3 * MM, 0.15 * MM, 0.20 * MM), (10 * MM, 0.20 * MM, 0.20 * MM),
           (16 * MM, 0.20 * MM, 0.25 * MM), (25 * MM, 0.25 * MM, 0.35 * MM), (40 * MM, 0.35 * MM, 0.40 * MM),
           (63 * MM, 0.40 * MM, 0.50 * MM), (100 * MM, 0.50 * MM, 0.70 * MM)),
    "M3": ((4.0 * MM, 0.25 * MM, 0.40 * MM), (6.3 * MM, 0.25 * MM, 0.40 * MM), (10 * MM, 0.30 * MM, 0.50 * MM),
           (16 * MM, 0.40 * MM, 0.60 * MM), (25 * MM, 0.50 * MM, 0.80 * MM), (40 * MM, 0.60 * MM, 1.00 * MM),
           (63 * MM, 0.80 * MM, 1.30 * MM), (100 * MM, 1.00 * MM, 1.60 * MM)),
}


def mould_tolerance(size: float, tolerance_class: str, closure: bool = False) -> float:
    """The ISO 3302-1 +- tolerance, m, of a moulded dimension ``size``, m, in class
    ``tolerance_class`` (``closure``: across the mould's closure, as a thickness)."""
    rows = ISO3302[tolerance_class]
    for top, fixed, across in rows:
        if size <= top:
            return across if closure else fixed
    top, fixed, across = rows[-1]
    return (across if closure else fixed) * size / top


@dataclass(frozen=True)
class TruthProfile:
    """The spread of every profile source, drawn once per rig (0 turns a source off).

    Attributes:
        name: ``none``, ``typical``, ``hostile`` or ``custom``.
        mould: ISO 3302-1 tolerance class of the sticker's sizes (``M2``, ``M3``; empty: the
            nominal sizes); each dimension is drawn with half its tolerance as sd.
        dome: sd of the face's bulge at its centre (a meniscus left by the film), m.
        density: sd of the in-plane particle-density variation, fraction.
        density_length: correlation length of that smooth random field, m.
        placement: sd of the glued sticker's offset in its face plane, m.
        placement_tilt: sd of its tilt per axis, rad.
        warm_up: fingertip temperature rise while the hand works, K (a rig draws up to it).
        warm_up_time: time constant of that rise, s.
        offset_tc: sd per axis of the chip's offset drift, T/K.
        sensitivity_tc: sd per axis of its sensitivity drift, 1/K.
        flicker: RMS of its 1/f noise between 0.01 and 10 Hz, T.
        conversion_averaging: each axis is the field averaged over its part of the
            conversion (X, Y, Z in turn) while the pad moves, not the field at an instant.
        mains: amplitude of the mains-frequency field (50 or 60 Hz, drawn), T.
        transient_rate: nearby motors switching, events per s.
        transient: sd of a transient's peak, T (decays in 0.05 to 0.5 s).
        neighbour: probability that another sticker sits beside the target.
        neighbour_distance: (min, max) distance of its centre from the target's, m.
    """

    name: str = "none"
    mould: str = ""
    dome: float = 0.0
    density: float = 0.0
    density_length: float = 6 * MM
    placement: float = 0.0
    placement_tilt: float = 0.0
    warm_up: float = 0.0
    warm_up_time: float = 600.0
    offset_tc: float = 0.0
    sensitivity_tc: float = 0.0
    flicker: float = 0.0
    conversion_averaging: bool = False
    mains: float = 0.0
    transient_rate: float = 0.0
    transient: float = 0.0
    neighbour: float = 0.0
    neighbour_distance: tuple[float, float] = (30 * MM, 60 * MM)

    def without(self, source: str) -> TruthProfile:
        """This profile with one source turned off (``mould``, ``dome``, ... as the attributes)."""
        off = {"mould": ["mould"], "dome": ["dome"], "density": ["density"],
               "placement": ["placement", "placement_tilt"], "temperature": ["warm_up"],
               "flicker": ["flicker"], "conversion_averaging": ["conversion_averaging"],
               "mains": ["mains"], "transients": ["transient_rate"], "neighbour": ["neighbour"]}
        if source not in off:
            raise ConfigError(f"no truth source {source!r}; allowed: {', '.join(off)}")
        blank: dict[str, Any] = {"conversion_averaging": False, "mould": ""}
        zero: dict[str, Any] = {k: blank.get(k, 0.0) for k in off[source]}
        return replace(self, name="custom", **zero)


#: sources a profile can turn off one by one (``TruthProfile.without``)
SOURCES = ("mould", "dome", "density", "placement", "temperature", "flicker", "conversion_averaging",
           "mains", "transients", "neighbour")

TYPICAL = TruthProfile(
    name="typical", mould="M2", dome=0.05 * MM, density=0.05, placement=0.5 * MM, placement_tilt=1.0 * DEG,
    warm_up=5.0, offset_tc=0.5 * UT, sensitivity_tc=3e-4, flicker=0.3 * UT, conversion_averaging=True,
    mains=0.2 * UT, transient_rate=1 / 30.0, transient=1.0 * UT, neighbour=0.0)

HOSTILE = TruthProfile(
    name="hostile", mould="M3", dome=0.1 * MM, density=0.10, placement=1.0 * MM, placement_tilt=2.0 * DEG,
    warm_up=10.0, offset_tc=1.0 * UT, sensitivity_tc=6e-4, flicker=0.6 * UT, conversion_averaging=True,
    mains=0.5 * UT, transient_rate=1 / 10.0, transient=2.0 * UT, neighbour=0.0)

PROFILES = {"none": TruthProfile(), "typical": TYPICAL, "hostile": HOSTILE}


def truth_profile(name: str) -> TruthProfile:
    """The profile called ``name``; ConfigError for an unknown one."""
    if name not in PROFILES:
        raise ConfigError(f"no truth profile {name!r}; allowed: {', '.join(PROFILES)}")
    return PROFILES[name]


def is_none(profile: TruthProfile) -> bool:
    """True if the profile adds no source at all."""
    base = TruthProfile()
    return all(getattr(profile, f.name) == getattr(base, f.name) for f in fields(profile) if f.name != "name")
