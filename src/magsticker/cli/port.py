"""Options shared by the commands that read a sensor port (``stream``, ``record``)."""

from __future__ import annotations

import argparse
from typing import Any


def add_settings_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", nargs="+", metavar="KEY=VALUE", default=[],
                   help="switch the chip's settings first (firmware 1.1 or later; docs/protocol.md): "
                        "gain_sel, res, osr, dig_filt, rate_hz, e.g. --set osr=1 dig_filt=4")


def apply_settings(mag: Any, pairs: list[str], timeout: float = 2.0) -> None:
    """Switch ``mag`` to its current settings with ``pairs`` changed, once the first frame
    has told what they are; prints what it now streams."""
    from ..errors import SensorError
    from ..sensors.mlx90393 import settings_with

    if not pairs:
        return
    mag.read(timeout=timeout)
    if mag.settings is None:
        raise SensorError(f"{mag.url!r} does not say its chip settings (a text stream?): cannot change them")
    mag.configure(settings_with(mag.settings, pairs), timeout=timeout)
    print(f"settings: {mag.settings.describe()}", flush=True)
