"""A disc sticker pressed under the fingertip pad, as magnets.

The pad compresses the disc by ``compression`` m; each settling slice thins by its own
equilibrium strain (``physics.mechanics.StickerMechanics``) and keeps its particles, so
its moment is conserved; a clump under the pad keeps its fractional height inside its
slice, a clump outside the pad does not move. Frame: origin at the centre of the
undeformed top face, z along the magnetization (out of the face the pad touches).
Used by the force stand, the fast world and the touch of a registration
(docs/notes/2026-12-17-registration-touch.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .magnets import Dipole, Disc, MagnetGroup, Rect, Ring
from .mechanics import MODULUS, PAD_RADIUS, SOLID_MODULUS, StickerMechanics, deformed_disc

_PIECES = {"disc": Disc, "ring": Ring, "rect": Rect}


@dataclass(frozen=True)
class PressedDisc:
    """A disc sticker lying flat, in its own frame (the stand's, or a face's).

    Attributes:
        radius: m.
        thickness: m.
        remanence: mean polarization of its settling layers, T (the clumps hold the rest).
        settling: magnetization gradient through the thickness, unitless.
        dense_face: "top" (the face the pad touches) or "bottom".
        n_layers: settling slices.
        clump_positions: (k, 3) m, stand frame.
        clump_moments: (k, 3) A m^2, stand frame.
        youngs_modulus: Pa.
    """

    radius: float
    thickness: float
    remanence: float
    settling: float
    dense_face: str
    n_layers: int
    clump_positions: np.ndarray
    clump_moments: np.ndarray
    youngs_modulus: float

    def mechanics(self) -> StickerMechanics:
        """A fresh mechanics model of this sticker (same slices as its magnetization)."""
        return StickerMechanics.disc(self.radius, self.thickness,
                                     modulus=MODULUS * self.youngs_modulus / SOLID_MODULUS,
                                     settling=self.settling, n_layers=self.n_layers,
                                     dense_face=self.dense_face)


def pressed_magnets(st: PressedDisc, mech: StickerMechanics, compression: float) -> MagnetGroup:
    """The sticker compressed by ``compression`` m under the pad, as magnets (the disc's frame).

    Uses the slices' equilibrium strains (the geometry follows the crosshead; the
    force's history lives in ``mech``'s state, which this does not touch).
    """
    d = max(float(compression), 0.0)
    deformed = deformed_disc(st.radius, st.thickness, st.remanence, d, mech)
    mags = [_PIECES[p.shape](**p.kwargs()) for p in deformed.pieces]
    pos = moved_clumps(st, mech, d)
    mags += [Dipole(m, p) for m, p in zip(st.clump_moments, pos)]
    return MagnetGroup(mags)


def moved_clumps(st: PressedDisc, mech: StickerMechanics, delta: float) -> np.ndarray:
    """Clump positions (k, 3) m after compression ``delta`` m: each clump under the pad
    keeps its fractional height inside its slice; outside the pad nothing moves."""
    p = st.clump_positions.copy()
    if delta <= 0 or len(p) == 0:
        return p
    h0 = mech.layers.fraction * st.thickness  # bottom slice first
    h1 = h0 * (1.0 - mech.layer_strains(delta))
    z0 = -st.thickness + np.r_[0.0, np.cumsum(h0)]
    z1 = -st.thickness + np.r_[0.0, np.cumsum(h1)]
    under = np.hypot(p[:, 0], p[:, 1]) < min(st.radius, PAD_RADIUS)
    k = np.clip(np.searchsorted(z0, p[:, 2], side="right") - 1, 0, len(h0) - 1)
    frac = (p[:, 2] - z0[k]) / h0[k]
    p[under, 2] = (z1[k] + frac * h1[k])[under]
    return p
