"""What a localization tells an observer (a live view) while it runs: a protocol only.

A `Localizer` with an ``observer`` calls it with every fit it makes, trusted or not, so a
view can draw the estimate as each pass lands. The observer must not change anything the
estimator uses; nothing here imports a viewer.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class FitObserver(Protocol):
    def on_fit(self, center: np.ndarray, covariance: np.ndarray | None, frame: np.ndarray, passes: int) -> None:
        """A fit of the sticker from ``passes`` passes, before the trust gate judges it.

        Args:
            center: (3,) face centre in the arm's frame, m.
            covariance: (3, 3) of ``center``, m^2, or None if the method has none.
            frame: (3, 3) the fitted sticker frame, columns u, v, n.
            passes: how many passes the fit used.
        """
