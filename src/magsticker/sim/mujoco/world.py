"""A MuJoCo physics world: the FR3 with the magnetometer fingertip, a table and the
paper's objects with their soft stickers.

Time is the simulation's own (``world.time``, s): it advances only in
:meth:`MujocoWorld.step`, 1 ms a step, as fast as the computer goes. Controllers
(the in-process arm and gripper) run before every step; sensor callbacks after it,
with the chip pose, every sticker's face pose and every sticker's compression, so a
field model and the MLX90393 model plug in from outside::

    world = build_world(seed=1)
    world.add_sensor_callback(lambda t, chip, stickers, comp: ...)
    world.step(1000)

A sticker's pose is its *uncompressed* face (it follows its object); its compression
is reported beside it (see ``sim/mujoco/mjcf/builder.py`` for the sticker model).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence

import mujoco
import numpy as np

from ...errors import ConfigError
from ...robots.pose import Pose
from .mjcf.builder import StickerSpec
from .mjcf.fingertip import PAD_GEOM
from .mjcf.scene import ALL_OBJECTS, ARM_JOINTS, FINGER_JOINTS, HOME_Q, SceneSpec, build_inprocess_scene

POSE_CACHE_TOL = 1e-10  #: m (and rotation-matrix units): smaller moves reuse the last sticker poses

SensorCallback = Callable[[float, Pose, dict, dict], None]


def is_sleeve(s: StickerSpec) -> bool:
    """A ring wrapped around a tube (the pipette's): it compresses across its wall, not its height."""
    return s.shape == "ring" and s.max_compression < 0.5 * s.thickness - 1e-9


class MujocoWorld:
    """The compiled scene and its state; see the module docstring.

    Args:
        model: the compiled MuJoCo model.
        data: its data.
        spec: what the scene builder added (stickers, objects, initial joints).
        prefix: the robot's name prefix in the model.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, spec: SceneSpec, prefix: str = ""):
        self.model, self.data, self.spec, self.prefix = model, data, spec, prefix
        self._controllers: list[Callable[[float], None]] = []
        self._sensor_callbacks: list[tuple[SensorCallback, int]] = []
        self._steps = 0
        self._post_step: list[Callable[[float], None]] = []
        self.pad_site = self._id(mujoco.mjtObj.mjOBJ_SITE, "magsticker_pad")
        self.chip_site = self._id(mujoco.mjtObj.mjOBJ_SITE, "magsticker_chip")
        self.pad_geom = self._id(mujoco.mjtObj.mjOBJ_GEOM, PAD_GEOM)
        self.arm_qpos = np.array([model.jnt_qposadr[self._id(mujoco.mjtObj.mjOBJ_JOINT, prefix + j)]
                                  for j in ARM_JOINTS])
        self.arm_dof = np.array([model.jnt_dofadr[self._id(mujoco.mjtObj.mjOBJ_JOINT, prefix + j)]
                                 for j in ARM_JOINTS])
        self.finger_qpos = np.array([model.jnt_qposadr[self._id(mujoco.mjtObj.mjOBJ_JOINT, prefix + j)]
                                     for j in FINGER_JOINTS])
        self._stickers = list(spec.stickers.values())
        self._sticker_site = np.array([self._id(mujoco.mjtObj.mjOBJ_SITE, s.site) for s in self._stickers], int)
        self._sticker_qpos = np.array([model.jnt_qposadr[self._id(mujoco.mjtObj.mjOBJ_JOINT, s.joint)]
                                       for s in self._stickers], int)
        self._sticker_body = {s.name: self._id(mujoco.mjtObj.mjOBJ_BODY, s.body) for s in self._stickers}
        self._body_sticker = {b: n for n, b in self._sticker_body.items()}
        self._force6 = np.zeros(6)
        # a sleeve keeps its site's x (the side it is pressed from): its squeeze is not round
        self._round = np.array([s.shape != "rect" and not is_sleeve(s) for s in self._stickers], bool)
        self._pose_cache: tuple[np.ndarray, dict[str, Pose]] | None = None  # (raw site poses, poses)

    # -- construction helpers -------------------------------------------------------
    def _id(self, kind: mujoco.mjtObj, name: str) -> int:
        i = mujoco.mj_name2id(self.model, kind, name)
        if i < 0:
            raise ConfigError(f"MuJoCo world: no {kind.name[6:].lower()} named {name!r} in the model")
        return i

    def apply_initial_state(self, arm_q: Sequence[float] = HOME_Q, hand_width: float = 0.08) -> None:
        """Put the arm at ``arm_q`` (7,) rad, the hand at ``hand_width`` m and the objects'
        joints at their initial values; zero all velocities."""
        m, d = self.model, self.data
        for jname, value in self.spec.initial.items():
            d.qpos[m.jnt_qposadr[self._id(mujoco.mjtObj.mjOBJ_JOINT, jname)]] = value
        d.qpos[self.arm_qpos] = arm_q
        d.qpos[self.finger_qpos] = hand_width / 2
        d.qvel[:] = 0.0
        self.wake()

    # -- time -------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulation time, s."""
        return float(self.data.time)

    @property
    def timestep(self) -> float:
        """Physics step, s (read once: the model's option does not change while it runs)."""
        ts = self.__dict__.get("_timestep")
        if ts is None:
            ts = self.__dict__["_timestep"] = float(self.model.opt.timestep)
        return ts

    def add_controller(self, fn: Callable[[float], None]) -> None:
        """Call ``fn(t)`` before every physics step (t in s); it writes ``data.ctrl``."""
        self._controllers.append(fn)

    def add_post_step(self, fn: Callable[[float], None]) -> None:
        """Call ``fn(t)`` after every physics step, once the kinematics are current."""
        self._post_step.append(fn)

    def add_sensor_callback(self, fn: SensorCallback, every: int = 1) -> None:
        """Call ``fn(t, chip_pose, sticker_poses, compressions)`` after every ``every``-th
        physics step (1: every step; 10: 100 Hz, the MLX90393's rate, and twice as fast).

        ``t`` s; ``chip_pose`` a `Pose`; ``sticker_poses`` name -> `Pose`; ``compressions``
        name -> (delta m, normal force N) as :meth:`compressions`.
        """
        if int(every) < 1:
            raise ConfigError(f"add_sensor_callback: every must be a positive number of steps; got {every!r}")
        self._sensor_callbacks.append((fn, int(every)))

    def step(self, n: int = 1) -> None:
        """Advance the physics ``n`` steps."""
        m, d = self.model, self.data
        for _ in range(int(n)):
            for c in self._controllers:
                c(d.time)
            mujoco.mj_step(m, d)
            self.after_step()

    def after_step(self) -> None:
        """Update the kinematics to the new time and run the post-step hooks and sensor
        callbacks. :meth:`step` calls it; when franky-sim steps the model instead, register
        it there: ``sim.register_post_step_callback(lambda sim: world.after_step())``."""
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)  # poses at the new time, for the trace and the sensor
        for p in self._post_step:
            p(d.time)
        self._steps += 1
        if not self._sensor_callbacks:
            return
        due = [fn for fn, every in self._sensor_callbacks if self._steps % every == 0]
        if due:
            chip, stickers, comp = self.chip_pose(), self.sticker_poses(), self.compressions()
            for fn in due:
                fn(d.time, chip, stickers, comp)

    def run_until(self, done: Callable[[], bool], timeout: float) -> bool:
        """Step until ``done()`` or until ``timeout`` s of simulated time pass; True if done."""
        t_end = self.time + timeout
        while not done():
            if self.time >= t_end - 1e-12:
                return False
            self.step()
        return True

    # -- poses ----------------------------------------------------------------------
    def _site_pose(self, sid: int) -> Pose:
        return Pose(self.data.site_xpos[sid].copy(), self.data.site_xmat[sid].reshape(3, 3).copy())

    def pad_pose(self) -> Pose:
        """The fingertip pad frame (surface centre, z the outward normal), base frame."""
        return self._site_pose(self.pad_site)

    def chip_pose(self) -> Pose:
        """The magnetometer chip (2 mm inside the pad, z into the finger), base frame."""
        return self._site_pose(self.chip_site)

    @property
    def sticker_names(self) -> list[str]:
        return [s.name for s in self._stickers]

    def sticker_spec(self, name: str) -> StickerSpec:
        """Shape, sizes (m) and stiffness (N/m) of sticker ``name``."""
        if name not in self.spec.stickers:
            raise ConfigError(f"no sticker {name!r}; stickers: {self.sticker_names}")
        return self.spec.stickers[name]

    def sticker_poses(self, copy: bool = True) -> dict[str, Pose]:
        """Each sticker's uncompressed face: centre, z the outward normal; x the length
        axis for a rect, else the sticker frame's u axis (docs/scenes.md: base x projected
        on the face, base y where x is parallel to the normal). A sleeve (the pipette's)
        keeps its site's x, the side its joint is pressed from, so its squeezed shape faces
        the pad. Cached while no sticker site has moved by more than ``POSE_CACHE_TOL``.
        ``copy=False`` returns the cached dict itself (read it, do not change it: the
        sensor's per-sample path)."""
        d = self.data
        raw = np.concatenate([d.site_xpos[self._sticker_site], d.site_xmat[self._sticker_site]], axis=1)
        if self._pose_cache is not None and np.abs(raw - self._pose_cache[0]).max() < POSE_CACHE_TOL:
            return dict(self._pose_cache[1]) if copy else self._pose_cache[1]
        pos, rot = raw[:, :3], raw[:, 3:].reshape(-1, 3, 3).copy()
        n = rot[:, :, 2]
        for ref in (np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])):  # x wins where it can
            u = ref - n * (n @ ref)[:, None]
            ok = (np.linalg.norm(u, axis=1) > 1e-6) & self._round
            u[ok] /= np.linalg.norm(u[ok], axis=1)[:, None]
            rot[ok, :, 0] = u[ok]
            rot[ok, :, 1] = np.cross(n[ok], u[ok])
        out = {s.name: Pose(pos[k], rot[k]) for k, s in enumerate(self._stickers)}
        self._pose_cache = (raw, out)
        return dict(out) if copy else out

    def object_pose(self, name: str) -> Pose:
        """Pose of the body ``name`` (an object, a drawer, ...), base frame."""
        b = self._id(mujoco.mjtObj.mjOBJ_BODY, name)
        return Pose(self.data.xpos[b].copy(), self.data.xmat[b].reshape(3, 3).copy())

    # -- joints -----------------------------------------------------------------------
    def joint_value(self, name: str) -> float:
        """Position of a one-dof joint, m or rad."""
        j = self._id(mujoco.mjtObj.mjOBJ_JOINT, name)
        return float(self.data.qpos[self.model.jnt_qposadr[j]])

    def set_joint_value(self, name: str, value: float) -> None:
        """Set a one-dof joint (m or rad), zero its velocity, update the kinematics."""
        j = self._id(mujoco.mjtObj.mjOBJ_JOINT, name)
        self.data.qpos[self.model.jnt_qposadr[j]] = value
        self.data.qvel[self.model.jnt_dofadr[j]] = 0.0
        self.wake()

    def wake(self) -> None:
        """Wake every sleeping body (after moving one by hand) and update the kinematics."""
        m = self.model
        flags = m.opt.enableflags
        m.opt.enableflags = flags & ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)
        mujoco.mj_forward(m, self.data)
        m.opt.enableflags = flags

    def hand_width(self) -> float:
        """Opening of the Franka hand (sum of the finger joints), m."""
        return float(self.data.qpos[self.finger_qpos].sum())

    # -- contact ----------------------------------------------------------------------
    def pad_contact_forces(self) -> dict[str, float]:
        """Normal force (N) between the fingertip pad and each sticker it touches."""
        d, m = self.data, self.model
        out: dict[str, float] = {}
        if d.ncon == 0:
            return out
        geoms = d.contact.geom[: d.ncon]
        hits = np.nonzero((geoms == self.pad_geom).any(axis=1))[0]
        for i in hits:
            other = geoms[i, 1] if geoms[i, 0] == self.pad_geom else geoms[i, 0]
            name = self._body_sticker.get(int(m.geom_bodyid[other]))
            if name is None:
                continue
            mujoco.mj_contactForce(m, d, int(i), self._force6)
            out[name] = out.get(name, 0.0) + float(self._force6[0])
        return out

    def compressions(self) -> dict[str, tuple[float, float]]:
        """Every sticker's (compression m, normal force from the pad N).

        The compression is the sticker's own joint (whatever presses it); the force
        is the pad's contact force on it, from the last solved step.
        """
        delta = self.data.qpos[self._sticker_qpos]
        forces = self.pad_contact_forces()
        return {s.name: (float(max(delta[k], 0.0)), forces.get(s.name, 0.0))
                for k, s in enumerate(self._stickers)}

    def compression_values(self) -> np.ndarray:
        """Every sticker's compression (m, >= 0), in ``sticker_names`` order, without the
        contact forces (the field model needs only these)."""
        return np.maximum(self.data.qpos[self._sticker_qpos], 0.0)

    def compression(self, sticker_name: str) -> tuple[float, float]:
        """(compression m, normal force N) of one sticker; see :meth:`compressions`."""
        self.sticker_spec(sticker_name)
        return self.compressions()[sticker_name]


def build_world(objects: Iterable[str] = ALL_OBJECTS, seed: int = 0, arm_q: Sequence[float] = HOME_Q,
                hand_width: float = 0.08) -> MujocoWorld:
    """Build the in-process MuJoCo world.

    Args:
        objects: which of the paper's objects to place (names of ``ALL_OBJECTS``).
        seed: seeds the random parts (drawer loads and openings); same seed, same world.
        arm_q: (7,) initial joint angles, rad.
        hand_width: initial opening of the hand, m.
    """
    xml, spec = build_inprocess_scene(objects, seed)
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    world = MujocoWorld(model, data, spec)
    world.apply_initial_state(arm_q, hand_width)
    data.ctrl[: len(ARM_JOINTS)] = arm_q
    data.ctrl[len(ARM_JOINTS):] = hand_width / 2
    return world
