"""Identification benchmark: five registered stickers that differ in size or
strength by 10 % or more, five unknown ones, and registered ones lying upside down.

One scene holds every sticker (far apart: under 0.2 uT of cross-talk), so they share
one fingertip and one arm, as in a lab; each has its own imperfections (settling, clumps,
tilt) from its own seed, and no remanence spread, so their nominal differences are
their true ones. The fingertip is calibrated on the first sticker, each registered
sticker is registered once into a temporary catalog, then every trial starts an ordinary
`model` localization from a random start (knowing only "a disc of about R 10 mm"; one
more with the polarity reversed if the first refuses and the reversed polarity explains
its scans better) and identifies from its scans (with up to two more passes over the
localized face while two candidates stay within reach: probability under 0.9). Scoring reads the truth; identification
never does. Prints the confusion matrix (truth rows, answers columns).

Run: ``python -m benchmarks.identify [--trials N] [--seed S]``.
"""

from __future__ import annotations

import argparse
import tempfile
from dataclasses import replace

import numpy as np

from magsticker.calibrate.catalog import Catalog
from magsticker.calibrate.fingertip import calibrate_fingertip
from magsticker.calibrate.identify import identify_sticker
from magsticker.calibrate.sticker import register_sticker
from magsticker.physics.magnets import Dipole, Disc, MagnetGroup, Rect, Ring
from magsticker.robots.pose import Pose, facing_rotation
from magsticker.sim.fast_world import FastWorld
from magsticker.sim.truth import StickerTruth
from magsticker.spec.scene import Scene, parse_scene
from magsticker.spec.sticker import user_view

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


def build_catalog(scene: Scene, folder, progress=None):
    """Calibrate the fingertip on sticker A, register the five; returns (catalog, geometry)."""
    a = scene.sticker("A")
    w = FastWorld(scene, trial_seed=900)
    w.arm.move_to(a.center + a.normal * 0.01)
    geo = calibrate_fingertip(w.arm, w.magnetometer, user_view(a)).geometry()
    cat = Catalog(folder)
    for i, (name, _, _) in enumerate(REGISTERED):
        spec = scene.sticker(name)
        w = FastWorld(scene, trial_seed=1000 + i, start=Pose(spec.center + spec.frame @ np.array([0.003, -0.002, 0.01]),
                                                             facing_rotation(spec.normal)))
        cat.add(register_sticker(w.arm, w.magnetometer, name, user_view(spec), geometry=geo), force=True)
        if progress:
            progress(i + 1, len(REGISTERED))
    return cat, geo


def trial(scene: Scene, target: str, flipped: bool, offset, trial_seed: int, cat: Catalog, geo) -> dict:
    spec = scene.sticker(target)
    w = FastWorld(scene, trial_seed=trial_seed, start=Pose(spec.center + spec.frame @ offset,
                                                           facing_rotation(spec.normal)))
    if flipped:
        flip_truth(w, target)
    told = replace(user_view(spec), radius=10e-3, remanence=4000e-6)  # "a disc of about R 10 mm"
    found = identify_sticker(w.arm, w.magnetometer, told, cat.all(), geometry=geo)
    ident = found.answer
    known = target in dict((n, 0) for n, _, _ in REGISTERED)
    correct = (ident.name == target and ident.flipped == flipped) if known else ident.name is None
    return {"target": target, "flipped": flipped, "known": known, "answer": ident.label(),
            "confidence": ident.confidence, "correct": bool(correct), "reason": ident.reason,
            "lr": ident.lr, "motion_s": found.motion_time, "passes": len(found.scans)}


def run(trials: int = 100, seed: int = 1, progress=None) -> dict:
    """``trials`` identifications of registered stickers (a quarter of them upside down) and
    ``trials`` of unknown ones, from random starts (+-20 mm, 10 mm standoff)."""
    scene = catalog_scene()
    rng = np.random.default_rng([seed, 0x1DE7])
    rows = []
    with tempfile.TemporaryDirectory() as d:
        cat, geo = build_catalog(scene, d)
        for i in range(2 * trials):
            known = i % 2 == 0
            pool = REGISTERED if known else UNKNOWN
            target = pool[rng.integers(len(pool))][0]
            flipped = bool(known and rng.random() < 0.25)
            off = np.r_[rng.uniform(-0.02, 0.02, 2), 0.01]
            rows.append(trial(scene, target, flipped, off, seed * 100_003 + i, cat, geo))
            if progress:
                progress(i + 1, 2 * trials)
    k = [r for r in rows if r["known"]]
    u = [r for r in rows if not r["known"]]
    kf = [r for r in k if r["flipped"]]
    return {"trials": len(rows), "seed": seed, "confusion": confusion(rows),
            "motion_s_median": {"right side up": float(np.median([r["motion_s"] for r in rows if not r["flipped"]])),
                                "upside down": float(np.median([r["motion_s"] for r in kf])) if kf else None},
            "known_correct": float(np.mean([r["correct"] for r in k])),
            "flipped_correct": float(np.mean([r["correct"] for r in kf])) if kf else None,
            "unknown_as_unknown": float(np.mean([r["correct"] for r in u])),
            "n_known": len(k), "n_flipped": len(kf), "n_unknown": len(u), "rows": rows}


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
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=100, help="trials of registered and of unknown stickers each")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    from magsticker.cli.console import progress

    prog, cb = progress("identification")
    with prog:
        r = run(args.trials, args.seed, progress=cb)
    print(f"registered stickers identified correctly: {100 * r['known_correct']:.1f} % of {r['n_known']} "
          f"(upside down: {100 * (r['flipped_correct'] or 0):.1f} % of {r['n_flipped']})")
    print(f"unknown stickers reported unknown: {100 * r['unknown_as_unknown']:.1f} % of {r['n_unknown']}")
    m = r["motion_s_median"]
    print(f"arm motion per identification (median): {m['right side up']:.1f} s right side up"
          + (f", {m['upside down']:.1f} s upside down (a second localization)" if m["upside down"] else ""))
    print("confusion matrix (~: upside down):")
    print(confusion_table(r["confusion"]))
    wrong = [x for x in r["rows"] if not x["correct"]]
    for x in wrong[:20]:
        print(f"  wrong: {x['target']}{' (flipped)' if x['flipped'] else ''} -> {x['answer']} "
              f"(confidence {x['confidence']:.2f}, lr {x['lr']:.1f}) {x['reason']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
