"""``magsticker demo pipette``: fill a pipette and dispense five drops at each of three
sizes (Fig. 9).

:func:`simulate_pipette` builds the MuJoCo world with the pipette (grip friction of
`wiring.grip_friction`, the world's bulb model and a beaker attached), sets the open hand
around the sleeve where the rig's camera fits it (`magsticker.sim.perception.see_cylinder`:
its axis from noisy depth points on the sleeve; the sleeve's height from the depth of the
table plus the pipette's catalogue), on the rig's arm, runs
`magsticker.tasks.pipette.run_pipette` once and scores the drop volumes from the bulb
model (each trial's liquid and tip drawn by `magsticker.sim.drops.draw_drop_physics`,
each drop varying). The paper has no baseline for this task, so none is run. Success: every size's drop
volumes with a CV within ``CV_TARGET`` and the sizes distinct (each mean above the one
before by more than their two sds).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import MagstickerError
from ...sim.drops import draw_drop_physics
from ...sim.fluids import ML, Beaker, PipetteBulb, attach_pipette, bulb_volume
from ...sim.mujoco.arm import MujocoArm
from ...sim.mujoco.hand import MujocoGripper
from ...sim.mujoco.magnetometer import MujocoMagnetometer
from ...sim.mujoco.world import MujocoWorld, build_world
from ...sim.perception import see_cylinder, see_plane
from ...spec.perception import Perception
from ...tasks.pipette import PipetteConfig, PipetteResult, run_pipette
from .media import VideoRecorder, observed, signal_figure
from .results import Task, TrialResult
from .wiring import DEFAULT_RIG, grip_friction, open_hand_around, rig, robot

BEAKER_OFFSET = np.array([0.10, 0.0])  #: m, the beaker's centre from the pipette's axis
DISH_OFFSET = np.array([0.10, -0.06])  #: m, the dish's centre from the pipette's axis
CV_TARGET = 15.0  #: %, the drop volume's coefficient of variation per size
TOWARD_CAMERA = np.array([0.0, -1.0])  #: the camera looks at the object from the robot's side
SLEEVE_RADIUS = 0.0085  #: m, the sleeve's catalogue radius
SLEEVE_MID_HEIGHT = 0.001 + 0.155 - 0.007  #: m, the sleeve's middle above the table (rack and pipette catalogue)
TABLE_VIEW = 0.04  #: m, the table's height is fitted on a patch this far from the pipette toward the camera


@dataclass
class PipetteTrial:
    """One run, scored from the world (human units).

    Attributes:
        status, reason: the task's.
        drop_volume_mL: per size, the volume of each of its drops.
        drop_volume_mean_mL, drop_volume_cv_pct: per size, their mean and CV (NaN when undefined).
        sizes_distinct: each size's mean drop exceeds the one before by more than their two sds.
        full_squeeze_change_uT: the signal change at the first full squeeze.
        drops_total: drops that fell from the tip, the whole run.
        drops_per_command: per size, the mean number of drops that fell per commanded drop.
        result: what the task did (for figures).
    """

    status: str
    reason: str
    drop_volume_mL: list[list[float]]
    drop_volume_mean_mL: list[float]
    drop_volume_cv_pct: list[float]
    sizes_distinct: bool
    full_squeeze_change_uT: float
    drops_total: int
    drops_per_command: list[float]
    result: PipetteResult


@dataclass
class PipetteSetUp:
    """One trial's pipette world before the task (the magnetic demo's and its baseline's):
    the rig's devices, the bulb with the trial's drop physics, the pipette's true axis (3,) m
    (scoring only), where the camera sees it (2,) m, the pad's height from the camera's depth,
    m, and the beaker's and dish's true centres (2,) m."""

    world: MujocoWorld
    arm: MujocoArm
    gripper: MujocoGripper
    mag: MujocoMagnetometer
    bulb: PipetteBulb
    axis: np.ndarray
    seen: np.ndarray
    pad_z: float
    beaker_xy: np.ndarray
    dish_xy: np.ndarray


def set_up(seed: int, rig_seed: int = DEFAULT_RIG, perception: Perception | None = None) -> PipetteSetUp:
    """The world of trial ``seed`` on rig ``rig_seed`` with its pipette, bulb and beaker, and
    what the camera (``perception``, default the rig's) sees of it."""
    rng = np.random.default_rng([seed, 0x919])
    world = build_world(objects=("pipette",), seed=seed)
    grip_friction(world)
    r = rig(rig_seed)
    arm, gripper, mag = robot(world, r, seed)
    spec = world.sticker_spec("pipette")
    axis = world.object_pose("pipette").position
    camera = perception or r.perception
    seen = see_cylinder(camera, axis[:2], SLEEVE_RADIUS, TOWARD_CAMERA, rng)
    pad_z = _table_height(camera, axis - [0, 0, 0.001], rng) + SLEEVE_MID_HEIGHT  # the table, plus the catalogue
    beaker_xy, dish_xy = axis[:2] + BEAKER_OFFSET, axis[:2] + DISH_OFFSET
    drops_rng = np.random.default_rng([seed, 0xD20])  # the trial's liquid and tip, and each drop
    bulb = attach_pipette(world, PipetteBulb(max_compression=spec.max_compression,
                                             full_volume=bulb_volume(spec.max_compression),
                                             physics=draw_drop_physics(drops_rng), rng=drops_rng),
                          Beaker(tuple(beaker_xy)))
    return PipetteSetUp(world, arm, gripper, mag, bulb, axis, seen, pad_z, beaker_xy, dish_xy)


def _table_height(camera: Perception, table_point: np.ndarray, rng: np.random.Generator) -> float:
    """The table's height, m: the centre of the plane the camera fits to a bare patch
    ``TABLE_VIEW`` toward it from ``table_point`` (3,) m (the true table under the pipette;
    the table is level, so the fit's tilt, poorly known on a small patch, is not used). A
    fit to many depth points, not one reading: the open hand's palm clears the pipette's
    top by about a millimetre, less than one reading's error."""
    patch = np.asarray(table_point, float) + np.r_[TOWARD_CAMERA * TABLE_VIEW, 0.0]
    return float(see_plane(camera, patch, np.array([0.0, 0.0, 1.0]), rng).point[2])


def simulate_pipette(seed: int, config: PipetteConfig | None = None, recorder: VideoRecorder | None = None,
                     rig_seed: int = DEFAULT_RIG, perception: Perception | None = None) -> PipetteTrial:
    """Build the world with the pipette, run the task once on rig ``rig_seed``, score it.

    Args:
        seed: the trial's seed (world, camera view, sensor noise).
        config: task settings.
        recorder: a `VideoRecorder` to attach, or None.
        rig_seed: the rig (arm errors, sensor, camera).
        perception: the camera (default the rig's).
    """
    cfg = config or PipetteConfig()
    w = set_up(seed, rig_seed, perception)
    if recorder is not None:
        recorder.attach(w.world, lookat=w.axis + [0.05, -0.03, 0.12], distance=0.5, azimuth=120, elevation=-20)
    try:
        open_hand_around(w.world, w.arm, w.gripper, w.mag, w.seen, w.pad_z)
    except MagstickerError as e:  # the hand cannot go where the camera put the pipette: a failed trial
        return _score(cfg, w.bulb, PipetteResult(status="failed", reason=f"set-up: {e}"))
    # the camera sees the beaker and the dish with the same error as the pipette
    task_arm, task_mag = observed(recorder, w.arm, w.mag)
    result = run_pipette(task_arm, w.gripper, task_mag, w.beaker_xy + w.seen - w.axis[:2],
                         w.dish_xy + w.seen - w.axis[:2], cfg)
    return _score(cfg, w.bulb, result)


def _score(cfg: PipetteConfig, bulb: PipetteBulb, result: PipetteResult) -> PipetteTrial:
    """Each drop's volume from the bulb model, per size: mean, CV, and whether the sizes differ."""
    vols = [[bulb.dispensed_since(d.t_start, d.t_end) / ML for d in result.drops if d.size == k]
            for k in range(len(cfg.sizes))]
    means = [float(np.mean(v)) if v else float("nan") for v in vols]
    cvs = [float(np.std(v, ddof=1) / np.mean(v) * 100) if len(v) > 1 and np.mean(v) > 0 else float("nan")
           for v in vols]
    # distinct: each size's mean drop exceeds the one before by more than their two sds
    sds = [float(np.std(v, ddof=1)) if len(v) > 1 else 0.0 for v in vols]
    distinct = all(v for v in vols) and all(means[i + 1] - means[i] > sds[i] + sds[i + 1]
                                            for i in range(len(vols) - 1))
    counts = [[sum(1 for t, _ in bulb.drops if d.t_start <= t < d.t_end) for d in result.drops if d.size == k]
              for k in range(len(cfg.sizes))]
    per_command = [float(np.mean(c)) if c else float("nan") for c in counts]
    return PipetteTrial(result.status, result.reason, vols, means, cvs, bool(distinct),
                        float(result.full_change * 1e6), len(bulb.drops), per_command, result)


def run_trial(trial_seed: int, recorder: VideoRecorder | None = None, rig_seed: int = DEFAULT_RIG,
              config: PipetteConfig | None = None, perception: Perception | None = None) -> TrialResult:
    """One demo trial on rig ``rig_seed``: :func:`simulate_pipette` with the fingertip MLX90393."""
    cfg = config or PipetteConfig()
    r = simulate_pipette(trial_seed % (2**31), cfg, recorder=recorder, rig_seed=rig_seed, perception=perception)
    metrics = {"full_squeeze_change_uT": r.full_squeeze_change_uT, "drops_total": r.drops_total,
               "sizes_distinct": r.sizes_distinct}
    for k, size in enumerate(cfg.sizes):
        tag = f"{size * 1e6:.0f}uT"
        metrics[f"drop_volume_{tag}_mL"] = r.drop_volume_mean_mL[k]
        metrics[f"drop_volume_cv_{tag}_pct"] = r.drop_volume_cv_pct[k]
        metrics[f"drops_per_{tag}"] = r.drops_per_command[k]
    vols = [v for vs in r.drop_volume_mL for v in vs]
    metrics["drop_volume_mL"] = float(np.mean(vols)) if vols else float("nan")
    success = (r.status == "ok" and r.sizes_distinct
               and all(np.isfinite(c) and c <= CV_TARGET for c in r.drop_volume_cv_pct))
    res = r.result
    events = [(d.t_start, f"drop {d.target * 1e6:+.0f} uT") for d in res.drops[:: max(int(cfg.drops), 1)]]
    events += [(t0, "fill") for t0, _ in res.fills[:1]]
    title = (f"pipette: {', '.join(str(int(n)) for n in cfg.drops_per_size)} drops a size on the squeeze curve"
             if cfg.drops_per_size is not None else "pipette: drops by scaled signal changes")
    trace = signal_figure(res.trace, f"{title}; Bx, By, Bz at the fingertip", events)
    return TrialResult(r.status, bool(success), metrics, reason=r.reason, trace=trace)


def _sizes_text(cfg: PipetteConfig) -> str:
    """What the sizes aim at, for titles."""
    sizes = ", ".join(f"{v * 1e6:.0f}" for v in cfg.sizes)
    if cfg.drops_per_size is None:
        return f"drops of {sizes} uT (scaled by the full squeeze) from the hold"
    counts = ", ".join(str(int(n)) for n in cfg.drops_per_size)
    return f"sizes {sizes} uT aiming at {counts} drops on the squeeze curve of the first fill"


_TAGS = [f"{v * 1e6:.0f}uT" for v in PipetteConfig().sizes]
TASK = Task("pipette", f"fill a pipette and dispense five drops of each size: {_sizes_text(PipetteConfig())} "
            "(Fig. 9)", run_trial,
            f"every size's drop volumes with a CV <= {CV_TARGET:.0f} % and the sizes distinct (each mean above "
            "the one before by more than their two sds)",
            headline=(*(f"drop_volume_{t}_mL" for t in _TAGS), f"drop_volume_cv_{_TAGS[1]}_pct",
                      *(f"drops_per_{t}" for t in _TAGS)), seconds_per_trial=25.0)
