"""Analytic proxies against independent oracles: exact signed distance functions written here from the shapes'
definitions, the Lagrange optimality condition and dense surface sampling for the ellipsoid, and sign changes of
the implicit function sampled along each ray."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from toonprep.errors import ToonprepError
from toonprep.geometry.proxies import (
    Box,
    Capsule,
    Cylinder,
    Ellipsoid,
    Plane,
    Sphere,
    fit_box,
    fit_capsule,
    fit_cylinder,
    fit_ellipsoid,
    fit_plane,
    fit_sphere,
)

RNG = np.random.default_rng(7)
ROTATION = Rotation.from_euler("xyz", [0.3, -0.7, 1.1]).as_matrix()


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


# --- exact signed distance functions (oracles) -------------------------------------------------------------------


def sdf_sphere(p, c, r):
    return np.linalg.norm(p - c, axis=1) - r


def sdf_capsule(p, c, axis, h, r):
    s = np.clip((p - c) @ axis, -h, h)
    return np.linalg.norm(p - c - s[:, None] * axis, axis=1) - r


def sdf_cylinder(p, c, axis, h, r):
    along = (p - c) @ axis
    across = np.linalg.norm(p - c - along[:, None] * axis, axis=1)
    d = np.column_stack([across - r, np.abs(along) - h])
    return np.minimum(d.max(axis=1), 0.0) + np.linalg.norm(np.maximum(d, 0.0), axis=1)


def sdf_box(p, c, half, rotation, r):
    q = np.abs((p - c) @ rotation) - (half - r)
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0) - r


def sdf_plane(p, c, n):
    return (p - c) @ n


CASES = {
    "sphere": (Sphere([0.2, -0.1, 0.3], 0.8), lambda p: sdf_sphere(p, np.array([0.2, -0.1, 0.3]), 0.8)),
    "capsule": (Capsule([0.1, 0.0, -0.2], ROTATION[:, 0], 0.6, 0.35),
                lambda p: sdf_capsule(p, np.array([0.1, 0.0, -0.2]), ROTATION[:, 0], 0.6, 0.35)),
    "capsule-ball": (Capsule([0.0, 0.0, 0.0], [0, 0, 1], 0.0, 0.5),
                     lambda p: sdf_sphere(p, np.zeros(3), 0.5)),
    "cylinder": (Cylinder([0.0, 0.1, 0.0], ROTATION[:, 1], 0.5, 0.4),
                 lambda p: sdf_cylinder(p, np.array([0.0, 0.1, 0.0]), ROTATION[:, 1], 0.5, 0.4)),
    "box": (Box([0.1, 0.2, 0.0], [0.6, 0.4, 0.3], ROTATION),
            lambda p: sdf_box(p, np.array([0.1, 0.2, 0.0]), np.array([0.6, 0.4, 0.3]), ROTATION, 0.0)),
    "rounded-box": (Box([0.1, 0.2, 0.0], [0.6, 0.4, 0.3], ROTATION, radius=0.15),
                    lambda p: sdf_box(p, np.array([0.1, 0.2, 0.0]), np.array([0.6, 0.4, 0.3]), ROTATION, 0.15)),
    "plane": (Plane([0.0, 0.0, 0.2], ROTATION[:, 2]),
              lambda p: sdf_plane(p, np.array([0.0, 0.0, 0.2]), ROTATION[:, 2])),
}


def query_points(n=4000):
    """Random points inside and outside, plus points on the symmetry axes and planes, and the centre."""
    random = RNG.normal(size=(n, 3)) * 0.7
    axes = np.concatenate([np.eye(3) * s for s in (0.05, 0.3, 0.55, 1.2, -0.2, -0.9)])
    planes = RNG.normal(size=(60, 3)) * 0.5
    planes[:20, 0] = 0.0
    planes[20:40, 1] = 0.0
    planes[40:, 2] = 0.0
    return np.concatenate([random, axes, planes, np.zeros((1, 3))])


@pytest.mark.parametrize("name", CASES)
def test_closest_point_distance_is_the_exact_signed_distance(name):
    proxy, sdf = CASES[name]
    points = np.concatenate([query_points(), proxy.centre + query_points(200) * 0.1])
    closest, normals = proxy.closest_point_normals(points)
    assert np.isfinite(closest).all() and np.isfinite(normals).all()
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(sdf(closest), 0.0, atol=1e-12)  # on the surface
    signed = sdf(points)
    np.testing.assert_allclose(np.linalg.norm(points - closest, axis=1), np.abs(signed), atol=1e-12)
    away = np.abs(signed) > 1e-9  # the outward normal points from the surface to outside points, away from inside
    expected = np.sign(signed[away])[:, None] * unit(points[away] - closest[away])
    np.testing.assert_allclose(normals[away], expected, atol=1e-9)


def test_sphere_normals_are_radial():
    centre = np.array([0.5, -1.0, 2.0])
    points = centre + RNG.normal(size=(1000, 3))
    _, normals = Sphere(centre, 1.5).closest_point_normals(points)
    np.testing.assert_allclose(normals, unit(points - centre), atol=1e-6)
    _, at_centre = Sphere(centre, 1.5).closest_point_normals(centre[None])
    np.testing.assert_allclose(np.linalg.norm(at_centre, axis=1), 1.0)


ELLIPSOIDS = [
    Ellipsoid([0.1, -0.2, 0.3], [1.0, 0.6, 0.3], ROTATION),
    Ellipsoid([0.0, 0.0, 0.0], [0.5, 0.5, 0.2]),  # oblate spheroid: two equal axes
    Ellipsoid([0.0, 0.0, 0.0], [0.9, 0.3, 0.3]),  # prolate: the shortest axis is double
    Ellipsoid([0.0, 0.0, 0.0], [0.4, 0.4, 0.4]),  # a sphere
]


def ellipsoid_surface(ellipsoid, n=400):
    """Dense surface samples of an ellipsoid (latitude-longitude grid)."""
    theta, phi = np.meshgrid(np.linspace(0, np.pi, n), np.linspace(0, 2 * np.pi, 2 * n))
    local = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=-1)
    local = local.reshape(-1, 3) * ellipsoid.radii
    return local @ ellipsoid.rotation.T + ellipsoid.centre


@pytest.mark.parametrize("index", range(len(ELLIPSOIDS)))
def test_ellipsoid_closest_point_is_optimal(index):
    ellipsoid = ELLIPSOIDS[index]
    local = np.concatenate([query_points(3000), RNG.normal(size=(50, 3)) * 1e-6, RNG.normal(size=(20, 3)) * 30])
    points = local @ ellipsoid.rotation.T + ellipsoid.centre
    closest, normals = ellipsoid.closest_point_normals(points)
    assert np.isfinite(closest).all() and np.isfinite(normals).all()
    q = (closest - ellipsoid.centre) @ ellipsoid.rotation
    np.testing.assert_allclose(np.square(q / ellipsoid.radii).sum(axis=1), 1.0, atol=1e-12)  # on the surface
    gradient = unit(((q / ellipsoid.radii**2)) @ ellipsoid.rotation.T)
    np.testing.assert_allclose(normals, gradient, atol=1e-12)
    offset = points - closest
    # Lagrange condition: p - q is parallel to the surface normal at q.
    cross = np.linalg.norm(np.cross(offset, normals), axis=1)
    assert (cross <= 1e-9 * np.maximum(np.linalg.norm(offset, axis=1), 1.0)).all()
    # No dense surface sample is closer (up to float noise); the sampling bound shows it is a true minimum.
    samples = ellipsoid_surface(ellipsoid)
    sampled, _ = cKDTree(samples).query(points)
    distance = np.linalg.norm(offset, axis=1)
    assert (distance <= sampled + 1e-12).all()
    assert (sampled - distance).max() < 5e-3 * ellipsoid.radii.max()


def test_ellipsoid_degenerate_inside_points():
    ellipsoid = Ellipsoid([0, 0, 0], [1.0, 0.6, 0.3])
    points = np.array([[0.5, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.2, 0.0]])
    closest, _ = ellipsoid.closest_point_normals(points)
    # Known solution for points in the plane z = 0 close to the centre: x = a^2 y / (a^2 - c^2), z > 0.
    np.testing.assert_allclose(closest[0, 0], 0.5 / (1 - 0.09), rtol=1e-12)
    assert closest[0, 2] > 0 and closest[1, 2] == pytest.approx(0.3)
    np.testing.assert_allclose(np.linalg.norm(points - closest, axis=1)[1], 0.3)


# --- rays ---------------------------------------------------------------------------------------------------------

RAY_CASES = {name: case for name, case in CASES.items()}
RAY_CASES["ellipsoid"] = (ELLIPSOIDS[0], lambda p: np.square(
    ((p - ELLIPSOIDS[0].centre) @ ELLIPSOIDS[0].rotation) / ELLIPSOIDS[0].radii).sum(axis=1) - 1.0)


@pytest.mark.parametrize("name", RAY_CASES)
def test_ray_hits_the_nearest_sign_change(name):
    proxy, implicit = RAY_CASES[name]
    n = 300
    origins = RNG.normal(size=(n, 3)) * 0.8
    directions = RNG.normal(size=(n, 3)) * RNG.uniform(0.2, 3.0, size=(n, 1))  # not unit: t is along the unit ray
    hit, normals = proxy.ray_normals(origins, directions, max_distance=3.9)
    span = np.linspace(-3.9, 3.9, 15601)  # step 5e-4
    d = unit(directions)
    for i in range(n):
        values = implicit(origins[i] + span[:, None] * d[i])
        change = np.flatnonzero(np.sign(values[1:]) != np.sign(values[:-1]))
        if change.size == 0:
            assert not hit[i]
            continue
        t_oracle = span[change]
        t_near = t_oracle[np.argmin(np.abs(t_oracle + 2.5e-4))] + 2.5e-4
        if abs(implicit(origins[i:i + 1] + t_near * d[i:i + 1])[0]) < 1e-3 and name != "plane":
            continue  # grazing: the sampled crossing is not reliable
        assert hit[i], i
        closest, expected = proxy.closest_point_normals(origins[i:i + 1] + t_near * d[i:i + 1])
        # The reported normal is that of the surface near the oracle's crossing.
        assert np.dot(normals[i], expected[0]) > 0.99
    assert np.isfinite(normals).all()
    np.testing.assert_array_equal(np.linalg.norm(normals[~hit], axis=1), 0.0)


def test_ray_max_distance_and_zero_direction():
    sphere = Sphere([0, 0, 0], 1.0)
    origins = np.array([[0.0, 0.0, 3.0], [0.0, 0.0, 3.0], [0.0, 0.0, 0.5], [0.0, 0.0, 3.0]])
    directions = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [0.0, 0.0, 0.0]])
    hit, normals = sphere.ray_normals(origins, directions, max_distance=2.0)
    np.testing.assert_array_equal(hit, [True, True, True, False])
    np.testing.assert_allclose(normals[:3], [[0, 0, 1], [0, 0, 1], [0, 0, 1]])  # backwards hits count too
    hit, _ = sphere.ray_normals(origins[:1], directions[:1], max_distance=1.9)
    assert not hit[0]


# --- fits ---------------------------------------------------------------------------------------------------------


def test_fit_sphere_recovers_a_cap():
    centre, radius = np.array([1.0, -2.0, 0.5]), 0.7
    directions = unit(RNG.normal(size=(500, 3)))
    cap = directions[directions[:, 2] > 0.3]  # only part of the sphere
    fitted = fit_sphere(centre + radius * cap)
    np.testing.assert_allclose(fitted.centre, centre, atol=1e-9)
    assert fitted.radius == pytest.approx(radius, abs=1e-9)


def test_fit_ellipsoid_recovers_axes():
    truth = ELLIPSOIDS[0]
    local = mirrored(unit(RNG.normal(size=(1000, 3)))) * truth.radii  # PCA axes are exactly the ellipsoid's
    fitted = fit_ellipsoid(local @ truth.rotation.T + truth.centre)
    np.testing.assert_allclose(fitted.centre, truth.centre, atol=1e-9)
    np.testing.assert_allclose(fitted.radii, truth.radii, atol=1e-9)
    np.testing.assert_allclose(np.abs(fitted.rotation.T @ truth.rotation), np.eye(3), atol=1e-6)


def test_fit_ellipsoid_refuses_a_hyperboloid():
    u, v = RNG.uniform(-1, 1, size=(2, 400))
    points = np.column_stack([np.cosh(u) * np.cos(3 * v), np.cosh(u) * np.sin(3 * v) * 0.5, np.sinh(u) * 2])
    with pytest.raises(ToonprepError):
        fit_ellipsoid(points)


def mirrored(points):
    """The points with all 8 sign flips of their coordinates: their covariance is exactly diagonal."""
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    return (points[None] * signs[:, None]).reshape(-1, 3)


def cylinder_points(centre, axis, half, radius, n=3000, arc=2 * np.pi):
    side = np.cross(axis, [0.3, 0.5, 0.8])
    side = side / np.linalg.norm(side)
    other = np.cross(axis, side)
    angle = RNG.uniform(0, arc, n)
    height = RNG.uniform(-half, half, n)
    height[:2] = [-half, half]
    return centre + height[:, None] * axis + radius * (np.cos(angle)[:, None] * side + np.sin(angle)[:, None] * other)


def test_fit_cylinder_and_capsule():
    axis, centre = ROTATION[:, 0], np.array([0.2, 0.3, -0.1])
    points = cylinder_points(centre, axis, 1.0, 0.25, arc=np.pi)  # half the side only
    fitted = fit_cylinder(points)
    assert abs(abs(fitted.axis @ axis) - 1) < 1e-3
    assert fitted.radius == pytest.approx(0.25, rel=1e-3)
    assert fitted.half_length == pytest.approx(1.0, rel=1e-3)
    full = cylinder_points(centre, axis, 1.0, 0.25)
    fitted = fit_capsule(full)
    np.testing.assert_allclose(fitted.centre, centre, atol=1e-2)
    assert fitted.half_length == pytest.approx(0.75, rel=1e-2)


def test_fit_plane_and_box():
    points = RNG.uniform(-1, 1, size=(500, 3)) * [2.0, 1.0, 0.0] @ ROTATION.T + [0, 0, 1]
    plane = fit_plane(points)
    assert abs(abs(plane.normal @ ROTATION[:, 2]) - 1) < 1e-9
    np.testing.assert_allclose(sdf_plane(points, plane.centre, plane.normal), 0.0, atol=1e-12)
    box_points = mirrored(np.concatenate([np.ones((1, 3)), RNG.uniform(-1, 1, size=(50, 3))])) * [0.9, 0.5, 0.2]
    box = fit_box(box_points @ ROTATION.T)
    np.testing.assert_allclose(np.sort(box.half_extents), [0.2, 0.5, 0.9], atol=1e-9)
    assert (sdf_box(box_points @ ROTATION.T, box.centre, box.half_extents, box.rotation, 0.0) <= 1e-9).all()


@pytest.mark.parametrize("bad", [
    lambda: Sphere([0, 0, 0], -1.0),
    lambda: Sphere([0, 0, np.nan], 1.0),
    lambda: Ellipsoid([0, 0, 0], [1, 0, 1]),
    lambda: Ellipsoid([0, 0, 0], [1, 1, 1], np.diag([1.0, 1.0, -1.0])),
    lambda: Capsule([0, 0, 0], [0, 0, 0], 1.0, 1.0),
    lambda: Box([0, 0, 0], [1, 1, 1], radius=2.0),
    lambda: Plane([0, 0, 0], [0, 0, 0]),
    lambda: fit_sphere(np.zeros((3, 3))),
    lambda: fit_sphere(np.zeros((10, 3))),
    lambda: Sphere([0, 0, 0], 1.0).closest_point_normals(np.zeros((2, 2))),
    lambda: Sphere([0, 0, 0], 1.0).closest_point_normals(np.full((2, 3), np.inf)),
])
def test_bad_input_is_refused(bad):
    with pytest.raises(ToonprepError):
        bad()
