"""Fingertip-calibrated sweeps: each rig's fingertip calibrated once, on the base scene.

A user calibrates a fingertip once (``magsticker calibrate fingertip``) and localizes with
it afterwards; so a sweep with ``fingertip = "calibrated"`` runs the calibration on each
rig of the base scene (its own sticker, from the rig's usual start 10 mm over the face),
keeps the file in ``DIR/fingertips/rig-SEED.json`` (a resumed run reuses it), and every
design on that rig localizes with the geometry read back from that file.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ..calibrate.fingertip import FingertipCalibration, calibrate_fingertip
from ..errors import CalibrationError
from ..executor import run_units
from ..sensors.geometry import FingertipGeometry
from ..sim.fast_world import FastWorld
from ..spec.scene import Scene
from ..spec.sticker import user_view

CALIBRATION_SEED = 7  #: the trial seed of every rig's calibration run
FOLDER = "fingertips"


@dataclass(frozen=True)
class CalibrationUnit:
    """One rig's fingertip calibration, written to ``path``."""

    scene: Scene
    rig_seed: int
    path: str


def calibrate_rig(u: CalibrationUnit) -> str:
    """Calibrate the fingertip of rig ``u.rig_seed`` in the fast world and write its file;
    returns "" or, when the calibration refuses the data, why (no file is written)."""
    scene = replace(u.scene, seed=u.rig_seed)
    world = FastWorld(scene, trial_seed=CALIBRATION_SEED)
    spec = scene.sticker()
    world.arm.move_to(spec.center + spec.normal * 0.01)
    try:
        cal = calibrate_fingertip(world.arm, world.magnetometer, user_view(spec))
    except CalibrationError as e:
        return str(e)
    cal.save(u.path, force=True)
    return ""


def rig_geometries(base: Scene, rig_seeds: list[int], folder: str | Path, jobs: int | None = None,
                   ray: str | None = None,
                   progress: Callable[[int, int], Any] | None = None) -> dict[int, FingertipGeometry | str]:
    """Each rig's calibrated fingertip geometry, calibrating the rigs without a file in
    ``folder/fingertips`` (on ``jobs`` processes or Ray) and reading every one back; for a
    rig whose calibration failed, the reason instead."""
    where = Path(folder) / FOLDER
    where.mkdir(parents=True, exist_ok=True)
    paths = {r: where / f"rig-{r}.json" for r in rig_seeds}
    todo = [CalibrationUnit(base, r, str(p)) for r, p in paths.items() if not p.exists()]
    failed = dict(zip((u.rig_seed for u in todo),
                      run_units(calibrate_rig, todo, jobs=jobs, ray=ray, progress=progress, chunksize=1),
                      strict=True))
    return {r: failed[r] if failed.get(r) else FingertipCalibration.load(p).geometry() for r, p in paths.items()}
