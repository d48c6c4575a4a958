"""The model fit's compute time (target: median <= 5 ms on one core), measured two ways:
wall clock, as ``magsticker localize SCENE --method model`` reports it, and the CPU time
of the fitting thread (`Localization.compute_cpu_s`). On a machine that others share the
two part: the wall clock also counts the time the fit waited for a core, the CPU time
does not.

The trials are the command's (`run_trials`, same seeds); every fit block of every trial is
timed (the grid start included), and the medians over all blocks are printed with the
accuracy figures, which must not move when only the speed changes.

Run: ``python -m benchmarks.fit_time [--scene paper-disc] [--trials 100] [--seed 1]``.
"""

from __future__ import annotations

import argparse

import numpy as np

from magsticker.localize.base import Localization
from magsticker.localize.model import ModelLocalizer
from magsticker.sim.trials import run_trials
from magsticker.spec.scene import load_scene


class _Recording(ModelLocalizer):
    """The model estimator, keeping the CPU times of every localization it returns."""

    def __init__(self) -> None:
        super().__init__()
        self.cpu: list[float] = []

    def localize(self, arm, mag, sticker) -> Localization:
        loc = super().localize(arm, mag, sticker)
        self.cpu.extend(loc.compute_cpu_s)
        return loc


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="paper-disc")
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--seed", type=int, default=None, help="trial seed (default: the scene's seed)")
    args = ap.parse_args(argv)
    method = _Recording()
    r = run_trials(load_scene(args.scene), method, trials=args.trials, seed=args.seed)
    e = r["error_mm"]
    print(f"{args.scene}, {args.trials} trials, seed {r['seed']}: {len(method.cpu)} fit blocks; median fit time "
          f"{r['compute_ms']['median']:.2f} ms wall clock, {np.median(method.cpu) * 1e3:.2f} ms CPU; error u / v / n "
          f"{e['u']['mean']:.3f} / {e['v']['mean']:.3f} / {e['n']['mean']:.3f} mm, p95 {e['overall']['p95']:.3f} mm, "
          f"success {100 * r['success_rate']:.1f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
