"""The measurement loop: trigger single measurements at a fixed rate, stream frames."""

import math
import sys

from . import config as config_mod
from .chip import MLX90393, ST_ERROR, ST_SM
from .command import CommandReader
from .frame import FramePacker, settings_bytes
from .ticks import WRAP, DeviceClock, diff, sleep_us

#: LSB in uT at HALLCONF 0xC, RES 0, by GAIN_SEL: (XY, Z); each RES step doubles it
LSB_UT = ((0.751, 1.210), (0.601, 0.968), (0.451, 0.726), (0.376, 0.605),
          (0.300, 0.484), (0.250, 0.403), (0.200, 0.323), (0.150, 0.242))
#: the chip may finish a little after the nominal time: poll RM this often, this many times
RETRY_US, RETRIES = 100, 50


def channels():
    """(data, console): where frames go and where text may go without corrupting them.

    Frames go to ``usb_cdc.data`` when boot.py enabled it; else to the console serial,
    and then nothing else is printed. ``console`` is None when printing is unsafe.
    """
    try:
        import usb_cdc
    except ImportError:
        usb_cdc = None
    if usb_cdc is not None and usb_cdc.data is not None:
        return usb_cdc.data, sys.stdout
    if usb_cdc is not None and usb_cdc.console is not None:
        return usb_cdc.console, None
    return None, None


def open_buses(cfg):
    import board
    import busio
    main_bus = busio.I2C(board.SCL, board.SDA, frequency=cfg["i2c_frequency"])
    ref_bus = main_bus
    if cfg["reference_pins"] is not None:
        scl, sda = (getattr(board, name) for name in cfg["reference_pins"])
        ref_bus = busio.I2C(scl, sda, frequency=cfg["i2c_frequency"])
    return main_bus, ref_bus


def to_text(cfg, readings):
    """The authors' line: 'x y z t' or 'rx ry rz rt x y z t' (uT, degC)."""
    out = []
    for r in reversed(readings):  # reference first, as in the authors' scripts
        for axis in range(3):
            word = r[2 + axis]
            res = cfg["resolution"][axis]
            counts = word - 65536 if res < 2 and word >= 32768 else word - (0, 0, 32768, 16384)[res]
            out.append("%.3f" % (counts * LSB_UT[cfg["gain_sel"]][1 if axis == 2 else 0] * 2 ** res))
        out.append("%.2f" % (25.0 + (r[1] - 46244) / 45.2))
    return (" ".join(out) + "\n").encode()


def read_all(chips):
    """Wait out late conversions; returns the readings, fingertip first."""
    readings = []
    for chip in chips:
        status = chip.read()
        tries = 0
        while status & ST_ERROR and status & ST_SM and tries < RETRIES:
            sleep_us(RETRY_US)
            status = chip.read()
            tries += 1
        readings.append(chip.reading())
    return readings


def run(config_path="config.json"):
    cfg = config_mod.load(config_path)
    data, console = channels()
    if data is None:
        raise config_mod.ConfigError("no serial channel: usb_cdc is unavailable")
    main_bus, ref_bus = open_buses(cfg)
    chips = [MLX90393(main_bus, cfg["address"], "fingertip")]
    if cfg["reference_address"] is not None:
        chips.append(MLX90393(ref_bus, cfg["reference_address"], "reference"))
    for chip in chips:
        chip.configure(cfg)
    if console is not None:
        print(config_mod.describe(cfg))
    stream(cfg, chips, data)


def timing(cfg):
    """(wait after SM, period) in us: the conversion time + 20 us, and 1 / rate (0: "max")."""
    conv_us = config_mod.conversion_ms(cfg["digital_filter"], cfg["oversampling"], cfg["osr2"]) * 1000
    return int(math.ceil(conv_us)) + 20, 0 if cfg["rate_hz"] == "max" else int(round(1000000 / cfg["rate_hz"]))


def stream(cfg, chips, out):
    """Measure and send frames on ``out`` until ``max_frames``; between two measurements
    read the host's commands from ``out`` (binary format only) and apply them."""
    wait_us, period_us = timing(cfg)
    packer = FramePacker(len(chips), settings_bytes(cfg))
    text = cfg["format"] == "text"
    commands = None if text or not hasattr(out, "in_waiting") else CommandReader(out)
    clock = DeviceClock()
    seq_lo = seq_hi = frames = 0
    next_start = clock.poll()
    while True:
        ahead = diff(next_start, clock.poll())
        if ahead > 0:
            sleep_us(ahead)
            clock.poll()
        elif period_us and ahead < -period_us:  # fell more than a period behind: skip, do not
            seq_lo += -ahead // period_us  # burst; the skipped ticks' seq numbers go unused, so
            seq_hi = (seq_hi + (seq_lo >> 16)) & 0xFFFF  # the host counts them as dropped
            seq_lo &= 0xFFFF
            next_start = clock.now
        t_lo, t_hi = clock.lo, clock.hi  # the measurement's start
        for chip in chips:
            chip.start()
        sleep_us(wait_us)
        readings = read_all(chips)
        out.write(to_text(cfg, readings) if text else packer.pack(seq_lo, seq_hi, t_lo, t_hi, readings))
        seq_lo = (seq_lo + 1) & 0xFFFF
        if seq_lo == 0:
            seq_hi = (seq_hi + 1) & 0xFFFF
        frames += 1
        if cfg["max_frames"] and frames >= cfg["max_frames"]:
            return frames
        next_start = (next_start + period_us) & (WRAP - 1) if period_us else clock.poll()
        got = None if commands is None else commands.poll()
        if got is not None:  # at a measurement boundary: the next frame has the new settings
            cfg, changed = commands.answer(got, cfg, chips, seq_lo, seq_hi)
            if changed:
                wait_us, period_us = timing(cfg)
                packer.set_settings(settings_bytes(cfg))
                next_start = clock.poll()  # the new schedule starts now
