"""The stream decoder: bytes in, frames and replies out in stream order, with counts of
what was dropped, corrupt, or out of order (split frames, flipped bits, garbage, restarts).
"""

from __future__ import annotations

import collections
from dataclasses import dataclass
from functools import lru_cache

from ...errors import ConfigError
from .commands import Reply, _parse_reply
from .frames import (
    _HALF_U32,
    _U32,
    _VERSION_BYTE,
    CRC_SIZE,
    HEADER_SIZE,
    MAX_SENSORS,
    READING_SIZE,
    REPLY_SIZE,
    REPLY_SYNC,
    RESTART_JUMP,
    SYNC,
    Frame,
    _parse,
    decode_settings,
)


@dataclass
class DecoderStats:
    """What a decoder has seen. Every byte is in a good frame, in a good reply or in
    ``garbage_bytes``."""

    frames: int = 0  #: good frames returned
    replies: int = 0  #: good command replies found between the frames (not garbage)
    dropped: int = 0  #: sequence gaps: frames the device sent that never arrived intact
    corrupt: int = 0  #: sync markers followed by a bad version, length or CRC
    out_of_order: int = 0  #: frames whose seq is not after the previous one (incl. duplicates)
    restarts: int = 0  #: the device's seq jumped far back: it restarted
    garbage_bytes: int = 0


class FrameDecoder:
    """Incremental decoder: feed it bytes as they arrive, get the good frames back.

    It searches for the sync marker, checks version, sensor count and CRC, and on a
    failure skips one byte and searches again, so a frame that follows garbage or a
    damaged frame is still found. Sequence numbers and device times come back unwrapped
    (monotonic across the u32 wrap); gaps count as dropped, steps back as out of order
    (a late frame stays counted in its gap too: serial links do not reorder, so a step
    back means duplication or a device bug). A jump back of more than ``RESTART_JUMP``
    is a device restart: the unwrapped seq continues by one, the device time restarts.

    Replies to commands (``3C C3``) between the frames are recognised by their own CRC
    and counted in ``stats.replies``, never as garbage or corruption. :meth:`feed` returns
    only the frames (and keeps the newest replies in :attr:`replies`);
    :meth:`feed_all` returns frames and replies in stream order.
    """

    def __init__(self, max_buffer: int = 1 << 16):
        self.stats = DecoderStats()
        self._buf = bytearray()
        self._max_buffer = max_buffer
        #: the newest replies :meth:`feed` and :meth:`flush` found (feed_all returns them instead)
        self.replies: collections.deque[Reply] = collections.deque(maxlen=64)
        self.reset_sequence()

    def reset_sequence(self) -> None:
        """Forget the last seq and device time (after a reconnect, the device may restart)."""
        self._last_raw_seq: int | None = None
        self._seq = -1
        self._last_raw_time = 0
        self._time = 0

    def feed(self, data: bytes) -> list[Frame]:
        """Bytes in, good frames out (oldest first); partial frames wait for more bytes."""
        return self._frames_only(self.feed_all(data))

    def feed_all(self, data: bytes) -> list[Frame | Reply]:
        """Bytes in, good frames and replies out, in the order they were sent."""
        self._buf += data
        return self._scan(final=False)

    def flush(self) -> list[Frame]:
        """End of stream: frames still in the buffer, the rest (a truncated frame) is garbage."""
        out = self._frames_only(self._scan(final=True))
        self.stats.garbage_bytes += len(self._buf)
        self._buf.clear()
        return out

    def _frames_only(self, items: list) -> list[Frame]:
        frames = [x for x in items if type(x) is Frame]
        if len(frames) < len(items):
            self.replies.extend(x for x in items if type(x) is Reply)
        return frames

    def _scan(self, final: bool) -> list[Frame | Reply]:
        buf = self._buf
        out: list = []
        pos, size, stats = 0, len(buf), self.stats
        rep = buf.find(REPLY_SYNC)  # the next reply marker; searched again once passed
        while True:
            if 0 <= rep < pos:
                rep = buf.find(REPLY_SYNC, pos)
            i = buf.find(SYNC, pos)
            if rep >= 0 and (i < 0 or rep < i):
                stats.garbage_bytes += rep - pos
                pos = rep
                if size - pos < REPLY_SIZE:
                    if not final:
                        break
                    reply = None
                else:
                    reply = _parse_reply(buf, pos)
                if reply is None:  # a marker in garbage, or a damaged reply: skip a byte
                    stats.garbage_bytes += 1
                    pos += 1
                    continue
                stats.replies += 1
                out.append(reply)
                pos += REPLY_SIZE
                continue
            if i < 0:
                keep = size - 1 if size > pos and buf[-1] in (SYNC[0], REPLY_SYNC[0]) else size
                stats.garbage_bytes += keep - pos
                pos = keep
                break
            stats.garbage_bytes += i - pos
            pos = i
            if size - pos < 4 and not final:
                break
            n = buf[pos + 3] if size - pos >= 4 else 0
            if buf[pos + 2:pos + 3] != _VERSION_BYTE or not 1 <= n <= MAX_SENSORS:
                stats.corrupt += 1
                stats.garbage_bytes += 1
                pos += 1
                continue
            length = HEADER_SIZE + READING_SIZE * n + CRC_SIZE
            if size - pos < length:
                if not final:
                    break
                frame = None
            else:
                frame = _parse(buf, pos, n)
            if frame is None or not _settings_ok(frame.settings_raw):
                stats.corrupt += 1
                stats.garbage_bytes += 1
                pos += 1
                continue
            out.append(self._unwrap(frame))
            pos += length
        del buf[:pos]
        if len(buf) > self._max_buffer:  # cannot happen with a valid stream; bounded anyway
            stats.garbage_bytes += len(buf)
            buf.clear()
        return out

    @property
    def pending(self) -> int:
        """Bytes waiting for the rest of a frame."""
        return len(self._buf)

    def _unwrap(self, f: Frame) -> Frame:
        stats = self.stats
        stats.frames += 1
        if self._last_raw_seq is None:
            self._last_raw_seq, self._seq = f.seq, f.seq
            self._last_raw_time = self._time = f.device_time_us
            return f
        step = (f.seq - self._last_raw_seq) % _U32
        if 0 < step < _HALF_U32:
            stats.dropped += step - 1
            self._seq += step
            self._last_raw_seq = f.seq
            seq = self._seq
        else:
            back = (_U32 - step) % _U32
            if back > RESTART_JUMP:  # the device restarted: continue the unwrapped count
                stats.restarts += 1
                self._seq += 1
                self._last_raw_seq = f.seq
                self._last_raw_time = self._time = f.device_time_us
                return Frame(self._seq, self._time, f.settings_raw, f.readings)
            stats.out_of_order += 1
            seq = self._seq - back
        dt = (f.device_time_us - self._last_raw_time) % _U32
        if dt >= _HALF_U32:
            dt -= _U32
        t = self._time + dt
        if seq == self._seq:
            self._last_raw_time, self._time = f.device_time_us, t
        return Frame(seq, t, f.settings_raw, f.readings)


@lru_cache(maxsize=256)
def _settings_ok(raw: bytes) -> bool:
    try:
        decode_settings(raw)
    except ConfigError:
        return False
    return True


