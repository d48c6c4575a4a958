"""Settings: the paper's by default, or a small JSON file on the board, validated here.

Every refusal names the file, the key, what was given and what is allowed, in the form
``config.json: [key] must be ...; got ...``.
"""

import json

#: the paper's settings (GAIN_SEL 7, RES 0, OSR 0, DIG_FILT 4, HALLCONF 0xC), 100 Hz
DEFAULTS = {
    "address": 0x0C,             # fingertip chip, 7-bit I2C address
    "reference_address": None,   # e.g. 0x0D on the same bus; None: fingertip only
    "reference_pins": None,      # ["SCL pin", "SDA pin"] board names for a second bus
    "gain_sel": 7,
    "resolution": 0,             # 0..3, or [res_x, res_y, res_z]
    "oversampling": 0,           # OSR
    "digital_filter": 4,         # DIG_FILT
    "osr2": 0,                   # temperature oversampling
    "hallconf": 0xC,
    "rate_hz": 100,              # a number, or "max": as fast as the conversion allows
    "format": "binary",          # "binary" (protocol v1 frames) | "text" (authors' lines)
    "i2c_frequency": 400000,     # Hz
    "max_frames": 0,             # stop after this many frames; 0: run forever
}

#: host-side time per frame besides the conversion (I2C transfers, packing), ms
OVERHEAD_MS = 1.0


#: why settings are refused: the status a command's reply carries (docs/protocol.md)
BAD_SETTINGS, BAD_FILTER, BAD_RATE = 3, 4, 5


class ConfigError(ValueError):
    """The configuration file (or a command) asks for something the chip or this firmware
    cannot do; ``reason`` is the reply status of a command refused for it."""

    reason = BAD_SETTINGS


class FilterError(ConfigError):
    """DIG_FILT 0/1 with OSR 0/1, forbidden at HALLCONF 0xC."""

    reason = BAD_FILTER


class RateError(ConfigError):
    """A rate faster than the conversion allows."""

    reason = BAD_RATE


def conversion_ms(dig_filt, osr, osr2):
    """XYZ + T conversion time, ms (the datasheet's formula plus the 0.3 ms that matches
    its table; the same as magsticker.sensors.mlx90393.conversion_time_ms)."""
    return 3 * (0.067 + (2 + 2 ** dig_filt) * 2 ** osr * 0.064) + 0.3 + 2 ** osr2 * 0.192


def _bad(where, key, allowed, got):
    raise ConfigError("%s: [%s] must be %s; got %r" % (where, key, allowed, got))


def _int(where, key, value, lo, hi):
    if isinstance(value, str) and value.lower().startswith("0x"):
        try:
            value = int(value[2:], 16)
        except ValueError:
            _bad(where, key, "an integer %d..%d" % (lo, hi), value)
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        _bad(where, key, "an integer %d..%d" % (lo, hi), value)
    return value


def validate(raw, where="config.json"):
    """Merged, checked settings dict from ``raw`` (a dict of overrides)."""
    if not isinstance(raw, dict):
        raise ConfigError("%s: must hold one JSON object {...}; got %r" % (where, raw))
    for key in raw:
        if key not in DEFAULTS:
            _bad(where, key, "one of " + ", ".join(sorted(DEFAULTS)), "an unknown key")
    cfg = dict(DEFAULTS)
    cfg.update(raw)
    for key, lo, hi in (("address", 0x08, 0x77), ("gain_sel", 0, 7), ("oversampling", 0, 3),
                        ("digital_filter", 0, 7), ("osr2", 0, 3), ("max_frames", 0, 2 ** 30 - 1),
                        ("i2c_frequency", 10000, 1000000)):
        cfg[key] = _int(where, key, cfg[key], lo, hi)
    if cfg["reference_address"] is not None:
        cfg["reference_address"] = _int(where, "reference_address", cfg["reference_address"], 0x08, 0x77)
    _check_pins(where, cfg)
    _check_resolution(where, cfg)
    _check_chip(where, cfg)
    if cfg["format"] not in ("binary", "text"):
        _bad(where, "format", '"binary" or "text"', cfg["format"])
    return cfg


def _check_pins(where, cfg):
    pins = cfg["reference_pins"]
    if pins is None:
        if cfg["reference_address"] is not None and cfg["reference_address"] == cfg["address"]:
            _bad(where, "reference_address", "different from [address] on the same bus "
                 "(or give [reference_pins] for a second bus)", cfg["reference_address"])
        return
    if cfg["reference_address"] is None:
        _bad(where, "reference_pins", "null unless [reference_address] is set", pins)
    if not (isinstance(pins, list) and len(pins) == 2 and all(isinstance(p, str) for p in pins)):
        _bad(where, "reference_pins", 'two board pin names ["SCL pin", "SDA pin"] or null', pins)


def _check_resolution(where, cfg):
    res = cfg["resolution"]
    if isinstance(res, list):
        if len(res) != 3:
            _bad(where, "resolution", "an integer 0..3 or a list of three", res)
        cfg["resolution"] = [_int(where, "resolution", r, 0, 3) for r in res]
    else:
        cfg["resolution"] = [_int(where, "resolution", res, 0, 3)] * 3


def _check_chip(where, cfg):
    if cfg["hallconf"] != 0xC:
        _bad(where, "hallconf", "12 (0xC), the only HALLCONF with a trusted sensitivity table",
             cfg["hallconf"])
    df, osr = cfg["digital_filter"], cfg["oversampling"]
    if df in (0, 1) and osr in (0, 1):
        raise FilterError("%s: [digital_filter] %d with [oversampling] %d is not allowed at "
                          "HALLCONF 0xC (datasheet): use digital_filter >= 2 or oversampling >= 2"
                          % (where, df, osr))
    period_ms = conversion_ms(df, osr, cfg["osr2"]) + OVERHEAD_MS
    rate = cfg["rate_hz"]
    if rate == "max":
        return
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not rate > 0:
        _bad(where, "rate_hz", 'a positive number of Hz or "max"', rate)
    if 1000.0 / rate < period_ms:
        raise RateError("%s: [rate_hz] %s is faster than digital_filter %d, oversampling %d, "
                          "osr2 %d allow (%.1f Hz at most; or use \"max\")"
                          % (where, rate, df, osr, cfg["osr2"], 1000.0 / period_ms))


def load(path="config.json"):
    """Settings from ``path``, or the defaults if there is no such file."""
    try:
        f = open(path)
    except OSError:
        return validate({}, path)
    with f:
        try:
            raw = json.load(f)
        except ValueError as e:
            raise ConfigError("%s: is not valid JSON (%s)" % (path, e))
    return validate(raw, path)


def describe(cfg):
    """One line naming the settings, for the console."""
    ref = "none" if cfg["reference_address"] is None else "0x%02X" % cfg["reference_address"]
    rate = cfg["rate_hz"]
    rate_text = "as fast as possible" if rate == "max" else "%s Hz" % rate
    return ("magsticker-fw: fingertip 0x%02X, reference %s, GAIN_SEL=%d RES=%s OSR=%d DIG_FILT=%d "
            "OSR2=%d HALLCONF=0x%X, single measurements at %s (conversion %.2f ms), %s"
            % (cfg["address"], ref, cfg["gain_sel"], cfg["resolution"], cfg["oversampling"],
               cfg["digital_filter"], cfg["osr2"], cfg["hallconf"], rate_text,
               conversion_ms(cfg["digital_filter"], cfg["oversampling"], cfg["osr2"]), cfg["format"]))
