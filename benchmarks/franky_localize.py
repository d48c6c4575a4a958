"""Localization through the real interfaces: `FrankyArm` on franky-sim (libfranka protocol)
and `SerialMagnetometer` on the virtual sensor's pty (real firmware over the emulator).

For each trial the arm starts at a start pose of the scene (``sim.starts.start_offsets``),
a method localizes the first sticker, and the error is taken against the truth in the arm's
frame, as ``magsticker localize`` does in the fast world. Also measured, from the
simulation's side: the pose-to-sample pairing error, i.e. the pad pose the host pairs with
each sample (the arm's pose trace at the sample's timestamp, shifted by the method's
believed latency) against the pad pose the chip really measured at (logged by the
live world for that frame's conversion), in mm and in ms.

Run: ``python -m benchmarks.franky_localize [--trials N] [--method gauss-2d]``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from magsticker.localize import methods
from magsticker.robots.pose import Pose, facing_rotation
from magsticker.sim.fast_world import scene_limits
from magsticker.sim.starts import start_offsets
from magsticker.spec.scene import Scene, load_scene
from magsticker.spec.sticker import user_view

from .runs import add_force_arg, refuse


class PairingProbe:
    """Wraps a connected magnetometer; keeps every sample a method reads, for pairing."""

    def __init__(self, mag):
        self.mag, self.samples = mag, []
        self.rate_hz = mag.rate_hz

    def __getattr__(self, name):
        return getattr(self.mag, name)

    def read(self, timeout: float = 1.0):
        s = self.mag.read(timeout)
        self.samples.append(s)
        return s

    def read_available(self):
        out = self.mag.read_available()
        self.samples.extend(out)
        return out

    def clear(self) -> None:
        self.read_available()


def pairing_errors(samples, arm, world, latency: float = 0.0, min_speed: float = 2e-3) -> dict:
    """Pairing error of ``samples`` (taken while the arm moved at >= ``min_speed`` m/s).

    Returns arrays: ``position_mm`` (host-paired pad position minus the true measurement
    pose), ``time_ms`` (the same along the motion, divided by the speed), and
    ``stamp_ms`` (sample timestamp minus the chip's true measurement time).
    """
    pos_err, time_err, stamp = [], [], []
    if not samples:
        return {"position_mm": np.zeros(0), "time_ms": np.zeros(0), "stamp_ms": np.zeros(0), "n": 0}
    t = np.array([s.t for s in samples])
    tm = np.array([s.t_measured for s in samples])
    t_pair = np.where(np.isfinite(tm), tm, t - latency)  # as scan.scan_from_samples pairs
    trace = arm.pose_trace(t.min() - 1.0, t.max())
    for s, paired in zip(samples, trace.position_at(t_pair)):
        ev = world.evaluation(s.seq)
        if ev is None:
            continue
        stamp.append((s.t - ev.t) * 1e3)
        v = (trace.position_at([ev.t + 0.005])[0] - trace.position_at([ev.t - 0.005])[0]) / 0.01
        speed = float(np.linalg.norm(v))
        if speed < min_speed:
            continue
        d = paired - ev.pad_position
        pos_err.append(np.linalg.norm(d) * 1e3)
        time_err.append(float(d @ v) / speed**2 * 1e3)
    return {"position_mm": np.array(pos_err), "time_ms": np.array(time_err),
            "stamp_ms": np.array(stamp), "n": len(pos_err)}


def _stats(x) -> dict:
    x = np.asarray(x, float)
    if x.size == 0:
        return {"n": 0}
    return {"n": int(x.size), "median": float(np.median(x)), "p99": float(np.percentile(x, 99)),
            "mean_abs": float(np.mean(np.abs(x))), "max_abs": float(np.max(np.abs(x)))}


def run_trial(srv, arm, mag, scene: Scene, method, offset) -> dict:
    """One localization from ``offset`` (u, v, n) m off the first sticker's nominal face."""
    from magsticker.robots.base import LinearMotion

    spec = scene.sticker()
    start = Pose(spec.center + spec.frame @ offset, facing_rotation(spec.normal))
    here = arm.pose()
    if np.linalg.norm(here.position - start.position) > 1e-4:
        arm.move(LinearMotion(start, 0.02))
    probe = PairingProbe(mag)
    t0 = time.monotonic()
    loc = method.localize(arm, probe, user_view(spec))
    t1 = time.monotonic()
    truth, _ = srv.world.truth.sticker_truth_in_arm_frame(spec.name)
    detail = {"start_offset_mm": (np.asarray(offset) * 1e3).tolist(), "status": loc.status,
              "reason": loc.reason, "duration_s": t1 - t0,
              "pairing": pairing_errors(probe.samples, arm, srv.world, method.latency)}
    if loc.ok:
        d = spec.frame.T @ (loc.center - truth)
        detail["error_mm"] = {a: abs(float(d[i])) * 1e3 for i, a in enumerate("uvn") if a in loc.axes}
        detail["error_mm"]["overall"] = float(np.sqrt(sum(detail["error_mm"][a] ** 2 for a in loc.axes)))
        # where the pad came to rest, in the face plane, once franky-sim's controller caught up
        # (a method that ends over its estimate, as the paper's do, ends over the sticker)
        time.sleep(0.5)
        ds = spec.frame.T @ (arm.pose().position - truth)
        detail["final_pad_lateral_mm"] = float(np.hypot(ds[0], ds[1]) * 1e3)
    return detail


def run(scene_name: str = "paper-disc", method_name: str = "gauss-2d", trials: int = 3,
        seed: int = 1, engine: str = "firmware", mode: str | None = None) -> dict:
    """``trials`` localizations through franky-sim and the pty; a summary dict."""
    from magsticker.robots.franky_arm import FrankyArm
    from magsticker.sensors.serial import SerialMagnetometer
    from magsticker.sim.live.serve import start_serve

    scene = load_scene(scene_name)
    offsets = start_offsets(scene, trials, seed, mode)
    spec = scene.sticker()
    first = Pose(spec.center + spec.frame @ offsets[0], facing_rotation(spec.normal))
    details = []
    with start_serve(scene, engine=engine, start=first) as srv, \
            FrankyArm(srv.host, limits=scene_limits(scene)) as arm, \
            SerialMagnetometer(srv.port) as mag:
        for off in offsets:
            details.append(run_trial(srv, arm, mag, scene, methods.make(method_name), off))
            srv.check()
        stats = mag.stats.as_dict()
    ok = [d for d in details if d["status"] == "ok"]
    pair = {k: np.concatenate([d["pairing"][k] for d in details]) for k in ("position_mm", "time_ms", "stamp_ms")}
    return {
        "scene": scene.name, "method": method_name, "engine": engine, "trials": trials, "seed": seed,
        "ok": len(ok),
        "error_mm": _stats([d["error_mm"]["overall"] for d in ok]),
        "final_pad_lateral_mm": _stats([d["final_pad_lateral_mm"] for d in ok]),
        "duration_s": _stats([d["duration_s"] for d in details]),
        "pairing": {k: _stats(v) for k, v in pair.items()},
        "sensor_stats": stats,
        "trials_detail": [{k: v for k, v in d.items() if k != "pairing"} for d in details],
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="paper-disc")
    p.add_argument("--method", default="gauss-2d")
    p.add_argument("--trials", type=int, default=3)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--engine", default="firmware", choices=("firmware", "model"))
    p.add_argument("--start", choices=("constant", "random"), default=None)
    p.add_argument("--json", default=None)
    add_force_arg(p)
    a = p.parse_args(argv)
    if a.json and Path(a.json).exists() and not a.force:
        return refuse(f"franky_localize: --json {a.json} exists; pass --force to replace it")
    r = run(a.scene, a.method, a.trials, a.seed, a.engine, a.start)
    print(summary(r))
    if a.json:
        with open(a.json, "w") as f:
            f.write(json.dumps(r, indent=2))
        print(f"wrote {a.json}")
    return 0


def summary(r: dict) -> str:
    """The run in a few lines a person reads (the JSON has every trial)."""
    e, p = r["error_mm"], r["pairing"]
    lines = [f"{r['method']} on {r['scene']} through franky-sim and the {r['engine']} sensor: "
             f"{r['ok']} of {r['trials']} ok"]
    if e.get("n"):
        lines.append(f"  overall error: median {e['median']:.3f} mm, max {e['max_abs']:.3f} mm")
    for key, label in (("position_mm", "mm"), ("time_ms", "ms")):
        q = p[key]
        if q.get("n"):
            lines.append(f"  pairing error ({label}): median {q['median']:+.3f}, p99 {q['p99']:+.3f}, "
                         f"max |{q['max_abs']:.3f}| over {q['n']} samples")
    d = r["duration_s"]
    lines.append(f"  localization time: median {d['median']:.1f} s; sensor {r['sensor_stats']}")
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
