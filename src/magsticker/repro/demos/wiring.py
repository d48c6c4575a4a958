"""What the grasping demos (ketchup, pipette) share when they wire a MuJoCo world: grip
friction, the fingertip magnetometer, and the open hand set around an upright object."""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np

from ...robots.pose import Pose
from ...sensors.base import Magnetometer
from ...sim.mujoco.arm import MujocoArm, MujocoGripper
from ...sim.mujoco.magnetometer import MujocoMagnetometer
from ...sim.mujoco.world import MujocoWorld

PAD_PLUS_Y = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  #: hand down, pad facing +y
IMPRATIO = 10.0  #: MuJoCo friction-to-normal impedance ratio for these trials (see `grip_friction`)
SETTLE_STEPS = 100  #: physics steps the hand settles where it was set before the task starts

#: ``f(world, sticker_name, seed) -> Magnetometer`` over the world
MagnetometerFactory = Callable[[MujocoWorld, str, int], Magnetometer]


def default_magnetometer(world: MujocoWorld, sticker: str, seed: int) -> Magnetometer:
    """The fingertip MLX90393 of the world (the paper's settings), noise seeded by ``seed``."""
    return MujocoMagnetometer(world, trial_seed=seed)


def grip_friction(world: MujocoWorld) -> None:
    """Elliptic friction cones with ``impratio`` 10 in ``world``.

    With the scene's default pyramidal cones a held bottle creeps down the fingers at
    about 3 mm/s whatever the grip force (the solver's soft friction, not Coulomb
    friction). With elliptic cones and a higher impratio a firm grip creeps about
    0.05 mm/s - the paper's slow slip - and a grip below the Coulomb limit slides.
    """
    world.model.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    world.model.opt.impratio = IMPRATIO


def open_hand_around(world: MujocoWorld, arm: MujocoArm, gripper: MujocoGripper, mag: Magnetometer,
                     axis_xy: np.ndarray, pad_z: float) -> None:
    """Set-up: the hand wide open around an upright object whose axis is believed at
    ``axis_xy`` (2,) m, the pad facing +y at height ``pad_z`` m; let it settle and drop
    the samples from before (they are stale)."""
    gripper.move(gripper.max_width)
    arm.place(Pose(np.array([axis_xy[0], axis_xy[1] - gripper.max_width / 2, pad_z]), PAD_PLUS_Y))
    world.step(SETTLE_STEPS)
    mag.read_available()
