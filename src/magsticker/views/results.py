"""Results drawn on a view: a localization's estimate and outcome."""

from __future__ import annotations

from ..localize.base import Localization
from .geometry import frame_with_normal
from .rerun_view import RerunView


def log_localization(view: RerunView, loc: Localization) -> None:
    """The localization's outcome: its estimate (if any) and a log line."""
    if loc.ok:
        frame = None
        if loc.normal is not None and view.sticker is not None:
            frame = frame_with_normal(view.sticker.frame, loc.normal)
        view.log_estimate(loc.center, loc.covariance, frame, f"estimate ({loc.status})")
    view.log_phase(f"result: {loc.status}" + (f" ({loc.reason})" if loc.reason else ""))
