"""``magsticker grasp OBJECT``: one minimum-contact grasp of the object between the fingers,
in the simulated grasp world, or with ``--rig`` through a real rig's hand (the plan printed
and checked before anything moves; ``--dry-run``, ``--yes``; Ctrl-C stops hand and arm).
Its JSON is the contact command's, one object, without simulation truth on a rig."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..errors import ConfigError
from .console import SEED, check_output_file, number, write_json
from .live import (
    add_rig_options,
    check_hand,
    confirm,
    connected_hand,
    connected_rig,
    refuse_live_options_without_rig,
    stop_on_interrupt,
)

#: the hand's own force grasp of the comparison (``--baseline``) and of the fallback, N
BASELINE_FORCE = 20.0


def register(sub: argparse._SubParsersAction) -> None:
    from ..contact.minimum_contact import DETECTORS

    p = sub.add_parser("grasp", help="one minimum-contact grasp of the object between the fingers "
                       "(simulated, or on a real rig with --rig)")
    p.add_argument("object", help="simulated: key, glass_bottle or squeeze_bottle; with --rig, a name for "
                   "the object in the hand (for the JSON)")
    p.add_argument("--width", type=number(above=0.0), default=None, metavar="MM",
                   help="the object's width with its sticker, mm (what vision or a catalogue gives); "
                        "needed with --rig, the catalogue's in simulation")
    p.add_argument("--detector", choices=DETECTORS, default="pinch",
                   help="what stops the fingers (default pinch: past the pinch at a 3 N grip in "
                        "simulation, at a fixed 4 uT rise of Bz on a rig; see `magsticker contact --help`)")
    p.add_argument("--lift", type=number(minimum=0.0), default=50.0, metavar="MM",
                   help="lift the hand this far straight up after the grasp, mm (0: stay; default 50)")
    p.add_argument("--baseline", action="store_true",
                   help=f"then re-open and grasp with the hand's own {BASELINE_FORCE:g} N force control, "
                        "for the width difference (with --rig: only with --lift 0)")
    p.add_argument("--json", metavar="FILE", help="write the result here (refused if it exists, unless --force)")
    p.add_argument("--force", action="store_true", help="replace an existing --json file")
    p.add_argument("--seed", type=SEED, default=1, help="simulated: the truth and noise seed")
    add_rig_options(p)
    p.set_defaults(func=cmd_grasp)


def _closing(detector: str, grip_force: float | None = None) -> Any:
    """The contact command's closing for ``detector`` (a `repro.fig3.Closing`: its grasp's
    configuration per object width, and the chip rate it was tuned at), the pinch stopping at
    ``grip_force`` N (None: the fixed Bz rise)."""
    from ..contact.minimum_contact import PLACEMENT_TOLERANCE
    from ..repro.fig3 import default_closing

    return default_closing(detector, PLACEMENT_TOLERANCE, grip_force=grip_force)


def cmd_grasp(args: argparse.Namespace) -> int:
    check_output_file(args.json, "--json", args.force)
    if args.rig:
        return cmd_grasp_live(args)
    refuse_live_options_without_rig(args)
    return cmd_grasp_sim(args)


def _row(r: Any, baseline: float | None) -> dict:
    """One object's entry of the contact JSON from a ``MinimumContactResult``, mm."""
    from ..units import MM

    w = r.width / MM
    return {"width_magnetic_mm": float(w),
            "width_baseline_mm": None if baseline is None else float(baseline / MM),
            "difference_mm": None if baseline is None else float(w - baseline / MM),
            "status": r.status, "stop": r.stop.name.lower(), "reason": r.reason,
            "contact_width_mm": float(r.contact_width / MM) if np.isfinite(r.contact_width) else None,
            "lifted": bool(r.lifted), "stale_samples": int(r.stale)}


def _print(name: str, row: dict) -> None:
    print(f"{name}: {row['status']} ({row['reason']}); fingers stopped at {row['width_magnetic_mm']:.2f} mm"
          + ("" if row["width_baseline_mm"] is None else
             f"; the {BASELINE_FORCE:g} N grasp at {row['width_baseline_mm']:.2f} mm, "
             f"{row['difference_mm']:+.2f} mm"))


def cmd_grasp_sim(args: argparse.Namespace) -> int:
    """One grasp pair in the simulated grasp world (the contact command's, one trial)."""
    from ..repro.fig3 import GRIP_FORCE, grasp_pair
    from ..sim.grasp_objects import get_object, placement_offset
    from ..units import MM

    obj = get_object(args.object)  # ConfigError names the catalogue
    if args.width is not None:
        raise ConfigError("--width goes with --rig: in simulation the catalogue gives the object's width")
    closing = _closing(args.detector, GRIP_FORCE)
    closing = replace(closing, grasp=replace(closing.grasp, lift_height=args.lift * MM))
    # the object stands where the contact command's first trial puts it (a real object is
    # never exactly centred, and a centred rigid one gives the symmetric closing no kink)
    offset = placement_offset(args.seed, 0)
    pair = grasp_pair(obj.name, args.seed, 0, closing, offset=offset)
    row = _row(pair.magnetic, pair.width_baseline if args.baseline else None)
    row.update(held=bool(pair.outcome_magnetic.held), crushed=bool(pair.outcome_magnetic.crushed))
    _print(obj.name, row)
    print(f"simulation truth: standing {offset / MM:+.2f} mm off the grasp centre; held {row['held']}, "
          f"crushed {row['crushed']}")
    if args.json:
        write_json(args.json, {"objects": {obj.name: row}, "trials": 1, "seed": args.seed,
                               "detector": args.detector})
    return 0


@dataclass(frozen=True)
class LiveGrasp:
    """A grasp on a rig, checked: the rig, the closing's configuration, the opening it
    starts from (m) and the plan's lines."""

    rig: Any
    config: Any
    start: float
    plan: list[str]


def _live_plan(args: argparse.Namespace) -> LiveGrasp:
    """The grasp on the rig, everything checked that can be without connecting
    (ConfigError otherwise)."""
    from ..repro.fig3 import GRIP_FORCE
    from ..spec.rig import load_rig
    from ..units import MM

    if args.width is None:
        raise ConfigError("--rig needs --width MM: the object's width with its sticker")
    if args.baseline and args.lift > 0:
        raise ConfigError("--baseline re-opens the hand after the grasp: with a lift it would drop the object; "
                          "pass --lift 0")
    rig = load_rig(args.rig)
    check_hand(rig)
    width = args.width * MM
    cfg = _closing(args.detector, GRIP_FORCE if rig.hand_stiffness is not None else None).for_width(width)
    if cfg.grip_force is not None and rig.hand_stiffness is not None:
        cfg = replace(cfg, grip_force=replace(cfg.grip_force, hand_stiffness=rig.hand_stiffness))
    start = cfg.start_width if cfg.start_width is not None else width + 0.012
    if start > 0.08:
        raise ConfigError(f"--width {args.width:g} mm: the closing would start at {start / MM:.1f} mm, wider "
                          "than the Franka Hand opens (80 mm)")
    rig.limits.check_grasp(BASELINE_FORCE)
    stop_at = max(width - 0.005, 0.0) if cfg.min_width is None else cfg.min_width
    plan = [f"rig {rig.name}: {rig.backend} at {rig.host}, sensor {rig.port}, Franka Hand",
            f"open the hand to {start / MM:.1f} mm, then close at {cfg.speed / MM:g} mm/s watching the "
            f"fingertip ({args.detector}), never past {stop_at / MM:.1f} mm; stop at minimum contact (no "
            f"sticker signal or no contact: the hand's own {BASELINE_FORCE:g} N grasp instead)"]
    if cfg.detector == "pinch" and cfg.grip_force is not None:
        plan.append(f"past the pinch close to a {cfg.grip_force.force:g} N grip, read from the sticker's "
                    f"compression with the rig's hand stiffness ({cfg.grip_force.hand_stiffness / 1e3:g} N/mm)")
    elif cfg.detector == "pinch":
        plan.append(f"past the pinch close until Bz has risen {cfg.grip_rise * 1e6:g} uT (a fixed rise: the rig "
                    "file gives no hand_stiffness_N_per_mm for a grip in newtons)")
    if args.lift > 0:
        plan.append(f"lift the hand {args.lift:g} mm straight up, at most {rig.limits.max_speed / MM:g} mm/s, "
                    "inside the rig's workspace (checked before the hand moves)")
    if args.baseline:
        plan.append(f"then re-open to {start / MM:.1f} mm and grasp at {BASELINE_FORCE:g} N (the comparison)")
    return LiveGrasp(rig, replace(cfg, lift_height=args.lift * MM), start, plan)


def cmd_grasp_live(args: argparse.Namespace) -> int:
    """The grasp on the rig's hand: the plan checked and shown before the first motion."""
    from ..contact.closing import settled_width
    from ..contact.minimum_contact import minimum_contact_grasp
    from ..robots.pose import Pose
    from ..units import MM

    g = _live_plan(args)
    if not confirm(g.plan, args.yes, args.dry_run):
        return 0
    rig, cfg = g.rig, g.config
    with connected_rig(rig) as (arm, mag), connected_hand(rig) as hand, stop_on_interrupt(arm, hand):
        if args.lift > 0:  # refused here, before the hand moves
            p = arm.pose()
            rig.limits.check_target(Pose(p.position + np.array([0.0, 0.0, cfg.lift_height]), p.rotation))
        r = minimum_contact_grasp(hand, mag, args.width * MM, cfg, arm=arm if args.lift > 0 else None)
        baseline = None
        if args.baseline:
            hand.move(g.start, speed=0.02)
            hand.grasp(args.width * MM, speed=0.02, force=BASELINE_FORCE, epsilon_inner=0.05, epsilon_outer=0.05)
            baseline = settled_width(hand, mag)
    row = _row(r, baseline)
    _print(args.object, row)
    if args.json:
        write_json(args.json, {"rig": rig.name, "objects": {args.object: row}, "trials": 1,
                               "detector": args.detector})
    return 0
