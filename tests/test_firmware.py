"""The real firmware/code.py, run under CPython on stand-in CircuitPython modules against
emulated MLX90393 chips: its frames, timing, sequence numbers, settings and errors."""

from __future__ import annotations

import itertools
import re
import struct

import numpy as np
import pytest

from circuitpython_standins.harness import FIRMWARE, circuitpython, run_firmware, sim_time
from magsticker.clock import SimClock
from magsticker.sensors.emulator import EmulatedI2CBus, MLX90393Emulator, decode_conf
from magsticker.sensors.mlx90393 import (
    MLX90393Settings, conversion_time_ms, counts_to_temperature, counts_to_tesla,
    raw_word_to_counts,
)

MAIN_PINS = ("D2", "D0")  # Trinket M0: SCL, SDA


# --- a reference decoder written from docs/protocol.md ------------------------------------
def crc_ccitt_false(data: bytes) -> int:
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def decode(stream: bytes) -> list[dict]:
    """Every frame in ``stream``; fails the test on any byte that is not part of a frame."""
    frames, i = [], 0
    while i < len(stream):
        assert stream[i:i + 2] == b"\xa5\x5a", f"garbage at byte {i}"
        version, n = stream[i + 2], stream[i + 3]
        assert version == 1 and n in (1, 2)
        length = 18 + 9 * n
        body = stream[i:i + length]
        assert len(body) == length, "truncated frame"
        (crc,) = struct.unpack_from("<H", body, length - 2)
        assert crc == crc_ccitt_false(body[2:length - 2])
        seq, t_us = struct.unpack_from("<II", body, 4)
        g, r, o, h = body[12:16]
        sensors = [struct.unpack_from("<BHHHH", body, 16 + 9 * k) for k in range(n)]
        frames.append({"seq": seq, "t_us": t_us, "n": n, "sensors": sensors,
                       "settings": {"gain_sel": g, "res": (r & 3, r >> 2 & 3, r >> 4 & 3),
                                    "osr": o & 3, "dig_filt": o >> 2 & 7, "osr2": o >> 5 & 3,
                                    "hallconf": h}})
        i += length
    return frames


def settings_of(frame) -> MLX90393Settings:
    s = frame["settings"]
    return MLX90393Settings(gain_sel=s["gain_sel"], resolution=s["res"], oversampling=s["osr"],
                            digital_filter=s["dig_filt"], hallconf=s["hallconf"], rate_hz=1e-3)


def field_of(sensor, settings) -> np.ndarray:
    return counts_to_tesla(raw_word_to_counts(list(sensor[2:5]), settings), settings)


# --- a simulated world --------------------------------------------------------------------
def fingertip_field(t):
    """A sticker passing by: a time-varying field, chip frame, T."""
    return np.array([80e-6 * np.sin(7 * t), -40e-6, 350e-6 + 100e-6 * np.cos(3 * t)])


def reference_field(t):
    return np.array([20e-6, -5e-6, 45e-6])


def world(reference=None, transfer=True, frequency=400_000):
    """SimClock, buses by pins, and the chips; ``reference``: None | 'same' | 'second'."""
    clock = SimClock(t0=1.0)
    tip = MLX90393Emulator(fingertip_field, 0x0C, clock=clock, temperature_C=27.0, seed=1)
    main = EmulatedI2CBus([tip], frequency=frequency, transfer_clock=clock if transfer else None)
    buses, chips = {MAIN_PINS: main}, [tip]
    if reference == "same":
        ref = MLX90393Emulator(reference_field, 0x0D, clock=clock, seed=2)
        main.attach(ref)
        chips.append(ref)
    elif reference == "second":
        ref = MLX90393Emulator(reference_field, 0x0C, clock=clock, seed=2)
        buses[("D4", "D3")] = EmulatedI2CBus([ref], transfer_clock=clock if transfer else None)
        chips.append(ref)
    return clock, buses, chips


def check_against_truth(frames, chip, slot):
    """Frame k carries the chip's k-th conversion, within half an LSB plus 5 sigma."""
    history = list(chip.history)
    assert len(history) == len(frames)
    s = settings_of(frames[0])
    tol = 0.5 * s.lsb + 5 * s.noise_sd
    for frame, m in zip(frames, history):
        sensor = frame["sensors"][slot]
        assert sensor[0] & 0x10 == 0, f"ERROR bit in status 0x{sensor[0]:02X}"
        assert np.all(np.abs(field_of(sensor, s) - m.field) <= tol)
        assert counts_to_temperature(sensor[1]) == pytest.approx(
            counts_to_temperature(m.words["t"]), abs=1e-9)
    t0, t_start0 = frames[0]["t_us"], history[0].t_start
    for frame, m in zip(frames, history):  # device time = when the conversion started
        assert frame["t_us"] - t0 == pytest.approx((m.t_start - t_start0) * 1e6, abs=1.0)


# --- tests --------------------------------------------------------------------------------
def test_defaults_stream_the_papers_settings_at_100_hz(tmp_path):
    clock, buses, (tip,) = world()
    run = run_firmware(tmp_path, sim_time(clock, budget=1.505), clock, buses, config=None)
    assert run.stopped
    frames = decode(run.data)
    assert tip.history[0].t_start - 1.0 < 0.005  # reset and configuration took < 5 ms
    assert len(frames) == 50  # the budget stops the 51st in the middle of its conversion
    assert [f["seq"] for f in frames] == list(range(50))
    assert set(np.diff([f["t_us"] for f in frames])) == {10000}
    assert all(f["n"] == 1 for f in frames)
    assert frames[0]["settings"] == {"gain_sel": 7, "res": (0, 0, 0), "osr": 0, "dig_filt": 4,
                                     "osr2": 0, "hallconf": 0xC}
    f = decode_conf(tip.registers)
    assert (f["gain_sel"], f["hallconf"], f["res_xyz"], f["osr"], f["dig_filt"], f["tcmp_en"]) == \
        (7, 0xC, (0, 0, 0), 0, 4, False)
    check_against_truth(frames, tip, 0)
    assert "GAIN_SEL=7" in run.printed and "DIG_FILT=4" in run.printed  # console, not data
    assert run.console == b""
    assert run.opened == [("D2", "D0", 400000)]


@pytest.mark.parametrize("where", ["same", "second"])
def test_reference_chip_and_custom_settings_from_config(tmp_path, where):
    clock, buses, (tip, ref) = world(reference=where)
    cfg = {"gain_sel": 5, "resolution": [1, 2, 3], "oversampling": 2, "digital_filter": 2,
           "osr2": 1, "rate_hz": 50, "max_frames": 20,
           "reference_address": "0x0D" if where == "same" else 12}
    if where == "second":
        cfg["reference_pins"] = ["D4", "D3"]
    run = run_firmware(tmp_path, sim_time(clock, budget=10.0), clock, buses, config=cfg)
    assert not run.stopped  # ended by max_frames
    frames = decode(run.data)
    assert len(frames) == 20 and all(f["n"] == 2 for f in frames)
    assert [f["seq"] for f in frames] == list(range(20))
    assert set(np.diff([f["t_us"] for f in frames])) == {20000}
    assert frames[0]["settings"] == {"gain_sel": 5, "res": (1, 2, 3), "osr": 2, "dig_filt": 2,
                                     "osr2": 1, "hallconf": 0xC}
    for chip in (tip, ref):
        assert chip.settings() == settings_of(frames[0])
    check_against_truth(frames, tip, 0)  # fingertip first
    check_against_truth(frames, ref, 1)
    assert "reference 0x%02X" % ref.address in run.printed


@pytest.mark.parametrize("stall", [0.004, 0.035])
def test_a_stalled_loop_catches_up_or_skips_but_never_bursts(tmp_path, stall):
    """The host (or a USB write) stalls the loop once, delaying one start. Late by less than
    a period: the next start is back on the 100 Hz grid. Late by more: the next conversion
    starts at once and a new grid runs from it; the missed conversions are not fired back to
    back."""
    clock, buses, (tip,) = world()
    tm = sim_time(clock)
    real_sleep, stalled = tm.sleep, []

    def sleep(seconds):
        real_sleep(seconds)
        if not stalled and clock.now() > 1.2:
            stalled.append(clock.now())
            clock.sleep(stall)

    tm.sleep = sleep
    run = run_firmware(tmp_path, tm, clock, buses, config={"max_frames": 40})
    frames = decode(run.data)
    assert [f["seq"] for f in frames] == list(range(40)) and stalled
    t = np.array([f["t_us"] for f in frames])
    periods = np.diff(t)
    conv_us = conversion_time_ms(4, 0) * 1e3
    assert np.all(periods >= conv_us)  # never two conversions closer than one takes
    k = int(np.argmax(periods > 10000))  # the start the stall delayed is frame k + 1
    assert periods[k] == pytest.approx(10000 + stall * 1e6, abs=1.0)
    assert np.all(periods[:k] == 10000)
    if stall < 0.01:  # late by less than a period: the next start is back on the first grid
        assert np.all((t[k + 2:] - t[0]) % 10000 == 0)
    else:  # late by more: one conversion at once, then a new grid from it, nothing missed re-run
        assert conv_us <= periods[k + 1] < 10000 and np.all(periods[k + 2:] == 10000)
    check_against_truth(frames, tip, 0)


def test_max_rate_runs_back_to_back_at_the_conversion_time(tmp_path):
    clock, buses, (tip,) = world(transfer=False)
    cfg = {"rate_hz": "max", "digital_filter": 2, "oversampling": 0, "max_frames": 100}
    run = run_firmware(tmp_path, sim_time(clock), clock, buses, config=cfg)
    frames = decode(run.data)
    periods = np.diff([f["t_us"] for f in frames])
    conv_us = conversion_time_ms(2, 0) * 1e3
    assert np.all(periods >= conv_us) and np.all(periods <= conv_us + 100)
    check_against_truth(frames, tip, 0)


def test_frames_go_to_the_console_when_there_is_no_data_channel_and_nothing_else(tmp_path):
    clock, buses, (tip,) = world()
    run = run_firmware(tmp_path, sim_time(clock), clock, buses, config={"max_frames": 10},
                       data_channel=False)
    assert run.data is None and run.printed == ""  # a clean binary stream
    frames = decode(run.console)
    assert [f["seq"] for f in frames] == list(range(10))


def test_text_format_is_the_authors_lines(tmp_path):
    clock, buses, (tip, ref) = world(reference="same")
    cfg = {"format": "text", "max_frames": 10, "reference_address": 13}
    run = run_firmware(tmp_path, sim_time(clock), clock, buses, config=cfg)
    lines = run.data.decode().splitlines()
    assert len(lines) == 10
    s = tip.settings()
    for line, mt, mr in zip(lines, tip.history, ref.history):
        v = np.array([float(x) for x in line.split()])
        assert v.shape == (8,)  # rx ry rz rt x y z t
        tol = (0.5 * s.lsb + 5 * s.noise_sd) / 1e-6 + 0.001
        assert np.all(np.abs(v[4:7] - mt.field / 1e-6) <= tol)
        assert np.all(np.abs(v[0:3] - mr.field / 1e-6) <= tol)
        assert v[7] == pytest.approx(27.0, abs=0.03) and v[3] == pytest.approx(25.0, abs=0.03)


def test_board_without_long_integers_uses_ticks_ms(tmp_path):
    clock, buses, (tip,) = world()
    run = run_firmware(tmp_path, sim_time(clock, long_ints=False), clock, buses,
                       config={"max_frames": 200})
    frames = decode(run.data)
    t = np.array([f["t_us"] for f in frames])
    assert set(np.diff(t)) <= {9000, 10000, 11000}  # millisecond ticks
    assert (t[-1] - t[0]) == pytest.approx(199 * 10000, abs=1000)


@pytest.mark.parametrize("config, message", [
    ({"digital_filter": 1, "oversampling": 0}, "[digital_filter] 1 with [oversampling] 0 is not allowed"),
    ({"gain": 7}, "[gain] must be one of address,"),
    ({"gain_sel": 9}, "[gain_sel] must be an integer 0..7; got 9"),
    ({"rate_hz": 300}, "[rate_hz] 300 is faster than"),
    ({"resolution": [0, 1]}, "[resolution] must be an integer 0..3 or a list of three"),
    ({"reference_address": 12}, "[reference_address] must be different from [address]"),
    ({"format": "csv"}, "[format] must be \"binary\" or \"text\""),
    ("{not json", "config.json: is not valid JSON"),
])
def test_bad_config_streams_nothing_and_says_why(tmp_path, config, message):
    clock, buses, (tip,) = world()
    run = run_firmware(tmp_path, sim_time(clock, budget=5.0), clock, buses, config=config)
    assert run.stopped and run.data == b""
    assert "magsticker-fw error: config.json: " in run.printed and message in run.printed
    assert tip.commands == 0  # the chip was never touched


def test_missing_chip_is_named(tmp_path):
    clock, buses, _ = world()
    run = run_firmware(tmp_path, sim_time(clock, budget=3.0), clock, buses,
                       config={"address": 0x0E})
    assert run.stopped and run.data == b""
    assert "MLX90393 fingertip at 0x0E does not answer on I2C" in run.printed


def test_firmware_helpers_agree_with_the_library(tmp_path):
    clock, buses, _ = world()
    with circuitpython(sim_time(clock), clock, buses):
        from magsticker_fw.config import conversion_ms
        from magsticker_fw.crc import crc16
        from magsticker_fw.ticks import DeviceClock

        assert crc16(b"123456789") == 0x29B1 == crc_ccitt_false(b"123456789")
        for df, osr, osr2 in itertools.product(range(8), range(4), range(4)):
            assert conversion_ms(df, osr, osr2) == pytest.approx(conversion_time_ms(df, osr, osr2))
        dc = DeviceClock()  # the u32 device time wraps like a u32
        for _ in range(72):
            clock.sleep(60.0)
            dc.poll()
        us = round(72 * 60.0 * 1e6)
        assert (dc.hi << 16 | dc.lo) == us % 2**32


def test_firmware_uses_nothing_circuitpython_lacks():
    banned = ("numpy", "dataclasses", "typing", "__future__", "pathlib", "enum", "abc", "magsticker")
    for path in [FIRMWARE / "code.py", FIRMWARE / "boot.py", *FIRMWARE.glob("magsticker_fw/*.py")]:
        text = path.read_text()
        for word in banned:
            assert not re.search(rf"^\s*(import|from) {word}\b", text, re.M), (path.name, word)


def test_host_decoder_reads_the_firmware_stream(tmp_path):
    """The host's FrameDecoder (sensors/protocol.py) takes the firmware's bytes, split at
    random places, with no garbage, loss or corruption, and converts them to the truth."""
    from magsticker.sensors.protocol import FrameDecoder, TextLineDecoder, frame_to_sample

    clock, buses, (tip, ref) = world(reference="same")
    run = run_firmware(tmp_path, sim_time(clock), clock, buses,
                       config={"max_frames": 50, "reference_address": 13})
    decoder, frames = FrameDecoder(), []
    cuts = np.sort(np.random.default_rng(0).integers(0, len(run.data), 40))
    for chunk in np.split(np.frombuffer(run.data, np.uint8), cuts):
        frames += decoder.feed(chunk.tobytes())
    frames += decoder.flush()
    st = decoder.stats
    assert (len(frames), st.garbage_bytes, st.dropped, st.corrupt) == (50, 0, 0, 0)
    s = tip.settings()
    tol = 0.5 * s.lsb + 5 * s.noise_sd
    for frame, mt, mr in zip(frames, tip.history, ref.history):
        sample = frame_to_sample(frame, host_time=0.0)
        assert not sample.saturated
        assert np.all(np.abs(sample.field - mt.field) <= tol)
        assert np.all(np.abs(sample.reference - mr.field) <= tol)
        assert sample.temperature == pytest.approx(27.0, abs=0.03)

    clock, buses, (tip, ref) = world(reference="same")
    run = run_firmware(tmp_path, sim_time(clock), clock, buses,
                       config={"max_frames": 20, "reference_address": 13, "format": "text"})
    text = TextLineDecoder(n_sensors=2)
    records = text.feed(run.data)
    assert len(records) == 20 and text.stats.garbage_lines == 0
    for rec, mt in zip(records, tip.history):
        assert np.all(np.abs(rec.field - mt.field) <= tol + 1e-9)


def test_nothing_wired_to_the_i2c_pins_is_reported(tmp_path):
    clock = SimClock()
    run = run_firmware(tmp_path, sim_time(clock, budget=3.0), clock, buses={}, config=None)
    assert run.stopped and run.data == b""
    assert "magsticker-fw error: No pull up found on SDA or SCL" in run.printed
