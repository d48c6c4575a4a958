"""`SerialMagnetometer`: the fingertip chip through the microcontroller's serial stream.

Any pyserial URL opens it: ``/dev/ttyACM0``, ``loop://``, ``hwgrep://239A:801E``,
``socket://host:port``, ``spy:///dev/ttyACM0``. A reader thread only moves bytes through
the decoder (binary frames, or the authors' text lines) into a ring buffer and keeps the
newest sample behind a lock, stamped on arrival with the monotonic clock shared with the
arm. If the port vanishes (cable pulled) the thread reopens it until it reappears. An
exception in the thread is stored and raised to the caller on every call after it.

:meth:`SerialMagnetometer.configure` switches the chip's settings while it streams: it
writes a SET-SETTINGS command (docs/protocol.md "Commands") and waits for the device's
reply, which comes between the last frame measured with the old settings and the first
measured with the new ones. ``settings`` also follows the settings the frames carry.
"""

from __future__ import annotations

import collections
import contextlib
import functools
import threading
import time
from collections.abc import Callable
from dataclasses import replace

import serial

from ..errors import SensorError, SensorTimeout
from .base import Magnetometer, Sample, SensorStats
from .clock_map import DeviceClockMapper
from .mlx90393 import MLX90393Settings
from .protocol import (
    Frame,
    FrameDecoder,
    Reply,
    TextLineDecoder,
    TextRecord,
    decode_settings,
    encode_set_settings,
    frames_to_samples,
    text_record_to_sample,
)

FORMATS = ("auto", "binary", "text")


@functools.lru_cache(maxsize=64)
def _conversion_time(settings_raw: bytes) -> float:
    """Conversion time (s) of the settings a frame carries."""
    return decode_settings(settings_raw).conversion_time


def _drain_backlog(port: serial.SerialBase, clock: Callable[[], float], quiet: float = 0.002,
                   limit: float = 0.1) -> bytes:
    """What waited in a just-opened port (a device that streamed while no host read it:
    those samples are not the field now). It stops once the port has been empty for
    ``quiet`` s, or after ``limit`` s: a backlog drains at memory speed, a live stream at
    its rate, so at most ``limit`` s of fresh samples can be lost with it."""
    stale, end = bytearray(), clock() + limit
    while clock() < end:
        n = port.in_waiting
        if not n:
            time.sleep(quiet)
            if not port.in_waiting:
                break
            continue
        stale += port.read(n)
    return bytes(stale)


class SerialMagnetometer(Magnetometer):
    """A magnetometer streaming over a serial port.

    Args:
        url: a pyserial port name or URL.
        baudrate: bits/s (USB CDC ignores it; the authors' text firmware uses 115200 for
            one chip, 250000 for two).
        format: "binary" (docs/protocol.md frames), "text" (the authors' ASCII lines) or
            "auto" (whichever decodes first).
        buffer: ring buffer size, samples; older unread samples are discarded and counted
            as ``overflowed``.
        clock: the monotonic clock shared with the arm, s.
        reconnect: reopen the port after it vanishes; if False, the loss is an error.
        reconnect_interval: wait between attempts to reopen, s.
        text_settings: chip settings behind a text stream (for its saturation flag).
        rate_hz: nominal sample rate, Hz (the confirmed one after :meth:`configure`).

    ``settings`` is the chip settings of the newest frames (None before the first), with
    ``rate_hz`` as their rate; for a text stream, ``text_settings``.
    """

    def __init__(self, url: str, baudrate: int = 115200, format: str = "auto", buffer: int = 4096,
                 clock: Callable[[], float] = time.monotonic, reconnect: bool = True,
                 reconnect_interval: float = 0.2, text_settings: MLX90393Settings | None = None,
                 rate_hz: float = 100.0):
        if format not in FORMATS:
            raise SensorError(f"SerialMagnetometer format must be one of {FORMATS}; "
                              f"instead received {format!r}")
        if buffer < 1:
            raise SensorError(f"SerialMagnetometer buffer must be >= 1 sample; instead received {buffer}")
        self.url, self.baudrate, self.format = url, baudrate, format
        self.rate_hz = rate_hz
        self._clock = clock
        self._reconnect, self._reconnect_interval = reconnect, reconnect_interval
        self._binary = FrameDecoder()
        self._clock_map = DeviceClockMapper()
        self._text = TextLineDecoder(settings=text_settings)
        self._ring: collections.deque[Sample] = collections.deque(maxlen=buffer)
        self._cond = threading.Condition()
        self._latest: Sample | None = None
        self._stats = SensorStats()
        self._error: BaseException | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._port: serial.SerialBase | None = None
        self._text_seq = 0
        self.connected_since = float("nan")  #: s, when the port was last (re)opened
        self.settings = text_settings
        self._settings_raw: bytes | None = None  # the settings bytes of the newest frames
        self._token = 0  # of the last command sent
        self._pending: int | None = None  # token of the command configure() waits for
        self._reply: Reply | None = None
        self._fresh_from = 0  # stats.received when the awaited command was applied
        self.stray_replies = 0  #: replies to no pending command (late, or to another host)

    # ------------------------------------------------------------ lifecycle
    def connect(self) -> None:
        """Open the port (SensorError naming the URL if it cannot) and start the reader."""
        if self._thread is not None:
            return
        try:
            self._port = self._open()
            self._discard(_drain_backlog(self._port, self._clock))
        except (serial.SerialException, OSError, ValueError) as e:
            raise SensorError(f"cannot open magnetometer port {self.url!r}: {e}") from e
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"mag-reader {self.url}", daemon=True)
        self._thread.start()

    def disconnect(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._close_port()

    @property
    def transport(self) -> serial.SerialBase | None:
        """The open pyserial port (``loop://`` tests write into it)."""
        return self._port

    def _open(self) -> serial.SerialBase:
        port = serial.serial_for_url(self.url, baudrate=self.baudrate, timeout=0.05)
        self.connected_since = self._clock()
        return port

    def _close_port(self) -> None:
        port, self._port = self._port, None
        if port is not None:
            with contextlib.suppress(serial.SerialException, OSError):
                port.close()

    # ------------------------------------------------------------ reader thread
    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                if self._port is None and not self._try_reopen():
                    continue
                port = self._port
                if port is None:  # closed from another thread meanwhile
                    continue
                try:
                    data = port.read(port.in_waiting or 1)
                except (serial.SerialException, OSError, TypeError) as e:
                    # TypeError: pyserial's posix read after a close from another thread
                    self._lost(e)
                    continue
                if data:
                    self._ingest(data, self._clock())
        except BaseException as e:
            with self._cond:
                self._error = e
                self._cond.notify_all()

    def _lost(self, e: BaseException) -> None:
        self._close_port()
        self._ingest_frames(self._binary.flush(), self._clock())
        if not self._reconnect:
            raise SensorError(f"magnetometer port {self.url!r} failed: {e}") from e

    def _try_reopen(self) -> bool:
        if self._stop.wait(self._reconnect_interval):
            return False
        try:
            self._port = self._open()
            self._binary.reset_sequence()  # a replugged device counts from 0: no gap; what waited is stale
            self._discard(_drain_backlog(self._port, self._clock))
        except (serial.SerialException, OSError):
            self._close_port()
            return False
        with self._cond:
            self._stats.reconnects += 1
        return True

    def _ingest(self, data: bytes, t: float) -> None:
        fmt = self.format
        if fmt in ("auto", "binary"):
            frames: list[Frame] = []
            for item in self._binary.feed_all(data):
                if isinstance(item, Reply):  # the frames before it were measured with the old settings
                    self._ingest_frames(frames, t)
                    self._on_reply(item)
                    frames = []
                else:
                    frames.append(item)
            if self._binary.stats.frames and fmt == "auto":
                self.format = "binary"
            self._ingest_frames(frames, t)
        if fmt in ("auto", "text"):
            recs = self._text.feed(data)
            if recs and fmt == "auto":
                self.format = "text"
            self._ingest_samples([self._text_sample(r, t) for r in recs])

    def _discard(self, backlog: bytes) -> None:
        """Decode what waited in the port and count it as stale, delivering none of it; a
        frame cut at the end of the backlog completes with the next read."""
        n = 0
        if self.format in ("auto", "binary"):
            n += sum(1 for item in self._binary.feed_all(backlog) if not isinstance(item, Reply))
        if self.format in ("auto", "text"):
            n += len(self._text.feed(backlog))
        with self._cond:
            self._stats.stale += n

    def _text_sample(self, rec: TextRecord, t: float) -> Sample:
        self._text_seq += 1
        return text_record_to_sample(rec, t, self._text.is_saturated(rec), self._text_seq - 1)

    def _ingest_frames(self, frames: list[Frame], t: float) -> None:
        if frames:
            samples = frames_to_samples(frames, t)
            out = []
            for f in frames:
                # Frames that arrive together were sent apart: the newest bounds the delay.
                self._clock_map.update(f.device_time_us * 1e-6, t)
            for f, smp in zip(frames, samples):
                conv = _conversion_time(f.settings_raw)
                out.append(replace(smp, t_measured=self._clock_map.measured_at(f.device_time_us * 1e-6, conv)))
            self._ingest_samples(out)
        with self._cond:
            if frames and frames[-1].settings_raw != self._settings_raw:
                self._track(frames[-1].settings_raw)
            self._sync_stats()

    def _track(self, raw: bytes, rate_hz: float | None = None) -> None:
        """``settings`` from a frame's settings bytes: at ``rate_hz`` (a reply's, which
        becomes ``rate_hz`` too), else at the nominal rate, at most what the settings
        allow. Call with the lock held."""
        s = decode_settings(raw)
        if rate_hz is not None:
            self.rate_hz = rate_hz
        self.settings = replace(s, rate_hz=min(self.rate_hz, s.max_rate_hz))
        self._settings_raw = raw

    def _on_reply(self, reply: Reply) -> None:
        with self._cond:
            if reply.applied:
                self._track(reply.settings_raw, reply.rate_hz)
            if reply.token != self._pending or self._reply is not None:
                self.stray_replies += 1
                return
            self._reply = reply
            if reply.applied:  # everything buffered was measured before the switch
                self._ring.clear()
                self._latest = None
                self._fresh_from = self._stats.received
            self._cond.notify_all()

    def _ingest_samples(self, samples: list[Sample]) -> None:
        with self._cond:
            st = self._stats
            for s in samples:
                if len(self._ring) == self._ring.maxlen:
                    st.overflowed += 1
                self._ring.append(s)
                st.received += 1
                st.saturated += s.saturated
            if samples:
                self._latest = samples[-1]
                self._cond.notify_all()
            self._sync_stats()

    def _sync_stats(self) -> None:
        b, st = self._binary.stats, self._stats
        st.dropped, st.corrupt, st.out_of_order = b.dropped, b.corrupt, b.out_of_order
        st.garbage_bytes = (b.garbage_bytes if self.format == "binary"
                            else self._text.stats.garbage_bytes if self.format == "text"
                            else min(b.garbage_bytes, self._text.stats.garbage_bytes))
        if self.format == "text":
            st.corrupt = self._text.stats.garbage_lines

    # ------------------------------------------------------------ Magnetometer
    def _check(self) -> None:
        if self._error is not None:
            raise SensorError(f"magnetometer reader for {self.url!r} failed: {self._error}") from self._error
        if self._thread is None:
            raise SensorError(f"magnetometer {self.url!r} is not connected: call connect() "
                              "or use it in a with block")

    def read(self, timeout: float = 1.0) -> Sample:
        with self._cond:
            self._cond.wait_for(lambda: self._ring or self._error is not None, timeout)
            self._check()
            if self._ring:
                return self._ring.popleft()
            st = self._stats
        state = "the port is gone, reopening" if self._port is None else "the port is open"
        raise SensorTimeout(
            f"no sample from {self.url!r} within {timeout:g} s ({state}; received {st.received}, "
            f"corrupt {st.corrupt}, garbage {st.garbage_bytes} bytes: check the cable, the "
            "baud rate and that the firmware speaks docs/protocol.md)")

    def read_available(self) -> list[Sample]:
        with self._cond:
            self._check()
            out = list(self._ring)
            self._ring.clear()
        return out

    def latest(self) -> Sample | None:
        with self._cond:
            self._check()
            return self._latest

    def configure(self, settings: MLX90393Settings, timeout: float = 1.0) -> None:  # one handshake, one deadline
        """Switch the chip to ``settings`` (and ``settings.rate_hz``) while it streams.

        Sends SET-SETTINGS (docs/protocol.md "Commands"; the device's temperature
        oversampling OSR2 is kept) and waits up to ``timeout`` s in all for the reply and
        the first sample measured with the new settings. On return ``settings`` is
        ``settings`` and ``rate_hz`` its rate; the samples measured before the switch and
        not yet read are discarded (they count as read). :class:`SensorError`, the old
        settings staying, if the stream is the authors' text format (no commands), the
        device refuses (saying why), or no reply comes (firmware without commands).
        """
        if not isinstance(settings, MLX90393Settings):
            raise SensorError(f"configure takes MLX90393Settings; instead received {settings!r}")
        if settings.temperature_compensation:
            raise SensorError("the firmware runs the chip with TCMP_EN 0; temperature_compensation "
                              "cannot be switched on from the host")
        end = time.monotonic() + timeout
        self._check()
        with self._cond:
            self._cond.wait_for(lambda: self.format != "auto" or self._error is not None, timeout)
            self._check()
            if self.format == "text":
                raise SensorError(
                    f"{self.url!r} streams the authors' text lines, which carry no commands: its "
                    "chip settings cannot be changed from the host (flash this repository's "
                    "firmware/, binary format, to switch them while streaming)")
            if self.format == "auto":
                raise SensorError(f"nothing decodable arrived from {self.url!r} within {timeout:g} s: "
                                  "cannot send settings to a device that does not stream")
            self._token = token = self._token % 255 + 1
            self._pending, self._reply = token, None
            raw = self._settings_raw
            frames0 = self._binary.stats.frames
            port = self._port
        try:
            if port is None:
                raise serial.SerialException("the port is gone, reopening")
            port.write(encode_set_settings(settings, token, osr2=raw[2] >> 5 & 3 if raw else 0))
            port.flush()
            with self._cond:
                self._cond.wait_for(lambda: self._reply is not None or self._error is not None,
                                    max(end - time.monotonic(), 0.0))
                self._check()
                reply = self._reply
                if reply is None:
                    raise SensorError(self._no_reply(timeout, self._binary.stats.frames - frames0))
                if not reply.applied:
                    raise SensorError(f"{self.url!r} refused {settings.describe()}: {reply.reason}; "
                                      f"it keeps {self.settings.describe() if self.settings else 'its settings'}")
                # _on_reply tracked what the device confirmed; it is what was asked, up to the
                # mHz of the rate on the wire: keep the caller's exact value
                if (replace(self.settings, rate_hz=settings.rate_hz) == settings
                        and abs(self.rate_hz - settings.rate_hz) < 1e-3):
                    self.settings, self.rate_hz = settings, settings.rate_hz
                if not self._cond.wait_for(lambda: self._stats.received > self._fresh_from
                                           or self._error is not None, max(end - time.monotonic(), 0.0)):
                    raise SensorError(f"{self.url!r} applied {settings.describe()} but sent no sample "
                                      f"with them within {timeout:g} s")
                self._check()
        except (serial.SerialException, OSError) as e:
            raise SensorError(f"cannot send settings to {self.url!r}: {e}") from e
        finally:
            with self._cond:
                self._pending = None

    def _no_reply(self, timeout: float, frames: int) -> str:
        if frames:
            return (f"no reply to the settings command from {self.url!r} within {timeout:g} s while "
                    f"{frames} frames arrived: its firmware does not take commands (older than "
                    "magsticker-fw 1.1); reflash firmware/ (firmware/README.md). The settings are "
                    "unchanged")
        return (f"no reply to the settings command and no frame from {self.url!r} within "
                f"{timeout:g} s: is the device still streaming?")

    @property
    def stats(self) -> SensorStats:
        """A consistent snapshot of the counts."""
        with self._cond:
            return replace(self._stats)

    def now(self) -> float:
        return self._clock()


__all__ = ["SerialMagnetometer"]
