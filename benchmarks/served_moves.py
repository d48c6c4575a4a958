"""Where a plain franky client's blocking move leaves ``sim serve``'s FR3: the distance to the
target when ``move`` returns, and the robot time until it is within 5 um.

Run: ``python -m benchmarks.served_moves [--moves N] [--dynamics F] [--franky-sim-pd]
[--out DIR]``. Each move is 10 mm along z, alternately up and down. ``--franky-sim-pd``
measures franky-sim's own joint controller instead of magsticker's tracking.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from magsticker.sim.live.serve import start_serve
from magsticker.spec.scene import load_scene

from .runs import add_force_arg, occupied, refuse, write_result


def _settle_time(robot, target, t0: float, tolerance: float = 5e-6, limit: float = 3.0) -> float:
    """Robot time, s, from ``t0`` until the hand is within ``tolerance`` m of ``target``."""
    while True:
        s = robot.state
        t = s.time.to_sec() - t0
        if np.linalg.norm(np.array(s.O_T_EE.translation) - target) < tolerance or t > limit:
            return t


def measure(moves: int = 4, dynamics: float = 0.05, tracking: bool = True) -> dict:
    import franky

    with start_serve(load_scene("paper-disc"), engine="model", tracking=tracking) as srv:
        robot = franky.Robot(srv.host, realtime_config=franky.RealtimeConfig.Ignore,
                             relative_dynamics_factor=dynamics)
        at_return, settle = [], []
        for k in range(moves):
            target = np.array(robot.state.O_T_EE.translation) + [0.0, 0.0, 0.01 * (-1) ** k]
            robot.move(franky.CartesianMotion(franky.Affine(list(target), robot.state.O_T_EE.quaternion)))
            s = robot.state
            at_return.append(float(np.linalg.norm(np.array(s.O_T_EE.translation) - target)))
            settle.append(_settle_time(robot, target, s.time.to_sec()))
        srv.check()
    return {"tracking": tracking, "relative_dynamics": dynamics, "moves": moves,
            "at_return_mm": [e * 1e3 for e in at_return], "settle_s": settle}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--moves", type=int, default=4)
    ap.add_argument("--dynamics", type=float, default=0.05, help="franky's relative dynamics factor")
    ap.add_argument("--franky-sim-pd", action="store_true", help="franky-sim's own controller")
    ap.add_argument("--out", metavar="DIR", help="write served_moves.json here")
    add_force_arg(ap)
    args = ap.parse_args(argv)
    if bad := occupied("served_moves", args.out, ["served_moves.json"], args.force):
        return refuse(bad)
    r = measure(args.moves, args.dynamics, not args.franky_sim_pd)
    print(f"{'tracking' if r['tracking'] else 'franky-sim PD'}, dynamics {args.dynamics:g}: at return "
          f"max {max(r['at_return_mm']):.3f} mm; within 5 um after max {max(r['settle_s']):.3f} s robot time")
    if args.out:
        write_result(Path(args.out), "served_moves", r)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
