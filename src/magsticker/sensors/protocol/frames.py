"""Binary frames, version 1, little-endian: encode and decode one frame, and the settings bytes.

    A5 5A | version u8 | n_sensors u8 | seq u32 | device_time_us u32 | settings 4 bytes
          | n x (status u8, t u16, x u16, y u16, z u16) | CRC-16/CCITT-FALSE u16

The CRC covers everything after the sync marker. Sensor 0 is the fingertip chip, sensor 1
(if present) the reference chip.
"""

from __future__ import annotations

import binascii
import struct
from collections.abc import Sequence
from functools import lru_cache
from typing import NamedTuple

from ...errors import ConfigError
from .. import mlx90393
from ..mlx90393 import MLX90393Settings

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


def crc16(data: bytes | bytearray) -> int:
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
    readings: tuple[Reading, ...]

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

def encode_frame(seq: int, device_time_us: int, settings: MLX90393Settings | bytes,
                 readings: Sequence[Sequence[int]]) -> bytes:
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


def _parse(buf: bytes | bytearray, pos: int, n: int) -> Frame | None:
    """The frame of ``n`` sensors at ``pos`` (sync already checked), None if its CRC fails."""
    end = pos + frame_length(n) - CRC_SIZE
    if crc16(buf[pos + 2:end]) != _CRC.unpack_from(buf, end)[0]:
        return None
    v = _BODY[n].unpack_from(buf, pos + 2)
    readings: tuple[Reading, ...]
    if n == 1:
        readings = (Reading(v[5], v[6], v[7], v[8], v[9]),)
    else:
        readings = (Reading(v[5], v[6], v[7], v[8], v[9]), Reading(v[10], v[11], v[12], v[13], v[14]))
    return Frame(v[2], v[3], v[4], readings)


