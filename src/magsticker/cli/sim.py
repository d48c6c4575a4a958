"""``magsticker sim sensor|serve``: the simulated sensor (and arm) behind the real
interfaces: a pseudo-terminal that speaks the firmware's protocol, and franky-sim."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading
from collections.abc import Iterator

import numpy as np

from .console import SECONDS, number
from .view_options import add_view_options, check_view_options, close_view, open_view


def register(sub: argparse._SubParsersAction) -> None:
    sim = sub.add_parser("sim", help="the simulation behind real interfaces (pty, libfranka)")
    ssub = sim.add_subparsers(dest="sim_command", required=True)

    sen = ssub.add_parser("sensor", help="a virtual fingertip sensor on a pseudo-terminal "
                          "(first line: 'port: PATH')")
    _common(sen)
    where = sen.add_mutually_exclusive_group()
    where.add_argument("--offset-mm", type=number(), nargs=3, metavar=("U", "V", "N"),
                       help="pad offset from the first sticker's face centre in its (u, v, n) "
                            "frame, mm (default: the scene's [start] offset_mm)")
    where.add_argument("--pose-mm", type=number(), nargs=3, metavar=("X", "Y", "Z"),
                       help="pad position in the base frame, mm, facing the first sticker")
    where.add_argument("--path-mm", metavar="X,Y,Z;X,Y,Z;...",
                       help="a scripted path: pad positions in the base frame, mm, travelled "
                            "back and forth at --speed-mm-s")
    sen.add_argument("--speed-mm-s", type=number(above=0.0), default=10.0, metavar="MM_S",
                     help="speed along --path-mm, mm/s (default 10)")
    sen.set_defaults(func=cmd_sim_sensor)

    srv = ssub.add_parser("serve", help="franky-sim (libfranka protocol) plus the virtual "
                          "sensor following its fingertip (prints 'robot: HOST', 'port: PATH')")
    _common(srv)
    srv.add_argument("--offset-mm", type=number(), nargs=3, metavar=("U", "V", "N"),
                     help="start pad offset from the first sticker's face, mm (default: the "
                          "scene's [start] offset_mm)")
    srv.add_argument("--hold", choices=("key", "glass_bottle", "squeeze_bottle"), default=None,
                     help="hold this object between the fingers, its sticker facing the sensing finger "
                          "(for grasp --rig); the pad starts 150 mm off the scene's sticker unless --offset-mm")
    srv.add_argument("--rig-file", metavar="PATH",
                     help="write a rig file for the served robot and sensor here (for --rig on the live commands)")
    srv.add_argument("--dynamics", type=number(above=0.0), default=0.05, metavar="F",
                     help="the rig file's [robot] dynamics: the share of the robot's own limits its motions "
                          "may use (default 0.05, at most 0.5)")
    srv.add_argument("--force", action="store_true", help="replace an existing --rig-file or --rrd file")
    add_view_options(srv)
    srv.set_defaults(func=cmd_sim_serve)


def _common(p) -> None:
    p.add_argument("scene", help="a scene file, or a shipped scene's name (paper-disc, ...)")
    p.add_argument("--engine", choices=("firmware", "model"), default="firmware",
                   help="firmware: the real firmware over the register-level MLX90393 emulator "
                        "(default); model: the chip model alone")
    p.add_argument("--link", metavar="PATH", help="also make this symlink to the pty (a stable port name)")
    p.add_argument("--duration", type=SECONDS, default=None, help="seconds (default: until Ctrl-C)")
    p.add_argument("--perfect-arm", action="store_true",
                   help="no systematic arm error between reported and true poses")


def _bad(option: str, value, allowed: str):
    from ..errors import ConfigError

    raise ConfigError(f"sim sensor {option} must be {allowed}; instead received {value!r}")


def pose_source(scene, args):
    """The pose source the sim sensor options ask for (mm at the edge, m inside)."""
    from ..robots.pose import Pose
    from ..sim.live.world import FixedPose, ScriptedPath
    from ..sim.starts import start_pose
    from ..units import MM

    rot = start_pose(scene).rotation
    if args.pose_mm is not None:
        p = np.asarray(args.pose_mm, float)
        if not np.all(np.isfinite(p)):
            _bad("--pose-mm", args.pose_mm, "three finite numbers, mm")
        return FixedPose(Pose(p * MM, rot))
    if args.path_mm:
        try:
            pts = np.array([[float(x) for x in w.split(",")] for w in args.path_mm.split(";") if w.strip()])
        except ValueError:
            pts = None
        if pts is None or pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2:
            _bad("--path-mm", args.path_mm, "two or more 'x,y,z' points in mm separated by ';'")
        if not args.speed_mm_s > 0:
            _bad("--speed-mm-s", args.speed_mm_s, "> 0 mm/s")
        return ScriptedPath(pts * MM, rot, args.speed_mm_s * MM)
    off = None if args.offset_mm is None else np.asarray(args.offset_mm, float) * MM
    return FixedPose(start_pose(scene, off))


@contextlib.contextmanager
def stop_on_signals() -> Iterator[threading.Event]:
    """An event that Ctrl-C (SIGINT) or SIGTERM sets while inside; the previous handlers are
    restored after. Entered before the slow start-up, so a signal during it is kept, not lost:
    a background job of a non-interactive shell starts with SIGINT ignored, and a handler
    installed only once the start-up is done would miss a stop sent during it."""
    stop = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _wait(duration, check, stop: threading.Event) -> None:
    """Block until ``duration`` s pass (forever if None) or ``stop`` is set (`stop_on_signals`);
    ``check()`` every 0.5 s. Waiting on an event, not on a KeyboardInterrupt raised wherever
    the main thread happens to be: after a Ctrl-C raised that way, the process once did not
    exit within 60 s."""
    remaining = duration
    while not stop.is_set() and (remaining is None or remaining > 0):
        step = 0.5 if remaining is None else min(0.5, remaining)
        stop.wait(step)
        check()
        if remaining is not None:
            remaining -= step


def cmd_sim_sensor(args) -> int:
    with stop_on_signals() as stop:
        return _sim_sensor(args, stop)


def _sim_sensor(args, stop: threading.Event) -> int:
    from ..errors import SensorError
    from ..sim.live.firmware_device import make_device
    from ..sim.live.world import LiveWorld
    from ..spec.scene import load_scene

    scene = load_scene(args.scene)
    world = LiveWorld(scene, pose_source(scene, args), arm_error=not args.perfect_arm)
    device = make_device(world, args.engine, link=args.link)

    def check():
        if device.error is not None:
            raise SensorError(f"virtual sensor failed: {device.error!r}") from device.error

    with device:
        print(f"port: {device.port}", flush=True)
        print(f"# {scene.name}: {args.engine} engine, {scene.sensor.settings.describe()}; "
              "Ctrl-C stops", file=sys.stderr, flush=True)
        _wait(args.duration, check, stop)
    return 0


def cmd_sim_serve(args) -> int:
    with stop_on_signals() as stop:
        return _sim_serve(args, stop)


def _sim_serve(args, stop: threading.Event) -> int:
    from ..errors import ConfigError
    from ..sim.live.serve import start_serve
    from ..sim.starts import start_pose
    from ..spec.rig import MAX_DYNAMICS
    from ..spec.scene import load_scene
    from ..units import MM
    from .console import check_output_file

    rig_file = check_output_file(args.rig_file, "--rig-file", args.force)
    if not args.dynamics <= MAX_DYNAMICS:
        raise ConfigError(f"--dynamics must be in (0, {MAX_DYNAMICS:g}]; instead received {args.dynamics:g}")
    check_view_options(args)
    scene = load_scene(args.scene)
    off = None if args.offset_mm is None else np.asarray(args.offset_mm, float) * MM
    if args.hold and off is None:
        off = np.array([0.0, 0.0, 0.15])  # the held object's sticker alone near the chip
    with start_serve(scene, engine=args.engine, start=start_pose(scene, off), link=args.link,
                     arm_error=not args.perfect_arm, hold=args.hold) as srv:
        print(f"robot: {srv.host}", flush=True)
        print(f"port: {srv.port}", flush=True)
        if rig_file is not None:
            write_served_rig(rig_file, scene, srv.host, args.link or srv.port, dynamics=args.dynamics)
            print(f"rig: {rig_file}", flush=True)
        print(f"# {scene.name}: franky-sim FR3 on {srv.host}, pad at {srv.history.pad_pose(0.0)!r}; "
              "Ctrl-C stops", file=sys.stderr, flush=True)
        _serve_until_done(args, srv, stop)
    return 0


def _serve_until_done(args, srv, stop: threading.Event) -> None:
    """Wait out ``--duration`` (or Ctrl-C), checking the simulation; with --view / --rrd, draw it."""
    view = open_view(args, "sim serve")
    if view is None:
        _wait(args.duration, srv.check, stop)
        return
    from ..sim.live.view import ServeView

    shown = ServeView(srv, view)

    def check() -> None:
        srv.check()
        shown.update()

    try:
        _wait(args.duration, check, stop)
    finally:
        close_view(view, args)


def write_served_rig(path, scene, host: str, port: str, dynamics: float = 0.05) -> None:
    """A rig file for a served simulation: franky at ``host``, the sensor at ``port``, the
    scene's motion limits (the same the fast world applies), and ``dynamics`` (the rig
    file's ``[robot] dynamics``)."""
    from ..sim.fast_world import scene_limits
    from ..spec.rig import RigSpec, rig_toml

    # the simulator shares the host's cores: its pose stream may pause where a real arm's would not
    rig = RigSpec(f"sim-serve-{scene.name}", "franky", host, True, port, 115200, None, scene_limits(scene),
                  pose_timeout=1.0, dynamics=dynamics)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(rig_toml(rig))
