"""What the commands that drive a real rig share: connecting to it, and the plan printed
and checked against the rig's limits before the first motion (``--dry-run`` stops there;
a confirmation unless ``--yes``). Ctrl-C stops the arm at once."""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..robots.pose import Pose
from ..spec.rig import RigSpec
from ..spec.sticker import StickerSpec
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

        arm: Any = FrankyArm(rig.host, limits=rig.limits, relative_dynamics=rig.dynamics)
    else:
        from ..robots.panda_arm import PandaArm

        arm = PandaArm(rig.host, limits=rig.limits, speed_factor=rig.dynamics)
    arm.pose_timeout = rig.pose_timeout
    with SerialMagnetometer(rig.port, baudrate=rig.baud) as mag:
        mag.read(timeout=2.0)  # the sensor streams before the arm is even connected
        with arm:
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
def connected_hand(rig: RigSpec) -> Iterator[Any]:
    """The rig's Franka Hand (with the rig's limits), connected; closed after. Check
    `check_hand` first: this connects."""
    from ..robots.franky_arm import FrankyGripper

    with FrankyGripper(rig.host, limits=rig.limits) as hand:
        yield hand


def check_hand(rig: RigSpec) -> None:
    """ConfigError, before anything connects, if the rig has no hand a command can drive."""
    if not rig.gripper:
        raise ConfigError(f"{rig.source}: [robot] gripper = false: this rig has no hand to grasp with")
    if rig.backend != "franky":
        raise ConfigError(f"{rig.source}: the hand of a {rig.backend!r} rig has no driver here: grasping "
                          "needs backend = \"franky\" (a Franka Research 3 with its hand)")


@contextlib.contextmanager
def stop_on_interrupt(arm: Any, hand: Any = None) -> Iterator[None]:
    """Ctrl-C stops the arm's motion (and the hand's, if given) at once, then ends the command."""
    try:
        yield
    except KeyboardInterrupt:
        if hand is not None:
            hand.stop()
        arm.stop()
        print("magsticker: interrupted; the arm was stopped where it was"
              + (", the hand holds its opening" if hand is not None else ""), file=sys.stderr)
        raise


def add_rig_options(p: argparse.ArgumentParser) -> argparse._ArgumentGroup:
    """``--rig``, ``--dry-run``, ``--yes`` on a command that can drive a rig; returns their group."""
    live = p.add_argument_group("on a real rig")
    live.add_argument("--rig", metavar="FILE", help="run on this rig (a rig file; docs/rigs.md) instead of "
                      "in simulation")
    live.add_argument("--dry-run", action="store_true", help="with --rig: print the plan and move nothing")
    live.add_argument("--yes", action="store_true", help="with --rig: move without asking")
    return live


def add_live_options(p: argparse.ArgumentParser) -> None:
    """``--rig``, ``--near``, ``--standoff``, ``--dry-run``, ``--yes`` on a command that can drive a rig."""
    live = add_rig_options(p)
    live.add_argument("--near", metavar="X,Y,Z", help="with --rig: where the sticker's face roughly is, mm, "
                      "base frame (what a camera or the user gives)")
    live.add_argument("--standoff", type=float, default=10.0, metavar="MM",
                      help="with --rig: start this far off the face, mm (default 10)")


def refuse_live_options_without_rig(args: argparse.Namespace) -> None:
    if getattr(args, "near", None) or args.dry_run or args.yes:
        raise ConfigError(("--near, " if hasattr(args, "near") else "") + "--dry-run and --yes go with --rig")


@dataclass(frozen=True)
class LivePlan:
    """Where a live command starts: the rig, the sticker as its user describes it, the pad's
    start pose (checked against the rig's limits) and ``near``, where the user says the
    sticker's face is (3,) m, base frame."""

    rig: RigSpec
    sticker: StickerSpec
    start: Pose
    near: np.ndarray

    def geometry(self, fallback: str | None = None) -> Any:
        """The fingertip geometry of the rig's calibration file, else of ``fallback`` (a
        ``--fingertip`` file), else None (the nominal one)."""
        from .console import fingertip_geometry

        return fingertip_geometry(str(self.rig.fingertip) if self.rig.fingertip else fallback)


def localization_reach(spec: StickerSpec, near: np.ndarray, standoff: float) -> list[Pose]:
    """The corners of the box the localization may take the pad to (m, base frame): its
    search lines and crossings across the face round ``near`` (m), from ``standoff`` m off
    the face down to its closest pass; the pad facing the sticker."""
    from ..localize.model.config import ModelConfig
    from ..localize.model.procedure import SEARCH_ORDER
    from ..robots.pose import facing_rotation

    cfg = ModelConfig()
    u, v, n = spec.frame.T
    half_u = max(cfg.search_length, cfg.pass_length) / 2
    half_v = max(max(abs(k) for k in SEARCH_ORDER) * cfg.search_spacing, cfg.pass_length / 2)
    R = facing_rotation(spec.normal)
    return [Pose(near + u * a * half_u + v * b * half_v + n * h, R)
            for a in (-1, 1) for b in (-1, 1) for h in (min(cfg.close_standoff, standoff), standoff)]


def plan_live(args: argparse.Namespace, what: list[str],
              check: Callable[[LivePlan], list[str]] | None = None) -> LivePlan | None:
    """The live plan of a command, printed and confirmed; None on ``--dry-run`` (or no).
    ``what``: what the command then does, a line each. Everything is checked before any
    motion: the rig file, the sticker file, ``--near``, the start and the localization's
    reach inside the limits, then ``check`` (the rest of the command's plan: raises to
    refuse, returns more lines for the plan)."""
    from ..robots.pose import facing_rotation
    from ..robots.safety import check_reach
    from ..spec.rig import load_rig
    from ..spec.scene import load_scene

    if args.near is None:
        raise ConfigError("--rig needs --near X,Y,Z: where the sticker's face roughly is, mm")
    if not args.standoff > 0:
        raise ConfigError(f"--standoff must be > 0 mm; instead received {args.standoff:g}")
    rig = load_rig(args.rig)
    spec = load_scene(args.scene).sticker()  # the user's description; no truth is read
    near = parse_mm3(args.near, "--near")
    start = Pose(near + spec.normal * args.standoff * MM, facing_rotation(spec.normal))
    rig.limits.check_target(start)  # refused here, before anything moves
    check_reach(rig.limits, localization_reach(spec, near, args.standoff * MM), "the localization's search")
    live = LivePlan(rig, spec, start, near)
    more = check(live) if check is not None else []
    plan = [f"rig {rig.name}: {rig.backend} at {rig.host}, sensor {rig.port}",
            f"move the pad to {np.round(start.position / MM, 1).tolist()} mm, facing the {spec.shape} sticker "
            f"(normal {np.round(spec.normal, 3).tolist()}), {args.standoff:g} mm off its face",
            *what, *more,
            f"every move at most {rig.limits.max_speed / MM:g} mm/s, {rig.limits.max_step / MM:g} mm and "
            f"{np.degrees(rig.limits.max_rotation):g} deg, inside the rig's workspace (the whole plan checked); "
            "never to an estimate the method does not trust"]
    return live if confirm(plan, args.yes, args.dry_run) else None


@contextlib.contextmanager
def on_rig(plan: LivePlan) -> Iterator[tuple[Any, Any]]:
    """The rig connected, the pad moved to the plan's start; Ctrl-C stops the arm."""
    from ..localize.common import move_in_steps

    with connected_rig(plan.rig) as (arm, mag), stop_on_interrupt(arm):
        move_in_steps(arm, plan.start.position, speed=min(0.02, plan.rig.limits.max_speed))
        yield arm, mag
