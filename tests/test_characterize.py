"""Figure 2 on the simulated force stand has the paper's shapes."""

import numpy as np
import pytest

from magsticker.cli import main
from magsticker.physics.equations import bz_on_axis
from magsticker.repro import fig2 as characterize
from magsticker.units import MM


@pytest.fixture(scope="module")
def fig2():
    return characterize.run("paper-disc", trials=2)


def test_T2_about_20N_at_1mm_with_clear_hysteresis_alike_across_speeds(fig2):
    c = fig2["compression"]
    peaks = [v["force_at_1mm_N"] for v in c.values()]
    assert all(17.0 < p < 26.0 for p in peaks)  # about 20 N at 1 mm
    assert max(peaks) / min(peaks) < 1.05  # speeds alike: within 5 %
    assert all(v["force_loop_mJ"] > 0.5 for v in c.values())  # loading above unloading
    sig = [v["signal_at_1mm_uT"] for v in c.values()]
    assert np.ptp(sig) < 3.0  # signal at 1 mm alike within 3 uT (noise 3 uT per sample)


def test_signal_changes_most_over_0_to_20N_and_flattens_above(fig2):
    """Signal per newton, pooled over every loading sample of every speed and trial:
    at least 3x larger over 0-5 N than over 15 N and up (noise-free the ratio is ~10)."""
    rows = [np.column_stack([np.asarray(r[k]) for k in ("signal_uT", "force_N", "direction")])
            for c in fig2["compression"].values() for r in c["trials"]]
    sig, f, d = np.concatenate(rows).T
    load = d > 0
    slope = lambda m: np.polyfit(f[m], sig[m], 1)[0]
    lo, hi = slope(load & (f < 5)), slope(load & (f > 15))
    assert lo > 1.0 and lo > 3 * hi


def test_thickness_ordering_of_the_contact_signal(fig2):
    a = fig2["approach"]
    ch = {k: v["contact_change_uT"] for k, v in a.items()}
    assert ch["4"] > 3 * ch["2"] > 0  # T = 4 mm: larger change than T = 2 mm
    assert abs(ch["1"]) < 0.5 * ch["2"]  # T = 1 mm: almost none
    assert a["4"]["at_contact_uT"] > a["2"]["at_contact_uT"] > a["1"]["at_contact_uT"]


def test_approach_rises_steeply_roughly_like_eq2(fig2):
    for a in fig2["approach"].values():
        T = a["thickness_mm"] * MM
        g = np.concatenate([np.asarray(r["gap_mm"]) for r in a["trials"]]) * MM
        bz = np.concatenate([np.asarray(r["bz_uT"]) for r in a["trials"]])
        m = g > 1 * MM
        eq2 = bz_on_axis(g[m] + 2 * MM, 4000e-6, 10 * MM, T) * 1e6
        br = 4000e-6 * np.sum(bz[m] * eq2) / np.sum(eq2**2)  # least-squares Br of Eq. 2
        assert 3000e-6 < br < 5500e-6
        fit = eq2 * br / 4000e-6
        near = g[m] < 10 * MM
        assert np.sqrt(np.mean((bz[m][near] - fit[near]) ** 2)) < 0.1 * fit[near].mean()
        assert a["at_contact_uT"] > 20 * max(a["at_40mm_uT"], 1.0)  # steep rise from 40 mm


def test_characterize_command_writes_png_and_json(tmp_path, capsys):
    out = tmp_path / "fig"
    assert main(["characterize", "--trials", "1", "--out", str(out), "--json", str(tmp_path / "d.json")]) == 0
    text = capsys.readouterr().out
    assert "force at 1 mm" in text and "at 40 mm" in text
    assert (out / "fig2.png").stat().st_size > 10_000
    assert (tmp_path / "d.json").exists() and (out / "fig2.json").exists()
    assert main(["characterize", "--trials", "0"]) == 2


def test_figure_panels_label_the_contact_inset_and_show_every_speed(fig2):
    import matplotlib.pyplot as plt

    fig = characterize.figure(fig2)
    try:
        b, c, d = fig.axes[:3]
        (b_inset,) = b.child_axes
        assert b_inset.get_xlabel() and b_inset.get_ylabel()
        assert "2 trials each" in b.get_title()
        labels = [t.get_text() for t in d.get_legend().get_texts()]
        assert labels == [f"{v} mm/min" for v in (25, 50, 75, 100)]
        handles = d.get_legend().legend_handles
        assert len({h.get_color() for h in handles}) == 4
        assert len({h.get_linewidth() for h in handles}) == 4  # drawn widest first: all show
        (d_inset,) = d.child_axes
        assert len(d_inset.get_lines()) == 8 and d_inset.get_xlabel()  # force minus the slowest
        assert "25" in d_inset.get_ylabel()
    finally:
        plt.close(fig)
