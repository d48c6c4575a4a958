"""Host -> device commands and the device's replies: SET-SETTINGS (``C3 3C``, 15 bytes)
switches the chip's settings and rate while it streams; the device answers with a REPLY
(``3C C3``, 20 bytes) between two frames.
"""

from __future__ import annotations

from dataclasses import replace
from typing import NamedTuple

from ...errors import ConfigError
from ..mlx90393 import MLX90393Settings
from .frames import (
    _COMMAND,
    _CRC,
    _REPLY,
    _U32,
    APPLIED,
    BAD_COMMAND,
    BAD_CRC,
    BAD_FILTER,
    BAD_RATE,
    BAD_SETTINGS,
    CMD_SET_SETTINGS,
    CMD_SYNC,
    CMD_VERSION,
    COMMAND_SIZE,
    CRC_SIZE,
    REPLY_SIZE,
    REPLY_STATUS,
    REPLY_SYNC,
    FrameError,
    crc16,
    decode_settings,
    encode_settings,
)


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


def _parse_reply(buf: bytes | bytearray, pos: int) -> Reply | None:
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

    def __init__(self) -> None:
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


