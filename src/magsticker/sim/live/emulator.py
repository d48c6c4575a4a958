"""A register-level emulator of the Melexis MLX90393 and an emulated I2C bus.

`MLX90393Emulator` speaks the chip's I2C command set byte for byte, as the datasheet
gives it: a command byte ``0bCCCCzyxt``, then a reply that starts with the status byte
(BURST, WOC, SM, ERROR, SED, RS, D1, D0) and, for RR and RM, big-endian 16-bit words
(RM: T, X, Y, Z, only those selected). It keeps the chip's 64-word register file, takes
the conversion time from :func:`magsticker.sensors.mlx90393.conversion_time_ms`, and
turns the field of ``field_source(t)`` (chip frame, T) plus the datasheet noise into
counts with :func:`magsticker.sensors.mlx90393.quantize`.

`EmulatedI2CBus` speaks the ``busio.I2C`` protocol (``try_lock``, ``unlock``,
``writeto``, ``readfrom_into``, ``writeto_then_readfrom``, ``scan``) and routes each
transaction to the emulator at its address, so the unmodified Adafruit driver and our
CircuitPython firmware run against it.

Where the datasheet quotes leave a detail open, the choice is written at the constant or
method that makes it ("Choice:"); the list: docs/notes/2026-12-14-emulator.md.
"""

from __future__ import annotations

import errno
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ...clock import Clock, MonotonicClock
from ...errors import ConfigError
from ...sensors.mlx90393 import (
    MLX90393Settings,
    conversion_time_ms,
    counts_to_raw_word,
    quantize,
    temperature_to_counts,
)

# --- command bytes (upper nibble) ----------------------------------------------------
CMD_NOP, CMD_SB, CMD_SW, CMD_SM, CMD_RM = 0x00, 0x10, 0x20, 0x30, 0x40
CMD_RR, CMD_WR, CMD_EX, CMD_HR, CMD_HS, CMD_RT = 0x50, 0x60, 0x80, 0xD0, 0xE0, 0xF0
#: zyxt bits of the command's lower nibble
SEL_T, SEL_X, SEL_Y, SEL_Z = 0x1, 0x2, 0x4, 0x8

# --- status byte ---------------------------------------------------------------------
ST_BURST, ST_WOC, ST_SM, ST_ERROR, ST_SED, ST_RS = 0x80, 0x40, 0x20, 0x10, 0x08, 0x04
#: Choice: a reply without data words carries D1:D0 = 0b11. The datasheet defines D1:D0
#: only for data replies (2 + 2 * D bytes follow); the Adafruit CircuitPython driver
#: polls a write-register reply until its status is non-zero (and names 0x3 STATUS_OK),
#: while the Adafruit C++ driver checks only status >> 2, so 0b11 satisfies both.
D_NO_DATA = 0b11

# --- register map --------------------------------------------------------------------
REG_CONF1, REG_CONF2, REG_CONF3, REG_SENS_TC = 0, 1, 2, 3
REG_OFFSET_X, REG_OFFSET_Y, REG_OFFSET_Z = 4, 5, 6
REG_WOXY, REG_WOZ, REG_WOT = 7, 8, 9
REG_TREF = 0x24  #: the temperature reference the Adafruit driver reads after a reset
N_REGISTERS = 64
#: 0x00..0x1F are the customer area (writable, stored by HS); 0x20..0x3F are Melexis's.
N_CUSTOMER_REGISTERS = 0x20
#: Choice: the power-on contents of the non-volatile memory. CONF1 = 0x007C (GAIN_SEL 7,
#: HALLCONF 0xC), everything else 0, and T_REF = 0xB668 (the value the Adafruit driver
#: calls typical; with 46244 counts at 25 degC it is the 35 degC of the app note formula).
FACTORY_REGISTERS = {REG_CONF1: 0x007C, REG_TREF: 0xB668}

#: BURST_DATA_RATE step, s (T_interval = BURST_DATA_RATE * 20 ms)
BURST_RATE_STEP = 0.020


@dataclass(frozen=True)
class Measurement:
    """One conversion as the emulator made it (the truth behind the words it reports).

    Attributes:
        t_start: time the conversion started, s (emulator clock).
        t_end: time its data became readable, s.
        field: (3,) true flux density at the middle of the conversion, chip frame, T.
        counts: (3,) signed counts after noise, quantization and saturation.
        saturated: (3,) bool, axes that hit the end of their range.
        words: dict channel ('t', 'x', 'y', 'z') -> 16-bit word as sent on the wire.
        settings: the chip settings the conversion ran with.
    """

    t_start: float
    t_end: float
    field: np.ndarray
    counts: np.ndarray
    saturated: np.ndarray
    words: dict
    settings: MLX90393Settings


def decode_conf(registers) -> dict:
    """Fields of CONF1..CONF3 from a register list (words 0, 1, 2)."""
    c1, c2, c3 = (int(registers[i]) for i in (REG_CONF1, REG_CONF2, REG_CONF3))
    return {
        "hallconf": c1 & 0xF, "gain_sel": (c1 >> 4) & 0x7,
        "burst_data_rate": c2 & 0x3F, "burst_sel": (c2 >> 6) & 0xF,
        "tcmp_en": bool((c2 >> 10) & 1),
        "osr": c3 & 0x3, "dig_filt": (c3 >> 2) & 0x7,
        "res_xyz": ((c3 >> 5) & 0x3, (c3 >> 7) & 0x3, (c3 >> 9) & 0x3),
        "osr2": (c3 >> 11) & 0x3,
    }


def encode_conf3(osr: int, dig_filt: int, res_xyz=(0, 0, 0), osr2: int = 0) -> int:
    """CONF3 word from its fields (OSR[1:0], DIG_FILT[4:2], RES_XYZ[10:5], OSR2[12:11])."""
    rx, ry, rz = res_xyz
    return (osr & 3) | (dig_filt & 7) << 2 | (rx & 3) << 5 | (ry & 3) << 7 | (rz & 3) << 9 | (osr2 & 3) << 11


def _n_words(sel: int) -> int:
    return bin(sel & 0xF).count("1")


class MLX90393Emulator:
    """The MLX90393's I2C command set, register file, timing, noise and saturation.

    Args:
        field_source: ``field_source(t) -> (3,)`` flux density at the chip, chip frame, T,
            for a time ``t`` in s on ``clock``.
        address: 7-bit I2C address (0x0C..0x0F with the A0/A1 pins).
        clock: time base, s; a :class:`~magsticker.clock.MonotonicClock` if None. Give a
            :class:`~magsticker.clock.SimClock` for runs that do not wait in real time.
        temperature_C: die temperature, degC, a number or ``f(t) -> degC``.
        seed: seed of the noise generator (same seed and same command times, same bytes).
        history: how many past conversions to keep in :attr:`history` for checks.

    The bus calls :meth:`write` with the bytes of a write transaction and :meth:`read`
    for a read transaction; :attr:`last_error` says in words why the last reply had
    its ERROR bit set.
    """

    def __init__(self, field_source: Callable[[float], np.ndarray], address: int = 0x0C,
                 clock: Clock | None = None, temperature_C: float | Callable = 25.0,
                 seed: int = 0, history: int = 10000):
        if not (isinstance(address, (int, np.integer)) and 0x08 <= address <= 0x77):
            raise ConfigError(f"MLX90393Emulator address must be a 7-bit I2C address "
                              f"0x08..0x77; instead received {address!r}")
        self.address = int(address)
        self._field_source = field_source
        self._clock = clock if clock is not None else MonotonicClock()
        self._temperature = temperature_C
        self._rng = np.random.default_rng(seed)
        self._nv = [0] * N_REGISTERS
        for reg, value in FACTORY_REGISTERS.items():
            self._nv[reg] = value
        self.history: deque[Measurement] = deque(maxlen=history)
        self.last_measurement: Measurement | None = None
        self.commands = 0  #: command transactions received (empty probes excluded)
        self.power_on()

    # --- state ---------------------------------------------------------------------
    def power_on(self) -> None:
        """Power cycle: registers from the non-volatile memory, idle, RS set."""
        self.registers = list(self._nv)
        self._mode: str | None = None  # None | "single" | "burst" | "woc"
        self._sel = 0
        self._fresh = False
        self._words = {"t": 0, "x": 0, "y": 0, "z": 0}
        self._rs = True
        self._reply = bytes([ST_RS | D_NO_DATA])
        self.last_error = ""

    def now(self) -> float:
        """Time on the emulator's clock, s."""
        return self._clock.now()

    @property
    def mode(self) -> str:
        """'idle', 'single', 'burst' or 'woc'."""
        return self._mode or "idle"

    def settings(self) -> MLX90393Settings:
        """The register contents as validated settings; ConfigError if the chip forbids them."""
        f = decode_conf(self.registers)
        return MLX90393Settings(
            gain_sel=f["gain_sel"], resolution=f["res_xyz"], oversampling=f["osr"],
            digital_filter=f["dig_filt"], hallconf=f["hallconf"], rate_hz=1e-3,
            temperature_compensation=f["tcmp_en"])

    def conversion_time(self, sel: int | None = None) -> float:
        """Conversion time for the channels ``sel`` (zyxt bits; default the current), s."""
        sel = self._sel if sel is None else sel
        f = decode_conf(self.registers)
        axes = _n_words(sel & (SEL_X | SEL_Y | SEL_Z))
        return conversion_time_ms(f["dig_filt"], f["osr"], f["osr2"], axes=axes,
                                  temperature=bool(sel & SEL_T)) * 1e-3

    def _mode_bits(self) -> int:
        return {None: 0, "single": ST_SM, "burst": ST_BURST, "woc": ST_WOC}[self._mode]

    def _status(self, error: str = "", d_bits: int = D_NO_DATA) -> int:
        self.last_error = error
        s = self._mode_bits() | (d_bits & 0x3)
        if error:
            s |= ST_ERROR
        if self._rs:
            s |= ST_RS
        return s

    # --- the byte interface ----------------------------------------------------------
    def write(self, data: bytes) -> None:
        """One I2C write transaction: a command and its arguments; prepares the reply."""
        data = bytes(data)
        if not data:  # address-only probe: the chip ACKs and nothing changes
            return
        self.commands += 1
        cmd, sel = data[0] & 0xF0, data[0] & 0x0F
        if data[0] != CMD_RT and data[0] != CMD_NOP:
            self._rs = False  # RS is cleared by the next command after a reset
        handler = _HANDLERS.get(cmd)
        if handler is None or (cmd == CMD_NOP and sel):
            self._reply = bytes([self._status(f"unknown command byte 0x{data[0]:02X}")])
            return
        name, length = handler
        if len(data) != length:
            self._reply = bytes([self._status(
                f"command 0x{data[0]:02X} takes {length} byte(s), got {len(data)}")])
            return
        self._reply = getattr(self, name)(sel, data)

    def read(self, n: int) -> bytes:
        """One I2C read transaction of ``n`` bytes: the reply to the last command.

        Reading more bytes than the reply holds gives 0xFF (SDA released); reading
        again without a new command repeats the reply.
        """
        return (self._reply + b"\xff" * n)[:n]

    # --- command handlers: each returns the reply bytes -------------------------------
    def _cmd_nop(self, sel, data) -> bytes:
        return bytes([self._status()])

    def _check_measurable(self, sel: int) -> str:
        """Why a conversion of ``sel`` cannot start with the current registers, or ''."""
        if not sel & 0xF:
            return "no channel selected (zyxt = 0 and, for SB/SW, BURST_SEL = 0)"
        try:
            self.settings()
        except ConfigError as e:
            return str(e)
        return ""

    def _start(self, mode: str, sel: int) -> bytes:
        if self._mode is not None and not (mode == "single" and self._mode == "single"):
            return bytes([self._status(f"cannot start {mode} mode while in {self._mode} "
                                       "mode: send EX (0x80) first")])
        why = self._check_measurable(sel)
        if why:
            return bytes([self._status(why)])
        self._mode, self._sel, self._fresh = mode, sel, False
        self._tconv = self.conversion_time(sel)
        self._t0 = self.now()
        self._settings = self.settings()
        if mode == "single":
            self._done = False
        else:
            bdr = decode_conf(self.registers)["burst_data_rate"]
            self._period = max(self._tconv, bdr * BURST_RATE_STEP)
            self._last_index = -1
            self._woc_reference: np.ndarray | None = None  # counts and T word at the last change
        return bytes([self._status()])

    def _burst_sel(self, sel: int) -> int:
        return sel if sel else decode_conf(self.registers)["burst_sel"]

    def _cmd_sb(self, sel, data) -> bytes:
        return self._start("burst", self._burst_sel(sel))

    def _cmd_sw(self, sel, data) -> bytes:
        return self._start("woc", self._burst_sel(sel))

    def _cmd_sm(self, sel, data) -> bytes:
        return self._start("single", sel)

    def _cmd_ex(self, sel, data) -> bytes:
        self._mode = None
        return bytes([self._status()])

    def _cmd_rt(self, sel, data) -> bytes:
        self.power_on()
        return bytes([self._status()])

    def _cmd_hr(self, sel, data) -> bytes:
        if self._mode is not None:
            return bytes([self._status("HR (memory recall) is refused while measuring")])
        self.registers[:N_CUSTOMER_REGISTERS] = self._nv[:N_CUSTOMER_REGISTERS]
        return bytes([self._status()])

    def _cmd_hs(self, sel, data) -> bytes:
        if self._mode is not None:
            return bytes([self._status("HS (memory store) is refused while measuring")])
        self._nv[:N_CUSTOMER_REGISTERS] = self.registers[:N_CUSTOMER_REGISTERS]
        return bytes([self._status()])

    def _cmd_rr(self, sel, data) -> bytes:
        reg = data[1] >> 2
        value = self.registers[reg]
        return bytes([self._status(d_bits=0), value >> 8, value & 0xFF])

    def _cmd_wr(self, sel, data) -> bytes:
        reg = data[3] >> 2
        if reg >= N_CUSTOMER_REGISTERS:
            return bytes([self._status(f"register 0x{reg:02X} is Melexis's (read-only); "
                                       f"writable: 0x00..0x{N_CUSTOMER_REGISTERS - 1:02X}")])
        self.registers[reg] = (data[1] << 8) | data[2]
        return bytes([self._status()])

    def _cmd_rm(self, sel, data) -> bytes:
        self._update()
        n = _n_words(sel)
        if n == 0:
            return bytes([self._status("RM with zyxt = 0 reads nothing")])
        # Choice: not ready / nothing new -> ERROR, and the words of the previous result.
        if self._fresh:
            error = ""
        elif self._mode == "single":
            error = (f"conversion not finished: {1e3 * (self._t0 + self._tconv - self.now()):.3f}"
                     " ms left")
        elif self._mode in ("burst", "woc"):
            error = "no new conversion since the last RM"
        else:
            error = "no measurement was started (send SM, SB or SW first)"
        words = [self._words[c] for c, bit in zip("txyz", (SEL_T, SEL_X, SEL_Y, SEL_Z)) if sel & bit]
        if not error:
            self._fresh = False
            if self._mode == "single":
                self._mode = None  # single measurement done: back to idle
        out = bytearray([self._status(error, d_bits=n - 1)])
        for w in words:
            out += bytes([(w >> 8) & 0xFF, w & 0xFF])
        return bytes(out)

    # --- conversions -----------------------------------------------------------------
    def _update(self) -> None:
        """Bring the result registers up to the current time."""
        now = self.now()
        if self._mode == "single":
            if not self._done and now >= self._t0 + self._tconv:
                self._convert(self._t0)
                self._done = self._fresh = True
        elif self._mode in ("burst", "woc"):
            k = int(np.floor((now - self._t0 - self._tconv) / self._period + 1e-12))
            if k > self._last_index:
                self._last_index = k
                m = self._convert(self._t0 + k * self._period)
                self._fresh = self._mode == "burst" or self._woc_triggered(m)

    def _woc_triggered(self, m: Measurement) -> bool:
        """Wake-on-change: new data only when a channel moved past its threshold."""
        ref, now = self._woc_reference, np.append(m.counts, int(m.words["t"]))
        if ref is None:
            self._woc_reference = now
            return False
        th = [self.registers[REG_WOXY]] * 2 + [self.registers[REG_WOZ], self.registers[REG_WOT]]
        bits = (SEL_X, SEL_Y, SEL_Z, SEL_T)
        moved = any(self._sel & b and abs(int(a) - int(r)) > t
                    for a, r, t, b in zip(now, ref, th, bits))
        if moved:
            self._woc_reference = now
        return moved

    def _temperature_at(self, t: float) -> float:
        T = self._temperature
        return float(T(t) if callable(T) else T)

    def _convert(self, t_start: float) -> Measurement:
        """One conversion that started at ``t_start``; updates the result registers."""
        s, sel, tconv = self._settings, self._sel, self._tconv
        t_mid = t_start + 0.5 * tconv
        field = np.asarray(self._field_source(t_mid), dtype=float).reshape(3)
        noisy = field + self._rng.standard_normal(3) * s.noise_sd
        counts, sat = quantize(noisy, s)
        counts, sat = counts[0], sat[0]
        words = counts_to_raw_word(counts, s)
        if s.temperature_compensation:  # TCMP_EN: RES 0/1 words come out offset by 0x8000
            words = np.where(np.array(s.res_xyz) <= 1, (counts + 0x8000) & 0xFFFF, words)
        t_word = int(np.clip(temperature_to_counts(self._temperature_at(t_mid)), 0, 0xFFFF))
        measured = {"t": t_word, "x": int(words[0]), "y": int(words[1]), "z": int(words[2])}
        for c, bit in zip("txyz", (SEL_T, SEL_X, SEL_Y, SEL_Z)):
            if sel & bit:
                self._words[c] = measured[c]
        m = Measurement(t_start, t_start + tconv, field, counts, sat, dict(measured), s)
        self.history.append(m)
        self.last_measurement = m
        return m


_HANDLERS = {
    CMD_NOP: ("_cmd_nop", 1), CMD_SB: ("_cmd_sb", 1), CMD_SW: ("_cmd_sw", 1),
    CMD_SM: ("_cmd_sm", 1), CMD_RM: ("_cmd_rm", 1), CMD_RR: ("_cmd_rr", 2),
    CMD_WR: ("_cmd_wr", 4), CMD_EX: ("_cmd_ex", 1), CMD_HR: ("_cmd_hr", 1),
    CMD_HS: ("_cmd_hs", 1), CMD_RT: ("_cmd_rt", 1),
}


class EmulatedI2CBus:
    """An I2C bus speaking the ``busio.I2C`` protocol, routing transactions by address.

    Args:
        devices: emulators (anything with ``address``, ``write(bytes)``, ``read(n)``).
        frequency: SCL clock, Hz; used only for the transfer time below.
        transfer_clock: if given, every transaction lets its time on the wire pass on
            this clock (9 bit times per byte plus start/address), s; None: instant.

    As on CircuitPython, every transfer needs the lock (``try_lock``) and a missing
    address raises ``OSError`` (errno ENODEV).
    """

    def __init__(self, devices=(), frequency: float = 100_000, transfer_clock: Clock | None = None):
        self.frequency = float(frequency)
        self._transfer_clock = transfer_clock
        self._devices: dict[int, object] = {}
        self._locked = False
        self.transactions = 0
        for d in devices:
            self.attach(d)

    def attach(self, device) -> None:
        """Put ``device`` on the bus at ``device.address``."""
        if device.address in self._devices:
            raise ConfigError(f"I2C address 0x{device.address:02X} is already taken on this bus")
        self._devices[device.address] = device

    # --- busio.I2C ---------------------------------------------------------------------
    def try_lock(self) -> bool:
        if self._locked:
            return False
        self._locked = True
        return True

    def unlock(self) -> None:
        self._locked = False

    def deinit(self) -> None:
        self._locked = False

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.deinit()
        return False

    def scan(self) -> list[int]:
        self._require_lock()
        return sorted(self._devices)

    def writeto(self, address: int, buffer, *, start: int = 0, end: int | None = None) -> None:
        device = self._device(address)
        data = bytes(memoryview(buffer)[start:end])
        self._wire_time(len(data))
        device.write(data)

    def readfrom_into(self, address: int, buffer, *, start: int = 0, end: int | None = None) -> None:
        device = self._device(address)
        end = len(buffer) if end is None else end
        self._wire_time(end - start)
        buffer[start:end] = device.read(end - start)

    def writeto_then_readfrom(self, address: int, out_buffer, in_buffer, *, out_start: int = 0,
                              out_end: int | None = None, in_start: int = 0,
                              in_end: int | None = None) -> None:
        self.writeto(address, out_buffer, start=out_start, end=out_end)
        self.transactions -= 1  # one transaction with a repeated start
        self.readfrom_into(address, in_buffer, start=in_start, end=in_end)

    # --- helpers -------------------------------------------------------------------------
    def _require_lock(self) -> None:
        if not self._locked:
            raise RuntimeError("I2C function requires lock: call try_lock() first")

    def _device(self, address: int):
        self._require_lock()
        self.transactions += 1
        try:
            return self._devices[address]
        except KeyError:
            raise OSError(errno.ENODEV, f"no I2C device at address 0x{address:02X}") from None

    def _wire_time(self, n_bytes: int) -> None:
        if self._transfer_clock is not None:
            self._transfer_clock.sleep((n_bytes + 1) * 9 / self.frequency)


__all__ = ["MLX90393Emulator", "EmulatedI2CBus", "Measurement", "decode_conf", "encode_conf3"]
