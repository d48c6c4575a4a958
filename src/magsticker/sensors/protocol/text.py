"""The authors' original text format: ASCII lines of space-separated floats, ``x y z t``
(fingertip only) or ``rx ry rz rt x y z t`` (reference first, then fingertip), fields in
uT as the Adafruit driver's ``magnetic`` property returns them, temperatures in degC.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..base import Sample
from ..mlx90393 import MLX90393Settings


class TextRecord(NamedTuple):
    """One line of the authors' text format, in SI.

    Attributes:
        field: (3,) fingertip field, T.
        temperature: fingertip temperature, degC (NaN if the line had none).
        reference: (3,) reference field, T, or None.
        reference_temperature: degC, NaN if none.
    """

    field: np.ndarray
    temperature: float
    reference: np.ndarray | None
    reference_temperature: float


@dataclass
class TextStats:
    lines: int = 0  #: good lines returned
    garbage_lines: int = 0  #: lines that did not parse (wrong count, not numbers, too long)
    garbage_bytes: int = 0  #: bytes in garbage lines


class TextLineDecoder:
    """Incremental decoder of the authors' text lines.

    Accepts ``x y z``, ``x y z t`` (one chip) and ``rx ry rz rt x y z t`` (reference
    chip first, then the fingertip), fields in uT, temperatures in degC, separated by
    spaces, commas or tabs, optionally in parentheses (Python tuple printing). A line
    with any other number of values, a non-number or a non-finite value is garbage.
    Partial lines wait for their newline.

    Args:
        n_sensors: 1 or 2 to accept only that layout, None for either.
        settings: chip settings; a value within half an LSB of the range end is saturated.
        max_line: longest line accepted, bytes; longer runs without a newline are garbage.
    """

    def __init__(self, n_sensors: int | None = None, settings: MLX90393Settings | None = None,
                 max_line: int = 256):
        self.n_sensors = n_sensors
        self.settings = settings or MLX90393Settings()
        self.stats = TextStats()
        self._buf = bytearray()
        self._max_line = max_line
        self._limit = (self.settings.field_range - self.settings.lsb / 2) * 1e6  # uT

    def feed(self, data: bytes) -> list[TextRecord]:
        buf = self._buf
        buf += data
        out = []
        *lines, rest = buf.split(b"\n")
        for line in lines:
            rec = self._parse(line)
            if rec is not None:
                out.append(rec)
        if len(rest) > self._max_line:
            self._garbage(len(rest))
            rest = bytearray()
        self._buf = bytearray(rest)
        return out

    def _garbage(self, nbytes: int) -> None:
        self.stats.garbage_lines += 1
        self.stats.garbage_bytes += nbytes

    def _parse(self, line: bytes | bytearray) -> TextRecord | None:
        text = line.strip(b"\r \t")
        if not text:
            return None
        try:
            vals = [float(v) for v in text.strip(b"()").replace(b",", b" ").split()]
        except ValueError:
            vals = []
        n = len(vals)
        if (len(line) > self._max_line or n not in (3, 4, 8) or not np.all(np.isfinite(vals))
                or (self.n_sensors is not None and (n == 8) != (self.n_sensors == 2))):
            self._garbage(len(line) + 1)
            return None
        self.stats.lines += 1
        if n == 8:
            ref, rt, tip, tt = vals[0:3], vals[3], vals[4:7], vals[7]
            return TextRecord(np.array(tip) * 1e-6, tt, np.array(ref) * 1e-6, rt)
        return TextRecord(np.array(vals[:3]) * 1e-6, vals[3] if n == 4 else float("nan"),
                          None, float("nan"))

    def is_saturated(self, rec: TextRecord) -> bool:
        """True if any axis of either chip is at the end of its range."""
        return any(f is not None and bool(np.any(np.abs(f * 1e6) >= self._limit)) for f in (rec.field, rec.reference))


def text_record_to_sample(rec: TextRecord, host_time: float, saturated: bool = False,
                          seq: int = -1) -> Sample:
    """A :class:`Sample` from a text line (no device time: the format has none; a line
    without temperature gives NaN degC)."""
    return Sample(t=host_time, field=rec.field, temperature=rec.temperature, saturated=saturated,
                  seq=seq, reference=rec.reference)
