"""What the MuJoCo arm's controller believes: the fast world's arm-error model on the physics.

The physics moves the true pad. A real arm reports the pose its encoders and kinematic
model give, which differs from the truth by the rig's systematic error (offset, scale
distortion, rotation: `sim.fast_world.ArmErrorTruth`, drawn from the scene's seed as the
fast world draws it), by a repeatability error drawn per move and blended in along it,
and by the settling offset of the scene's ``[arm]`` table (where each move comes to rest,
honestly reported). Tracking lag is the physics' own: the servos trail the plan.
"""

from __future__ import annotations

import numpy as np

from ...robots.pose import Pose
from ...spec.scene import Scene
from ..fast_world import ArmErrorTruth, FastWorld, blended_repeat


def rig_arm_error(scene: Scene) -> ArmErrorTruth:
    """The systematic arm error of the rig ``scene`` (the same draw as its fast world's)."""
    return FastWorld(scene).arm_error


class ArmBelief:
    """Maps the true pad pose to the reported one and a commanded target to the true one.

    Args:
        error: the rig's systematic error and repeatability sd.
        rng: draws the repeatability error of each move.
        settle_offset: (3,) m, base frame: each move comes to rest this far from its target.
    """

    def __init__(self, error: ArmErrorTruth, rng: np.random.Generator, settle_offset: np.ndarray | None = None):
        self.error, self.rng = error, rng
        self.settle_offset = np.zeros(3) if settle_offset is None else np.asarray(settle_offset, float)
        self._moves: list[tuple[float, float, np.ndarray, np.ndarray]] = []  # (t0, t1, repeat before, after)
        self._last = rng.normal(0.0, error.repeat_sd, 3)

    def repeat_at(self, t: np.ndarray) -> np.ndarray:
        """(N, 3) m: the repeatability error at times ``t`` (N,) s, blended along each move."""
        return blended_repeat(self._moves, self._last, np.atleast_1d(np.asarray(t, float)))

    def reported(self, t: np.ndarray, pos: np.ndarray, rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reported positions (N, 3) m and rotations (N, 3, 3) for true ones at times ``t`` (N,) s."""
        p = self.error.to_reported(np.atleast_2d(pos) - self.repeat_at(t))
        return p, np.einsum("ji,njk->nik", self.error.rotation, np.reshape(rot, (-1, 3, 3)))

    def reported_pose(self, t: float, true: Pose) -> Pose:
        """The pose the arm reports at time ``t`` s when the pad truly is at ``true``."""
        p, r = self.reported(np.array([t]), true.position, true.rotation)
        return Pose(p[0], r[0])

    def true_pose(self, t: float, reported: Pose) -> Pose:
        """Where the pad truly is when the arm reports ``reported`` at time ``t`` s."""
        p = self.error.to_true(reported.position[None])[0] + self.repeat_at(np.array([t]))[0]
        return Pose(p, self.error.rotation @ reported.rotation)

    def command(self, t0: float, target: Pose) -> Pose:
        """The true pose a move commanded at ``t0`` s to the reported ``target`` ends at:
        settling offset, systematic error and a new repeatability draw (call :meth:`ends`
        with the move's end once it is planned)."""
        new = self.rng.normal(0.0, self.error.repeat_sd, 3)
        self._moves.append((t0, t0, self._last, new))
        self._last = new
        end = Pose(target.position + self.settle_offset, target.rotation)
        return Pose(self.error.to_true(end.position[None])[0] + new, self.error.rotation @ end.rotation)

    def ends(self, t1: float) -> None:
        """The last commanded move ends at ``t1`` s (its repeatability error blends in until then)."""
        t0, _, a, b = self._moves[-1]
        self._moves[-1] = (t0, max(t1, t0), a, b)
