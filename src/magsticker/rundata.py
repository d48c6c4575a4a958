"""A run's results as data: one row per unit, in Parquet, under a folder.

Rows are written in parts as units land (``parts/part-NNNNN.parquet``), so an interrupted
run keeps what it finished; ``finish`` gathers them into ``results.parquet``. A row is a
flat dict of scalars (numbers, strings, None) and names its unit by ``key`` columns, so a
resumed run skips the units already there and no unit lands twice.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ._extras import require
from .errors import ConfigError

RESULTS = "results.parquet"
PARTS = "parts"


class RunStore:
    """The rows of one run under ``folder``.

    Args:
        folder: where ``results.parquet`` (and, during the run, ``parts/``) live.
        key: the columns that name a unit (e.g. ``("rig_seed", "trial_index")``).
        resume: continue a run found there; without it a folder holding results is refused.
        meta: what the run is (scene, method, settings); a resumed run must match it.
        flush_every: rows buffered before a part is written.
    """

    def __init__(self, folder: str | Path, key: tuple[str, ...], resume: bool = False,
                 meta: dict[str, Any] | None = None, flush_every: int = 50):
        self.folder, self.key, self.flush_every = Path(folder), key, flush_every
        self.meta = dict(meta or {})
        self._buffer: list[dict[str, Any]] = []
        self._part = 0
        existing = (self.folder / RESULTS).exists() or any((self.folder / PARTS).glob("*.parquet"))
        meta_file = self.folder / "run.json"
        if existing and not resume:
            raise ConfigError(f"--out {self.folder}: holds a run already; resume it with --resume "
                              f"{self.folder}, or choose another folder")
        if resume:
            if not meta_file.exists():
                raise ConfigError(f"--resume {self.folder}: no run there to resume (no run.json)")
            old = json.loads(meta_file.read_text())
            if old != json.loads(json.dumps(self.meta)):
                raise ConfigError(f"--resume {self.folder}: that run was {old}; this one is {self.meta}")
            self._part = len(list((self.folder / PARTS).glob("*.parquet")))
        self.folder.mkdir(parents=True, exist_ok=True)
        meta_file.write_text(json.dumps(self.meta, indent=1))

    def rows(self) -> list[dict[str, Any]]:
        """Every row written so far (results and parts), unit keys unique."""
        pq = require("pyarrow.parquet")
        files = sorted((self.folder / PARTS).glob("*.parquet"))
        if (self.folder / RESULTS).exists():
            files.insert(0, self.folder / RESULTS)
        seen: dict[tuple[Any, ...], dict[str, Any]] = {}
        for f in files:
            for row in pq.read_table(f).to_pylist():
                seen.setdefault(tuple(row[k] for k in self.key), row)
        for row in self._buffer:
            seen.setdefault(tuple(row[k] for k in self.key), row)
        return list(seen.values())

    def done(self) -> set[tuple[Any, ...]]:
        """The keys of the units already there."""
        return {tuple(r[k] for k in self.key) for r in self.rows()}

    def append(self, row: dict[str, Any]) -> None:
        self._buffer.append(row)
        if len(self._buffer) >= self.flush_every:
            self.flush()

    def flush(self) -> None:
        """Write the buffered rows as one part file."""
        if not self._buffer:
            return
        pa, pq = require("pyarrow"), require("pyarrow.parquet")
        (self.folder / PARTS).mkdir(exist_ok=True)
        path = self.folder / PARTS / f"part-{self._part:05d}.parquet"
        tmp = path.with_suffix(".tmp")
        pq.write_table(pa.Table.from_pylist(self._buffer), tmp)
        tmp.replace(path)  # a part is there whole or not at all
        self._part += 1
        self._buffer = []

    def finish(self) -> Path:
        """Gather every row into ``results.parquet`` (sorted by key) and remove the parts."""
        pa, pq = require("pyarrow"), require("pyarrow.parquet")
        self.flush()
        rows = sorted(self.rows(), key=lambda r: tuple(r[k] for k in self.key))
        out = self.folder / RESULTS
        tmp = out.with_suffix(".tmp")
        pq.write_table(pa.Table.from_pylist(rows), tmp)
        tmp.replace(out)
        for f in (self.folder / PARTS).glob("*.parquet"):
            f.unlink()
        return out
