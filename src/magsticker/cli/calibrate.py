"""``magsticker calibrate fingertip SCENE`` (where the chip really sits in the fingertip)
and ``magsticker calibrate-force`` (a force calibration on the simulated force stand)."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from .console import COUNT, SEED, check_output_file, number, progress, whole
from .live import LivePlan, add_live_options, on_rig, plan_live, refuse_live_options_without_rig
from .view_options import add_view_options, check_view_options, viewed

#: arm time the calibration may take on a rig unless --time, s: a served or real arm's
#: hover pose takes about 1 s (the kinematic arm's 0.4 s), so the whole plan fits
LIVE_TIME_BUDGET = 300.0


def register(sub: argparse._SubParsersAction) -> None:
    cal = sub.add_parser("calibrate", help="calibrations a user does once (fingertip)")
    csub = cal.add_subparsers(dest="calibrate_command", required=True)
    ft = csub.add_parser("fingertip", help="measure the chip's offset and tilt in the fingertip")
    ft.add_argument("scene", help="scene file or shipped scene (simulated); with --rig, the sticker's description")
    ft.add_argument("--out", metavar="FILE", required=True, help="calibration file to write")
    ft.add_argument("--force", action="store_true", help="replace an existing calibration file")
    ft.add_argument("--seed", type=SEED, default=0, help="trial seed of the simulated run")
    ft.add_argument("--time", type=number(above=0.0), default=None, metavar="S",
                    help="arm time the calibration may take, s (default 58: the 60 s target; over a ring, "
                         "110 lets the hover's 200 poses finish, about 79 s, and takes the approach "
                         f"axis' sd from 0.024 to 0.017 mm; with --rig {LIVE_TIME_BUDGET:g}: a real arm's "
                         "pose takes about 1 s)")
    ft.add_argument("--hover-settings", choices=("quiet", "streamed"), default="quiet",
                    help="chip settings of the still hover: the quietest its rate allows, switched "
                         "back afterwards (default), or as it streams")
    add_live_options(ft)
    add_view_options(ft)
    ft.set_defaults(func=cmd_fingertip)

    cf = sub.add_parser("calibrate-force", help="force calibration on the simulated force stand")
    cf.add_argument("--scene", default="paper-disc")
    cf.add_argument("--sticker", default=None, help="sticker name (default: the scene's first)")
    cf.add_argument("--out", metavar="FILE", default=None, help="calibration file to write (required unless --check)")
    cf.add_argument("--force", action="store_true", help="replace an existing calibration file")
    cf.add_argument("--speeds", type=number(above=0.0), nargs="+", default=[25.0, 100.0], metavar="MM_PER_MIN",
                    help="crosshead speeds for fitting, mm/min")
    cf.add_argument("--held-out", type=number(above=0.0), nargs="+", default=[50.0, 75.0], metavar="MM_PER_MIN",
                    help="speeds for the held-out evaluation only, mm/min")
    cf.add_argument("--cycles", type=COUNT, default=3, help="cycles per calibration speed")
    cf.add_argument("--held-out-cycles", type=COUNT, default=2)
    cf.add_argument("--thickness-mm", type=number(above=0.0), default=None, help="replace the sticker's thickness, mm")
    cf.add_argument("--oversampling", type=whole(0), default=None, help="replace the chip's OSR")
    cf.add_argument("--digital-filter", type=whole(0), default=None, help="replace the chip's DIG_FILT")
    cf.add_argument("--rate-hz", type=number(above=0.0), default=None, help="replace the chip's rate, Hz")
    cf.add_argument("--check", metavar="FILE", help="only load and describe a calibration file")
    cf.set_defaults(func=cmd_calibrate_force)


def cmd_fingertip(args: argparse.Namespace) -> int:
    from ..calibrate.fingertip import calibrate_fingertip
    from ..sim.fast_world import FastWorld
    from ..sim.fingertip_truth import true_fingertip
    from ..spec.scene import load_scene
    from ..spec.sticker import user_view
    from ..units import DEG, MM

    check_output_file(args.out, "--out", args.force)
    check_view_options(args)
    budget = {} if args.time is None else {"time_budget": args.time}
    hover = None if args.hover_settings == "streamed" else "quiet"
    if args.rig:
        return _fingertip_live(args, hover)
    refuse_live_options_without_rig(args)
    scene = load_scene(args.scene)
    world = FastWorld(scene, trial_seed=args.seed)
    spec = scene.sticker()
    world.arm.move_to(spec.center + spec.normal * 0.01)
    prog, cb = progress("fingertip calibration")
    with viewed(args, "calibrate fingertip", world.arm, world.magnetometer, user_view(spec),
                world.sticker_truth_in_arm_frame(spec.name)) as (arm, mag, view), prog:
        cal = calibrate_fingertip(arm, mag, user_view(spec), progress=cb, hover_settings=hover, **budget)
        _view_fingertip(view, cal)
    _print_fingertip(cal)
    off, tilt = true_fingertip(world)
    print(f"simulation truth: offset {np.round(off / MM, 3).tolist()} mm, tilt {np.round(tilt / DEG, 2).tolist()} deg")
    p = cal.save(args.out, force=args.force)
    print(f"wrote {p}")
    return 0


def _fingertip_live(args: argparse.Namespace, hover: str | None) -> int:
    """``calibrate fingertip --rig``: the whole hover checked against the rig's limits and
    printed before the first motion, then the calibration on the rig."""
    from ..calibrate.fingertip import calibrate_fingertip
    from ..calibrate.fingertip.plan import HOVER_TILTS, RIG_AZIMUTH_SPAN, RIG_YAW_SPAN
    from ..spec.sticker import user_view

    budget = LIVE_TIME_BUDGET if args.time is None else args.time
    checked: dict[str, tuple[float, ...]] = {}

    def check(plan: LivePlan) -> list[str]:
        checked["tilts"] = tilts = check_hover(plan)
        clipped = "" if max(tilts) >= max(HOVER_TILTS) else (f" (clipped to the rig's max_rotation "
                                                 f"{np.degrees(plan.rig.limits.max_rotation):g} deg)")
        return [f"then a localization, and up to 200 still poses of the pad tilted {max(tilts):g} deg{clipped}, "
                f"the wrist swinging at most {RIG_YAW_SPAN / 2:g} deg either way, the tilt's direction at most "
                f"{RIG_AZIMUTH_SPAN / 2:g} deg either way from toward the arm's base, about 6 mm off the face, in at "
                f"most {budget:g} s: keep 3 cm round the sticker clear"]

    plan = plan_live(args, [], check)
    if plan is None:
        return 0
    prog, cb = progress("fingertip calibration")
    sticker = user_view(plan.sticker)
    with on_rig(plan) as (arm, mag), viewed(args, "calibrate fingertip", arm, mag, sticker) as (arm, mag, view), \
            prog:
        cal = calibrate_fingertip(arm, mag, sticker, progress=cb, hover_settings=hover, time_budget=budget,
                                  tilts_deg=checked["tilts"], yaw_span_deg=RIG_YAW_SPAN,
                                  azimuth_span_deg=RIG_AZIMUTH_SPAN)
        _view_fingertip(view, cal)
    _print_fingertip(cal)
    print(f"wrote {cal.save(args.out, force=args.force)}")
    return 0


def check_hover(plan: LivePlan) -> tuple[float, ...]:
    """The hover's tilts (deg) on the plan's rig, every move of every hover it may choose
    checked against the rig's limits (at ``--near``); UnsafeMotionError names the first
    move refused, ConfigError a rig that leaves the hover no tilt."""
    from ..calibrate.fingertip.hover import TURN_STEP, planned_moves
    from ..calibrate.fingertip.plan import RIG_AZIMUTH_SPAN, RIG_YAW_SPAN, hover_envelope, tilts_within
    from ..robots.safety import check_plan
    from ..sensors.geometry import FingertipGeometry

    lim = plan.rig.limits
    try:
        tilts = tilts_within(lim.max_rotation)
    except ConfigError as e:
        raise ConfigError(f"{plan.rig.source}: [limits] {e}") from None
    depth = (plan.geometry() or FingertipGeometry()).depth
    for hover in hover_envelope(plan.sticker, plan.near, depth, tilts, yaw_span_deg=RIG_YAW_SPAN,
                                azimuth_span_deg=RIG_AZIMUTH_SPAN):
        moves = planned_moves(plan.sticker, hover, depth, plan.start, min(TURN_STEP, 0.95 * lim.max_rotation))
        check_plan(lim, plan.start, moves, f"the fingertip hover ({np.degrees(hover.tilt):g} deg tilt, "
                   f"{hover.laterals[0]:g} half-sizes off the axis)")
    return tilts


def _view_fingertip(view, cal) -> None:
    """The calibration's outcome as a line of the view's log (if there is a view)."""
    from ..units import MM

    if view is not None:
        view.log_phase(f"fingertip calibration: chip offset {np.round(cal.offset / MM, 3).tolist()} mm "
                       f"(sd {np.round(cal.offset_sd / MM, 3).tolist()})")


def _print_fingertip(cal) -> None:
    from ..units import DEG, MM

    print(f"chip offset in the pad frame: {np.round(cal.offset / MM, 3).tolist()} mm "
          f"(sd {np.round(cal.offset_sd / MM, 3).tolist()})")
    print(f"chip tilt (rotation vector): {np.round(cal.tilt / DEG, 2).tolist()} deg "
          f"(sd {np.round(cal.tilt_sd / DEG, 2).tolist()})")
    print(f"residual {cal.residual_rms * 1e6:.2f} uT RMS; {cal.motion_time:.1f} s of arm motion; "
          f"hover at {cal.hover_settings}")


def _describe(cal) -> str:
    lines = [f"calibration for sticker {cal.meta.get('sticker')!r} ({cal.meta.get('sensor_settings', '?')})",
             f"  signal range {cal.signal_range[0] * 1e6:.2f} .. {cal.signal_range[1] * 1e6:.2f} uT, "
             f"force range {cal.force_range[0]:.1f} .. {cal.force_range[1]:.1f} N; motion curves "
             f"{'present' if cal.motion is not None else 'absent (signal-only file)'}",
             "  branch      signal uT -> force N (knots)                       fit residual N"]
    for name in ("loading", "unloading"):
        b = getattr(cal, name)
        knots = ", ".join(f"{s * 1e6:.1f}:{f:.1f}" for s, f in zip(b.signal[::3], b.force[::3]))
        lines.append(f"  {name:10s}  {knots:50s} {b.residual_sd:.2f}")
    return "\n".join(lines)


def cmd_calibrate_force(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from ..contact.force import ForceCalibration
    from ..contact.force_calibration import calibrate
    from ..sim.force_stand import ForceStand
    from ..spec.scene import load_scene
    from ..units import MM, MM_PER_MIN

    if args.check:
        print(_describe(ForceCalibration.load(args.check)))
        return 0
    if args.out is None:
        raise ConfigError("--out FILE is required (or --check FILE to describe a calibration)")
    check_output_file(args.out, "--out", args.force)
    scene = load_scene(args.scene)
    settings = scene.sensor.settings
    changes = {k: v for k, v in (("oversampling", args.oversampling), ("digital_filter", args.digital_filter),
                                 ("rate_hz", args.rate_hz)) if v is not None}
    if changes:
        settings = replace(settings, **changes)  # validated: forbidden settings are refused
    thickness = None if args.thickness_mm is None else args.thickness_mm * MM
    stand = ForceStand(scene, sticker=args.sticker, thickness=thickness, settings=settings)
    prog, cb = progress("force-stand cycles")
    with prog:
        rep = calibrate(stand, speeds=[v * MM_PER_MIN for v in args.speeds],
                        held_out=[v * MM_PER_MIN for v in args.held_out], cycles=args.cycles,
                        held_out_cycles=args.held_out_cycles, progress=cb)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    rep.calibration.save(out)
    ev = rep.evaluation
    print(_describe(rep.calibration))
    print(f"wrote {out}")
    print(f"held-out cycles at {ev['held_out_speeds_mm_min']} mm/min ({ev['held_out_cycles']} each), "
          f"Z noise {ev['noise_z_uT']:.2f} uT (with quantization), RMS force error over 0-20 N:")
    print("  smoothing   overall N   loading N   unloading N   bias N")
    for k, e in ev["by_smoothing"].items():
        print(f"  {float(k):9g}   {e['rms_N']:9.2f}   {e['loading_rms_N']:9.2f}   "
              f"{e['unloading_rms_N']:11.2f}   {e['bias_N']:+6.2f}")
    best = ev["best"]
    print(f"signal only (ForceEstimator): held-out RMS force error {best['rms_N']:.2f} N "
          f"(smoothing {ev['best_smoothing']:g})")
    fu = ev["fused"]
    print(f"fused with the crosshead position (FusedForceEstimator, contact found from the signal, "
          f"blend {ev['transition_mm']:g} mm): overall {fu['rms_N']:.2f} N, loading {fu['loading_rms_N']:.2f} N, "
          f"unloading {fu['unloading_rms_N']:.2f} N, bias {fu['bias_N']:+.2f} N; contact position error "
          f"{', '.join(f'{v * 1e3:+.0f}' for v in fu['contact_position_error_mm'])} um")
    ff = ev["fused_ambient_fitted"]
    print(f"  the same with the ambient fitted too (prior 5 uT off, sd 10 uT; no baseline): overall "
          f"{ff['rms_N']:.2f} N, loading {ff['loading_rms_N']:.2f} N, unloading {ff['unloading_rms_N']:.2f} N")
    figure = min(best["rms_N"], fu["rms_N"])
    verdict = "met" if figure <= 0.5 else "NOT met"
    print(f"held-out RMS force error {figure:.2f} N; target 0.5 N {verdict}; ReSkin 0.07-0.38 N")
    return 0
