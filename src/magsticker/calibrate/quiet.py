"""The chip's quietest settings for the still or slow parts of a calibration.

`quiet_sensor(mag)` switches the magnetometer, for the block it wraps, to the quietest
settings its sample rate allows (`sensors.mlx90393.quietest_at_rate`: at the paper's
100 Hz, twice the conversions and the noise divided by sqrt 2), and back afterwards,
whatever happens in the block; it yields a `Quiet` that says what the block ran at. Why:
docs/notes/design-calibrate.md.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import cast

from ..errors import CalibrationError, ConfigError, SensorError
from ..sensors.base import Magnetometer
from ..sensors.mlx90393 import MLX90393Settings, quietest_at_rate


@dataclass
class Quiet:
    """What the block ran at: a ``description`` of the settings, and whether the
    magnetometer was ``switched`` for it."""

    description: str
    switched: bool
    restore: MLX90393Settings | None = None  #: the settings to go back to


@contextmanager
def quiet_sensor(mag: Magnetometer, settings: str | MLX90393Settings | None = "quiet") -> Iterator[Quiet]:
    """Run the block with ``mag`` at ``settings``: "quiet" (the quietest its rate allows,
    if it can switch while streaming; else as it streams, and the description says why),
    an ``MLX90393Settings`` (an error if it cannot switch), or None (as it streams).
    Yields a `Quiet`; switches back on the way out."""
    q = _switch(mag, settings)
    try:
        yield q
    finally:
        if q.switched and q.restore is not None:
            mag.configure(q.restore)


def _switch(mag: Magnetometer, settings: str | MLX90393Settings | None) -> Quiet:
    now: MLX90393Settings | None = mag.settings
    if isinstance(settings, str) and settings != "quiet":
        raise ConfigError(f"sensor settings must be 'quiet', None or MLX90393Settings; instead received {settings!r}")
    if settings is None:
        return Quiet(f"as streamed ({now.describe() if now is not None else 'settings unknown'})", False)
    if now is None:
        if settings == "quiet":
            return Quiet("as streamed (settings unknown)", False)
        raise CalibrationError("sensor settings given, but the magnetometer's own settings are unknown, "
                               "so they could not be restored afterwards")
    if settings == "quiet":
        want = quietest_at_rate(now)
        if want == now:
            return Quiet(f"as streamed ({now.describe()}: none quieter at its rate)", False)
        try:
            mag.configure(want)
        except SensorError as e:
            return Quiet(f"as streamed ({now.describe()}): the magnetometer could not switch ({e})", False)
    elif isinstance(settings, MLX90393Settings):
        mag.configure(settings)
    used = cast(MLX90393Settings, mag.settings)  # just configured: known
    return Quiet(used.describe(), True, now)
