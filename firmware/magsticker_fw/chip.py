"""Direct register access to an MLX90393 over ``busio.I2C`` (no driver library needed).

Commands are ``0bCCCCzyxt``; every reply starts with the status byte
(BURST, WOC, SM, ERROR, SED, RS, D1, D0); data words are big-endian.
"""

import struct
import time

CMD_SM, CMD_RM, CMD_RR, CMD_WR, CMD_EX, CMD_RT = 0x30, 0x40, 0x50, 0x60, 0x80, 0xF0
ZYXT = 0xF  # temperature and all three axes
ST_SM, ST_ERROR, ST_RS = 0x20, 0x10, 0x04


class ChipError(Exception):
    """The chip is missing or refused a command."""


class MLX90393:
    """One chip at ``address`` on ``i2c``; ``name`` appears in every error message."""

    def __init__(self, i2c, address, name):
        self.i2c, self.address, self.name = i2c, address, name
        self.rx = bytearray(9)
        self._one = bytearray(1)
        self._three = bytearray(3)
        self._sm = bytes((CMD_SM | ZYXT,))
        self._rm = bytes((CMD_RM | ZYXT,))

    def _where(self):
        return "MLX90393 %s at 0x%02X" % (self.name, self.address)

    def _xfer(self, out, into):
        while not self.i2c.try_lock():
            pass
        try:
            self.i2c.writeto_then_readfrom(self.address, out, into)
        except OSError as e:
            raise ChipError("%s does not answer on I2C (%s): check wiring and address pins"
                            % (self._where(), e))
        finally:
            self.i2c.unlock()
        return into[0]

    def read_reg(self, reg):
        self._xfer(bytes((CMD_RR, reg << 2)), self._three)
        status, value = struct.unpack(">BH", self._three)
        return status, value

    def write_reg(self, reg, value):
        status = self._xfer(bytes((CMD_WR, value >> 8, value & 0xFF, reg << 2)), self._one)
        if status & ST_ERROR:
            raise ChipError("%s refused writing 0x%04X to register %d (status 0x%02X)"
                            % (self._where(), value, reg, status))

    def configure(self, cfg):
        """Exit any mode, reset, write CONF1..CONF3 from ``cfg`` and read them back."""
        self._xfer(bytes((CMD_EX,)), self._one)
        time.sleep(0.001)
        status = self._xfer(bytes((CMD_RT,)), self._one)
        time.sleep(0.002)
        if status & ST_ERROR:
            raise ChipError("%s refused the reset (status 0x%02X)" % (self._where(), status))
        rx, ry, rz = cfg["resolution"]
        wanted = {
            0: (0x00FF, cfg["gain_sel"] << 4 | cfg["hallconf"]),         # keep BIST, Z_SERIES
            1: (0x07FF, 0),                                             # TCMP_EN 0, no burst
            2: (0x1FFF, cfg["oversampling"] | cfg["digital_filter"] << 2 | rx << 5 | ry << 7
                | rz << 9 | cfg["osr2"] << 11),
        }
        for reg in (0, 1, 2):
            mask, value = wanted[reg]
            old = self.read_reg(reg)[1]
            self.write_reg(reg, (old & ~mask & 0xFFFF) | value)
            if self.read_reg(reg)[1] & mask != value:
                raise ChipError("%s: register %d reads 0x%04X after writing 0x%04X"
                                % (self._where(), reg, self.read_reg(reg)[1], value))

    def start(self):
        """Start one single measurement of T, X, Y, Z."""
        status = self._xfer(self._sm, self._one)
        if status & ST_ERROR:
            raise ChipError("%s refused a single measurement (status 0x%02X)"
                            % (self._where(), status))

    def read(self):
        """Read T, X, Y, Z into ``self.rx``; returns the status byte (ERROR: not ready)."""
        return self._xfer(self._rm, self.rx)

    def reading(self):
        """(status, t, x, y, z) of the last :meth:`read`, words as the chip sent them."""
        return struct.unpack(">BHHHH", self.rx)
