"""``magsticker ros2 sensor|localize``: the fingertip on ROS 2 topics (needs a sourced ROS 2).

Topics (the same as a ``record --format ros2`` recording): ``/magsticker/magnetic_field``
(``sensor_msgs/MagneticField``), ``/magsticker/pad_pose`` (``geometry_msgs/PoseStamped``),
``/magsticker/sticker_pose`` (``geometry_msgs/PoseWithCovarianceStamped``, trusted results
only), ``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``).
"""

from __future__ import annotations

import argparse
import contextlib
import time

from .console import COUNT, SECONDS, SEED
from .live import add_live_options, on_rig, plan_live, refuse_live_options_without_rig


def register(sub: argparse._SubParsersAction) -> None:
    ros = sub.add_parser("ros2", help="publish the fingertip on ROS 2 topics (a sourced ROS 2 install)")
    rsub = ros.add_subparsers(dest="ros2_command", required=True)
    sen = rsub.add_parser("sensor", help="publish a sensor port's field and health")
    sen.add_argument("--port", required=True, help="pyserial URL")
    sen.add_argument("--baud", type=COUNT, default=115200)
    sen.add_argument("--duration", type=SECONDS, default=None, help="seconds (default: until Ctrl-C)")
    sen.add_argument("--node-name", default="magsticker", help="the ROS 2 node's name")
    sen.set_defaults(func=cmd_ros2_sensor)
    loc = rsub.add_parser("localize", help="one model localization, its samples, poses and result published "
                          "(simulated, or on a real rig with --rig)")
    loc.add_argument("scene", help="a scene file or shipped scene; with --rig, the sticker's description")
    loc.add_argument("--seed", type=SEED, default=0, help="trial seed of the simulated run")
    loc.add_argument("--node-name", default="magsticker", help="the ROS 2 node's name")
    add_live_options(loc)
    loc.set_defaults(func=cmd_ros2_localize)


def cmd_ros2_sensor(args: argparse.Namespace) -> int:
    """Publish every sample, and the counts once a second, until --duration or Ctrl-C."""
    from ..errors import SensorTimeout
    from ..sensors.ros2_node import Ros2Publisher
    from ..sensors.serial import SerialMagnetometer

    with SerialMagnetometer(args.port, baudrate=args.baud) as mag, \
            Ros2Publisher(args.node_name, wall_offset=time.time() - mag.now(), mag=mag) as pub:
        end = None if args.duration is None else mag.now() + args.duration
        next_status = mag.now() + 1.0
        try:
            while end is None or mag.now() < end:
                with contextlib.suppress(SensorTimeout):  # a silent device: the counts say so
                    pub.log_samples([mag.read(timeout=1.0), *mag.read_available()])
                if mag.now() >= next_status:
                    pub.log_status(mag.now(), mag.stats)
                    next_status += 1.0
        except KeyboardInterrupt:
            pass
        pub.log_status(mag.now(), mag.stats)
        print(f"published {pub.published}")
    return 0


def cmd_ros2_localize(args: argparse.Namespace) -> int:
    """Exit 0 with a trusted estimate (published), 1 without one."""
    from ..localize.model import ModelLocalizer
    from ..sensors.ros2_node import Ros2Publisher
    from ..spec.sticker import user_view
    from ..views import observe

    if args.rig:
        plan = plan_live(args, ["then a model localization, published as it runs"])
        if plan is None:
            return 0
        sticker = user_view(plan.sticker)
        method = ModelLocalizer(geometry=plan.geometry())
        # the node first: without ROS 2 nothing moves
        with Ros2Publisher(args.node_name, frame=sticker.frame) as pub, on_rig(plan) as (arm, mag):
            pub.mag = mag
            return _localize(method, *observe(arm, mag, pub), sticker, pub)
    refuse_live_options_without_rig(args)
    from ..sim.fast_world import FastWorld
    from ..spec.scene import load_scene

    scene = load_scene(args.scene)
    world = FastWorld.at_start(scene, trial_seed=args.seed)
    sticker = user_view(scene.sticker())
    with Ros2Publisher(args.node_name, wall_offset=time.time() - world.arm.now(), mag=world.magnetometer,
                       frame=sticker.frame) as pub:
        return _localize(ModelLocalizer(), *observe(world.arm, world.magnetometer, pub), sticker, pub)


def _localize(method, arm, mag, sticker, pub) -> int:
    loc = method.localize(arm, mag, sticker)
    pub.log_status(mag.now(), mag.stats)
    if loc.ok:
        pub.log_estimate(arm.now(), loc.center, loc.covariance)
    print(f"{loc.status}" + ("" if loc.ok else f": {loc.reason}") + f"; published {pub.published}")
    return 0 if loc.ok else 1

