"""Localization trials in the fast simulated world, and their report (the localization JSON of docs/json.md).

Each trial: a fresh world of the same scene (same sticker, fingertip and robot; new
noise and repeatability), the arm placed at a start pose near the sticker as vision
would leave it, the method run through the `Arm` and `Magnetometer` interfaces with
the sticker as its user knows it (no position, no imperfection), then its estimate
compared with the truth expressed in the arm's own frame.
"""

from __future__ import annotations

import time

import numpy as np

from ..localize.base import Localization, Localizer
from ..localize.model import ModelLocalizer
from ..localize.model.bound import chip_noise, cramer_rao_bound
from ..robots.pose import Pose, facing_rotation
from ..spec.scene import Scene
from ..spec.sticker import user_view
from .fast_world import FastWorld
from .starts import start_offsets

AXES = ("u", "v", "n")


def run_trial(scene: Scene, method: Localizer, offset: np.ndarray, trial_seed: int,
              sticker_name: str | None = None, bound: bool = False) -> dict:
    """One trial's detail (the localization JSON's per-trial entry). ``bound``: with a `model`
    localization that succeeded, also ``crb_mm``, the Cramer-Rao bound of its scans at the
    truth (`localize.model.bound`)."""
    spec = scene.sticker(sticker_name)
    F = spec.frame
    start = Pose(spec.center + F @ offset, facing_rotation(spec.normal))
    world = FastWorld(scene, trial_seed=trial_seed, start=start)
    arm, mag = world.arm, world.magnetometer
    t0 = time.perf_counter()
    try:
        loc = method.localize(arm, mag, user_view(spec))
    except Exception as e:  # a method that raises has failed this trial; say why
        loc = Localization.refuse("failed", f"{type(e).__name__}: {e}", axes=method.axes)
    wall = time.perf_counter() - t0
    truth_c, truth_n = world.sticker_truth_in_arm_frame(spec.name)
    detail = {
        "start_mm": np.round((start.position) * 1e3, 4).tolist(),
        "start_offset_mm": np.round(offset * 1e3, 4).tolist(),
        "start_distance_mm": float(np.linalg.norm(offset) * 1e3),
        "truth_mm": np.round(truth_c * 1e3, 4).tolist(),
        "estimate_mm": [None if not np.isfinite(x) else round(float(x), 4) for x in loc.center * 1e3],
        "status": loc.status, "reason": loc.reason, "axes": list(loc.axes),
        "motion": {"path_mm": arm.total_path * 1e3, "time_s": arm.motion_time(), "moves": arm.moves},
        "compute_ms": [c * 1e3 for c in loc.compute_s],
        "wall_s": wall,
    }
    if loc.ok:
        d = F.T @ (loc.center - truth_c)
        err = {a: abs(float(d[i])) * 1e3 for i, a in enumerate(AXES) if a in loc.axes}
        err["overall"] = float(np.sqrt(sum(err[a] ** 2 for a in loc.axes)))
        if loc.normal is not None:
            cosang = np.clip(loc.normal @ truth_n / np.linalg.norm(loc.normal), -1, 1)
            detail["tilt_error_deg"] = float(np.degrees(np.arccos(cosang)))
        detail["error_mm"] = err
        if loc.covariance is not None:
            detail["sd_mm"] = (np.sqrt(np.clip(np.diag(F.T @ loc.covariance @ F), 0, None)) * 1e3).tolist()
        if loc.residual_rms is not None:
            detail["residual_rms_uT"] = loc.residual_rms * 1e6
        if bound and isinstance(method, ModelLocalizer) and loc.scans:
            crb = cramer_rao_bound(loc.scans, user_view(spec), truth_c, world.stickers[spec.name].remanence,
                                   world.ambient.field, scene.sensor.settings.conversion_time,
                                   chip_noise(scene.sensor.settings), method.config, method.geometry)
            detail["crb_mm"] = (crb * 1e3).tolist()
    for k, v in loc.extras.items():
        detail.setdefault(k, v)
    return detail


def summarize(scene: Scene, method: Localizer, details: list[dict], seed: int, mode: str) -> dict:
    ok = [d for d in details if d["status"] == "ok"]
    axes = ok[0]["axes"] if ok else list(method.axes)

    def mean_sd(v: np.ndarray) -> dict:
        if len(v) == 0:
            return {"mean": None, "sd": None}
        return {"mean": float(v.mean()), "sd": float(v.std(ddof=1)) if len(v) > 1 else 0.0}

    def stat(key):
        return mean_sd(np.array([d["error_mm"][key] for d in ok if key in d["error_mm"]]))

    err = {a: stat(a) for a in axes}
    ov = np.array([d["error_mm"]["overall"] for d in ok])
    err["overall"] = {**stat("overall"),
                      "p95": float(np.percentile(ov, 95)) if len(ov) else None,
                      "max": float(ov.max()) if len(ov) else None}
    tilts = np.array([d["tilt_error_deg"] for d in ok if "tilt_error_deg" in d])
    tilt = {"tilt_error_deg": mean_sd(tilts)} if len(tilts) else {}
    success = sum(1 for d in ok if d["error_mm"]["overall"] < 2.0) / max(len(details), 1)
    comp = [c for d in details for c in d["compute_ms"]]
    return {
        "scene": scene.name, "method": method.name, "start": mode, "trials": len(details),
        "seed": seed, "axes": axes, "error_mm": err, **tilt, "success_rate": success,
        "motion": {k: float(np.mean([d["motion"][k] for d in details])) for k in ("path_mm", "time_s", "moves")},
        "compute_ms": {"median": float(np.median(comp)) if comp else 0.0, "max": float(np.max(comp)) if comp else 0.0},
        "status_counts": {s: sum(1 for d in details if d["status"] == s) for s in ("ok", "not_found", "failed")},
        "trials_detail": details,
    }


def run_trials(scene: Scene, method: Localizer, trials: int = 10, seed: int | None = None,
               mode: str | None = None, offsets: np.ndarray | None = None, progress=None,
               sticker_name: str | None = None) -> dict:
    """Run ``trials`` localizations; returns the localization JSON (docs/json.md) as a dict."""
    seed = scene.seed if seed is None else seed
    mode = mode or scene.start.mode
    if offsets is None:
        offsets = start_offsets(scene, trials, seed, mode)
    details = []
    for i, off in enumerate(offsets):
        details.append(run_trial(scene, method, off, trial_seed=seed * 100_003 + i, sticker_name=sticker_name))
        if progress is not None:
            progress(i + 1, len(offsets))
    return summarize(scene, method, details, seed, mode)
