"""``magsticker demo NAME``: the paper's demonstrations (Section VI) in the MuJoCo world, or
with ``--rig`` the drawer task on a real rig (`demo_live`)."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .console import COUNT, SEED, check_output_dir, check_output_file, whole, write_json
from .demo_live import add_demo_rig_options, cmd_demo_live, refuse_rig_options_in_simulation
from .view_options import add_view_options, check_view_options, said_where, view_target

if TYPE_CHECKING:
    from ..repro.demos import Task

NAMES = ("key", "drawer", "ketchup", "pipette", "all")


def register(sub: Any) -> None:
    """Add the ``demo`` command to the subparsers ``sub``."""
    p = sub.add_parser("demo", help="the paper's demonstrations in the MuJoCo world, with and without "
                                    "magnetic feedback")
    p.add_argument("name", choices=NAMES)
    p.add_argument("--trials", type=COUNT, default=None, help="trials per rig (default 10)")
    p.add_argument("--rigs", type=COUNT, default=1,
                   help="rigs to run on: each its own sensor, arm errors and camera (default 1)")
    p.add_argument("--first-rig", type=whole(0), default=1000, metavar="SEED",
                   help="the first rig's seed; rigs SEED, SEED+1, ... (default 1000)")
    p.add_argument("--jobs", type=COUNT, default=None, metavar="N",
                   help="worker processes (default: all cores)")
    p.add_argument("--seed", type=SEED, default=1)
    p.add_argument("--json", metavar="FILE", help="the demo JSON (for all: {'demos': [...]})")
    p.add_argument("--video", metavar="FILE", help="an animated .gif of the first trial, the camera on the hand and "
                                                   "the object, each frame labelled with the phase (for all: "
                                                   "FILE-NAME.gif)")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="folder for the figures, NAME.png (default: no figures)")
    p.add_argument("--baseline", action="store_true",
                   help="also run the task's baseline without magnetic feedback on the same rigs and trials, "
                        "and report its figures beside ours")
    p.add_argument("--toolbox", choices=("standard", "light"), default=None,
                   help="drawer only: the toolbox on the table: standard (2.1 to 3.6 kg with its loads, "
                        "the default) or light (0.6 to 0.9 kg of thin plastic, which the arm's own force "
                        "estimate can hardly feel)")
    p.add_argument("--force", action="store_true", help="replace existing output files")
    add_demo_rig_options(p)
    add_view_options(p)
    p.set_defaults(func=cmd_demo)


def _video_for(path: str | None, name: str, many: bool) -> str | None:
    if path is None or not many:
        return path
    p = Path(path)
    return str(p.with_name(f"{p.stem}-{name}{p.suffix}"))


def cmd_demo(args: argparse.Namespace) -> int:
    """Run the demo(s), print their figures, write the JSON where asked; the exit status."""
    import os

    if args.video:  # offscreen rendering, chosen before the demo package imports mujoco
        os.environ.setdefault("MUJOCO_GL", "egl")
    from ..repro import demos

    check_output_file(args.json, "--json", args.force)
    if args.toolbox is not None and (args.name != "drawer" or args.rig):
        from ..errors import ConfigError

        raise ConfigError(f"demo {args.name}: --toolbox picks the simulated drawer's toolbox; not with "
                          + ("--rig (the rig's toolbox is the real one)" if args.rig else args.name))
    if args.rig:
        return cmd_demo_live(args)
    refuse_rig_options_in_simulation(args)
    args.trials = 10 if args.trials is None else args.trials
    options = () if args.toolbox is None else (("toolbox", args.toolbox),)
    names = list(NAMES[:-1]) if args.name == "all" else [args.name]
    check_view_options(args)
    if (args.view or args.rrd) and args.name == "all":
        from ..errors import ConfigError

        raise ConfigError("demo all: --view and --rrd draw one task's first trial; name the task")
    out = check_output_dir(args.out, "--out")
    for name in names:
        check_output_file(_video_for(args.video, name, args.name == "all"), "--video", args.force)
        if out is not None:
            check_output_file(out / f"{name}.png", "--out", args.force)
    names = demos.available() if args.name == "all" else [args.name]
    tasks = [demos.load(n) for n in names]  # refuses an unknown or missing task before any work
    many = args.name == "all"
    results: list[dict] = []
    rows: list[list[str]] = []
    for task in tasks:
        running, cb, _ = _progress(task, args.trials * args.rigs, args.jobs)
        with running:
            r = demos.run_demo(task, trials=args.trials, seed=args.seed, progress=cb,
                               video=_video_for(args.video, task.name, many), out=args.out, rigs=args.rigs,
                               first_rig=args.first_rig, jobs=args.jobs,
                               view=view_target(args, f"demo {task.name}"), options=options)
        if args.baseline:
            r = _with_baseline(task, r, args, options)
        results.append(r)
        rows.append(demos.headline_row(task, r))
        if not many:
            _print_one(task, r)
    if many:
        _print_table(rows)
    if args.json:
        write_json(args.json, {"demos": results} if many else results[0])
    said_where(args, f"the first trial of {names[0]}")
    for r in results:
        for k in ("figure", "video"):
            if k in r:
                print(f"wrote {r[k]}")
    return 0


def _with_baseline(task: Task, r: dict, args: argparse.Namespace,
                   options: tuple[tuple[str, str], ...] = ()) -> dict:
    """``r`` with the task's baseline run on the same rigs and trial seeds beside it."""
    from ..repro import demos
    from ..repro.demos.population import with_baseline

    base = demos.load(f"{task.name}-baseline")
    running, cb, _ = _progress(base, args.trials * args.rigs, args.jobs)
    with running:
        b = demos.run_demo(base, trials=args.trials, seed=args.seed, progress=cb, rigs=args.rigs,
                           first_rig=args.first_rig, jobs=args.jobs, options=options)
    return with_baseline(r, b, base)


def _progress(task: Task, units: int, jobs: int | None) -> tuple[Any, Callable[[int, int], None], Any]:
    """A progress bar for ``units`` trials of ``task``: trials done of how many, the task's
    current phase (from its phase log, when the trials run in this process), elapsed time
    and, until the first trial ends, an estimate from the task's typical trial. Returns
    (context to run the trials in, ``callback(done, total)``, the rich Progress)."""
    import contextlib
    import logging

    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from ..executor import default_jobs
    from ..tasks.grip import phase_log

    workers = min(jobs or default_jobs(), units)
    guess = task.seconds_per_trial * -(-units // workers)
    prog = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                    TimeRemainingColumn(), transient=True)
    bar = prog.add_task(f"demo {task.name}: running {units} trials (about {max(guess / 60, 1):.0f} min)", total=units)
    state: dict[str, Any] = {"done": 0, "phase": ""}

    def show() -> None:
        phase = f": {state['phase']}" if state["phase"] else ""
        prog.update(bar, description=f"demo {task.name}, trial {min(state['done'] + 1, units)} of {units}{phase}")

    class _Phases(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            state["phase"] = record.getMessage()[:60]
            show()

    def cb(done: int, total: int) -> None:
        state["done"] = done
        prog.update(bar, completed=done, total=total)
        show()

    @contextlib.contextmanager
    def running() -> Any:
        handler, level = _Phases(), phase_log.level
        phase_log.addHandler(handler)
        phase_log.setLevel(logging.INFO)
        try:
            with prog:
                yield
        finally:
            phase_log.removeHandler(handler)
            phase_log.setLevel(level)

    return running(), cb, prog


def _print_one(task: Task, r: dict) -> None:
    from ..repro.demos import format_stat

    print(f"demo {task.name}: {task.title}")
    print(f"  trials {r['trials']} ({r['trials_per_rig']} on each of {len(r['rigs'])} rigs), seed {r['seed']}, "
          f"success {100 * r['success_rate']:.0f} % ({task.success_rule})")
    pop = r["population"]["success_rate"]
    print(f"  success over rigs: median {100 * pop['median']:.0f} %, worst rig {100 * pop['min']:.0f} %")
    for part in ("metrics", "baseline"):
        for key, m in r[part].items():
            print(f"  {part:8s} {key:32s} {format_stat(m)}")
    for row in r.get("versus_baseline", []):
        print("  {:8s} {:32s} ours {} | {} {}".format("versus", row["figure"], _three(row["ours"]),
                                                     "baseline", _three(row["baseline"])))
    bad = [d for d in r["trials_detail"] if d["status"] != "ok"]
    for d in bad:
        print(f"  rig {d['rig']}, trial seed {d['seed']}: {d['status']}: {d['reason']}")


def _three(stats: dict[str, float]) -> str:
    """Median / p90 / worst rig of one `versus` entry."""
    return "{:.3g} / {:.3g} / {:.3g}".format(stats["median"], stats["p90"], stats["worst"])


def _print_table(rows: list[list[str]]) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title="magsticker demo all")
    for h in ("demo", "trials", "success", "figures (magnetic, baseline in brackets)"):
        t.add_column(h)
    for r in rows:
        t.add_row(r[0], r[1], r[2], "\n".join(r[3:]))
    Console().print(t)
