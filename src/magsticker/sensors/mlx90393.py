"""The Melexis MLX90393 as a model: settings, LSB, range, conversion time, noise.

Numbers from the datasheet as public drivers quote it (its sensitivity table at HALLCONF
0xC, its conversion-time formula and table, its noise figures at OSR 0 DIG_FILT 6 and
OSR 3 DIG_FILT 7). Used by the simulated magnetometer (quantization, saturation, timing,
noise), by the register-level emulator, and by every backend that turns raw counts into
tesla.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Any, NoReturn

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ConfigError

#: LSB in uT at HALLCONF 0xC, RES 0, by GAIN_SEL 0..7: (XY, Z)
_LSB_UT_HALLCONF_C = np.array([
    [0.751, 1.210], [0.601, 0.968], [0.451, 0.726], [0.376, 0.605],
    [0.300, 0.484], [0.250, 0.403], [0.200, 0.323], [0.150, 0.242],
])
#: Only HALLCONF 0xC (the paper's, and the drivers' default) has a sensitivity table we
#: trust; other values are refused rather than converted wrongly.
_ALLOWED_HALLCONF = (0xC,)

#: Fixed overhead that makes the formula below match the datasheet's conversion-time
#: table (1.27 ms at DF0 OSR0, 4.15 ms at DF4 OSR0, 200.37 ms at DF7 OSR3), ms.
_TCONV_OVERHEAD_MS = 0.3


def conversion_time_ms(df: int, osr: int, osr2: int = 0, axes: int = 3, temperature: bool = True) -> float:
    """XYZ(+T) conversion time, ms: 3*(0.067 + (2 + 2^DF) * 2^OSR * 0.064) + 2^OSR2 * 0.192
    plus a 0.3 ms overhead (the datasheet's formula; with it, the datasheet's table to 0.01 ms)."""
    t = axes * (0.067 + (2 + 2**df) * 2**osr * 0.064) + _TCONV_OVERHEAD_MS
    if temperature:
        t += 2**osr2 * 0.192
    return t


#: Noise, uT RMS per axis (XY, Z) at GAIN_SEL 7, RES 0, by DIG_FILT, at OSR 0. The datasheet
#: quotes about 1 uT at OSR 0 DF 6 and 0.2/0.4 uT at OSR 3 DF 7; noise falls with the square
#: root of the number of averaged conversions, (2 + 2^DF) * 2^OSR.
def _noise_ut(df: int, osr: int, gain_sel: int) -> np.ndarray:
    n_avg = (2 + 2**df) * 2**osr
    n_ref = (2 + 2**7) * 2**3  # OSR 3, DF 7
    xy = 0.2 * np.sqrt(n_ref / n_avg)
    z = 0.4 * np.sqrt(n_ref / n_avg)
    # Lower gain (larger LSB) adds quantization-limited noise; the analog noise is in field
    # units and roughly gain independent. Quantization noise LSB/sqrt(12) is added by
    # the quantizer itself, not here.
    return np.array([xy, xy, z])


def _frozen(a: np.ndarray) -> np.ndarray:
    """``a``, read-only (a property kept once per frozen settings object is shared)."""
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class MLX90393Settings:
    """Chip settings (register fields) plus the host's sampling rate.

    Attributes:
        gain_sel: GAIN_SEL 0..7 (7 = most sensitive, the paper's).
        resolution: RES_XYZ 0..3 (the same for all axes) or a 3-tuple (x, y, z).
        oversampling: OSR 0..3.
        digital_filter: DIG_FILT 0..7.
        hallconf: HALLCONF (0xC supported).
        rate_hz: requested sample rate, Hz; must not exceed 1 / conversion time.
        temperature_compensation: TCMP_EN.
    """

    gain_sel: int = 7
    resolution: int | tuple[int, int, int] = 0
    oversampling: int = 0
    digital_filter: int = 4
    hallconf: int = 0xC
    rate_hz: float = 100.0
    temperature_compensation: bool = False

    def __post_init__(self) -> None:
        res: int | tuple[int, ...] = self.resolution
        if isinstance(res, (int, np.integer)):
            res = (int(res),) * 3
        res = tuple(int(r) for r in res)
        if len(res) != 3:
            raise ConfigError("MLX90393 resolution (RES_XYZ) must be an integer 0..3 (or three of them); "
                              f"instead received {self.resolution!r}")
        object.__setattr__(self, "resolution", res if len(set(res)) > 1 else res[0])
        validate(self)

    @property
    def res_xyz(self) -> tuple[int, int, int]:
        r = self.resolution
        return r if isinstance(r, tuple) else (r, r, r)

    @cached_property
    def lsb(self) -> np.ndarray:
        """(3,) T per count for x, y, z (read-only: the settings are frozen)."""
        xy, z = _LSB_UT_HALLCONF_C[self.gain_sel]
        base = np.array([xy, xy, z]) * 1e-6
        return _frozen(base * 2.0 ** np.array(self.res_xyz))

    @cached_property
    def conversion_time(self) -> float:
        """Time for one XYZ + temperature conversion, s."""
        return conversion_time_ms(self.digital_filter, self.oversampling) * 1e-3

    @property
    def max_rate_hz(self) -> float:
        return 1.0 / self.conversion_time

    @cached_property
    def noise_sd(self) -> np.ndarray:
        """(3,) field noise, T RMS per axis (analog; quantization comes on top; read-only)."""
        return _frozen(_noise_ut(self.digital_filter, self.oversampling, self.gain_sel) * 1e-6)

    @cached_property
    def count_range(self) -> tuple[np.ndarray, np.ndarray]:
        """(min, max) signed counts per axis before the output word saturates."""
        limits = []
        for r in self.res_xyz:
            if r in (0, 1):
                limits.append((-32768, 32767))
            elif r == 2:  # unsigned with offset 32768, the datasheet limits it to +-22000
                limits.append((-22000, 22000))
            else:  # r == 3: offset 16384, limited to +-11000
                limits.append((-11000, 11000))
        return _frozen(np.array([lo for lo, _ in limits])), _frozen(np.array([hi for _, hi in limits]))

    @property
    def field_range(self) -> np.ndarray:
        """(3,) largest measurable |B| per axis, T."""
        lo, hi = self.count_range
        return np.minimum(-lo, hi) * self.lsb

    def describe(self) -> str:
        """The settings in one line, register names as in the datasheet."""
        return (f"GAIN_SEL={self.gain_sel} RES={self.resolution} OSR={self.oversampling} "
                f"DIG_FILT={self.digital_filter} HALLCONF=0x{self.hallconf:X} "
                f"at {self.rate_hz:g} Hz (conversion {self.conversion_time * 1e3:.2f} ms)")


def validate(s: MLX90393Settings) -> None:
    """Raise :class:`ConfigError` for settings the chip forbids or cannot keep up with."""
    def bad(name: str, value: object, allowed: str) -> NoReturn:
        raise ConfigError(f"MLX90393 {name} must be {allowed}; instead received {value!r}")

    if not (isinstance(s.gain_sel, (int, np.integer)) and 0 <= s.gain_sel <= 7):
        bad("gain_sel (GAIN_SEL)", s.gain_sel, "an integer 0..7")
    for r in s.res_xyz:
        if not 0 <= r <= 3:
            bad("resolution (RES_XYZ)", s.resolution, "an integer 0..3 (or three of them)")
    if not (isinstance(s.oversampling, (int, np.integer)) and 0 <= s.oversampling <= 3):
        bad("oversampling (OSR)", s.oversampling, "an integer 0..3")
    if not (isinstance(s.digital_filter, (int, np.integer)) and 0 <= s.digital_filter <= 7):
        bad("digital_filter (DIG_FILT)", s.digital_filter, "an integer 0..7")
    if s.hallconf not in _ALLOWED_HALLCONF:
        bad("hallconf (HALLCONF)", s.hallconf, "0xC")
    if s.hallconf == 0xC and s.digital_filter in (0, 1) and s.oversampling in (0, 1):
        raise ConfigError(
            f"MLX90393 DIG_FILT={s.digital_filter} with OSR={s.oversampling} is not allowed at "
            "HALLCONF 0xC (datasheet): use DIG_FILT >= 2 or OSR >= 2")
    if not (s.rate_hz > 0):
        bad("rate_hz", s.rate_hz, "a positive rate in Hz")
    if s.rate_hz > s.max_rate_hz * (1 + 1e-9):
        raise ConfigError(
            f"MLX90393 rate {s.rate_hz:g} Hz is faster than one conversion allows with "
            f"DIG_FILT={s.digital_filter} OSR={s.oversampling} ({s.max_rate_hz:.1f} Hz at most)")


def quietest_at_rate(s: MLX90393Settings, busy: float = 0.8) -> MLX90393Settings:
    """The settings that average the most conversions, (2 + 2^DIG_FILT) * 2^OSR, while one
    conversion takes at most ``busy`` of ``s``'s sample period (the rest is the firmware's
    reads and frame); the same gain, resolution, HALLCONF and rate. A still sensor gains
    the most from it: at the paper's 100 Hz, DIG_FILT 4 OSR 0 (18 averaged, 4.15 ms) becomes
    DIG_FILT 4 OSR 1 (36, 7.61 ms), the noise / sqrt(2). ``s`` itself if nothing is quieter."""
    best, key = s, ((2 + 2**s.digital_filter) * 2**s.oversampling, -s.conversion_time)
    for df in range(8):
        for osr in range(4):
            t = conversion_time_ms(df, osr) * 1e-3
            k = ((2 + 2**df) * 2**osr, -t)
            if t <= busy / s.rate_hz and k > key:
                try:
                    best, key = replace(s, digital_filter=df, oversampling=osr), k
                except ConfigError:  # a pair the chip forbids (`validate`)
                    continue
    return best


#: the keys `settings_with` takes, and the field each sets
SETTING_KEYS = {"gain_sel": "gain_sel", "res": "resolution", "osr": "oversampling",
                "dig_filt": "digital_filter", "rate_hz": "rate_hz"}


def settings_with(base: MLX90393Settings, pairs: Iterable[str]) -> MLX90393Settings:
    """``base`` with ``pairs`` ("key=value" strings, as on a command line: gain_sel, res
    (one value or x,y,z), osr, dig_filt, rate_hz) changed; :class:`ConfigError` naming the
    pair for an unknown key, a value that is not a number, or settings the chip forbids."""
    change: dict[str, Any] = {}  # field -> parsed value; MLX90393Settings validates each
    for pair in pairs:
        key, eq, value = str(pair).partition("=")
        key = key.strip().lower()
        if not eq or key not in SETTING_KEYS:
            raise ConfigError(f"chip setting {pair!r} must be KEY=VALUE with KEY one of "
                              f"{', '.join(SETTING_KEYS)}")
        try:
            v: float | tuple[int, ...]
            if key == "rate_hz":
                v = float(value)
            elif key == "res" and "," in value:
                v = tuple(int(x) for x in value.split(","))
            else:
                v = int(value)
        except ValueError:
            raise ConfigError(f"chip setting {pair!r}: {value!r} is not a number") from None
        change[SETTING_KEYS[key]] = v
    return replace(base, **change)


def quantize(field: np.ndarray, settings: MLX90393Settings) -> tuple[np.ndarray, np.ndarray]:
    """Field (N, 3) T -> (counts (N, 3) int, saturated (N, 3) bool).

    Counts are the signed values the chip reports (after removing the RES 2/3 offsets).
    A saturated axis keeps its end-of-range count and is flagged, never silently clipped.
    """
    field = np.atleast_2d(np.asarray(field, float))
    raw = np.rint(field / settings.lsb)  # np.round's half-to-even, without its wrapper
    lo, hi = settings.count_range
    sat = (raw < lo) | (raw > hi)
    return np.minimum(np.maximum(raw, lo), hi).astype(np.int32), sat


def counts_to_tesla(counts: ArrayLike, settings: MLX90393Settings) -> np.ndarray:
    """Signed counts (..., 3) -> T, through the LSB table, once."""
    return np.asarray(counts, float) * settings.lsb


def raw_word_to_counts(words: ArrayLike, settings: MLX90393Settings) -> np.ndarray:
    """16-bit words as the chip sends them (..., 3) -> signed counts (RES 0/1 two's complement,
    RES 2/3 unsigned with offsets 32768 / 16384)."""
    w = np.asarray(words, dtype=np.int64) & 0xFFFF
    out = np.empty(w.shape, dtype=np.int64)
    for axis, r in enumerate(settings.res_xyz):
        col = w[..., axis]
        if r in (0, 1):
            out[..., axis] = np.where(col >= 32768, col - 65536, col)
        elif r == 2:
            out[..., axis] = col - 32768
        else:
            out[..., axis] = col - 16384
    return out


def counts_to_raw_word(counts: ArrayLike, settings: MLX90393Settings) -> np.ndarray:
    """Inverse of :func:`raw_word_to_counts`."""
    c = np.asarray(counts, dtype=np.int64)
    out = np.empty(c.shape, dtype=np.int64)
    for axis, r in enumerate(settings.res_xyz):
        col = c[..., axis]
        if r in (0, 1):
            out[..., axis] = col & 0xFFFF
        elif r == 2:
            out[..., axis] = (col + 32768) & 0xFFFF
        else:
            out[..., axis] = (col + 16384) & 0xFFFF
    return out


#: temperature channel: 46244 LSB at 25 degC, 45.2 LSB per degC
T_REF_COUNTS = 46244
T_COUNTS_PER_DEGC = 45.2


def temperature_to_counts(celsius: ArrayLike) -> np.ndarray:
    """Chip temperature, degC, to the counts of its temperature channel."""
    return np.round(T_REF_COUNTS + (np.asarray(celsius, float) - 25.0) * T_COUNTS_PER_DEGC).astype(np.int64)


def counts_to_temperature(counts: ArrayLike) -> np.ndarray:
    """Counts of the temperature channel to degC."""
    return 25.0 + (np.asarray(counts, float) - T_REF_COUNTS) / T_COUNTS_PER_DEGC
