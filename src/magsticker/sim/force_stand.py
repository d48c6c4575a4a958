"""The paper's force stand (Section V.A, Figure 2A) in simulation: a simulated Instron.

A disc sticker lies on the bottom plate; the fingertip (an MLX90393 ``depth`` inside the
pad) is on the top plate, which moves straight down at a set speed (the paper's 25, 50,
75, 100 mm/min) from a start gap to a compression and back. The stand records the
crosshead position, the load cell's force (white noise of ``load_cell_noise`` N) and the
chip's readings, each paired with the crosshead at the chip's own measurement time.

Stand frame: origin at the centre of the sticker's undeformed top face, z up (the
sticker's magnetization direction). ``gap`` is the pad surface's height above that face;
a negative gap is a compression ``delta = -gap``. The sticker (laid flat), the chip and
the ambient are the fast world's truth for the scene; in contact the force comes from
``physics.mechanics.StickerMechanics`` (with its history) and the field from the pressed
disc of ``physics.compression``. See docs/notes/2026-12-14-force-stand.md.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike

from ..clock import SimClock
from ..errors import ConfigError
from ..physics.compression import pressed_magnets
from ..robots.pose import facing_rotation
from ..sensors.mlx90393 import MLX90393Settings
from ..spec.scene import Scene
from ..spec.sticker import StickerSpec
from ..units import MM, MM_PER_MIN
from .fast_world import FastWorld
from .magnetometer import SimulatedMagnetometer
from .truth import make_sticker_truth, pressed_disc

#: the paper's crosshead speeds, m/s
PAPER_SPEEDS = tuple(v * MM_PER_MIN for v in (25.0, 50.0, 75.0, 100.0))
#: Instron start height above the sticker (Figure 2B), m
START_GAP = 40 * MM
#: load-cell noise, N (sd; a 100 N cell at 0.01 % of full scale)
LOAD_CELL_NOISE = 0.01
#: crossheads move at most this fast here (the Instron's slowest/fastest sensible), m/s
SPEED_RANGE = (1 * MM_PER_MIN, 1000 * MM_PER_MIN)

@dataclass
class StandRun:
    """One force-stand run, one row per chip sample.

    Attributes:
        speed: crosshead speed, m/s.
        t: chip measurement times, s.
        gap: pad surface above the undeformed sticker face, m (crosshead reading).
        compression: true compression, m (max(-gap, 0)).
        force: load-cell reading, N.
        force_true: the force itself, N (simulation truth: for scoring, never for fitting).
        field: (N, 3) chip reading in the chip frame, T.
        saturated: (N,) any axis saturated.
        direction: (N,) +1 while the crosshead moves down (loading), -1 up (unloading).
        thickness: sticker thickness, m.
    """

    speed: float
    t: np.ndarray
    gap: np.ndarray
    compression: np.ndarray
    force: np.ndarray
    force_true: np.ndarray
    field: np.ndarray
    saturated: np.ndarray
    direction: np.ndarray
    thickness: float

    @property
    def bz(self) -> np.ndarray:
        """Chip z reading (the paper's signal), T."""
        return self.field[:, 2]


class ForceStand:
    """A simulated Instron with the scene's fingertip over one of the scene's stickers.

    Args:
        scene: gives the sticker, the fingertip (chip settings and imperfections, from the
            fast world's draws) and the ambient field.
        sticker: the sticker's name (default: the scene's first).
        thickness: replace the sticker's thickness, m (Figure 2B's T = 1, 2, 4 mm discs:
            the same imperfection draws on a thinner or thicker disc).
        settings: replace the scene's chip settings (e.g. more averaging at a lower rate).
        load_cell_noise: sd of the load cell, N.
    """

    def __init__(self, scene: Scene, sticker: str | None = None, thickness: float | None = None,
                 settings: MLX90393Settings | None = None, load_cell_noise: float = LOAD_CELL_NOISE):
        spec: StickerSpec = scene.sticker(sticker)
        index = [s.name for s in scene.stickers].index(spec.name)
        if thickness is not None:
            if not thickness > 0:
                raise ConfigError(f"ForceStand thickness must be > 0 m; got {thickness}")
            spec = replace(spec, thickness=float(thickness))
        if load_cell_noise < 0:
            raise ConfigError(f"load_cell_noise must be >= 0 N; got {load_cell_noise}")
        self.scene, self.spec = scene, spec
        world = FastWorld(scene)  # the same fingertip and ambient as the fast world
        self.sensor_truth, self.ambient = world.sensor_truth, world.ambient
        # the same draws as FastWorld's sticker (its rng stream), on this thickness
        rng = np.random.default_rng([scene.seed, 0x571C, index])
        truth = make_sticker_truth(spec, scene.imperfection(spec.name), rng)
        self.sticker = pressed_disc(truth)
        self._origin = truth.face_center  # ambient field sampled around the sticker's place
        self.settings = settings or scene.sensor.settings
        self.load_cell_noise = float(load_cell_noise)
        self._pad_rot = facing_rotation(np.array([0.0, 0.0, 1.0]))
        cp = self.sensor_truth.chip_in_pad
        self._chip_offset = self._pad_rot @ cp.position  # chip - pad centre, stand frame
        self._chip_rot = self._pad_rot @ cp.rotation
        self._mech = self.sticker.mechanics()
        self._undeformed = pressed_magnets(self.sticker, self._mech, 0.0)

    # -- field ------------------------------------------------------------------------
    def chip_field(self, gap: ArrayLike, times: ArrayLike) -> np.ndarray:
        """True field (N, 3) T in the chip frame with the pad at ``gap`` (N,) m at ``times`` (N,) s."""
        gap = np.atleast_1d(np.asarray(gap, float))
        pts = np.zeros((len(gap), 3))
        pts[:, 2] = gap
        pts += self._chip_offset
        b = np.zeros_like(pts)
        free = gap >= 0
        if free.any():
            b[free] = self._undeformed.field(pts[free])
        for i in np.flatnonzero(~free):
            b[i] = pressed_magnets(self.sticker, self._mech, -gap[i]).field(pts[i])
        b += self.ambient.field_base(pts + self._origin, np.asarray(times, float))
        return b @ self._chip_rot  # rows: R^T b

    # -- runs -------------------------------------------------------------------------
    def _check_motion(self, speed: float, start_gap: float, depth: float) -> None:
        """ConfigError for a crosshead speed (m/s), start gap or depth (m) the stand cannot run."""
        lo, hi = SPEED_RANGE
        if not lo <= speed <= hi:
            raise ConfigError(f"crosshead speed {speed / MM_PER_MIN:g} mm/min outside "
                              f"[{lo / MM_PER_MIN:g}, {hi / MM_PER_MIN:g}] mm/min")
        if start_gap < 0:
            raise ConfigError(f"start gap must be >= 0 mm; got {start_gap / MM:g} mm")
        if not 0 < depth < self.spec.thickness:
            raise ConfigError(f"compression depth {depth / MM:g} mm must be in (0, "
                              f"{self.spec.thickness / MM:g}) mm (the sticker's thickness; half is the "
                              "damage limit)")

    def run(self, speed: float, start_gap: float = START_GAP, depth: float | None = None,
            seed: int = 0) -> StandRun:
        """Down from ``start_gap`` m to a compression ``depth`` m (default half the
        thickness) at ``speed`` m/s and straight back up; readings at the chip's rate.

        ``seed`` draws the run's noise (chip, load cell, sampling phase); the sticker and
        fingertip are the scene's whatever the seed. Same seed, same run.
        """
        depth = 0.5 * self.spec.thickness if depth is None else float(depth)
        speed, start_gap = float(speed), float(start_gap)
        self._check_motion(speed, start_gap, depth)
        t_turn = (start_gap + depth) / speed
        rng = np.random.default_rng([self.scene.seed, 0x57A4D, int(seed)])

        def gap_at(t: np.ndarray) -> np.ndarray:
            return start_gap - speed * np.minimum(t, 2 * t_turn - t)

        si = self.scene.sensor.imperfection
        clock = SimClock()
        mag = SimulatedMagnetometer(
            clock, self.settings, lambda t: (self.chip_field(gap_at(t), t), np.full(len(t), 25.0)), rng,
            gain_matrix=self.sensor_truth.gain_matrix, latency=si.latency,
            latency_jitter=si.latency_jitter, t0=float(rng.uniform(0, 1 / self.settings.rate_hz)))
        clock.advance_to(2 * t_turn + si.latency + 10 * si.latency_jitter + 2 * self.settings.conversion_time)
        samples = [s for s in mag.read_available() if s.device_time <= 2 * t_turn]
        t = np.array([s.device_time for s in samples])
        gap = gap_at(t)
        comp = np.maximum(-gap, 0.0)
        mech = self.sticker.mechanics()
        f_true, t_prev = np.empty(len(t)), 0.0
        for i, (ti, d) in enumerate(zip(t, -gap)):
            f_true[i] = mech.step(d, ti - t_prev)
            t_prev = ti
        force = f_true + rng.normal(0.0, self.load_cell_noise, len(t))
        return StandRun(speed, t, gap, comp, force, f_true,
                        np.array([s.field for s in samples]), np.array([s.saturated for s in samples]),
                        np.where(t <= t_turn, 1.0, -1.0), self.spec.thickness)

    def baseline(self, duration: float = 2.0, gap: float = START_GAP, seed: int = 0) -> np.ndarray:
        """Mean chip reading (3,) T with the sticker taken off the plate, the pad at
        ``gap`` m, over ``duration`` s: the ambient field as the fingertip reads it."""
        rng = np.random.default_rng([self.scene.seed, 0xBA5E, int(seed)])
        clock = SimClock()
        pts = self._chip_offset + np.array([0.0, 0.0, gap]) + self._origin

        def ambient(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return self.ambient.field_base(np.repeat(pts[None], len(t), 0), t) @ self._chip_rot, np.full(len(t), 25.0)

        mag = SimulatedMagnetometer(clock, self.settings, ambient, rng, gain_matrix=self.sensor_truth.gain_matrix)
        clock.advance_to(duration)
        return np.mean([s.field for s in mag.read_available()], axis=0)
