"""``magsticker demo pipette --baseline``: drops by fixed finger displacements without the
magnetic signal (`magsticker.tasks.baselines.pipette_fixed`).

The same world, rig, pipette, camera view (the same draws from the trial's seed), beaker,
dish and scoring (drop volumes from the bulb model) as the magnetic demo
(`magsticker.repro.demos.pipette`). Success as there: every size's drop volumes with a CV
within ``CV_TARGET`` and the sizes distinct.
"""

from __future__ import annotations

import numpy as np

from ....errors import MagstickerError
from ....sim.mujoco.magnetometer import WorldClock
from ....spec.perception import Perception
from ....tasks.baselines.pipette_fixed import FixedDropConfig, FixedDropResult, run_fixed_drops
from ....tasks.pipette import Drop, PipetteConfig, PipetteResult
from ..media import VideoRecorder
from ..pipette import CV_TARGET, _score, set_up
from ..results import Task, TrialResult
from ..wiring import DEFAULT_RIG, open_hand_around


def run_trial(trial_seed: int, recorder: VideoRecorder | None = None, rig_seed: int = DEFAULT_RIG,
              perception: Perception | None = None, config: FixedDropConfig | None = None) -> TrialResult:
    """One baseline trial on rig ``rig_seed`` (no video): the magnetic demo's set-up, then
    the fixed drops (``config``), scored as the magnetic demo scores its drops."""
    cfg = config or FixedDropConfig()
    w = set_up(trial_seed % (2**31), rig_seed, perception)
    try:
        open_hand_around(w.world, w.arm, w.gripper, w.mag, w.seen, w.pad_z)
    except MagstickerError as e:  # as the magnetic demo: the hand cannot go where the camera put it
        done = FixedDropResult(status="failed", reason=f"set-up: {e}")
    else:
        done = run_fixed_drops(w.arm, w.gripper, WorldClock(w.world), w.beaker_xy + w.seen - w.axis[:2],
                               w.dish_xy + w.seen - w.axis[:2], cfg)
    as_task = PipetteResult(status=done.status, reason=done.reason,
                            drops=[Drop(d.size, float("nan"), float("nan"), d.width, d.t_start, d.t_end)
                                   for d in done.drops], fills=list(done.fills))
    sizes = PipetteConfig().sizes[: len(cfg.displacements)]
    p = _score(PipetteConfig(sizes=sizes, drops=cfg.drops, drops_per_size=None), w.bulb, as_task)
    metrics: dict = {"drops_total": p.drops_total, "sizes_distinct": p.sizes_distinct}
    for k, size in enumerate(sizes):
        tag = f"{size * 1e6:.0f}uT"
        metrics[f"drop_volume_{tag}_mL"] = p.drop_volume_mean_mL[k]
        metrics[f"drop_volume_cv_{tag}_pct"] = p.drop_volume_cv_pct[k]
    vols = [v for vs in p.drop_volume_mL for v in vs]
    metrics["drop_volume_mL"] = float(np.mean(vols)) if vols else float("nan")
    success = (p.status == "ok" and p.sizes_distinct
               and all(np.isfinite(c) and c <= CV_TARGET for c in p.drop_volume_cv_pct))
    return TrialResult(p.status, bool(success), metrics, reason=p.reason)


TASK = Task("pipette-baseline", "fill a pipette and dispense five drops of each size by fixed finger "
            "displacements, no magnetic signal", run_trial,
            f"every size's drop volumes with a CV <= {CV_TARGET:.0f} % and the sizes distinct",
            headline=("drop_volume_15uT_mL", "drop_volume_30uT_mL", "drop_volume_50uT_mL", "drop_volume_cv_30uT_pct"),
            seconds_per_trial=20.0,
            versus=("sizes_distinct", "drop_volume_cv_15uT_pct", "drop_volume_cv_30uT_pct", "drop_volume_cv_50uT_pct",
                    "drop_volume_15uT_mL", "drop_volume_30uT_mL", "drop_volume_50uT_mL"))
