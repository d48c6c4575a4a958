"""A served simulation drawn on a view: its sticker's truth, the pad as the arm reports it,
and every field evaluation the virtual sensor measured (noise-free: the simulation's truth)."""

from __future__ import annotations

import time

from ...sensors.base import Sample
from ...spec.sticker import user_view
from ...views import RerunView
from .serve import LiveServe


class ServeView:
    """Call `update` now and then (a few times a second): it draws what happened since.

    Args:
        srv: the running simulation.
        view: the view to draw on (its clock: the host's monotonic clock, as the simulation's).
    """

    def __init__(self, srv: LiveServe, view: RerunView):
        self.srv, self.view = srv, view
        spec = srv.world.scene.stickers[0]
        view.sticker = user_view(spec)
        view.log_truth(*srv.world.truth.sticker_truth_in_arm_frame(spec.name))
        view.look_at(srv.history.pad_pose(time.monotonic()).position)
        view.log_phase("sim serve: the field drawn is the simulation's noise-free truth at the chip",
                       time.monotonic())
        self._k = srv.world.evaluations  #: the next evaluation to draw
        self.missed = 0  #: evaluations that left the world's log before they were drawn

    def update(self) -> None:
        """Draw the evaluations since the last call, and the pad's pose now."""
        world = self.srv.world
        end = world.evaluations
        evs = [world.evaluation(k) for k in range(self._k, end)]
        got = [e for e in evs if e is not None]
        self.missed += len(evs) - len(got)
        self._k = end
        if got:
            import numpy as np

            self.view.log_samples([Sample(t=e.t, field=e.field) for e in got],
                                  np.stack([e.pad_position for e in got]))
        now = time.monotonic()
        self.view.log_pad(now, self.srv.history.pad_pose(now))
