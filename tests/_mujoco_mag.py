"""A test-only fingertip magnetometer over a MujocoWorld, for the ketchup and pipette tests.

Stands in until ``world/mujoco_sensor.py`` (branch ``tasks``) is on main. Field: the
ketchup disc as ``physics.mechanics.deformed_disc`` at its compression; the pipette
sleeve as ``squeezed_ring`` with the sleeve's joint travel mapped onto the tube's full
collapse; plus a constant ambient field, Gaussian noise and the MLX90393's quantization.
``read`` steps the world until the next 100 Hz sample, so waiting for samples is how
simulated time passes.
"""

from __future__ import annotations

import numpy as np

from magsticker.physics.magnets import Disc, Rect, Ring
from magsticker.physics.mechanics import StickerMechanics, deformed_disc, squeezed_ring
from magsticker.sensors.base import Magnetometer, Sample, SensorStats
from magsticker.sensors.mlx90393 import MLX90393Settings, counts_to_tesla, quantize

KINDS = {"disc": Disc, "ring": Ring, "rect": Rect}
BR = 4.0e-3  #: T
AMBIENT = np.array([20e-6, -30e-6, 45e-6])  #: T, base frame


class MujocoTestMagnetometer(Magnetometer):
    def __init__(self, world, sticker: str, seed: int = 0, noise_sd: float = 1.0e-6):
        self.world, self.sticker = world, sticker
        self.spec = world.sticker_spec(sticker)
        self.rng = np.random.default_rng(seed)
        self.noise_sd = noise_sd
        self.settings = MLX90393Settings()
        self.stats = SensorStats()
        self._pending: list[Sample] = []
        self._latest = None
        self._seq = 0
        self._mech = StickerMechanics.disc(self.spec.radius or 0.01, 0.002)
        world.add_sensor_callback(self._sample, every=10)

    def _pieces(self, pose, delta):
        s = self.spec
        if s.shape == "disc":
            st = deformed_disc(s.radius, s.thickness, BR, min(delta, 0.999 * s.max_compression), self._mech)
            frame_r, origin = pose.rotation, pose.position
        else:  # the pipette sleeve: site z up the tube, x toward the chip
            t = s.outer_radius - s.inner_radius
            g_min, g_max = 2 * (0.6e-3 + t), 2 * s.outer_radius
            frac = min(max(delta / s.max_compression, 0.0), 1.0)
            st = squeezed_ring(s.inner_radius, s.outer_radius, s.thickness, BR, g_max - frac * (g_max - g_min))
            r = pose.rotation
            z, y = r[:, 0], r[:, 2]
            frame_r = np.column_stack([np.cross(y, z), y, z])
            origin = pose.position + r @ np.array([s.outer_radius, 0.0, -s.thickness / 2])
        return st.pieces, frame_r, origin

    def _sample(self, t, chip, stickers, comp):
        pieces, fr, org = self._pieces(stickers[self.sticker], comp[self.sticker][0])
        p = chip.position[None, :]
        b = AMBIENT.copy()
        for q in pieces:
            kw = q.kwargs()
            kw["position"] = org + fr @ kw["position"]
            kw["rotation"] = fr @ kw["rotation"]
            b = b + KINDS[q.shape](**kw).field(p)[0]
        local = chip.rotation.T @ b + self.rng.normal(0, self.noise_sd, 3)
        counts, sat = quantize(local[None, :], self.settings)
        f = counts_to_tesla(counts, self.settings)[0]
        s = Sample(t=float(t), field=f, saturated=bool(sat.any()), seq=self._seq)
        self._seq += 1
        self.stats.received += 1
        self._pending.append(s)
        self._latest = s

    def now(self):
        return self.world.time

    def read(self, timeout: float = 1.0) -> Sample:
        if not self._pending:
            self.world.run_until(lambda: bool(self._pending), timeout)
        if not self._pending:
            from magsticker.errors import SensorError
            raise SensorError(f"no sample within {timeout} s")
        return self._pending.pop(0)

    def read_available(self):
        out, self._pending = self._pending, []
        return out

    def latest(self):
        return self._latest
