"""The virtual sensor's rate on a loaded machine: frames, device time and counted drops in a
2 s read of ``sim sensor`` (or ``sim serve``), with N busy-loop processes beside it.

Run: ``python -m benchmarks.device_pacing [--engine firmware|model] [--serve] [--load N]
[--duration S] [--out DIR]``. Prints one line; ``--out`` writes ``device_pacing.json`` there.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from magsticker.sensors.serial import SerialMagnetometer
from magsticker.sim.live.firmware_device import make_device
from magsticker.sim.live.world import FixedPose, LiveWorld
from magsticker.sim.starts import start_pose
from magsticker.spec.scene import load_scene

from .runs import add_force_arg, occupied, refuse, write_result


def _device(scene, engine: str, serve: bool):
    """(device, stop) for a sensor alone or one that follows a served arm."""
    if serve:
        from magsticker.sim.live.serve import start_serve

        srv = start_serve(scene, engine=engine)
        return srv.device, srv.stop
    dev = make_device(LiveWorld(scene, FixedPose(start_pose(scene))), engine).start()
    return dev, dev.unplug


def measure(engine: str = "firmware", serve: bool = False, load: int = 2, duration: float = 2.0) -> dict:
    """Read the device for ``duration`` s with ``load`` busy processes running."""
    scene = load_scene("paper-disc")
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(load)]
    try:
        dev, stop = _device(scene, engine, serve)
        try:
            with SerialMagnetometer(dev.port) as mag:
                mag.read(timeout=5.0)
                mag.clear()
                t0, got = time.monotonic(), []
                while time.monotonic() - t0 < duration:
                    got += mag.read_available()
                    time.sleep(0.01)
                dropped = mag.stats.dropped
        finally:
            stop()
    finally:
        for p in busy:
            p.kill()
            p.wait()
    seq = np.array([s.seq for s in got])
    t_dev = np.array([s.device_time for s in got])
    return {"engine": engine, "serve": serve, "load": load, "duration_s": duration, "samples": len(got),
            "seq_span": int(seq[-1] - seq[0] + 1), "device_time_s": float(t_dev[-1] - t_dev[0]),
            "host_dropped": int(dropped), "device_skipped": int(dev.frames_late),
            "largest_device_step_ms": float(np.max(np.diff(t_dev)) * 1e3)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--engine", choices=("firmware", "model"), default="firmware")
    ap.add_argument("--serve", action="store_true", help="the sensor of sim serve (with franky-sim)")
    ap.add_argument("--load", type=int, default=2, help="busy-loop processes beside it")
    ap.add_argument("--duration", type=float, default=2.0, help="seconds read")
    ap.add_argument("--out", metavar="DIR", help="write device_pacing.json here")
    add_force_arg(ap)
    args = ap.parse_args(argv)
    if bad := occupied("device_pacing", args.out, ["device_pacing.json"], args.force):
        return refuse(bad)
    r = measure(args.engine, args.serve, args.load, args.duration)
    print(f"{'sim serve' if r['serve'] else 'sim sensor'} {r['engine']}, {r['load']} busy loops: "
          f"{r['samples']} samples in {r['duration_s']:g} s, seq span {r['seq_span']}, device time "
          f"{r['device_time_s']:.2f} s, dropped (counted) {r['host_dropped']}, largest step "
          f"{r['largest_device_step_ms']:.0f} ms")
    if args.out:
        write_result(Path(args.out), "device_pacing", r)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
