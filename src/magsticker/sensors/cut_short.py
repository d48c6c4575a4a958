"""Reading a recording whose recorder was killed before it wrote the file's summary.

The recorder writes complete chunks as it goes (sensors/recording.py), so such a file holds
every sample up to its last complete chunk; mcap's indexed reader refuses it for want of a
footer, so :func:`open_reader` falls back to reading the records in file order.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import IO, Any

from .._extras import require


class CutShortReader:
    """Reads a recording whose recorder was killed (no summary at its end, perhaps half a
    chunk): every metadata record and message up to the last complete chunk, in file order.
    The methods a replay uses of mcap's own reader; a file that is no MCAP at all raises."""

    def __init__(self, f: IO[bytes]) -> None:
        self._f = f

    def _records(self) -> Iterator[Any]:
        stream_reader = require("mcap.stream_reader").StreamReader
        self._f.seek(0)
        read = 0
        try:
            for record in stream_reader(self._f).records:
                read += 1
                yield record
        except Exception:  # the file ends inside a record: lengths, strings, a chunk cut short
            if read == 0:  # not even a header: no MCAP file
                raise

    def iter_metadata(self) -> list[Any]:
        metadata = require("mcap.records").Metadata
        return [r for r in self._records() if isinstance(r, metadata)]

    def iter_messages(self, topics: Iterable[str] | None = None) -> Iterator[tuple[None, Any, Any]]:
        records = require("mcap.records")
        channels: dict[int, Any] = {}
        for r in self._records():
            if isinstance(r, records.Channel):
                channels[r.id] = r
            elif isinstance(r, records.Message) and r.channel_id in channels:
                channel = channels[r.channel_id]
                if topics is None or channel.topic in topics:
                    yield None, channel, r


def open_reader(f: IO[bytes]) -> Any:
    """mcap's reader of ``f``, or a :class:`CutShortReader` if the file has no summary (its
    recorder was killed)."""
    reader = require("mcap.reader").make_reader(f)
    try:
        reader.get_summary()
    except Exception:  # no footer: the mcap package reads whatever bytes stand where it should be
        return CutShortReader(f)
    return reader
