"""What each truth source does to a localization: the profile with one source off at a time.

    python -m benchmarks.truth_sources --scene paper-disc --rigs 10 --trials 2 --out DIR

Runs the method on the same rigs and starts with: an ideal world (every imperfection of
the scene and every profile source off: only noise, quantization and the arm), the
scene's own truth (profile ``none``), ``typical``, ``hostile``, and ``typical`` with each
source turned off. For each: the median fit residual (uT RMS per bin), the median rig's
mean error per axis, the success rate. Writes ``truth_sources.md`` into ``--out``.
"""

from __future__ import annotations

import argparse
import platform
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from magsticker.executor import default_jobs
from magsticker.sim.population import MethodSpec, run_population
from magsticker.spec.scene import AmbientSpec, Scene, SensorImperfection, StickerImperfection, load_scene
from magsticker.spec.truth_profile import SOURCES, TruthProfile, truth_profile

from .runs import add_force_arg, occupied, refuse


def ideal(scene: Scene) -> Scene:
    """The scene with no imperfection: a uniform sticker where it is said to be, a perfect
    chip with its latency, a uniform ambient field."""
    none = StickerImperfection(settling=0.0, remanence_spread=0.0, clumps=0, tilt=0.0)
    si = scene.sensor.imperfection
    sensor = replace(scene.sensor, imperfection=SensorImperfection(0.0, 0.0, 0.0, 0.0, si.latency, si.latency_jitter))
    return replace(scene, imperfections=tuple(none for _ in scene.stickers), sensor=sensor,
                   ambient=AmbientSpec(field=scene.ambient.field, gradient=0.0, drift=0.0), profile=TruthProfile())


def configs(scene: Scene) -> list[tuple[str, Scene]]:
    typical = truth_profile("typical")
    out = [("ideal", ideal(scene)), ("scene only (none)", scene),
           ("typical", replace(scene, profile=typical)), ("hostile", replace(scene, profile=truth_profile("hostile")))]
    out += [(f"typical without {s}", replace(scene, profile=typical.without(s))) for s in SOURCES if s != "neighbour"]
    out.append(("typical with a neighbour", replace(scene, profile=replace(typical, name="custom", neighbour=1.0))))
    return out


def row(label: str, r: dict) -> str:
    res = [d["residual_rms_uT"] for d in r["trials_detail"] if d.get("residual_rms_uT") is not None]
    med = r["population"]["median_rig"]
    axes = " | ".join("-" if med.get(a) is None else f"{med[a]:.3f}" for a in ("u", "v", "n"))
    return (f"| {label} | {np.median(res) if res else float('nan'):.2f} | {axes} | "
            f"{100 * r['success_rate']:.1f} % | {r['status_counts']} |")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.truth_sources", description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="paper-disc")
    p.add_argument("--method", default="model")
    p.add_argument("--rigs", type=int, default=10)
    p.add_argument("--rig-seed", type=int, default=1000)
    p.add_argument("--trials", type=int, default=2)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--jobs", type=int, default=default_jobs())
    p.add_argument("--out", type=Path, required=True)
    add_force_arg(p)
    args = p.parse_args(argv)
    if bad := occupied(p.prog, args.out, ["truth_sources.md"], args.force):
        return refuse(bad)
    args.out.mkdir(parents=True, exist_ok=True)
    scene = load_scene(args.scene)
    rigs = list(range(args.rig_seed, args.rig_seed + args.rigs))
    lines = [f"# {args.method} on {args.scene}: {args.rigs} rigs (seeds {rigs[0]}-{rigs[-1]}), {args.trials} starts",
             "", f"Command: `python -m benchmarks.truth_sources --scene {args.scene} --method {args.method} "
             f"--rigs {args.rigs} --rig-seed {args.rig_seed} --trials {args.trials} --seed {args.seed}`; "
             f"{platform.machine()}, {args.jobs} workers, {time.strftime('%Y-%m-%d')}.", "",
             "| truth | median residual uT | median rig u mm | v mm | n mm | success | statuses |",
             "|---|---|---|---|---|---|---|"]
    for label, sc in configs(scene):
        r = run_population(sc, MethodSpec(args.method), rig_seeds=rigs, trials=args.trials, seed=args.seed,
                           mode="random", jobs=args.jobs)
        lines.append(row(label, r))
        print(lines[-1], flush=True)
    text = "\n".join(lines) + "\n"
    (args.out / "truth_sources.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
