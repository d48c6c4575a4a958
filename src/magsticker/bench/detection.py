"""Detection benchmark: how close to the true first contact each detector declares it.

``python -m magsticker.bench.detection [--trials N] [--speed MM_S] [--out FILE]``

Per object and sensor setting, N noisy approaches in the grasp world (world/grasp.py):
a continuous closing at ``speed`` from 6 mm of width before contact to 2 mm past it
(our slope-change detector and the authors' 13 uT rule run on the same recording), and a
closing in 2 mm steps of 20 samples (the paper's step rule) with the same seeds. The
error is the gripper width when contact is declared minus the true contact width
(positive: declared before contact, a false detection). Force at detection is the true
contact force then. The truth is read only here, after the fact, never by a detector.
"""

from __future__ import annotations

import argparse
import datetime
import json
import platform
import sys

import numpy as np

from ..contact.minimum_contact import make_detector
from ..contact.rules import Channel
from ..units import MM
from ..world.grasp import OBJECTS, GraspWorld

#: (label, DIG_FILT, rate Hz): the paper's setting, and a quieter one at the rate it allows
SETTINGS = (("paper DF4 OSR0 100 Hz", 4, 100.0), ("quiet DF6 OSR0 70 Hz", 6, 70.0))
TARGET = 0.3 * MM  #: declared within this of the true first contact


def record(world: GraspWorld, start: float, end: float, speed: float, stepped: bool,
           step: float = 2 * MM, per_step: int = 20):
    """(widths m, Bz T, times s) of one closing; the gripper and magnetometer interfaces only."""
    g, mag, ch = world.gripper, world.magnetometer, Channel.bz()
    g.move(start, 0.02)
    mag.clear()
    w, s, t = [], [], []
    if stepped:
        for target in np.arange(start, end - 1e-9, -step):
            g.move(float(target))
            mag.clear()
            for _ in range(per_step):
                x = mag.read()
                w.append(g.width()), s.append(ch(x.field)), t.append(x.t)
    else:
        g.move_async(end, speed)
        while g.width() > end + 1e-7 and g.moving:
            x = mag.read()
            w.append(g.width()), s.append(ch(x.field)), t.append(x.t)
    return np.array(w), np.array(s), np.array(t)


def _run_stepped(det, w, s, t, per_step=20):
    det.reset()
    for i in range(len(w)):
        ev = det.update(w[i], s[i], t[i])
        if ev is None and (i + 1) % per_step == 0:
            ev = det.end_step()
        if ev is not None:
            return ev
    return None


def trial(name: str, k: int, df: int, rate: float, speed: float, seed: int = 1) -> dict:
    out = {}
    for stepped in (False, True):
        world = GraspWorld(name, seed=seed, trial_seed=k, digital_filter=df, rate_hz=rate)
        wc = world.object.width
        noise = float(world.scene.sensor.settings.noise_sd[2])
        w, s, t = record(world, wc + 6 * MM, wc - 2 * MM, speed, stepped)
        hist_t, hist_f = np.array(world.gripper.history_t), np.array(world.gripper.history_f)
        dets = ("step",) if stepped else ("slope", "threshold")
        for d in dets:
            det = make_detector(d, noise)
            ev = _run_stepped(det, w, s, t) if stepped else det.run(w, s, t)
            if ev is None:
                out[d] = (np.nan, np.nan)
            else:
                out[d] = (ev.width - wc, float(np.interp(ev.t, hist_t, hist_f)))
    return out


def summarize(rows: list[dict]) -> dict:
    res = {}
    for d in ("slope", "threshold", "step"):
        e = np.array([r[d][0] for r in rows]) / MM
        f = np.array([r[d][1] for r in rows])
        found = np.isfinite(e)
        ef, ff = e[found], f[found]
        res[d] = {"declared": int(found.sum()), "missed": int((~found).sum()),
                  "false_detections": int((ef > 0).sum()),
                  "within_0.3mm": int((np.abs(ef) <= TARGET / MM).sum()),
                  "error_mm": {"mean": _f(ef.mean() if len(ef) else np.nan), "sd": _f(ef.std() if len(ef) else np.nan),
                               "p5": _f(np.percentile(ef, 5) if len(ef) else np.nan),
                               "p95": _f(np.percentile(ef, 95) if len(ef) else np.nan)},
                  "force_N": {"mean": _f(ff.mean() if len(ff) else np.nan), "max": _f(ff.max() if len(ff) else np.nan)}}
    return res


def _f(x):
    return None if not np.isfinite(x) else round(float(x), 3)


def run(trials: int = 1000, speed: float = 1 * MM, progress=None) -> dict:
    result = {"trials": trials, "speed_mm_s": speed / MM, "date": datetime.date.today().isoformat(),
              "machine": platform.machine(), "python": sys.version.split()[0], "settings": {}}
    total, done = trials * len(OBJECTS) * len(SETTINGS), 0
    for label, df, rate in SETTINGS:
        per = {}
        for name in OBJECTS:
            rows = []
            for k in range(trials):
                rows.append(trial(name, k, df, rate, speed))
                done += 1
                if progress:
                    progress(done, total)
            per[name] = summarize(rows)
        result["settings"][label] = per
    return result


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m magsticker.bench.detection", description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=1000)
    p.add_argument("--speed", type=float, default=1.0, help="closing speed, mm/s of width")
    p.add_argument("--out", default=None, help="JSON file")
    a = p.parse_args(argv)
    from ..cli import _progress

    prog, cb = _progress("detection approaches")
    with prog:
        r = run(a.trials, a.speed * MM, cb)
    text = json.dumps(r, indent=1)
    print(text)
    if a.out:
        with open(a.out, "w") as fh:
            fh.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
