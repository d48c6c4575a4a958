"""Protocol v1 frames (docs/protocol.md): little-endian, CRC-16/CCITT-FALSE at the end.

| 0 | 2 | sync 0xA5 0x5A | 2 | 1 | version 1 | 3 | 1 | n_sensors | 4 | 4 | seq u32 |
| 8 | 4 | device_time_us u32 | 12 | 4 | settings | 16 | 9*n | per sensor: status u8,
t, x, y, z u16 (fingertip first) | 16+9n | 2 | CRC over bytes 2 .. 16+9n-1 |

u32 fields are packed as two u16 halves so boards without long integers (Trinket M0)
never build an int above 2**30.
"""

import struct

from .crc import crc16

SYNC0, SYNC1, VERSION = 0xA5, 0x5A, 1


def settings_bytes(cfg):
    """The 4 settings bytes: gain_sel, res_x|res_y<<2|res_z<<4, osr|dig_filt<<2|osr2<<5, hallconf."""
    rx, ry, rz = cfg["resolution"]
    return bytes((cfg["gain_sel"], rx | ry << 2 | rz << 4,
                  cfg["oversampling"] | cfg["digital_filter"] << 2 | cfg["osr2"] << 5,
                  cfg["hallconf"]))


class FramePacker:
    """Packs frames into one preallocated buffer (no allocation per frame)."""

    def __init__(self, n_sensors, settings):
        self.n = n_sensors
        self.length = 18 + 9 * n_sensors
        self.buf = bytearray(self.length)
        self.buf[0], self.buf[1], self.buf[2], self.buf[3] = SYNC0, SYNC1, VERSION, n_sensors
        self.set_settings(settings)

    def set_settings(self, settings):
        """Carry the 4 ``settings`` bytes in the frames from now on."""
        self.buf[12:16] = settings

    def pack(self, seq_lo, seq_hi, t_lo, t_hi, readings):
        """``readings``: per sensor (status, t, x, y, z), fingertip first. Returns the buffer."""
        buf = self.buf
        struct.pack_into("<HHHH", buf, 4, seq_lo, seq_hi, t_lo, t_hi)
        off = 16
        for r in readings:
            struct.pack_into("<BHHHH", buf, off, r[0], r[1], r[2], r[3], r[4])
            off += 9
        struct.pack_into("<H", buf, off, crc16(buf, 2, off))
        return buf
