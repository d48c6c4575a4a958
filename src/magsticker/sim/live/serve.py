"""``sim serve``: franky-sim (the libfranka protocol) with the virtual sensor following the
simulated fingertip. :func:`start_serve` returns a running :class:`LiveServe`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ...errors import ConfigError, SensorError
from ...robots.pose import Pose
from ...spec.scene import Scene
from ..fast_world import FastWorld
from ..starts import start_pose
from .firmware_device import make_device
from .hand import HandWorld
from .virtual import VirtualSensorDevice
from .world import LiveWorld, PoseHistory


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
                realtime: bool | float = True, show_stickers: bool = True,
                hold: str | None = None, tracking: bool = True) -> LiveServe:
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
        hold: a grasp object's name (key, glass_bottle, squeeze_bottle) held between the
            fingers, its sticker facing the sensing finger (:class:`~.hand.HandWorld`);
            the hand starts 15 mm wider than it.
        tracking: the arm tracks its commands as a real FR3 does (see
            :func:`~magsticker.sim.live.franky_server.start_franky_sim`).
    """
    from ...robots.streamed import fingertip_tool
    from .franky_server import _import_franky_sim, start_franky_sim

    _import_franky_sim()
    from franky_sim.mujoco_simulator import DEFAULT_INITIAL_JOINT_POS

    tool = fingertip_tool() if tool is None else tool
    start = start_pose(scene) if start is None else start
    kin = FR3Kinematics()
    q0 = kin.inverse(start @ tool.inverse(), DEFAULT_INITIAL_JOINT_POS)
    history = PoseHistory()
    history.append(time.monotonic(), kin.ee_pose(q0) @ tool)
    world = LiveWorld(scene, history, arm_error=arm_error) if hold is None else \
        HandWorld(scene, history, hold, arm_error=arm_error)
    opening = None if not isinstance(world, HandWorld) else min(0.08, world.held.object.width + 0.015)
    sim = start_franky_sim(sticker_geoms(scene, world.truth) if show_stickers else None,
                           initial_q=q0, realtime=realtime, measured_pose=True, initial_hand_width=opening,
                           tracking=tracking)
    robot = sim.robot
    if isinstance(world, HandWorld):
        world.attach(sim)

    def after_step(_simulator) -> None:
        history.append(time.monotonic(), kin.ee_pose(robot.inner_state.q) @ tool)

    sim.simulator.register_post_step_callback(after_step)
    try:
        device = make_device(world, engine, link=link).start()
    except BaseException:
        sim.stop()
        raise
    return LiveServe(sim, device, world, history)
