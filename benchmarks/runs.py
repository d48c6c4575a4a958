"""What the executor-run benchmarks share: their arguments, rows as JSONL, rig figures, CPU time.

A benchmark that runs its units on `magsticker.executor.run_units` takes ``--jobs N``
(default all cores), ``--ray auto|ADDRESS``, ``--rigs N --rig-seed S`` (reported rigs from
1000) and ``--out DIR``; it writes each unit's rows to ``DIR/NAME.rows.jsonl`` as they land
(a run cut short keeps them) and its summary with every row, in order, to ``DIR/NAME.json``.
Files an earlier run left there are replaced only with ``--force``.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import IO, Any

import numpy as np

from magsticker.executor import default_jobs

REPORT_RIG_SEED = 1000  #: rig seeds from here on are reported; below, for tuning


def add_run_args(ap: argparse.ArgumentParser, rigs: int) -> None:
    """``--rigs``, ``--rig-seed``, ``--jobs``, ``--ray`` and ``--out``."""
    ap.add_argument("--rigs", type=int, default=rigs, help="rigs (draws of the truth's imperfections)")
    ap.add_argument(
        "--rig-seed", type=int, default=REPORT_RIG_SEED, help="the first rig's seed (report on 1000 and up, tune below)"
    )
    ap.add_argument("--jobs", type=int, default=None, help="worker processes (default: all cores)")
    ap.add_argument("--ray", default=None, metavar="ADDRESS", help="run on Ray: 'auto' (a local Ray) or a cluster")
    ap.add_argument("--out", required=True, metavar="DIR", help="folder for NAME.json and NAME.rows.jsonl")
    add_force_arg(ap)


def add_force_arg(ap: argparse.ArgumentParser) -> None:
    """``--force``: replace what an earlier run left in ``--out``."""
    ap.add_argument("--force", action="store_true", help="replace the files an earlier run left in --out")


def occupied(prog: str, out: Path | str | None, names: Iterable[str], force: bool) -> str | None:
    """A one-line complaint naming the first of ``names`` that ``out`` already holds (unless
    ``force``), or None; checked before any work, so a refused run changes nothing."""
    if out is None or force:
        return None
    for name in names:
        path = Path(out) / name
        if path.exists():
            return f"{prog}: {path} exists (an earlier run's); pass --force to replace it, or choose another --out"
    return None


def bad_args(prog: str, a: argparse.Namespace, **positive: int | float | None) -> str | None:
    """A one-line complaint about the first of ``--rigs``, ``--rig-seed``, ``--jobs`` or the
    named ``positive`` values that is out of range, or about ``--out`` holding an earlier
    run's ``PROG.json`` or ``PROG.rows.jsonl`` without ``--force``; or None."""
    if a.rigs < 1:
        return f"{prog}: --rigs must be >= 1; instead received {a.rigs}"
    if a.rig_seed < 0:
        return f"{prog}: --rig-seed must be >= 0; instead received {a.rig_seed}"
    if a.jobs is not None and a.jobs < 1:
        return f"{prog}: --jobs must be >= 1; instead received {a.jobs}"
    for name, v in positive.items():
        if v is None or not v > 0:
            return f"{prog}: --{name.replace('_', '-')} must be > 0; instead received {v}"
    return occupied(prog, getattr(a, "out", None), (f"{prog}.json", f"{prog}.rows.jsonl"), getattr(a, "force", False))


def refuse(message: str) -> int:
    """Print ``message`` to stderr; the exit status of bad arguments."""
    print(message, file=sys.stderr)
    return 2


def rigs(a: argparse.Namespace) -> list[int]:
    """The rig seeds asked for."""
    return list(range(a.rig_seed, a.rig_seed + a.rigs))


def jobs(a: argparse.Namespace) -> int:
    """The workers asked for (all cores by default)."""
    return default_jobs() if a.jobs is None else a.jobs


def cpu_seconds() -> float:
    """User and system CPU time of this process and its finished workers, s."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def clean(x: Any) -> Any:
    """``x`` made JSON-plain: numpy scalars and arrays to Python, NaN and inf to None."""
    if isinstance(x, dict):
        return {k: clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return clean(x.tolist())
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        return float(x) if math.isfinite(x) else None
    return x


class RowLog:
    """``DIR/NAME.rows.jsonl``, one line per row, flushed as each unit's rows land; a context
    manager (the file is open inside ``with``), called as ``on_result(index, rows)``."""

    def __init__(self, out: Path, name: str):
        out.mkdir(parents=True, exist_ok=True)
        self.path = out / f"{name}.rows.jsonl"
        self._fh: IO[str] | None = None

    def __enter__(self) -> RowLog:
        self._fh = open(self.path, "w")
        return self

    def __exit__(self, *_exc: object) -> None:
        if self._fh is not None:
            self._fh.close()

    def __call__(self, _index: int, rows: Iterable[dict]) -> None:
        assert self._fh is not None, "RowLog is called inside its with block"
        for r in rows:
            self._fh.write(json.dumps(clean(r)) + "\n")
        self._fh.flush()


def write_result(out: Path, name: str, result: dict) -> Path:
    """``DIR/NAME.json`` (the folder made if need be): the result, JSON-plain."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.json"
    path.write_text(json.dumps(clean(result), indent=1))
    return path


def over_rigs(values: dict[int, float], worse: str = "high") -> dict:
    """Median, 90th-percentile and worst rig of one figure per rig (``worse``: "high" when a
    larger value is worse, "low" when smaller is: a share detected); NaN rigs are left out."""
    v = np.array([x for x in values.values() if x is not None and np.isfinite(x)], float)
    if not len(v):
        return {"rigs": 0, "median": None, "p90": None, "worst": None}
    hi = worse == "high"
    return {
        "rigs": int(len(v)),
        "median": float(np.median(v)),
        "p90": float(np.percentile(v, 90 if hi else 10)),
        "worst": float(v.max() if hi else v.min()),
    }


def by_rig(rows: Iterable[dict], figure: Callable[[list[dict]], float]) -> dict[int, float]:
    """``figure`` of each rig's rows, by rig seed (rows carry ``rig``)."""
    groups: dict[int, list[dict]] = {}
    for r in rows:
        groups.setdefault(r["rig"], []).append(r)
    return {g: figure(rs) for g, rs in sorted(groups.items())}


def fmt_rigs(s: dict, scale: float = 1.0, digits: int = 3) -> str:
    """'median / p90 / worst' of `over_rigs`."""
    if not s["rigs"]:
        return "-"
    return " / ".join(f"{s[k] * scale:.{digits}f}" for k in ("median", "p90", "worst"))


def run_info(t0: float, n_jobs: int, ray: str | None) -> dict:
    """What a run cost and where: wall s since ``t0`` (``time.time()``), CPU s of every process,
    the workers, the machine and its load average (1, 5, 15 min) at the end."""
    import os
    import platform
    import time

    return {
        "wall_s": time.time() - t0,
        "cpu_s": cpu_seconds(),
        "jobs": n_jobs,
        "ray": ray,
        "machine": f"{platform.machine()} {platform.python_version()}",
        "load": list(os.getloadavg()),
    }


def cost_line(info: dict) -> str:
    """'in W s (J workers, C s of CPU, load L)'."""
    return (
        f"in {info['wall_s']:.0f} s ({info['jobs']} workers{', Ray' if info['ray'] else ''}, "
        f"{info['cpu_s']:.0f} s of CPU, load {info['load'][0]:.1f})"
    )
