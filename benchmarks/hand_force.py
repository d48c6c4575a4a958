"""Grip force in the hand: the fused estimate against the true grip, over rigs.

``python -m benchmarks.hand_force --rigs N [--rig-seed S] [--jobs J] --out DIR``

Per rig (seeds S to S + N - 1; report on S >= 1000, tune below) and per rigid object (key,
glass bottle), one unit on the shared executor: calibrate the rig's own sticker on the
simulated force stand (as ``magsticker calibrate-force`` does), grasp the object as Figure 3's
newton stop does (the pinch closing, 3 N, placed off the grasp centre as the population
draws it), then squeeze on at ``--speed-mm-s`` up to ``--peak-n`` true grip, open back to
where the grasp stopped and hold ``--hold-s``. Every sample from the grasp's pinch on is
scored, estimate against the true grip (where it is in (0, 20] N): RMS per grasp, then
median / p90 / worst rig; also the squeeze alone, the mean error over the final hold, and
the signal-only ``ForceEstimator`` on the same samples. Writes ``DIR/hand_force.rows.jsonl``
(as rows land), ``DIR/hand_force.json`` and ``DIR/summary.md``.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from magsticker.contact.force import ForceCalibration, ForceEstimator
from magsticker.contact.force_calibration import FORCE_RANGE, calibrate
from magsticker.contact.hand_force import PRIOR_SAMPLES, HandForceEstimator, Hardware
from magsticker.contact.minimum_contact import minimum_contact_grasp
from magsticker.executor import run_units
from magsticker.repro import fig3
from magsticker.sim.force_stand import ForceStand
from magsticker.sim.grasp_world import PLACEMENT_HALF_WIDTH, GraspWorld, grasp_scene, placement_offset
from magsticker.sim.gripper import interp_history
from magsticker.units import MM

from .runs import add_force_arg, occupied, refuse

RIGID = ("key", "glass_bottle")
TARGET_RMS = 0.5  #: N, RMS over 0-20 N in the hand, on the 90th-percentile rig
SIGNAL_SMOOTHING = 8  #: samples, the signal-only estimator's (the stand's usual best)


@dataclass(frozen=True)
class Unit:
    """One rig's grasp of one object; speeds m/s of width, forces N, times s."""

    rig: int
    object: str
    trial: int = 0
    peak: float = 20.0
    speed: float = 0.2e-3
    hold: float = 1.0
    traces: str | None = None  #: a folder to keep each grasp's samples and calibration in


@dataclass
class Row:
    """One grasp's scores (N); NaN where the grasp found no pinch (``status``)."""

    rig: int
    object: str
    trial: int
    offset_mm: float
    status: str
    rms_N: float
    rms_squeeze_N: float
    rms_signal_only_N: float
    bias_N: float
    hold_error_N: float
    hold_true_N: float
    peak_true_N: float
    samples: int
    stand_fused_rms_N: float
    wall_s: float
    #: share of the scored samples the estimator flagged out of range (contact at its search's edge)
    flagged: float = float("nan")


def _rms(x) -> float:
    x = np.asarray(x, float)
    return float(np.sqrt(np.mean(x**2))) if len(x) else float("nan")


def _follow(w: GraspWorld, goal: float, speed: float, out: list) -> None:
    """Move the fingers to ``goal`` m at ``speed`` m/s, reading (width, Bz, t) sample by sample."""
    g, mag = w.gripper, w.magnetometer
    g.move_async(goal, speed=speed)
    while g.moving:
        s = mag.read()
        out.append((g.width(), float(s.field[2]), s.t))


def run_unit(u: Unit) -> Row:
    """Calibrate, grasp, squeeze and score one unit (in the worker: only the row travels)."""
    t0 = time.time()
    closing = fig3.default_closing("pinch", PLACEMENT_HALF_WIDTH, grip_force=fig3.GRIP_FORCE)
    offset = placement_offset(u.rig, u.trial, PLACEMENT_HALF_WIDTH)
    w = GraspWorld(u.object, seed=u.rig, trial_seed=u.trial, rate_hz=closing.rate_hz, offset=offset)
    stand = ForceStand(grasp_scene(w.object, seed=u.rig, rate_hz=closing.rate_hz))
    rep = calibrate(stand)
    cal = rep.calibration
    r = minimum_contact_grasp(w.gripper, w.magnetometer, w.object.width, closing.for_width(w.object.width))
    nan = float("nan")

    def row(status: str, **kw) -> Row:
        base = dict(rms_N=nan, rms_squeeze_N=nan, rms_signal_only_N=nan, bias_N=nan, hold_error_N=nan,
                    hold_true_N=nan, peak_true_N=nan, samples=0, flagged=nan)
        base.update(kw)
        return Row(u.rig, u.object, u.trial, offset / MM, status, stand_fused_rms_N=rep.evaluation["fused"]["rms_N"],
                   wall_s=time.time() - t0, **base)

    if not np.isfinite(r.pinch_width):
        return row(f"no pinch ({r.stop.value})")
    # the squeeze: on to the peak, back to the grasp's grip, hold (widths found on the truth)
    g = w.gripper
    w_stop = g.width()
    ws = w_stop + 1 * MM - np.arange(0.0, 4 * MM, 2e-6)
    fs = np.array([w.load.trial_force(x) for x in ws])
    target = float(ws[int(np.argmax(fs >= u.peak))]) if np.any(fs >= u.peak) else float(ws[-1])
    back = max(w_stop, float(ws[int(np.argmax(fs >= fig3.GRIP_FORCE))]))
    squeeze: list[tuple[float, float, float]] = []
    _follow(w, target, u.speed, squeeze)
    _follow(w, back, u.speed, squeeze)
    n_move = len(squeeze)
    t_end = w.clock.now() + u.hold
    while w.clock.now() < t_end:
        s = w.magnetometer.read()
        squeeze.append((g.width(), float(s.field[2]), s.t))
    sq = np.array(squeeze)
    width = np.r_[r.widths, sq[:, 0]]
    bz = np.r_[r.signals, sq[:, 1]]
    times = np.r_[r.times, sq[:, 2]]
    truth = interp_history(times, g.history_t, g.history_f)
    st = w.magnetometer.settings
    trace = Trace(width, bz, truth, len(r.widths), n_move, float(r.first_contact_width), float(r.pinch_width),
                  float(np.hypot(st.noise_sd[2], st.lsb[2] / np.sqrt(12.0))),
                  Hardware(w.object.radius, w.object.thickness, st.describe()))
    if u.traces:
        stem = Path(u.traces) / f"{u.object}_{u.rig}_{u.trial}"
        cal.save(stem.with_suffix(".cal.json"))
        trace.save(stem.with_suffix(".npz"))
    return row("pinch", **score(cal, trace))


@dataclass(frozen=True)
class Trace:
    """One grasp's samples from the start of its closing: widths m, Bz T, true grip N; where
    the grasp's own closing ends and the squeeze's motion ends (sample counts), first contact
    and the pinch as the grasp placed them, m, Bz noise T, and the hand's hardware."""

    width: np.ndarray
    bz: np.ndarray
    truth: np.ndarray
    n_grasp: int
    n_move: int
    first_contact_width: float
    pinch_width: float
    noise: float
    hardware: Hardware

    def save(self, path: Path) -> None:
        h = self.hardware
        np.savez(path, width=self.width, bz=self.bz, truth=self.truth, n=[self.n_grasp, self.n_move],
                 first_contact_width=self.first_contact_width, pinch_width=self.pinch_width, noise=self.noise,
                 radius=h.radius, thickness=h.thickness, settings=h.sensor_settings)

    @classmethod
    def load(cls, path: Path) -> Trace:
        d = np.load(path)
        return cls(d["width"], d["bz"], d["truth"], int(d["n"][0]), int(d["n"][1]),
                   float(d["first_contact_width"]), float(d["pinch_width"]),
                   float(d["noise"]), Hardware(float(d["radius"]), float(d["thickness"]), str(d["settings"])))


def score(cal, t: Trace) -> dict:
    """The scores of one grasp's samples (Row's fields), fused and signal-only."""
    nan = float("nan")
    ip = int(np.searchsorted(-t.width[:t.n_grasp], -t.pinch_width))
    est = HandForceEstimator(cal, t.noise, t.width[:ip], t.bz[:ip], t.first_contact_width, t.pinch_width,
                             hardware=t.hardware)
    out = [est.update(w, b) for w, b in zip(t.width, t.bz)]
    f_hat = np.array([e.force_N for e in out])
    flagged = np.array([not e.in_range for e in out])
    level = float(np.mean(t.bz[ip - PRIOR_SAMPLES:ip]))
    sig = ForceEstimator(cal, noise_sd=t.noise, smoothing=SIGNAL_SMOOTHING)
    f_sig = np.r_[np.zeros(ip), [sig.update(b - level).force_N for b in t.bz[ip:]]]
    idx = np.arange(len(t.width))
    truth = t.truth
    scored = (idx >= ip) & (truth > FORCE_RANGE[0]) & (truth <= FORCE_RANGE[1])
    in_squeeze = scored & (idx >= t.n_grasp)
    hold = idx >= t.n_grasp + t.n_move
    err = f_hat - truth
    return dict(rms_N=_rms(err[scored]), rms_squeeze_N=_rms(err[in_squeeze]),
                rms_signal_only_N=_rms((f_sig - truth)[scored]), bias_N=float(np.mean(err[scored])),
                hold_error_N=float(np.mean(err[hold])), hold_true_N=float(np.mean(truth[hold])),
                peak_true_N=float(truth.max()), samples=int(scored.sum()),
                flagged=float(np.mean(flagged[scored])) if scored.any() else nan)


def _spread(v) -> dict:
    v = np.asarray([x for x in v if np.isfinite(x)], float)
    if not len(v):
        return {"median_rig": None, "p90_rig": None, "worst_rig": None}
    return {"median_rig": float(np.median(v)), "p90_rig": float(np.percentile(v, 90)),
            "worst_rig": float(np.max(v))}


def summary(rows: list[Row]) -> dict:
    """Per object and over both: each rig's figure (its grasps' worst), then median / p90 /
    worst rig; the hold's error by its absolute value; grasps without a pinch counted."""
    def per_rig(rs: list[Row], key: str, absolute: bool = False) -> list[float]:
        out = []
        for g in sorted({r.rig for r in rs}):
            v = [getattr(r, key) for r in rs if r.rig == g and np.isfinite(getattr(r, key))]
            if v:
                out.append(float(np.max(np.abs(v) if absolute else v)))
        return out

    def figures(rs: list[Row]) -> dict:
        return {"grasps": len(rs), "no_pinch": sum(r.status != "pinch" for r in rs),
                "rms_N": _spread(per_rig(rs, "rms_N")), "rms_squeeze_N": _spread(per_rig(rs, "rms_squeeze_N")),
                "rms_signal_only_N": _spread(per_rig(rs, "rms_signal_only_N")),
                "hold_abs_error_N": _spread(per_rig(rs, "hold_error_N", absolute=True)),
                "stand_fused_rms_N": _spread(per_rig(rs, "stand_fused_rms_N")),
                "flagged_worst_rig": max([r.flagged for r in rs if np.isfinite(r.flagged)], default=None)}

    names = [n for n in RIGID if any(r.object == n for r in rows)] + \
        sorted({r.object for r in rows} - set(RIGID))
    s = {"rigs": sorted({r.rig for r in rows}), "all": figures(rows),
         "objects": {n: figures([r for r in rows if r.object == n]) for n in names}}
    p90 = s["all"]["rms_N"]["p90_rig"]
    s["target_rms_N"] = TARGET_RMS
    s["met"] = bool(p90 is not None and p90 <= TARGET_RMS and s["all"]["no_pinch"] == 0)
    return s


def markdown(s: dict) -> str:
    """The summary as a table, one line per object and one over both."""
    def f(g: dict) -> str:
        if g["median_rig"] is None:
            return "none"
        return f"{g['median_rig']:.2f} / {g['p90_rig']:.2f} / {g['worst_rig']:.2f}"

    lines = ["| object | grasps (no pinch) | fused RMS N, median / p90 / worst rig | squeeze only | "
             "final hold abs error | signal-only RMS | stand fused RMS | flagged, worst |", "|---" * 8 + "|"]
    for name, o in list(s["objects"].items()) + [("all", s["all"])]:
        lines.append(f"| {name} | {o['grasps']} ({o['no_pinch']}) | {f(o['rms_N'])} | {f(o['rms_squeeze_N'])} | "
                     f"{f(o['hold_abs_error_N'])} | {f(o['rms_signal_only_N'])} | {f(o['stand_fused_rms_N'])} | "
                     f"{'none' if o['flagged_worst_rig'] is None else format(o['flagged_worst_rig'], '.0%')} |")
    verdict = "met" if s["met"] else "NOT met"
    lines.append(f"\nrigs {s['rigs'][0]}..{s['rigs'][-1]} ({len(s['rigs'])}); target RMS <= {s['target_rms_N']:g} N "
                 f"over 0-20 N in the hand on the p90 rig (every grasp pinched): {verdict}")
    return "\n".join(lines)


def _rescore(src: Path, out: Path) -> int:
    """Score an earlier run's kept traces with the estimator as it is now."""
    old = {(r["rig"], r["object"], r["trial"]): r for r in
           (json.loads(line) for line in (src / "hand_force.rows.jsonl").read_text().splitlines() if line)}
    rows = []
    for key, r in sorted(old.items()):
        stem = src / "traces" / f"{key[1]}_{key[0]}_{key[2]}"
        if stem.with_suffix(".npz").exists():
            r.update(score(ForceCalibration.load(stem.with_suffix(".cal.json")), Trace.load(stem.with_suffix(".npz"))))
        rows.append(Row(**r))
    out.mkdir(parents=True, exist_ok=True)
    s = summary(rows)
    (out / "hand_force.json").write_text(json.dumps({"summary": s, "rows": [asdict(r) for r in rows]}, indent=1))
    md = markdown(s)
    (out / "summary.md").write_text(md + "\n")
    print(md)
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rigs", type=int, default=10)
    ap.add_argument("--rig-seed", type=int, default=1000)
    ap.add_argument("--objects", nargs="+", default=list(RIGID), choices=list(RIGID))
    ap.add_argument("--peak-n", type=float, default=20.0, help="true grip to squeeze to, N")
    ap.add_argument("--speed-mm-s", type=float, default=0.2, help="squeeze speed, mm/s of width")
    ap.add_argument("--hold-s", type=float, default=1.0, help="final hold, s")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--out", required=True, metavar="DIR")
    ap.add_argument("--rescore", metavar="DIR", default=None,
                    help="score the traces an earlier run kept in DIR/traces again (no simulation); "
                         "writes to --out")
    add_force_arg(ap)
    a = ap.parse_args(argv)
    written = ["hand_force.json", "summary.md"] + ([] if a.rescore else ["hand_force.rows.jsonl", "traces"])
    if bad := occupied("hand_force", a.out, written, a.force):
        return refuse(bad)
    if a.rescore:
        return _rescore(Path(a.rescore), Path(a.out))
    if a.rigs < 1 or a.jobs < 1:
        print("--rigs and --jobs must be >= 1", file=sys.stderr)
        return 2
    if not (0 < a.peak_n <= 20.0 and a.speed_mm_s > 0 and a.hold_s > 0):
        print("--peak-n must be in (0, 20] N, --speed-mm-s and --hold-s > 0", file=sys.stderr)
        return 2
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    traces = out / "traces"
    traces.mkdir(exist_ok=True)
    units = [Unit(g, n, 0, a.peak_n, a.speed_mm_s * MM, a.hold_s, str(traces))
             for g in range(a.rig_seed, a.rig_seed + a.rigs) for n in a.objects]
    t0 = time.time()
    with open(out / "hand_force.rows.jsonl", "w") as landed:
        def keep(_i: int, r: Row) -> None:
            landed.write(json.dumps(asdict(r)) + "\n")
            landed.flush()

        rows = run_units(run_unit, units, jobs=a.jobs, chunksize=1, on_result=keep)
    s = summary(rows)
    s.update(wall_s=time.time() - t0, jobs=a.jobs, peak_N=a.peak_n, speed_mm_s=a.speed_mm_s, hold_s=a.hold_s,
             machine=f"{platform.machine()} {platform.python_version()}")
    (out / "hand_force.json").write_text(json.dumps({"summary": s, "rows": [asdict(r) for r in rows]}, indent=1))
    md = markdown(s)
    (out / "summary.md").write_text(md + "\n")
    print(md)
    print(f"{len(rows)} grasps in {s['wall_s']:.0f} s ({a.jobs} workers)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
