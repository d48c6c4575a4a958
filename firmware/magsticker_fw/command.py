"""Commands from the host (docs/protocol.md "Commands"): read without waiting, checked,
applied between two measurements, answered.

SET-SETTINGS (15 bytes: C3 3C, version 1, command 0x01, token, the frame's 4 settings
bytes, rate u32 mHz, CRC) asks for new chip settings and rate. They are checked by
config.validate, the same rules as config.json, written to every chip by the chip
driver, and answered with a REPLY (20 bytes: 3C C3 ...) before the next frame.
"""

import struct

from .chip import ChipError
from .config import ConfigError, validate
from .crc import crc16
from .frame import settings_bytes

SYNC = b"\xc3\x3c"
REPLY_SYNC0, REPLY_SYNC1 = 0x3C, 0xC3
VERSION = 1
SET_SETTINGS = 0x01
COMMAND_SIZE, REPLY_SIZE = 15, 20
#: reply status (config.py's ConfigError.reason gives 3 bad value, 4 forbidden filter, 5 rate)
APPLIED, BAD_CRC, BAD_COMMAND, CHIP_FAILED = 0, 1, 2, 6
#: bytes read from the host per measurement at most (a command is 15)
MAX_READ = 64


def overrides(raw, rate_lo, rate_hi):
    """config keys from a command's 4 settings bytes and rate (mHz as two u16 halves);
    ConfigError for reserved bits or a rate no board integer can hold."""
    gain, res, filt, hallconf = raw[0], raw[1], raw[2], raw[3]
    if res >> 6 or filt >> 7:
        raise ConfigError("command: settings bytes have reserved bits set")
    if rate_hi >= 0x4000:
        raise ConfigError("command: [rate_hz] above 1000 kHz")
    rate_mhz = rate_hi * 65536 + rate_lo
    return {"gain_sel": gain, "resolution": [res & 3, res >> 2 & 3, res >> 4 & 3],
            "oversampling": filt & 3, "digital_filter": filt >> 2 & 7, "osr2": filt >> 5 & 3,
            "hallconf": hallconf, "rate_hz": "max" if rate_mhz == 0 else rate_mhz / 1000}


class CommandReader:
    """Reads commands from ``channel`` (``in_waiting`` and ``read``, as usb_cdc.Serial has)
    and writes the replies to it."""

    def __init__(self, channel):
        self.channel = channel
        self.buf = b""
        self.reply = bytearray(REPLY_SIZE)
        self.reply[0], self.reply[1], self.reply[2] = REPLY_SYNC0, REPLY_SYNC1, VERSION

    def poll(self):
        """The next command the host sent, as (status, command, token, body), or None.

        Never waits: reads at most what has arrived. ``status`` is APPLIED for a
        well-formed SET-SETTINGS (its settings not yet checked), else the refusal owed.
        """
        n = self.channel.in_waiting
        if n:
            self.buf += self.channel.read(min(n, MAX_READ))
        buf = self.buf
        while True:
            i = buf.find(SYNC)
            if i < 0:  # keep a last byte that may start a marker
                self.buf = buf[-1:] if buf[-1:] == SYNC[:1] else b""
                return None
            buf = buf[i:]
            if len(buf) < 5:
                self.buf = buf
                return None
            command, token = buf[3], buf[4]
            if buf[2] != VERSION:
                self.buf = buf[2:]
                return BAD_COMMAND, command, token, None
            if len(buf) < COMMAND_SIZE:
                self.buf = buf
                return None
            if crc16(buf, 2, 13) != buf[13] | buf[14] << 8:
                self.buf = buf[2:]  # a damaged command: answer it, look for another inside
                return BAD_CRC, command, token, None
            self.buf = buf[COMMAND_SIZE:]
            if command != SET_SETTINGS:
                return BAD_COMMAND, command, token, None
            return APPLIED, command, token, buf[5:13]

    def answer(self, got, cfg, chips, seq_lo, seq_hi):
        """Check and apply the command ``got`` (from :meth:`poll`) to every chip, reply, and
        return (settings in effect, True if they changed). Call it between measurements."""
        status, command, token, body = got
        new = None
        if status == APPLIED:
            try:
                rate_lo, rate_hi = struct.unpack("<HH", body[4:8])
                merged = dict(cfg)
                merged.update(overrides(body[0:4], rate_lo, rate_hi))
                new = validate(merged, "command")
            except ConfigError as e:
                status = e.reason
        if new is not None:
            try:
                for chip in chips:
                    chip.configure(new)
            except ChipError:
                status, new = CHIP_FAILED, None
                for chip in chips:  # back to the old settings; a chip that is gone raises
                    chip.configure(cfg)
        now = cfg if new is None else new
        self.channel.write(self.pack_reply(command, token, status, now, seq_lo, seq_hi))
        return now, new is not None

    def pack_reply(self, command, token, status, cfg, seq_lo, seq_hi):
        rate = cfg["rate_hz"]
        rate_mhz = 0 if rate == "max" else int(round(rate * 1000))
        buf = self.reply
        buf[3], buf[4], buf[5] = command, token, status
        buf[6:10] = settings_bytes(cfg)
        struct.pack_into("<HHHH", buf, 10, rate_mhz & 0xFFFF, rate_mhz >> 16, seq_lo, seq_hi)
        struct.pack_into("<H", buf, 18, crc16(buf, 2, 18))
        return buf
