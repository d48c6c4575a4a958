"""`ReplayMagnetometer`: a recording (sensors/recording.py) played back as a magnetometer.

``speed="recorded"`` (or a number, a speed factor) releases each sample when as much time
has passed since :meth:`connect` as had passed in the recording, and restamps it on this
clock, so code that waits on a live sensor runs unchanged. ``speed="full"`` releases
samples as fast as they are asked for and keeps their recorded timestamps; :meth:`now`
is then the time of the last sample delivered.
"""

from __future__ import annotations

import bisect
import json
import os
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import IO, Any

import numpy as np

from ..errors import SensorError, SensorTimeout
from ..robots.base import PoseTrace
from .base import Magnetometer, Sample, SensorStats
from .cut_short import open_reader
from .recording import POSE_TOPIC, SAMPLE_TOPIC


def _reader(f: IO[bytes]) -> Any:
    """An MCAP reader of ``f`` (the mcap package ships no type information); a file whose
    recorder was killed is read up to its last complete chunk."""
    return open_reader(f)


def _sample_from_json(m: dict[str, Any]) -> Sample:
    ref = m.get("reference_T")
    dev = m.get("device_time_s")
    return Sample(t=float(m["t"]), field=np.asarray(m["field_T"], float),
                  temperature=float("nan") if m.get("temperature_C") is None else float(m["temperature_C"]),
                  saturated=bool(m.get("saturated", False)), seq=int(m.get("seq", -1)),
                  device_time=float("nan") if dev is None else float(dev),
                  reference=None if ref is None else np.asarray(ref, float))


def load_recording(path: str | os.PathLike[str]) -> tuple[list[Sample], PoseTrace | None, dict[str, dict[str, str]]]:
    """Samples (oldest first), the pose trace (None if no poses) and the metadata of a file."""
    path = Path(path)
    samples: list[Sample] = []
    times: list[float] = []
    pos: list[list[float]] = []
    quat: list[list[float]] = []
    try:
        with open(path, "rb") as f:
            reader = _reader(f)
            meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            for _, channel, msg in reader.iter_messages(topics=[SAMPLE_TOPIC, POSE_TOPIC]):
                m = json.loads(msg.data)
                if channel.topic == SAMPLE_TOPIC:
                    samples.append(_sample_from_json(m))
                else:
                    p, q = m["pose"]["position"], m["pose"]["orientation"]
                    times.append(float(m["t"]) if "t" in m else msg.log_time * 1e-9)
                    pos.append([p["x"], p["y"], p["z"]])
                    quat.append([q["x"], q["y"], q["z"], q["w"]])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise SensorError(f"{path}: not a readable magsticker recording ({e})") from e
    except Exception as e:  # the mcap package's own errors (bad magic, bad CRC...)
        if type(e).__module__.startswith("mcap"):
            raise SensorError(f"{path}: not a readable MCAP recording ({e})") from e
        raise
    trace = None
    if times:
        from scipy.spatial.transform import Rotation

        trace = PoseTrace(np.array(times), np.array(pos, float), Rotation.from_quat(quat).as_matrix())
    return samples, trace, meta


class ReplayMagnetometer(Magnetometer):
    """A recording played back through the `Magnetometer` interface.

    Args:
        path: an MCAP file written by :class:`~magsticker.sensors.recording.Recorder`.
        speed: "recorded" (real time), a positive factor (2.0 = twice as fast) or "full".
        clock: monotonic clock, s (used at recorded speed).
    """

    stats: SensorStats

    def __init__(self, path: str | os.PathLike[str], speed: str | float = "recorded",
                 clock: Callable[[], float] = time.monotonic):
        if speed == "recorded":
            factor = 1.0
        elif speed == "full":
            factor = float("inf")
        elif isinstance(speed, (int, float)) and speed > 0:
            factor = float(speed)
        else:
            raise SensorError(f"replay speed must be 'recorded', 'full' or a positive factor; "
                              f"instead received {speed!r}")
        self.path, self.factor, self._clock = Path(path), factor, clock
        self._samples, self.poses, self.metadata = load_recording(path)
        if not self._samples:
            raise SensorError(f"{self.path}: the recording holds no samples on {SAMPLE_TOPIC}")
        t_first = self._samples[0].t
        self._offsets = [s.t - t_first for s in self._samples]  # s after the first sample
        self.recorded_stats = self.metadata.get("magsticker.stats", {})
        self.stats = SensorStats()
        self._next = 0
        self._t0: float | None = None

    @property
    def full_speed(self) -> bool:
        return self.factor == float("inf")

    def connect(self) -> None:
        self._restart()

    def _restart(self) -> float:
        """Start playing from the first sample now; the start time, s."""
        t0 = self._t0 = self._clock()
        self._next = 0
        return t0

    def _start(self) -> float:
        return self._restart() if self._t0 is None else self._t0

    def _due(self, k: int) -> float:
        return self._start() + self._offsets[k] / self.factor

    def _released(self) -> int:
        """How many samples have been released by now."""
        if self.full_speed:
            return self._next
        elapsed = (self._clock() - self._start()) * self.factor
        return bisect.bisect_right(self._offsets, elapsed)

    def _deliver(self, k: int) -> Sample:
        s = self._samples[k]
        self.stats.received += 1
        self.stats.saturated += s.saturated
        return s if self.full_speed else replace(s, t=self._due(k))

    def read(self, timeout: float = 1.0) -> Sample:
        self._start()
        k = self._next
        if k >= len(self._samples):
            raise SensorError(f"replay of {self.path} ended after {len(self._samples)} samples")
        if not self.full_speed:
            wait = self._due(k) - self._clock()
            if wait > timeout:
                time.sleep(max(timeout, 0.0))
                raise SensorTimeout(f"replay of {self.path}: no sample within {timeout:g} s")
            if wait > 0:
                time.sleep(wait)
        self._next = k + 1
        return self._deliver(k)

    def read_available(self) -> list[Sample]:
        """Released samples not yet read; at full speed, every remaining sample."""
        self._start()
        end = len(self._samples) if self.full_speed else self._released()
        out = [self._deliver(k) for k in range(self._next, end)]
        self._next = max(self._next, end)
        return out

    def latest(self) -> Sample | None:
        n = self._released()
        if n == 0:
            return None
        s = self._samples[n - 1]
        return s if self.full_speed else replace(s, t=self._due(n - 1))

    def now(self) -> float:
        if self.full_speed:
            return self._samples[max(self._next - 1, 0)].t
        return self._clock()

    def __len__(self) -> int:
        return len(self._samples)


__all__ = ["ReplayMagnetometer", "load_recording"]
