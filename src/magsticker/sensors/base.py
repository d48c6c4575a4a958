"""The `Magnetometer` interface and the `Sample` it delivers.

Every backend (simulated, serial, replay, emulator) implements this, so the
estimators never know which world they are in. Fields are tesla in the chip's
own frame; timestamps are seconds on the clock shared with the arm.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..device import Device
from ..errors import SensorError, StaleDataError

if TYPE_CHECKING:
    from .mlx90393 import MLX90393Settings


@dataclass(frozen=True)
class Sample:
    """One reading of the fingertip chip.

    Attributes:
        t: host timestamp, s, on the clock shared with the arm (when the sample
            arrived, not when the chip measured it).
        field: (3,) flux density in the chip frame, T.
        temperature: chip temperature, degC.
        saturated: True if any axis hit the end of its range (the value is then
            not the field; estimators must not use it).
        seq: sequence number from the device, -1 if unknown.
        device_time: device timestamp, s, NaN if unknown.
        reference: (3,) field of the optional reference chip, T, or None.
        t_measured: host-clock estimate of when the chip measured (the middle of its
            conversion), s, from the device's own timestamps (sensors/clock_map.py); NaN
            when the backend cannot tell (then pairing uses ``t`` minus a believed latency).
    """

    t: float
    field: np.ndarray
    temperature: float = 25.0
    saturated: bool = False
    seq: int = -1
    device_time: float = float("nan")
    reference: np.ndarray | None = None
    t_measured: float = float("nan")


@dataclass
class SensorStats:
    """Counts of everything that happened on the way from the chip to the caller."""

    received: int = 0
    dropped: int = 0  #: sequence gaps: frames the device sent that never arrived
    corrupt: int = 0  #: frames that failed their checksum or did not parse
    out_of_order: int = 0
    saturated: int = 0
    overflowed: int = 0  #: samples discarded because the caller did not read them in time
    garbage_bytes: int = 0
    reconnects: int = 0
    stale: int = 0  #: samples that waited in the port from before it was opened: discarded

    def as_dict(self) -> dict[str, int]:
        """The counts by name."""
        return dict(self.__dict__)


class Magnetometer(Device, abc.ABC):
    """A 3-axis magnetometer streaming samples.

    Use as a context manager: ``with SerialMagnetometer(url) as mag: ...``.
    """

    rate_hz: float = 100.0
    #: the chip settings of the samples being read now, None if unknown
    settings: MLX90393Settings | None = None

    if TYPE_CHECKING:  # for type checkers only: a backend keeps a plain attribute or a snapshot property
        @property
        def stats(self) -> SensorStats:
            """Counts of what happened to the samples so far."""

    @abc.abstractmethod
    def read(self, timeout: float = 1.0) -> Sample:
        """The next sample not yet returned; waits up to ``timeout`` s (SensorError after)."""

    @abc.abstractmethod
    def read_available(self) -> list[Sample]:
        """Every sample that arrived since the last read, oldest first, without waiting."""

    @abc.abstractmethod
    def latest(self) -> Sample | None:
        """The newest sample that has arrived, or None."""

    def configure(self, settings: MLX90393Settings, timeout: float = 1.0) -> None:
        """Switch the chip to ``settings`` (an ``MLX90393Settings``: gain, resolution,
        filters, rate) while it streams, e.g. a quieter filter for a still hover.

        On return ``self.settings`` and ``self.rate_hz`` are the new ones and every sample
        read from then on was measured with them; samples measured before the switch and
        not yet read are discarded (they count as read, not as lost). Raises
        :class:`SensorError` if this magnetometer cannot change its settings, or the device
        refused or did not confirm them within ``timeout`` s; the old settings then stay."""
        raise SensorError(f"{type(self).__name__} cannot change its chip settings while it streams")

    def clear(self) -> None:
        """Discard buffered samples (they count as read, not as lost)."""
        self.read_available()

    def read_latest(self, max_age: float, now: float | None = None) -> Sample:
        """The newest sample; raises :class:`StaleDataError` if older than ``max_age`` s."""
        s = self.latest()
        t_now = self.now() if now is None else now
        if s is None:
            raise StaleDataError("no sample has arrived yet")
        age = t_now - s.t
        if age > max_age:
            raise StaleDataError(f"newest sample is {age * 1e3:.1f} ms old (max {max_age * 1e3:.1f} ms)")
        return s

    def now(self) -> float:
        """Time on this magnetometer's clock, s."""
        import time

        return time.monotonic()


def stack_fields(samples: list[Sample]) -> np.ndarray:
    """(N, 3) array of the samples' fields, T."""
    if not samples:
        return np.zeros((0, 3))
    return np.stack([s.field for s in samples])


__all__ = ["Sample", "SensorStats", "Magnetometer", "stack_fields"]
