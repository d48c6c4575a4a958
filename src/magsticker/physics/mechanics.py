"""Soft-sticker mechanics: force from compression, hysteresis, and the deformed sticker.

:class:`StickerMechanics` gives the force, N, on a pad compressing a sticker by ``delta`` m:
an exponential backbone of a porous elastomer composite (settled slices in series,
:func:`settled_layers`), times a rate-independent hysteresis factor, plus a small viscous
overstress with a broad relaxation spectrum. :func:`deformed_disc` gives a pressed disc
sticker, :func:`squeezed_ring` a sticker wrapped on a squeezed tube, as uniformly magnetized
pieces (:class:`Piece`) for the field kernels. SI units throughout.
The model, its constants and why: docs/notes/design-contact.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

from ..errors import ConfigError

SOLID_MODULUS = 100e3  #: Ecoflex 00-30 Young's modulus, Pa (paper)
POROSITY = 0.5  #: void fraction of the cast composite (inferred: docs/notes/design-contact.md)
MODULUS = SOLID_MODULUS * (1.0 - POROSITY) ** 2  #: small-strain modulus E0, Pa (Gibson-Ashby)
STIFFENING_STRAIN = 0.1861  #: eps_s, calibrated: 20 N at 1 mm for the T = 2, R = 10 mm disc
PARTICLE_FRACTION = 0.123  #: NdFeB volume fraction at 1:1 by weight (7.6 vs 1.07 g/cm^3)
HYSTERESIS = 0.12  #: h: loading / unloading run 12 % above / below the backbone
HYSTERESIS_TRAVEL = 0.03  #: c: branch switch over 3 % of the thickness
#: (tau s, weight): broad relaxation spectrum of the viscous overstress (fractions of F_e)
RELAXATION = ((0.03, 0.015), (0.3, 0.015), (3.0, 0.015), (30.0, 0.015))
PAD_SIZE = (0.018, 0.020)  #: Franka fingertip pad, m
PAD_AREA = PAD_SIZE[0] * PAD_SIZE[1]  #: m^2
PAD_RADIUS = float(np.sqrt(PAD_AREA / np.pi))  #: radius of the equal-area circle, m


def _guth_gold(phi):
    return 1.0 + 2.5 * phi + 14.1 * phi**2


@dataclass(frozen=True)
class Layers:
    """Slices of a settled sticker, listed from the *bottom* face (against the object) up.

    Attributes:
        fraction: (n,) thickness fraction of each slice (sums to 1).
        stiffness: (n,) modulus of each slice relative to the mean composite.
        magnetization: (n,) magnetization of each slice relative to the mean.
    """

    fraction: np.ndarray
    stiffness: np.ndarray
    magnetization: np.ndarray


def settled_layers(settling: float = 0.0, n_layers: int = 4, dense_face: str = "bottom") -> Layers:
    """The slices of a sticker whose particles settled toward ``dense_face``.

    Args:
        settling: s in [0, 1): particle fraction runs from phi0*(1+s) to phi0*(1-s), unitless.
        n_layers: number of slices (1 if ``settling`` is 0 is enough).
        dense_face: "bottom" (the face stuck to the object) or "top" (the face the pad touches).
    """
    if not 0.0 <= settling < 1.0:
        raise ConfigError(f"settling must be in [0, 1); got {settling}")
    if int(n_layers) < 1:
        raise ConfigError(f"n_layers must be >= 1; got {n_layers}")
    if dense_face not in ("bottom", "top"):
        raise ConfigError(f"dense_face must be 'bottom' or 'top'; got {dense_face!r}")
    n = int(n_layers)
    zeta = (np.arange(n) + 0.5) / n  # from the dense face
    if dense_face == "top":
        zeta = zeta[::-1]
    phi = PARTICLE_FRACTION * (1.0 + settling * (1.0 - 2.0 * zeta))
    return Layers(np.full(n, 1.0 / n), _guth_gold(phi) / _guth_gold(PARTICLE_FRACTION),
                  phi / PARTICLE_FRACTION)


@dataclass
class StickerMechanics:
    """Force on a pad compressing a soft sticker, with history (hysteresis, relaxation).

    Args:
        thickness: sticker thickness T, m.
        contact_area: loaded area (pad and sticker face overlap), m^2.
        modulus: small-strain modulus E0 of the composite, Pa.
        stiffening_strain: eps_s of the exponential backbone, unitless.
        hysteresis: h, unitless fraction of the backbone force.
        hysteresis_travel: c, branch-switch travel as a fraction of T.
        relaxation: ((tau s, weight), ...) viscous overstress spectrum.
        settling, n_layers, dense_face: see :func:`settled_layers`.
    """

    thickness: float
    contact_area: float
    modulus: float = MODULUS
    stiffening_strain: float = STIFFENING_STRAIN
    hysteresis: float = HYSTERESIS
    hysteresis_travel: float = HYSTERESIS_TRAVEL
    relaxation: tuple = RELAXATION
    settling: float = 0.0
    n_layers: int = 4
    dense_face: str = "bottom"
    layers: Layers = field(init=False, repr=False)

    def __post_init__(self):
        for name in ("thickness", "contact_area", "modulus", "stiffening_strain", "hysteresis_travel"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"StickerMechanics.{name} must be > 0; got {getattr(self, name)}")
        if not 0.0 <= self.hysteresis < 1.0:
            raise ConfigError(f"StickerMechanics.hysteresis must be in [0, 1); got {self.hysteresis}")
        n = self.n_layers if self.settling > 0 else 1
        self.layers = settled_layers(self.settling, n, self.dense_face)
        self._slice_c = self.modulus * self.layers.stiffness * self.stiffening_strain  # Pa per slice
        self._slice_he = self.layers.fraction * self.thickness * self.stiffening_strain  # slice height x eps_s, m
        self._tau = np.array([t for t, _ in self.relaxation], float)
        self._g = np.array([g for _, g in self.relaxation], float)
        self.reset()

    @classmethod
    def disc(cls, radius: float, thickness: float, pad_size=PAD_SIZE, **kw) -> StickerMechanics:
        """A disc of ``radius`` m and ``thickness`` m under a pad of ``pad_size`` (m, m)."""
        area = min(np.pi * radius**2, pad_size[0] * pad_size[1])
        return cls(thickness=thickness, contact_area=area, **kw)

    # -- equilibrium -------------------------------------------------------------------
    def _check(self, delta):
        if type(delta) is float and delta < self.thickness:  # the common case, without numpy
            return delta
        d = np.asarray(delta, float)
        if np.any(d >= self.thickness):
            raise ConfigError(f"compression {np.max(d) * 1e3:.3f} mm reaches the sticker thickness "
                              f"{self.thickness * 1e3:.3f} mm; allowed: below it (half is the damage limit)")
        return d

    def _stress(self, delta: float) -> float:
        """Backbone nominal stress, Pa, at compression ``delta`` m >= 0 (series slices)."""
        if delta <= 0:
            return 0.0
        es, c, he = self.stiffening_strain, self._slice_c, self._slice_he
        if len(c) == 1:
            return float(c[0] * np.expm1(delta / self.thickness / es))

        def gap(sig):
            return float(np.sum(he * np.log1p(sig / c))) - delta

        x = np.expm1(delta / (self.thickness * es))
        return brentq(gap, c.min() * x, c.max() * x, xtol=1e-9, rtol=1e-12)

    def layer_strains(self, delta: float) -> np.ndarray:
        """Compressive strain of each slice (bottom first), unitless, at ``delta`` m."""
        d = float(self._check(delta))
        sig = self._stress(max(d, 0.0))
        return self.stiffening_strain * np.log1p(sig / self._slice_c)

    def force_static(self, delta):
        """Equilibrium (long-time, middle-of-the-loop) force, N, at compression ``delta`` m."""
        d = self._check(delta)
        f = np.vectorize(lambda x: self._stress(x) * self.contact_area)(d)
        return f if np.ndim(d) else float(f)

    # -- history -----------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the history: undeformed, relaxed, no contact."""
        self.delta = 0.0
        self._z = 0.0
        self._fe = 0.0
        self._q = np.zeros(len(self._tau))
        self.force = 0.0

    def _branch_after(self, delta: float) -> float:
        """The Dahl state z after moving from the present compression to ``delta`` m."""
        dd = max(delta, 0.0) - max(self.delta, 0.0)
        if dd == 0.0:
            return self._z
        travel = self.hysteresis_travel * self.thickness
        target = np.sign(dd)
        return target + (self._z - target) * np.exp(-abs(dd) / travel)

    def trial_state(self, delta: float) -> tuple[float, float]:
        """(hysteresis factor, viscous overstress N) if the sticker moved to ``delta`` m now,
        without advancing its history: the force there is ``factor * F_e(delta) + overstress``
        (the overstress of the history so far, before this move's)."""
        return 1.0 + self.hysteresis * self._branch_after(delta), float(self._g @ self._q)

    def step(self, delta: float, dt: float) -> float:
        """Advance to compression ``delta`` m after ``dt`` s (linear in between); force, N.

        A negative ``delta`` means the pad is off the sticker (force 0, history relaxes).
        """
        if dt < 0:
            raise ConfigError(f"dt must be >= 0 s; got {dt}")
        if delta < 0 and self.delta <= 0 and self._fe == 0.0 and not self._q.any():
            self.delta, self.force = float(delta), 0.0  # off the sticker and relaxed: nothing changes
            return 0.0
        d = float(self._check(delta))
        self._z = self._branch_after(d)
        fe = self._stress(max(d, 0.0)) * self.contact_area
        dfe = fe - self._fe
        if dt > 0:
            decay = np.exp(-dt / self._tau)
            self._q = self._q * decay + dfe * self._tau / dt * (1.0 - decay)
        else:
            self._q = self._q + dfe
        self.delta, self._fe = d, fe
        force = fe * (1.0 + self.hysteresis * self._z) + float(self._g @ self._q)
        self.force = max(force, 0.0) if d > 0 else 0.0
        return self.force


# -- geometry of the deformed sticker -------------------------------------------------
@dataclass(frozen=True)
class Piece:
    """One uniformly magnetized body of a (deformed) sticker, for the field kernels.

    Attributes:
        shape: "disc" (dimensions: radius, thickness), "ring" (inner_radius,
            outer_radius, thickness) or "rect" (length, width, thickness), all m; the
            thickness runs along the body's own z axis.
        dimensions: as above, m.
        position: (3,) body centre in the sticker frame, m.
        rotation: (3, 3) body axes in the sticker frame (columns = body x, y, z).
        polarization: (3,) J = mu0 * M in the *body* frame, T.
    """

    shape: str
    dimensions: tuple
    position: np.ndarray
    rotation: np.ndarray
    polarization: np.ndarray

    def kwargs(self) -> dict:
        """Keyword arguments for ``physics.magnets.Disc/Ring/Rect`` (polarization as the
        number along local +z they take; every piece here is magnetized that way)."""
        names = {"disc": ("radius", "thickness"),
                 "ring": ("inner_radius", "outer_radius", "thickness"),
                 "rect": ("length", "width", "thickness")}[self.shape]
        kw = dict(zip(names, self.dimensions))
        kw.update(polarization=float(self.polarization[2]), position=self.position, rotation=self.rotation)
        return kw


@dataclass(frozen=True)
class DeformedSticker:
    """A sticker as pieces, in its own frame: origin at the centre of the undeformed
    approached face, z its outward normal (toward the pad).

    Attributes:
        pieces: the bodies whose fields add up to the sticker's.
        top_face: z of the pressed face after deformation, m (the pad's surface).
        compression: how far the pad moved in from first contact, m.
    """

    pieces: list
    top_face: float
    compression: float


def _axial_piece(shape, dims, z_centre, polarization):
    return Piece(shape, tuple(float(d) for d in dims), np.array([0.0, 0.0, z_centre]),
                 np.eye(3), np.array([0.0, 0.0, float(polarization)]))


def deformed_disc(radius: float, thickness: float, remanence: float, compression: float,
                  mechanics: StickerMechanics | None = None, pad_radius: float = PAD_RADIUS,
                  lateral_flow: float = 0.0) -> DeformedSticker:
    """A disc sticker pressed by a flat pad, as stacked disc and ring pieces.

    Args:
        radius: disc radius, m.
        thickness: undeformed thickness T, m.
        remanence: mean polarization Br of the composite, T (through the thickness, +z).
        compression: pad travel into the sticker, m (0 <= compression < T).
        mechanics: gives the slices and their strains (settling); a uniform sticker if None.
        pad_radius: radius of the pad's equal-area circle, m; the pad presses r < min(R, it).
        lateral_flow: fraction of the lost volume that flows out to a rim bulge (with its
            particles) rather than closing pores, unitless in [0, 1].
    """
    if radius <= 0 or thickness <= 0:
        raise ConfigError(f"disc radius and thickness must be > 0 m; got {radius}, {thickness}")
    if not 0.0 <= lateral_flow <= 1.0:
        raise ConfigError(f"lateral_flow must be in [0, 1]; got {lateral_flow}")
    mech = mechanics or StickerMechanics(thickness, np.pi * radius**2)
    if abs(mech.thickness - thickness) > 1e-12:
        raise ConfigError(f"mechanics is for T = {mech.thickness} m, the disc has T = {thickness} m")
    if compression < 0:
        raise ConfigError(f"compression must be >= 0 m; got {compression}")
    strains = mech.layer_strains(compression) if compression > 0 else np.zeros(len(mech.layers.fraction))
    a = min(radius, pad_radius)
    h0 = mech.layers.fraction * thickness
    h1 = h0 * (1.0 - strains)
    pieces = []
    z_under, z_out = -thickness, -thickness
    for k in range(len(h0)):
        j = remanence * mech.layers.magnetization[k]
        lost = h0[k] - h1[k]
        j_under = j * (h0[k] - lateral_flow * lost) / h1[k]  # particles conserved
        pieces.append(_axial_piece("disc", (a, h1[k]), z_under + h1[k] / 2, j_under))
        rim_h = h1[k] if a >= radius else h0[k]
        if a < radius:
            pieces.append(_axial_piece("ring", (a, radius, h0[k]), z_out + h0[k] / 2, j))
        if lateral_flow > 0 and lost > 0:
            r_out = np.sqrt(radius**2 + a**2 * lateral_flow * lost / rim_h)
            zc = (z_under if a >= radius else z_out) + rim_h / 2
            pieces.append(_axial_piece("ring", (radius, r_out, rim_h), zc, j))
        z_under += h1[k]
        z_out += h0[k]
    return DeformedSticker(pieces, z_under, float(compression))


def squeezed_ring(inner_radius: float, outer_radius: float, height: float, remanence: float,
                  gap: float, wall: float = 0.6e-3, tiles_per_half_turn: int = 24,
                  far_side_fixed: bool = False, indent: float = 0.0,
                  lateral_flow: float = 0.0) -> DeformedSticker:
    """A flat sticker wrapped around a squeezable tube (the pipette bulb), squeezed by two pads.

    The wrapped sticker is magnetized radially outward, bends without stretching (its
    mid-surface perimeter kept) and keeps its thickness. The pads (faces ``gap`` apart)
    flatten the tube into a stadium: two flat runs joined by half-circles of outer radius
    ``gap / 2``, as rect tiles. Frame: origin at the undeformed approached point of the
    outer surface, z its outward normal, the undeformed tube axis along y through
    (0, 0, -outer_radius). ``top_face`` is the pad's face.

    Args:
        inner_radius, outer_radius: of the wrapped sticker, m (the tube's outer radius is
            ``inner_radius``).
        height: along the tube axis, m.
        remanence: polarization of the sticker, T (outward).
        gap: distance between the two pads, m; from ``2 * (wall + thickness)`` (tube fully
            collapsed) to ``2 * outer_radius`` (just touching).
        wall: tube wall thickness, m (two walls remain when collapsed).
        tiles_per_half_turn: rect pieces per half-circle.
        far_side_fixed: False: both pads moved in about the fixed axis (the near face at
            ``z = gap/2 - outer_radius``); True: the far face stays at ``z = -2 *
            outer_radius`` and the near face follows the pad (``z = gap - 2 * outer_radius``).
        indent: the pad's indentation of the sleeve's wall at the contact centre, m, in
            [0, 0.9 * thickness]: a strip of depth ``indent - x**2 / (2 R)`` under the flat pad.
        lateral_flow: fraction of the indented volume that flows out to two bulges beside
            the strip, in [0, 1] (the rest closes pores: a thinner, denser wall).
    """
    t = _check_ring(inner_radius, outer_radius, height, gap, wall, indent, lateral_flow)
    r_mid0 = 0.5 * (inner_radius + outer_radius)
    r_mid = min(gap / 2.0, outer_radius) - t / 2.0
    flat = np.pi * (r_mid0 - r_mid)  # perimeter kept: 2*flat + 2*pi*r_mid = 2*pi*r_mid0
    shift = -(outer_radius - gap / 2.0) if far_side_fixed else 0.0  # squeezed axis below the undeformed one
    axis = np.array([0.0, 0.0, -outer_radius + shift])
    pieces = _stadium(axis, flat, r_mid, int(tiles_per_half_turn), height, t, float(remanence))
    near = gap / 2.0 - outer_radius + shift
    if indent > 0:
        pieces = _indented(pieces, near - indent, t, lateral_flow)
    return DeformedSticker(pieces, float(near - indent), float(indent - near))


def _check_ring(inner_radius: float, outer_radius: float, height: float, gap: float, wall: float,
                indent: float, lateral_flow: float) -> float:
    """The wrapped sticker's thickness, m; ConfigError for an impossible ring or squeeze."""
    t = outer_radius - inner_radius
    if t <= 0 or height <= 0 or inner_radius <= 0:
        raise ConfigError(f"ring needs 0 < inner_radius < outer_radius and height > 0 (m); got "
                          f"{inner_radius}, {outer_radius}, {height}")
    g_min = 2.0 * (wall + t)
    if not g_min - 1e-12 <= gap <= 2.0 * outer_radius + 1e-12:
        raise ConfigError(f"gap {gap * 1e3:.3f} mm outside [{g_min * 1e3:.3f}, "
                          f"{2e3 * outer_radius:.3f}] mm (tube collapsed .. just touching)")
    if not 0.0 <= indent <= 0.9 * t + 1e-12:
        raise ConfigError(f"indent {indent * 1e3:.3f} mm outside [0, {0.9e3 * t:.3f}] mm (0.9 of the wall)")
    if not 0.0 <= lateral_flow <= 1.0:
        raise ConfigError(f"lateral_flow must be in [0, 1]; got {lateral_flow}")
    return t


def _stadium(axis: np.ndarray, flat: float, r_mid: float, n_c: int, height: float, t: float,
             remanence: float) -> list:
    """Rect tiles of a stadium about ``axis``: flat runs of length ``flat`` m at mid-surface
    radius ``r_mid`` m, each followed by a half-circle of ``n_c`` tiles; in loop order from
    the near run's -x end, magnetized outward."""
    pieces = []
    n_f = int(np.ceil(flat / (np.pi * r_mid / n_c))) if flat > 1e-9 else 0
    pol = np.array([0.0, 0.0, remanence])
    for side in (+1.0, -1.0):  # near (+z) and far (-z) runs
        for i in range(n_f):
            x = (-flat / 2 + (i + 0.5) * flat / n_f) * side
            pieces.append(_tile(axis, x, side * r_mid, np.array([side, 0, 0]), np.array([0, 0, side]),
                                flat / n_f, height, t, pol))
        xc = side * flat / 2  # half-circle centre, +x side for +1
        for i in range(n_c):
            # side +1: from +z down through +x to -z; side -1: from -z through -x to +z
            phi = side * (np.pi / 2) - np.pi * (i + 0.5) / n_c
            nrm = np.array([np.cos(phi), 0.0, np.sin(phi)])
            pieces.append(_tile(axis, xc + r_mid * nrm[0], r_mid * nrm[2], np.array([-nrm[2], 0, nrm[0]]), nrm,
                                np.pi * r_mid / n_c, height, t, pol))
    return pieces


def _indented(tiles: list, pad_z: float, t: float, flow: float) -> list:
    """The wrapped tiles (in loop order, the first at the near run's -x end) pressed by the
    flat pad at z = ``pad_z``: thinner under the pad, denser by what did not flow, and the
    flowed volume added as thickness beside the strip, over as wide a band again. The
    strip's edge is where the outer face meets the pad (interpolated between tiles) and the
    band's weights ramp over a tile at both ends, so the shape moves smoothly with the pad
    (a bulge stepping from tile to tile made the signal jump by several uT)."""
    pos = np.array([p.position for p in tiles])
    nrm = np.array([p.rotation[:, 2] for p in tiles])
    length = np.array([p.dimensions[0] for p in tiles])
    outer = pos[:, 2] + nrm[:, 2] * t / 2
    s = np.where(nrm[:, 2] > 0, np.clip(outer - pad_z, 0.0, 0.9 * t) * np.clip(nrm[:, 2], 0, 1), 0.0)
    # arc position from the near run's centre (the loop starts at its -x end), wrapped
    u = np.cumsum(length) - length / 2
    near_flat = [k for k in range(len(tiles)) if nrm[k, 2] > 1 - 1e-9 and pos[k, 2] > pos[:, 2].mean()]
    u0 = (u[near_flat[0]] - length[near_flat[0]] / 2 + u[near_flat[-1]] + length[near_flat[-1]] / 2) / 2 \
        if near_flat else 0.0
    perim = length.sum()
    u = (u - u0 + perim / 2) % perim - perim / 2
    pressed = s > 0
    grow = np.zeros(len(tiles))
    ramp = length.max()  # the half-circle's tiles (the flat runs' are no longer)
    if pressed.any() and flow > 0:
        above = np.where(nrm[:, 2] > 0, outer - pad_z, -np.inf)  # > 0: the outer face is past the pad
        for sign in (1.0, -1.0):
            side = pressed & (sign * u >= 0)
            vol = flow * float(np.sum((s * length)[side] * np.where(u[side] == 0, 0.5, 1.0)))
            edge = _contact_edge(sign * u, above)
            if vol <= 0 or edge <= 0:
                continue
            v = sign * u - edge  # from the strip's edge outward
            w = np.clip(v / ramp, 0.0, 1.0) * np.clip((edge - v) / ramp, 0.0, 1.0) * ~pressed
            if (w * length).sum() > 0:
                grow += vol * w / float((w * length).sum())
    out = []
    for k, p in enumerate(tiles):
        th = t - s[k] + grow[k]
        j = p.polarization * (t - flow * s[k]) / (t - s[k])  # particles that did not flow stay
        centre = p.position + nrm[k] * (grow[k] - s[k]) / 2  # the inner face stays on the tube
        out.append(Piece("rect", (p.dimensions[0], p.dimensions[1], float(th)), centre, p.rotation, j))
    return out


def _contact_edge(v: np.ndarray, above: np.ndarray) -> float:
    """Arc position (m) along one side (``v`` >= 0 from the near run's centre) where the
    tiles' outer face ``above`` (m past the pad, by tile) falls to zero, interpolated; 0
    without contact on that side."""
    on = np.where(v >= 0)[0]
    order = on[np.argsort(v[on])]
    if not len(order) or above[order[0]] <= 0:
        return 0.0
    for a, b in zip(order, order[1:]):
        if above[b] <= 0:
            ya, yb = above[a], max(above[b], -1.0)
            return float(v[a] + (v[b] - v[a]) * ya / (ya - yb)) if np.isfinite(above[b]) else float(v[a])
    return float(v[order[-1]])


def _tile(axis, x, z, tangent, normal, length, height, t, pol) -> Piece:
    rot = np.column_stack([tangent, [0.0, 1.0, 0.0], normal]).astype(float)
    if np.linalg.det(rot) < 0:
        rot[:, 0] = -rot[:, 0]
    return Piece("rect", (float(length), float(height), float(t)), axis + np.array([x, 0.0, z]), rot, pol)
