"""The paper's Figure 3: minimum-contact grasps against the hand's 20 N force grasp.

For the key, the glass bottle and the squeeze bottle (world/grasp.py), each trial grasps
once with the magnetic stop (contact/minimum_contact.py, detector chosen by name) and
once with the 20 N baseline in a fresh world with the same truth and noise seed, lifts,
and records the final widths, whether the object was held and whether it was crushed.
Figures in the JSON are means over trials (docs/json.md, "Contact JSON").

Each trial's object stands off the grasp centre along the closing axis by
``world.grasp.placement_offset(seed, trial)`` (uniform in +- ``PLACEMENT_HALF_WIDTH``,
1.75 mm; ``placement=0`` centres it), the same in both grasps. The default magnetic stop
is ``pinch`` (contact/minimum_contact.py) closing at 0.05 mm/s of width with the chip at
its full 240 Hz (DIG_FILT 4, OSR 0, the paper's filter), from 3 mm plus twice the
placement half-width above the expected width (where the object may first be touched).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..contact.minimum_contact import lead_start_margin, minimum_contact_grasp
from ..errors import ConfigError
from ..sim.grasp_world import OBJECTS, PLACEMENT_HALF_WIDTH, GraspWorld, placement_offset
from ..units import MM, UT

#: the paper's differences, magnetic minus baseline width, mm (Section V.B)
PAPER_DIFFERENCE_MM = {"key": 1.03, "glass_bottle": 1.31, "squeeze_bottle": 15.79}
#: the default magnetic stop's closing: speed m/s of width, chip rate Hz, margin m
PINCH_SPEED, PINCH_RATE_HZ, PINCH_MARGIN = 0.05e-3, 240.0, 3e-3


def default_options(detector: str, placement: float, lead: bool = False) -> dict:
    """Closing options of a detector for Figure 3 (``pinch``: slow, continuous, from far
    enough out for the placement spread; the others: their defaults). ``lead``: closings
    led by the sensing finger, from ``lead_start_margin`` above the expected width."""
    out = {"lead": True, "start_margin": lead_start_margin(placement)} if lead else {}
    if detector == "pinch":
        return {"speed": PINCH_SPEED, "rate_hz": PINCH_RATE_HZ,
                "start_margin": PINCH_MARGIN + 2 * placement,
                "detector_options": {"stride": 8},
                "placement_tolerance": placement, **out}  # the soft stop's travel: 2 x this + 1 mm
    return out


def grasp_pair(name: str, seed: int, trial: int, detector: str = "pinch", digital_filter: int = 4,
               rate_hz: float = 100.0, offset: float = 0.0, start_margin: float | None = None,
               **options) -> dict:
    """One magnetic grasp and one baseline grasp of object ``name`` standing ``offset`` m
    off the grasp centre; widths m, forces N."""
    w = GraspWorld(name, seed=seed, trial_seed=trial, digital_filter=digital_filter, rate_hz=rate_hz,
                   offset=offset)
    if start_margin is not None:
        options["start_width"] = w.object.width + start_margin
        options.setdefault("presence_margin", 0.6 * start_margin)
        options.setdefault("presence_rise", 5e-6)
    r = minimum_contact_grasp(w.gripper, w.magnetometer, w.object.width, detector=detector,
                              arm=w.arm, **options)
    om = w.outcome()
    b = GraspWorld(name, seed=seed, trial_seed=trial, digital_filter=digital_filter, rate_hz=rate_hz,
                   offset=offset)
    b.gripper.move(w.object.width + 0.012)
    b.gripper.grasp(b.object.width, speed=0.02, force=20.0, epsilon_inner=0.05, epsilon_outer=0.05)
    width_b = b.gripper.width()
    b.magnetometer.clear()
    bz_b = float(np.mean([b.magnetometer.read().field[2] for _ in range(10)]))
    ob = b.lift()
    return {"magnetic": r, "outcome_magnetic": om, "width_baseline": width_b, "bz_baseline": bz_b,
            "outcome_baseline": ob,
            # the sensing finger leads: it touches first, at an opening the closing sets
            "contact_width": (w.load.touched_width if options.get("lead") and np.isfinite(w.load.touched_width)
                              else w.load.contact_width),
            "pinch_width": w.object.width, "offset": offset}


def _pair_job(job: tuple) -> dict:
    name, seed, k, detector, digital_filter, rate, offset, opts = job
    return grasp_pair(name, seed, k, detector, digital_filter, rate, offset=offset, **opts)


def run(trials: int = 3, seed: int = 1, detector: str = "pinch", out: str | None = None,
        digital_filter: int = 4, rate_hz: float | None = None, progress=None,
        placement: float = PLACEMENT_HALF_WIDTH, objects_only=None, jobs: int = 1, lead: bool = False,
        **options) -> dict:
    """Figure 3 for every object (or those named in ``objects_only``); returns the contact
    JSON (plus per-trial detail). ``placement``: half-width of the objects' placement
    spread, m (0: centred). ``jobs``: grasp pairs run in that many processes (each pair is
    its own seeded world, so the result does not depend on it). Other keyword arguments go
    to ``minimum_contact_grasp`` and override the detector's defaults
    (:func:`default_options`)."""
    opts = default_options(detector, placement, lead)
    opts.update(options)
    rate = float(opts.pop("rate_hz", 100.0) if rate_hz is None else rate_hz)
    opts.pop("rate_hz", None)
    if int(jobs) < 1:
        raise ConfigError(f"jobs must be >= 1; got {jobs}")
    objects, pairs = {}, {}
    names = list(objects_only or OBJECTS)
    work = [(name, seed, k, detector, digital_filter, rate, placement_offset(seed, k, placement), dict(opts))
            for name in names for k in range(trials)]
    results = [None] * len(work)
    if int(jobs) == 1:
        for i, job in enumerate(work):
            results[i] = _pair_job(job)
            if progress:
                progress(i + 1, len(work))
    else:
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(max_workers=int(jobs)) as pool:
            futures = {pool.submit(_pair_job, job): i for i, job in enumerate(work)}
            for done, fut in enumerate(as_completed(futures), 1):
                results[futures[fut]] = fut.result()
                if progress:
                    progress(done, len(work))
    for name in names:
        rows = [r for job, r in zip(work, results) if job[0] == name]
        pairs[name] = rows
        wm = np.array([p["magnetic"].width for p in rows])
        wb = np.array([p["width_baseline"] for p in rows])
        objects[name] = {
            "width_magnetic_mm": float(wm.mean() / MM), "width_baseline_mm": float(wb.mean() / MM),
            "difference_mm": float((wm - wb).mean() / MM),
            "held": all(p["outcome_magnetic"].held for p in rows),
            "crushed": any(p["outcome_magnetic"].crushed for p in rows),
            "paper_difference_mm": PAPER_DIFFERENCE_MM[name],
            "within_target": bool(0.5 <= (wm - wb).mean() / MM / PAPER_DIFFERENCE_MM[name] <= 2.0),
            "held_baseline": all(p["outcome_baseline"].held for p in rows),
            "crushed_baseline": any(p["outcome_baseline"].crushed for p in rows),
            "grip_force_magnetic_N": float(np.mean([p["outcome_magnetic"].grip_force for p in rows])),
            "grip_force_baseline_N": float(np.mean([p["outcome_baseline"].grip_force for p in rows])),
            "contact_width_mm": float(rows[0]["contact_width"] / MM),
            "offsets_mm": [float(p["offset"] / MM) for p in rows],
            "first_contact_widths_mm": [float(p["contact_width"] / MM) for p in rows],
            "pinch_width_mm": float(rows[0]["pinch_width"] / MM),
            "held_trials": [bool(p["outcome_magnetic"].held) for p in rows],
            "grip_force_trials_N": [float(p["outcome_magnetic"].grip_force) for p in rows],
            "width_magnetic_trials_mm": [float(p["magnetic"].width / MM) for p in rows],
            "statuses": [p["magnetic"].status for p in rows],
            "reasons": [p["magnetic"].reason for p in rows],
        }
    result = {"objects": objects, "trials": int(trials), "seed": int(seed), "detector": detector,
              "sensor": {"digital_filter": digital_filter, "rate_hz": rate},
              "placement_half_width_mm": placement / MM, "lead": bool(opts.get("lead", False)),
              "closing_speed_mm_s": opts.get("speed", 0.004) / MM if detector != "step" else None}
    if out:
        Path(out).mkdir(parents=True, exist_ok=True)
        result["figure"] = str(plot(pairs, Path(out) / "fig3.png"))
    return result


def plot(pairs: dict, path: Path) -> Path:
    """Bz against gripper width per object (solid: the magnetic closing of trial 0; dotted
    vertical line and dot: the baseline's final width and signal there)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(pairs), figsize=(4.2 * len(pairs), 3.6))
    for ax, (name, rows) in zip(np.atleast_1d(axes), pairs.items()):
        for k, p in enumerate(rows):
            r = p["magnetic"]
            ax.plot(r.widths / MM, r.signals / UT, "-", lw=1.2, color=f"C{k}", label=f"trial {k + 1}")
            ax.axvline(p["width_baseline"] / MM, ls=":", color=f"C{k}")
            ax.plot(p["width_baseline"] / MM, p["bz_baseline"] / UT, "o", color=f"C{k}")
        ax.axvline(rows[0]["contact_width"] / MM, ls="--", color="grey", lw=0.8, label="first contact")
        ax.set_title(name.replace("_", " "))
        ax.set_xlabel("gripper width (mm)")
        ax.set_ylabel("Bz (uT)")
        ax.invert_xaxis()
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def markdown(result: dict) -> str:
    lines = ["| object | magnetic mm | baseline mm | difference mm | paper mm | held | crushed | "
             "force magnetic N | baseline held | baseline crushed |", "|---" * 10 + "|"]
    for name, o in result["objects"].items():
        lines.append(f"| {name} | {o['width_magnetic_mm']:.2f} | {o['width_baseline_mm']:.2f} | "
                     f"{o['difference_mm']:+.2f} | {o['paper_difference_mm']:+.2f} | {o['held']} | "
                     f"{o['crushed']} | {o['grip_force_magnetic_N']:.2f} | {o['held_baseline']} | "
                     f"{o['crushed_baseline']} |")
    return "\n".join(lines)
