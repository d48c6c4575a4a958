"""An object held between the served hand's fingers: franky-sim's Franka Hand closes on one
of the grasp world's objects, its sticker facing the sensing finger.

A :class:`HandWorld` is the served :class:`~.world.LiveWorld` plus the grasp world's object
(:class:`~..grasp_world.GraspWorld`'s sticker, mechanics and load, from the scene's seed):
before every 1 ms step the load pushes the fingers open with the force the object's
sticker, body and the hand's compliance give at the opening the simulator has (so the
fingers stall on it), and the chip reads that sticker's field at the compression then, on
top of the scene's own field. The object moves with the hand. Simulation truth only.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np

from ...robots.pose import Pose, facing_rotation
from ...spec.scene import Scene
from ..grasp_world import GraspObject, GraspWorld
from .world import LiveWorld, PoseSource

#: the simulator's physics step, s
STEP = 1e-3


class HandWorld(LiveWorld):
    """A scene's live truth with ``obj`` (a grasp object or its name) between the fingers.

    Call :meth:`attach` with the running franky-sim before the first closing; ``load`` is
    the object's `ObjectLoad` (the truth of the grasp: compression, force, first touch)."""

    def __init__(self, scene: Scene, poses: PoseSource, obj: GraspObject | str, arm_error: bool = True):
        super().__init__(scene, poses, arm_error=arm_error)
        self.held = GraspWorld(obj, seed=scene.seed)
        self.load = self.held.load
        self._grasp_to_pad = facing_rotation(self.held.normal).T  # the grasp world's base to its pad
        self._load_lock = threading.Lock()
        self._robot: Any = None
        self._fingers: list[int] = []

    def attach(self, sim: Any) -> None:
        """Push ``sim``'s fingers (a running `FrankySim`) with the object's load from now on."""
        import mujoco

        model = sim.simulator.model
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or "" for j in range(model.njnt)]
        self._fingers = [int(model.jnt_dofadr[j]) for j, n in enumerate(names)
                         if n.endswith(("finger_joint1", "finger_joint2"))]
        self._robot = sim.robot
        sim.simulator.register_pre_step_callback(self._push)

    def _push(self, simulator: Any) -> None:
        """Before a step: the object's force at the fingers' opening now, N, on each finger."""
        width = float(self._robot.hand_width)
        with self._load_lock:
            force = self.load.settle(width, time.monotonic(), STEP)
        for dof in self._fingers:
            simulator.data.qfrc_applied[dof] += force

    def field_at(self, pad: Pose, t: float) -> np.ndarray:
        """The scene's field at ``pad`` and ``t`` s plus the held sticker's at its compression
        then (chip frame, T, gain applied)."""
        with self._load_lock:
            q = self.load.q_at(np.array([t])) if self.load.t_hist else np.array([np.inf])
        if not np.isfinite(q[0]):
            return super().field_at(pad, t)
        b_pad = self._grasp_to_pad @ self.held.sticker_field_at(q)[0]
        st = self.truth.sensor_truth
        return super().field_at(pad, t) + st.gain_matrix @ (st.chip_in_pad.rotation.T @ b_pad)
