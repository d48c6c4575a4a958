"""Where a trial starts: the fingertip pad's pose relative to a sticker, from the scene's
``[start]`` table (a constant offset, or random offsets drawn from a seed)."""

from __future__ import annotations

import numpy as np

from ..robots.pose import Pose, facing_rotation
from ..spec.scene import Scene


def start_offsets(scene: Scene, trials: int, seed: int, mode: str | None = None) -> np.ndarray:
    """(trials, 3) start offsets of the fingertip pad in the sticker frame (u, v, n), m."""
    st = scene.start
    mode = mode or st.mode
    if mode == "constant":
        return np.repeat(np.asarray(st.offset, float)[None], trials, 0)
    rng = np.random.default_rng([seed, 0x57A27])
    uv = rng.uniform(-st.box, st.box, (trials, 2))
    return np.column_stack([uv, np.full(trials, st.standoff)])


def start_pose(scene: Scene, offset: np.ndarray | None = None, sticker: str | None = None) -> Pose:
    """Pad pose facing ``sticker`` (the first) at ``offset`` (u, v, n) m from its nominal face
    centre; the scene's ``[start] offset_mm`` if None. Without stickers: 5 cm above 0.5 m."""
    if not scene.stickers:
        return Pose(np.array([0.5, 0.0, 0.05]), facing_rotation([0, 0, 1.0]))
    spec = scene.sticker(sticker)
    off = np.asarray(scene.start.offset if offset is None else offset, float)
    return Pose(spec.center + spec.frame @ off, facing_rotation(spec.normal))
