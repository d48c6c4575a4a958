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
from magsticker.sensors.mlx90393 import (
    MLX90393Settings,
    conversion_time_ms,
    counts_to_temperature,
    counts_to_tesla,
    raw_word_to_counts,
)
from magsticker.sim.live.emulator import EmulatedI2CBus, MLX90393Emulator, decode_conf

MAIN_PINS = ("D2", "D0")  # Trinket M0: SCL, SDA


# --- a reference decoder written from docs/protocol.md ------------------------------------
def crc_ccitt_false(data: bytes) -> int:
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def decode(stream: bytes, replies: list | None = None) -> list[dict]:
    """Every frame in ``stream``; fails the test on any byte that is not part of a frame
    (or of a command reply, appended to ``replies`` with the number of frames before it)."""
    frames, i = [], 0
    while i < len(stream):
        if replies is not None and stream[i:i + 2] == b"\x3c\xc3":
            body = stream[i:i + 20]
            assert len(body) == 20 and body[2] == 1, "truncated reply"
            assert struct.unpack_from("<H", body, 18)[0] == crc_ccitt_false(body[2:18])
            command, token, status = body[3:6]
            rate_mhz, seq = struct.unpack_from("<II", body, 10)
            replies.append({"after": len(frames), "command": command, "token": token,
                            "status": status, "settings": body[6:10], "rate_mhz": rate_mhz,
                            "seq": seq})
            i += 20
            continue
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
    for frame, m in zip(frames, history):
        s = settings_of(frame)
        assert m.settings == s  # the settings the frame names are those the chip measured with
        tol = 0.5 * s.lsb + 5 * s.noise_sd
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
    assert f"reference 0x{ref.address:02X}" in run.printed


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
    assert stalled and len(frames) == 40
    seq = np.array([f["seq"] for f in frames])
    t = np.array([f["t_us"] for f in frames])
    periods = np.diff(t)
    conv_us = conversion_time_ms(4, 0) * 1e3
    assert np.all(periods >= conv_us)  # never two conversions closer than one takes
    k = int(np.argmax(periods > 10000))  # the start the stall delayed is frame k + 1
    assert periods[k] == pytest.approx(10000 + stall * 1e6, abs=1.0)
    assert np.all(periods[:k] == 10000)
    if stall < 0.01:  # late by less than a period: the next start is back on the first grid
        assert np.all((t[k + 2:] - t[0]) % 10000 == 0)
        assert np.all(np.diff(seq) == 1)
    else:  # late by more: one conversion at once, then a new grid from it, nothing missed re-run;
        # the ticks it skipped leave a gap in seq (the host counts them as dropped)
        assert conv_us <= periods[k + 1] < 10000 and np.all(periods[k + 2:] == 10000)
        gaps = np.diff(seq)  # frame k + 1 went out late; frame k + 2 found the ticks it missed
        missed = (t[k + 2] - (t[k] + 2 * 10000)) // 10000
        assert missed >= 2 and gaps[k + 1] == 1 + missed and np.all(np.delete(gaps, k + 1) == 1)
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


# --- commands from the host (docs/protocol.md "Commands") ---------------------------------
def set_settings(token, gain=7, res=(0, 0, 0), osr=0, dig_filt=4, osr2=0, hallconf=0xC,
                 rate_mhz=100_000, crc=None, version=1, command=1):
    """A SET-SETTINGS command built from docs/protocol.md."""
    rx, ry, rz = res
    body = bytes([version, command, token, gain, rx | ry << 2 | rz << 4,
                  osr | dig_filt << 2 | osr2 << 5, hallconf]) + struct.pack("<I", rate_mhz)
    return b"\xc3\x3c" + body + struct.pack("<H", crc_ccitt_false(body) if crc is None else crc)


def conf(chip):
    f = decode_conf(chip.registers)
    return f["gain_sel"], f["res_xyz"], f["osr"], f["dig_filt"], f["osr2"], f["hallconf"]


def test_host_encoder_writes_the_documented_command():
    from magsticker.sensors.protocol import encode_set_settings

    s = MLX90393Settings(oversampling=1, digital_filter=4, rate_hz=100.0)
    assert encode_set_settings(s, token=9) == set_settings(9, osr=1)
    assert encode_set_settings(s, 3, osr2=2, back_to_back=True) == set_settings(3, osr=1, osr2=2, rate_mhz=0)


def test_set_settings_switches_the_chip_the_frames_and_the_rate(tmp_path):
    """DIG_FILT 4 OSR 1 at 100 Hz for a still hover, then DIG_FILT 2 OSR 0 at 200 Hz, then
    back to the defaults: after each reply the chip's registers, the frames' settings and
    their period are the new ones, and every frame carries the conversion it describes."""
    clock, buses, (tip, ref) = world(reference="same")
    host = [(1.2, set_settings(1, osr=1)),
            (1.5, set_settings(2, dig_filt=2, rate_mhz=200_000)),
            (1.8, set_settings(3))]
    run = run_firmware(tmp_path, sim_time(clock, budget=2.1), clock, buses,
                       config={"reference_address": 13}, host=host)
    replies = []
    frames = decode(run.data, replies)
    assert [f["seq"] for f in frames] == list(range(len(frames)))  # no frame lost or repeated
    assert [(r["token"], r["status"]) for r in replies] == [(1, 0), (2, 0), (3, 0)]
    assert [r["rate_mhz"] for r in replies] == [100_000, 200_000, 100_000]
    wanted = [(7, (0, 0, 0), 0, 4, 0, 0xC), (7, (0, 0, 0), 1, 4, 0, 0xC),
              (7, (0, 0, 0), 0, 2, 0, 0xC), (7, (0, 0, 0), 0, 4, 0, 0xC)]
    bounds = [0] + [r["after"] for r in replies] + [len(frames)]
    t = np.array([f["t_us"] for f in frames])
    for k, (a, b) in enumerate(zip(bounds, bounds[1:])):
        seg = frames[a:b]
        fs = seg[0]["settings"]
        assert (fs["gain_sel"], fs["res"], fs["osr"], fs["dig_filt"], fs["osr2"], fs["hallconf"]) == wanted[k]
        assert all(f["settings"] == fs for f in seg)
        period = 5000 if k == 2 else 10000
        assert set(np.diff(t[a:b])) == {period}, k  # the rate follows the command
        if k:
            reply = replies[k - 1]
            assert reply["seq"] == seg[0]["seq"]  # the first frame with the new settings
            assert reply["settings"] == bytes([fs["gain_sel"], 0, fs["osr"] | fs["dig_filt"] << 2, 0xC])
            # the new schedule starts once both chips are written (reset + registers, under
            # 10 ms each), not on the old grid
            assert conversion_time_ms(*wanted[k - 1][3:1:-1]) * 1e3 < t[a] - t[a - 1] < 25000
        # the chips measured each segment's frames with the segment's settings
        for chip in (tip, ref):
            assert {m.settings.oversampling for m in list(chip.history)[a:b]} == {wanted[k][2]}
            assert {m.settings.digital_filter for m in list(chip.history)[a:b]} == {wanted[k][3]}
    # applied at the first boundary after it arrived: within a period plus writing both chips
    assert 1.2 <= tip.history[bounds[1]].t_start < 1.2 + 0.025
    assert conf(tip) == conf(ref) == wanted[3]
    assert len(frames[bounds[2]:bounds[3]]) >= 55  # 0.3 s at 200 Hz
    check_against_truth(frames, tip, 0)
    check_against_truth(frames, ref, 1)
    # never a blocking read: only what had arrived, at most 64 bytes a measurement
    assert all(len(data) <= 64 for _t, data in run.channel.reads)


def test_hover_settings_stay_at_100_hz_and_are_quieter(tmp_path):
    """DIG_FILT 4 OSR 1 converts in 7.6 ms, still inside a 10 ms period; the chip's noise
    halves as the number of averaged conversions doubles (seen in the emulator's truth)."""
    clock, buses, (tip,) = world(transfer=False)
    run = run_firmware(tmp_path, sim_time(clock, budget=4.0), clock, buses,
                       config={}, host=[(2.0, set_settings(1, osr=1))])
    replies = []
    frames = decode(run.data, replies)
    k = replies[0]["after"]
    s_old, s_new = settings_of(frames[0]), settings_of(frames[k])
    assert conversion_time_ms(4, 1) == pytest.approx(7.6, abs=0.01)
    assert set(np.diff([f["t_us"] for f in frames[k:]])) == {10000}
    err = [np.array([field_of(f["sensors"][0], s) - m.field for f, m in zip(fr, hist)])
           for fr, hist, s in ((frames[:k], list(tip.history)[:k], s_old),
                               (frames[k:], list(tip.history)[k:], s_new))]
    sd_old, sd_new = err[0].std(0), err[1].std(0)
    assert np.all(sd_new < 0.85 * sd_old), (sd_old, sd_new)


@pytest.mark.parametrize("payload, status", [
    (set_settings(5, crc=0x1234), 1),                      # damaged on the line
    (set_settings(5, version=2), 2),                       # a later command version
    (set_settings(5, command=7), 2),                       # an unknown command
    (set_settings(5, gain=9), 3),                          # GAIN_SEL out of range
    (set_settings(5, hallconf=0x0), 3),                    # HALLCONF other than 0xC
    (set_settings(5, res=(0, 0, 0), osr=0, dig_filt=4, osr2=0)[:6] + b"\xc0"
     + set_settings(5)[7:13] + b"\0\0", 1),               # reserved bits, CRC not updated
    (set_settings(5, dig_filt=1, osr=0), 4),               # forbidden at HALLCONF 0xC
    (set_settings(5, rate_mhz=300_000), 5),                # faster than DIG_FILT 4 allows
    (set_settings(5, dig_filt=7, osr=3, rate_mhz=10_000), 5),  # 200 ms conversion at 10 Hz
])
def test_a_refused_command_is_answered_and_changes_nothing(tmp_path, payload, status):
    clock, buses, (tip,) = world()
    run = run_firmware(tmp_path, sim_time(clock, budget=1.5), clock, buses, config=None,
                       host=[(1.2, payload)])
    replies = []
    frames = decode(run.data, replies)
    assert [(r["token"], r["status"]) for r in replies] == [(5, status)]
    assert replies[0]["settings"] == bytes([7, 0, 4 << 2, 0xC]) and replies[0]["rate_mhz"] == 100_000
    assert len(frames) == 50 and set(np.diff([f["t_us"] for f in frames])) == {10000}
    assert all(f["settings"] == frames[0]["settings"] for f in frames)
    assert conf(tip) == (7, (0, 0, 0), 0, 4, 0, 0xC)
    check_against_truth(frames, tip, 0)


def test_reserved_bits_with_a_good_crc_are_refused(tmp_path):
    clock, buses, (tip,) = world()
    bad = bytearray(set_settings(6))
    bad[6] |= 0x40  # a RES bit pair beyond z
    body = bytes(bad[2:13])
    bad[13:15] = struct.pack("<H", crc_ccitt_false(body))
    run = run_firmware(tmp_path, sim_time(clock, budget=1.3), clock, buses, config=None,
                       host=[(1.1, bytes(bad))])
    replies = []
    decode(run.data, replies)
    assert [(r["token"], r["status"]) for r in replies] == [(6, 3)]
    assert conf(tip) == (7, (0, 0, 0), 0, 4, 0, 0xC)


def test_garbage_and_split_commands_from_the_host(tmp_path):
    """Line noise changes nothing and is not answered, except a stray marker with version 1,
    which reads as a damaged command (answered: bad CRC, nothing changed); a command that
    arrives in pieces over several measurements is applied once it is complete."""
    clock, buses, (tip,) = world()
    rng = np.random.default_rng(3)
    # at most 64 bytes are read per measurement, so 600 bytes of noise are gone by 1.25 s
    noise = rng.integers(0, 256, 600, dtype=np.uint8).tobytes().replace(b"\xc3\x3c", b"\xc3\x00")
    cmd = set_settings(8, osr=1)
    host = [(1.05, noise[:200]), (1.1, b"\xc3\x3c\x01"), (1.15, noise[200:] + b"\xc3"),
            (1.3, cmd[:4]), (1.32, cmd[4:11]), (1.35, cmd[11:])]
    run = run_firmware(tmp_path, sim_time(clock, budget=1.6), clock, buses, config=None, host=host)
    replies = []
    frames = decode(run.data, replies)
    assert [r["status"] for r in replies] == [1, 0] and replies[1]["token"] == 8
    assert all(f["settings"]["osr"] == 0 for f in frames[:replies[1]["after"]])
    k = replies[1]["after"]
    assert 1.35 <= tip.history[k].t_start < 1.35 + 0.02  # a period + writing the chip
    assert all(f["settings"]["osr"] == 0 for f in frames[:k]) and frames[k]["settings"]["osr"] == 1
    assert set(np.diff([f["t_us"] for f in frames[:k]])) == {10000}  # the noise never delayed it
    assert conf(tip)[2:4] == (1, 4)


def test_text_format_reads_no_commands(tmp_path):
    clock, buses, (tip,) = world()
    run = run_firmware(tmp_path, sim_time(clock), clock, buses,
                       config={"format": "text", "max_frames": 30}, host=[(1.05, set_settings(1, osr=1))])
    assert run.channel.reads == [] and len(run.data.decode().splitlines()) == 30
    assert conf(tip)[2] == 0


def test_host_decoder_counts_replies_not_garbage(tmp_path):
    """The host's FrameDecoder takes the new firmware's stream with replies in it: every
    frame, the replies in stream order, no garbage or corruption; ``feed`` (what older
    callers use) still returns every frame."""
    from magsticker.sensors.protocol import Frame, FrameDecoder, Reply

    clock, buses, _ = world()
    run = run_firmware(tmp_path, sim_time(clock, budget=1.5), clock, buses, config=None,
                       host=[(1.1, set_settings(1, osr=1)), (1.3, set_settings(2, dig_filt=1))])
    expected = []
    frames = decode(run.data, expected)
    dec, items = FrameDecoder(), []
    for i in range(0, len(run.data), 7):
        items += dec.feed_all(run.data[i:i + 7])
    st = dec.stats
    assert (st.frames, st.replies, st.garbage_bytes, st.corrupt, st.dropped) == (len(frames), 2, 0, 0, 0)
    kinds = [type(x) for x in items]
    assert [i for i, k in enumerate(kinds) if k is Reply] == [r["after"] + j for j, r in enumerate(expected)]
    replies = [x for x in items if type(x) is Reply]
    assert [(r.token, r.status, r.applied) for r in replies] == [(1, 0, True), (2, 4, False)]
    assert replies[0].seq == frames[expected[0]["after"]]["seq"]
    assert replies[0].settings_raw == items[kinds.index(Reply) + 1].settings_raw
    old = FrameDecoder()
    assert [f.seq for f in old.feed(run.data)] == [f["seq"] for f in frames]
    assert all(type(f) is Frame for f in old.feed(b"")) and len(old.replies) == 2
    assert old.stats.garbage_bytes == 0


def test_a_chip_refusing_the_new_registers_gets_the_old_ones_back(tmp_path):
    """The fingertip takes the new settings, the reference then fails to answer once: the
    reply says so (status 6) and both chips, and the frames, keep the old settings."""
    clock, buses, (tip, ref) = world(reference="same")
    real_write, failed = ref.write, []

    def flaky_write(data):
        if clock.now() > 1.2 and not failed and data[0] == 0x60:  # the first register write
            failed.append(clock.now())
            raise OSError(5, "I2C NACK")
        real_write(data)

    ref.write = flaky_write
    run = run_firmware(tmp_path, sim_time(clock, budget=1.6), clock, buses,
                       config={"reference_address": 13}, host=[(1.2, set_settings(4, osr=1))])
    replies = []
    frames = decode(run.data, replies)
    assert failed and [(r["token"], r["status"]) for r in replies] == [(4, 6)]
    assert replies[0]["settings"] == bytes([7, 0, 4 << 2, 0xC])
    assert conf(tip) == conf(ref) == (7, (0, 0, 0), 0, 4, 0, 0xC)
    assert all(f["settings"]["osr"] == 0 for f in frames) and len(frames) >= 55
    # restoring the old registers took more than a tick: the ticks it missed are skipped,
    # their seq numbers with them (the host counts them), right after the reply
    seq = np.array([f["seq"] for f in frames])
    gaps = np.diff(seq)
    assert seq[0] == 0 and np.all(gaps >= 1)
    assert np.all(gaps[seq[:-1] != replies[0]["seq"] - 1] == 1)
    check_against_truth(frames, tip, 0)
    check_against_truth(frames, ref, 1)


def test_commands_work_on_the_console_port_without_boot_py(tmp_path):
    """Without the data port the frames (and so the replies) share the console port; the
    firmware reads its commands there."""
    clock, buses, (tip,) = world()
    run = run_firmware(tmp_path, sim_time(clock, budget=1.4), clock, buses, config=None,
                       data_channel=False, host=[(1.2, set_settings(2, osr=1))])
    replies = []
    frames = decode(run.console, replies)
    assert [(r["token"], r["status"]) for r in replies] == [(2, 0)] and run.printed == ""
    assert frames[-1]["settings"]["osr"] == 1 and conf(tip)[2] == 1
