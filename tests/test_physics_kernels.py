"""The exact field kernels against magpylib and against physics itself."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from magsticker.errors import ConfigError
from magsticker.physics import Dipole, Disc, MagnetGroup, Rect, Ring, kernels
from magsticker.units import MU0

magpy = pytest.importorskip("magpylib")

N_POINTS = 100_000
RTOL, ATOL = 1e-9, 1e-12  # T


@pytest.fixture(scope="module", autouse=True)
def _compiled():
    kernels.warmup()


def assert_field_close(b, ref, rtol=RTOL, atol=ATOL):
    """Per point: |b - ref| <= rtol |ref| or <= atol (T)."""
    err = np.linalg.norm(b - ref, axis=1)
    bound = np.maximum(rtol * np.linalg.norm(ref, axis=1), atol)
    bad = ~(err <= bound)
    assert not bad.any(), (
        f"{bad.sum()} of {len(b)} points off; worst error {err[bad].max():.3e} T "
        f"where |B| = {np.linalg.norm(ref, axis=1)[bad][np.argmax(err[bad])]:.3e} T"
    )


def _log_uniform(rng, lo, hi, n):
    return np.exp(rng.uniform(np.log(lo), np.log(hi), n))


def _cyl_to_xyz(rng, rho, z):
    phi = rng.uniform(0.0, 2 * np.pi, len(rho))
    return np.column_stack((rho * np.cos(phi), rho * np.sin(phi), z))


def cylinder_points(rng, radii, height, n=N_POINTS):
    """Points around coaxial cylinders of the given radii: bulk, axis, edges, surfaces, far."""
    h2 = height / 2
    rmax = max(radii)
    k = n // 6
    parts = [
        # bulk: inside and around
        _cyl_to_xyz(rng, rng.uniform(0, 2 * rmax, k), rng.uniform(-3 * h2 - rmax, 3 * h2 + rmax, k)),
        # on the axis, inside and out
        np.column_stack((np.zeros(k), np.zeros(k), rng.uniform(-5 * rmax, 5 * rmax, k))),
    ]
    for r in radii:
        m = k // len(radii)
        d = _log_uniform(rng, 1e-6, 1e-4, m)
        t = rng.uniform(0, 2 * np.pi, m)
        zs = rng.choice([-h2, h2], m)
        parts.append(_cyl_to_xyz(rng, r + d * np.cos(t), zs + d * np.sin(t)))  # near the rims
        d = _log_uniform(rng, 1e-6, 1e-4, m) * rng.choice([-1, 1], m)
        parts.append(_cyl_to_xyz(rng, r + d, rng.uniform(-h2, h2, m)))  # near the curved side
    d = _log_uniform(rng, 1e-6, 1e-4, k) * rng.choice([-1, 1], k)
    parts.append(_cyl_to_xyz(rng, rng.uniform(0, rmax, k), rng.choice([-h2, h2], k) + d))  # near faces
    u = rng.normal(size=(n - sum(len(p) for p in parts), 3))
    parts.append(u / np.linalg.norm(u, axis=1)[:, None] * _log_uniform(rng, 0.1, 10.0, len(u))[:, None])
    return np.ascontiguousarray(np.vstack(parts))


def cuboid_points(rng, sides, n=N_POINTS):
    """Points around a cuboid: bulk, centre axes, near edges and corners, near faces, far."""
    half = np.asarray(sides) / 2
    k = n // 5
    bulk = rng.uniform(-2, 2, (k, 3)) * half
    axes = np.zeros((k, 3))
    axis = rng.integers(0, 3, k)
    axes[np.arange(k), axis] = rng.uniform(-4, 4, k) * half[axis]
    # near an edge: two coordinates at +-half (plus a small offset), the third anywhere along it
    edge = rng.uniform(-1, 1, (k, 3)) * half
    along = rng.integers(0, 3, k)
    for j in range(3):
        rows = along != j
        off = _log_uniform(rng, 1e-6, 1e-4, rows.sum()) * rng.choice([-1, 1], rows.sum())
        edge[rows, j] = rng.choice([-1, 1], rows.sum()) * half[j] + off
    face = rng.uniform(-1, 1, (k, 3)) * half
    normal = rng.integers(0, 3, k)
    face[np.arange(k), normal] = rng.choice([-1, 1], k) * half[normal] + _log_uniform(
        rng, 1e-6, 1e-4, k
    ) * rng.choice([-1, 1], k)
    m = n - 4 * k
    u = rng.normal(size=(m, 3))
    far = u / np.linalg.norm(u, axis=1)[:, None] * _log_uniform(rng, 0.1, 10.0, m)[:, None]
    return np.ascontiguousarray(np.vstack((bulk, axes, edge, face, far)))


def random_rotation(rng):
    return Rotation.random(random_state=rng.integers(2**31)).as_matrix()


# ------------------------------------------------------------------ against magpylib
def test_disc_matches_magpylib_everywhere():
    rng = np.random.default_rng(1)
    radius, height, j = 0.010, 0.002, 1.2
    p = cylinder_points(rng, [radius], height)
    ref = magpy.magnet.Cylinder(dimension=(2 * radius, height), polarization=(0, 0, j)).getB(p)
    assert_field_close(kernels.cylinder_axial_B(p, radius, height, j), ref)


def test_ring_matches_magpylib_everywhere():
    rng = np.random.default_rng(2)
    ri, ro, height, j = 0.008, 0.013, 0.0015, 0.9
    p = cylinder_points(rng, [ri, ro], height)
    ref = magpy.magnet.CylinderSegment(dimension=(ri, ro, height, 0, 360), polarization=(0, 0, j)).getB(p)
    assert_field_close(kernels.ring_axial_B(p, ri, ro, height, j), ref)


def test_cuboid_matches_magpylib_everywhere():
    rng = np.random.default_rng(3)
    sides, j = (0.025, 0.008, 0.003), np.array([0.3, -0.2, 1.1])
    p = cuboid_points(rng, sides)
    ref = magpy.magnet.Cuboid(dimension=sides, polarization=j).getB(p)
    assert_field_close(kernels.cuboid_B(p, *sides, j), ref)


def test_dipole_matches_magpylib():
    rng = np.random.default_rng(4)
    m = np.array([0.02, -0.05, 0.3])
    p = rng.normal(size=(10_000, 3)) * 0.05
    ref = magpy.misc.Dipole(moment=m).getB(p)
    # magpylib uses CODATA mu0; ours is 4 pi 1e-7 (5.5e-10 apart)
    assert_field_close(kernels.dipole_B(p, m), ref, rtol=1e-9)


def test_on_axis_field_has_no_radial_part_and_edges_are_finite():
    radius, height = 0.01, 0.002
    z = np.linspace(-0.03, 0.03, 601)
    p = np.column_stack((np.zeros_like(z), np.zeros_like(z), z))
    b = kernels.cylinder_axial_B(p, radius, height, 1.0)
    assert np.all(b[:, :2] == 0.0) and np.all(np.isfinite(b))
    rim = np.array([[radius, 0.0, height / 2 + 1e-9], [radius + 1e-9, 0, height / 2]])
    assert np.all(np.isfinite(kernels.cylinder_axial_B(rim, radius, height, 1.0)))
    on_edge = np.array([[radius, 0.0, height / 2], [0.0, -radius, -height / 2]])
    assert np.all(kernels.cylinder_axial_B(on_edge, radius, height, 1.0) == 0.0)  # as magpylib
    # 1 to 100 nm from a rim: large (log singularity) but finite and exact
    rng = np.random.default_rng(15)
    d, t = _log_uniform(rng, 1e-9, 1e-7, 2000), rng.uniform(0, 2 * np.pi, 2000)
    p = _cyl_to_xyz(rng, radius + d * np.cos(t), height / 2 + d * np.sin(t))
    ref = magpy.magnet.Cylinder(dimension=(2 * radius, height), polarization=(0, 0, 1.0)).getB(p)
    b = kernels.cylinder_axial_B(p, radius, height, 1.0)
    assert np.all(np.linalg.norm(b, axis=1) > 1.0)  # the rim singularity, not a zero
    assert_field_close(b, ref, rtol=1e-6)  # both lose digits to cancellation this close
    sides = np.array([0.025, 0.008, 0.003])
    q = np.column_stack((rng.uniform(-0.01, 0.01, 2000), sides[1] / 2 + d * np.cos(t), sides[2] / 2 + d * np.sin(t)))
    ref = magpy.magnet.Cuboid(dimension=sides, polarization=(0, 0, 1.0)).getB(q)
    b = kernels.cuboid_B(q, *sides, np.array([0.0, 0.0, 1.0]))
    assert np.all(np.linalg.norm(b, axis=1) > 1.0)
    assert_field_close(b, ref, rtol=1e-6)


@pytest.mark.parametrize("shape", ["disc", "ring", "cuboid"])
def test_pose_kernels_match_magpylib_objects(shape):
    rng = np.random.default_rng(5)
    for _ in range(20):
        center = rng.uniform(-0.05, 0.05, 3)
        rot = random_rotation(rng)
        p = center + rng.normal(size=(5000, 3)) * 0.015
        orient = Rotation.from_matrix(rot)
        if shape == "disc":
            ours = kernels.disc_B_pose(p, center, rot, 0.01, 0.002, 0.5)
            ref = magpy.magnet.Cylinder(
                dimension=(0.02, 0.002), polarization=(0, 0, 0.5), position=center, orientation=orient
            ).getB(p)
        elif shape == "ring":
            ours = kernels.ring_B_pose(p, center, rot, 0.008, 0.013, 0.0015, 0.5)
            ref = magpy.magnet.CylinderSegment(
                dimension=(0.008, 0.013, 0.0015, 0, 360), polarization=(0, 0, 0.5), position=center, orientation=orient
            ).getB(p)
        else:
            j = rng.normal(size=3)
            ours = kernels.cuboid_B_pose(p, center, rot, 0.025, 0.008, 0.003, j)
            ref = magpy.magnet.Cuboid(dimension=(0.025, 0.008, 0.003), polarization=j, position=center,
                                      orientation=orient).getB(p)
        assert_field_close(ours, ref)


def test_summing_kernels_match_magpylib_collections():
    rng = np.random.default_rng(6)
    k = 7
    centers = rng.uniform(-0.01, 0.01, (k, 3))
    rots = np.array([random_rotation(rng) for _ in range(k)])
    radii, heights, pols = rng.uniform(5e-4, 0.01, k), rng.uniform(2e-4, 2e-3, k), rng.normal(size=k)
    sides, jloc = rng.uniform(5e-4, 0.01, (k, 3)), rng.normal(size=(k, 3))
    moments = rng.normal(size=(k, 3)) * 0.01
    p = rng.normal(size=(3000, 3)) * 0.02
    discs = magpy.Collection(*[
        magpy.magnet.Cylinder(dimension=(2 * radii[i], heights[i]), polarization=(0, 0, pols[i]),
                              position=centers[i], orientation=Rotation.from_matrix(rots[i]))
        for i in range(k)
    ])
    assert_field_close(kernels.discs_B_pose(p, centers, rots, radii, heights, pols), discs.getB(p))
    cubes = magpy.Collection(*[
        magpy.magnet.Cuboid(dimension=sides[i], polarization=jloc[i], position=centers[i],
                            orientation=Rotation.from_matrix(rots[i]))
        for i in range(k)
    ])
    assert_field_close(kernels.cuboids_B_pose(p, centers, rots, sides, jloc), cubes.getB(p))
    dips = magpy.Collection(*[magpy.misc.Dipole(moment=moments[i], position=centers[i]) for i in range(k)])
    assert_field_close(kernels.dipoles_B(p, centers, moments), dips.getB(p))


# ----------------------------------------------------------------------- pure physics
def _far_field_error(field, moment, distance, rng):
    """Largest |B - B_dipole| / |B_dipole| over 400 directions at ``distance`` (m)."""
    u = rng.normal(size=(400, 3))
    p = u / np.linalg.norm(u, axis=1)[:, None] * distance
    dip = kernels.dipole_B(p, moment)
    return np.max(np.linalg.norm(field(p) - dip, axis=1) / np.linalg.norm(dip, axis=1))


@pytest.mark.parametrize(
    "magnet",
    [
        Disc(0.010, 0.002, 0.4),
        Ring(0.008, 0.013, 0.0015, 0.4),
        Rect(0.025, 0.008, 0.003, 0.4),
    ],
    ids=["disc", "ring", "rect"],
)
def test_far_field_is_the_dipole_of_equal_moment(magnet):
    size = 0.013
    distances = size * np.array([10.0, 20.0, 40.0, 80.0])
    errs = [_far_field_error(magnet.field, magnet.moment, d, np.random.default_rng(7)) for d in distances]
    # the leading correction is the octupole: relative error ~ (size / distance)^2
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all(np.abs(ratios - 4.0) < 0.4), ratios
    assert errs[0] < 0.1  # already a good dipole at ten sizes


def test_ring_is_two_half_ring_segments():
    # magpylib's segment code is an independent closed form (not a difference of discs)
    rng = np.random.default_rng(8)
    ri, ro, h, j = 0.008, 0.013, 0.0015, 0.7
    p = rng.normal(size=(5000, 3)) * 0.015
    halves = sum(
        magpy.magnet.CylinderSegment(dimension=(ri, ro, h, a, a + 180), polarization=(0, 0, j)).getB(p)
        for a in (0, 180)
    )
    assert_field_close(kernels.ring_axial_B(p, ri, ro, h, j), halves, rtol=1e-7, atol=1e-12)
    outer_minus_inner = kernels.cylinder_axial_B(p, ro, h, j) - kernels.cylinder_axial_B(p, ri, h, j)
    assert_field_close(kernels.ring_axial_B(p, ri, ro, h, j), outer_minus_inner, rtol=1e-14, atol=1e-18)


def test_two_stacked_half_discs_are_one_disc():
    rng = np.random.default_rng(9)
    r, h, j = 0.01, 0.002, 0.4
    p = cylinder_points(rng, [r], h, n=20_000)
    p = p[np.abs(np.abs(p[:, 2]) - 0) > 1e-7]  # off the shared inner face's rim
    whole = kernels.cylinder_axial_B(p, r, h, j)
    top = kernels.disc_B_pose(p, np.array([0, 0, h / 4]), np.eye(3), r, h / 2, j)
    bottom = kernels.disc_B_pose(p, np.array([0, 0, -h / 4]), np.eye(3), r, h / 2, j)
    assert_field_close(top + bottom, whole, rtol=1e-9, atol=1e-13)


def test_stacked_cuboids_are_one_cuboid():
    rng = np.random.default_rng(10)
    sides, j = np.array([0.025, 0.008, 0.003]), np.array([0.1, 0.0, 0.4])
    p = rng.normal(size=(5000, 3)) * 0.01
    whole = kernels.cuboid_B(p, *sides, j)
    c = sides[0] / 4
    parts = kernels.cuboids_B_pose(
        p, np.array([[-c, 0, 0], [c, 0, 0]]), np.array([np.eye(3)] * 2),
        np.array([[sides[0] / 2, sides[1], sides[2]]] * 2), np.array([j, j]),
    )
    assert_field_close(parts, whole, rtol=1e-9, atol=1e-13)


def test_field_is_divergence_and_curl_free_outside():
    rng = np.random.default_rng(11)
    u = rng.normal(size=(200, 3))
    p = u / np.linalg.norm(u, axis=1)[:, None] * rng.uniform(0.02, 0.04, (200, 1))  # outside
    e = 1e-6
    for f in (
        lambda q: kernels.cylinder_axial_B(q, 0.01, 0.002, 1.0),
        lambda q: kernels.cuboid_B(q, 0.025, 0.008, 0.003, np.array([0.2, 0.3, 1.0])),
    ):
        jac = np.stack([(f(p + e * np.eye(3)[k]) - f(p - e * np.eye(3)[k])) / (2 * e) for k in range(3)], axis=2)
        scale = np.abs(jac).max(axis=(1, 2))
        div = np.trace(jac, axis1=1, axis2=2)
        curl = jac - jac.transpose(0, 2, 1)
        assert np.all(np.abs(div) < 1e-6 * scale)
        assert np.all(np.abs(curl).max(axis=(1, 2)) < 1e-6 * scale)


def test_long_cylinder_centre_field_is_its_polarization():
    # a long solenoid: B at the centre -> J (1 - R^2/(2 (h/2)^2) + ...)
    r, h, j = 0.001, 1.0, 1.3
    b = kernels.cylinder_axial_B(np.zeros((1, 3)), r, h, j)[0, 2]
    assert abs(b - j * (h / 2) / np.hypot(r, h / 2)) < 1e-14
    assert abs(b - j) < 3e-6 * j


# -------------------------------------------------------------------------- objects
def test_objects_equal_kernels_and_accept_single_points():
    rng = np.random.default_rng(12)
    rot, pos = random_rotation(rng), rng.uniform(-0.1, 0.1, 3)
    p = pos + rng.normal(size=(100, 3)) * 0.01
    disc = Disc(0.01, 0.002, 0.004, position=pos, rotation=rot)
    assert np.array_equal(disc.field(p), kernels.disc_B_pose(p, pos, rot, 0.01, 0.002, 0.004))
    assert disc.field(p[0]).shape == (3,) and np.array_equal(disc.field(p[0]), disc.field(p)[0])
    ring = Ring(0.008, 0.013, 0.0015, 0.004, position=pos, rotation=rot)
    assert np.array_equal(ring.field(p), kernels.ring_B_pose(p, pos, rot, 0.008, 0.013, 0.0015, 0.004))
    rect = Rect(0.025, 0.008, 0.003, 0.004, position=pos, rotation=rot)
    assert np.array_equal(rect.field(p), kernels.cuboid_B_pose(p, pos, rot, 0.025, 0.008, 0.003,
                                                               np.array([0, 0, 0.004])))
    assert disc.field(np.empty((0, 3))).shape == (0, 3)


def test_moments_volumes_and_groups():
    rot = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
    disc = Disc(0.01, 0.002, 0.4, rotation=rot)
    assert disc.volume == pytest.approx(np.pi * 1e-4 * 0.002, rel=1e-15)
    assert np.allclose(disc.moment, rot[:, 2] * 0.4 / MU0 * disc.volume, rtol=1e-15)
    ring = Ring(0.008, 0.013, 0.0015, 0.4)
    assert ring.volume == pytest.approx(np.pi * (0.013**2 - 0.008**2) * 0.0015)
    rect = Rect(0.025, 0.008, 0.003, [0.1, 0.0, 0.4], rotation=rot)
    assert np.allclose(rect.moment, rot @ [0.1, 0.0, 0.4] * rect.volume / MU0, rtol=1e-15)
    # a ring is a disc plus an opposite disc in the hole
    group = MagnetGroup([Disc(0.013, 0.0015, 0.4), Disc(0.008, 0.0015, -0.4)])
    p = np.random.default_rng(13).normal(size=(500, 3)) * 0.02
    assert_field_close(group.field(p), ring.field(p), rtol=1e-14, atol=1e-18)
    assert np.allclose(group.moment, ring.moment, rtol=1e-14)
    assert group.volume == pytest.approx(np.pi * (0.013**2 + 0.008**2) * 0.0015)
    dip = Dipole(ring.moment, position=(0.0, 0.0, 0.0))
    assert np.allclose(dip.field([0, 0, 1.0]), ring.field([0, 0, 1.0]), rtol=1e-4)


def test_group_of_every_kind_is_the_sum_of_its_members():
    rng = np.random.default_rng(16)
    rot = [random_rotation(rng) for _ in range(4)]
    members = [
        Disc(0.01, 0.002, 0.4, rng.normal(size=3) * 0.01, rot[0]),
        Ring(0.008, 0.013, 0.0015, -0.3, rng.normal(size=3) * 0.01, rot[1]),
        Ring(0.0, 0.005, 0.001, 0.2, rng.normal(size=3) * 0.01, rot[2]),
        Rect(0.025, 0.008, 0.003, [0.1, 0.2, 0.4], rng.normal(size=3) * 0.01, rot[3]),
        Dipole(rng.normal(size=3) * 0.01, rng.normal(size=3) * 0.01),
    ]
    group = MagnetGroup([members[0], MagnetGroup(members[1:3]), MagnetGroup([MagnetGroup(members[3:])])])
    p = rng.normal(size=(2000, 3)) * 0.03
    assert_field_close(group.field(p), sum(m.field(p) for m in members), rtol=1e-12, atol=1e-16)
    assert np.allclose(group.moment, sum(m.moment for m in members), rtol=1e-14)
    assert MagnetGroup([]).field(p).shape == p.shape and not MagnetGroup([]).field(p).any()


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: Disc(-0.01, 0.002, 0.4), "Disc.radius must be a positive number of metres; instead received -0.01"),
        (lambda: Disc(0.01, 0.0, 0.4), "Disc.thickness must be a positive number of metres; instead received 0.0"),
        (lambda: Disc(0.01, 0.002, float("nan")), "Disc.polarization must be a finite number of tesla; instead received nan"),
        (lambda: Disc(0.01, 0.002, "4000uT"), "Disc.polarization must be a finite number of tesla; instead received '4000uT'"),
        (lambda: Disc(True, 0.002, 0.4), "Disc.radius must be a positive number of metres; instead received True"),
        (lambda: Disc(0.01, 0.002, 0.4, position=(1, 2)), "Disc.position must be a sequence of 3 finite numbers in metres"),
        (lambda: Disc(0.01, 0.002, 0.4, rotation=np.diag([1, 1, -1])), "Disc.rotation must be None or a (3, 3) rotation matrix"),
        (lambda: Disc(0.01, 0.002, 0.4, rotation=2 * np.eye(3)), "Disc.rotation must be None or a (3, 3) rotation matrix"),
        (lambda: Ring(0.02, 0.013, 0.0015, 0.4), "Ring.inner_radius must be a number of metres, at least 0 and below Ring.outer_radius (0.013); instead received 0.02"),
        (lambda: Ring(-0.001, 0.013, 0.0015, 0.4), "Ring.inner_radius must be a number of metres, at least 0"),
        (lambda: Rect(0.025, -0.008, 0.003, 0.4), "Rect.width must be a positive number of metres; instead received -0.008"),
        (lambda: Rect(0.025, 0.008, 0.003, [0, 1]), "Rect.polarization must be a sequence of 3 finite numbers in tesla"),
        (lambda: Dipole([0, 0, np.inf]), "Dipole.moment must be a sequence of 3 finite numbers in A m^2"),
        (lambda: Disc(0.01, 0.002, 0.4).field(np.zeros((4, 2))), "Disc.field points must be an array of shape (3,) or (N, 3)"),
        (lambda: MagnetGroup([Disc(0.01, 0.002, 0.4), "disc"]), "MagnetGroup item 1 must be a Disc, Ring, Rect, Dipole or MagnetGroup; instead received 'disc'"),
    ],
)
def test_bad_input_is_refused_with_one_message_shape(make, message):
    with pytest.raises(ConfigError) as info:
        make()
    assert str(info.value).startswith(message), str(info.value)
    assert "; instead received " in str(info.value)


# ------------------------------------------------------------------ special function
def test_cel_reproduces_the_complete_elliptic_integrals():
    from scipy.special import ellipe, ellipk, elliprf, elliprj

    rng = np.random.default_rng(14)
    for m in np.concatenate((rng.uniform(0, 1, 200), [0.0, 1 - 1e-12, 1e-12])):
        kc = np.sqrt(1 - m)
        assert kernels.cel(kc, 1.0, 1.0, 1.0) == pytest.approx(ellipk(m), rel=1e-14)
        assert kernels.cel(kc, 1.0, 1.0, kc * kc) == pytest.approx(ellipe(m), rel=1e-14)
        for n in (-3.0, 0.5, 2.0):  # Pi(n, m); n > 1 is the principal value (p < 0 branch)
            pi_nm = elliprf(0, 1 - m, 1) + n / 3 * elliprj(0, 1 - m, 1, 1 - n)
            assert kernels.cel(kc, 1 - n, 1.0, 1.0) == pytest.approx(pi_nm, rel=1e-12)
        pair = kernels.cel_pair(kc, 1.0, 1.0, -1.0, 0.3, 1.0, 0.5)
        assert pair == (kernels.cel(kc, 1.0, 1.0, -1.0), kernels.cel(kc, 0.3, 1.0, 0.5))
    assert np.isnan(kernels.cel(0.0, 1.0, 1.0, 1.0))


def test_a_nan_input_gives_nan_and_returns():
    """Bulirsch's AGM stopped only on convergence, and NaN never converges: a NaN position
    (a sticker centre nobody knows yet) hung the ring's field forever. In a child process
    with a deadline, so a regression fails instead of hanging the suite."""
    import subprocess
    import sys

    code = (
        "import numpy as np\n"
        "from magsticker.physics import kernels\n"
        "p = np.array([[np.nan, 0.0, 0.01], [0.0, 0.0, 0.01]])\n"
        "ring = kernels.ring_B_pose(p, np.array([np.nan, 0.0, 0.0]), np.eye(3), 0.008, 0.013, 0.0015, 0.004)\n"
        "disc = kernels.disc_B_pose(p, np.zeros(3), np.eye(3), 0.01, 0.002, 0.004)\n"
        "assert np.all(np.isnan(ring)) and np.all(np.isnan(disc[0])) and np.all(np.isfinite(disc[1]))\n"
        "assert np.isnan(kernels.cel(np.nan, 1.0, 1.0, 1.0)) and np.isnan(kernels.cel(0.5, np.nan, 1.0, 1.0))\n"
        "assert all(np.isnan(kernels.cel_pair(np.inf, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0)))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr


# ------------------------------------------------------------------------ benchmark
def test_benchmark_contenders_compute_the_same_field():
    from benchmarks import field as bench

    report = bench.run(points=(1, 50), repeats=1, min_time=0.001)
    assert set(report["results"]) >= {"magsticker Disc.field", "magsticker kernels.disc_B_pose",
                                       "magpylib Cylinder.getB"}
    for res in report["results"].values():
        for n, r in res.items():
            assert r["max_dev_T"] < 1e-15 and r["s_per_call"] > 0 and r["points_per_s"] == n / r["s_per_call"]
    text = bench.format_report(report, "python -m benchmarks.field")
    assert "| magsticker Disc.field | 50 |" in text
