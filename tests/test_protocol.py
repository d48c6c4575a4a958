"""The wire protocol on bytes: frames, the stream decoder, text lines, fuzzing."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from benchmarks import serial as serial_bench
from magsticker.errors import ConfigError
from magsticker.sensors import protocol
from magsticker.sensors.mlx90393 import MLX90393Settings
from magsticker.sensors.protocol import (
    STATUS_ERROR,
    FrameDecoder,
    FrameError,
    Reading,
    TextLineDecoder,
    decode_frame,
    decode_settings,
    encode_frame,
    encode_settings,
    frame_to_sample,
    sample_readings,
)

PAPER = MLX90393Settings()  # GAIN_SEL 7, RES 0, OSR 0, DIG_FILT 4, HALLCONF 0xC


def make_frames(n, n_sensors=1, seq0=0, t0=0, dt_us=10_000, seed=0, s=PAPER):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        readings = [Reading(0, int(rng.integers(40000, 50000)), *map(int, rng.integers(0, 65536, 3)))
                    for _ in range(n_sensors)]
        out.append(encode_frame(seq0 + k, t0 + k * dt_us, s, readings))
    return out


def test_crc_is_ccitt_false():
    assert protocol.crc16(b"123456789") == 0x29B1  # the catalogue check value


def test_frame_layout_matches_docs():
    f = encode_frame(0x01020304, 0x0A0B0C0D, PAPER, [Reading(0x03, 0xB4A4, 0x0001, 0xFFFF, 0x8000)])
    assert len(f) == 27
    assert f[:2] == b"\xa5\x5a" and f[2] == 1 and f[3] == 1
    assert f[4:8] == bytes([4, 3, 2, 1]) and f[8:12] == bytes([0x0D, 0x0C, 0x0B, 0x0A])
    # gain 7, res 0, osr 0 | df 4 << 2, hallconf 0xC
    assert f[12:16] == bytes([7, 0, 0x10, 0x0C])
    assert f[16:25] == bytes([0x03, 0xA4, 0xB4, 0x01, 0x00, 0xFF, 0xFF, 0x00, 0x80])
    assert int.from_bytes(f[25:27], "little") == protocol.crc16(f[2:25])
    two = encode_frame(1, 2, PAPER, [Reading(0, 1, 2, 3, 4), Reading(0, 5, 6, 7, 8)])
    assert len(two) == 36


def test_encode_decode_roundtrip_and_wrap():
    readings = (Reading(1, 2, 3, 4, 5), Reading(6, 7, 8, 9, 10))
    f = decode_frame(encode_frame(2**32 + 5, 2**32 + 7, PAPER, readings))
    assert (f.seq, f.device_time_us, f.readings) == (5, 7, readings)
    assert f.settings == PAPER.__class__(rate_hz=f.settings.rate_hz)
    assert f.n_sensors == 2


def test_settings_bytes_roundtrip():
    s = MLX90393Settings(gain_sel=3, resolution=(1, 2, 3), oversampling=2, digital_filter=7, rate_hz=5)
    back = decode_settings(encode_settings(s))
    assert (back.gain_sel, back.res_xyz, back.oversampling, back.digital_filter) == (3, (1, 2, 3), 2, 7)
    with pytest.raises(ConfigError, match="HALLCONF"):
        decode_settings(bytes([7, 0, 0x10, 0x00]))
    with pytest.raises(ConfigError, match="DIG_FILT=0 with OSR=0"):
        decode_settings(bytes([7, 0, 0x00, 0x0C]))


@pytest.mark.parametrize("mutate, message", [
    (lambda f: f[:-1], "must be 27 bytes"),
    (lambda f: b"\x00\x00" + f[2:], "starting 0000"),
    (lambda f: f[:2] + b"\x02" + f[3:], "version 2"),
    (lambda f: f[:3] + b"\x03" + f[4:], "3 sensors"),
    (lambda f: f[:20] + bytes([f[20] ^ 0x04]) + f[21:], "CRC"),
])
def test_decode_frame_refuses_bad_frames(mutate, message):
    good = make_frames(1)[0]
    with pytest.raises(FrameError, match=message):
        decode_frame(mutate(good))


def test_stream_split_anywhere():
    frames = make_frames(20, n_sensors=2)
    stream = b"".join(frames)
    for chunk in (1, 2, 7, 35, 36, 37, 1000):
        dec = FrameDecoder()
        got = []
        for i in range(0, len(stream), chunk):
            got += dec.feed(stream[i:i + chunk])
        assert [f.seq for f in got] == list(range(20))
        assert dec.stats.garbage_bytes == 0 and dec.stats.corrupt == 0 and dec.stats.dropped == 0


def test_garbage_between_frames_is_skipped_and_counted():
    frames = make_frames(5)
    junk = [b"", b"hello\n", b"\xa5", b"\xa5\x5a\x01", b"\x5a\xa5\x5a\xa5"]
    stream = b"".join(j + f for j, f in zip(junk, frames)) + b"tail"
    dec = FrameDecoder()
    got = dec.feed(stream)
    got += dec.flush()
    assert [f.seq for f in got] == list(range(5))
    assert dec.stats.garbage_bytes == sum(map(len, junk)) + 4
    assert dec.stats.dropped == 0


def test_flipped_bit_drops_exactly_that_frame():
    frames = make_frames(10)
    bad = bytearray(frames[4])
    bad[17] ^= 0x20
    frames[4] = bytes(bad)
    dec = FrameDecoder()
    got = dec.feed(b"".join(frames))
    assert [f.seq for f in got] == [0, 1, 2, 3, 5, 6, 7, 8, 9]
    assert dec.stats.corrupt >= 1 and dec.stats.dropped == 1
    assert dec.stats.garbage_bytes == 27


def test_truncated_frame_then_good_frames():
    frames = make_frames(6)
    stream = b"".join(frames[:2]) + frames[2][:13] + b"".join(frames[3:])
    dec = FrameDecoder()
    got = dec.feed(stream)
    assert [f.seq for f in got] == [0, 1, 3, 4, 5]
    assert dec.stats.dropped == 1 and dec.stats.garbage_bytes == 13


def test_valid_crc_but_forbidden_settings_is_corrupt():
    bad = encode_frame(1, 0, bytes([7, 0, 0x10, 0x00]), [Reading(0, 0, 0, 0, 0)])
    dec = FrameDecoder()
    assert dec.feed(bad) == []
    assert dec.stats.corrupt == 1 and dec.stats.garbage_bytes == 27


def test_seq_and_time_unwrap_across_u32():
    frames = make_frames(6, seq0=2**32 - 3, t0=2**32 - 25_000)
    dec = FrameDecoder()
    got = dec.feed(b"".join(frames))
    assert [f.seq for f in got] == [2**32 - 3 + k for k in range(6)]
    assert [f.device_time_us for f in got] == [2**32 - 25_000 + 10_000 * k for k in range(6)]
    assert dec.stats.dropped == 0 and dec.stats.out_of_order == 0


def test_gaps_duplicates_and_restarts_are_counted():
    f = {s: make_frames(1, seq0=s)[0] for s in (10, 11, 14, 12, 14, 3)}
    dec = FrameDecoder()
    got = dec.feed(b"".join(f[s] for s in (10, 11, 14, 12, 14)))
    assert [x.seq for x in got] == [10, 11, 14, 12, 14]
    assert dec.stats.dropped == 2 and dec.stats.out_of_order == 2
    dec2 = FrameDecoder()
    dec2.feed(make_frames(1, seq0=5000)[0])
    after = dec2.feed(f[3])  # jump back 4997: a device restart, not reordering
    assert dec2.stats.restarts == 1 and after[0].seq == 5001


def test_frame_to_sample_converts_once_with_frame_settings():
    s = MLX90393Settings(gain_sel=5, resolution=2, oversampling=0, digital_filter=4, rate_hz=100)
    field = np.array([100e-6, -250e-6, 1.5e-3])
    ref = np.array([20e-6, 30e-6, -45e-6])
    readings = sample_readings(field, 31.0, s, reference=ref, ref_temperature=24.0)
    frame = decode_frame(encode_frame(7, 123_456, s, readings))
    smp = frame_to_sample(frame, host_time=5.0)
    assert smp.t == 5.0 and smp.seq == 7 and smp.device_time == pytest.approx(0.123456)
    np.testing.assert_allclose(smp.field, field, atol=s.lsb.max() / 2 + 1e-12)
    np.testing.assert_allclose(smp.reference, ref, atol=s.lsb.max() / 2 + 1e-12)
    assert smp.temperature == pytest.approx(31.0, abs=0.02)
    assert not smp.saturated


def test_saturation_from_range_end_and_status_error():
    big = np.array([0.0, 0.0, 0.05])  # 50 mT: far beyond GAIN_SEL 7 RES 0
    r = sample_readings(big, 25.0, PAPER)
    assert r[0].status & STATUS_ERROR
    assert frame_to_sample(decode_frame(encode_frame(0, 0, PAPER, r)), 0.0).saturated
    quiet = sample_readings(np.zeros(3), 25.0, PAPER, status=STATUS_ERROR)
    assert frame_to_sample(decode_frame(encode_frame(0, 0, PAPER, quiet)), 0.0).saturated
    ok = sample_readings(np.array([1e-4, 0, 0]), 25.0, PAPER)
    assert not frame_to_sample(decode_frame(encode_frame(0, 0, PAPER, ok)), 0.0).saturated


# ---------------------------------------------------------------- text lines

def test_text_one_and_two_sensors():
    dec = TextLineDecoder()
    recs = dec.feed(b"1.5 -2.25 40.0 27.5\r\n-10 20 30 26 100.0 200.0 -300.0 28.0\n")
    assert len(recs) == 2
    np.testing.assert_allclose(recs[0].field, [1.5e-6, -2.25e-6, 40e-6])
    assert recs[0].temperature == 27.5 and recs[0].reference is None
    np.testing.assert_allclose(recs[1].reference, [-10e-6, 20e-6, 30e-6])
    np.testing.assert_allclose(recs[1].field, [100e-6, 200e-6, -300e-6])
    assert (recs[1].reference_temperature, recs[1].temperature) == (26.0, 28.0)


def test_text_partial_lines_and_garbage():
    dec = TextLineDecoder(n_sensors=1)
    assert dec.feed(b"1 2 3 2") == []
    got = dec.feed(b"5\nnot numbers here ok\n1 2\n(4.0, 5.0, 6.0, 25.0)\nnan 1 2 3\n")
    assert [r.temperature for r in got] == [25.0, 25.0]
    np.testing.assert_allclose(got[1].field, [4e-6, 5e-6, 6e-6])
    assert dec.stats.garbage_lines == 3 and dec.stats.lines == 2
    assert dec.feed(b"x" * 300) == [] and dec.stats.garbage_lines == 4
    assert dec.feed(b"1 2 3 4 5 6 7 8\n") == []  # two-sensor line refused in one-sensor mode


def test_text_saturation_flag():
    dec = TextLineDecoder()
    limit = PAPER.field_range * 1e6
    (rec,) = dec.feed(f"0 0 {limit[2]:.3f} 25\n".encode())
    assert dec.is_saturated(rec)
    (rec,) = dec.feed(b"50 -20 40 25\n")
    assert not dec.is_saturated(rec)


# ---------------------------------------------------------------- fuzz

FUZZ_FRAMES = serial_bench.fuzz_frames()


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(serial_bench.mutation_strategy(len(FUZZ_FRAMES)))
def test_fuzz_decoder_never_delivers_corrupt_frames(m):
    serial_bench.check_decoder(FUZZ_FRAMES, *m)


class ForgetfulDecoder(FrameDecoder):
    """A broken decoder for the test below: silently loses every 5th good frame."""

    def _unwrap(self, f):
        out = super()._unwrap(f)
        return out._replace(seq=-1) if out.seq % 5 == 4 else out


def test_fuzz_check_itself_catches_a_broken_decoder():
    """The fuzz property can fail: it rejects a decoder that alters frames."""
    ops = [("flip", 3, 5, b"x", 1)]
    stream, intact = serial_bench.mutate_stream(FUZZ_FRAMES, ops)
    assert 3 not in intact and len(intact) == len(FUZZ_FRAMES) - 1
    assert len(stream) == sum(map(len, FUZZ_FRAMES))
    serial_bench.check_decoder(FUZZ_FRAMES, ops, 7)
    with pytest.raises(AssertionError, match="corrupt frame delivered as good"):
        serial_bench.check_decoder(FUZZ_FRAMES, ops, 7, decoder_cls=ForgetfulDecoder)


# ---------------------------------------------------------------- commands and replies

def test_set_settings_command_layout_matches_docs():
    s = MLX90393Settings(gain_sel=5, resolution=(1, 2, 3), oversampling=1, digital_filter=4, rate_hz=50.0)
    cmd = protocol.encode_set_settings(s, token=0x2A, osr2=1)
    assert len(cmd) == protocol.COMMAND_SIZE == 15 and cmd[:2] == b"\xc3\x3c"
    assert cmd[2:5] == bytes([1, 1, 0x2A])
    assert cmd[5:9] == bytes([5, 1 | 2 << 2 | 3 << 4, 1 | 4 << 2 | 1 << 5, 0xC]) == encode_settings(s, osr2=1)
    assert int.from_bytes(cmd[9:13], "little") == 50_000  # mHz
    assert int.from_bytes(cmd[13:15], "little") == protocol.crc16(cmd[2:13])
    assert protocol.encode_set_settings(s, 1, back_to_back=True)[9:13] == b"\0\0\0\0"
    with pytest.raises(ConfigError, match="token must be 0..255"):
        protocol.encode_set_settings(s, 256)


def test_command_decoder_finds_commands_in_noise_split_anywhere():
    s = MLX90393Settings(oversampling=1)
    a, b = protocol.encode_set_settings(s, 1), protocol.encode_set_settings(PAPER, 2)
    stream = b"noise\xc3" + a + b"\x00\xc3\xc3" + b
    dec, got = protocol.CommandDecoder(), []
    for byte in stream:  # one byte at a time
        got += dec.feed(bytes([byte]))
    assert [(c.token, c.status, c.settings_raw, c.rate_mhz) for c in got] == [
        (1, protocol.APPLIED, encode_settings(s), 100_000), (2, protocol.APPLIED, encode_settings(PAPER), 100_000)]
    assert dec.garbage_bytes == len(stream) - 30


def test_command_decoder_reports_what_it_must_refuse():
    good = protocol.encode_set_settings(PAPER, 7)
    damaged = good[:6] + bytes([good[6] ^ 1]) + good[7:]
    later = b"\xc3\x3c\x02\x01\x09" + bytes(10)
    body = bytes([1, 0x55, 3]) + bytes(8)
    unknown = b"\xc3\x3c" + body + protocol.crc16(body).to_bytes(2, "little")
    got = protocol.CommandDecoder().feed(damaged + later + unknown + good)
    assert [(c.token, c.status) for c in got] == [
        (7, protocol.BAD_CRC), (9, protocol.BAD_COMMAND), (3, protocol.BAD_COMMAND), (7, protocol.APPLIED)]


def test_reply_roundtrip_and_rate():
    raw = encode_settings(MLX90393Settings(oversampling=1))
    r = protocol.decode_reply(protocol.encode_reply(1, 9, protocol.APPLIED, raw, 100_000, 2**32 + 5))
    assert (r.command, r.token, r.status, r.settings_raw, r.rate_mhz, r.seq) == (1, 9, 0, raw, 100_000, 5)
    assert r.applied and r.reason == "applied" and r.rate_hz == 100.0
    back = protocol.decode_reply(protocol.encode_reply(1, 9, protocol.BAD_RATE, raw, 0, 0))
    assert not back.applied and "faster" in back.reason
    assert back.rate_hz == pytest.approx(1e3 / 7.605, rel=1e-3)  # back to back: 1 / conversion
    bad = bytearray(protocol.encode_reply(1, 9, 0, raw, 0, 0))
    bad[8] ^= 4
    with pytest.raises(FrameError, match="CRC"):
        protocol.decode_reply(bytes(bad))


def test_decoder_returns_replies_in_order_and_counts_them_not_as_garbage():
    frames = make_frames(6)
    reply = protocol.encode_reply(1, 4, protocol.APPLIED, encode_settings(PAPER), 100_000, 3)
    stream = b"".join(frames[:3]) + reply + b"".join(frames[3:]) + reply
    for chunk in (1, 5, 27, len(stream)):
        dec, items = FrameDecoder(), []
        for i in range(0, len(stream), chunk):
            items += dec.feed_all(stream[i:i + chunk])
        kinds = [type(x).__name__ for x in items]
        assert kinds == ["Frame"] * 3 + ["Reply"] + ["Frame"] * 3 + ["Reply"], chunk
        st = dec.stats
        assert (st.frames, st.replies, st.garbage_bytes, st.corrupt, st.dropped) == (6, 2, 0, 0, 0)
    dec = FrameDecoder()  # feed(): frames only, the replies kept aside
    assert [f.seq for f in dec.feed(stream)] == list(range(6))
    assert [r.seq for r in dec.replies] == [3, 3] and dec.stats.garbage_bytes == 0


def test_a_damaged_reply_or_a_stray_reply_marker_is_garbage_not_corruption():
    frames = make_frames(4)
    reply = bytearray(protocol.encode_reply(1, 4, 0, encode_settings(PAPER), 100_000, 2))
    reply[7] ^= 0x10
    stray = b"\x3c\xc3\x01xyz"
    stream = frames[0] + bytes(reply) + frames[1] + stray + frames[2] + b"\x3c" + frames[3] + b"\x3c"
    dec = FrameDecoder()
    got = dec.feed(stream) + dec.flush()
    assert [f.seq for f in got] == [0, 1, 2, 3]
    st = dec.stats
    assert (st.replies, st.corrupt, st.dropped) == (0, 0, 0)
    assert st.garbage_bytes == len(stream) - 4 * 27
