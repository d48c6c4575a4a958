"""How fast the disc field is: our kernel and object API beside magpylib's.

    python -m benchmarks.field [--repeats 5] [--out REPORT.md]

Every contender evaluates the same posed disc (R = 10 mm, T = 2 mm, tilted,
off the origin) at the same points, interleaved in one run, so they see the
same machine load. Times are the best of ``repeats`` rounds; each round calls
the contender until ``min_time`` seconds have passed. The goal: at least 10x
magpylib's object API for 1 to 100 points, and no slower at 10^6.
"""

from __future__ import annotations

import argparse
import datetime
import platform
import sys
import time
from pathlib import Path

import numpy as np

from magsticker.errors import MissingExtraError
from magsticker.physics import Disc, kernels

from .runs import add_force_arg, refuse

RADIUS, THICKNESS, POLARIZATION = 0.010, 0.002, 0.004  # m, m, T
CENTER = np.array([0.50, -0.02, 0.01])  # m
ROTVEC = np.array([0.2, -0.1, 0.3])  # rad
GOAL_SMALL, GOAL_LARGE = 10.0, 1.0  # speed-up wanted over magpylib's object API


def _contenders(points_sets):
    """Name -> function(points) for every implementation that can be run here."""
    try:
        import magpylib as magpy
        from scipy.spatial.transform import Rotation
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise MissingExtraError("magpylib", "reference") from exc
    rot = Rotation.from_rotvec(ROTVEC)
    r = np.ascontiguousarray(rot.as_matrix())
    disc = Disc(RADIUS, THICKNESS, POLARIZATION, position=CENTER, rotation=r)
    cyl = magpy.magnet.Cylinder(
        dimension=(2 * RADIUS, THICKNESS), polarization=(0, 0, POLARIZATION), position=CENTER, orientation=rot
    )
    out = {
        "magsticker Disc.field": disc.field,
        "magsticker kernels.disc_B_pose": lambda p: kernels.disc_B_pose(
            p, CENTER, r, RADIUS, THICKNESS, POLARIZATION
        ),
        "magpylib Cylinder.getB": cyl.getB,
    }
    func = getattr(getattr(magpy, "func", None), "cylinder_field", None)
    if func is not None:
        out["magpylib.func.cylinder_field"] = lambda p: func(
            "B", p, dimensions=(2 * RADIUS, THICKNESS), polarizations=(0, 0, POLARIZATION),
            positions=CENTER, orientations=rot,
        )
    return out, magpy.__version__


def _best_call_time(fn, p, min_time: float) -> float:
    """Seconds per call, averaged over as many calls as fit in ``min_time`` s."""
    calls, start = 0, time.perf_counter()
    while True:
        fn(p)
        calls += 1
        elapsed = time.perf_counter() - start
        if elapsed >= min_time:
            return elapsed / calls


def run(points=(1, 100, 10_000, 1_000_000), repeats: int = 5, min_time: float = 0.2, seed: int = 0) -> dict:
    """Time every contender at every point count.

    Args:
        points: numbers of observer points per call.
        repeats: rounds per (contender, count); the best round counts.
        min_time: least duration of one round, s.
        seed: for the observer points (around the disc, within a few cm).

    Returns:
        {"points": [...], "results": {name: {n: {"s_per_call", "points_per_s",
        "max_dev_T"}}}, "versions": {...}} where ``max_dev_T`` is the largest
        difference from magpylib's object API at those points, T.
    """
    rng = np.random.default_rng(seed)
    point_sets = {n: np.ascontiguousarray(CENTER + rng.normal(size=(n, 3)) * 0.02) for n in points}
    t0 = time.perf_counter()
    kernels.warmup()
    warmup_s = time.perf_counter() - t0
    contenders, magpy_version = _contenders(point_sets)
    results = {name: {} for name in contenders}
    for n, p in point_sets.items():
        ref = contenders["magpylib Cylinder.getB"](p)
        best = {name: np.inf for name in contenders}
        for _ in range(repeats):  # interleaved: all contenders see the same load
            for name, fn in contenders.items():
                best[name] = min(best[name], _best_call_time(fn, p, min_time))
        for name, fn in contenders.items():
            dev = float(np.abs(np.asarray(fn(p)).reshape(-1, 3) - ref.reshape(-1, 3)).max())
            results[name][n] = {"s_per_call": best[name], "points_per_s": n / best[name], "max_dev_T": dev}
    import numba

    return {
        "points": list(points),
        "repeats": repeats,
        "min_time_s": min_time,
        "warmup_s": warmup_s,
        "results": results,
        "versions": {"python": platform.python_version(), "numpy": np.__version__,
                     "numba": numba.__version__, "magpylib": magpy_version},
    }


def speedups(report: dict, baseline: str = "magpylib Cylinder.getB") -> dict:
    """{name: {n: speed-up over ``baseline``}} (ratio of seconds per call)."""
    base = report["results"][baseline]
    return {
        name: {n: base[n]["s_per_call"] / r[n]["s_per_call"] for n in r}
        for name, r in report["results"].items()
    }


def goal_met(report: dict, name: str) -> bool:
    """True if ``name`` is >= 10x the object API at <= 100 points and >= 1x at the largest count."""
    sp = speedups(report)[name]
    largest = max(report["points"])
    small_ok = all(sp[n] >= GOAL_SMALL for n in report["points"] if n <= 100)
    return small_ok and sp[largest] >= GOAL_LARGE


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def format_table(report: dict) -> str:
    """A Markdown table: time per call, points per second, speed-up, deviation."""
    sp = speedups(report)
    rows = ["| implementation | points | time per call | points/s | vs Cylinder.getB | max dev from magpylib |",
            "|---|---:|---:|---:|---:|---:|"]
    for name, res in report["results"].items():
        for n, r in res.items():
            rows.append(
                f"| {name} | {n:,} | {_fmt_time(r['s_per_call'])} | {r['points_per_s']:.3g} | "
                f"{sp[name][n]:.1f}x | {r['max_dev_T']:.1e} T |"
            )
    return "\n".join(rows)


def _fmt_time(s: float) -> str:
    if s < 1e-3:
        return f"{s * 1e6:.1f} us"
    if s < 1.0:
        return f"{s * 1e3:.2f} ms"
    return f"{s:.2f} s"


def format_report(report: dict, command: str) -> str:
    v = report["versions"]
    lines = [
        "# Disc field: magsticker vs magpylib",
        "",
        f"- command: `{command}`",
        f"- date: {datetime.datetime.now(datetime.UTC).date().isoformat()}",
        f"- machine: {platform.machine()}, {_cpu_model()}",
        f"- python {v['python']}, numpy {v['numpy']}, numba {v['numba']}, magpylib {v['magpylib']}",
        f"- best of {report['repeats']} interleaved rounds of at least {report['min_time_s']} s each;"
        f" one thread; kernel warm-up (compile or load from cache) took {report['warmup_s']:.2f} s",
        "",
        format_table(report),
        "",
        "Goal (>= 10x magpylib's object API at 1 to 100 points, no slower at the largest count):",
    ]
    for name in report["results"]:
        if name.startswith("magsticker"):
            lines.append(f"- {name}: {'met' if goal_met(report, name) else 'NOT met'}")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.field", description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="rounds per measurement (best counts)")
    parser.add_argument("--min-time", type=float, default=0.2, help="least duration of one round, s")
    parser.add_argument("--out", type=Path, default=None, help="also write the Markdown report here")
    add_force_arg(parser)
    args = parser.parse_args(argv)
    if args.out is not None and args.out.exists() and not args.force:
        return refuse(f"field: --out {args.out} exists; pass --force to replace it")
    report = run(repeats=args.repeats, min_time=args.min_time)
    command = "python -m benchmarks.field " + " ".join(sys.argv[1:] if argv is None else argv)
    text = format_report(report, command.strip())
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        print(f"written: {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
