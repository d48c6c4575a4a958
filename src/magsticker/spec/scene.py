"""Scene files (TOML): stickers, sensor, ambient field, arm and trial starts.

Human units at the edge (mm, uT, N, degrees, s, Hz, kPa), converted here, once, to SI.
Unknown keys, wrong types and impossible values are refused with the file, the key
and what is allowed (:class:`magsticker.errors.SceneError`). The ``imperfection`` tables
parse into ``Scene.imperfections`` (the simulated truth, for ``magsticker.sim`` only).
Every key with its unit, default and allowed range: docs/scenes.md.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, SceneError
from ..sensors.mlx90393 import MLX90393Settings
from ..units import DEG, KPA, MM, UT
from .perception import Perception, parse_perception
from .sticker import SHAPES, StickerSpec
from .truth_profile import PROFILES, TruthProfile, is_none
from .validation import TableReader, read_toml


@dataclass(frozen=True)
class StickerImperfection:
    """Simulation truth only: how this sticker departs from a uniform magnet.

    Attributes:
        settling: magnetization gradient through the thickness, fraction (0 uniform; 0.3
            means the denser face is magnetized 1.3x the mean, the other 0.7x).
        remanence_spread: sd of a random scale on remanence, fraction.
        clumps: number of random particle clumps.
        clump_strength: mean moment of one clump as a fraction of the sticker's moment.
        tilt: sd of the sticker's tilt on its object (adhesive, curved surface), rad.
        center_offset: sd of the sticker's placement error in its face plane, m (the
            face centre a user measures is not exactly the magnet's).
    """

    settling: float = 0.3
    remanence_spread: float = 0.1
    clumps: int = 5
    clump_strength: float = 0.005
    tilt: float = 1.0 * DEG
    center_offset: float = 0.0


@dataclass(frozen=True)
class SensorImperfection:
    """Simulation truth only: the chip as built. Lengths m, angles rad, times s."""

    mount_offset: float = 0.2 * MM
    tilt: float = 1.0 * DEG
    gain_error: float = 0.01
    cross_axis: float = 0.005
    latency: float = 0.015
    latency_jitter: float = 0.003


@dataclass(frozen=True)
class SensorSpec:
    chip: str = "mlx90393"
    settings: MLX90393Settings = field(default_factory=MLX90393Settings)
    depth: float = 2 * MM
    imperfection: SensorImperfection = field(default_factory=SensorImperfection)


@dataclass(frozen=True)
class AmbientSpec:
    """Ambient field: uniform (3,) T, gradient magnitude T/m, drift T/s."""

    field: np.ndarray = field(default_factory=lambda: np.array([20.0, -5.0, 45.0]) * UT)
    gradient: float = 50.0 * UT
    drift: float = 0.5 * UT / 60.0


@dataclass(frozen=True)
class ArmSpec:
    """Arm errors and default speed: m, m, m/s.

    ``settle_offset`` (3,) m, base frame: where the arm comes to rest relative to each
    commanded target, and honestly reports (its encoders see it). An arm under Cartesian
    impedance control with an unmodelled load hangs ``m g / K`` below every target (the
    paper's frankapy moves: K = 3000 N/m, so 0.1 kg is 0.33 mm). Poses it measured while
    scanning are right; only a commanded move lands off. Zero by default.
    """

    repeatability: float = 0.1 * MM
    accuracy: float = 0.3 * MM
    speed: float = 10 * MM
    settle_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True)
class StartSpec:
    """Where localization trials begin, relative to the target sticker's face (u, v, n), m."""

    mode: str = "random"
    offset: np.ndarray = field(default_factory=lambda: np.array([5.0, 5.0, 10.0]) * MM)
    box: float = 20 * MM
    standoff: float = 10 * MM


@dataclass(frozen=True)
class Scene:
    name: str = "scene"
    seed: int = 1
    stickers: tuple[StickerSpec, ...] = ()
    #: the simulated truth of each sticker, in the order of ``stickers``
    imperfections: tuple[StickerImperfection, ...] = ()
    sensor: SensorSpec = field(default_factory=SensorSpec)
    ambient: AmbientSpec = field(default_factory=AmbientSpec)
    arm: ArmSpec = field(default_factory=ArmSpec)
    start: StartSpec = field(default_factory=StartSpec)
    perception: Perception = field(default_factory=Perception)
    source: str = "<memory>"
    #: the truth sources no model has (``spec.truth_profile``); the default adds none
    profile: TruthProfile = field(default_factory=TruthProfile)

    def sticker(self, name: str | None = None) -> StickerSpec:
        if not self.stickers:
            raise SceneError(self.source, "sticker", "the scene has no sticker")
        if name is None:
            return self.stickers[0]
        for s in self.stickers:
            if s.name == name:
                return s
        raise SceneError(self.source, "sticker", f"no sticker named {name!r}; have "
                         f"{[s.name for s in self.stickers]}")

    def imperfection(self, name: str | None = None) -> StickerImperfection:
        """The simulated truth of sticker ``name`` (the first if None): for ``magsticker.sim`` only."""
        spec = self.sticker(name)
        if len(self.imperfections) != len(self.stickers):
            return StickerImperfection()
        return self.imperfections[[s.name for s in self.stickers].index(spec.name)]


# --------------------------------------------------------------------------- parsing


def _sticker(r: TableReader, index: int) -> tuple[StickerSpec, StickerImperfection]:
    name = r.string("name", f"sticker{index}")
    shape = r.string("shape", "disc", SHAPES)

    def positive_mm(key: str, default: float) -> float:
        return r.number(key, default, minimum=0.0, strict_min=True, unit="mm")

    d = StickerSpec()  # the sizes the shape does not use keep their defaults
    radius, inner_radius, outer_radius, length, width = d.radius, d.inner_radius, d.outer_radius, d.length, d.width
    magnetization = d.magnetization
    if shape == "disc":
        radius = positive_mm("radius_mm", 10.0) * MM
    elif shape == "ring":
        inner_mm = positive_mm("inner_radius_mm", 8.0)
        outer_mm = positive_mm("outer_radius_mm", 13.0)
        if inner_mm >= outer_mm:
            raise r.err("inner_radius_mm", f"must be smaller than outer_radius_mm ({outer_mm:g}); "
                        f"instead received {inner_mm:g}")
        inner_radius, outer_radius = inner_mm * MM, outer_mm * MM
        magnetization = r.string("magnetization", "axial", ("axial", "radial"))
    else:
        length = positive_mm("length_mm", 25.0) * MM
        width = positive_mm("width_mm", 8.0) * MM
    thickness = positive_mm("thickness_mm", 2.0) * MM
    rem = r.number("remanence_uT", 4000.0, minimum=0.0, strict_min=True, unit="uT") * UT
    center = r.vector("center_mm", [500.0, 0.0, 0.0], unit="mm") * MM
    normal = r.vector("normal", [0.0, 0.0, 1.0], nonzero=True)
    normal = normal / np.linalg.norm(normal)
    yaw = r.number("yaw_deg", 0.0, unit="deg") * DEG
    axis = None
    if magnetization == "radial":
        axis = r.vector("axis", [0.0, 0.0, 1.0], nonzero=True)
        axis = axis / np.linalg.norm(axis)
        if abs(axis @ normal) > 1e-6:
            raise r.err("axis", "must be perpendicular to normal for a radially magnetized ring")
    E = r.number("youngs_modulus_kPa", 100.0, minimum=0.0, strict_min=True, unit="kPa") * KPA
    ri = r.sub("imperfection")
    di = StickerImperfection()
    imp = StickerImperfection(
        settling=ri.number("settling", di.settling, minimum=0.0, maximum=0.95),
        remanence_spread=ri.number("remanence_spread", di.remanence_spread, minimum=0.0, maximum=0.5),
        clumps=ri.number("clumps", di.clumps, minimum=0, maximum=1000, integer=True),
        clump_strength=ri.number("clump_strength", di.clump_strength, minimum=0.0, maximum=0.5),
        tilt=ri.number("tilt_deg", di.tilt / DEG, minimum=0.0, maximum=30.0, unit="deg") * DEG,
        center_offset=ri.number("center_offset_mm", di.center_offset / MM, minimum=0.0,
                                maximum=20.0, unit="mm") * MM,
    )
    ri.done()
    r.done()
    spec = StickerSpec(name=name, shape=shape, radius=radius, inner_radius=inner_radius, outer_radius=outer_radius,
                       length=length, width=width, thickness=thickness, remanence=rem, center=center,
                       normal=normal, yaw=yaw, magnetization=magnetization, axis=axis, youngs_modulus=E)
    return spec, imp


def _sensor(r: TableReader) -> SensorSpec:
    chip = r.string("chip", "mlx90393", ("mlx90393",))
    gain_sel = r.number("gain_sel", 7, minimum=0, maximum=7, integer=True)
    resolution = r.number("resolution", 0, minimum=0, maximum=3, integer=True)
    oversampling = r.number("oversampling", 0, minimum=0, maximum=3, integer=True)
    digital_filter = r.number("digital_filter", 4, minimum=0, maximum=7, integer=True)
    hallconf = r.number("hallconf", 0xC, integer=True)
    rate_hz = r.number("rate_hz", 100.0, minimum=0.0, strict_min=True, unit="Hz")
    try:
        settings = MLX90393Settings(gain_sel=gain_sel, resolution=resolution, oversampling=oversampling,
                                    digital_filter=digital_filter, hallconf=hallconf, rate_hz=rate_hz)
    except ConfigError as e:
        raise SceneError(r.file, r.path, str(e)) from None
    depth = r.number("depth_mm", 2.0, minimum=0.0, unit="mm") * MM
    ri = r.sub("imperfection")
    d = SensorImperfection()
    imp = SensorImperfection(
        mount_offset=ri.number("mount_offset_mm", d.mount_offset / MM, minimum=0.0, maximum=5.0, unit="mm") * MM,
        tilt=ri.number("tilt_deg", d.tilt / DEG, minimum=0.0, maximum=20.0, unit="deg") * DEG,
        gain_error=ri.number("gain_error", d.gain_error, minimum=0.0, maximum=0.5),
        cross_axis=ri.number("cross_axis", d.cross_axis, minimum=0.0, maximum=0.5),
        latency=ri.number("latency_ms", d.latency * 1e3, minimum=0.0, maximum=1000.0, unit="ms") * 1e-3,
        latency_jitter=ri.number("latency_jitter_ms", d.latency_jitter * 1e3, minimum=0.0, maximum=1000.0,
                                 unit="ms") * 1e-3,
    )
    ri.done()
    r.done()
    return SensorSpec(chip=chip, settings=settings, depth=depth, imperfection=imp)


def _ambient(r: TableReader) -> AmbientSpec:
    a = AmbientSpec(
        field=r.vector("field_uT", [20.0, -5.0, 45.0], unit="uT") * UT,
        gradient=r.number("gradient_uT_per_m", 50.0, minimum=0.0, unit="uT/m") * UT,
        drift=r.number("drift_uT_per_min", 0.5, minimum=0.0, unit="uT/min") * UT / 60.0,
    )
    r.done()
    return a


def _arm(r: TableReader) -> ArmSpec:
    a = ArmSpec(
        repeatability=r.number("repeatability_mm", 0.1, minimum=0.0, maximum=10.0, unit="mm") * MM,
        accuracy=r.number("accuracy_mm", 0.3, minimum=0.0, maximum=50.0, unit="mm") * MM,
        speed=r.number("speed_mm_s", 10.0, minimum=0.0, strict_min=True, maximum=250.0, unit="mm/s") * MM,
        settle_offset=r.vector("settle_offset_mm", [0.0, 0.0, 0.0], unit="mm") * MM,
    )
    if np.linalg.norm(a.settle_offset) > 5 * MM:
        raise r.err("settle_offset_mm", "must be at most 5 mm long (a controller's steady-state error); "
                    f"instead received {np.round(a.settle_offset / MM, 3).tolist()}")
    r.done()
    return a


def _start(r: TableReader) -> StartSpec:
    s = StartSpec(
        mode=r.string("mode", "random", ("constant", "random")),
        offset=r.vector("offset_mm", [5.0, 5.0, 10.0], unit="mm") * MM,
        box=r.number("box_mm", 20.0, minimum=0.0, unit="mm") * MM,
        standoff=r.number("standoff_mm", 10.0, minimum=0.0, strict_min=True, unit="mm") * MM,
    )
    r.done()
    return s


def parse_scene(data: dict[str, Any], source: str = "<memory>") -> Scene:
    """Build a :class:`Scene` from parsed TOML; raises :class:`SceneError`."""
    r = TableReader(source, "", data)
    name = r.string("name", Path(source).stem if source != "<memory>" else "scene")
    seed = r.number("seed", 1, minimum=0, integer=True)
    profile = PROFILES[r.string("profile", "none", tuple(PROFILES))]
    raw = r.table.pop("sticker", [])
    if isinstance(raw, dict):
        raw = [raw]
    if not isinstance(raw, list):
        raise SceneError(source, "sticker", "must be an array of tables ([[sticker]])")
    parsed = [_sticker(TableReader(source, f"sticker[{i}]", t), i) for i, t in enumerate(raw)]
    stickers = tuple(spec for spec, _ in parsed)
    imperfections = tuple(imp for _, imp in parsed)
    names = [s.name for s in stickers]
    if len(set(names)) != len(names):
        raise SceneError(source, "sticker", f"sticker names must be unique; instead received {names}")
    sensor = _sensor(r.sub("sensor"))
    ambient = _ambient(r.sub("ambient"))
    arm = _arm(r.sub("arm"))
    start = _start(r.sub("start"))
    perception = parse_perception(r.sub("perception"))
    r.done()
    return Scene(name=name, seed=seed, stickers=stickers, imperfections=imperfections, sensor=sensor, ambient=ambient,
                 arm=arm, start=start, perception=perception, source=str(source), profile=profile)


def load_scene(path: str | os.PathLike[str]) -> Scene:
    """Load a scene file, or a scene shipped with magsticker by name (``paper-disc``)."""
    p = resolve_scene_path(path)
    return parse_scene(read_toml(p), str(p))


def shipped_scenes() -> dict[str, Path]:
    """The scene files shipped with magsticker, by name."""
    d = Path(__file__).resolve().parent.parent / "scenes"
    return {p.stem: p for p in sorted(d.glob("*.toml"))}


def resolve_scene_path(path: str | os.PathLike[str]) -> Path:
    """``path`` itself if it is a file (or looks like one), else the shipped scene of that name."""
    p = Path(path)
    if p.exists() or p.suffix == ".toml" or "/" in str(path):
        return p
    shipped = shipped_scenes()
    if str(path) in shipped:
        return shipped[str(path)]
    raise SceneError(str(path), "file", f"does not exist and is not a shipped scene "
                     f"({', '.join(shipped) or 'none'})")


def describe(scene: Scene) -> str:
    """A human summary of a parsed scene, in human units."""
    s = scene.sensor
    lines = [f"scene {scene.name!r} (seed {scene.seed}) from {scene.source}"]
    for st in scene.stickers:
        if st.shape == "disc":
            size = f"R {st.radius / MM:g} mm"
        elif st.shape == "ring":
            size = f"ID {2 * st.inner_radius / MM:g} / OD {2 * st.outer_radius / MM:g} mm ({st.magnetization})"
        else:
            size = f"{st.length / MM:g} x {st.width / MM:g} mm"
        c = np.round(st.center / MM, 3).tolist()
        n = np.round(st.normal, 4).tolist()
        im = scene.imperfection(st.name)
        lines.append(f"  sticker {st.name!r}: {st.shape} {size}, T {st.thickness / MM:g} mm, "
                     f"Br {st.remanence / UT:g} uT, face centre {c} mm, normal {n}; truth: settling "
                     f"{im.settling:g}, spread {im.remanence_spread:g}, {im.clumps} clumps")
    lines.append(f"  sensor: {s.chip} {s.settings.describe()}, depth {s.depth / MM:g} mm, LSB "
                 f"{np.round(s.settings.lsb / UT, 3).tolist()} uT, "
                 f"range +-{np.round(s.settings.field_range / UT, 0).tolist()} uT, "
                 f"noise {np.round(s.settings.noise_sd / UT, 2).tolist()} uT RMS")
    si = s.imperfection
    lines.append(f"  sensor truth: mount {si.mount_offset / MM:g} mm sd, tilt {si.tilt / DEG:g} deg sd, gain "
                 f"{si.gain_error:g}, cross-axis {si.cross_axis:g}, latency {si.latency * 1e3:g} +- "
                 f"{si.latency_jitter * 1e3:g} ms")
    a = scene.ambient
    lines.append(f"  ambient: {np.round(a.field / UT, 2).tolist()} uT, gradient {a.gradient / UT:g} uT/m, "
                 f"drift {a.drift / UT * 60:g} uT/min")
    lines.append(f"  arm: repeatability {scene.arm.repeatability / MM:g} mm, accuracy "
                 f"{scene.arm.accuracy / MM:g} mm, speed {scene.arm.speed / MM:g} mm/s, settles "
                 f"{np.round(scene.arm.settle_offset / MM, 3).tolist()} mm off each target")
    if not is_none(scene.profile):
        lines.append(f"  truth profile: {scene.profile.name}")
    start = scene.start
    lines.append(f"  start: {start.mode}, offset {np.round(start.offset / MM, 2).tolist()} mm, box "
                 f"+-{start.box / MM:g} mm, standoff {start.standoff / MM:g} mm")
    return "\n".join(lines)
