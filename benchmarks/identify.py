"""Identification benchmark: five registered stickers that differ in size or
strength by 10 % or more, five unknown ones, and registered ones lying upside down.

A rig is one scene (its seed S to S + R - 1; report on S >= 1000) that holds every sticker
(far apart: under 0.2 uT of cross-talk), so they share one fingertip and one arm, as in a
lab; each has its own imperfections (settling, clumps, tilt) from the rig's seed, and no
remanence spread, so their nominal differences are their true ones. Per rig the fingertip
is calibrated on the first sticker, each registered sticker is registered once into the
rig's catalog (every calibration, registration and trial a unit on the shared executor,
its randomness from its rig and trial seed alone), then every trial starts an ordinary
`model` localization from a random start (knowing only "a disc of about R 10 mm"; one
more with the polarity reversed if the first refuses and the reversed polarity explains
its scans better) and identifies from its scans (with up to two more passes over the
localized face while two candidates stay within reach: probability under 0.9). Scoring
reads the truth; identification never does. Prints the shares correct over all trials and
on the median, 90th-percentile and worst rig, and the confusion matrix (truth rows,
answers columns).

Run: ``python -m benchmarks.identify [--trials N] [--seed S] [--rigs R --rig-seed S]
[--jobs J | --ray ADDRESS] --out DIR`` (writes DIR/identify.json and DIR/identify.rows.jsonl;
``--geometry true`` skips the fingertip calibrations, ``--no-touch`` the registrations'
face touch).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

import numpy as np

from magsticker.calibrate.catalog import Catalog
from magsticker.calibrate.identify import identify_sticker
from magsticker.calibrate.registered import RegisteredSticker
from magsticker.calibrate.sticker import register_sticker
from magsticker.errors import CalibrationError
from magsticker.executor import run_units
from magsticker.physics.magnets import Dipole, Disc, MagnetGroup, Rect, Ring
from magsticker.robots.pose import Pose, facing_rotation
from magsticker.sensors.geometry import FingertipGeometry
from magsticker.sim.fast_world import FastWorld
from magsticker.sim.truth import StickerTruth
from magsticker.spec.scene import Scene, parse_scene
from magsticker.spec.sticker import user_view

from . import runs
from .calibrated_population import rig_geometry

#: name, radius mm, remanence uT
REGISTERED = (("A", 10.0, 4000.0), ("B", 10.0, 4500.0), ("C", 10.0, 3500.0), ("D", 9.0, 4000.0), ("E", 11.0, 4000.0))
UNKNOWN = (("U-strong", 10.0, 5000.0), ("U-weak", 10.0, 3100.0), ("U-small", 8.0, 4000.0), ("U-large", 12.0, 4000.0),
           ("U-mimic", 9.0, 4938.0))  # U-mimic: 10 % smaller than A with A's moment


def catalog_scene(seed: int = 3) -> Scene:
    spots = [(x, y) for x in (300.0, 450.0, 600.0, 750.0) for y in (-300.0, -100.0, 100.0, 300.0)]
    stickers = []
    for (name, r, br), (x, y) in zip(REGISTERED + UNKNOWN, spots):
        stickers.append({"name": name, "shape": "disc", "radius_mm": r, "thickness_mm": 2.0, "remanence_uT": br,
                         "center_mm": [x, y, 20.0], "imperfection": {"remanence_spread": 0.0}})
    return parse_scene({"name": "catalog", "seed": seed, "sticker": stickers})


def flip_truth(world: FastWorld, name: str) -> None:
    """Turn a simulated sticker upside down (180 deg about its u axis through its middle)."""
    st = world.stickers[name]
    u, v, n = st.frame.T
    mid = st.face_center - n * st.spec.thickness / 2
    R = 2 * np.outer(u, u) - np.eye(3)

    def turn(m):
        p = mid + R @ (m.position - mid)
        if isinstance(m, Dipole):
            return Dipole(R @ m.moment, p)
        if isinstance(m, Disc):
            return Disc(m.radius, m.thickness, -m.polarization, p, m.rotation)
        if isinstance(m, Ring):
            return Ring(m.inner_radius, m.outer_radius, m.thickness, -m.polarization, p, m.rotation)
        return Rect(m.length, m.width, m.thickness, -np.asarray(m.polarization), p, m.rotation)

    world.stickers[name] = StickerTruth(st.spec, st.frame, st.face_center, st.remanence,
                                        MagnetGroup([turn(m) for m in st.magnets.magnets]))


@dataclass(frozen=True)
class Registration:
    """One sticker of one rig registered with the rig's fingertip (``index``: its order,
    which sets its trial seed, 1000 + index)."""

    scene: Scene
    index: int
    name: str
    geometry: FingertipGeometry
    touch: bool | None = None


@dataclass(frozen=True)
class Trial:
    """One identification on one rig from a start ``offset`` (m, sticker frame) with the
    rig's catalog (``registered``, in catalog order) and fingertip."""

    scene: Scene
    index: int
    target: str
    flipped: bool
    offset: tuple[float, float, float]
    trial_seed: int
    registered: list[RegisteredSticker]
    geometry: FingertipGeometry


def register(r: Registration) -> RegisteredSticker | str:
    """One registration, read back from a catalog file as a user's catalog holds it; a
    refusal's reason instead."""
    spec = r.scene.sticker(r.name)
    w = FastWorld(r.scene, trial_seed=1000 + r.index,
                  start=Pose(spec.center + spec.frame @ np.array([0.003, -0.002, 0.01]), facing_rotation(spec.normal)))
    try:
        reg = register_sticker(w.arm, w.magnetometer, r.name, user_view(spec), geometry=r.geometry, touch=r.touch)
    except CalibrationError as e:
        return f"registration of {r.name} refused: {e}"
    with tempfile.TemporaryDirectory() as d:
        cat = Catalog(d)
        cat.add(reg, force=True)
        return cat.get(r.name)


def trial(t: Trial) -> dict:
    """One identification, scored against the truth (the identification never reads it)."""
    spec = t.scene.sticker(t.target)
    w = FastWorld(t.scene, trial_seed=t.trial_seed, start=Pose(spec.center + spec.frame @ np.asarray(t.offset),
                                                               facing_rotation(spec.normal)))
    if t.flipped:
        flip_truth(w, t.target)
    told = replace(user_view(spec), radius=10e-3, remanence=4000e-6)  # "a disc of about R 10 mm"
    found = identify_sticker(w.arm, w.magnetometer, told, t.registered, geometry=t.geometry)
    ident = found.answer
    known = t.target in {r.name for r in t.registered}
    correct = (ident.name == t.target and ident.flipped == t.flipped) if known else ident.name is None
    return {"rig": t.scene.seed, "trial": t.index, "target": t.target, "flipped": t.flipped, "known": known,
            "answer": ident.label(), "confidence": ident.confidence, "correct": bool(correct), "reason": ident.reason,
            "lr": ident.lr, "motion_s": found.motion_time, "passes": len(found.scans)}


def draws(trials: int, seed: int) -> list[tuple[str, bool, tuple[float, float, float], int]]:
    """(target, flipped, start offset m, trial seed) of ``trials`` registered (a quarter of
    them upside down) and ``trials`` unknown identifications, alternating, from random
    starts (+-20 mm, 10 mm standoff): the same on every rig."""
    rng = np.random.default_rng([seed, 0x1DE7])
    out = []
    for i in range(2 * trials):
        known = i % 2 == 0
        pool = REGISTERED if known else UNKNOWN
        target = pool[rng.integers(len(pool))][0]
        flipped = bool(known and rng.random() < 0.25)
        off = np.r_[rng.uniform(-0.02, 0.02, 2), 0.01]
        out.append((target, flipped, (float(off[0]), float(off[1]), float(off[2])), seed * 100_003 + i))
    return out


def catalogs(rig_seeds, geometry: str = "calibrated", touch: bool | None = None, names=None,
             jobs: int | None = None, ray: str | None = None) -> list[tuple[Scene, FingertipGeometry | str, list]]:
    """Per rig (the catalog scene with that seed): its fingertip, then its registrations of
    ``names`` (default: the five), each a unit on the executor. (scene, geometry, the
    registrations in a catalog's order); geometry is a refusal's reason if the calibration
    or a registration refused."""
    names = [n for n, _, _ in REGISTERED] if names is None else list(names)
    scenes = [catalog_scene(r) for r in rig_seeds]
    # calibrated on sticker A at trial seed 900
    calibrate = partial(rig_geometry, geometry=geometry, sticker="A", trial_seed=900)
    geos = run_units(calibrate, scenes, jobs=jobs, chunksize=1, ray=ray)
    regs = [Registration(sc, i, name, g, touch) for sc, g in zip(scenes, geos, strict=True) if not isinstance(g, str)
            for i, name in enumerate(names)]
    done = iter(run_units(register, regs, jobs=jobs, chunksize=1, ray=ray))
    out: list[tuple[Scene, FingertipGeometry | str, list]] = []
    for sc, g in zip(scenes, geos, strict=True):
        mine = [] if isinstance(g, str) else [next(done) for _ in names]
        why = g if isinstance(g, str) else next((m for m in mine if isinstance(m, str)), None)
        out.append((sc, why, []) if why is not None else (sc, g, sorted(mine, key=lambda m: m.name)))
    return out


def identify_all(cats, trials: int = 20, seed: int = 1, jobs: int | None = None, ray: str | None = None,
                 on_result=None) -> list[dict]:
    """`draws` identifications on every rig of `catalogs`, each a unit on the executor; rows
    in (rig, trial) order, a refused rig's one refused row per trial."""
    plan = draws(trials, seed)
    units = [Trial(sc, i, tg, fl, off, ts, regs, g) for sc, g, regs in cats if not isinstance(g, str)
             for i, (tg, fl, off, ts) in enumerate(plan)]
    land = None if on_result is None else lambda i, r: on_result(i, [r])
    found = iter(run_units(trial, units, jobs=jobs, ray=ray, on_result=land))
    rows: list[dict] = []
    for sc, g, _ in cats:
        if isinstance(g, str):
            rows += [{"rig": sc.seed, "trial": i, "target": tg, "flipped": fl, "refused": g}
                     for i, (tg, fl, _, _) in enumerate(plan)]
        else:
            rows += [next(found) for _ in plan]
    return rows


def run(trials: int = 20, seed: int = 1, rig_seeds=(1000,), geometry: str = "calibrated", touch: bool | None = None,
        jobs: int | None = None, ray: str | None = None, on_result=None) -> dict:
    """`catalogs` of every rig, then `identify_all`, summarized."""
    rows = identify_all(catalogs(rig_seeds, geometry, touch, jobs=jobs, ray=ray), trials, seed, jobs, ray, on_result)
    return {"trials": len(rows), "seed": seed, "rigs": list(rig_seeds), "geometry": geometry, **summary(rows),
            "rows": rows}


def _share(rows: list[dict]) -> float:
    return float(np.mean([r["correct"] for r in rows])) if rows else float("nan")


def summary(rows: list[dict]) -> dict:
    """Shares correct (registered, upside down, unknown reported unknown) over every trial and
    on the median, 90th-percentile and worst rig; the confusion matrix; median arm motion."""
    ok = [r for r in rows if "refused" not in r]
    k = [r for r in ok if r["known"]]
    u = [r for r in ok if not r["known"]]
    kf = [r for r in k if r["flipped"]]
    up = [r["motion_s"] for r in ok if not r["flipped"]]
    return {"refused": len(rows) - len(ok), "confusion": confusion(ok),
            "motion_s_median": {"right side up": float(np.median(up)) if up else None,
                                "upside down": float(np.median([r["motion_s"] for r in kf])) if kf else None},
            "known_correct": _share(k), "flipped_correct": _share(kf) if kf else None,
            "unknown_as_unknown": _share(u), "n_known": len(k), "n_flipped": len(kf), "n_unknown": len(u),
            "over_rigs": {"known_correct": runs.over_rigs(runs.by_rig(k, _share), worse="low"),
                          "flipped_correct": runs.over_rigs(runs.by_rig(kf, _share), worse="low"),
                          "unknown_as_unknown": runs.over_rigs(runs.by_rig(u, _share), worse="low")}}


def truth_label(r) -> str:
    return f"{r['target']} (upside down)" if r["flipped"] else r["target"]


def confusion(rows) -> dict:
    """{truth label: {answer label: count}}."""
    out: dict = {}
    for r in rows:
        row = out.setdefault(truth_label(r), {})
        row[r["answer"]] = row.get(r["answer"], 0) + 1
    return out


def confusion_table(conf: dict) -> str:
    """The confusion matrix as a markdown table (truth rows, answer columns)."""
    names = [n for n, _, _ in REGISTERED]
    cols = names + [f"{n} (upside down)" for n in names] + ["unknown"]
    rows = [f"{n}" for n in names] + [f"{n} (upside down)" for n in names] + [n for n, _, _ in UNKNOWN]
    cols = [c for c in cols if any(c in conf.get(r, {}) for r in rows)]
    short = [c.replace(" (upside down)", "~") for c in cols]
    lines = ["| truth \\ answer | " + " | ".join(short) + " |", "|---" * (len(cols) + 1) + "|"]
    for r in rows:
        if r in conf:
            lines.append(f"| {r.replace(' (upside down)', '~')} | " + " | ".join(str(conf[r].get(c, 0) or "")
                                                                        for c in cols) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.identify", description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20, help="trials of registered and of unknown stickers each, per rig")
    ap.add_argument("--seed", type=int, default=1, help="the trials' seed (targets, starts, trial seeds)")
    ap.add_argument("--geometry", choices=("calibrated", "true"), default="calibrated",
                    help="calibrate each rig's fingertip (default), or use the simulation's own")
    ap.add_argument("--no-touch", action="store_true", help="register without touching the faces")
    runs.add_run_args(ap, rigs=5)
    args = ap.parse_args(argv)
    bad = runs.bad_args("identify", args, trials=args.trials)
    if bad:
        return runs.refuse(bad)
    out, t0, n_jobs = Path(args.out), time.time(), runs.jobs(args)
    with runs.RowLog(out, "identify") as log:
        r = run(args.trials, args.seed, runs.rigs(args), args.geometry, False if args.no_touch else None, n_jobs,
                args.ray, on_result=log)
    info = runs.run_info(t0, n_jobs, args.ray)
    r.update(info)
    runs.write_result(out, "identify", r)
    g = r["over_rigs"]
    print(f"registered stickers identified correctly: {100 * r['known_correct']:.1f} % of {r['n_known']} "
          f"(upside down: {100 * (r['flipped_correct'] or 0):.1f} % of {r['n_flipped']})")
    print(f"unknown stickers reported unknown: {100 * r['unknown_as_unknown']:.1f} % of {r['n_unknown']}")
    print(f"over {g['known_correct']['rigs']} rigs, median / p90 / worst rig, %: registered "
          f"{runs.fmt_rigs(g['known_correct'], 100, 1)}, upside down {runs.fmt_rigs(g['flipped_correct'], 100, 1)}, "
          f"unknown {runs.fmt_rigs(g['unknown_as_unknown'], 100, 1)}" + (f"; {r['refused']} trials refused"
                                                                         if r["refused"] else ""))
    m = r["motion_s_median"]
    if m["right side up"] is not None:
        print(f"arm motion per identification (median): {m['right side up']:.1f} s right side up"
              + (f", {m['upside down']:.1f} s upside down (a second localization)" if m["upside down"] else ""))
    print("confusion matrix (~: upside down):")
    print(confusion_table(r["confusion"]))
    wrong = [x for x in r["rows"] if "refused" not in x and not x["correct"]]
    for x in wrong[:20]:
        print(f"  wrong: rig {x['rig']} {x['target']}{' (flipped)' if x['flipped'] else ''} -> {x['answer']} "
              f"(confidence {x['confidence']:.2f}, lr {x['lr']:.1f}) {x['reason']}")
    for x in [x for x in r["rows"] if "refused" in x and x["trial"] == 0]:
        print(f"  rig {x['rig']} refused: {x['refused']}")
    print(f"{args.rigs} rigs from {args.rig_seed} x {2 * args.trials} trials {runs.cost_line(info)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
