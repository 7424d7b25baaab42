"""Mesh proxy transfer against independent oracles: brute-force point-triangle distances (plane projection plus
segment distances, written here), libigl's AABB, the analytic sphere, a dense Taubin implementation."""

from __future__ import annotations

import sys

import igl
import numpy as np
import pytest
import trimesh

from toonprep.errors import ToonprepError
from toonprep.geometry.proxies import Sphere
from toonprep.geometry.transfer import (
    MeshProxy,
    nearest_interpolated,
    nearest_vertex,
    projected,
    smoothed_proxy,
    transfer,
)

RNG = np.random.default_rng(11)


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def segment_distance2(p, a, b):
    """Squared distance from points p (n,1,3) to segments a-b (1,m,3)."""
    ab = b - a
    t = np.clip(np.einsum("nmk,nmk->nm", p - a, np.broadcast_to(ab, (p.shape[0],) + ab.shape[1:]))
                / np.maximum(np.einsum("nmk,nmk->nm", ab, ab), 1e-300), 0.0, 1.0)
    return np.square(a + t[..., None] * ab - p).sum(axis=-1)


def brute_distances(points, positions, triangles):
    """(n, m) squared distances from every point to every triangle: inside the prism, the plane distance; else the
    nearest of the three edges."""
    a, b, c = (positions[triangles[:, k]][None] for k in range(3))
    p = points[:, None]
    normal = np.cross(b - a, c - a)
    normal = normal / np.linalg.norm(normal, axis=-1, keepdims=True)
    height = np.einsum("nmk,nmk->nm", p - a, np.broadcast_to(normal, (len(points),) + normal.shape[1:]))
    foot = p - height[..., None] * normal
    inside = np.ones(height.shape, dtype=bool)
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= np.einsum("nmk,nmk->nm", np.cross(v - u, foot - u), np.broadcast_to(normal, foot.shape)) >= 0.0
    edges = np.minimum.reduce([segment_distance2(p, a, b), segment_distance2(p, b, c), segment_distance2(p, c, a)])
    return np.where(inside, height**2, edges)


def small_meshes():
    sphere = trimesh.creation.icosphere(2)
    noisy = np.asarray(sphere.vertices) + RNG.normal(scale=0.05, size=sphere.vertices.shape)
    soup = RNG.uniform(-1, 1, size=(60, 3, 3))
    sliver = np.array([[[0, 0, 0], [1, 0, 0], [0.5, 1e-4, 0]]], dtype=float)
    return [
        (noisy, np.asarray(sphere.faces)),
        (soup.reshape(-1, 3), np.arange(180).reshape(-1, 3)),
        (sliver.reshape(-1, 3), np.arange(3).reshape(-1, 3)),
    ]


@pytest.mark.parametrize("index", range(3))
def test_closest_matches_brute_force(index):
    positions, triangles = small_meshes()[index]
    normals = unit(RNG.normal(size=positions.shape))
    proxy = MeshProxy.build(positions, triangles, normals)
    points = np.concatenate([RNG.normal(size=(400, 3)), positions[:20], positions[triangles[:10]].mean(axis=1)])
    triangle, barycentric, distance = proxy.closest(points)
    brute = brute_distances(points, positions, triangles)
    np.testing.assert_allclose(distance**2, brute.min(axis=1), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(distance**2, brute[np.arange(len(points)), triangle], rtol=1e-12, atol=1e-15)
    assert (barycentric >= 0.0).all()
    np.testing.assert_allclose(barycentric.sum(axis=1), 1.0)
    closest = np.einsum("ij,ijk->ik", barycentric, positions[triangles[triangle]])
    np.testing.assert_allclose(np.linalg.norm(points - closest, axis=1), distance, atol=1e-12)


def test_closest_matches_libigl_on_a_larger_mesh():
    mesh = trimesh.creation.icosphere(5)
    positions = np.asarray(mesh.vertices) * RNG.uniform(0.9, 1.1, size=(len(mesh.vertices), 1))
    faces = np.asarray(mesh.faces)
    points = RNG.normal(size=(20000, 3))
    _, _, distance = MeshProxy.build(positions, faces, positions).closest(points)
    squared, _, _ = igl.point_mesh_squared_distance(points, positions, faces)
    np.testing.assert_allclose(distance**2, squared, rtol=1e-10, atol=1e-14)


def test_max_distance_limits_the_search_and_keeps_normals():
    positions, triangles = small_meshes()[0]
    proxy = MeshProxy.build(positions, triangles, positions)
    points = RNG.normal(size=(500, 3)) * 1.5
    triangle, barycentric, distance = proxy.closest(points, max_distance=0.2)
    brute = np.sqrt(brute_distances(points, positions, triangles).min(axis=1))
    np.testing.assert_array_equal(triangle >= 0, brute <= 0.2)
    assert np.isinf(distance[triangle < 0]).all() and (barycentric[triangle < 0] == 0).all()
    own = unit(RNG.normal(size=points.shape))
    normals, found = nearest_interpolated(points, positions, triangles, positions, max_distance=0.2,
                                          target_normals=own)
    np.testing.assert_array_equal(found, brute <= 0.2)
    np.testing.assert_array_equal(normals[~found], own[~found])


def test_fine_sphere_mesh_agrees_with_the_analytic_sphere():
    mesh = trimesh.creation.icosphere(6, radius=1.0)
    positions = np.asarray(mesh.vertices)
    points = unit(RNG.normal(size=(5000, 3))) * RNG.uniform(0.3, 2.0, size=(5000, 1))
    own = np.zeros_like(points)
    from_mesh, found = nearest_interpolated(points, positions, mesh.faces, positions)
    from_sphere, _ = transfer(Sphere([0, 0, 0], 1.0), "nearest", points, own)
    angle = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", from_mesh, from_sphere), -1, 1)))
    assert found.all() and angle.max() < 0.5


def test_interpolation_is_barycentric():
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=float)
    normals = unit(np.array([[0, 0, 1], [1, 0, 1], [0, 1, 1]], dtype=float))
    points = np.array([[0.2, 0.3, 0.5], [0.1, 0.1, -2.0], [2.0, 2.0, 0.0]])
    result, _ = nearest_interpolated(points, positions, [[0, 1, 2]], normals)
    feet = np.array([[0.2, 0.3], [0.1, 0.1], [0.5, 0.5]])  # closest points (the last on the long edge)
    weights = np.column_stack([1 - feet.sum(axis=1), feet[:, 0], feet[:, 1]])
    np.testing.assert_allclose(result, unit(weights @ normals), atol=1e-12)


def test_cancelling_vertex_normals_fall_back_to_the_face_normal():
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=float)
    normals = np.array([[0, 0, 1], [0, 0, -1], [0, 0, 1]], dtype=float)
    result, _ = nearest_interpolated(np.array([[0.5, 0.0, 1.0]]), positions, [[0, 1, 2]], normals)
    np.testing.assert_allclose(result, [[0, 0, 1]])


def test_nearest_vertex_matches_brute_force():
    positions, triangles = small_meshes()[0]
    normals = RNG.normal(size=positions.shape)
    points = RNG.normal(size=(300, 3))
    result, found = nearest_vertex(points, positions, triangles, normals)
    nearest = np.argmin(np.square(points[:, None] - positions[None]).sum(axis=-1), axis=1)
    np.testing.assert_allclose(result, unit(normals[nearest]), atol=1e-12)
    assert found.all()


def test_projected_hits_along_the_normal_both_ways():
    pytest.importorskip("open3d")
    grid = np.array([[x, y, 0.0] for y in (0.0, 1.0) for x in (0.0, 1.0)])
    normals = unit(np.array([[0, 0, 1], [1, 0, 1], [0, 1, 1], [1, 1, 2]], dtype=float))
    triangles = np.array([[0, 1, 3], [0, 3, 2]])
    xy = RNG.uniform(0.05, 0.95, size=(200, 2))
    points = np.column_stack([xy, RNG.choice([-1.0, 1.0], 200) * RNG.uniform(0.1, 3.0, 200)])
    own = np.tile([0.0, 0.0, 1.0], (200, 1))
    result, found = projected(points, own, grid, triangles, normals)
    # The hit is straight above/below the point; interpolate on the quad's two triangles by hand.
    x, y = xy[:, 0], xy[:, 1]
    lower = x >= y  # triangle (0, 1, 3)
    weights = np.where(lower[:, None], np.column_stack([1 - x, x - y, y]), np.column_stack([1 - y, x, y - x]))
    corners = np.where(lower[:, None], 0, 1)
    expected = unit(np.einsum("ij,ijk->ik", weights, normals[triangles[corners[:, 0]]]))
    assert found.all()
    np.testing.assert_allclose(result, expected, atol=1e-5)  # Embree works in float32


def test_projected_falls_back_to_nearest_and_respects_max_distance():
    pytest.importorskip("open3d")
    grid = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=float)
    normals = np.array([[0, 0, 1], [0, 0, 1], [0, 0, 1]], dtype=float)
    points = np.array([[3.0, 3.0, 1.0], [0.2, 0.2, 0.5], [0.2, 0.2, 0.5]])
    own = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])  # the last is parallel to the triangle
    result, found = projected(points, own, grid, [[0, 1, 2]], normals, max_distance=1.0)
    np.testing.assert_array_equal(found, [False, True, True])
    np.testing.assert_allclose(result, [[0, 0, 1], [0, 0, 1], [0, 0, 1]])
    far = projected(points[:1], own[:1] * [[1, 0, 0]] + [[1, 0, 0]], grid, [[0, 1, 2]], normals, max_distance=1.0)
    np.testing.assert_allclose(far[0], [[1, 0, 0]])  # no hit, nearest too far: keeps its own normal


def test_projected_without_open3d_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "open3d", None)  # makes `import open3d` raise ImportError
    grid = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=float)
    with pytest.raises(ToonprepError, match=r"toonprep\[open3d\]"):
        projected(np.zeros((1, 3)), np.array([[0, 0, 1.0]]), grid, [[0, 1, 2]], grid)


def test_analytic_proxy_refuses_nearest_vertex_and_bad_methods():
    sphere = Sphere([0, 0, 0], 1.0)
    with pytest.raises(ToonprepError):
        transfer(sphere, "nearest-vertex", np.zeros((1, 3)), np.zeros((1, 3)))
    with pytest.raises(ToonprepError):
        transfer(sphere, "closest", np.zeros((1, 3)), np.zeros((1, 3)))


@pytest.mark.parametrize("bad", [
    lambda: MeshProxy.build(np.zeros((3, 3)), [[0, 1, 2]], np.zeros((3, 3))),  # no area
    lambda: MeshProxy.build(np.eye(3), [[0, 1, 3]], np.eye(3)),
    lambda: MeshProxy.build(np.eye(3), [[0.0, 1.0, 2.0]], np.eye(3)),
    lambda: MeshProxy.build(np.eye(3), [[0, 1, 2]], np.eye(3)[:2]),
    lambda: nearest_interpolated(np.zeros((2, 3)), np.eye(3), [[0, 1, 2]], np.eye(3), max_distance=1.0),
    lambda: MeshProxy.build(np.eye(3), [[0, 1, 2]], np.eye(3)).closest(np.full((1, 3), np.nan)),
    lambda: smoothed_proxy(np.eye(3), [[0, 1, 2]], -1),
])
def test_bad_input_is_refused(bad):
    with pytest.raises(ToonprepError):
        bad()


def dense_taubin(positions, triangles, iterations, lam=0.5, mu=-0.53):
    """Taubin smoothing with a dense uniform Laplacian built edge by edge (small meshes only)."""
    n = len(positions)
    adjacency = np.zeros((n, n))
    for a, b, c in triangles:
        for u, v in ((a, b), (b, c), (c, a)):
            adjacency[u, v] = adjacency[v, u] = 1.0
    laplacian = adjacency / adjacency.sum(axis=1, keepdims=True) - np.eye(n)
    x = positions.copy()
    for _ in range(iterations):
        x = x + lam * laplacian @ x
        x = x + mu * laplacian @ x
    return x


def test_smoothed_proxy_is_taubin_on_the_welded_mesh():
    mesh = trimesh.creation.icosphere(2)
    welded = np.asarray(mesh.vertices) + RNG.normal(scale=0.03, size=mesh.vertices.shape)
    faces = np.asarray(mesh.faces)
    split = welded[faces.reshape(-1)]  # every triangle has its own corners: seams everywhere
    result = smoothed_proxy(split, np.arange(len(split)).reshape(-1, 3), 5)
    expected = dense_taubin(welded, faces, 5)[faces.reshape(-1)]
    np.testing.assert_allclose(result, expected, atol=1e-12)
    radius = np.linalg.norm(result, axis=1)
    assert radius.std() < 0.5 * np.linalg.norm(welded, axis=1).std()  # smoother
    assert abs(radius.mean() - 1.0) < 0.02  # and hardly shrunk
    np.testing.assert_array_equal(smoothed_proxy(split, np.arange(len(split)).reshape(-1, 3), 0), split)
