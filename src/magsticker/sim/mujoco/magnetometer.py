"""The fingertip MLX90393 in the MuJoCo world: a `Magnetometer` on the world's own time.

At each of the chip's measurement times (the scene's rate, a random phase quantized to
the 1 ms physics step) a post-step hook of the world computes the true field at the chip,
in the chip frame: every sticker's truth field (drawn as in ``sim.truth``, following its
body wherever the physics moves it), the change its compression makes (a disc, a flat
ring or a rect pressed thinner with its moment kept; the pipette's sleeve squeezed round
its bulb by ``squeezed_ring`` and indented under the pad by ``sleeve_indent``), the
ambient field, and the chip as built (mounting offset and tilt, gain and cross-axis errors).

The stream is a `SimulatedMagnetometer` (noise, quantization, saturation, conversion
time, USB latency with jitter) on a clock that *is* the world's time: a ``read()`` that
waits steps the physics. The truth comes from the scene and its seed exactly as in
`FastWorld`, so the same scene means the same fingertip in both worlds. No estimator may
read ``MujocoMagnetometer.truth``. See docs/notes/2026-12-14-mujoco-speed.md.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial.transform import Rotation

from ...errors import ConfigError
from ...physics.magnets import Disc, MagnetGroup, Rect, Ring, trusted
from ...physics.mechanics import Piece, StickerMechanics, deformed_disc, squeezed_ring
from ...robots.pose import Pose
from ...sensors.geometry import CHIP_IN_PAD_ROTATION
from ...spec.scene import Scene, StickerImperfection, load_scene
from ...spec.sticker import StickerSpec
from ..ambient import AmbientTruth, make_ambient_truth
from ..magnetometer import SimulatedMagnetometer
from ..truth import StickerTruth, make_sticker_truth
from .mjcf.builder import StickerSpec as MjcfSticker
from .world import MujocoWorld, is_sleeve

#: stickers farther than this from the chip are left out (a 2 mm disc gives < 0.05 uT there), m
FIELD_CUTOFF = 0.20
#: compression is resolved to this step when the deformed geometry is rebuilt, m
COMPRESSION_STEP = 2e-6
#: compression steps whose field is kept, the most recently used (about 0.1 MB each for a sleeve)
DELTA_CACHE = 512
#: stickers of the MuJoCo world not named in the scene take the truth seed index base + k
UNNAMED_SEED_BASE = 1000
#: the pipette sleeve's tube wall (the squeezed_ring default), m
SLEEVE_WALL = 0.6e-3
#: Poisson's ratio of the porous composite (Gibson-Ashby: open-cell foams about 0.3)
SLEEVE_POISSON = 0.3
#: fraction of the sleeve's indented volume that flows out sideways: a narrow, unconfined
#: strip in uniaxial compression spreads by 2 nu of the thickness it loses (see squeezed_ring)
SLEEVE_LATERAL_FLOW = 2 * SLEEVE_POISSON
#: rect tiles per half-turn of the squeezed sleeve (0.5 mm each: the chip is 2 mm away)
SLEEVE_TILES = 48


@dataclass
class ChipTruth:
    """The chip as built: pose in the chip site's frame, sensitivity, hand field, temperature.

    Attributes:
        in_site: true chip pose in the MuJoCo chip site's frame (offset m, tilt).
        gain_matrix: (3, 3) true sensitivity (identity + gain error + cross-axis).
        temperature: chip temperature, degC.
    """

    in_site: Pose
    gain_matrix: np.ndarray
    temperature: float


def draw_fingertip_truth(scene: Scene) -> tuple[AmbientTruth, ChipTruth]:
    """The ambient field and the chip as built, drawn from ``scene.seed`` in FastWorld's order
    (ambient, chip, arm calibration, temperature), so both worlds share one fingertip."""
    rng = np.random.default_rng([scene.seed, 0x5EED])
    origin = scene.stickers[0].center if scene.stickers else np.array([0.5, 0.0, 0.0])
    ambient = make_ambient_truth(scene.ambient, rng, origin)
    si = scene.sensor.imperfection
    offset = rng.normal(0, si.mount_offset, 3)
    tilt = Rotation.from_rotvec(rng.normal(0, si.tilt, 3)).as_matrix()
    gain = np.eye(3) + np.diag(rng.normal(0, si.gain_error, 3))
    cross = rng.normal(0, si.cross_axis, (3, 3))
    np.fill_diagonal(cross, 0.0)
    a = scene.arm  # the arm's calibration draws: the MuJoCo arm is its own truth, but keep the order
    rng.normal(0, a.accuracy, 3), rng.normal(0, a.accuracy / 0.5, (3, 3)), rng.normal(0, np.radians(0.05), 3)
    temperature = 25.0 + rng.normal(0, 2.0)
    # pad -> chip as FastWorld: (p = -depth z + offset, CHIP_IN_PAD @ tilt); the MuJoCo chip site
    # is pad @ (-depth z, CHIP_IN_PAD) and CHIP_IN_PAD is its own inverse
    in_site = Pose(CHIP_IN_PAD_ROTATION @ offset, tilt)
    return ambient, ChipTruth(in_site, gain + cross, temperature)


def local_spec(s: MjcfSticker, user: StickerSpec | None) -> StickerSpec:
    """The MuJoCo sticker as a `StickerSpec` in its own site frame (face centre at the
    origin, z its outward normal, x its length axis), with the scene's remanence when the
    scene names it (defaults otherwise)."""
    base = user if user is not None else StickerSpec()
    spec = replace(base, name=s.name, shape=s.shape, thickness=s.thickness, center=np.zeros(3),
                   normal=np.array([0.0, 0.0, 1.0]), yaw=0.0, magnetization="axial", axis=None)
    if s.shape == "disc":
        spec = replace(spec, radius=s.radius)
    elif s.shape == "rect":
        spec = replace(spec, length=s.length, width=s.width)
    else:
        spec = replace(spec, inner_radius=s.inner_radius, outer_radius=s.outer_radius)
    if is_sleeve(s):
        # site: top face centre on the tube axis, z up the tube, x toward the chip's finger
        spec = replace(spec, magnetization="radial", axis=np.array([0.0, 0.0, 1.0]),
                       normal=np.array([1.0, 0.0, 0.0]), center=np.array([s.outer_radius, 0.0, -s.thickness / 2]))
    return spec


class _StickerModel:
    """One sticker's truth in its own frame, plus the field its compression adds."""

    def __init__(self, mj: MjcfSticker, truth: StickerTruth):
        self.mj, self.truth = mj, truth
        #: compression step -> (the field it adds, the sleeve's indent there), the newest last
        self._deltas: OrderedDict[int, tuple[MagnetGroup, float]] = OrderedDict()
        spec = truth.spec
        self._mech: StickerMechanics | None = None
        if spec.shape == "disc":
            settling = truth.imperfection.settling
            self._mech = StickerMechanics(spec.thickness, np.pi * spec.radius**2, settling=settling,
                                          dense_face="top" if _dense_is_top(truth) else "bottom")
        self._sleeve = is_sleeve(mj)
        self._rest = self._deformed(0.0) if spec.shape == "disc" else None

    def field_local(self, p: np.ndarray, compression: float) -> np.ndarray:
        """B (N, 3) T in the sticker frame at sticker-frame points (N, 3) m.

        A sleeve: the true chip is ``indent`` deeper than the MuJoCo one (the pad also
        dents the sleeve's wall, which the joint does not model), and the pressed half
        moves in with the pad, clumps and all: the truth is evaluated as if carried in by
        ``delta + indent`` (so at ``p + delta`` along site x), and the shape change
        (squeezed minus undeformed, the latter carried in alike) at the true chip. So the
        chip never comes nearer the truth's material than the pad lets it; evaluating the
        rigid truth at the pad's new place instead took the chip to 0.4 mm of its surface
        at 1.6 mm of travel, where a clump reads in mT."""
        key = int(round(compression / COMPRESSION_STEP))
        if key <= 0:
            return self.truth.field(p)
        group, indent = self._delta_at(key)
        if not self._sleeve:
            return self.truth.field(p) + group.field(p)
        delta = key * COMPRESSION_STEP
        # the chip is ``indent`` deeper than the MuJoCo pad (see _delta); the truth carried in
        # by delta + indent is evaluated at p + delta x
        inward = np.array([indent, 0.0, 0.0])
        return self.truth.field(p + np.array([delta, 0.0, 0.0])) + group.field(p - inward)

    def _delta_at(self, key: int) -> tuple[MagnetGroup, float]:
        """``_delta`` at ``key`` compression steps, kept for the last ``DELTA_CACHE`` steps
        used (a grasp goes back over the same compressions fill after fill)."""
        hit = self._deltas.get(key)
        if hit is None:
            hit = self._deltas[key] = self._delta(key * COMPRESSION_STEP)
            if len(self._deltas) > DELTA_CACHE:
                self._deltas.popitem(last=False)
        else:
            self._deltas.move_to_end(key)
        return hit

    def _delta(self, delta: float) -> tuple[MagnetGroup, float]:
        """Magnets whose field is the compressed sticker's minus the uncompressed one's, and
        the sleeve's wall indentation there, m (0 for anything but a sleeve)."""
        spec, r = self.truth.spec, self.truth.remanence
        if self._sleeve:  # squeezed minus undeformed carried in with the pad (see field_local)
            t = spec.outer_radius - spec.inner_radius
            indent = sleeve_indent(self.mj.stiffness * delta, spec.outer_radius, t, spec.thickness, 0.9 * t)
            rest = self._deformed(0.0, origin_shift=delta + indent)
            return MagnetGroup(self._deformed(delta, indent=indent) + [_negated(m) for m in rest]), indent
        if self._rest is not None:
            now = self._deformed(delta)
            return MagnetGroup(now + [_negated(m) for m in self._rest]), 0.0
        t = spec.thickness
        delta = min(delta, 0.9 * t)
        a = _flat(spec, t, r, 0.0)
        b = _flat(spec, t - delta, r * t / (t - delta), -delta)
        return MagnetGroup([b, _negated(a)]), 0.0

    def _deformed(self, delta: float, origin_shift: float = 0.0, indent: float = 0.0) -> list[Disc | Ring | Rect]:
        """The pieces of the sticker compressed by ``delta`` m, its origin moved ``origin_shift`` m
        against site x (a sleeve carried in with the pad, its wall indented ``indent`` m)."""
        spec, r = self.truth.spec, self.truth.remanence
        if spec.shape == "disc":
            d = deformed_disc(spec.radius, spec.thickness, r, min(delta, 0.9 * spec.thickness), self._mech)
            return [_piece_magnet(p, np.eye(3), np.zeros(3)) for p in d.pieces]
        ro, t = spec.outer_radius, spec.outer_radius - spec.inner_radius
        # the joint is the bulb: delta flattens it (the far finger holds the far wall, so
        # the near face moves in by delta); its spring force indents the sleeve's wall
        indent = indent if delta > 0 else 0.0
        gap = max(2 * ro - delta, 2.0 * (SLEEVE_WALL + t))
        d = squeezed_ring(spec.inner_radius, ro, spec.thickness, r, gap, wall=SLEEVE_WALL, far_side_fixed=True,
                          indent=indent, lateral_flow=SLEEVE_LATERAL_FLOW, tiles_per_half_turn=SLEEVE_TILES)
        # squeezed frame: z the outward normal (site x), tube axis y (site z), origin on the surface
        rot = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
        origin = spec.center - np.array([origin_shift, 0.0, 0.0])
        return [_piece_magnet(p, rot, origin) for p in d.pieces]


def sleeve_indent(force: float, outer_radius: float, wall: float, height: float, limit: float) -> float:
    """How far (m) a flat pad pressing with ``force`` N indents a sleeve's own wall.

    The pad meets the round sleeve (outer radius R) along a strip; at indentation s the
    wall at arc offset x is compressed by ``s - x**2 / (2 R)`` over ``|x| < sqrt(2 R s)``,
    with the composite's backbone stress (``physics.mechanics``: Gibson-Ashby modulus,
    exponential stiffening) at that strain: ``F(s) = H * integral of sigma dx``. Solved
    for s in [0, ``limit``]. At 0.6 N this is about 0.5 mm, at 6 N about 1.2 mm: it
    stiffens fast, while the bulb under it (the MuJoCo joint, 1.5 N/mm) keeps giving, so
    the signal follows the force (the paper's "relative force feedback") and the volume
    the bulb's travel."""
    from ...physics.mechanics import MODULUS, STIFFENING_STRAIN

    def f(s: float) -> float:
        a = math.sqrt(2 * outer_radius * s)
        x = np.linspace(-a, a, 81)
        eps = np.clip((s - x**2 / (2 * outer_radius)) / wall, 0.0, None)
        sig = MODULUS * STIFFENING_STRAIN * np.expm1(eps / STIFFENING_STRAIN)
        return height * float(np.sum((sig[1:] + sig[:-1]) / 2 * np.diff(x)))

    if force <= 0 or limit <= 0:
        return 0.0
    if f(limit) <= force:
        return float(limit)
    lo, hi = 0.0, float(limit)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) < force else (lo, mid)
    return 0.5 * (lo + hi)


def _dense_is_top(truth: StickerTruth) -> bool:
    """Whether the approached face of the truth's axial layers (discs, rings) is the dense one."""
    mags = [m for m in truth.magnets if isinstance(m, (Disc, Ring))]
    if len(mags) < 2:
        return False
    n = truth.frame[:, 2]
    top = max(mags, key=lambda m: m.position @ n)
    bottom = min(mags, key=lambda m: m.position @ n)
    return top.polarization > bottom.polarization


def _flat(spec: StickerSpec, thickness: float, polarization: float, face: float) -> Rect | Ring:
    """A uniform flat sticker (rect or flat ring) of ``thickness`` m whose top face is at z = ``face`` m."""
    pos = np.array([0.0, 0.0, face - thickness / 2])
    if spec.shape == "rect":
        return Rect(spec.length, spec.width, thickness, polarization, pos, np.eye(3))
    return Ring(spec.inner_radius, spec.outer_radius, thickness, polarization, pos, np.eye(3))


_PIECE_KINDS: dict[str, type[Disc] | type[Ring] | type[Rect]] = {"disc": Disc, "ring": Ring, "rect": Rect}


def _piece_magnet(p: Piece, rot: np.ndarray, origin: np.ndarray) -> Disc | Ring | Rect:
    """A piece of a deformed sticker as a magnet, rotated by ``rot`` and moved to ``origin`` (3,) m.
    The deformed sticker's pieces come from a checked spec, and a squeezed sleeve makes
    thousands a step, so they skip the magnets' checks (``physics.magnets.trusted``)."""
    kw: dict[str, object] = p.kwargs()
    kw["position"] = np.ascontiguousarray(rot @ np.asarray(kw["position"], float) + origin)
    kw["rotation"] = np.ascontiguousarray(rot @ np.asarray(kw["rotation"], float))
    if p.shape == "rect":
        kw["polarization"] = np.array([0.0, 0.0, kw["polarization"]])
    return trusted(_PIECE_KINDS[p.shape], **kw)


def _negated(m: Disc | Ring | Rect) -> Disc | Ring | Rect:
    """``m`` with its polarization reversed."""
    fields = {name: getattr(m, name) for name in m.__dataclass_fields__}
    fields["polarization"] = -m.polarization
    return trusted(type(m), **fields)


class WorldClock:
    """The `MujocoWorld`'s time as a clock: waiting steps the physics."""

    def __init__(self, world: MujocoWorld):
        self.world = world

    def now(self) -> float:
        return self.world.time

    def sleep(self, dt: float) -> None:
        if dt > 0:
            self.world.step(max(int(math.ceil(dt / self.world.timestep - 1e-9)), 1))

    def advance_to(self, t: float) -> None:
        self.sleep(t - self.world.time)


class MujocoMagnetometer(SimulatedMagnetometer):
    """The fingertip chip of a `MujocoWorld` (see the module docstring).

    Args:
        world: the world; its chip site is the chip's nominal pose.
        scene: sensor settings and imperfections, ambient field, and the remanence and
            imperfections of stickers it names (by the MuJoCo sticker names: ``key``,
            ``lock``, ``drawer1``...); default the shipped ``paper-disc`` scene.
        trial_seed: seeds noise and latency jitter (the truth comes from ``scene.seed``).
    """

    def __init__(self, world: MujocoWorld, scene: Scene | None = None, trial_seed: int | None = None):
        scene = load_scene("paper-disc") if scene is None else scene
        self.world, self.scene = world, scene
        self.ambient, self.chip = draw_fingertip_truth(scene)
        named = {s.name: i for i, s in enumerate(scene.stickers)}
        self._stickers: dict[str, _StickerModel] = {}
        for k, name in enumerate(world.sticker_names):
            mj = world.sticker_spec(name)
            user = scene.stickers[named[name]] if name in named else None
            idx = named.get(name, UNNAMED_SEED_BASE + k)
            imp = scene.imperfection(name) if name in named else StickerImperfection()
            truth = make_sticker_truth(local_spec(mj, user), imp, np.random.default_rng([scene.seed, 0x571C, idx]))
            self._stickers[name] = _StickerModel(mj, truth)
        self._models = [(name, self._stickers[name]) for name in world.sticker_names]  # world order
        settings = scene.sensor.settings
        rng = np.random.default_rng([scene.seed, 0x7121A1, trial_seed if trial_seed is not None else 0])
        period, ts = 1.0 / settings.rate_hz, world.timestep
        if period < ts - 1e-12:
            raise ConfigError(f"MujocoMagnetometer: rate {settings.rate_hz:g} Hz is faster than the "
                              f"physics step ({1 / ts:g} Hz)")
        t0 = world.time + ts * int(rng.integers(0, max(int(round(period / ts)), 1)))
        si = scene.sensor.imperfection
        super().__init__(WorldClock(world), settings, self._measure, rng, gain_matrix=self.chip.gain_matrix,
                         latency=si.latency, latency_jitter=si.latency_jitter, t0=t0)
        self._record_t: list[float] = []
        self._record_b: list[np.ndarray] = []
        self._k_next = 0
        self._k_first = 0
        self._t_arm = self._t0 - 0.5 * world.timestep  # the step time at which measurement k_next is taken
        world.add_post_step(self._on_step)

    # -- truth (the simulation's; no estimator may call these) ------------------------------
    def true_chip_pose(self) -> Pose:
        """The chip's true pose now (site pose with the mounting offset and tilt)."""
        return self.world.chip_pose() @ self.chip.in_site

    def true_field(self, chip: Pose | None = None, t: float | None = None) -> np.ndarray:
        """The true field (3,) T in the true chip frame, now (or at ``chip``, with the stickers
        where they are now)."""
        if chip is None:  # the site pose and the chip as built, without Pose objects (every sample)
            w = self.world
            rot_site = w.data.site_xmat[w.chip_site].reshape(3, 3)
            p = w.data.site_xpos[w.chip_site] + rot_site @ self.chip.in_site.position
            rot = rot_site @ self.chip.in_site.rotation
        else:
            p, rot = chip.position, chip.rotation
        t = self.world.time if t is None else t
        a = self.ambient
        d0 = p - a.origin
        b = a.field + a.gradient @ d0 + a.drift_direction * (a.drift_rate * t) \
            + a.wander * math.sin(2 * math.pi * t / a.wander_period)  # ambient.field_base at one point
        poses, comp = self.world.sticker_poses(copy=False), self.world.compression_values()
        for k, (name, model) in enumerate(self._models):
            pose = poses[name]
            d = p - pose.position
            if d @ d > FIELD_CUTOFF**2:
                continue
            local = pose.rotation.T @ d
            b = b + pose.rotation @ model.field_local(local[None], comp[k])[0]
        return rot.T @ b + a.hand_field

    def sticker_truth(self, name: str) -> StickerTruth:
        """One sticker's truth, in its own site frame."""
        return self._stickers[name].truth

    # -- recording at the measurement times ---------------------------------------------
    def _on_step(self, t: float) -> None:
        if t < self._t_arm:  # every physics step: one comparison until a measurement is due
            return
        t_due = self._t0 + self._k_next * self._period
        self._record_t.append(t_due)
        self._record_b.append(self.true_field(t=t_due))
        self._k_next += 1
        self._t_arm = self._t0 + self._k_next * self._period - 0.5 * self.world.timestep
        if len(self._record_t) > 4096 and self._k - self._k_first > 2048:  # forget what was delivered
            drop = self._k - self._k_first - 16
            del self._record_t[:drop], self._record_b[:drop]
            self._k_first += drop

    def _measure(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ks = np.rint((np.asarray(times) - self._t0) / self._period).astype(int) - self._k_first
        if len(ks) and (ks.min() < 0 or ks.max() >= len(self._record_b)):
            raise ConfigError(f"MujocoMagnetometer: measurement {ks.max() + self._k_first} was not recorded "
                              "(was the world stepped without its post-step hooks?)")
        b = np.stack([self._record_b[k] for k in ks]) if len(ks) else np.zeros((0, 3))
        return b, np.full(len(ks), self.chip.temperature)
