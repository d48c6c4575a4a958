"""The ambient field the fingertip reads with no sticker: Earth, the room, the arm.

From the scene's ``[ambient]``: a uniform field, a spatial gradient (steel in the
table and the arm make the field change as the fingertip moves), and a slow drift. A
hard-iron field of the hand itself (motors, screws) moves with the chip, so it is fixed
in the chip frame and only shows when the wrist rotates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..spec.scene import AmbientSpec
from ..units import UT

#: hard-iron field of the Franka hand at the fingertip chip, sd per axis, T
HAND_FIELD_SD = 10 * UT


@dataclass
class AmbientTruth:
    field: np.ndarray  #: (3,) T, base frame, at `origin`
    gradient: np.ndarray  #: (3, 3) T/m, symmetric and traceless (curl- and divergence-free)
    origin: np.ndarray  #: (3,) m
    drift_direction: np.ndarray  #: (3,) unit
    drift_rate: float  #: T/s
    wander: np.ndarray  #: (3,) T, amplitude of a slow random wander on top of the drift
    wander_period: float  #: s
    hand_field: np.ndarray  #: (3,) T in the chip frame

    def field_base(self, points: ArrayLike, t: ArrayLike) -> np.ndarray:
        """Ambient field (N, 3) T in the base frame at points (N, 3) m and times (N,) s."""
        points = np.atleast_2d(points)
        t = np.broadcast_to(np.asarray(t, float), (len(points),))
        d = points - self.origin
        drift = self.drift_direction[None, :] * (self.drift_rate * t)[:, None]
        drift += self.wander[None, :] * np.sin(2 * np.pi * t / self.wander_period)[:, None]
        return self.field[None, :] + d @ self.gradient.T + drift


def make_ambient_truth(spec: AmbientSpec, rng: np.random.Generator, origin: ArrayLike) -> AmbientTruth:
    """Draw the ambient field of a world from ``spec``, its gradient centred at ``origin`` (3,) m."""
    a = rng.normal(size=(3, 3))
    g = a + a.T
    g -= np.eye(3) * np.trace(g) / 3
    g *= spec.gradient / max(float(np.linalg.norm(g)), 1e-30)
    d = rng.normal(size=3)
    d /= np.linalg.norm(d)
    return AmbientTruth(
        field=np.asarray(spec.field, float), gradient=g, origin=np.asarray(origin, float),
        drift_direction=d, drift_rate=spec.drift,
        wander=rng.normal(0, spec.drift * 60.0, 3), wander_period=rng.uniform(120, 600),
        hand_field=rng.normal(0, HAND_FIELD_SD, 3))
