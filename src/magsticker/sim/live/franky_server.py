"""franky-sim in-process: a simulated FR3 that speaks the real libfranka protocol.

:func:`start_franky_sim` builds franky-sim's MuJoCo FR3 scene (optionally extended
with our own bodies), binds the robot and gripper servers on the first free
loopback address (127.0.0.1, then 127.0.0.2, ...), and runs the 1 kHz control
loop in a background thread. Any franky client (``franky.Robot(handle.host)``,
our :class:`~magsticker.robots.franky_arm.FrankyArm`) then drives it exactly as it
would a real arm.

The loop thread is ours rather than franky-sim's ``run_async``: it stops on an
event, and an exception raised inside a simulation step (a pre-step callback
that fails, a MuJoCo instability) is stored and re-raised by :meth:`FrankySim.check`
and :meth:`FrankySim.stop` instead of dying silently in a daemon thread.
"""

from __future__ import annotations

import logging
import threading
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterable

from ..._extras import require
from ...errors import RobotError

logger = logging.getLogger(__name__)


def _import_franky_sim():
    franky_sim = require("franky_sim")
    return franky_sim, require("franky_sim.mujoco_simulator").MujocoSimulator


class FrankySim:
    """A running franky-sim server. Create it with :func:`start_franky_sim`.

    Attributes:
        host: loopback address the FR3 and its gripper answer on (FCI ports 1337/1338).
        simulator: the franky-sim ``MujocoSimulator``; ``simulator.model`` and
            ``simulator.data`` are the live MuJoCo model and data (read them in a
            pre-step callback, which runs in the loop thread between steps).
        robot: franky-sim's simulated robot (joint state, hand width).
        steps: simulation steps taken so far (1 ms each).
    """

    def __init__(self, server, simulator, robot, realtime: bool | float):
        self._server = server
        self.simulator = simulator
        self.robot = robot
        self.host: str = robot.hostname
        self.steps = 0
        self._realtime = realtime
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._loop, name=f"franky-sim {self.host}",
                                        daemon=True)

    def _loop(self) -> None:
        try:
            while not self._stop.is_set():
                self._server.run_once(self._realtime)
                self.steps += 1
        except BaseException as e:
            self._error = e
            logger.error("franky-sim loop on %s stopped: %r", self.host, e)

    @property
    def sim_time(self) -> float:
        """Simulated time since the start, s (1 ms per step)."""
        return self.steps * 1e-3

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def check(self) -> None:
        """Raise :class:`RobotError` if the simulation loop has died."""
        if self._error is not None:
            raise RobotError(f"franky-sim on {self.host} stopped after {self.steps} steps: "
                             f"{self._error!r}") from self._error

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the loop, drop client connections, close the sockets; idempotent."""
        if self._stop.is_set():
            return
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout)
        for rs in self._server.robot_servers:
            rs.reset_state()  # close the client's TCP and UDP sockets
            if rs.gripper_server is not None:
                rs.gripper_server.reset_state()
        self._server.cleanup()
        if not self.simulator.is_cleaned_up:
            self.simulator.cleanup()
        self.check()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
        return False


def _measured_pose_fix(robot) -> None:
    """franky-sim 1.0.4's ``kinematics`` returns a reference into pinocchio's data, so the
    FK of the desired joints (``O_T_EE_d``) overwrites the measured ``O_T_EE`` it sends:
    clients saw the commanded pose, about 1 mm ahead of the arm at 10 mm/s. Return copies."""
    fk = robot.kinematics
    robot.kinematics = lambda q: fk(q).copy()


def start_franky_sim(extend_worldbody: Callable[[ET.Element], None] | None = None,
                     pre_step: Callable[[object], None] | None = None,
                     realtime: bool | float = True,
                     initial_q: Iterable[float] | None = None, initial_hand_width: float | None = None,
                     measured_pose: bool = False, tracking: bool = False) -> FrankySim:
    """Start a franky-sim FR3 (with hand) in a background thread.

    Args:
        extend_worldbody: called with the MJCF ``<worldbody>`` element before the model
            is compiled, to add tables, stickers, objects (MuJoCo units: m, kg).
        pre_step: called with the simulator before every 1 ms step, in the loop thread.
        realtime: True for 1 kHz wall-clock pacing, a float to run that many times
            faster (franky's client needs roughly real time: the protocol is paced by
            the client's 1 kHz replies), False for as fast as possible.
        initial_q: (7,) initial joint angles, rad; franky-sim's default if None.
        initial_hand_width: initial finger opening, m; franky-sim's default (0.04) if None.
        measured_pose: report the measured end-effector pose in ``O_T_EE`` (as a real arm
            does); franky-sim 1.0.4 sends the desired one (see :func:`_measured_pose_fix`),
            which leads franky-sim's joint controller by about 1 mm at 10 mm/s.
        tracking: drive the arm with :class:`~magsticker.sim.live.fr3_tracking.JointTracker`
            (ends a motion at its target, as a real FR3 does) instead of franky-sim's PD
            law (which stops a few millimetres short and creeps in over seconds).

    Returns:
        A running :class:`FrankySim`; call ``.stop()`` (or use it as a context manager).
    """
    franky_sim, MujocoSimulator = _import_franky_sim()
    sim = MujocoSimulator()
    sim.init()
    kw: dict[str, float | tuple[float, ...]] = {}
    if initial_q is not None:
        kw["initial_q"] = tuple(float(q) for q in initial_q)
    if initial_hand_width is not None:
        kw["initial_hand_width"] = float(initial_hand_width)
    robot = sim.add_robot(**kw)
    if measured_pose:
        _measured_pose_fix(robot)
    if extend_worldbody is not None:
        extend_worldbody(sim.worldbody)
    if pre_step is not None:
        sim.register_pre_step_callback(pre_step)
    server = franky_sim.SimulationServer(sim)
    try:
        server.init()
    except OSError as e:
        sim.cleanup()
        raise RobotError(f"franky-sim could not bind a loopback address: {e}") from e
    if tracking:
        from .fr3_tracking import install_tracking

        install_tracking(robot)
    handle = FrankySim(server, sim, robot, realtime)
    handle._thread.start()
    # The first state packets go out once the loop runs; wait until it has stepped.
    deadline = time.monotonic() + 5.0
    while handle.steps < 10 and time.monotonic() < deadline and handle.running:
        time.sleep(0.001)
    handle.check()
    return handle
