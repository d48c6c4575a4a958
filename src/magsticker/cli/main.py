"""The ``magsticker`` command (DESIGN.md "Command line").

Every command prints its results, writes JSON and figures where asked, and exits
non-zero with a clear message on bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from ..errors import MagstickerError


def _progress(description: str):
    """A rich progress bar; returns (context manager, callback(done, total))."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    prog = Progress(TextColumn(description), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                    transient=True)
    task = prog.add_task(description, total=None)

    def cb(done, total):
        prog.update(task, completed=done, total=total)

    return prog, cb


def _write_json(path, data) -> None:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(data, indent=2, default=_json_default))
    print(f"wrote {p}")


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(type(o).__name__)


# ------------------------------------------------------------------ scene
def cmd_scene_check(args) -> int:
    from ..spec.scene import describe, load_scene

    print(describe(load_scene(args.scene)))
    return 0


# ------------------------------------------------------------------ localize
def cmd_localize(args) -> int:
    from ..localize import methods
    from ..localize.report import print_summary
    from ..sim.trials import run_trials
    from ..spec.scene import load_scene

    scene = load_scene(args.scene)
    kw = {}
    if args.fingertip:
        from ..calibrate.fingertip import FingertipCalibration

        kw["geometry"] = FingertipCalibration.load(args.fingertip).geometry()
    if args.sticker_model:
        from ..calibrate.sticker import RegisteredSticker

        kw["registered"] = RegisteredSticker.load(args.sticker_model)
    method = methods.make(args.method, **kw)
    prog, cb = _progress(f"{args.method} on {scene.name}")
    with prog:
        result = run_trials(scene, method, trials=args.trials, seed=args.seed, mode=args.start, progress=cb)
    print_summary(result)
    if args.json:
        _write_json(args.json, result)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="magsticker", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)

    sc = sub.add_parser("scene", help="scene files").add_subparsers(dest="scene_command", required=True)
    chk = sc.add_parser("check", help="print the parsed scene or what is wrong with it")
    chk.add_argument("scene", help="a scene file, or a shipped scene's name (paper-disc, ...)")
    chk.set_defaults(func=cmd_scene_check)

    loc = sub.add_parser("localize", help="localization trials in the fast simulated world")
    loc.add_argument("scene")
    loc.add_argument("--method", required=True, help="scan-1d, scan-2d, gauss-1d, gauss-2d, gauss-3d, gauss-3d-code (the authors' scripts: R = 7.5 mm on the approach axis), model")
    loc.add_argument("--trials", type=int, default=10)
    loc.add_argument("--seed", type=int, default=None, help="trial seed (default: the scene's seed)")
    loc.add_argument("--start", choices=("constant", "random"), default=None)
    loc.add_argument("--json", metavar="FILE")
    loc.add_argument("--fingertip", metavar="FILE", help="a fingertip calibration to apply (magsticker calibrate fingertip)")
    loc.add_argument("--sticker-model", metavar="FILE",
                     help="a registered sticker (magsticker register) for --method model")
    loc.set_defaults(func=cmd_localize)

    from .commands import register_all

    register_all(sub)
    return p


#: optional modules and the pip extra that brings each
EXTRAS = {"mujoco": "sim", "franky_sim": "sim", "franky": "franky", "panda_py": "panda", "mcap": "record",
          "magpylib": "reference", "adafruit_mlx90393": "adafruit", "adafruit_bus_device": "adafruit"}


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except MagstickerError as e:
        print(f"magsticker: error: {e}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as e:
        root = (e.name or "").split(".")[0]
        if root not in EXTRAS:
            raise
        print(f"magsticker: error: {root} is not installed; install it with: "
              f"pip install 'magsticker[{EXTRAS[root]}]'", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("magsticker: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
