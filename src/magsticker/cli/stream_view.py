"""A live terminal view of a magnetometer, for ``magsticker stream --port URL``.

Shows the three axes in uT (and the reference chip if present), a sparkline of each
axis over the last seconds, the measured rate, and the drop / corrupt / error counts.
"""

from __future__ import annotations

import collections
import sys
import threading

import numpy as np

from ..errors import SensorTimeout
from ..sensors.base import Magnetometer, Sample, SensorStats

BLOCKS = "▁▂▃▄▅▆▇█"


def sparkline(values, width: int = 40) -> str:
    """A one-line plot of the last ``width`` values (any unit), scaled to their range."""
    v = np.asarray(list(values)[-width:], float)
    if v.size == 0:
        return ""
    lo, hi = float(v.min()), float(v.max())
    if hi - lo < 1e-12:
        return BLOCKS[len(BLOCKS) // 2] * v.size
    idx = np.round((v - lo) / (hi - lo) * (len(BLOCKS) - 1)).astype(int)
    return "".join(BLOCKS[i] for i in idx)


class StreamState:
    """What the view shows: recent samples, the rate, the counts. Pure; testable."""

    def __init__(self, history: int = 200):
        self.fields: collections.deque = collections.deque(maxlen=history)
        self.times: collections.deque = collections.deque(maxlen=history)
        self.last: Sample | None = None
        self.errors = 0
        self.last_error = ""

    def add(self, samples: list[Sample]) -> None:
        for s in samples:
            self.fields.append(s.field)
            self.times.append(s.t)
            self.last = s

    @property
    def rate_hz(self) -> float:
        """Sample rate over the history, Hz (0 until two samples)."""
        if len(self.times) < 2 or self.times[-1] <= self.times[0]:
            return 0.0
        return (len(self.times) - 1) / (self.times[-1] - self.times[0])

    def table(self, stats: SensorStats, title: str = "magsticker stream"):
        from rich.table import Table

        t = Table(title=title, expand=False)
        t.add_column("axis")
        t.add_column("fingertip uT", justify="right")
        t.add_column("reference uT", justify="right")
        t.add_column("last samples")
        s = self.last
        hist = np.array(self.fields) * 1e6 if self.fields else np.zeros((0, 3))
        for k, name in enumerate("xyz"):
            tip = f"{s.field[k] * 1e6:9.2f}" if s is not None else "-"
            ref = f"{s.reference[k] * 1e6:9.2f}" if s is not None and s.reference is not None else "-"
            t.add_row(name, tip, ref, sparkline(hist[:, k]) if len(hist) else "")
        if s is not None:
            t.add_row("|B|", f"{np.linalg.norm(s.field) * 1e6:9.2f}", "", "")
        flags = "SATURATED" if s is not None and s.saturated else ""
        t.caption = (f"{self.rate_hz:6.1f} Hz  received {stats.received}  dropped {stats.dropped}  "
                     f"corrupt {stats.corrupt}  overflowed {stats.overflowed}  "
                     f"reconnects {stats.reconnects}  errors {self.errors} {flags}"
                     + (f"\nlast error: {self.last_error}" if self.last_error else ""))
        return t


def run_stream(mag: Magnetometer, duration: float | None = None, refresh_hz: float = 10.0,
               console=None, stop: threading.Event | None = None, plain: bool | None = None) -> SensorStats:
    """Show ``mag`` (connected) until ``duration`` s pass, ``stop`` is set or Ctrl-C.

    On a terminal, a live table; otherwise (``plain``, default: stdout is not a terminal)
    one line per sample a script can parse, after a ``#`` header: host time s, x, y, z and
    |B| in uT, the sequence number and a saturation flag. A read that times out counts as
    an error and the stream goes on (the sensor may come back); other sensor errors end it.
    Returns the magnetometer's stats at the end.
    """
    stop = stop or threading.Event()
    end = None if duration is None else mag.now() + duration
    period = 1.0 / refresh_hz
    if plain is None:
        plain = not sys.stdout.isatty()
    view = _PlainView() if plain else _LiveView(console, refresh_hz)
    with view:
        try:
            while not stop.is_set() and (end is None or mag.now() < end):
                try:
                    view.add([mag.read(timeout=period)] + mag.read_available())
                except SensorTimeout as e:
                    view.error(str(e))
                view.show(mag.stats)
        except KeyboardInterrupt:
            pass
    return mag.stats


class _LiveView:
    """The rich table, redrawn in place."""

    def __init__(self, console, refresh_hz: float):
        from rich.live import Live

        self.state = StreamState()
        self._live = Live(self.state.table(SensorStats()), console=console, refresh_per_second=refresh_hz)

    def __enter__(self):
        self._live.__enter__()
        return self

    def __exit__(self, *exc):
        self._live.__exit__(*exc)
        print(flush=True)  # the summary that follows starts on a line of its own

    def add(self, samples: list[Sample]) -> None:
        self.state.add(samples)

    def error(self, text: str) -> None:
        self.state.errors += 1
        self.state.last_error = text

    def show(self, stats: SensorStats) -> None:
        self._live.update(self.state.table(stats))


class _PlainView:
    """One line per sample on stdout, flushed, for pipes and files."""

    HEADER = "# t_s x_uT y_uT z_uT norm_uT seq saturated"

    def __enter__(self):
        print(self.HEADER, flush=True)
        return self

    def __exit__(self, *exc):
        return None

    def add(self, samples: list[Sample]) -> None:
        for s in samples:
            b = s.field * 1e6
            print(f"{s.t:.6f} {b[0]:.3f} {b[1]:.3f} {b[2]:.3f} {np.linalg.norm(b):.3f} {s.seq} "
                  f"{int(bool(s.saturated))}", flush=True)

    def error(self, text: str) -> None:
        print(f"# {text}", flush=True)

    def show(self, stats: SensorStats) -> None:
        return None


__all__ = ["run_stream", "sparkline", "StreamState"]
