"""Slip detection: lifts below and above the slip force, relaxing grips and still holds.

``python -m benchmarks.slip [--rigs N] [--rig-seed S] [--jobs J | --ray ADDRESS] [--hold-s T] --out DIR``

Per rig (seeds S to S + N - 1; report on S >= 1000, tune below) and per Figure 3 object:
lifts with grips from 0.5x to 2x the object's slip force (the detector runs from the still
hold before the lift), one grip that relaxes in the air (the hand's width drifting open), and
one still hold of ``T`` s in the air. Scored on the truth, read only here: a slip is detected
if the detector fires from its onset (for a relaxing grip: from the start of the drift) to
100 ms after it; any other event is a false alarm. Writes ``DIR/slip.json`` only.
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

from magsticker.contact.slip import SlipConfig, SlipDetector, SlipEvent, chip_noise_sd, down_in_chip
from magsticker.executor import run_units
from magsticker.sim.grasp_world import OBJECTS, GraspWorld

from .runs import add_force_arg, occupied, refuse

GRIPS = (0.5, 0.9, 1.05, 1.15, 1.5, 2.0)  #: grips, as multiples of the slip force
WITHIN = 0.1  #: s, a slip detected this soon after its onset counts
RELAX_SPEED = 50e-6  #: m/s, the hand's width drifting open
RELAX_GRIP = 1.5  #: x the slip force, the relaxing grip's start
STILL_GRIPS = (1.5, 2.0)  #: still holds alternate between these


@dataclass(frozen=True)
class Row:
    """One trial, or one kind of slip in it (a relaxing grip may turn, then slide). Times s
    (latency ms), forces N."""

    rig: int
    object: str
    case: str  # "lift", "relax" or "still"
    grip_ratio: float  # the true grip at the lift over the slip force
    slip: bool  # the truth: the object slipped (a slide or a turn past creep)
    slip_kind: str
    detected: bool
    latency_ms: float  # event less onset (NaN: no slip or not detected; < 0: before it moved)
    event_kind: str
    false_alarms: int
    still_s: float  # seconds of still holding in which an event is a false alarm


def _detector(w: GraspWorld) -> SlipDetector:
    s = w.magnetometer.settings
    assert s is not None
    return SlipDetector(chip_noise_sd(s.noise_sd, s.lsb), SlipConfig(rate_hz=s.rate_hz),
                        down=down_in_chip(w.arm.pose().rotation))


def _events(det: SlipDetector, w: GraspWorld) -> list[SlipEvent]:
    """Feed what arrived since the last call; after each event, a new hold (reset)."""
    out = []
    for smp in w.magnetometer.read_available():
        e = det.update(smp.t, smp.field, smp.saturated)
        if e is not None:
            out.append(e)
            det.reset()
    return out


def _grasped(name: str, rig: int, ratio: float, trial: int) -> tuple[GraspWorld, SlipDetector, list[SlipEvent], float]:
    """The object squeezed to ``ratio`` x its slip force and held 2 s on the table, the
    detector listening from the squeeze on (its start time, s, last)."""
    w = GraspWorld(name, seed=rig, trial_seed=trial)
    w.squeeze(ratio * w.object.slip_force)
    w.magnetometer.skip_to_now()
    det, t_start = _detector(w), w.clock.now()
    w.clock.sleep(2.0)
    return w, det, _events(det, w), t_start


def _score(rig: int, name: str, case: str, w: GraspWorld, events: list[SlipEvent], t_start: float,
           t_from: float) -> list[Row]:
    """Rows: the first slip of each kind (if any) against the events from ``t_from`` s on
    (detected if one comes by 100 ms after its onset); every event before ``t_from`` (or,
    without a slip, every event) is a false alarm of the hold since ``t_start``."""
    slips = w.slip_onsets()
    ratio = w.outcome().grip_force / w.object.slip_force
    if not slips:
        return [Row(rig, name, case, ratio, False, "", False, np.nan, "", len(events), w.clock.now() - t_start)]
    fa = len([e for e in events if e.t < t_from])
    rows = []
    for kind in ("slide", "rotate"):
        s = next((o for o in slips if o.kind == kind), None)
        if s is None:
            continue
        hit = [e for e in events if t_from <= e.t <= s.t + WITHIN]
        seen = next((e.kind for e in events if e.t >= t_from), "")
        rows.append(Row(rig, name, case, ratio, True, kind, bool(hit), (hit[0].t - s.t) * 1e3 if hit else np.nan,
                        hit[0].kind if hit else seen, fa if not rows else 0, t_from - t_start if not rows else 0.0))
    return rows


def _lift(rig: int, name: str, ratio: float, trial: int) -> list[Row]:
    w, det, events, t_start = _grasped(name, rig, ratio, trial)
    t_lift = w.clock.now()
    w.lift()
    w.clock.sleep(1.0)
    events += _events(det, w)
    return _score(rig, name, "lift", w, events, t_start, t_lift)


def _relax(rig: int, name: str, trial: int) -> list[Row]:
    w, det, events, t_start = _grasped(name, rig, RELAX_GRIP, trial)
    w.lift()
    w.clock.sleep(1.0)
    events += _events(det, w)
    t_relax = w.clock.now()
    w.relax(RELAX_SPEED)
    for _ in range(40):  # up to 20 s, until it has slipped and a second has passed
        w.clock.sleep(0.5)
        events += _events(det, w)
        slips = w.slip_onsets()
        if slips and w.clock.now() > slips[0].t + 1.0:
            break
    return _score(rig, name, "relax", w, events, t_start, t_relax)


def _still(rig: int, name: str, ratio: float, hold: float, trial: int) -> list[Row]:
    w, det, events, t_start = _grasped(name, rig, ratio, trial)
    w.lift()
    w.clock.sleep(0.5)
    events += _events(det, w)
    det.reset()  # the hold in the air starts here, as a task would start it
    t0 = w.clock.now()
    while w.clock.now() < t0 + hold:
        w.clock.sleep(min(5.0, t0 + hold - w.clock.now()))
        events += _events(det, w)
    return _score(rig, name, "still", w, events, t_start, np.inf)


def _job(job: tuple[int, str, float]) -> list[Row]:
    rig, name, hold = job
    rows = [r for k, g in enumerate(GRIPS) for r in _lift(rig, name, g, k)]
    rows += _relax(rig, name, len(GRIPS))
    rows += _still(rig, name, STILL_GRIPS[rig % len(STILL_GRIPS)], hold, len(GRIPS) + 1)
    return rows


def _pct(x, q) -> float:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(np.percentile(x, q)) if len(x) else float("nan")


def summary(rows: list[Row]) -> dict:
    """Detection within 100 ms (all slips, per case and kind), latency, false alarms per 10 min."""
    slips = [r for r in rows if r.slip]
    out: dict = {"rows": len(rows), "slips": len(slips),
                 "detected_within_100ms": float(np.mean([r.detected for r in slips])) if slips else float("nan")}
    for key, sel in (("case", lambda r: r.case), ("kind", lambda r: r.slip_kind), ("object", lambda r: r.object)):
        groups: dict[str, list[Row]] = {}
        for r in slips:
            groups.setdefault(sel(r), []).append(r)
        out[f"by_{key}"] = {k: {"slips": len(v), "detected": float(np.mean([r.detected for r in v]))}
                            for k, v in sorted(groups.items())}
    lat = [r.latency_ms for r in slips if r.detected]
    out["latency_ms"] = {"median": _pct(lat, 50), "p90": _pct(lat, 90), "max": _pct(lat, 100)}
    still_s = float(sum(r.still_s for r in rows))
    fa = int(sum(r.false_alarms for r in rows))
    out["still_minutes"] = still_s / 60.0
    out["false_alarms"] = fa
    out["false_alarms_per_10min"] = fa / (still_s / 600.0) if still_s else float("nan")
    kinds: dict[str, int] = {}
    for r in slips:
        kinds[f"{r.slip_kind}->{r.event_kind or 'none'}"] = kinds.get(f"{r.slip_kind}->{r.event_kind or 'none'}", 0) + 1
    out["kind_confusion"] = kinds
    rigs = sorted({r.rig for r in slips})
    for kind in ("all", "slide", "rotate"):
        mine = [r for r in slips if kind in ("all", r.slip_kind)]
        det = [np.mean([r.detected for r in mine if r.rig == g]) for g in rigs if any(r.rig == g for r in mine)]
        lat = [_pct([r.latency_ms for r in mine if r.rig == g and r.detected], 90) for g in rigs]
        out[f"per_rig_{kind}"] = {"detected": {"median": _pct(det, 50), "p10": _pct(det, 10), "worst": _pct(det, 0)},
                                  "p90_latency_ms": {"median": _pct(lat, 50), "p90": _pct(lat, 90),
                                                     "worst": _pct(lat, 100)}}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rigs", type=int, default=20)
    ap.add_argument("--rig-seed", type=int, default=1000)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--ray", default=None, metavar="ADDRESS", help="run on Ray: 'auto' (a local Ray) or a cluster")
    ap.add_argument("--hold-s", type=float, default=30.0, help="seconds of each still hold in the air")
    ap.add_argument("--objects", nargs="+", default=list(OBJECTS), choices=list(OBJECTS))
    ap.add_argument("--out", required=True, help="directory to write slip.json into")
    add_force_arg(ap)
    a = ap.parse_args(argv)
    if a.rigs < 1 or a.jobs < 1 or not a.hold_s > 0:
        print("slip: --rigs, --jobs must be >= 1 and --hold-s > 0", file=sys.stderr)
        return 2
    if bad := occupied("slip", a.out, ["slip.json"], a.force):
        return refuse(bad)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    work = [(rig, name, a.hold_s) for rig in range(a.rig_seed, a.rig_seed + a.rigs) for name in a.objects]
    t0 = time.time()
    rows = [r for rs in run_units(_job, work, jobs=a.jobs, chunksize=1, ray=a.ray) for r in rs]
    res = {"rigs": [a.rig_seed, a.rig_seed + a.rigs - 1], "grips": list(GRIPS), "summary": summary(rows),
           "wall_s": time.time() - t0, "machine": platform.machine(), "rows": [asdict(r) for r in rows]}
    (out / "slip.json").write_text(json.dumps(res, indent=1))
    report(res)
    return 0


def report(res: dict) -> None:
    """Print the summary of a result."""
    s = res["summary"]
    print(f"{s['slips']} slips in {s['rows']} rows: {100 * s['detected_within_100ms']:.1f} % detected "
          f"within 100 ms; latency median {s['latency_ms']['median']:.0f} ms, p90 {s['latency_ms']['p90']:.0f} ms")
    print(f"by kind: {s['by_kind']}; by case: {s['by_case']}")
    print(f"false alarms: {s['false_alarms']} in {s['still_minutes']:.1f} min of still holding "
          f"({s['false_alarms_per_10min']:.2f} per 10 min)")
    print(f"per rig: {s['per_rig_all']}")
    print(f"kinds: {s['kind_confusion']}; {res['wall_s']:.0f} s")


if __name__ == "__main__":
    sys.exit(main())
