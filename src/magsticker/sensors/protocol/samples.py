"""Frames to samples: the chip's 16-bit counts become tesla here, once, through the chip
model (:mod:`magsticker.sensors.mlx90393`); and the readings a device sends for a field.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .. import mlx90393
from ..base import Sample
from ..mlx90393 import MLX90393Settings
from .frames import STATUS_ERROR, Frame, Reading, decode_settings


def frame_to_sample(frame: Frame, host_time: float) -> Sample:
    """A :class:`Sample` from a frame, converting counts to tesla once with the frame's settings.

    Args:
        frame: a decoded frame.
        host_time: when it arrived, s, on the clock shared with the arm.

    The sample is saturated if a status byte has its ERROR bit set or any count (of
    either chip: a saturated reference spoils the ambient-field removal too) sits at the
    end of its range.
    """
    s = decode_settings(frame.settings_raw)
    r = frame.readings
    words = np.array([[q.x, q.y, q.z] for q in r], dtype=np.int64)
    counts = mlx90393.raw_word_to_counts(words, s)
    lo, hi = s.count_range
    saturated = bool(np.any((counts <= lo) | (counts >= hi))) or any(q.status & STATUS_ERROR for q in r)
    field = mlx90393.counts_to_tesla(counts, s)
    return Sample(
        t=host_time,
        field=field[0],
        temperature=float(mlx90393.counts_to_temperature(r[0].t)),
        saturated=saturated,
        seq=frame.seq,
        device_time=frame.device_time_us * 1e-6,
        reference=field[1] if len(r) > 1 else None,
    )


def frames_to_samples(frames: list[Frame], host_time: float) -> list[Sample]:
    """:func:`frame_to_sample` for many frames at once (vectorized per settings and layout),
    all stamped ``host_time`` s (they arrived together)."""
    out: dict[int, Sample] = {}  # by index in ``frames``
    groups: dict[tuple[bytes, int], list[int]] = {}
    for i, f in enumerate(frames):
        groups.setdefault((f.settings_raw, len(f.readings)), []).append(i)
    for (raw, n), idx in groups.items():
        s = decode_settings(raw)
        sel = [frames[i] for i in idx]
        arr = np.array([[tuple(q) for q in f.readings] for f in sel], dtype=np.int64)  # (N, n, 5)
        counts = mlx90393.raw_word_to_counts(arr[..., 2:5], s)
        lo, hi = s.count_range
        sat = np.any((counts <= lo) | (counts >= hi), axis=(1, 2))
        sat |= np.any(arr[..., 0] & STATUS_ERROR, axis=1)
        field = mlx90393.counts_to_tesla(counts, s)
        temp = mlx90393.counts_to_temperature(arr[:, 0, 1])
        for j, i in enumerate(idx):
            f = sel[j]
            out[i] = Sample(t=host_time, field=field[j, 0], temperature=float(temp[j]),
                            saturated=bool(sat[j]), seq=f.seq, device_time=f.device_time_us * 1e-6,
                            reference=field[j, 1] if n > 1 else None)
    return [out[i] for i in range(len(frames))]


def sample_readings(field: ArrayLike, temperature: float, settings: MLX90393Settings,
                    reference: ArrayLike | None = None, ref_temperature: float | None = None,
                    status: int = 0) -> list[Reading]:
    """Quantize fields (T) and temperatures (degC) into the readings a frame carries.

    Args:
        field: (3,) fingertip field, T.
        temperature: fingertip chip temperature, degC.
        settings: chip settings (LSB, range).
        reference: (3,) reference field, T, or None for a one-chip frame.
        ref_temperature: reference temperature, degC (default: ``temperature``).
        status: status byte; the ERROR bit is set on top of it for a saturated chip.
    """
    fields = [field] if reference is None else [field, reference]
    temps = [temperature, temperature if ref_temperature is None else ref_temperature]
    out = []
    for f, tc in zip(fields, temps):
        counts, sat = mlx90393.quantize(np.asarray(f, float).reshape(1, 3), settings)
        words = mlx90393.counts_to_raw_word(counts[0], settings)
        tw = int(np.clip(mlx90393.temperature_to_counts(tc), 0, 0xFFFF))
        st = status | (STATUS_ERROR if sat.any() else 0)
        out.append(Reading(st, tw, int(words[0]), int(words[1]), int(words[2])))
    return out


