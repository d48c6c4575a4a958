"""A sticker as a moulded, hand-glued part: the profile sources of its truth.

A truth profile (``spec.truth_profile``) draws, per rig and sticker: its sizes within the
moulding tolerance, a domed face (the film that presses out the excess leaves a
meniscus), a smooth random in-plane particle-density field, and a hand's placement and
tilt. Each is a separate draw, so turning one off changes nothing else. Simulation truth
only.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial.transform import Rotation

from ..physics.magnets import Dipole, Disc, Magnet, Rect, Ring
from ..spec.sticker import StickerSpec
from ..spec.truth_profile import TruthProfile, mould_tolerance
from ..units import MU0

#: slices of the dome's lens (a paraboloid cap)
DOME_SLICES = 3
#: grid step of the density field's dipoles, m
DENSITY_STEP = 2e-3
#: random Fourier modes of the density field
DENSITY_MODES = 24


@dataclass(frozen=True)
class StickerBuild:
    """One sticker as made and glued (all zero or nominal under the ``none`` profile).

    Attributes:
        built: the sticker with its as-moulded sizes (m).
        dome: bulge of its face at the centre over the rim, m.
        density: sd of the in-plane particle-density field, fraction.
        placement: (2,) offset of its face centre along u, v, m.
        tilt: (2,) tilt about u, v, rad.
        density_seed: seed of the density field's modes.
    """

    built: StickerSpec
    dome: float = 0.0
    density: float = 0.0
    placement: np.ndarray = field(default_factory=lambda: np.zeros(2))
    tilt: np.ndarray = field(default_factory=lambda: np.zeros(2))
    density_seed: int = 0


def draw_build(spec: StickerSpec, profile: TruthProfile, rng: np.random.Generator) -> StickerBuild:
    """Draw the build of ``spec`` from ``profile``: one fixed number of draws per source."""
    z = rng.standard_normal(4)  # sizes: radius / outer, inner, length-width, thickness
    built = _sized(spec, profile.mould, z) if profile.mould else spec
    dome = abs(float(rng.standard_normal())) * profile.dome
    placement = rng.normal(0.0, 1.0, 2) * profile.placement
    tilt = rng.normal(0.0, 1.0, 2) * profile.placement_tilt
    density_seed = int(rng.integers(2**31))
    if spec.shape == "ring" and spec.magnetization == "radial":
        dome = 0.0  # a wrapped sticker has no free face to bulge
    return StickerBuild(built, dome, profile.density, placement, tilt, density_seed)


def _sized(spec: StickerSpec, tolerance_class: str, z: np.ndarray) -> StickerSpec:
    """``spec`` with each dimension moved by ``z`` sds (sd: half its tolerance in the class)."""
    def moved(size: float, k: int, closure: bool = False) -> float:
        return max(0.2 * size, size + z[k] * 0.5 * mould_tolerance(size, tolerance_class, closure))

    if spec.shape == "disc":
        return replace(spec, radius=moved(2 * spec.radius, 0) / 2, thickness=moved(spec.thickness, 3, True))
    if spec.shape == "ring":
        outer = moved(2 * spec.outer_radius, 0) / 2
        inner = min(moved(2 * spec.inner_radius, 1) / 2, 0.95 * outer)
        return replace(spec, outer_radius=outer, inner_radius=inner, thickness=moved(spec.thickness, 3, True))
    return replace(spec, length=moved(spec.length, 2), width=moved(spec.width, 1),
                   thickness=moved(spec.thickness, 3, True))


def placed(spec: StickerSpec, build: StickerBuild, frame: np.ndarray,
           face_center: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The glued frame (3, 3) and face centre (3,) m: the hand's tilt and offset, and a
    thicker part or a dome raising the face (the back stays on the object)."""
    if np.any(build.tilt):
        frame = Rotation.from_rotvec(np.r_[build.tilt, 0.0] @ frame.T).as_matrix() @ frame
    grow = (build.built.outer_radius - spec.outer_radius if spec.shape == "ring" and spec.magnetization == "radial"
            else build.built.thickness - spec.thickness)
    return frame, face_center + frame[:, :2] @ build.placement + frame[:, 2] * (grow + build.dome)


def dome_magnets(build: StickerBuild, frame: np.ndarray, body_top: np.ndarray, remanence: float) -> list[Magnet]:
    """The dome as a stack of thin slices above the flat body's top face ``body_top`` (3,) m."""
    if build.dome <= 0.0:
        return []
    s, n = build.built, frame[:, 2]
    h = build.dome / DOME_SLICES
    out: list[Magnet] = []
    for k in range(DOME_SLICES):
        scale = np.sqrt(1.0 - (k + 0.5) / DOME_SLICES)  # a paraboloid's radius at that height
        pos = body_top + n * (k + 1) * h
        if s.shape == "disc":
            out.append(Disc(s.radius * scale, h, remanence, pos, frame))
        elif s.shape == "ring":
            mid, half = 0.5 * (s.outer_radius + s.inner_radius), 0.5 * (s.outer_radius - s.inner_radius) * scale
            out.append(Ring(mid - half, mid + half, h, remanence, pos, frame))
        else:
            out.append(Rect(s.length * scale, s.width * scale, h, remanence, pos, frame))
    return out


def density_dipoles(build: StickerBuild, frame: np.ndarray, body_top: np.ndarray, remanence: float,
                    length: float) -> list[Magnet]:
    """The density field's departure from uniform: one dipole per grid cell at mid-depth,
    its moment the cell's excess (or lack) of particles; they sum to zero. ``length``:
    the field's correlation length, m."""
    s = build.built
    if build.density <= 0.0 or (s.shape == "ring" and s.magnetization == "radial"):
        return []
    a, b = _grid(s)
    rng = np.random.default_rng(build.density_seed)
    k = rng.normal(0.0, 1.0 / length, (DENSITY_MODES, 2))
    phase = rng.uniform(0, 2 * np.pi, DENSITY_MODES)
    delta = np.cos(np.c_[a, b] @ k.T + phase).sum(axis=1)
    delta = (delta - delta.mean()) / max(float(delta.std()), 1e-12) * build.density
    cell = DENSITY_STEP**2 * s.thickness * remanence / MU0
    u, v, n = frame.T
    mid = body_top - n * 0.5 * s.thickness
    return [Dipole(n * d * cell, mid + u * x + v * y) for x, y, d in zip(a, b, delta)]


def _grid(s: StickerSpec) -> tuple[np.ndarray, np.ndarray]:
    """Cell centres (a, b) in the face plane that lie inside the sticker, m."""
    half = s.outer_radius if s.shape == "ring" else s.radius if s.shape == "disc" else 0.5 * max(s.length, s.width)
    g = np.arange(-half + DENSITY_STEP / 2, half, DENSITY_STEP)
    a, b = (x.ravel() for x in np.meshgrid(g, g))
    r = np.hypot(a, b)
    if s.shape == "disc":
        keep = r <= s.radius
    elif s.shape == "ring":
        keep = (r <= s.outer_radius) & (r >= s.inner_radius)
    else:
        keep = (np.abs(a) <= s.length / 2) & (np.abs(b) <= s.width / 2)
    return a[keep], b[keep]
