"""The model fit's compiled kernels agree with each other and with the numpy forms they
replace, to the last bit where the fit's results depend on it."""

import numpy as np
import pytest

from magsticker.localize.model.fast_field import (
    DISC,
    RECT,
    RING,
    difference_columns,
    grid_misfit,
    residual,
    sensed_sets,
)
from magsticker.localize.model.start import project
from magsticker.units import MM, UT

SHAPES = [(DISC, 5 * MM, 1.5 * MM, 0.0), (RING, 3 * MM, 8 * MM, 1.5 * MM), (RECT, 20 * MM, 10 * MM, 1.5 * MM)]


def _samples(n=40, seed=0):
    """Pads 6 to 14 mm over a sticker at the origin (frame tilted a little), with velocities,
    chip offsets and per-sample chip orientations."""
    rng = np.random.default_rng(seed)
    pad = np.column_stack([rng.uniform(-15, 15, n), rng.uniform(-15, 15, n), rng.uniform(6, 14, n)]) * MM
    vel = rng.normal(0, 0.02, (n, 3))
    off = rng.normal(0, 1, (n, 3)) * MM
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    rot = np.repeat(q[None], n, 0)
    F, _ = np.linalg.qr(np.eye(3) + 0.05 * rng.normal(size=(3, 3)))
    F *= np.sign(np.diag(F))
    return pad, vel, off, rot, np.zeros(3), F, rng


@pytest.mark.parametrize("code", SHAPES)
def test_residual_and_difference_columns_repeat_the_numpy_forms_bit_for_bit(code):
    pad, vel, off, rot, origin, F, rng = _samples()
    n = len(pad)
    s0 = np.array([0.3 * MM, -0.2 * MM, 0.1 * MM, 0.02, -0.01, 0.015])
    steps = np.array([1e-6, 1e-6, 1e-6, 1e-5, 1e-5, 1e-5])
    sets = np.repeat(s0[None], 6, 0)
    sets[np.arange(6), np.arange(6)] += steps
    br, amb = 0.45, rng.normal(0, 50, (1, 3)) * UT
    meas, w = rng.normal(0, 100, (n, 3)) * UT, np.array([1.0, 2.0, 0.5]) / UT
    f_np = sensed_sets(pad, vel, off, rot, origin, F, np.vstack([s0[None], sets]), *code)

    f0, r = np.empty((n, 3)), np.full(3 * n + 1, 7.0)
    residual(pad, vel, off, rot, origin, F, s0, *code, br, amb, meas, w, f0, r)
    assert np.array_equal(f0, f_np[0])
    assert np.array_equal(r[:-1], ((br * f_np[0] + amb - meas) * w).ravel())
    assert r[-1] == 7.0  # the prior's row is the caller's

    J = np.zeros((3 * n, 8), order="F")
    cols = np.array([0, 1, 2, 3, 4, 7])
    difference_columns(pad, vel, off, rot, origin, F, s0, np.arange(6), np.diag(sets), *code, f0, br, steps, w,
                       J, cols, 6)
    want = (br * (f_np[1:] - f_np[0]) / steps[:, None, None] * w).transpose(1, 2, 0).reshape(3 * n, 6)
    assert np.array_equal(J[:, cols], want)
    assert np.array_equal(J[:, 6], (br * f_np[0] * w).ravel())  # the log remanence's column
    assert not J[:, 5].any()  # other columns untouched


@pytest.mark.parametrize("code", SHAPES)
def test_grid_misfit_ranks_as_the_projection(code):
    pad, _, off, rot, origin, F, rng = _samples(seed=1)
    sets = np.zeros((60, 6))
    sets[:, 0:3] = rng.uniform(-8, 8, (60, 3)) * MM
    sets[:, 2] -= 12 * MM  # deeper than the pads
    # the field of one candidate (remanence 0.4 T), an ambient and noise: that one fits best
    y = 0.4 * sensed_sets(pad, np.zeros_like(pad), off, rot, origin, F, sets[17:18], *code)[0]
    y = y + np.array([20.0, -30.0, 45.0]) * UT + rng.normal(0, 0.5, y.shape) * UT
    w = np.array([1.0, 1.0, 2.0]) / UT
    err = grid_misfit(pad, off, rot, origin, F, sets, *code, 0.5, y, w)
    f = 0.5 * sensed_sets(pad, np.zeros_like(pad), off, rot, origin, F, sets, *code)
    a, b, err_np = project(f, y, w)
    assert int(np.argmin(err)) == int(np.argmin(err_np)) == 17
    np.testing.assert_allclose(err, err_np, rtol=1e-9)
    np.testing.assert_allclose(a[17], 0.8, rtol=0.02)  # 0.4 T of the 0.5 T nominal


def test_grid_misfit_refuses_a_negative_remanence():
    pad, _, off, rot, origin, F, _ = _samples(seed=2)
    sets = np.zeros((2, 6))
    sets[:, 2] = -10 * MM
    w = np.ones(3) / UT
    y = -sensed_sets(pad, np.zeros_like(pad), off, rot, origin, F, sets[:1], *SHAPES[0])[0]  # upside down
    assert np.all(np.isinf(grid_misfit(pad, off, rot, origin, F, sets, *SHAPES[0], 1.0, y, w)))


def test_fit_time_bench_times_every_fit_block_both_ways(capsys):
    from benchmarks import fit_time

    assert fit_time.main(["--trials", "2"]) == 0
    out = capsys.readouterr().out
    wall, cpu = (float(out.split(" ms " + k)[0].split()[-1]) for k in ("wall clock", "CPU"))
    blocks = int(out.split(" fit blocks")[0].split()[-1])
    assert blocks >= 4 and 0 < cpu <= wall * 1.05  # a thread's CPU time never exceeds the wall clock
    assert "success 100.0 %" in out
