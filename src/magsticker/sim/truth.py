"""The simulation's truth: imperfect stickers as superpositions of simple magnets.

A real sticker is not a uniform magnet: particles settle while it cures (one face
denser), remanence varies from sticker to sticker, particles clump, and it sits on its
object a little tilted and off the spot its user measured (the scene's
``[sticker.imperfection]``, docs/scenes.md). Its truth field here is a superposition of
thin layers (with a magnetization gradient through the thickness) and small clumps (point
dipoles), so an estimator that assumes the ideal uniform magnet sees a realistic model
mismatch. A truth profile adds how it was made and glued (``sim.sticker_sources``): its
as-moulded sizes, a domed face, an in-plane density field. No estimator may import this
module.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from ..errors import ConfigError
from ..physics.compression import PressedDisc
from ..physics.magnets import Dipole, Disc, Magnet, MagnetGroup, Rect, Ring
from ..physics.tube import tube_tiles
from ..spec.scene import StickerImperfection
from ..spec.sticker import StickerSpec
from ..units import MU0
from .sticker_sources import StickerBuild, density_dipoles, dome_magnets, placed

#: layers through the thickness used to represent the settling gradient
N_LAYERS = 6
#: tiles around the circumference of a radially magnetized ring
N_RADIAL_TILES = 36


def sticker_elements(spec: StickerSpec, frame: np.ndarray, face_center: np.ndarray,
                     remanence: float, settling: float = 0.0, dense_face: int = -1,
                     layers: int = N_LAYERS) -> list[Magnet]:
    """Magnets that make up a sticker with a linear magnetization gradient.

    Args:
        spec: the sticker (shape and sizes).
        frame: (3, 3) columns u, v, n of the sticker in the base frame.
        face_center: (3,) centre of the approached face, m.
        remanence: mean remanence, T.
        settling: gradient amplitude (0 uniform): the dense face has (1 + settling) times
            the mean magnetization, the other face (1 - settling) times.
        dense_face: +1 if the approached face is the dense one, -1 if the far face is.
        layers: slices through the thickness.
    Returns:
        list of magnets (physics.magnets objects).
    """
    n = frame[:, 2]
    T = spec.thickness
    if spec.shape == "ring" and spec.magnetization == "radial":
        return _radial_ring_elements(spec, frame, face_center, remanence, settling, dense_face, layers)
    layers = layers if settling > 0 else 1
    out: list[Magnet] = []
    for k in range(layers):
        # layer centre, measured from the approached face inward: 0 .. T
        depth = (k + 0.5) * T / layers
        frac = 1.0 - 2.0 * depth / T  # +1 at the approached face, -1 at the far one
        scale = 1.0 + settling * dense_face * frac
        pos = face_center - n * depth
        t = T / layers
        pol = remanence * scale
        if spec.shape == "disc":
            out.append(Disc(spec.radius, t, pol, pos, frame))
        elif spec.shape == "ring":
            out.append(Ring(spec.inner_radius, spec.outer_radius, t, pol, pos, frame))
        else:
            out.append(Rect(spec.length, spec.width, t, pol, pos, frame))
    return out


def _radial_ring_elements(spec: StickerSpec, frame: np.ndarray, face_center: np.ndarray, remanence: float,
                          settling: float, dense_face: int, layers: int) -> list[Magnet]:
    """A sticker rolled around a tube: magnetized through its thickness, i.e. radially.

    Built of thin cuboid tiles around the circumference, each magnetized along its own
    radius. ``face_center`` is the point of the outer surface facing the sensor; the tube
    axis is the frame's u axis.
    """
    n = frame[:, 2]
    ro, ri = spec.outer_radius, spec.inner_radius
    center = face_center - n * ro
    w = 2 * np.pi * 0.5 * (ro + ri) / N_RADIAL_TILES
    radial_layers = 2 if settling > 0 else 1
    local_radials, local_rots = tube_tiles(N_RADIAL_TILES)
    radials, rots = local_radials @ frame.T, frame @ local_rots
    out: list[Magnet] = []
    for j in range(radial_layers):
        t = (ro - ri) / radial_layers
        r_mid = ro - (j + 0.5) * t
        frac = 1.0 - 2.0 * (ro - r_mid) / (ro - ri)
        pol = remanence * (1.0 + settling * dense_face * frac)
        for radial, rot in zip(radials, rots):  # local z = radial outward
            out.append(Rect(w * r_mid / (0.5 * (ro + ri)), spec.thickness, t, pol,
                            center + radial * r_mid, rot))
    return out


def ideal_sticker(spec: StickerSpec) -> MagnetGroup:
    """The uniform magnet a user would assume: nominal pose, nominal remanence."""
    return MagnetGroup(sticker_elements(spec, spec.frame, spec.center, spec.remanence))


@dataclass
class StickerTruth:
    """One sticker as it really is in a simulated world.

    Attributes:
        spec: the sticker as its user describes it.
        frame: (3, 3) true u, v, n (tilted from the nominal).
        face_center: (3,) true face centre, m.
        remanence: true mean remanence, T.
        magnets: the superposition that produces its field.
        imperfection: the scene's imperfection ranges it was drawn from.
        build: its truth profile's draw (as-moulded sizes, dome, density field, gluing).
        extra: the profile's magnets beside the layers and clumps (dome, density field).
    """

    spec: StickerSpec
    frame: np.ndarray
    face_center: np.ndarray
    remanence: float
    magnets: MagnetGroup
    imperfection: StickerImperfection = field(default_factory=StickerImperfection)
    build: StickerBuild | None = None
    extra: MagnetGroup | None = None

    @property
    def built(self) -> StickerSpec:
        """The sticker with its as-moulded sizes (the nominal ones without a profile)."""
        return self.spec if self.build is None else self.build.built

    @property
    def body_top(self) -> np.ndarray:
        """(3,) centre of the flat body's top face, m: the face centre below a dome."""
        dome = 0.0 if self.build is None else self.build.dome
        return self.face_center - self.frame[:, 2] * dome

    def field(self, points: ArrayLike) -> np.ndarray:
        """B (N, 3), T, at base-frame points (N, 3), m."""
        b = self.magnets.field(points)
        return b if self.extra is None else b + self.extra.field(points)


def make_sticker_truth(spec: StickerSpec, imp: StickerImperfection, rng: np.random.Generator,
                       build: StickerBuild | None = None, density_length: float = 6e-3) -> StickerTruth:
    """Draw one imperfect sticker: the nominal ``spec`` with the scene's ``[sticker.imperfection]``,
    made and glued as ``build`` says (a truth profile's draw; None: as nominal).
    ``density_length``: correlation length of the build's density field, m."""
    tilt = Rotation.from_rotvec(np.r_[rng.normal(0, imp.tilt, 2), 0.0] @ spec.frame.T) if imp.tilt else None
    frame = spec.frame if tilt is None else tilt.as_matrix() @ spec.frame
    shift = rng.normal(0, imp.center_offset, 2) if imp.center_offset else np.zeros(2)
    face_center = spec.center + frame[:, :2] @ shift
    built = spec
    if build is not None:
        frame, face_center = placed(spec, build, frame, face_center)
        built = build.built
    body_top = face_center if build is None else face_center - frame[:, 2] * build.dome
    remanence = spec.remanence * max(0.2, 1.0 + imp.remanence_spread * rng.standard_normal())
    dense_face = 1 if rng.random() < 0.5 else -1
    moment_total = remanence / MU0 * built.volume
    clump_fracs = imp.clump_strength * rng.uniform(0.5, 1.5, imp.clumps)
    # Clumps take their particles from the rest: the layers carry what is left.
    layer_scale = max(0.0, 1.0 - clump_fracs.sum())
    magnets = sticker_elements(built, frame, body_top, remanence * layer_scale,
                               imp.settling, dense_face)
    for frac in clump_fracs:
        p = _random_point_inside(built, frame, body_top, rng)
        direction = frame[:, 2] if not (spec.shape == "ring" and spec.magnetization == "radial") \
            else _radial_direction(built, frame, body_top, p)
        magnets.append(Dipole(direction * frac * moment_total, p))
    extra = None
    if build is not None:
        extra_magnets = (dome_magnets(build, frame, body_top, remanence)
                         + density_dipoles(build, frame, body_top, remanence, density_length))
        extra = MagnetGroup(extra_magnets) if extra_magnets else None
    return StickerTruth(spec, frame, face_center, remanence, MagnetGroup(magnets), imp, build, extra)


def _random_point_inside(spec: StickerSpec, frame: np.ndarray, face_center: np.ndarray,
                         rng: np.random.Generator) -> np.ndarray:
    """A point inside the sticker, kept 0.5 mm from its faces (clumps are inside)."""
    u, v, n = frame.T
    margin = min(0.5e-3, 0.25 * spec.thickness)
    if spec.shape == "ring" and spec.magnetization == "radial":
        center = face_center - n * spec.outer_radius
        phi = rng.uniform(0, 2 * np.pi)
        r = rng.uniform(spec.inner_radius + margin / 2, spec.outer_radius - margin / 2)
        radial = np.cos(phi) * n + np.sin(phi) * np.cross(u, n)
        return center + radial * r + u * rng.uniform(-0.45, 0.45) * spec.thickness
    depth = rng.uniform(margin, spec.thickness - margin)
    if spec.shape == "rect":
        a = rng.uniform(-0.45, 0.45) * spec.length
        b = rng.uniform(-0.45, 0.45) * spec.width
    else:
        r_lo = spec.inner_radius if spec.shape == "ring" else 0.0
        r_hi = spec.outer_radius if spec.shape == "ring" else spec.radius
        r = np.sqrt(rng.uniform(r_lo**2, (0.9 * r_hi) ** 2))
        phi = rng.uniform(0, 2 * np.pi)
        a, b = r * np.cos(phi), r * np.sin(phi)
    return face_center + u * a + v * b - n * depth


def _radial_direction(spec: StickerSpec, frame: np.ndarray, face_center: np.ndarray, p: np.ndarray) -> np.ndarray:
    axis, n = frame[:, 0], frame[:, 2]
    center = face_center - n * spec.outer_radius
    d = p - center
    d = d - axis * (d @ axis)
    return d / np.linalg.norm(d)


def pressed_disc(truth: StickerTruth) -> PressedDisc:
    """The truth sticker laid flat on the stand: its layers and clumps in its own frame.

    Raises ConfigError for shapes other than a disc (the paper's stand used discs; the
    deformed model exists for discs only).
    """
    spec = truth.built
    if spec.shape != "disc":
        raise ConfigError(f"the force stand models disc stickers; sticker {spec.name!r} is a "
                          f"{spec.shape}: allowed shape: disc")
    frame, c = truth.frame, truth.body_top
    layers = [m for m in truth.magnets if isinstance(m, Disc)]
    dipoles = [m for m in truth.magnets if isinstance(m, Dipole)]
    pol = np.array([m.polarization for m in layers])  # approached face first
    n = len(layers)
    dense = "top" if pol[0] >= pol[-1] else "bottom"
    settling = float(truth.imperfection.settling) if n > 1 else 0.0
    st = PressedDisc(spec.radius, spec.thickness, float(pol.mean()), settling, dense, n,
                      np.array([frame.T @ (d.position - c) for d in dipoles]).reshape(-1, 3),
                      np.array([frame.T @ d.moment for d in dipoles]).reshape(-1, 3),
                      float(spec.youngs_modulus))
    profile = st.mechanics().layers.magnetization[::-1] * st.remanence  # top slice first
    if not np.allclose(profile, pol, rtol=1e-9, atol=1e-15):
        raise ConfigError(f"sticker {spec.name!r}: its truth layers do not follow the linear settling "
                          "profile the mechanics model assumes")
    return st
