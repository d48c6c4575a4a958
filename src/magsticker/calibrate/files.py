"""Versioned calibration files (JSON, human units): `save` writes one, never over a better
one unless forced; `load` reads one as a `CalibrationFile`, refused with a clear reason
(`CalibrationError`) when corrupt, of another version or of another kind."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import CalibrationError

VERSION = 1


@dataclass
class CalibrationFile:
    """A calibration file's contents: its ``kind``, the calibration's own ``payload`` table
    (human units, read by the calibration's ``load``) and its quality ``score`` (smaller is
    better; infinite if the file records none)."""

    kind: str
    payload: dict[str, Any]
    score: float


def save(path: str | Path, kind: str, payload: dict[str, Any], score: float, force: bool = False) -> Path:
    """Write ``payload`` as a ``kind`` calibration of quality ``score``. An existing file of
    better quality (a smaller score) is kept unless ``force``: never overwrite a good
    calibration with a worse one without being told to."""
    p = Path(path)
    if p.exists() and not force:
        try:
            old: CalibrationFile | None = load(p, kind)
        except CalibrationError:
            old = None
        if old is not None and old.score < score:
            raise CalibrationError(
                f"{p}: the existing {kind} calibration is better (score {old.score:.4g} < "
                f"{score:.4g}); not overwritten (use --force to replace it)")
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps({"format": "magsticker-calibration", "kind": kind, "version": VERSION,
                             "payload": payload, "quality": {"score": score}}, indent=2))
    return p


def load(path: str | Path, kind: str) -> CalibrationFile:
    """Read a ``kind`` calibration file written by `save`."""
    p = Path(path)
    try:
        data = json.loads(p.read_text())
    except OSError as e:
        raise CalibrationError(f"{p}: cannot be read ({e.strerror})") from None
    except json.JSONDecodeError as e:
        raise CalibrationError(f"{p}: is not valid JSON ({e.msg} at line {e.lineno})") from None
    if not isinstance(data, dict) or data.get("format") != "magsticker-calibration":
        raise CalibrationError(f"{p}: is not a magsticker calibration file")
    if data.get("kind") != kind:
        raise CalibrationError(f"{p}: is a {data.get('kind')!r} calibration, not a {kind!r} one")
    if data.get("version") != VERSION:
        raise CalibrationError(f"{p}: version {data.get('version')!r} is not supported (this is version {VERSION})")
    for key in ("payload", "quality"):
        if not isinstance(data.get(key), dict):
            raise CalibrationError(f"{p}: [{key}] is missing or not a table")
    return CalibrationFile(kind, data["payload"], data["quality"].get("score", float("inf")))
