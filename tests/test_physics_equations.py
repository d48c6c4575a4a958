"""The paper's equations (Eq. 2 to 4) against the exact kernel and against each other."""

from __future__ import annotations

import numpy as np
import pytest

from magsticker.physics import (
    Disc,
    bz_on_axis,
    dipole_moment_disc,
    distance_from_bz,
    gaussian,
    gaussian_jacobian,
    kernels,
    remanence_from_surface,
)
from magsticker.units import MU0

STICKERS = [(0.010, 0.001), (0.010, 0.002), (0.010, 0.004), (0.0075, 0.002)]  # (R, T) m


@pytest.mark.parametrize("radius, thickness", STICKERS)
def test_eq2_is_the_exact_field_on_the_axis(radius, thickness):
    br = 0.004  # T
    z = np.concatenate(([0.0], np.geomspace(1e-6, 0.05, 400)))  # above the face, m
    pts = np.column_stack((np.zeros_like(z), np.zeros_like(z), thickness / 2 + z))
    exact = kernels.cylinder_axial_B(pts, radius, thickness, br)[:, 2]
    eq2 = bz_on_axis(z, br, radius, thickness)
    assert np.all(np.abs(eq2 - exact) <= 1e-12 * np.abs(exact))


def test_eq2_falls_with_distance_and_gives_the_papers_numbers():
    # T = 2 mm, R = 10 mm, Br 3500..4500 uT: the surface field is about 400 uT
    bz0 = bz_on_axis(0.0, np.array([3500e-6, 4500e-6]), 0.010, 0.002)
    assert np.all((bz0 > 300e-6) & (bz0 < 500e-6))
    z = np.linspace(0, 0.05, 500)
    assert np.all(np.diff(bz_on_axis(z, 4000e-6, 0.010, 0.002)) < 0)
    # above 4 cm it is a few uT
    assert 1e-6 < bz_on_axis(0.04, 4000e-6, 0.010, 0.002) < 10e-6


@pytest.mark.parametrize("radius, thickness", STICKERS)
def test_eq3_inverts_eq2_on_the_face(radius, thickness):
    br = np.array([3500e-6, 4000e-6, 4500e-6])
    assert np.allclose(remanence_from_surface(bz_on_axis(0.0, br, radius, thickness), radius, thickness), br,
                       rtol=1e-14, atol=0)


def test_distance_from_bz_inverts_eq2():
    z = np.array([0.0005, 0.002, 0.01, 0.03])
    bz = bz_on_axis(z, 4000e-6, 0.010, 0.002)
    assert np.allclose(distance_from_bz(bz, 4000e-6, 0.010, 0.002), z, rtol=0, atol=1e-11)
    surface = bz_on_axis(0.0, 4000e-6, 0.010, 0.002)
    assert np.array_equal(distance_from_bz([2 * surface, 0.0, -1e-6], 4000e-6, 0.010, 0.002), [0.0, np.inf, np.inf])


def test_gaussian_and_its_jacobian():
    x = np.linspace(-0.03, 0.03, 61)
    params = np.array([400e-6, 0.002, 0.008, 80e-6])
    b = gaussian(x, *params)
    assert b.max() == pytest.approx(params[0] + params[3], rel=1e-4)  # peak at mu (on the grid)
    assert x[np.argmax(b)] == pytest.approx(params[1])
    assert gaussian(params[1] + params[2], *params) == pytest.approx(params[0] * np.exp(-0.5) + params[3])
    jac = gaussian_jacobian(x, *params)
    steps = np.array([1e-9, 1e-9, 1e-9, 1e-9])
    for k in range(4):
        dp = np.zeros(4)
        dp[k] = steps[k]
        numeric = (gaussian(x, *(params + dp)) - gaussian(x, *(params - dp))) / (2 * steps[k])
        assert np.allclose(jac[:, k], numeric, rtol=1e-6, atol=1e-9 * np.abs(numeric).max())


def test_disc_moment_formula_matches_the_object_and_the_far_field():
    m = dipole_moment_disc(4000e-6, 0.010, 0.002)
    assert m == pytest.approx(4000e-6 / MU0 * np.pi * 0.010**2 * 0.002, rel=1e-15)
    disc = Disc(0.010, 0.002, 4000e-6)
    assert disc.moment[2] == pytest.approx(m, rel=1e-15)
    # far on the axis: Bz -> mu0 m / (2 pi d^3), d from the disc's centre
    z = 0.5
    d = z + 0.002 / 2
    assert bz_on_axis(z, 4000e-6, 0.010, 0.002) == pytest.approx(MU0 * m / (2 * np.pi * d**3), rel=1e-3)
