"""What every command shares: progress bars, JSON output, and argument checks.

Every command prints its results, writes JSON and figures where asked, and exits with
status 2 and a one-line reason on bad input.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np


def progress(description: str) -> tuple[Any, Callable[[int, int | None], None]]:
    """A rich progress bar; returns (context manager, callback(done, total))."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    prog = Progress(TextColumn(description), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                    transient=True)
    task = prog.add_task(description, total=None)

    def cb(done: int, total: int | None) -> None:
        prog.update(task, completed=done, total=total)

    return prog, cb


def write_json(path: str | Path, data: Any) -> None:
    """Write ``data`` as indented JSON (numpy arrays and scalars as lists and numbers)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(data, indent=2, default=json_default))
    print(f"wrote {p}")


def json_default(o: object) -> object:
    """``json.dumps`` default for numpy values."""
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(type(o).__name__)


def fingertip_geometry(path: str | None) -> Any:
    """The fingertip geometry of a calibration file, or None without one."""
    if not path:
        return None
    from ..calibrate.fingertip import FingertipCalibration

    return FingertipCalibration.load(path).geometry()
