"""Geometry of a flat sticker rolled around a tube, shared by the simulated truth and the
estimator's model: tiles around the circumference, each magnetized along its own radius.

Coordinates are the sticker frame (columns u, v, n): u is the tube's axis, n points from
the axis to the face the sensor approaches.
"""

from __future__ import annotations

import numpy as np


def tube_tiles(n_tiles: int) -> tuple[np.ndarray, np.ndarray]:
    """Radial unit vectors (K, 3) and tile rotations (K, 3, 3) of ``n_tiles`` tiles.

    Each rotation maps a tile's local frame to the sticker frame: local x along the
    circumference, y along the tube's axis, z radially outward (the magnetization).
    Tile 0 faces the sensor (its radial direction is n).
    """
    u, n = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    phi = 2 * np.pi * np.arange(n_tiles) / n_tiles
    radial = np.cos(phi)[:, None] * n + np.sin(phi)[:, None] * np.cross(u, n)
    tangent = np.cross(u, radial)
    rots = np.stack([tangent, np.broadcast_to(u, radial.shape), radial], axis=2)
    return radial, rots
