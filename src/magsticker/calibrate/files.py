"""Versioned calibration files (JSON, human units), refused with a clear reason when
corrupt, of another version or kind, or for other hardware."""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import CalibrationError

VERSION = 1


def save(path, kind: str, payload: dict, quality: dict, force: bool = False) -> Path:
    """Write ``payload`` as a ``kind`` calibration. An existing file of better quality
    (smaller ``quality['score']``) is kept unless ``force``: never overwrite a good
    calibration with a worse one without being told to."""
    p = Path(path)
    if p.exists() and not force:
        try:
            old = load(p, kind)
        except CalibrationError:
            old = None
        if old is not None and old["quality"].get("score", float("inf")) < quality.get("score", float("inf")):
            raise CalibrationError(
                f"{p}: the existing {kind} calibration is better (score {old['quality']['score']:.4g} < "
                f"{quality['score']:.4g}); not overwritten (use --force to replace it)")
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps({"format": "magsticker-calibration", "kind": kind, "version": VERSION,
                             "payload": payload, "quality": quality}, indent=2))
    return p


def load(path, kind: str) -> dict:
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
    return data
