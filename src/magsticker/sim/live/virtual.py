"""A virtual sensor device on a real pseudo-terminal, speaking the firmware's byte stream.

`VirtualSensorDevice` opens a pty in raw mode and writes to it exactly what the firmware
writes to USB serial: binary frames (docs/protocol.md) at the configured rate, nothing
else. Any serial client (``SerialMagnetometer``, ``miniterm``, a C program) opens
``device.port`` as if it were ``/dev/ttyACM0``. The field comes from a ``sample_source``
callable, quantized through the chip model, so the host sees what the chip would report.
``magsticker sim sensor SCENE`` runs one and prints ``port: PATH`` first.

Like the firmware, it reads SET-SETTINGS commands (docs/protocol.md "Commands") from the
port between two frames and obeys them: new chip settings and rate from the next frame
on, announced by a reply just before it.
"""

from __future__ import annotations

import contextlib
import os
import pty
import select
import sys
import termios
import threading
import time
import tty
from collections.abc import Callable, Mapping

import numpy as np

from ...errors import SensorError
from ...sensors.mlx90393 import MLX90393Settings
from ...sensors.protocol import (
    CommandDecoder,
    check_command,
    encode_frame,
    encode_reply,
    encode_settings,
    rate_to_mhz,
    sample_readings,
)

SampleSource = Callable[[float], object]

#: how late a virtual device may still send a frame, s: about the grouping a USB host's
#: polling gives a real board's frames; a frame later than this is skipped and counted
LATE_LIMIT = 0.025


def constant_source(field, temperature: float = 25.0, reference=None) -> SampleSource:
    """A source that always returns ``field`` (3,) T, ``temperature`` degC, ``reference`` (3,) T."""
    field = np.asarray(field, float)
    ref = None if reference is None else np.asarray(reference, float)
    return lambda t: (field, temperature, ref)


def _unpack(value):
    """(field, temperature, reference, ref_temperature, status) from what a source returned.

    A source returns ``(field, temperature)``, ``(field, temperature, reference)``,
    ``(field, temperature, reference, ref_temperature)`` or a mapping with the keys
    ``field``, ``temperature``, and optionally ``reference``, ``reference_temperature``,
    ``status`` (fields T, temperatures degC).
    """
    if isinstance(value, Mapping):
        return (value["field"], value.get("temperature", 25.0), value.get("reference"),
                value.get("reference_temperature"), int(value.get("status", 0)))
    v = tuple(value) + (None,) * (4 - len(value))
    return v[0], v[1], v[2], v[3], 0


class VirtualSensorDevice:
    """The firmware on a pseudo-terminal.

    Args:
        sample_source: ``f(t)`` with ``t`` the device time, s, returning the field (see
            :func:`_unpack` for the accepted shapes).
        rate_hz: frames per second, Hz.
        settings: chip settings (LSB, range; carried in every frame).
        link: optional path of a symlink to the pty (like socat's ``link=``), so the port
            keeps one name across :meth:`unplug` / :meth:`plug`.
        clock: monotonic clock, s.
        tx_buffer: bytes the device may queue beyond what the port holds when nobody reads
            (a USB CDC endpoint's few hundred); beyond it frames are dropped (their seq
            numbers still advance, so the host counts them), never sent late in a burst.
            Frames the writer thread would send more than :data:`LATE_LIMIT` late (the
            host starved it) are skipped the same way (:attr:`frames_late`): the device
            keeps its own clock's rate and never makes up for a stall in a burst.
        commands: obey the host's commands; False plays firmware older than commands
            (it never reads the port).

    The rate given here is not checked against the chip's conversion time, so transport
    stress tests can run faster than a real chip (1 kHz); the frames carry ``settings``.
    A command is checked by the chip model (a rate up to 1 / conversion time).
    ``settings`` and ``rate_hz`` are the ones in effect.
    """

    def __init__(self, sample_source: SampleSource, rate_hz: float = 100.0,
                 settings: MLX90393Settings | None = None, link: str | None = None,
                 clock: Callable[[], float] = time.monotonic, tx_buffer: int = 1024,
                 commands: bool = True):
        if not rate_hz > 0:
            raise SensorError(f"virtual sensor rate_hz must be > 0 Hz; instead received {rate_hz!r}")
        self.source, self.rate_hz = sample_source, float(rate_hz)
        self.settings = settings or MLX90393Settings()
        self.link, self._clock, self._tx_buffer = link, clock, tx_buffer
        self._master = self._slave = -1
        self._pending = bytearray()
        self.commands = commands
        self._commands = CommandDecoder()
        self.replies: list[bytes] = []  #: every reply sent, in order
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.seq = 0
        self.frames_written = 0  #: frames queued for the port (sent, or in the tx buffer)
        self.frames_dropped = 0  #: frames not written because the tx buffer was full
        #: frames skipped because the device's thread ran more than ``late_limit`` late (the host
        #: starved it): never made up in a burst; their seq numbers advance all the same
        self.frames_late = 0
        #: how late a frame may still go out, s; later ones are skipped (``frames_late``)
        self.late_limit = LATE_LIMIT
        self.error: BaseException | None = None
        #: monotonic time, s, of device time 0: frame k is made at ``t0 + device_time``
        self.t0 = float("nan")

    # ------------------------------------------------------------ lifecycle
    @property
    def port(self) -> str:
        """The tty path to open (the symlink if one was asked for)."""
        if self._slave < 0:
            raise SensorError("the virtual sensor is not running: call start()")
        return self.link or os.ttyname(self._slave)

    def start(self) -> VirtualSensorDevice:
        """Open the pty and start writing frames."""
        self.plug(restart=False)
        return self

    def plug(self, restart: bool = True) -> None:
        """Open a new pty (the port appears); ``restart`` resets seq and device time."""
        if self._thread is not None:
            return
        self._master, self._slave = pty.openpty()
        tty.setraw(self._slave)
        termios.tcflush(self._slave, termios.TCIOFLUSH)
        os.set_blocking(self._master, False)
        if self.link:
            tmp = f"{self.link}.{os.getpid()}.tmp"
            os.symlink(os.ttyname(self._slave), tmp)
            os.replace(tmp, self.link)
        if restart:
            self.seq = 0
        self._pending.clear()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="virtual-sensor", daemon=True)
        self._thread.start()

    def stop_writing(self, drain_timeout: float = 1.0) -> None:
        """Stop making frames but keep the port open; wait up to ``drain_timeout`` s for
        the queued bytes to go out, so everything counted as written can be read."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        end = self._clock() + drain_timeout
        while self._master >= 0 and self._pending and self._clock() < end:
            select.select([], [self._master], [], max(end - self._clock(), 0.0))
            self._flush()

    def unplug(self) -> None:
        """Stop and close the pty: the port vanishes, as when the cable is pulled."""
        self.stop_writing()
        for fd in (self._master, self._slave):
            if fd >= 0:
                os.close(fd)
        self._master = self._slave = -1
        if self.link and os.path.islink(self.link):
            os.unlink(self.link)

    stop = unplug

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.unplug()
        return False

    # ------------------------------------------------------------ writer
    def _run(self) -> None:
        t0 = self.t0 = self._clock()
        base, k = t0, 0  # frame k of the current schedule is due at base + k / rate
        try:
            while not self._stop.is_set():
                due = base + k / self.rate_hz
                wait = due - self._clock()
                if wait > 0 and self._stop.wait(wait):
                    break
                missed = int(-wait * self.rate_hz) if -wait > self.late_limit else 0
                if missed > 0:  # the thread ran late: skip those slots, do not burst them out
                    k, self.seq, self.frames_late = k + missed, self.seq + missed, self.frames_late + missed
                    due = base + k / self.rate_hz
                if self.commands and self.obey_commands():  # a new schedule from now
                    base, k = max(due, self._clock()), 0
                    due = base
                self._emit(due - t0)
                k += 1
        except BaseException as e:
            self.error = e

    def read_host(self, limit: int = 4096) -> bytes:
        """What the host wrote to the port since the last call, without waiting."""
        try:
            return os.read(self._master, limit)
        except OSError:  # nothing there (EAGAIN), or the host side is closed (EIO)
            return b""

    def obey_commands(self) -> bool:
        """Apply the commands that arrived (call it between two frames); True if the
        settings changed. Each command is answered before the next frame."""
        changed = False
        for cmd in self._commands.feed(self.read_host()):
            status, new = check_command(cmd)
            if new is not None:
                self.settings, self.rate_hz, changed = new, new.rate_hz, True
            reply = encode_reply(cmd.command, cmd.token, status, encode_settings(self.settings),
                                 rate_to_mhz(self.rate_hz), self.seq)
            self.replies.append(reply)
            self._pending += reply  # never dropped: the host waits for it
            self._flush()
        return changed

    def _emit(self, t: float) -> None:
        field, temp, ref, ref_temp, status = _unpack(self.source(t))
        readings = sample_readings(field, temp, self.settings, reference=ref,
                                   ref_temperature=ref_temp, status=status)
        frame = encode_frame(self.seq, int(round(t * 1e6)), self.settings, readings)
        self.seq += 1
        self.queue_frame(frame)

    def queue_frame(self, frame: bytes) -> bool:
        """Queue one encoded frame (or reply) for the port (a subclass's writer loop calls
        this); False if the tx buffer is full and it was dropped (and counted)."""
        self._flush()  # first make room: the host may have read since the last frame
        if len(self._pending) + len(frame) > self._tx_buffer:
            self.frames_dropped += 1
            return False
        self._pending += frame
        self.frames_written += 1
        self._flush()
        return True

    def _flush(self) -> None:
        try:
            n = os.write(self._master, self._pending)
        except BlockingIOError:
            return
        del self._pending[:n]


def serve(device: VirtualSensorDevice, duration: float | None = None, out=None) -> None:
    """Run ``device``, print ``port: PATH`` first, until ``duration`` s pass or Ctrl-C."""
    out = out or sys.stdout
    with device:
        print(f"port: {device.port}", file=out, flush=True)
        stop = threading.Event()
        with contextlib.suppress(KeyboardInterrupt):
            stop.wait(duration)
        if device.error is not None:
            raise SensorError(f"virtual sensor failed: {device.error}") from device.error


__all__ = ["VirtualSensorDevice", "constant_source", "serve"]
