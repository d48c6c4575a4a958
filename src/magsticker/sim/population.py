"""Localization over a population of rigs: every accuracy figure as a distribution.

A rig is one draw of a scene's truth (sticker, placement, chip mounting, sensor, arm,
ambient), made from its rig seed: the scene with ``seed = rig_seed``. A unit is one trial
on one rig; its randomness comes from (rig seed, trial seed) only, so a run gives the same
rows on any number of workers. Each rig is summarized as ``run_trials`` summarizes a
scene; the population gives, per axis, the median, 90th-percentile and worst rig's mean
error. Rig seeds used to tune a method must be kept apart from those reported
(docs/notes/2026-12-24-rig-populations.md says which are which).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from ..executor import run_units
from ..localize import methods
from ..rundata import RunStore
from ..spec.scene import Scene
from ..spec.truth_profile import is_none, truth_profile
from .fast_world import FastWorld
from .starts import start_offsets
from .trials import AXES, run_trial, summarize

#: rig seeds from here on are for reporting; below it, for tuning and development
REPORT_RIG_SEED = 1000
#: the truth profile of a population when neither the command nor the scene names one
POPULATION_PROFILE = "typical"


def profiled(scene: Scene, name: str | None, population: bool) -> Scene:
    """``scene`` with the truth profile ``name``; None: the scene's own, or for a
    ``population`` of rigs the typical one if the scene names none."""
    if name is None:
        if not population or not is_none(scene.profile):
            return scene
        name = POPULATION_PROFILE
    return replace(scene, profile=truth_profile(name))


@dataclass(frozen=True)
class MethodSpec:
    """A localization method by name and keyword arguments, built where it runs."""

    name: str
    kwargs: dict[str, Any] = field(default_factory=dict)

    def make(self) -> Any:
        return methods.make(self.name, **self.kwargs)


@dataclass(frozen=True)
class _Unit:
    scene: Scene
    method: MethodSpec
    rig_seed: int
    offset: np.ndarray
    trial_seed: int
    sticker: str | None


def _run_unit(u: _Unit) -> dict:
    detail = run_trial(replace(u.scene, seed=u.rig_seed), u.method.make(), u.offset, u.trial_seed,
                       sticker_name=u.sticker)
    return {"rig_seed": u.rig_seed, **detail}


def rig_draw(scene: Scene, sticker: str | None = None) -> dict:
    """The truth one rig drew, in human units, for the record (never read by a method)."""
    w = FastWorld(scene)
    spec = scene.sticker(sticker)
    truth = w.stickers[spec.name]
    chip = w.sensor_truth.chip_in_pad
    nominal_depth = np.array([0.0, 0.0, -scene.sensor.depth])
    tilt = np.degrees(np.arccos(np.clip(truth.frame[:, 2] @ spec.frame[:, 2], -1.0, 1.0)))
    return {
        "sticker_remanence_uT": truth.remanence * 1e6,
        "sticker_face_offset_mm": np.round(spec.frame.T @ (truth.face_center - spec.center) * 1e3, 4).tolist(),
        "sticker_tilt_deg": float(tilt),
        "chip_offset_mm": np.round((chip.position - nominal_depth) * 1e3, 4).tolist(),
        "chip_gain_matrix": np.round(w.sensor_truth.gain_matrix, 5).tolist(),
        "ambient_uT": np.round(w.ambient.field * 1e6, 3).tolist(),
        "arm_offset_mm": np.round(w.arm_error.offset * 1e3, 4).tolist(),
        "arm_rotation_deg": np.round(Rotation.from_matrix(w.arm_error.rotation).as_rotvec(degrees=True), 4).tolist(),
        **profile_draw(w, spec.name),
    }


def profile_draw(w: FastWorld, name: str) -> dict:
    """What the world's truth profile drew, in human units (empty without a profile)."""
    truth = w.stickers[name]
    if truth.build is None:
        return {}
    b, s = truth.build, truth.spec
    out: dict[str, Any] = {
        "profile": w.scene.profile.name,
        "sticker_size_mm": {k: round(getattr(b.built, k) * 1e3, 4) for k in _SIZES[s.shape]},
        "sticker_dome_mm": round(b.dome * 1e3, 4),
        "neighbour_offset_mm": [np.round(s.frame.T @ (n.face_center - s.center) * 1e3, 3).tolist()
                                for n in w.neighbours],
    }
    if w.drift is not None:
        t = w.drift.temperature(np.array([0.0]))[0]
        out["chip_temperature_degC"] = round(float(t), 3)
    if w.interference is not None:
        out["mains_uT"] = round(float(np.linalg.norm(w.interference.mains)) * 1e6, 4)
        out["mains_hz"] = round(w.interference.mains_hz, 4)
    return out


_SIZES = {"disc": ("radius", "thickness"), "ring": ("inner_radius", "outer_radius", "thickness"),
          "rect": ("length", "width", "thickness")}


def population_stats(rig_summaries: list[dict], axes: list[str]) -> dict:
    """Per axis (and overall), the median, 90th-percentile and worst rig's mean error, mm."""
    out: dict[str, dict[str, float | None]] = {"median_rig": {}, "p90_rig": {}, "worst_rig": {}}
    for a in [*axes, "overall"]:
        v = np.array([r["error_mm"][a]["mean"] for r in rig_summaries
                      if r["error_mm"].get(a, {}).get("mean") is not None])
        out["median_rig"][a] = float(np.median(v)) if len(v) else None
        out["p90_rig"][a] = float(np.percentile(v, 90)) if len(v) else None
        out["worst_rig"][a] = float(v.max()) if len(v) else None
    return out


#: the columns that name a unit in a run's rows
UNIT_KEY = ("rig_seed", "trial_index")


def unit_row(detail: dict, trial_index: int, trial_seed: int) -> dict:
    """One trial as a flat row of a run's results (the full detail kept as JSON)."""
    err, sd = detail.get("error_mm", {}), detail.get("sd_mm") or [None] * 3
    row = {"rig_seed": int(detail["rig_seed"]), "trial_index": trial_index, "trial_seed": trial_seed,
           "status": detail["status"], "reason": detail["reason"],
           "motion_time_s": float(detail["motion"]["time_s"]), "wall_s": float(detail["wall_s"]),
           "compute_ms": float(sum(detail["compute_ms"])), "detail": json.dumps(detail)}
    for i, a in enumerate(AXES):
        row[f"error_{a}_mm"] = err.get(a)
        row[f"sd_{a}_mm"] = sd[i]
    row["error_overall_mm"] = err.get("overall")
    if "crb_mm" in detail:
        row.update({f"crb_{a}_mm": float(b) for a, b in zip(AXES, detail["crb_mm"], strict=True)})
    return row


@dataclass(frozen=True)
class PopulationRequest:
    """One population to run: a method on rigs of a scene, ``trials`` starts on each.

    ``rig_seeds`` None: the scene's own seed is the one rig (the result is then what
    :func:`~magsticker.sim.trials.run_trials` gives). ``seed``/``mode``: the trial seed and
    start mode (default: the scene's)."""

    scene: Scene
    method: MethodSpec
    rig_seeds: list[int] | None = None
    trials: int = 10
    seed: int | None = None
    mode: str | None = None
    sticker: str | None = None

    def units(self) -> list[_Unit]:
        seed = self.scene.seed if self.seed is None else self.seed
        offsets = start_offsets(self.scene, self.trials, seed, self.mode or self.scene.start.mode)
        rigs = [self.scene.seed] if self.rig_seeds is None else list(self.rig_seeds)
        return [_Unit(self.scene, self.method, r, off, seed * 100_003 + i, self.sticker)
                for r in rigs for i, off in enumerate(offsets)]

    def summarize(self, details: list[dict]) -> dict:
        """The localization JSON over ``details`` (this request's units, in order)."""
        scene, own = self.scene, self.rig_seeds is None
        seed = scene.seed if self.seed is None else self.seed
        mode = self.mode or scene.start.mode
        loc = self.method.make()
        result = summarize(scene, loc, [{k: v for k, v in d.items() if k != "rig_seed" or not own}
                                        for d in details], seed, mode)
        if own:
            return result
        rigs = []
        for r in self.rig_seeds or []:
            rig_scene = replace(scene, seed=r)
            s = summarize(rig_scene, loc, [d for d in details if d["rig_seed"] == r], seed, mode)
            rigs.append({"rig_seed": r, "error_mm": s["error_mm"], "success_rate": s["success_rate"],
                         "status_counts": s["status_counts"], "draw": rig_draw(rig_scene, self.sticker)})
        result["rigs"] = rigs
        result["population"] = population_stats(rigs, [a for a in AXES if a in result["axes"]])
        return result


def run_population(scene: Scene, method: MethodSpec, rig_seeds: list[int] | None = None, trials: int = 10,
                   seed: int | None = None, mode: str | None = None, jobs: int | None = 1,
                   progress: Any = None, sticker: str | None = None, ray: str | None = None,
                   store: RunStore | None = None) -> dict:
    """``trials`` localizations on each rig; the localization JSON over all trials, plus
    ``rigs`` (each rig's summary and draw) and ``population`` when more than the scene's own
    rig is asked (:class:`PopulationRequest`). Units run on ``jobs`` local processes or on
    Ray (``ray``); with a ``store`` every unit is a row of it as it lands, and the units
    already there are not run again."""
    req = PopulationRequest(scene, method, rig_seeds, trials, seed, mode, sticker)
    return req.summarize(_run(req.units(), trials, jobs, progress, ray, store))


def run_populations(requests: list[PopulationRequest], jobs: int | None = 1, progress: Any = None,
                    ray: str | None = None) -> list[dict]:
    """Each request's result, as :func:`run_population` gives it; all their units share one
    run of the executor (so a table of many small rows keeps every worker busy)."""
    per = [r.units() for r in requests]
    flat = run_units(_run_unit, [u for us in per for u in us], jobs=jobs, progress=progress, ray=ray)
    out, at = [], 0
    for req, us in zip(requests, per, strict=True):
        out.append(req.summarize(flat[at:at + len(us)]))
        at += len(us)
    return out


def _run(units: list[_Unit], trials: int, jobs: int | None, progress: Any, ray: str | None,
         store: RunStore | None) -> list[dict]:
    """Each unit's detail, in the order of ``units``: from the store where it is there, else run."""
    def key(k: int) -> tuple[int, int]:
        return (units[k].rig_seed, k % trials)

    have: dict[tuple[int, int], dict] = {}
    if store is not None:
        have = {(r["rig_seed"], r["trial_index"]): json.loads(r["detail"]) for r in store.rows()}
    todo = [k for k in range(len(units)) if key(k) not in have]

    def landed(j: int, detail: dict) -> None:
        k = todo[j]
        if store is not None:
            store.append(unit_row(detail, k % trials, units[k].trial_seed))

    fresh = run_units(_run_unit, [units[k] for k in todo], jobs=jobs, progress=progress, ray=ray,
                      on_result=landed)
    have.update({key(k): d for k, d in zip(todo, fresh, strict=True)})
    if store is not None:
        store.finish()
    return [have[key(k)] for k in range(len(units))]
