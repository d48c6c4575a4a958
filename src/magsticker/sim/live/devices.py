"""The simulated world in real time, reached through the real interfaces.

A :class:`LiveWorld` evaluates a scene's truth (imperfect stickers, ambient field, the
chip's mounting offset, tilt, gain and cross-axis error, the arm's systematic error) at
the fingertip pose a *pose source* gives for a time on the monotonic clock. The truth
objects are :class:`~magsticker.sim.fast_world.FastWorld`'s, drawn from the scene's seed, so a
scene means the same stickers and the same fingertip here as in the fast world.

A sensor device puts that field on a pseudo-terminal, byte for byte as a board would:

- :class:`FirmwareSensorDevice` (the default) runs the real firmware
  (``firmware/magsticker_fw``: its chip driver, its 100 Hz measurement loop, its frame
  packer) under CPython against the register-level :class:`MLX90393Emulator` through an
  :class:`EmulatedI2CBus`. The emulator adds the chip's noise, quantization, saturation
  and conversion timing; the frames are the firmware's own.
- :func:`model_device` is the fallback when the firmware folder is not there (an
  installed wheel): :class:`~magsticker.sim.live.virtual.VirtualSensorDevice` quantizing
  through the chip model, with the same noise.

Pose sources (all give the pad pose *as the arm reports it*, base frame; the world maps it
to the truth through the arm's systematic error): :class:`FixedPose`,
:class:`ScriptedPath`, and :class:`PoseHistory` (fed with the simulated robot's
end-effector pose after every franky-sim step by :func:`start_serve`).

Every field evaluation is logged (:attr:`LiveWorld.log`): the time the chip measured and
the pad pose it used. Conversion k of the chip is frame ``seq`` k, so a benchmark can
compare the pose a host pairs with a sample against the pose the sample was taken at.
Nothing here is readable by an estimator through the `Magnetometer` interface.
"""

from __future__ import annotations

import collections
import importlib.util
import math
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Protocol

import numpy as np

from ...clock import MonotonicClock
from ...errors import ConfigError, SensorError
from ...robots.franky_arm import PoseRing
from ...robots.pose import Pose, facing_rotation
from ...sensors.mlx90393 import MLX90393Settings
from ...sensors.protocol import REPLY_SYNC, decode_reply, decode_settings
from ...spec.scene import Scene
from ..fast_world import FastWorld
from ..starts import start_pose
from .emulator import EmulatedI2CBus, MLX90393Emulator
from .virtual import VirtualSensorDevice

#: where the firmware lives in a source checkout (outside the package)
FIRMWARE_DIR = Path(__file__).resolve().parents[4] / "firmware"
#: field evaluations kept in :attr:`LiveWorld.log` (one hour at 100 Hz)
LOG_LENGTH = 360_000


class PoseSource(Protocol):
    def pad_pose(self, t: float) -> Pose:
        """The fingertip pad pose (base frame, m) at monotonic time ``t`` s."""


@dataclass(frozen=True)
class FixedPose:
    """A fingertip that does not move."""

    pose: Pose

    def pad_pose(self, t: float) -> Pose:
        return self.pose


class ScriptedPath:
    """A fingertip moving through waypoints at a constant speed, back and forth.

    Args:
        positions: (N, 3) pad positions, m, base frame (N >= 1).
        rotation: (3, 3) pad orientation held along the path.
        speed: speed along the path, m/s.
        t0: monotonic time, s, at which the pad is at the first waypoint.
    """

    def __init__(self, positions, rotation, speed: float, t0: float | None = None):
        p = np.atleast_2d(np.asarray(positions, float))
        if p.ndim != 2 or p.shape[1] != 3 or len(p) < 1 or not np.all(np.isfinite(p)):
            raise ConfigError(f"ScriptedPath positions must be (N, 3) finite metres; got shape {p.shape}")
        if not (math.isfinite(speed) and speed > 0):
            raise ConfigError(f"ScriptedPath speed must be > 0 m/s; instead received {speed!r}")
        self.positions, self.rotation, self.speed = p, np.asarray(rotation, float), float(speed)
        self.s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]
        self.t0 = time.monotonic() if t0 is None else float(t0)

    def pad_pose(self, t: float) -> Pose:
        total = self.s[-1]
        if total <= 0:
            return Pose(self.positions[0], self.rotation)
        d = ((t - self.t0) * self.speed) % (2 * total)
        d = d if d <= total else 2 * total - d  # back and forth
        pos = [np.interp(d, self.s, self.positions[:, k]) for k in range(3)]
        return Pose(np.array(pos), self.rotation)


class PoseHistory:
    """Pad poses stamped on the monotonic clock as a simulator produces them.

    ``pad_pose(t)`` interpolates the positions linearly between the stamps around ``t``
    (the nearest orientation), holds the newest pose after it and the oldest before it.
    """

    def __init__(self, capacity: int = 2048):
        self.ring = PoseRing(capacity)

    def append(self, t: float, pose: Pose) -> None:
        self.ring.append(t, pose)

    def pad_pose(self, t: float) -> Pose:
        if len(self.ring) == 0:
            raise SensorError("no fingertip pose has been recorded yet")
        tr = self.ring.trace(t - 0.05, t + 0.05)
        return Pose(tr.position_at([t])[0], tr.rotation_at([t])[0])


@dataclass(frozen=True)
class Evaluation:
    """One field evaluation: what the chip measured, where (truth of the simulation).

    Attributes:
        t: monotonic time of the measurement, s (the middle of the conversion).
        pad_position: (3,) pad position as the arm reports it, m.
        chip_position: (3,) true chip position, base frame, m.
        field: (3,) noise-free field in the chip frame, T (gain and cross-axis applied).
    """

    t: float
    pad_position: np.ndarray
    chip_position: np.ndarray
    field: np.ndarray


class LiveWorld:
    """A scene's truth evaluated in real time at the pad pose of ``poses``.

    Args:
        scene: the parsed scene.
        poses: the pose source.
        arm_error: map reported pad poses to true ones through the scene's drawn
            systematic arm error (as :class:`FastWorld` does); False for a perfect arm.
        clock: monotonic clock, s; time 0 of the ambient drift is when the world starts.
    """

    def __init__(self, scene: Scene, poses: PoseSource, arm_error: bool = True,
                 clock: Callable[[], float] = time.monotonic):
        self.scene, self.poses = scene, poses
        self.truth = FastWorld(scene)  # the truth draws; its kinematic arm is never used
        self.arm_error = arm_error
        self.settings: MLX90393Settings = scene.sensor.settings
        self.temperature = float(self.truth.temperature0)
        self.t_start = clock()
        self.log: collections.deque[Evaluation] = collections.deque(maxlen=LOG_LENGTH)
        self.evaluations = 0  #: field evaluations so far (log index k + dropped ones)
        self._lock = threading.Lock()

    def true_chip_pose(self, pad: Pose) -> Pose:
        """True chip pose (base frame) for a reported pad pose."""
        tr = self.truth
        if self.arm_error:
            pad = Pose(tr.arm_error.to_true(pad.position), tr.arm_error.rotation @ pad.rotation)
        return pad @ tr.sensor_truth.chip_in_pad

    def field_at(self, pad: Pose, t: float) -> np.ndarray:
        """Noise-free chip-frame field (3,) T the chip reads at reported pad pose ``pad``
        and monotonic time ``t`` s (stickers + ambient + hand field, then gain)."""
        chip = self.true_chip_pose(pad)
        b = self.truth.field_base(chip.position[None], np.array([t - self.t_start]))[0]
        b_chip = chip.rotation.T @ b + self.truth.ambient.hand_field
        return self.truth.sensor_truth.gain_matrix @ b_chip

    def chip_field(self, t: float) -> np.ndarray:
        """The field source of a sensor: evaluate at the pose source's pose at ``t``, log it."""
        pad = self.poses.pad_pose(t)
        b = self.field_at(pad, t)
        ev = Evaluation(float(t), pad.position.copy(), self.true_chip_pose(pad).position, b)
        with self._lock:
            self.log.append(ev)
            self.evaluations += 1
        return b

    def warm_up(self) -> None:
        """Evaluate the field once without logging it (compiles the kernels), so the first
        conversion of a stream is not late."""
        self.field_at(self.poses.pad_pose(time.monotonic()), time.monotonic())

    def evaluation(self, k: int) -> Evaluation | None:
        """The k-th evaluation since the start (conversion k, frame seq k), if still logged."""
        with self._lock:
            i = k - (self.evaluations - len(self.log))
            return self.log[i] if 0 <= i < len(self.log) else None

    def start_pose(self, offset=None, sticker: str | None = None) -> Pose:
        """Pad pose facing a sticker (the first by default) at ``offset`` (u, v, n) m from its
        nominal face centre; the scene's ``[start] offset_mm`` if None."""
        return start_pose(self.scene, offset, sticker)


# ---------------------------------------------------------------- the firmware
def load_firmware(firmware_dir: Path | None = None):
    """The firmware's ``magsticker_fw`` package from ``firmware_dir`` (the checkout's)."""
    d = Path(firmware_dir or FIRMWARE_DIR)
    init = d / "magsticker_fw" / "__init__.py"
    name = "magsticker_fw"
    mod = sys.modules.get(name)
    if mod is not None and Path(getattr(mod, "__file__", "")).resolve() == init.resolve():
        return _firmware_parts(name)
    if not init.is_file():
        raise ConfigError(f"firmware not found: {init} does not exist (a source checkout has it); "
                          "use the chip-model sensor (--engine model) instead")
    spec = importlib.util.spec_from_file_location(name, init, submodule_search_locations=[str(init.parent)])
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return _firmware_parts(name)


def _firmware_parts(name):
    import importlib

    return (importlib.import_module(f"{name}.config"), importlib.import_module(f"{name}.chip"),
            importlib.import_module(f"{name}.main"))


def firmware_config(settings: MLX90393Settings, rate_hz: float | None = None) -> dict:
    """The firmware's config.json contents for ``settings`` (validated by the firmware)."""
    rate = settings.rate_hz if rate_hz is None else rate_hz
    return {"gain_sel": settings.gain_sel, "resolution": list(settings.res_xyz),
            "oversampling": settings.oversampling, "digital_filter": settings.digital_filter,
            "hallconf": settings.hallconf, "rate_hz": float(rate), "format": "binary"}


class _Stopped(Exception):
    """Ends the firmware's endless loop from the serial channel it writes to."""


class _PtyChannel:
    """The firmware's ``usb_cdc.data``: frames go into the device's pty, and what the host
    writes to the pty comes back through ``in_waiting`` and ``read`` (the firmware's
    commands)."""

    def __init__(self, device: FirmwareSensorDevice):
        self.device = device
        self._rx = bytearray()

    def write(self, buf) -> int:
        if self.device._stop.is_set():
            raise _Stopped
        data = bytes(buf)
        if data[:2] == REPLY_SYNC:  # the firmware answered a command
            self.device.note_reply(data)
        self.device.queue_frame(data)
        return len(buf)

    @property
    def in_waiting(self) -> int:
        self._rx += self.device.read_host()
        return len(self._rx)

    def read(self, n: int) -> bytes:
        out = bytes(self._rx[:n])
        del self._rx[:n]
        return out


class FirmwareSensorDevice(VirtualSensorDevice):
    """The real firmware streaming an emulated MLX90393 on a pseudo-terminal.

    Args:
        world: the field source (``world.chip_field``) and the chip settings.
        rate_hz: frames per second, Hz (the scene's sensor rate if None).
        seed: seed of the chip's noise (the scene's seed if None).
        link: optional symlink to the pty (see :class:`VirtualSensorDevice`).
        firmware_dir: folder holding ``magsticker_fw`` (the checkout's ``firmware/``).

    :attr:`chip` is the emulator (its ``history`` holds every conversion). The firmware
    itself answers the host's commands; ``settings`` and ``rate_hz`` follow its replies.
    """

    def __init__(self, world: LiveWorld, rate_hz: float | None = None, seed: int | None = None,
                 link: str | None = None, firmware_dir: Path | None = None):
        rate = world.settings.rate_hz if rate_hz is None else float(rate_hz)
        super().__init__(lambda t: None, rate_hz=rate, settings=world.settings, link=link)
        self.world = world
        self._fw = load_firmware(firmware_dir)
        self.config = self._fw[0].validate(firmware_config(world.settings, rate), "sim sensor")
        seed = world.scene.seed if seed is None else seed
        self.chip = MLX90393Emulator(world.chip_field, 0x0C, clock=MonotonicClock(),
                                     temperature_C=world.temperature, seed=seed, history=1000)

    def note_reply(self, data: bytes) -> None:
        """Keep the firmware's reply; applied settings become ``settings`` / ``rate_hz``."""
        reply = decode_reply(data)
        self.replies.append(data)
        if reply.applied:
            self.rate_hz = reply.rate_hz
            self.settings = replace(decode_settings(reply.settings_raw), rate_hz=self.rate_hz)

    def _run(self) -> None:
        _config, chip_mod, main = self._fw
        try:
            chip = chip_mod.MLX90393(EmulatedI2CBus([self.chip]), self.config["address"], "fingertip")
            chip.configure(self.config)
            self.world.warm_up()
            self.t0 = time.monotonic()
            main.stream(self.config, [chip], _PtyChannel(self))
        except _Stopped:
            pass
        except BaseException as e:
            self.error = e


def model_device(world: LiveWorld, rate_hz: float | None = None, seed: int | None = None,
                 link: str | None = None) -> VirtualSensorDevice:
    """A chip-model virtual sensor (no firmware): the field plus the noise of the settings
    in effect (they change with the host's commands), quantized into protocol v1 frames by
    :class:`VirtualSensorDevice`."""
    s = world.settings
    rng = np.random.default_rng([world.scene.seed if seed is None else seed, 0x11FE])
    holder = {}

    def source(t_device: float):
        dev = holder["device"]
        t = dev.t0 + t_device
        return world.chip_field(t) + rng.standard_normal(3) * dev.settings.noise_sd, world.temperature

    world.warm_up()
    dev = VirtualSensorDevice(source, rate_hz=s.rate_hz if rate_hz is None else rate_hz,
                              settings=s, link=link)
    holder["device"] = dev
    return dev


# ---------------------------------------------------------------- franky-sim
class FR3Kinematics:
    """franky-sim's FR3 forward kinematics to the hand TCP (libfranka's ``O_T_EE``).

    The same URDF, flange frame and TCP placement franky-sim's robot uses, in a model
    and data of our own (the simulator's are not touched from another place).
    """

    def __init__(self):
        import franky_sim
        import pinocchio as pin
        from franky_sim.base_simulator import RobotParameters

        self._pin = pin
        urdf = Path(franky_sim.__file__).parent / "assets" / "fr3_clean.urdf"
        self.model = pin.buildModelFromUrdf(str(urdf))
        flange = self.model.frames[self.model.getFrameId("link8")]
        rp = RobotParameters()
        tcp = pin.SE3(pin.rpy.rpyToMatrix(*rp.ee_tcp_rpy), np.array(rp.ee_tcp_xyz))
        self.model.addFrame(pin.Frame("tcp", flange.parentJoint, self.model.getFrameId("link8"),
                                      flange.placement * tcp, pin.FrameType.OP_FRAME))
        self.tcp = self.model.getFrameId("tcp")
        self.data = self.model.createData()

    def ee_pose(self, q) -> Pose:
        """Hand TCP pose (base frame, m) at joint angles ``q`` (7,) rad."""
        pin = self._pin
        pin.forwardKinematics(self.model, self.data, np.asarray(q, float))
        pin.updateFramePlacements(self.model, self.data)
        m = self.data.oMf[self.tcp]
        return Pose(np.array(m.translation), np.array(m.rotation))

    def inverse(self, target: Pose, q0, iterations: int = 3000, tol: float = 1e-6) -> np.ndarray:
        """Joint angles (7,) rad putting the TCP at ``target``, by damped least squares from
        ``q0``; ConfigError if it does not converge within ``tol`` m (and rad)."""
        from scipy.spatial.transform import Rotation

        pin, q = self._pin, np.asarray(q0, float).copy()
        for _ in range(iterations):
            cur = self.ee_pose(q)
            err = np.r_[target.position - cur.position,
                        Rotation.from_matrix(target.rotation @ cur.rotation.T).as_rotvec()]
            if np.linalg.norm(err) < tol:
                return np.clip(q, self.model.lowerPositionLimit, self.model.upperPositionLimit)
            J = pin.computeFrameJacobian(self.model, self.data, q, self.tcp,
                                         pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            q = q + J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(6), err)
            q = np.clip(q, self.model.lowerPositionLimit, self.model.upperPositionLimit)
        raise ConfigError(f"the FR3 cannot reach the start pose {target!r} (IK residual "
                          f"{np.linalg.norm(err):.2e}): choose a start within reach")


def sticker_geoms(scene: Scene, truth: FastWorld | None = None) -> Callable:
    """``extend_worldbody`` adding each sticker as a visual-only MuJoCo geom (no contacts:
    the finger passes through them, their field is what the sensor feels)."""
    import xml.etree.ElementTree as ET

    def fmt(v):
        return " ".join(f"{x:.6g}" for x in v)

    def extend(worldbody) -> None:
        for st in (truth.stickers.values() if truth else ()):
            spec, F = st.spec, st.frame
            pos = st.face_center - F[:, 2] * spec.thickness / 2
            attrs = {"name": f"sticker_{spec.name}", "pos": fmt(pos), "contype": "0",
                     "conaffinity": "0", "rgba": "0.15 0.15 0.15 1",
                     "xyaxes": fmt(np.r_[F[:, 0], F[:, 1]])}
            if spec.shape == "rect":
                attrs.update(type="box", size=fmt([spec.length / 2, spec.width / 2, spec.thickness / 2]))
            else:
                r = spec.radius if spec.shape == "disc" else spec.outer_radius
                attrs.update(type="cylinder", size=fmt([r, spec.thickness / 2]))
            ET.SubElement(worldbody, "geom", attrs)

    return extend


class LiveServe:
    """franky-sim plus the virtual fingertip sensor whose pose follows the simulated arm.

    Create it with :func:`start_serve`. Attributes: ``host`` (FCI address), ``port`` (pty),
    ``sim`` (:class:`~magsticker.sim.live.franky_server.FrankySim`), ``device``, ``world``,
    ``history`` (:class:`PoseHistory` of the pad pose after every 1 ms step).
    """

    def __init__(self, sim, device: VirtualSensorDevice, world: LiveWorld, history: PoseHistory):
        self.sim, self.device, self.world, self.history = sim, device, world, history
        self.host = sim.host

    @property
    def port(self) -> str:
        return self.device.port

    def check(self) -> None:
        """Raise if the simulator loop or the sensor has died."""
        self.sim.check()
        if self.device.error is not None:
            raise SensorError(f"virtual sensor failed: {self.device.error!r}") from self.device.error

    def stop(self) -> None:
        """Stop the sensor (its port vanishes), then the simulator; idempotent."""
        try:
            self.device.unplug()
        finally:
            self.sim.stop()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
        return False


def start_serve(scene: Scene, engine: str = "firmware", start: Pose | None = None,
                tool: Pose | None = None, link: str | None = None, arm_error: bool = True,
                realtime: bool | float = True, show_stickers: bool = True) -> LiveServe:
    """Start franky-sim with its FR3 holding the pad at ``start`` (the scene's start pose
    above the first sticker by default), and the virtual sensor following the pad.

    The sensor follows the pad where the simulated arm physically is (forward kinematics
    of its measured joints after every step), and franky-sim is made to report that same
    measured pose to its clients (``measured_pose=True``), as a real arm does.

    Args:
        scene: the scene; its stickers sit in the simulated robot's base frame.
        engine: 'firmware' or 'model' (see :func:`make_device`).
        start: initial pad pose, base frame, m; reached by IK before the simulation starts.
        tool: the pad in the hand TCP frame (``FrankyArm``'s ``tool``; its default if None).
        link: optional symlink for the pty.
        arm_error: apply the scene's systematic arm error (see :class:`LiveWorld`).
        realtime: franky-sim's pacing (see :func:`start_franky_sim`).
        show_stickers: add the stickers to the MuJoCo scene as visual geoms.
    """
    from ...robots.franky_arm import fingertip_tool
    from .franky_server import _import_franky_sim, start_franky_sim

    _import_franky_sim()
    from franky_sim.mujoco_simulator import DEFAULT_INITIAL_JOINT_POS

    tool = fingertip_tool() if tool is None else tool
    start = start_pose(scene) if start is None else start
    kin = FR3Kinematics()
    q0 = kin.inverse(start @ tool.inverse(), DEFAULT_INITIAL_JOINT_POS)
    history = PoseHistory()
    history.append(time.monotonic(), kin.ee_pose(q0) @ tool)
    world = LiveWorld(scene, history, arm_error=arm_error)
    sim = start_franky_sim(sticker_geoms(scene, world.truth) if show_stickers else None,
                           initial_q=q0, realtime=realtime, measured_pose=True)
    robot = sim.robot

    def after_step(_simulator) -> None:
        history.append(time.monotonic(), kin.ee_pose(robot.inner_state.q) @ tool)

    sim.simulator.register_post_step_callback(after_step)
    try:
        device = make_device(world, engine, link=link).start()
    except BaseException:
        sim.stop()
        raise
    return LiveServe(sim, device, world, history)


ENGINES = ("firmware", "model")


def make_device(world: LiveWorld, engine: str = "firmware", **kw) -> VirtualSensorDevice:
    """The sensor device for ``engine``: 'firmware' (real firmware + emulator) or 'model'."""
    if engine == "firmware":
        return FirmwareSensorDevice(world, **kw)
    if engine == "model":
        return model_device(world, **kw)
    raise ConfigError(f"sensor engine must be one of {ENGINES}; instead received {engine!r}")


__all__ = ["LiveWorld", "FixedPose", "ScriptedPath", "PoseHistory", "Evaluation",
           "FirmwareSensorDevice", "model_device", "make_device", "load_firmware", "ENGINES",
           "FR3Kinematics", "sticker_geoms", "LiveServe", "start_serve"]
