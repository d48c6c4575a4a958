"""Soft-sticker mechanics and the deformed sticker's field (magpylib as reference)."""

import magpylib as mp
import numpy as np
import pytest
from _field import chip_bz

from magsticker.errors import ConfigError
from magsticker.physics.mechanics import StickerMechanics, deformed_disc, settled_layers, squeezed_ring
from magsticker.units import MM, MM_PER_MIN, UT

R, BR = 10 * MM, 4000 * UT


def cycle(mech, speed, depth=1 * MM, rate=100.0):
    """Load to ``depth`` and unload at ``speed`` m/s, sampled at ``rate`` Hz: (delta, F, loading)."""
    n = int(round(depth / speed * rate))
    d = np.r_[np.linspace(0, depth, n + 1), np.linspace(depth, 0, n + 1)[1:]]
    mech.reset()
    f = np.array([mech.step(x, 1 / rate) for x in d])
    return d, f, np.arange(len(d)) <= n


def test_backbone_gives_20N_at_half_thickness_and_stiffens_beyond():
    m = StickerMechanics.disc(R, 2 * MM)
    assert m.force_static(1 * MM) == pytest.approx(20.0, abs=0.5)
    d = np.linspace(0, 1.4 * MM, 141)
    f = m.force_static(d)
    k = np.diff(f) / np.diff(d)
    assert np.all(k > 0) and np.all(np.diff(k) > 0)  # monotone, stiffening
    assert k[119] > 4 * k[29]  # tangent at 1.2 mm vs 0.3 mm
    assert m.force_static(1.4 * MM) > 2.5 * m.force_static(1 * MM)


def test_loading_above_unloading_and_alike_across_the_papers_speeds():
    m = StickerMechanics.disc(R, 2 * MM)
    peaks, mids = [], []
    for v in (25, 50, 75, 100):
        d, f, load = cycle(m, v * MM_PER_MIN)
        on_load = np.interp(0.7 * MM, d[load], f[load])
        on_unload = np.interp(0.7 * MM, d[~load][::-1], f[~load][::-1])
        assert on_load > 1.15 * on_unload  # clear hysteresis
        area = np.trapezoid(f[load], d[load]) - np.trapezoid(f[~load][::-1], d[~load][::-1])
        assert area > 0
        peaks.append(f.max())
        mids.append(on_load)
    assert max(peaks) / min(peaks) < 1.05  # nearly rate-independent over a 4x speed range
    assert peaks[-1] > peaks[0]  # but a little viscous: faster is stiffer


def test_history_reset_and_no_force_off_contact():
    m = StickerMechanics.disc(R, 2 * MM)
    cycle(m, 50 * MM_PER_MIN)
    m.reset()
    assert m.step(0.5 * MM, 1.0) == pytest.approx(
        StickerMechanics.disc(R, 2 * MM).step(0.5 * MM, 1.0))
    assert m.step(-1 * MM, 0.01) == 0.0
    with pytest.raises(ConfigError, match="thickness"):
        m.step(2 * MM, 0.01)


def test_settled_face_is_denser_and_stiffer_and_compresses_less():
    lay = settled_layers(0.3, 4, "bottom")
    assert np.all(np.diff(lay.stiffness) < 0) and np.all(np.diff(lay.magnetization) < 0)
    assert np.isclose(lay.magnetization.mean(), 1.0)
    strains = StickerMechanics.disc(R, 2 * MM, settling=0.3).layer_strains(0.5 * MM)
    assert np.all(np.diff(strains) > 0)  # top (particle-poor) slices compress most


def test_undeformed_pieces_are_the_disc():
    st = deformed_disc(R, 2 * MM, BR, 0.0)
    ref = mp.magnet.Cylinder(dimension=(2 * R, 2 * MM), polarization=(0, 0, BR), position=(0, 0, -1 * MM))
    assert chip_bz(st) == pytest.approx(ref.getB((0, 0, 2 * MM))[2], rel=1e-9)
    assert st.top_face == pytest.approx(0.0)


def test_compression_signal_rises_with_thickness_as_in_the_paper():
    rise = {}
    for t in (1 * MM, 2 * MM, 4 * MM):
        m = StickerMechanics.disc(R, t, settling=0.3)
        s0 = chip_bz(deformed_disc(R, t, BR, 0.0, m))
        rise[t] = chip_bz(deformed_disc(R, t, BR, t / 2, m)) - s0
    assert abs(rise[1 * MM]) < 5 * UT  # "almost no change"
    assert rise[2 * MM] > 10 * UT
    assert rise[4 * MM] > 3 * rise[2 * MM]


def test_rim_bulge_with_its_particles_would_make_the_signal_fall():
    m = StickerMechanics.disc(R, 2 * MM)
    s0 = chip_bz(deformed_disc(R, 2 * MM, BR, 0.0, m))
    s1 = chip_bz(deformed_disc(R, 2 * MM, BR, 1 * MM, m, lateral_flow=0.1))
    assert s1 < s0  # so the paper's rising signal means pores close, particles stay


def test_signal_per_newton_is_largest_below_20N():
    m = StickerMechanics.disc(R, 2 * MM, settling=0.3)
    d = np.linspace(0, 1.3 * MM, 27)
    s = np.array([chip_bz(deformed_disc(R, 2 * MM, BR, x, m)) for x in d])
    f = m.force_static(d)
    assert np.all(np.diff(s) > 0)
    low = np.interp(20, f, s) - s[0]
    high = np.interp(40, f, s) - np.interp(20, f, s)
    assert low > 2 * high  # same 20 N span, much less signal above 20 N


def test_pipette_ring_signal_falls_as_the_bulb_is_squeezed():
    ri, ro, h = 6.5 * MM, 8.5 * MM, 14 * MM
    gaps = np.linspace(12 * MM, 2 * (0.6 * MM + 2 * MM), 12)
    s = np.array([chip_bz(squeezed_ring(ri, ro, h, BR, g)) for g in gaps])
    first = chip_bz(squeezed_ring(ri, ro, h, BR, 2 * ro))
    assert np.all(np.diff(s) < 0)
    assert s[-1] - first < -50 * UT
    with pytest.raises(ConfigError, match="gap"):
        squeezed_ring(ri, ro, h, BR, 3 * MM)


def test_pipette_ring_flattened_alone_reads_higher_indented_it_reads_lower():
    """Flattening the bulb (thickness kept) moves the ring's flanks, whose field at the chip
    points back, away from the pad: the signal rises a little. Indenting the sleeve's wall
    takes the chip into the flanks' embrace and moves material from under it: the signal
    falls, more when the indented volume flows out sideways."""
    ri, ro, h = 6.5 * MM, 8.5 * MM, 14 * MM
    first = chip_bz(squeezed_ring(ri, ro, h, BR, 2 * ro))
    flat = chip_bz(squeezed_ring(ri, ro, h, BR, 2 * ro - 1 * MM, far_side_fixed=True))
    assert 0 < flat - first < 30 * UT
    kept, flowed = [], []
    for s in np.linspace(0.1, 1.4, 8) * MM:
        kept.append(chip_bz(squeezed_ring(ri, ro, h, BR, 2 * ro, indent=s, far_side_fixed=True)) - first)
        flowed.append(chip_bz(squeezed_ring(ri, ro, h, BR, 2 * ro, indent=s, lateral_flow=0.6,
                                            far_side_fixed=True)) - first)
    assert np.all(np.diff(kept) < 0) and np.all(np.diff(flowed) < 0)
    assert np.all(np.array(flowed) < np.array(kept))
    assert -400 * UT < flowed[-1] < -150 * UT


def test_squeezed_ring_far_side_fixed_puts_the_near_face_at_the_pad():
    ri, ro, h = 6.5 * MM, 8.5 * MM, 14 * MM
    st = squeezed_ring(ri, ro, h, BR, 2 * ro - 1.2 * MM, far_side_fixed=True, indent=0.3 * MM,
                       lateral_flow=0.6)
    assert st.top_face == pytest.approx(-1.5 * MM) and st.compression == pytest.approx(1.5 * MM)
    z = np.array([[p.position[2] + p.rotation[2, 2] * p.dimensions[2] / 2, p.position[2] - p.rotation[2, 2]
                   * p.dimensions[2] / 2] for p in st.pieces])
    assert z.max() <= st.top_face + 0.05 * MM  # nothing above the pad (bulges beside it, not on it)
    assert z.min() == pytest.approx(-2 * ro, abs=0.05 * MM)  # the far face held where it was
    # moment: what did not flow stays; 60 % of the indented volume moved to the bulges
    vol = sum(p.dimensions[0] * p.dimensions[2] * p.polarization[2] for p in st.pieces)
    ref = squeezed_ring(ri, ro, h, BR, 2 * ro - 1.2 * MM, far_side_fixed=True)
    vol0 = sum(p.dimensions[0] * p.dimensions[2] * p.polarization[2] for p in ref.pieces)
    assert vol == pytest.approx(vol0, rel=1e-9)
    with pytest.raises(ConfigError, match="indent"):
        squeezed_ring(ri, ro, h, BR, 2 * ro, indent=1.9 * MM)


def test_pieces_feed_the_projects_own_kernels():
    from magsticker.physics.magnets import Disc, Rect, Ring

    kinds = {"disc": Disc, "ring": Ring, "rect": Rect}
    pts = np.array([[0, 0, 2 * MM], [3 * MM, -2 * MM, 4 * MM]])
    for st in (deformed_disc(R, 2 * MM, BR, 0.8 * MM, StickerMechanics.disc(R, 2 * MM, settling=0.3),
                             lateral_flow=0.2),
               squeezed_ring(6.5 * MM, 8.5 * MM, 14 * MM, BR, 9 * MM)):
        ours = sum(kinds[p.shape](**p.kwargs()).field(pts) for p in st.pieces)
        from _field import sticker_field
        assert np.allclose(ours, sticker_field(st, pts), rtol=1e-6, atol=1e-10)


def test_indented_ring_signal_moves_smoothly_with_the_pad():
    """The sideways bulge follows the strip's edge between tiles: no step in the chip's
    signal as the pad goes in (one stepping from tile to tile made it jump by several uT,
    more than 0.1 mm of the squeeze's signal on a soft tube)."""
    ri, ro, h = 6.5 * MM, 8.5 * MM, 14 * MM
    for depth in (0.5 * MM, 2 * MM):
        s = np.linspace(0.3, 1.2, 181) * MM  # 5 um steps
        bz = np.array([chip_bz(squeezed_ring(ri, ro, h, BR, 2 * ro - 1 * MM, far_side_fixed=True, indent=x,
                                             lateral_flow=0.6, tiles_per_half_turn=48), depth) for x in s])
        kink = np.abs(np.diff(bz, 2)).max()  # a step shows as a spike of the second difference
        assert kink < 0.3 * UT, f"{kink / UT:.2f} uT kink in one 5 um step at {depth / MM} mm"
        assert np.all(np.diff(bz) < 0)  # it falls all the way as the pad goes in
