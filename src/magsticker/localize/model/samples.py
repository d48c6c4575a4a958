"""The model fit's data: each pass's samples binned (`bin_pass`), then every pass stacked
as the chip saw them (`FitSamples`), with the weights of the noise measured from the data.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...sensors.geometry import FingertipGeometry
from ..scan import Scan


@dataclass(frozen=True)
class BinnedPass:
    """One pass with consecutive groups of samples averaged.

    Attributes:
        t: (N,) s. pos: (N, 3) pad positions, m. vel: (N, 3) pad velocities, m/s.
        field: (N, 3) chip-frame field, T. rot: (3, 3) the pad's orientation.
    """

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    field: np.ndarray
    rot: np.ndarray


def bin_pass(scan: Scan, k: int) -> BinnedPass:
    """Average consecutive groups of ``k`` samples of ``scan`` (a trailing partial group is
    dropped): the information stays, the cost of a fit falls by ``k``."""
    n = len(scan) // k * k

    def b(a: np.ndarray) -> np.ndarray:
        return a[:n].reshape(-1, k, *a.shape[1:]).mean(axis=1)

    pos = b(scan.pad_position)
    t = b(scan.t)
    # the pad's velocity over the measurement times where the sensor gave them: arrival
    # stamps repeat when frames come in a burst, and a zero time step is an infinite speed
    t_vel = t if scan.t_measured is None else b(scan.t_measured)
    vel = np.gradient(pos, t_vel, axis=0) if len(t) > 1 else np.zeros_like(pos)
    return BinnedPass(t, pos, vel, b(scan.field), scan.pad_rotation)


def bin_scan(scan: Scan, k: int) -> dict[str, np.ndarray]:
    """`bin_pass` as a dict with keys 't', 'pos', 'vel', 'field', 'rot', for callers that
    stack the bins with rows of their own."""
    p = bin_pass(scan, k)
    return {"t": p.t, "pos": p.pos, "vel": p.vel, "field": p.field, "rot": p.rot}


class BinCache:
    """`bin_pass` of each scan's valid samples, computed once per scan: every fit of a
    localization bins the earlier passes again. Scans must not change once recorded; the
    scan is kept with its bins, so its id is not reused while cached."""

    def __init__(self, bin_size: int, capacity: int = 32):
        self.bin_size = bin_size
        self.capacity = capacity
        self._bins: dict[int, tuple[Scan, BinnedPass]] = {}

    def clear(self) -> None:
        self._bins.clear()

    def __call__(self, scan: Scan) -> BinnedPass:
        hit = self._bins.get(id(scan))
        if hit is None or hit[0] is not scan:
            if len(self._bins) >= self.capacity:
                self._bins.clear()
            hit = self._bins[id(scan)] = (scan, bin_pass(scan.valid(), self.bin_size))
        return hit[1]


@dataclass(frozen=True)
class FitSamples:
    """Every pass's bins stacked, with where the chip was and how it was turned.

    Attributes:
        pad: (N, 3) pad positions, m. vel: (N, 3) pad velocities, m/s.
        field: (N, 3) chip-frame field, T.
        chip_offset: (N, 3) the chip's position from the pad, base frame, m.
        chip_rotation: (N, 3, 3) chip to base.
        pass_offsets: (K, 3) and pass_rotations: (K, 3, 3): the same, one per pass.
        sizes: bins per pass.
        origin: (3,) the mean pad position, m: the fit's offsets are about it.
        weight: (3,) 1 / the noise sd of one bin per axis, 1/T.
    """

    pad: np.ndarray
    vel: np.ndarray
    field: np.ndarray
    chip_offset: np.ndarray
    chip_rotation: np.ndarray
    pass_offsets: list[np.ndarray]
    pass_rotations: list[np.ndarray]
    sizes: list[int]
    origin: np.ndarray
    weight: np.ndarray

    @classmethod
    def stack(cls, passes: list[BinnedPass], geometry: FingertipGeometry, sigma: np.ndarray,
              bin_size: int) -> FitSamples:
        """``passes`` binned by ``bin_size`` with ``geometry``'s chip; ``sigma`` (3,) T the
        noise sd of one sample per axis."""
        pad = np.concatenate([p.pos for p in passes])
        sizes = [len(p.t) for p in passes]
        chip_rot = [geometry.chip_rotation(p.rot) for p in passes]
        chip_off = [p.rot @ geometry.chip_in_pad().position for p in passes]
        return cls(pad=pad, vel=np.concatenate([p.vel for p in passes]),
                   field=np.concatenate([p.field for p in passes]),
                   chip_offset=np.concatenate([np.repeat(chip_off[k][None], n_k, 0) for k, n_k in enumerate(sizes)]),
                   chip_rotation=np.concatenate([np.repeat(chip_rot[k][None], n_k, 0)
                                                 for k, n_k in enumerate(sizes)]),
                   pass_offsets=chip_off, pass_rotations=chip_rot, sizes=sizes, origin=pad.mean(axis=0),
                   weight=1.0 / (sigma / np.sqrt(bin_size)))

    def __len__(self) -> int:
        return len(self.pad)

    @property
    def span(self) -> float:
        """m: the diagonal of the box the pad positions fill."""
        return float(np.linalg.norm(np.ptp(self.pad, axis=0)))
