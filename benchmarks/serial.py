"""Benchmarks of the serial path: decoding speed, loss through a pty, latency, fuzzing.

    python -m benchmarks.serial                # everything, default sizes
    python -m benchmarks.serial --only pty --pty-seconds 600 --pty-rate 1000

Prints a Markdown report (command, date, machine) with the figures it measured.
The decoder fuzz (`check_decoder`) is also what tests/test_protocol.py runs, fewer times.
"""

from __future__ import annotations

import argparse
import datetime
import platform
import sys
import threading
import time

import numpy as np

from magsticker.errors import SensorError
from magsticker.sensors.mlx90393 import MLX90393Settings
from magsticker.sensors.protocol import (
    SYNC,
    FrameDecoder,
    Reading,
    decode_frame,
    encode_frame,
    frame_length,
    frame_to_sample,
    frames_to_samples,
)

PAPER = MLX90393Settings()


def random_frames(n: int, n_sensors: int = 2, seq0: int = 0, seed: int = 0) -> list[bytes]:
    """``n`` valid frames with random words, seq ``seq0``.., 10 ms apart."""
    rng = np.random.default_rng(seed)
    words = rng.integers(0, 65536, (n, n_sensors, 4))
    return [encode_frame(seq0 + k, k * 10_000, PAPER,
                         [Reading(0, *map(int, words[k, j])) for j in range(n_sensors)])
            for k in range(n)]


# ---------------------------------------------------------------- fuzz

def fuzz_frames() -> list[bytes]:
    """The clean stream the fuzz mutates: 12 one-chip then 12 two-chip frames, seq 0..23."""
    return random_frames(12, 1, 0, seed=0) + random_frames(12, 2, 12, seed=1)


def mutate_stream(frames: list[bytes], ops) -> tuple[bytes, set[int]]:
    """Apply ``ops`` (kind, frame index, position, blob, n_bits) to the frames.

    Kinds: "flip" (1 to 3 bit flips: CRC-16/CCITT detects every such error), "cut"
    (truncate the frame), "insert" (bytes inside the frame), "garbage" (bytes after the
    frame, sometimes ending in a sync marker). Returns the stream and the indices of the
    frames left intact.
    """
    fr = [bytearray(f) for f in frames]
    damaged, extra = set(), {}
    for op, k, pos, blob, nbits in ops:
        f = fr[k]
        pos = pos % max(len(f), 1)
        if op == "flip" and f:
            for b in range(nbits):
                bit = (pos * 8 + b * 13) % (len(f) * 8)
                f[bit // 8] ^= 1 << (bit % 8)
            damaged.add(k)
        elif op == "cut":
            del f[pos:]
            damaged.add(k)
        elif op == "insert":
            f[pos:pos] = blob
            damaged.add(k)
        elif op == "garbage":
            extra[k] = extra.get(k, b"") + blob + (SYNC if blob[0] & 1 else b"")
    stream = b"".join(bytes(f) + extra.get(k, b"") for k, f in enumerate(fr))
    return stream, set(range(len(fr))) - damaged


def check_decoder(frames: list[bytes], ops, chunk: int, decoder_cls=FrameDecoder) -> None:
    """Decode the mutated stream in ``chunk``-byte pieces; AssertionError if the decoder
    delivers anything corrupt, misses an intact frame, or leaves a loss or a byte uncounted."""
    good = {decode_frame(f) for f in frames}
    stream, intact = mutate_stream(frames, ops)
    dec = decoder_cls()
    got = []
    for i in range(0, len(stream), chunk):
        got += dec.feed(stream[i:i + chunk])
    got += dec.flush()
    bad = [f for f in got if f not in good]
    assert not bad, f"corrupt frame delivered as good: {bad[0]}"
    seqs = [f.seq for f in got]
    missing = intact - set(seqs)
    assert not missing, f"intact frames not delivered: {sorted(missing)}"
    if seqs:
        span = max(seqs) - min(seqs) + 1
        assert dec.stats.dropped == span - len(set(seqs)), "a loss was not counted as dropped"
    good_bytes = sum(frame_length(f.n_sensors) for f in got)
    assert good_bytes + dec.stats.garbage_bytes == len(stream), "bytes not accounted for"


def mutation_strategy(n_frames: int):
    """Hypothesis strategy of (ops, chunk) for :func:`check_decoder`."""
    from hypothesis import strategies as st

    op = st.tuples(st.sampled_from(["flip", "flip", "cut", "insert", "garbage"]),
                   st.integers(0, n_frames - 1), st.integers(0, 35),
                   st.binary(min_size=1, max_size=40), st.integers(1, 3))
    return st.tuples(st.lists(op, max_size=6), st.integers(1, 64))


def run_fuzz(cases: int) -> dict:
    from hypothesis import HealthCheck, given, settings

    frames = fuzz_frames()
    count = [0]

    @settings(max_examples=cases, deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(mutation_strategy(len(frames)))
    def prop(m):
        count[0] += 1
        check_decoder(frames, *m)

    t = time.perf_counter()
    prop()
    return {"fuzz_cases": count[0], "fuzz_s": time.perf_counter() - t, "fuzz_failures": 0}


# ---------------------------------------------------------------- decode speed

def run_decode(n: int, chunk: int = 4096) -> dict:
    stream = b"".join(random_frames(n, 2))
    dec = FrameDecoder()
    t = time.perf_counter()
    frames = []
    for i in range(0, len(stream), chunk):
        frames += dec.feed(stream[i:i + chunk])
    dt = time.perf_counter() - t
    m = min(n, 20_000)
    t = time.perf_counter()
    for f in frames[:m]:
        frame_to_sample(f, 0.0)
    dt_one = time.perf_counter() - t
    t = time.perf_counter()
    per_chunk = chunk // frame_length(2)
    for i in range(0, n, per_chunk):
        frames_to_samples(frames[i:i + per_chunk], 0.0)
    dt_batch = time.perf_counter() - t
    assert len(frames) == n
    return {"decode_frames": n, "decode_frames_per_s": n / dt,
            "to_sample_one_by_one_per_s": m / dt_one, "to_sample_batched_per_s": n / dt_batch,
            "decode_and_convert_per_s": n / (dt + dt_batch)}


# ---------------------------------------------------------------- pty loss and latency

def device_main(rate_hz: float, seconds: float) -> int:
    """The virtual device as its own process (a microcontroller is another machine, so it
    must not share the reader's GIL). Prints ``port:`` and ``t0:``, writes frames for
    ``seconds``, keeps the port open until stdin closes, then prints its counts."""
    from magsticker.sim.live.virtual import VirtualSensorDevice

    rng = np.random.default_rng(0)
    earth = np.array([20e-6, -5e-6, 45e-6])
    src = lambda t: (earth + rng.normal(0, 1e-6, 3), 25.0, earth)
    # 1 kHz is beyond any allowed chip setting: the runs stress the transport and the
    # decoder; the frames carry the paper's settings.
    dev = VirtualSensorDevice(src, rate_hz=rate_hz, settings=PAPER).start()
    print(f"port: {dev.port}", flush=True)
    threading.Event().wait(0.05)
    print(f"t0: {dev.t0!r}", flush=True)
    threading.Event().wait(seconds)
    dev.stop_writing()
    print(f"done: {dev.seq} {dev.frames_written} {dev.frames_dropped}", flush=True)
    sys.stdin.read()
    dev.unplug()
    return 0


class _DeviceProcess:
    def __init__(self, rate_hz: float, seconds: float):
        import subprocess

        self.proc = subprocess.Popen(
            [sys.executable, "-m", "benchmarks.serial", "--device", str(rate_hz), str(seconds)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        self.port = self._field("port: ")

    def _field(self, prefix: str) -> str:
        line = self.proc.stdout.readline()
        if not line.startswith(prefix):
            raise RuntimeError(f"virtual device process said {line!r}, expected {prefix!r}")
        return line[len(prefix):].strip()

    def t0(self) -> float:
        return float(self._field("t0: "))

    def done(self) -> tuple[int, int, int]:
        return tuple(int(v) for v in self._field("done: ").split())

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.stdin.close()
            self.proc.wait(timeout=5)


def run_pty(seconds: float, rate_hz: float) -> dict:
    from magsticker.sensors.serial import SerialMagnetometer

    dev = _DeviceProcess(rate_hz, seconds)
    try:
        with SerialMagnetometer(dev.port, buffer=1 << 22) as mag:
            dev.t0()
            produced, written, tx_dropped = dev.done()
            ev, deadline = threading.Event(), time.monotonic() + 5.0
            while mag.stats.received < written and time.monotonic() < deadline:
                ev.wait(0.01)
            st = mag.stats
            seqs = [s.seq for s in mag.read_available()]
    finally:
        dev.close()
    # frames made before the reader opened the port are not lost by the link: pyserial
    # flushes the input buffer on open, as any host does; count from the first one seen
    first = min(seqs) if seqs else produced
    missing = produced - first - len(set(seqs))
    return {"pty_seconds": seconds, "pty_rate_hz": rate_hz, "pty_produced": produced,
            "pty_before_open": first, "pty_device_tx_dropped": tx_dropped,
            "pty_received": st.received, "pty_lost": missing, "pty_seq_gaps": st.dropped, "pty_corrupt": st.corrupt,
            "pty_garbage_bytes": st.garbage_bytes, "pty_overflowed": st.overflowed}


def run_latency(seconds: float, rate_hz: float, poll_s: float = 2e-4) -> dict:
    """Latency from a frame's scheduled creation on the device (t0 + device time, on the
    shared CLOCK_MONOTONIC) to its arrival stamp, and to a polling ``read_latest`` seeing it."""
    from magsticker.sensors.serial import SerialMagnetometer

    dev = _DeviceProcess(rate_hz, seconds)
    stamp_lat, seen_lat = [], []
    try:
        with SerialMagnetometer(dev.port) as mag:
            t0 = dev.t0()
            ev, end = threading.Event(), time.monotonic() + seconds
            last_seq = None
            while time.monotonic() < end:
                try:
                    s = mag.read_latest(max_age=1.0)
                except SensorError:  # nothing yet
                    ev.wait(poll_s)
                    continue
                if s.seq != last_seq:
                    seen = time.monotonic()
                    last_seq = s.seq
                    created = t0 + s.device_time
                    stamp_lat.append(s.t - created)
                    seen_lat.append(seen - created)
                ev.wait(poll_s)
            dev.done()
    finally:
        dev.close()
    a, b = np.array(stamp_lat) * 1e3, np.array(seen_lat) * 1e3
    return {"latency_rate_hz": rate_hz, "latency_samples": len(a),
            "latency_arrival_ms_p50": float(np.percentile(a, 50)),
            "latency_arrival_ms_p99": float(np.percentile(a, 99)),
            "latency_read_latest_ms_p50": float(np.percentile(b, 50)),
            "latency_read_latest_ms_p99": float(np.percentile(b, 99)),
            "latency_read_latest_ms_max": float(b.max()), "latency_poll_ms": poll_s * 1e3}


# ---------------------------------------------------------------- report

def environment() -> dict:
    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {"command": " ".join(["python -m benchmarks.serial"] + sys.argv[1:]),
            "date": datetime.datetime.now().isoformat(timespec="seconds"),
            "machine": platform.machine(), "cpu": cpu, "python": platform.python_version()}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", choices=["decode", "pty", "latency", "fuzz"], action="append")
    p.add_argument("--decode-frames", type=int, default=200_000)
    p.add_argument("--pty-seconds", type=float, default=60.0)
    p.add_argument("--pty-rate", type=float, default=1000.0)
    p.add_argument("--latency-seconds", type=float, default=10.0)
    p.add_argument("--latency-rate", type=float, default=100.0)
    p.add_argument("--fuzz-cases", type=int, default=100_000)
    p.add_argument("--device", nargs=2, type=float, metavar=("RATE_HZ", "SECONDS"),
                   help=argparse.SUPPRESS)  # internal: run the virtual device process
    a = p.parse_args(argv)
    if a.device:
        return device_main(*a.device)
    parts = a.only or ["decode", "pty", "latency", "fuzz"]
    res = environment()
    print("| key | value |\n|---|---|")
    for k, v in res.items():
        print(f"| {k} | {v} |", flush=True)
    runs = {"decode": lambda: run_decode(a.decode_frames),
            "pty": lambda: run_pty(a.pty_seconds, a.pty_rate),
            "latency": lambda: run_latency(a.latency_seconds, a.latency_rate),
            "fuzz": lambda: run_fuzz(a.fuzz_cases)}
    for part in parts:
        for k, v in runs[part]().items():
            print(f"| {k} | {v:.4g} |" if isinstance(v, float) else f"| {k} | {v} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
