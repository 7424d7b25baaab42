"""The kernels behind bake-masks against analytic values: ambient occlusion (Embree rays) of a plane under a box
and beside a wall, principal curvatures (libigl) of a sphere and a torus, thickness of a slab."""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest
import trimesh

from toonprep.geometry.curvature import principal_curvatures
from toonprep.geometry.occlusion import ambient_occlusion, thickness
from toonprep.geometry.weld import weld_positions

# open3d is imported by the kernels themselves (after numba's thread pool starts, as toonprep.geometry.transfer does)
pytestmark = pytest.mark.skipif(importlib.util.find_spec("open3d") is None, reason="open3d not installed")


def grid(xs: np.ndarray, ys: np.ndarray, z: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A plane z = ``z`` through the grid points (x, y), triangles wound counter-clockwise seen from +z."""
    x, y = np.meshgrid(xs, ys, indexing="ij")
    points = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, z)])
    nx, ny = len(xs), len(ys)
    i, j = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1), indexing="ij")
    a, b, c, d = i * ny + j, (i + 1) * ny + j, (i + 1) * ny + j + 1, i * ny + j + 1
    tri = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return points, tri


def with_box(points, tri, extents, center):
    box = trimesh.creation.box(extents=extents)
    box.apply_translation(center)
    return (np.concatenate([points, box.vertices]), np.concatenate([tri, box.faces + len(points)]),
            len(points))


def corner_factor(a: float, b: float, c: float) -> float:
    """Cosine-weighted fraction of the hemisphere a parallel a x b rectangle covers, seen from below one of its
    corners at distance c (the differential-area-to-rectangle form factor)."""
    A, B = a / c, b / c
    return (A / math.sqrt(1 + A * A) * math.atan(B / math.sqrt(1 + A * A))
            + B / math.sqrt(1 + B * B) * math.atan(A / math.sqrt(1 + B * B))) / (2 * math.pi)


def test_plane_under_a_box_matches_the_form_factor():
    s, h = 1.0, 0.8  # box bottom face: |x|, |y| <= s at height h
    xs = np.array([-4.0, -0.6, -0.3, 0.0, 0.3, 0.6, 4.0])
    points, tri = grid(xs, xs)
    points, tri, n = with_box(points, tri, (2 * s, 2 * s, 1.0), (0.0, 0.0, h + 0.5))
    normals = np.tile([0.0, 0.0, 1.0], (len(points), 1))
    ao = ambient_occlusion(points, tri, normals, rays=4096, max_distance=1e3)[:n]
    inside = (np.abs(points[:n, 0]) < s) & (np.abs(points[:n, 1]) < s)
    assert inside.sum() == 25
    for k in np.flatnonzero(inside):
        x, y = points[k, :2]
        expected = sum(corner_factor(s - sx * x, s - sy * y, h) for sx in (-1, 1) for sy in (-1, 1))
        assert ao[k] == pytest.approx(expected, abs=0.01), (x, y)
    assert 0.45 < ao[inside].min() and ao[inside].max() < 0.8  # not trivially all or nothing


def test_plane_beside_a_wall_within_max_distance():
    """Wall x >= 0 (tall, long); a ground point at distance d sees it within R along directions with
    x-component >= d / R: the disk segment (acos(a) - a sqrt(1 - a^2)) / pi, a = d / R."""
    reach = 1.0
    xs = -np.array([0.1, 0.25, 0.5, 0.75, 0.9, 1.2])[::-1]
    points, tri = grid(xs, np.array([-0.1, 0.0, 0.1]))
    points, tri, n = with_box(points, tri, (10.0, 200.0, 200.0), (5.0, 0.0, 99.0))
    normals = np.tile([0.0, 0.0, 1.0], (len(points), 1))
    ao = ambient_occlusion(points, tri, normals, rays=4096, max_distance=reach)[:n]
    for k in np.flatnonzero(points[:n, 1] == 0.0):
        a = min(1.0, -points[k, 0] / reach)
        expected = (math.acos(a) - a * math.sqrt(1 - a * a)) / math.pi
        assert ao[k] == pytest.approx(expected, abs=0.012), points[k]
    assert ao[points[:n, 0] == -1.2].max() == 0.0  # farther than max_distance: open


def test_occlusion_is_deterministic_and_open_without_occluders():
    sphere = trimesh.creation.icosphere(subdivisions=3)
    a = ambient_occlusion(sphere.vertices, sphere.faces, sphere.vertex_normals, rays=64, seed=3)
    b = ambient_occlusion(sphere.vertices, sphere.faces, sphere.vertex_normals, rays=64, seed=3)
    assert np.array_equal(a, b) and a.max() == 0.0  # a convex shape does not occlude itself
    inward = ambient_occlusion(sphere.vertices, sphere.faces, -sphere.vertex_normals, rays=64)
    assert inward.min() == 1.0  # looking into a closed shape: everything hits


def test_thickness_of_a_slab_and_a_sphere():
    slab = trimesh.creation.box(extents=(20.0, 20.0, 0.5)).subdivide().subdivide()
    normals = slab.vertex_normals
    top = (slab.vertices[:, 2] > 0.2) & (np.abs(slab.vertices[:, :2]).max(axis=1) < 5)
    flat = np.tile([0.0, 0.0, 1.0], (len(slab.vertices), 1))
    depth = thickness(slab.vertices, slab.faces, np.where(top[:, None], flat, normals), rays=16, cone_degrees=20)
    # median over a cone of half-angle 20 deg of 0.5 / cos(angle): within 0.5 .. 0.5 / cos 20
    assert np.all((depth[top] > 0.5 - 1e-3) & (depth[top] < 0.5 / math.cos(math.radians(20)) + 1e-3))
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=2.0)
    chord = thickness(sphere.vertices, sphere.faces, sphere.vertex_normals, rays=16, cone_degrees=0)
    assert chord == pytest.approx(np.full(len(chord), 4.0), rel=0.01)  # the diameter along -n


def test_sphere_curvature_is_one_over_the_radius():
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=2.0)
    k_max, k_min = principal_curvatures(sphere.vertices, sphere.faces)
    assert k_max == pytest.approx(np.full(len(k_max), 0.5), rel=0.03)
    assert k_min == pytest.approx(np.full(len(k_min), 0.5), rel=0.03)


def torus(n: int = 160, big: float = 1.0, small: float = 0.4):
    u, w = np.meshgrid(np.linspace(0, 2 * np.pi, n, endpoint=False), np.linspace(0, 2 * np.pi, n, endpoint=False))
    points = np.stack([(big + small * np.cos(w)) * np.cos(u), (big + small * np.cos(w)) * np.sin(u),
                       small * np.sin(w)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n), np.arange(n))
    a, b, c, d = j * n + i, j * n + (i + 1) % n, ((j + 1) % n) * n + (i + 1) % n, ((j + 1) % n) * n + i
    tri = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return points, tri, w.reshape(-1)


def test_torus_curvatures_match_the_analytic_values():
    big, small = 1.0, 0.4
    points, tri, w = torus(160, big, small)
    assert trimesh.Trimesh(points, tri, process=False).volume > 0  # wound outward
    k_max, k_min = principal_curvatures(points, tri)
    tube = np.full(len(w), 1.0 / small)
    around = np.cos(w) / (big + small * np.cos(w))  # negative on the inner rim (saddle)
    # the quadric fit on a 160 x 160 grid is within 4% of 1 / r (its largest error is on the inner rim)
    assert k_max == pytest.approx(np.maximum(tube, around), rel=0.04)
    assert np.abs(k_min - np.minimum(tube, around)).max() < 0.04 / small
    assert k_min.min() < -0.5 and k_min.max() > 0.5  # both signs present


def test_split_mesh_curvature_needs_the_weld():
    """Fully split (three vertices per triangle, as a flat-shaded export): welded it reads as the sphere."""
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=2.0)
    points = sphere.vertices[sphere.faces.reshape(-1)]
    tri = np.arange(len(points)).reshape(-1, 3)
    groups, _ = weld_positions(points, 0.0)
    k_max, k_min = principal_curvatures(points, tri, groups)
    assert k_max == pytest.approx(np.full(len(k_max), 0.5), rel=0.04)
    lone, _ = principal_curvatures(points, tri)
    assert not np.allclose(lone, 0.5, rtol=0.04)  # each triangle alone has no curvature to fit
