"""The fast simulated world: a kinematic arm, a simulated fingertip MLX90393, imperfect
stickers and an ambient field, all on one simulated clock.

Truth (sticker imperfections, the chip's mounting offset and tilt, gain errors, the
ambient field, the arm's systematic and random errors, latency, noise) is drawn once
from the scene's seed and lives here; the estimators only see the `Arm` and
`Magnetometer` interfaces and the scene's nominal description. The scene's truth
profile (``spec.truth_profile``) adds, from a stream of its own: the stickers as made
and glued, the chip's drift and 1/f noise, conversion averaging, mains and motor
transients, a neighbour sticker.

The pad touches too: where its true surface goes below a disc sticker's true face, the
sticker is compressed by that much and its field is the pressed disc of
``physics.compression`` (the pad taken centred on the disc and parallel to its face; the
kinematic arm is not stopped by it). Rings and rectangles are not compressed here. See
docs/notes/2026-12-17-registration-touch.md.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from ..clock import SimClock
from ..robots.base import Arm
from ..robots.pose import Pose, facing_rotation
from ..robots.safety import MotionLimits
from ..sensors.geometry import CHIP_IN_PAD_ROTATION
from ..spec.scene import Scene
from ..spec.truth_profile import is_none
from .ambient import AmbientTruth, Interference, draw_interference, make_ambient_truth
from .chip_drift import ChipDrift, draw_chip_drift
from .kinematic_arm import KinematicArm
from .magnetometer import SimulatedMagnetometer
from .starts import start_offsets, start_pose
from .sticker_sources import StickerBuild, draw_build
from .truth import StickerTruth, make_sticker_truth

#: stream of the truth profile's draws (apart from the scene's own, which stay as they are)
PROFILE_STREAM = 0x9F0F1E

if TYPE_CHECKING:
    from ..physics.compression import PressedDisc
    from ..physics.magnets import MagnetGroup
    from ..physics.mechanics import StickerMechanics


@dataclass
class SensorTruth:
    """The fingertip chip as built: its pose in the pad frame and its sensitivity."""

    chip_in_pad: Pose
    gain_matrix: np.ndarray


@dataclass
class ArmErrorTruth:
    """How the arm's reported pose differs from the true one.

    true = offset + (I + distortion) @ reported + repeat(move), orientation rotated by
    ``rotation``. The systematic part (offset, distortion, rotation) is fixed for the
    robot; the repeatability part is drawn per move.
    """

    offset: np.ndarray
    distortion: np.ndarray
    rotation: np.ndarray
    repeat_sd: float

    def to_true(self, p: np.ndarray) -> np.ndarray:
        """True positions (N, 3) m of reported positions ``p`` (N, 3) m (no repeatability)."""
        true: np.ndarray = self.offset + p + p @ self.distortion.T
        return true

    def to_reported(self, p_true: ArrayLike) -> np.ndarray:
        """Inverse of the systematic map: where the arm believes a true point is."""
        return np.linalg.solve(np.eye(3) + self.distortion, (np.asarray(p_true) - self.offset).T).T


def blended_repeat(moves: list[tuple[float, float, np.ndarray, np.ndarray]], last: np.ndarray,
                   t: np.ndarray) -> np.ndarray:
    """(N, 3) m: the arm's repeatability error at times ``t`` (N,) s, blended along each move.

    ``moves`` holds (t0 s, t1 s, error before, error after) in time order; before the first
    move the error is its "before", with no move at all it is ``last``."""
    out = np.repeat((moves[0][2] if moves else last)[None], len(t), 0)
    if not moves:
        return out
    idx = np.searchsorted([m[0] for m in moves], t, side="right") - 1
    for k in np.unique(idx[idx >= 0]):
        t0, t1, a, b = moves[k]
        sel = idx == k
        f = np.clip((t[sel] - t0) / max(t1 - t0, 1e-9), 0.0, 1.0)[:, None]
        out[sel] = a + f * (b - a)
    return out


class FastWorld:
    """A scene come alive. ``world.arm`` and ``world.magnetometer`` are the interfaces.

    Args:
        scene: the parsed scene.
        trial_seed: seed of everything that varies from trial to trial (noise,
            repeatability, latency jitter). The truth (stickers, chip mounting, arm
            calibration, ambient field) comes from ``scene.seed``: the same sticker,
            fingertip and robot in every trial, as in a lab.
        start: initial fingertip pad pose; default 5 cm above the first sticker.
    """

    @classmethod
    def at_start(cls, scene: Scene, trial_seed: int = 0, sticker: str | None = None) -> FastWorld:
        """A world whose pad starts where the scene's localization trials start: its
        ``[start]`` table (the constant offset, or one random offset drawn from ``trial_seed``)
        relative to ``sticker`` (the first by default)."""
        offset = start_offsets(scene, 1, trial_seed)[0]
        return cls(scene, trial_seed=trial_seed, start=start_pose(scene, offset, sticker))

    def __init__(self, scene: Scene, trial_seed: int | None = None, start: Pose | None = None):
        self.scene = scene
        truth_rng = np.random.default_rng([scene.seed, 0x5EED])
        self.rng = np.random.default_rng([scene.seed, 0x7121A1, trial_seed if trial_seed is not None else 0])
        profile, active = scene.profile, not is_none(scene.profile)
        builds: dict[str, StickerBuild] = {
            s.name: draw_build(s, profile, self._profile_rng(1, i)) for i, s in enumerate(scene.stickers)} \
            if active else {}
        self.stickers: dict[str, StickerTruth] = {
            s.name: make_sticker_truth(s, scene.imperfection(s.name), np.random.default_rng([scene.seed, 0x571C, i]),
                                       builds.get(s.name), profile.density_length)
            for i, s in enumerate(scene.stickers)}
        #: stickers on nearby objects that the scene does not describe
        self.neighbours: list[StickerTruth] = self._draw_neighbours(self._profile_rng(4)) if active else []
        origin = scene.stickers[0].center if scene.stickers else np.array([0.5, 0.0, 0.0])
        self.ambient: AmbientTruth = make_ambient_truth(scene.ambient, truth_rng, origin)
        self.sensor_truth = self._draw_sensor(truth_rng)
        self.arm_error = self._draw_arm(truth_rng)
        self.clock = SimClock()
        self._repeat: list[tuple[float, float, np.ndarray, np.ndarray]] = []
        self._repeat_last = self.rng.normal(0, self.arm_error.repeat_sd, 3)
        if start is None:
            s0 = scene.stickers[0] if scene.stickers else None
            n = s0.normal if s0 is not None else np.array([0, 0, 1.0])
            c = s0.center if s0 is not None else origin
            start = Pose(c + n * 0.05, facing_rotation(n))
        self.limits = scene_limits(scene)
        self.arm = KinematicArm(self.clock, start, limits=self.limits, default_speed=scene.arm.speed,
                                on_move=self._on_move, settle_offset=scene.arm.settle_offset)
        si = scene.sensor.imperfection
        self.magnetometer = SimulatedMagnetometer(
            self.clock, scene.sensor.settings, self._measure, self.rng,
            gain_matrix=self.sensor_truth.gain_matrix, latency=si.latency,
            latency_jitter=si.latency_jitter, t0=float(self.rng.uniform(0, 1 / scene.sensor.settings.rate_hz)))
        self.temperature0 = 25.0 + truth_rng.normal(0, 2.0)
        self.drift: ChipDrift | None = draw_chip_drift(profile, self.temperature0, self._profile_rng(2)) \
            if active else None
        self.interference: Interference | None = None
        if active and (profile.mains or profile.transient_rate):
            self.interference = draw_interference(
                profile.mains, profile.transient_rate, profile.transient, self._profile_rng(3),
                self._profile_rng(5, -1 if trial_seed is None else trial_seed))
        #: optional ``extra_field(points (N, 3) m, times (N,) s) -> (N, 3) T`` added to the field
        self.extra_field: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
        # per disc sticker: its stand model, mechanics and compressed magnets by 0.1 um step
        self._stand: dict[str, tuple[PressedDisc, StickerMechanics, dict[int, MagnetGroup]]] = {}

    # -- truth draws ------------------------------------------------------------------
    def _profile_rng(self, *key: int) -> np.random.Generator:
        return np.random.default_rng([self.scene.seed, PROFILE_STREAM, *[k % 2**32 for k in key]])

    def _draw_neighbours(self, rng: np.random.Generator) -> list[StickerTruth]:
        """With the profile's probability, a copy of the first sticker beside it, in its face plane."""
        p = self.scene.profile
        here, d, phi = rng.random(), rng.uniform(*p.neighbour_distance), rng.uniform(0, 2 * np.pi)
        if not self.scene.stickers or here >= p.neighbour:
            return []
        s = self.scene.stickers[0]
        shift = s.frame[:, :2] @ (d * np.array([np.cos(phi), np.sin(phi)]))
        spec = replace(s, name="neighbour", center=s.center + shift)
        return [make_sticker_truth(spec, self.scene.imperfection(s.name), rng)]

    def _draw_sensor(self, rng: np.random.Generator) -> SensorTruth:
        si = self.scene.sensor.imperfection
        offset = rng.normal(0, si.mount_offset, 3)
        tilt = Rotation.from_rotvec(rng.normal(0, si.tilt, 3)).as_matrix()
        p = np.array([0.0, 0.0, -self.scene.sensor.depth]) + offset
        gain = np.eye(3) + np.diag(rng.normal(0, si.gain_error, 3))
        cross = rng.normal(0, si.cross_axis, (3, 3))
        np.fill_diagonal(cross, 0.0)
        return SensorTruth(Pose(p, CHIP_IN_PAD_ROTATION @ tilt), gain + cross)

    def _draw_arm(self, rng: np.random.Generator) -> ArmErrorTruth:
        a = self.scene.arm
        offset = rng.normal(0, a.accuracy, 3)
        distortion = rng.normal(0, a.accuracy / 0.5, (3, 3))  # 0.3 mm over half a metre
        rot = Rotation.from_rotvec(rng.normal(0, np.radians(0.05), 3)).as_matrix()
        return ArmErrorTruth(offset, distortion, rot, a.repeatability / 2.0)

    def _on_move(self, t0: float, t1: float) -> None:
        new = self.rng.normal(0, self.arm_error.repeat_sd, 3)
        self._repeat.append((t0, t1, self._repeat_last, new))
        self._repeat_last = new

    # -- truth queries ----------------------------------------------------------------
    def _repeat_at(self, t: np.ndarray) -> np.ndarray:
        return blended_repeat(self._repeat, self._repeat_last, t)

    def true_pad_poses(self, times: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """True pad positions (N, 3) m and rotations (N, 3, 3) at times (N,) s."""
        times = np.atleast_1d(np.asarray(times, float))
        pos, rot = self.arm.poses_at(times)
        pos = self.arm_error.to_true(pos) + self._repeat_at(times)
        rot = self.arm_error.rotation @ rot
        return pos, rot

    def true_chip_poses(self, times: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """True chip positions (N, 3) m and rotations (N, 3, 3) at times (N,) s."""
        return self._chip_of(*self.true_pad_poses(times))

    def _chip_of(self, pad: np.ndarray, pad_rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """True chip positions (N, 3) and rotations (N, 3, 3) from the true pad's."""
        c = self.sensor_truth.chip_in_pad
        return pad + pad_rot @ c.position, pad_rot @ c.rotation

    def field_base(self, points: np.ndarray, times: np.ndarray) -> np.ndarray:
        """True field (N, 3) T in the base frame at points (N, 3) and times (N,)."""
        b = self.ambient.field_base(points, times)
        for st in [*self.stickers.values(), *self.neighbours]:
            b = b + st.field(points)
        if self.interference is not None:
            b = b + self.interference.field(times)
        if self.extra_field is not None:
            b = b + self.extra_field(points, times)
        return b

    def compression(self, times: ArrayLike, pad: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """How far (m, >= 0) the pad's true surface is pressed into each disc sticker's
        true face at times (N,) s, for the discs it presses at some of them (``pad``: the
        true pad positions (N, 3) at those times, if known)."""
        if pad is None:
            pad, _ = self.true_pad_poses(times)
        out = {}
        for name, st in self.stickers.items():
            if st.spec.shape != "disc":
                continue
            rel = st.face_center - pad
            n = st.frame[:, 2]
            delta = rel @ n
            lateral = np.linalg.norm(rel - np.outer(delta, n), axis=1)
            touching = (lateral < st.built.radius) & (delta > 1e-12)
            delta = np.where(touching, np.minimum(delta, 0.9 * st.built.thickness), 0.0)
            if np.any(delta > 0):
                out[name] = delta
        return out

    def _pressed_field(self, name: str, points: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """The change (N, 3) T of sticker ``name``'s field at base-frame ``points`` from its
        compression ``delta`` (N,) m (zero where it is not pressed)."""
        from ..physics.compression import pressed_magnets
        from .truth import pressed_disc

        st = self.stickers[name]
        if name not in self._stand:
            stand = pressed_disc(st)
            self._stand[name] = (stand, stand.mechanics(), {})
        stand, mech, cache = self._stand[name]
        out = np.zeros((len(points), 3))
        pressed = np.flatnonzero(delta > 0)
        local = (points[pressed] - st.face_center) @ st.frame
        key = np.round(delta[pressed] / 1e-7).astype(int)  # 0.1 um steps
        for k in np.unique(key):
            if k not in cache:
                if len(cache) > 4096:
                    cache.clear()
                cache[k] = pressed_magnets(stand, mech, k * 1e-7)
            m = key == k
            out[pressed[m]] = cache[k].field(local[m]) @ st.frame.T
        out[pressed] -= st.magnets.field(points[pressed])  # the profile's extras stay
        return out

    def _measure(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """What the chip converts (N, 3) T in its true frame and its temperature (N,) degC, for
        conversions starting at times (N,) s: with the profile's conversion averaging each axis
        is the field in the middle of its third of the conversion (X, Y, Z in turn)."""
        if self.scene.profile.conversion_averaging:
            conv = self.magnetometer.settings.conversion_time
            b_chip = np.empty((len(times), 3))
            for j in range(3):
                b_chip[:, j] = self._chip_field(times + (j + 0.5) * conv / 3)[:, j]
        else:
            b_chip = self._chip_field(times)
        if self.drift is not None:
            return self.drift.apply(b_chip, times)
        return b_chip, np.full(len(times), self.temperature0)

    def _chip_field(self, times: np.ndarray) -> np.ndarray:
        """The true field (N, 3) T in the true chip frame at times (N,) s."""
        pad, pad_rot = self.true_pad_poses(times)
        pos, rot = self._chip_of(pad, pad_rot)
        b = self.field_base(pos, times)
        for name, delta in self.compression(times, pad).items():
            b = b + self._pressed_field(name, pos, delta)
        b_chip: np.ndarray = np.einsum("nji,nj->ni", rot, b) + self.ambient.hand_field
        return b_chip

    def sticker_truth_in_arm_frame(self, name: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The true face centre (3,) m and normal (3,) expressed in the arm's own frame."""
        st = self.stickers[name] if name else next(iter(self.stickers.values()))
        c = self.arm_error.to_reported(st.face_center)
        n = self.arm_error.rotation.T @ st.frame[:, 2]
        return c, n / np.linalg.norm(n)

    def chip_truth(self) -> SensorTruth:
        """The fingertip chip as built."""
        return self.sensor_truth


def scene_limits(scene: Scene) -> MotionLimits:
    """Motion limits for a scene: the default workspace, a table plane under the lowest
    sticker lying face up (the pad may touch a face, never pass it), and moves of up to
    12 cm (search passes)."""
    table = 0.0
    flat = [s for s in scene.stickers if s.normal[2] > 0.9]
    if flat:
        table = min(s.center[2] - s.thickness for s in flat)
    return MotionLimits(table_height=table, max_step=0.12)


def scene_world(scene: Scene, trial_seed: int | None = None,
                start: Pose | None = None) -> tuple[FastWorld, Arm, SimulatedMagnetometer]:
    """Convenience: ``world, arm, mag = scene_world(scene)``."""
    w = FastWorld(scene, trial_seed, start)
    return w, w.arm, w.magnetometer
