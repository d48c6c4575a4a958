"""Rig files (TOML): a real setup described once: the robot, the fingertip sensor, the
fingertip calibration, and the motion limits of the cell.

Human units at the edge (mm, mm/s, N), SI inside. Unknown keys, wrong types and
impossible values are refused with the file, the key and what is allowed; every command
that moves the arm or reads the sensor takes ``--rig FILE``. The format: docs/rigs.md.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import ConfigError, SceneError
from ..robots.safety import MotionLimits
from ..units import DEG, MM
from .validation import TableReader, read_toml

BACKENDS = ("franky", "panda")
#: the largest share of the robot's own velocity, acceleration and jerk limits a rig file may
#: give its motions (the motion gate's speed cap applies on top)
MAX_DYNAMICS = 0.5
#: the stiffest hand a rig file may give, N/m (a rigid hand is about 40 N/mm; this is 25x that)
MAX_HAND_STIFFNESS = 1e6


@dataclass(frozen=True)
class RigSpec:
    """A rig as its user describes it.

    Attributes:
        name: a label.
        backend: "franky" (a Franka Research 3 through franky-control) or "panda"
            (a Franka Panda through panda-python).
        host: the robot's address.
        gripper: the rig has a Franka Hand.
        pose_timeout: s the arm's pose stream may be silent before it is an error.
        dynamics: the share of the robot's own velocity, acceleration and jerk limits its
            motions may use (franky's ``relative_dynamics_factor``, panda-python's speed
            factor), in (0, MAX_DYNAMICS].
        port: the fingertip sensor's pyserial URL.
        baud: its baud rate.
        fingertip: a fingertip calibration file, or None (the nominal geometry).
        limits: the cell's motion limits (SI).
        source: the file it came from.
        hand_stiffness: the hand's two fingers together, motor to pads, N/m, as measured on
            this hand (None: not measured; a pinch closing then stops at a fixed rise of Bz,
            since turning the sticker's compression into newtons needs it).
    """

    name: str
    backend: str
    host: str
    gripper: bool
    port: str
    baud: int
    fingertip: Path | None
    limits: MotionLimits
    source: str = "<memory>"
    pose_timeout: float = 0.2
    dynamics: float = 0.05
    hand_stiffness: float | None = None


def parse_rig(data: dict[str, Any], source: str = "<memory>") -> RigSpec:
    """Build a :class:`RigSpec` from parsed TOML; raises :class:`SceneError` naming the key."""
    r = TableReader(source, "", data)
    unknown = sorted(set(data) - {"name", "robot", "sensor", "fingertip", "limits"})
    if unknown:  # a misspelt table first: it would read as a missing one
        raise SceneError(source, "rig", f"unknown table(s): {', '.join(unknown)} (robot, sensor, fingertip, limits)")
    name = r.string("name", Path(source).stem if source != "<memory>" else "rig")
    robot = r.sub("robot")
    backend = robot.string("backend", "franky", BACKENDS)
    host = robot.string("host", "")
    gripper = robot.table.pop("gripper", True)
    pose_timeout = robot.number("pose_timeout_ms", 200.0, minimum=1.0, maximum=5000.0, unit="ms") * 1e-3
    dynamics = robot.number("dynamics", 0.05, minimum=0.0, strict_min=True, maximum=MAX_DYNAMICS)
    hand_stiffness = None
    if "hand_stiffness_N_per_mm" in robot.table:
        hand_stiffness = robot.number("hand_stiffness_N_per_mm", 0.0, minimum=0.0, strict_min=True,
                                      maximum=MAX_HAND_STIFFNESS / 1e3, unit="N/mm") * 1e3
    robot.done()  # a typo first: it is the likelier cause of a missing key
    if not host:
        raise robot.err("host", "is required: the robot's address")
    if not isinstance(gripper, bool):
        raise robot.err("gripper", f"must be true or false; instead received {gripper!r}")
    sensor = r.sub("sensor")
    port = sensor.string("port", "")
    baud = sensor.number("baud", 115200, minimum=1, integer=True)
    sensor.done()
    if not port:
        raise sensor.err("port", "is required: the sensor's pyserial URL (/dev/ttyACM0, ...)")
    tip = r.sub("fingertip")
    cal = tip.string("calibration", "")
    tip.done()
    fingertip = None
    if cal:
        fingertip = Path(cal) if Path(cal).is_absolute() or source == "<memory>" else Path(source).parent / cal
        if not fingertip.exists():
            raise tip.err("calibration", f"{fingertip} does not exist (magsticker calibrate fingertip ... --out FILE)")
    lim = r.sub("limits")
    d = MotionLimits()
    try:
        limits = MotionLimits(
            workspace_min=lim.vector("workspace_min_mm", (d.workspace_min / MM).tolist(), unit="mm") * MM,
            workspace_max=lim.vector("workspace_max_mm", (d.workspace_max / MM).tolist(), unit="mm") * MM,
            table_height=lim.number("table_height_mm", d.table_height / MM, unit="mm") * MM,
            max_speed=lim.number("max_speed_mm_s", d.max_speed / MM, minimum=0.0, strict_min=True, maximum=250.0,
                                 unit="mm/s") * MM,
            max_step=lim.number("max_step_mm", 120.0, minimum=0.0, strict_min=True, unit="mm") * MM,
            max_rotation=lim.number("max_rotation_deg", math.degrees(d.max_rotation), minimum=0.0, strict_min=True,
                                    maximum=180.0, unit="deg") * DEG,
            max_twist=lim.number("max_twist_deg", math.degrees(d.max_twist), minimum=0.0, strict_min=True,
                                 maximum=340.0, unit="deg") * DEG,
            max_gripper_force=lim.number("max_gripper_force_N", d.max_gripper_force, minimum=0.0, strict_min=True,
                                         maximum=70.0, unit="N"))
    except ConfigError as e:
        raise SceneError(source, "limits", str(e)) from None
    lim.done()
    r.done()
    return RigSpec(name, backend, host, bool(gripper), port, int(baud), fingertip, limits, str(source),
                   pose_timeout, dynamics, hand_stiffness)


def load_rig(path: str | os.PathLike[str]) -> RigSpec:
    """Load a rig file."""
    return parse_rig(read_toml(path), str(path))


def rig_toml(rig: RigSpec) -> str:
    """The rig file of ``rig`` (what ``sim serve --rig-file`` writes)."""
    lim = rig.limits

    def mm3(v: Any) -> str:
        return "[" + ", ".join(f"{x / MM:g}" for x in v) + "]"

    tip = f'calibration = "{rig.fingertip}"\n' if rig.fingertip else ""
    return (f'name = "{rig.name}"\n\n[robot]\nbackend = "{rig.backend}"\nhost = "{rig.host}"\n'
            f"gripper = {'true' if rig.gripper else 'false'}\npose_timeout_ms = {rig.pose_timeout * 1e3:g}\n"
            f"dynamics = {rig.dynamics:g}\n"
            + (f"hand_stiffness_N_per_mm = {rig.hand_stiffness / 1e3:g}\n" if rig.hand_stiffness is not None else "")
            + "\n"
            f"[sensor]\nport = \"{rig.port}\"\nbaud = {rig.baud}\n\n"
            f"[fingertip]\n{tip}\n[limits]\nworkspace_min_mm = {mm3(lim.workspace_min)}\n"
            f"workspace_max_mm = {mm3(lim.workspace_max)}\ntable_height_mm = {lim.table_height / MM:g}\n"
            f"max_speed_mm_s = {lim.max_speed / MM:g}\nmax_step_mm = {lim.max_step / MM:g}\n"
            f"max_rotation_deg = {lim.max_rotation / DEG:g}\nmax_twist_deg = {lim.max_twist / DEG:g}\n"
            f"max_gripper_force_N = {lim.max_gripper_force:g}\n")


def describe_rig(rig: RigSpec) -> str:
    """A human summary of a rig, in human units."""
    lim = rig.limits
    lo, hi = (lim.workspace_min / MM).round(1).tolist(), (lim.workspace_max / MM).round(1).tolist()
    return "\n".join([
        f"rig {rig.name!r} from {rig.source}",
        f"  robot: {rig.backend} at {rig.host}" + (", Franka Hand" if rig.gripper else ", no gripper")
        + f", {rig.dynamics:g} of its own dynamics"
        + (f", hand stiffness {rig.hand_stiffness / 1e3:g} N/mm" if rig.hand_stiffness is not None else ""),
        f"  sensor: {rig.port} at {rig.baud} baud",
        f"  fingertip: {rig.fingertip or 'nominal (no calibration: magsticker calibrate fingertip)'}",
        f"  limits: pad inside {lo} .. {hi} mm, above the table at {lim.table_height / MM:g} mm, "
        f"at most {lim.max_speed / MM:g} mm/s, {lim.max_step / MM:g} mm and {lim.max_rotation / DEG:g} deg a move, "
        f"{lim.max_gripper_force:g} N"])
