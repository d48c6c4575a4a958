"""The chip's slow errors: temperature drift along a warm-up history, and 1/f noise.

The fingertip warms as the hand works: T(t) = T_cold + rise (1 - exp(-(t + t_worked) / tau)),
t_worked the time the hand had already worked when the trial began. The chip's offset and
sensitivity drift with it (per axis, from 25 degC); its flicker noise is a sum of sinusoids
of equal amplitude per logarithmic band (a 1/f spectrum) from 0.01 to 10 Hz, a fixed
function of time per rig. Simulation truth only, drawn from a truth profile.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..spec.truth_profile import TruthProfile

#: the chip's reference temperature (its offsets and sensitivities are trimmed there), degC
T_REF = 25.0
#: sinusoids of the flicker noise, log-spaced over FLICKER_BAND
FLICKER_LINES = 30
FLICKER_BAND = (0.01, 10.0)


@dataclass(frozen=True)
class ChipDrift:
    """One rig's chip drift. Temperatures degC, times s, fields T."""

    cold: float  #: fingertip temperature before the hand works, degC
    rise: float  #: its rise once warm, K
    tau: float  #: time constant of the rise, s
    worked: float  #: time the hand had worked when the trial's clock started, s
    offset_tc: np.ndarray  #: (3,) offset drift, T/K
    sensitivity_tc: np.ndarray  #: (3,) sensitivity drift, 1/K
    flicker_freq: np.ndarray  #: (M,) Hz
    flicker_amp: np.ndarray  #: (M, 3) T
    flicker_phase: np.ndarray  #: (M, 3) rad

    def temperature(self, t: ArrayLike) -> np.ndarray:
        """The chip's temperature (N,) degC at times (N,) s."""
        t = np.asarray(t, float)
        return self.cold + self.rise * (1.0 - np.exp(-(t + self.worked) / self.tau))

    def flicker(self, t: ArrayLike) -> np.ndarray:
        """The 1/f noise (N, 3) T at times (N,) s."""
        t = np.asarray(t, float)
        arg = 2 * np.pi * t[:, None, None] * self.flicker_freq[None, :, None] + self.flicker_phase[None]
        out: np.ndarray = (self.flicker_amp[None] * np.sin(arg)).sum(axis=1)
        return out

    def apply(self, b_chip: np.ndarray, t: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """What the chip converts (N, 3) T from the true field in its frame (N, 3) T, and
        its temperature (N,) degC, at times (N,) s."""
        temp = self.temperature(t)
        d = (temp - T_REF)[:, None]
        out = b_chip * (1.0 + self.sensitivity_tc * d) + self.offset_tc * d + self.flicker(t)
        return out, temp


def draw_chip_drift(profile: TruthProfile, cold: float, rng: np.random.Generator) -> ChipDrift:
    """One rig's drift from ``profile`` (fingertip at ``cold`` degC before work)."""
    worked = float(rng.uniform(0.0, 3.0 * profile.warm_up_time))
    rise = float(rng.uniform(0.5, 1.0)) * profile.warm_up
    offset_tc = rng.normal(0.0, 1.0, 3) * profile.offset_tc
    sensitivity_tc = rng.normal(0.0, 1.0, 3) * profile.sensitivity_tc
    lo, hi = np.log10(FLICKER_BAND[0]), np.log10(FLICKER_BAND[1])
    step = (hi - lo) / FLICKER_LINES
    freq = 10 ** (lo + step * (np.arange(FLICKER_LINES) + rng.uniform(0, 1, FLICKER_LINES)))
    # equal power per log band is a 1/f spectrum; total RMS = profile.flicker per axis
    amp = np.full((FLICKER_LINES, 3), profile.flicker * np.sqrt(2.0 / FLICKER_LINES))
    phase = rng.uniform(0, 2 * np.pi, (FLICKER_LINES, 3))
    return ChipDrift(cold, rise, profile.warm_up_time, worked, offset_tc, sensitivity_tc, freq, amp, phase)
