"""Figure 3's plot names everything it draws: each trial, the first contact, and the 20 N
baseline's final width (dotted line) and signal there (dot)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from magsticker.repro.fig3 import GraspPair, figure
from magsticker.units import MM, UT


def _pair(k: int) -> GraspPair:
    widths = np.linspace(12 * MM, 4 * MM, 50)
    magnetic = SimpleNamespace(widths=widths, signals=(300 + 10 * k + np.linspace(0, 90, 50)) * UT)
    return GraspPair(magnetic, None, 2.6 * MM, 401 * UT, None, 4.4 * MM, 3.0 * MM, 0.0)


def test_figure_3_legend_names_the_baseline_line_and_dot():
    import matplotlib.pyplot as plt

    fig = figure({"key": [_pair(0), _pair(1)], "glass_bottle": [_pair(0)]})
    try:
        for ax in fig.axes:
            labels = [t.get_text() for t in ax.get_legend().get_texts()]
            assert "first contact" in labels and "trial 1" in labels
            assert "20 N grasp: final width" in labels and "20 N grasp: Bz there" in labels
            handles = dict(zip(labels, ax.get_legend().legend_handles))
            assert handles["20 N grasp: final width"].get_linestyle() == ":"
            assert handles["20 N grasp: Bz there"].get_marker() == "o"
        assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()][:2] == ["trial 1", "trial 2"]
    finally:
        plt.close(fig)
