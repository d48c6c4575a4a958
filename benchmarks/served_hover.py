"""Where the served fingertip calibration's arm time goes: ``calibrate fingertip --rig``
against ``sim serve`` (franky-sim's FR3 in real time), every move of `FrankyArm` logged.

Run: ``python -m benchmarks.served_hover [--time S] [--dynamics F] [--hover-only N
[--full-circle]] [--out DIR]``. Per synchronous move: what it was (a localization move, the
move to a hover point, a turn about the chip), its distance (mm) and turn (deg), the
commanded speed, the wall and robot time until franky's motion ended and of the settle
check, how far the arm stopped from the target, and the joints; per hover pose, the arm
time from one pose's end to the next. Also the calibration's result and the served rig's
truth of the chip's offset. On a loaded machine franky-sim runs slower than real time: the
robot time is then the arm's figure. Prints a summary by kind (``--hover-only``: each move
as it ends); ``--out DIR`` writes ``served_hover.json`` there.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from .runs import add_force_arg, occupied, refuse, write_result


def _instrumented(log: list[dict], label: list[str], verbose: bool = False):
    """Patch `FrankyArm.move` to log each move; undo with the returned function."""
    from magsticker.robots import franky_arm

    cls = franky_arm.FrankyArm
    move, settle = cls.move, cls.settle  # the settle check, timed apart from the motion

    def robot_time(self) -> float:
        return float(self._robot.state.time.to_sec())

    def logged_move(self, motion, asynchronous=False):
        cur = self.pose()
        t0, r0 = time.monotonic(), robot_time(self)
        move(self, motion, asynchronous=True)
        entry = {"kind": label[0], "distance_mm": float(np.linalg.norm(motion.target.position - cur.position) * 1e3),
                 "turn_deg": float(np.degrees(cur.angle_to(motion.target))), "speed_mm_s": motion.speed * 1e3,
                 "t": t0}
        log.append(entry)
        if not asynchronous:
            self.wait()
            t1, r1 = time.monotonic(), robot_time(self)
            settled = settle(self)
            end = self.pose()
            entry.update(motion_s=t1 - t0, settle_s=time.monotonic() - t1, settled=bool(settled),
                         robot_motion_s=r1 - r0, robot_settle_s=robot_time(self) - r1,
                         miss_mm=float(np.linalg.norm(end.position - motion.target.position) * 1e3),
                         miss_deg=float(np.degrees(end.angle_to(motion.target))),
                         q=[float(x) for x in self._robot.state.q])
            if verbose:
                print(f"{entry['kind']:12s} {entry['distance_mm']:6.2f} mm {entry['turn_deg']:5.2f} deg "
                      f"{entry['speed_mm_s']:5.1f} mm/s: motion {entry['motion_s']:.2f} s (robot "
                      f"{entry['robot_motion_s']:.2f}), settle {entry['settle_s']:.2f} s (robot "
                      f"{entry['robot_settle_s']:.2f}){'' if settled else ' NOT settled'}; misses by "
                      f"{entry['miss_mm']:.3f} mm {entry['miss_deg']:.2f} deg; q {np.round(entry['q'], 2).tolist()}",
                      flush=True)

    cls.move = logged_move

    def undo() -> None:
        cls.move = move

    return undo


def _labelled(label: list[str]):
    """Patch the hover's helpers so each move knows what it is; undo with the returned function."""
    from magsticker.calibrate.fingertip import hover

    turn_about, move_in_steps = hover.turn_about, hover.move_in_steps

    def labelling(fn, kind: str):
        def call(*a, **k):
            label[0] = kind
            try:
                return fn(*a, **k)
            finally:
                label[0] = "other"
        return call

    hover.turn_about, hover.move_in_steps = labelling(turn_about, "turn"), labelling(move_in_steps, "hover point")

    def undo() -> None:
        hover.turn_about, hover.move_in_steps = turn_about, move_in_steps

    return undo


def measure(time_budget: float = 1500.0, dynamics: float = 0.05, scene_name: str = "paper-disc") -> dict:
    from magsticker.calibrate.fingertip.calibration import FingertipCalibration
    from magsticker.cli import main
    from magsticker.cli.sim import write_served_rig
    from magsticker.sim.fingertip_truth import true_fingertip
    from magsticker.sim.live.serve import start_serve
    from magsticker.spec.scene import load_scene

    scene = load_scene(scene_name)
    log: list[dict] = []
    label = ["localization"]
    poses: list[float] = []
    with tempfile.TemporaryDirectory() as tmp, start_serve(scene) as srv:
        rig, out = Path(tmp) / "served.toml", Path(tmp) / "cal.toml"
        write_served_rig(rig, scene, srv.host, srv.port, dynamics=dynamics)
        face = scene.sticker().center * 1e3
        undo = [_instrumented(log, label), _labelled(label)]
        from magsticker.cli import calibrate as cli_calibrate

        progress = cli_calibrate.progress

        def timed_progress(what):
            prog, cb = progress(what)

            def cb2(done, total):
                poses.append(time.monotonic())
                cb(done, total)
            return prog, cb2

        cli_calibrate.progress = timed_progress
        try:
            t0 = time.monotonic()
            code = main(["calibrate", "fingertip", scene_name, "--rig", str(rig), "--out", str(out), "--yes",
                         "--near", ",".join(f"{x:.1f}" for x in face), "--time", f"{time_budget:g}"])
            wall = time.monotonic() - t0
        finally:
            cli_calibrate.progress = progress
            for u in undo:
                u()
        cal = FingertipCalibration.load(out) if out.exists() else None  # refused: the command said why
        truth_offset, _ = true_fingertip(srv.world.truth)
        srv.check()
    r = {"scene": scene_name, "dynamics": dynamics, "time_budget_s": time_budget, "exit": code, "wall_s": wall,
         "motion_s": wall if cal is None else cal.motion_time, "poses": len(poses), "pose_s": np.diff(poses).tolist(),
         "truth_offset_mm": (truth_offset * 1e3).tolist(), "moves": log}
    if cal is not None:
        r.update(offset_mm=(cal.offset * 1e3).tolist(), offset_sd_mm=(cal.offset_sd * 1e3).tolist())
    return r


def measure_hover(poses: int = 40, dynamics: float = 0.05, scene_name: str = "paper-disc",
                  verbose: bool = True, full_circle: bool = False) -> dict:
    """The hover alone (no localization, no fit): `hover.record` of the plan the rig command
    would choose at the scene's nominal sticker, its first ``poses`` poses, on a served rig;
    ``full_circle``: the tilt's direction going round the full circle (the earlier plan)."""
    from dataclasses import replace

    from magsticker.calibrate.fingertip import hover
    from magsticker.calibrate.fingertip.plan import RIG_AZIMUTH_SPAN, RIG_YAW_SPAN, plan_hover
    from magsticker.robots.franky_arm import FrankyArm
    from magsticker.sensors.geometry import FingertipGeometry
    from magsticker.sensors.serial import SerialMagnetometer
    from magsticker.sim.fast_world import scene_limits
    from magsticker.sim.live.serve import start_serve
    from magsticker.spec.scene import load_scene

    scene = load_scene(scene_name)
    sticker = scene.sticker()
    depth = FingertipGeometry().depth
    log: list[dict] = []
    label = ["other"]
    stamps: list[float] = []
    undo = [_instrumented(log, label, verbose), _labelled(label)]
    try:
        with start_serve(scene) as srv, SerialMagnetometer(srv.port) as mag, \
                FrankyArm(srv.host, limits=scene_limits(scene), relative_dynamics=dynamics) as arm:
            mag.read(timeout=2.0)
            plan = plan_hover(sticker, sticker.center, depth, np.full(3, 0.1e-6), 1e4, yaw_span_deg=RIG_YAW_SPAN,
                              azimuth_span_deg=None if full_circle else RIG_AZIMUTH_SPAN)
            plan = replace(plan, legs=[plan.legs[0][:poses]])
            t0 = arm.now()
            hover.record(arm, mag, sticker, plan, depth, progress=lambda done, total: stamps.append(arm.now()))
            motion = arm.now() - t0
            srv.check()
    finally:
        for u in undo:
            u()
    return {"scene": scene_name, "dynamics": dynamics, "full_circle": full_circle, "motion_s": motion,
            "wall_s": motion, "poses": len(stamps),
            "pose_s": np.diff(stamps).tolist(), "moves": log}


def summary(r: dict) -> str:
    lines = [f"{r['scene']}, dynamics {r['dynamics']:g}: {r['motion_s']:.1f} s of arm time "
             f"({r['wall_s']:.1f} s wall), {r['poses']} poses"]
    gaps = np.array(r["pose_s"])
    if gaps.size:
        lines.append(f"  pose to pose: median {np.median(gaps):.2f} s, p90 {np.percentile(gaps, 90):.2f} s, "
                     f"max {gaps.max():.2f} s")
    moves = [m for m in r["moves"] if "motion_s" in m]
    lines.append("  kind          n   distance mm (med/max)  turn deg (med/max)  motion s (med/p90/max)  "
                 "settle s (med/max)  total s  robot s  missed by > 0.1 mm")
    for kind in dict.fromkeys(m["kind"] for m in moves):
        ms = [m for m in moves if m["kind"] == kind]
        d, a = np.array([m["distance_mm"] for m in ms]), np.array([m["turn_deg"] for m in ms])
        t, s = np.array([m["motion_s"] for m in ms]), np.array([m["settle_s"] for m in ms])
        lines.append(f"  {kind:12s} {len(ms):3d}   {np.median(d):6.2f} / {d.max():6.2f}        "
                     f"{np.median(a):5.2f} / {a.max():5.2f}       {np.median(t):.2f} / {np.percentile(t, 90):.2f} / "
                     f"{t.max():.2f}      {np.median(s):.2f} / {s.max():.2f}       {t.sum() + s.sum():.1f}    "
                     f"{sum(m['robot_motion_s'] + m['robot_settle_s'] for m in ms):.1f}     "
                     f"{sum(m['miss_mm'] > 0.1 for m in ms)}")
    if "offset_mm" not in r:
        return "\n".join(lines)
    err = np.array(r["offset_mm"]) - np.array(r["truth_offset_mm"])
    lines.append(f"  offset sd {np.round(r['offset_sd_mm'], 3).tolist()} mm; offset - truth "
                 f"{np.round(err, 3).tolist()} mm")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time", type=float, default=1500.0, help="the calibration's --time, s")
    ap.add_argument("--dynamics", type=float, default=0.05, help="the rig's [robot] dynamics")
    ap.add_argument("--scene", default="paper-disc")
    ap.add_argument("--hover-only", type=int, metavar="N", default=None,
                    help="only the hover's first N poses (no localization, no fit), each move printed")
    ap.add_argument("--full-circle", action="store_true",
                    help="with --hover-only: the tilt's direction going round the full circle (the earlier plan)")
    ap.add_argument("--out", metavar="DIR", help="write served_hover.json here")
    add_force_arg(ap)
    args = ap.parse_args(argv)
    if bad := occupied("served_hover", args.out, ["served_hover.json"], args.force):
        return refuse(bad)
    if args.hover_only:
        r = measure_hover(args.hover_only, args.dynamics, args.scene, full_circle=args.full_circle)
    else:
        r = measure(args.time, args.dynamics, args.scene)
    print(summary(r))
    if args.out:
        write_result(Path(args.out), "served_hover", r)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
