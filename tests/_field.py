"""Reference fields for tests: magpylib sums of a deformed sticker's pieces (SI)."""

import magpylib as mp
import numpy as np
from scipy.spatial.transform import Rotation


def piece_magnet(p):
    rot = Rotation.from_matrix(p.rotation)
    if p.shape == "disc":
        r, h = p.dimensions
        return mp.magnet.Cylinder(dimension=(2 * r, h), polarization=p.polarization,
                                  position=p.position, orientation=rot)
    if p.shape == "ring":
        ri, ro, h = p.dimensions
        return mp.magnet.CylinderSegment(dimension=(ri, ro, h, 0, 360), polarization=p.polarization,
                                         position=p.position, orientation=rot)
    return mp.magnet.Cuboid(dimension=p.dimensions, polarization=p.polarization,
                            position=p.position, orientation=rot)


def sticker_field(sticker, points):
    """B (N, 3) T of a DeformedSticker at points (N, 3) m in the sticker frame."""
    coll = mp.Collection(*[piece_magnet(p) for p in sticker.pieces])
    return np.atleast_2d(coll.getB(np.atleast_2d(points)))


def chip_bz(sticker, depth=2e-3):
    """Bz T at the fingertip chip, ``depth`` m above the pressed face, on the axis."""
    return float(sticker_field(sticker, [[0.0, 0.0, sticker.top_face + depth]])[0, 2])
