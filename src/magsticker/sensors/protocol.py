"""The wire protocol between the firmware and the host, as pure functions on bytes.

Binary frames, version 1 (docs/protocol.md), little-endian::

    A5 5A | version u8 | n_sensors u8 | seq u32 | device_time_us u32 | settings 4 bytes
          | n x (status u8, t u16, x u16, y u16, z u16) | CRC-16/CCITT-FALSE u16

The CRC covers everything after the sync marker. Sensor 0 is the fingertip chip, sensor 1
(if present) the reference chip. The 16-bit words are the chip's own; counts become tesla
here, once, through the chip model (:mod:`magsticker.sensors.mlx90393`).

Host -> device commands (docs/protocol.md "Commands"): SET-SETTINGS (``C3 3C``, 15
bytes) switches the chip's settings and rate while it streams; the device answers with a
REPLY (``3C C3``, 20 bytes) between two frames, which :class:`FrameDecoder` returns in
stream order with the frames (:meth:`FrameDecoder.feed_all`).

Also the authors' original text format (:class:`TextLineDecoder`): ASCII lines of
space-separated floats, ``x y z t`` (fingertip only) or ``rx ry rz rt x y z t``
(reference first, then fingertip), fields in uT as the Adafruit driver's ``magnetic``
property returns them, temperatures in degC.

Nothing here does I/O: the decoders are fed bytes and return what they found, so every
case (split frames, flipped bits, garbage, truncation) is tested on bytes.
"""

from __future__ import annotations

import binascii
import collections
import struct
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from ..errors import ConfigError
from . import mlx90393
from .base import Sample
from .mlx90393 import MLX90393Settings

SYNC = b"\xa5\x5a"
VERSION = 1
MAX_SENSORS = 2
_VERSION_BYTE = bytes((VERSION,))
HEADER_SIZE = 16  #: bytes before the per-sensor readings
READING_SIZE = 9  #: bytes per sensor reading
CRC_SIZE = 2
STATUS_ERROR = 0x10  #: the ERROR bit of the MLX90393 status byte (BURST WOC SM ERROR SED RS D1 D0)

CMD_SYNC = b"\xc3\x3c"  #: host -> device command marker
REPLY_SYNC = b"\x3c\xc3"  #: device -> host reply marker
CMD_VERSION = 1
CMD_SET_SETTINGS = 0x01
COMMAND_SIZE = 15  #: bytes in a v1 command
REPLY_SIZE = 20  #: bytes in a v1 reply
#: reply status codes (docs/protocol.md "Commands")
APPLIED, BAD_CRC, BAD_COMMAND, BAD_SETTINGS, BAD_FILTER, BAD_RATE, CHIP_FAILED = range(7)
REPLY_STATUS = {
    APPLIED: "applied",
    BAD_CRC: "the command arrived damaged (its CRC did not match)",
    BAD_COMMAND: "the device does not know this command or command version",
    BAD_SETTINGS: "a settings value is out of range for the firmware (GAIN_SEL, RES, HALLCONF, rate)",
    BAD_FILTER: "DIG_FILT 0/1 with OSR 0/1 is forbidden at HALLCONF 0xC (datasheet)",
    BAD_RATE: "the rate is faster than one conversion (+ the firmware's 1 ms) allows with these filters",
    CHIP_FAILED: "a chip refused the new registers; the device wrote the old settings back",
}

_U32 = 1 << 32
_HALF_U32 = 1 << 31
#: a backward jump of the sequence number larger than this is a device restart, not reordering
RESTART_JUMP = 1024

_HEAD = struct.Struct("<BBII4s")  # from offset 2: version, n_sensors, seq, device_time_us, settings
_READING = struct.Struct("<BHHHH")
_CRC = struct.Struct("<H")
_COMMAND = struct.Struct("<BBB4sI")  # from offset 2: version, command, token, settings, rate_mhz
_REPLY = struct.Struct("<BBBB4sII")  # from offset 2: version, command, token, status, settings, rate, seq
_BODY = {n: struct.Struct("<BBII4s" + "BHHHH" * n) for n in range(1, MAX_SENSORS + 1)}


def frame_length(n_sensors: int) -> int:
    """Bytes in a frame carrying ``n_sensors`` readings (27 for one, 36 for two)."""
    return HEADER_SIZE + READING_SIZE * n_sensors + CRC_SIZE


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no xorout)."""
    return binascii.crc_hqx(data, 0xFFFF)


class Reading(NamedTuple):
    """One chip's words as it sent them: status byte and raw 16-bit t, x, y, z words."""

    status: int
    t: int
    x: int
    y: int
    z: int


class Frame(NamedTuple):
    """A decoded frame.

    Attributes:
        seq: sequence number; as on the wire from :func:`decode_frame`, unwrapped
            (monotonic across u32 wraps) from :class:`FrameDecoder`.
        device_time_us: device clock at the measurement's start, us (unwrapped likewise).
        settings_raw: the 4 settings bytes as sent.
        readings: fingertip first, then the reference if present.
    """

    seq: int
    device_time_us: int
    settings_raw: bytes
    readings: tuple

    @property
    def settings(self) -> MLX90393Settings:
        return decode_settings(self.settings_raw)

    @property
    def n_sensors(self) -> int:
        return len(self.readings)


# ---------------------------------------------------------------- settings bytes

def encode_settings(s: MLX90393Settings, osr2: int = 0) -> bytes:
    """The frame's 4 settings bytes for chip settings ``s`` (OSR2 is not in the model)."""
    rx, ry, rz = s.res_xyz
    return bytes([s.gain_sel, rx | ry << 2 | rz << 4,
                  s.oversampling | s.digital_filter << 2 | (osr2 & 3) << 5, s.hallconf])


@lru_cache(maxsize=64)
def decode_settings(raw: bytes) -> MLX90393Settings:
    """Chip settings from the 4 settings bytes; :class:`ConfigError` if the chip forbids them.

    The rate in the returned settings is the fastest the chip allows (the frame does not
    carry the host's rate); OSR2 (temperature oversampling) is not modelled and ignored.
    """
    if len(raw) != 4:
        raise ConfigError(f"frame settings must be 4 bytes; instead received {len(raw)}")
    gain, res, filt, hallconf = raw
    res_xyz = (res & 3, res >> 2 & 3, res >> 4 & 3)
    osr, df = filt & 3, filt >> 2 & 7
    if res >> 6 or filt >> 7:
        raise ConfigError(f"frame settings bytes {raw.hex()} have reserved bits set")
    rate = 1e3 / mlx90393.conversion_time_ms(df, osr)
    return MLX90393Settings(gain_sel=gain, resolution=res_xyz, oversampling=osr,
                            digital_filter=df, hallconf=hallconf, rate_hz=rate)


# ---------------------------------------------------------------- one frame

def encode_frame(seq: int, device_time_us: int, settings, readings) -> bytes:
    """One binary frame.

    Args:
        seq: sequence number (taken modulo 2**32).
        device_time_us: device time at the measurement's start, us (modulo 2**32).
        settings: :class:`MLX90393Settings` or its 4 settings bytes.
        readings: 1 or 2 per-sensor ``(status, t_word, x_word, y_word, z_word)``,
            fingertip first; words are u16 as the chip sent them.
    """
    raw = encode_settings(settings) if isinstance(settings, MLX90393Settings) else bytes(settings)
    n = len(readings)
    if not 1 <= n <= MAX_SENSORS or len(raw) != 4:
        raise ConfigError(f"a frame carries 1 or 2 readings and 4 settings bytes; "
                          f"instead received {n} readings and {len(raw)} settings bytes")
    flat = [int(v) for r in readings for v in r]
    body = _BODY[n].pack(VERSION, n, seq % _U32, device_time_us % _U32, raw, *flat)
    return SYNC + body + _CRC.pack(crc16(body))


class FrameError(ValueError):
    """A buffer is not one valid frame (wrong marker, version, length or CRC)."""


def decode_frame(buf: bytes) -> Frame:
    """Decode exactly one frame; raises :class:`FrameError` saying what is wrong."""
    buf = bytes(buf)
    if len(buf) < HEADER_SIZE or buf[:2] != SYNC:
        raise FrameError(f"not a frame: {len(buf)} bytes starting {buf[:2].hex()} (need A55A)")
    if buf[2] != VERSION:
        raise FrameError(f"frame version {buf[2]}; this host reads version {VERSION}")
    n = buf[3]
    if not 1 <= n <= MAX_SENSORS:
        raise FrameError(f"frame claims {n} sensors; allowed 1 or 2")
    if len(buf) != frame_length(n):
        raise FrameError(f"frame of {n} sensors must be {frame_length(n)} bytes; got {len(buf)}")
    frame = _parse(buf, 0, n)
    if frame is None:
        raise FrameError("frame CRC does not match its contents")
    return frame


def _parse(buf, pos: int, n: int) -> Frame | None:
    """The frame of ``n`` sensors at ``pos`` (sync already checked), None if its CRC fails."""
    end = pos + frame_length(n) - CRC_SIZE
    if crc16(buf[pos + 2:end]) != _CRC.unpack_from(buf, end)[0]:
        return None
    v = _BODY[n].unpack_from(buf, pos + 2)
    if n == 1:
        readings = (Reading(v[5], v[6], v[7], v[8], v[9]),)
    else:
        readings = (Reading(v[5], v[6], v[7], v[8], v[9]), Reading(v[10], v[11], v[12], v[13], v[14]))
    return Frame(v[2], v[3], v[4], readings)


# ---------------------------------------------------------------- commands and replies

class Command(NamedTuple):
    """A host -> device command as the device parsed it.

    Attributes:
        command: the command code (``CMD_SET_SETTINGS``).
        token: the host's token, echoed in the reply.
        settings_raw: the 4 settings bytes asked for.
        rate_mhz: the rate asked for, mHz; 0: back to back.
        status: ``APPLIED`` if it is well formed (the settings are not checked here),
            else ``BAD_CRC`` or ``BAD_COMMAND``: the reply the device owes.
    """

    command: int
    token: int
    settings_raw: bytes
    rate_mhz: int
    status: int = APPLIED


class Reply(NamedTuple):
    """The device's answer to a command.

    Attributes:
        command: the command answered.
        token: the command's token.
        status: ``APPLIED`` or the reason of the refusal (``REPLY_STATUS``).
        settings_raw: the settings in effect after the reply (new if applied, else old).
        rate_mhz: the rate in effect, mHz; 0: back to back.
        seq: the device's sequence number of the next frame (as on the wire).
    """

    command: int
    token: int
    status: int
    settings_raw: bytes
    rate_mhz: int
    seq: int

    @property
    def applied(self) -> bool:
        return self.status == APPLIED

    @property
    def reason(self) -> str:
        return REPLY_STATUS.get(self.status, f"unknown reply status {self.status}")

    @property
    def rate_hz(self) -> float:
        """The rate in effect, Hz (the fastest the settings allow when back to back)."""
        return self.rate_mhz / 1e3 if self.rate_mhz else decode_settings(self.settings_raw).max_rate_hz


def rate_to_mhz(rate_hz: float | None) -> int:
    """A command's rate field, mHz, for ``rate_hz`` Hz (None: back to back, 0)."""
    if rate_hz is None:
        return 0
    if not (rate_hz > 0 and rate_hz * 1e3 < _U32):
        raise ConfigError(f"command rate must be > 0 Hz and below {_U32 / 1e3:.0f} Hz; "
                          f"instead received {rate_hz!r}")
    return max(1, int(round(rate_hz * 1e3)))


def encode_set_settings(settings: MLX90393Settings, token: int, osr2: int = 0,
                        back_to_back: bool = False) -> bytes:
    """The SET-SETTINGS command for chip settings ``settings`` at ``settings.rate_hz``
    (``back_to_back``: as fast as the conversion allows), carrying ``token`` 0..255 and
    the temperature oversampling ``osr2`` (not in the chip model)."""
    if not 0 <= token <= 255:
        raise ConfigError(f"command token must be 0..255; instead received {token!r}")
    rate = None if back_to_back else settings.rate_hz
    body = _COMMAND.pack(CMD_VERSION, CMD_SET_SETTINGS, token, encode_settings(settings, osr2),
                         rate_to_mhz(rate))
    return CMD_SYNC + body + _CRC.pack(crc16(body))


def encode_reply(command: int, token: int, status: int, settings_raw: bytes, rate_mhz: int,
                 seq: int) -> bytes:
    """A device's REPLY (the virtual devices answer with it)."""
    body = _REPLY.pack(CMD_VERSION, command, token, status, bytes(settings_raw), rate_mhz, seq % _U32)
    return REPLY_SYNC + body + _CRC.pack(crc16(body))


def decode_reply(buf: bytes) -> Reply:
    """Decode exactly one reply; raises :class:`FrameError` saying what is wrong."""
    buf = bytes(buf)
    if len(buf) != REPLY_SIZE or buf[:2] != REPLY_SYNC:
        raise FrameError(f"not a reply: {len(buf)} bytes starting {buf[:2].hex()} "
                         f"(need {REPLY_SIZE} starting 3cc3)")
    reply = _parse_reply(buf, 0)
    if reply is None:
        raise FrameError("reply version or CRC does not match its contents")
    return reply


def _parse_reply(buf, pos: int) -> Reply | None:
    """The reply at ``pos`` (sync already checked, REPLY_SIZE bytes there), None if bad."""
    end = pos + REPLY_SIZE - CRC_SIZE
    if buf[pos + 2] != CMD_VERSION or crc16(bytes(buf[pos + 2:end])) != _CRC.unpack_from(buf, end)[0]:
        return None
    v = _REPLY.unpack_from(buf, pos + 2)
    return Reply(v[1], v[2], v[3], v[4], v[5], v[6])


def check_command(cmd: Command) -> tuple[int, MLX90393Settings | None]:
    """What a device owes ``cmd`` by the chip model's rules (:func:`mlx90393.validate`):
    ``(APPLIED, the settings at the asked rate)`` (back to back: the fastest the settings
    allow), or ``(the refusal status, None)``."""
    if cmd.status != APPLIED:
        return cmd.status, None
    try:
        s = decode_settings(cmd.settings_raw)
    except ConfigError:
        raw = cmd.settings_raw
        try:  # the same bytes with an always-allowed filter: was the DIG_FILT/OSR pair the fault?
            decode_settings(bytes([raw[0], raw[1], raw[2] | 7 << 2, raw[3]]))
        except ConfigError:
            return BAD_SETTINGS, None
        return BAD_FILTER, None
    if cmd.rate_mhz == 0:
        return APPLIED, s
    try:
        return APPLIED, replace(s, rate_hz=cmd.rate_mhz / 1e3)
    except ConfigError:
        return BAD_RATE, None


class CommandDecoder:
    """The device side of the commands: feed it the bytes the host wrote, get commands.

    Bytes that are not a command are skipped (counted in ``garbage_bytes``). A v1
    command with a bad CRC, or a marker with another version, comes back with status
    ``BAD_CRC`` / ``BAD_COMMAND``, so the device can answer it; a well-formed command of
    an unknown code comes back ``BAD_COMMAND``. The firmware (firmware/magsticker_fw/
    command.py) parses the same way.
    """

    def __init__(self):
        self._buf = bytearray()
        self.garbage_bytes = 0

    def feed(self, data: bytes) -> list[Command]:
        buf = self._buf
        buf += data
        out: list[Command] = []
        while True:
            i = buf.find(CMD_SYNC)
            if i < 0:
                keep = 1 if buf[-1:] == CMD_SYNC[:1] else 0
                self.garbage_bytes += len(buf) - keep
                del buf[:len(buf) - keep]
                return out
            self.garbage_bytes += i
            del buf[:i]
            if len(buf) < 5:
                return out
            if buf[2] != CMD_VERSION:
                out.append(Command(buf[3], buf[4], b"\0\0\0\0", 0, BAD_COMMAND))
                self.garbage_bytes += 2
                del buf[:2]
                continue
            if len(buf) < COMMAND_SIZE:
                return out
            end = COMMAND_SIZE - CRC_SIZE
            _v, cmd, token, raw, rate = _COMMAND.unpack_from(buf, 2)
            if crc16(bytes(buf[2:end])) != _CRC.unpack_from(buf, end)[0]:
                out.append(Command(cmd, token, raw, rate, BAD_CRC))
                self.garbage_bytes += 2
                del buf[:2]
                continue
            out.append(Command(cmd, token, raw, rate, APPLIED if cmd == CMD_SET_SETTINGS else BAD_COMMAND))
            del buf[:COMMAND_SIZE]


# ---------------------------------------------------------------- stream decoder

@dataclass
class DecoderStats:
    """What a decoder has seen. Every byte is in a good frame, in a good reply or in
    ``garbage_bytes``."""

    frames: int = 0  #: good frames returned
    replies: int = 0  #: good command replies found between the frames (not garbage)
    dropped: int = 0  #: sequence gaps: frames the device sent that never arrived intact
    corrupt: int = 0  #: sync markers followed by a bad version, length or CRC
    out_of_order: int = 0  #: frames whose seq is not after the previous one (incl. duplicates)
    restarts: int = 0  #: the device's seq jumped far back: it restarted
    garbage_bytes: int = 0


class FrameDecoder:
    """Incremental decoder: feed it bytes as they arrive, get the good frames back.

    It searches for the sync marker, checks version, sensor count and CRC, and on a
    failure skips one byte and searches again, so a frame that follows garbage or a
    damaged frame is still found. Sequence numbers and device times come back unwrapped
    (monotonic across the u32 wrap); gaps count as dropped, steps back as out of order
    (a late frame stays counted in its gap too: serial links do not reorder, so a step
    back means duplication or a device bug). A jump back of more than ``RESTART_JUMP``
    is a device restart: the unwrapped seq continues by one, the device time restarts.

    Replies to commands (``3C C3``) between the frames are recognised by their own CRC
    and counted in ``stats.replies``, never as garbage or corruption. :meth:`feed` returns
    only the frames (and keeps the newest replies in :attr:`replies`);
    :meth:`feed_all` returns frames and replies in stream order.
    """

    def __init__(self, max_buffer: int = 1 << 16):
        self.stats = DecoderStats()
        self._buf = bytearray()
        self._max_buffer = max_buffer
        #: the newest replies :meth:`feed` and :meth:`flush` found (feed_all returns them instead)
        self.replies: collections.deque[Reply] = collections.deque(maxlen=64)
        self.reset_sequence()

    def reset_sequence(self) -> None:
        """Forget the last seq and device time (after a reconnect, the device may restart)."""
        self._last_raw_seq: int | None = None
        self._seq = -1
        self._last_raw_time = 0
        self._time = 0

    def feed(self, data: bytes) -> list[Frame]:
        """Bytes in, good frames out (oldest first); partial frames wait for more bytes."""
        return self._frames_only(self.feed_all(data))

    def feed_all(self, data: bytes) -> list[Frame | Reply]:
        """Bytes in, good frames and replies out, in the order they were sent."""
        self._buf += data
        return self._scan(final=False)

    def flush(self) -> list[Frame]:
        """End of stream: frames still in the buffer, the rest (a truncated frame) is garbage."""
        out = self._frames_only(self._scan(final=True))
        self.stats.garbage_bytes += len(self._buf)
        self._buf.clear()
        return out

    def _frames_only(self, items: list) -> list[Frame]:
        frames = [x for x in items if type(x) is Frame]
        if len(frames) < len(items):
            self.replies.extend(x for x in items if type(x) is Reply)
        return frames

    def _scan(self, final: bool) -> list[Frame | Reply]:
        buf = self._buf
        out: list = []
        pos, size, stats = 0, len(buf), self.stats
        rep = buf.find(REPLY_SYNC)  # the next reply marker; searched again once passed
        while True:
            if 0 <= rep < pos:
                rep = buf.find(REPLY_SYNC, pos)
            i = buf.find(SYNC, pos)
            if rep >= 0 and (i < 0 or rep < i):
                stats.garbage_bytes += rep - pos
                pos = rep
                if size - pos < REPLY_SIZE:
                    if not final:
                        break
                    reply = None
                else:
                    reply = _parse_reply(buf, pos)
                if reply is None:  # a marker in garbage, or a damaged reply: skip a byte
                    stats.garbage_bytes += 1
                    pos += 1
                    continue
                stats.replies += 1
                out.append(reply)
                pos += REPLY_SIZE
                continue
            if i < 0:
                keep = size - 1 if size > pos and buf[-1] in (SYNC[0], REPLY_SYNC[0]) else size
                stats.garbage_bytes += keep - pos
                pos = keep
                break
            stats.garbage_bytes += i - pos
            pos = i
            if size - pos < 4 and not final:
                break
            n = buf[pos + 3] if size - pos >= 4 else 0
            if buf[pos + 2:pos + 3] != _VERSION_BYTE or not 1 <= n <= MAX_SENSORS:
                stats.corrupt += 1
                stats.garbage_bytes += 1
                pos += 1
                continue
            length = HEADER_SIZE + READING_SIZE * n + CRC_SIZE
            if size - pos < length:
                if not final:
                    break
                frame = None
            else:
                frame = _parse(buf, pos, n)
            if frame is None or not _settings_ok(frame.settings_raw):
                stats.corrupt += 1
                stats.garbage_bytes += 1
                pos += 1
                continue
            out.append(self._unwrap(frame))
            pos += length
        del buf[:pos]
        if len(buf) > self._max_buffer:  # cannot happen with a valid stream; bounded anyway
            stats.garbage_bytes += len(buf)
            buf.clear()
        return out

    @property
    def pending(self) -> int:
        """Bytes waiting for the rest of a frame."""
        return len(self._buf)

    def _unwrap(self, f: Frame) -> Frame:
        stats = self.stats
        stats.frames += 1
        if self._last_raw_seq is None:
            self._last_raw_seq, self._seq = f.seq, f.seq
            self._last_raw_time = self._time = f.device_time_us
            return f
        step = (f.seq - self._last_raw_seq) % _U32
        if 0 < step < _HALF_U32:
            stats.dropped += step - 1
            self._seq += step
            self._last_raw_seq = f.seq
            seq = self._seq
        else:
            back = (_U32 - step) % _U32
            if back > RESTART_JUMP:  # the device restarted: continue the unwrapped count
                stats.restarts += 1
                self._seq += 1
                self._last_raw_seq = f.seq
                self._last_raw_time = self._time = f.device_time_us
                return Frame(self._seq, self._time, f.settings_raw, f.readings)
            stats.out_of_order += 1
            seq = self._seq - back
        dt = (f.device_time_us - self._last_raw_time) % _U32
        if dt >= _HALF_U32:
            dt -= _U32
        t = self._time + dt
        if seq == self._seq:
            self._last_raw_time, self._time = f.device_time_us, t
        return Frame(seq, t, f.settings_raw, f.readings)


@lru_cache(maxsize=256)
def _settings_ok(raw: bytes) -> bool:
    try:
        decode_settings(raw)
    except ConfigError:
        return False
    return True


# ---------------------------------------------------------------- counts -> sample

def frame_to_sample(frame: Frame, host_time: float) -> Sample:
    """A :class:`Sample` from a frame, converting counts to tesla once with the frame's settings.

    Args:
        frame: a decoded frame.
        host_time: when it arrived, s, on the clock shared with the arm.

    The sample is saturated if a status byte has its ERROR bit set or any count (of
    either chip: a saturated reference spoils the ambient-field removal too) sits at the
    end of its range.
    """
    s = decode_settings(frame.settings_raw)
    r = frame.readings
    words = np.array([[q.x, q.y, q.z] for q in r], dtype=np.int64)
    counts = mlx90393.raw_word_to_counts(words, s)
    lo, hi = s.count_range
    saturated = bool(np.any((counts <= lo) | (counts >= hi))) or any(q.status & STATUS_ERROR for q in r)
    field = mlx90393.counts_to_tesla(counts, s)
    return Sample(
        t=host_time,
        field=field[0],
        temperature=float(mlx90393.counts_to_temperature(r[0].t)),
        saturated=saturated,
        seq=frame.seq,
        device_time=frame.device_time_us * 1e-6,
        reference=field[1] if len(r) > 1 else None,
    )


def frames_to_samples(frames: list[Frame], host_time: float) -> list[Sample]:
    """:func:`frame_to_sample` for many frames at once (vectorized per settings and layout),
    all stamped ``host_time`` s (they arrived together)."""
    out: list[Sample | None] = [None] * len(frames)
    groups: dict = {}
    for i, f in enumerate(frames):
        groups.setdefault((f.settings_raw, len(f.readings)), []).append(i)
    for (raw, n), idx in groups.items():
        s = decode_settings(raw)
        sel = [frames[i] for i in idx]
        arr = np.array([[tuple(q) for q in f.readings] for f in sel], dtype=np.int64)  # (N, n, 5)
        counts = mlx90393.raw_word_to_counts(arr[..., 2:5], s)
        lo, hi = s.count_range
        sat = np.any((counts <= lo) | (counts >= hi), axis=(1, 2))
        sat |= np.any(arr[..., 0] & STATUS_ERROR, axis=1)
        field = mlx90393.counts_to_tesla(counts, s)
        temp = mlx90393.counts_to_temperature(arr[:, 0, 1])
        for j, i in enumerate(idx):
            f = sel[j]
            out[i] = Sample(t=host_time, field=field[j, 0], temperature=float(temp[j]),
                            saturated=bool(sat[j]), seq=f.seq, device_time=f.device_time_us * 1e-6,
                            reference=field[j, 1] if n > 1 else None)
    return out


def sample_readings(field, temperature, settings: MLX90393Settings, reference=None,
                    ref_temperature=None, status: int = 0) -> list[Reading]:
    """Quantize fields (T) and temperatures (degC) into the readings a frame carries.

    Args:
        field: (3,) fingertip field, T.
        temperature: fingertip chip temperature, degC.
        settings: chip settings (LSB, range).
        reference: (3,) reference field, T, or None for a one-chip frame.
        ref_temperature: reference temperature, degC (default: ``temperature``).
        status: status byte; the ERROR bit is set on top of it for a saturated chip.
    """
    fields = [field] if reference is None else [field, reference]
    temps = [temperature, temperature if ref_temperature is None else ref_temperature]
    out = []
    for f, tc in zip(fields, temps):
        counts, sat = mlx90393.quantize(np.asarray(f, float).reshape(1, 3), settings)
        words = mlx90393.counts_to_raw_word(counts[0], settings)
        tw = int(np.clip(mlx90393.temperature_to_counts(tc), 0, 0xFFFF))
        st = status | (STATUS_ERROR if sat.any() else 0)
        out.append(Reading(st, tw, int(words[0]), int(words[1]), int(words[2])))
    return out


# ---------------------------------------------------------------- text lines

class TextRecord(NamedTuple):
    """One line of the authors' text format, in SI.

    Attributes:
        field: (3,) fingertip field, T.
        temperature: fingertip temperature, degC (NaN if the line had none).
        reference: (3,) reference field, T, or None.
        reference_temperature: degC, NaN if none.
    """

    field: np.ndarray
    temperature: float
    reference: np.ndarray | None
    reference_temperature: float


@dataclass
class TextStats:
    lines: int = 0  #: good lines returned
    garbage_lines: int = 0  #: lines that did not parse (wrong count, not numbers, too long)
    garbage_bytes: int = 0  #: bytes in garbage lines


class TextLineDecoder:
    """Incremental decoder of the authors' text lines.

    Accepts ``x y z``, ``x y z t`` (one chip) and ``rx ry rz rt x y z t`` (reference
    chip first, then the fingertip), fields in uT, temperatures in degC, separated by
    spaces, commas or tabs, optionally in parentheses (Python tuple printing). A line
    with any other number of values, a non-number or a non-finite value is garbage.
    Partial lines wait for their newline.

    Args:
        n_sensors: 1 or 2 to accept only that layout, None for either.
        settings: chip settings; a value within half an LSB of the range end is saturated.
        max_line: longest line accepted, bytes; longer runs without a newline are garbage.
    """

    def __init__(self, n_sensors: int | None = None, settings: MLX90393Settings | None = None,
                 max_line: int = 256):
        self.n_sensors = n_sensors
        self.settings = settings or MLX90393Settings()
        self.stats = TextStats()
        self._buf = bytearray()
        self._max_line = max_line
        self._limit = (self.settings.field_range - self.settings.lsb / 2) * 1e6  # uT

    def feed(self, data: bytes) -> list[TextRecord]:
        buf = self._buf
        buf += data
        out = []
        *lines, rest = buf.split(b"\n")
        for line in lines:
            rec = self._parse(line)
            if rec is not None:
                out.append(rec)
        if len(rest) > self._max_line:
            self._garbage(len(rest))
            rest = b""
        self._buf = bytearray(rest)
        return out

    def _garbage(self, nbytes: int) -> None:
        self.stats.garbage_lines += 1
        self.stats.garbage_bytes += nbytes

    def _parse(self, line: bytes) -> TextRecord | None:
        text = line.strip(b"\r \t")
        if not text:
            return None
        try:
            vals = [float(v) for v in text.strip(b"()").replace(b",", b" ").split()]
        except ValueError:
            vals = []
        n = len(vals)
        if (len(line) > self._max_line or n not in (3, 4, 8) or not np.all(np.isfinite(vals))
                or (self.n_sensors is not None and (n == 8) != (self.n_sensors == 2))):
            self._garbage(len(line) + 1)
            return None
        self.stats.lines += 1
        if n == 8:
            ref, rt, tip, tt = vals[0:3], vals[3], vals[4:7], vals[7]
            return TextRecord(np.array(tip) * 1e-6, tt, np.array(ref) * 1e-6, rt)
        return TextRecord(np.array(vals[:3]) * 1e-6, vals[3] if n == 4 else float("nan"),
                          None, float("nan"))

    def is_saturated(self, rec: TextRecord) -> bool:
        """True if any axis of either chip is at the end of its range."""
        for f in (rec.field, rec.reference):
            if f is not None and np.any(np.abs(f * 1e6) >= self._limit):
                return True
        return False


def text_record_to_sample(rec: TextRecord, host_time: float, saturated: bool = False,
                          seq: int = -1) -> Sample:
    """A :class:`Sample` from a text line (no device time: the format has none; a line
    without temperature gives NaN degC)."""
    return Sample(t=host_time, field=rec.field, temperature=rec.temperature, saturated=saturated,
                  seq=seq, reference=rec.reference)


__all__ = [
    "SYNC", "VERSION", "STATUS_ERROR", "Reading", "Frame", "FrameError", "FrameDecoder",
    "CMD_SYNC", "REPLY_SYNC", "CMD_SET_SETTINGS", "APPLIED", "BAD_CRC", "BAD_COMMAND", "BAD_SETTINGS",
    "BAD_FILTER", "BAD_RATE", "CHIP_FAILED", "REPLY_STATUS", "Command", "Reply", "CommandDecoder",
    "check_command", "encode_set_settings", "encode_reply", "decode_reply", "rate_to_mhz",
    "DecoderStats", "encode_frame", "decode_frame", "encode_settings", "decode_settings",
    "frame_length", "crc16", "frame_to_sample", "frames_to_samples", "sample_readings", "TextLineDecoder",
    "TextRecord", "TextStats", "text_record_to_sample",
]
