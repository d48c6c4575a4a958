"""One simulated localization trial drawn on a view, with the truth beside the estimate."""

from __future__ import annotations

import time

import numpy as np

from ..localize.base import Localization, Localizer
from ..robots.pose import Pose, facing_rotation
from ..spec.scene import Scene
from ..spec.sticker import user_view
from ..views import RerunView, log_localization, observe
from .fast_world import FastWorld
from .starts import start_offsets


def view_trial(scene: Scene, method: Localizer, view: RerunView, seed: int | None = None,
               mode: str | None = None, trials: int = 1, sticker: str | None = None) -> Localization:
    """The first trial of a run of ``trials`` (the same start and noise as in that run),
    drawn on ``view``: samples, pad path, each fit, the result and the truth (labelled)."""
    seed = scene.seed if seed is None else seed
    offset = start_offsets(scene, trials, seed, mode or scene.start.mode)[0]
    spec = scene.sticker(sticker)
    start = Pose(spec.center + spec.frame @ offset, facing_rotation(spec.normal))
    world = FastWorld(scene, trial_seed=seed * 100_003, start=start)
    view.sticker = user_view(spec)
    view.wall_offset = time.time() - world.arm.now()  # the host's clock at the simulation's start
    truth_c, truth_n = world.sticker_truth_in_arm_frame(spec.name)
    view.log_truth(truth_c, truth_n)
    arm, mag = observe(world.arm, world.magnetometer, view)
    view.look_at(arm.pose().position)
    view.log_pad(arm.now(), arm.pose())
    view.log_phase(f"{method.name}: start {np.round(offset * 1e3, 2).tolist()} mm from the sticker")
    method.observer = view
    try:
        loc = method.localize(arm, mag, user_view(spec))
    finally:
        method.observer = None
    log_localization(view, loc)
    return loc
