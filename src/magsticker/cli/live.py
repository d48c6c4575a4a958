"""What the commands that drive a real rig share: connecting to it, and the plan printed
and checked against the rig's limits before the first motion (``--dry-run`` stops there;
a confirmation unless ``--yes``). Ctrl-C stops the arm at once."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..spec.rig import RigSpec
from ..units import MM


def parse_mm3(text: str, option: str) -> np.ndarray:
    """'X,Y,Z' in mm to (3,) m, or ConfigError naming the option."""
    try:
        v = np.array([float(x) for x in text.split(",")])
    except ValueError:
        v = np.zeros(0)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ConfigError(f"{option} must be three numbers in mm, 'X,Y,Z'; instead received {text!r}")
    return v * MM


@contextlib.contextmanager
def connected_rig(rig: RigSpec) -> Iterator[tuple[Any, Any]]:
    """The rig's arm (with its limits) and its fingertip sensor, connected; closed after."""
    from ..sensors.serial import SerialMagnetometer

    if rig.backend == "franky":
        from ..robots.franky_arm import FrankyArm

        arm: Any = FrankyArm(rig.host, limits=rig.limits)
    else:
        from ..robots.panda_arm import PandaArm

        arm = PandaArm(rig.host, limits=rig.limits)
    arm.pose_timeout = rig.pose_timeout
    with SerialMagnetometer(rig.port, baudrate=rig.baud) as mag, arm:
        mag.read(timeout=2.0)  # the sensor streams before anything moves
        yield arm, mag


def confirm(plan: list[str], yes: bool, dry_run: bool) -> bool:
    """Print the plan; True if the motion may start (``--yes``, or the user said yes)."""
    print("plan:")
    for line in plan:
        print(f"  {line}")
    if dry_run:
        print("dry run: nothing moved")
        return False
    if yes:
        return True
    if not sys.stdin.isatty():
        raise ConfigError("the arm would move, and there is no one to confirm it: pass --yes (or --dry-run)")
    return input("move the arm? [y/N] ").strip().lower() in ("y", "yes")


@contextlib.contextmanager
def stop_on_interrupt(arm: Any) -> Iterator[None]:
    """Ctrl-C stops the arm's motion at once (the gripper is left as it is), then ends the command."""
    try:
        yield
    except KeyboardInterrupt:
        arm.stop()
        print("magsticker: interrupted; the arm was stopped where it was", file=sys.stderr)
        raise
