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
    # looking into a closed shape everything hits, except rays so low that they leave the polyhedron through one of
    # the vertex's own faces (steeper than the face leans from the normal): at most those pattern rays are open
    lean = np.zeros(len(sphere.vertices))
    cosine = np.einsum("ij,ij->i", sphere.vertex_normals[sphere.faces.reshape(-1)],
                       np.repeat(sphere.face_normals, 3, axis=0))
    np.maximum.at(lean, sphere.faces.reshape(-1), np.arccos(np.clip(cosine, -1.0, 1.0)))
    height = np.sqrt(1.0 - (np.arange(64) + 0.5) / 64)  # the lifted disk pattern's z, lowest ones first
    low = (height[None, :] < np.sin(lean)[:, None]).sum(axis=1)
    assert np.all(inward >= 1.0 - low / 64) and np.mean(inward == 1.0) > 0.85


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


# --------------------------------------------------------------------------- rays that start on a neighbouring face
def rectangles(rects, step=0.25):
    """A solid from planar rectangles ``(origin, u, v)`` (outward normal ``u x v``), each its own grid of vertices
    (split at every edge: hard normals, as a flat-shaded export), with its face normal as the vertex normal."""
    points, tris, normals, k = [], [], [], 0
    for origin, u, v in rects:
        origin, u, v = (np.asarray(a, float) for a in (origin, u, v))
        nu, nv = (max(1, int(round(np.linalg.norm(w) / step))) for w in (u, v))
        i, j = np.meshgrid(np.arange(nu + 1), np.arange(nv + 1), indexing="ij")
        points.append(origin + (i.reshape(-1, 1) / nu) * u + (j.reshape(-1, 1) / nv) * v)
        a = (np.arange(nu)[:, None] * (nv + 1) + np.arange(nv)[None, :]).reshape(-1)
        tris.append(np.concatenate([np.stack([a, a + nv + 1, a + nv + 2], 1), np.stack([a, a + nv + 2, a + 1], 1)]) + k)
        normals.append(np.tile(np.cross(u, v) / np.linalg.norm(np.cross(u, v)), (len(points[-1]), 1)))
        k += len(points[-1])
    return np.concatenate(points), np.concatenate(tris), np.concatenate(normals)


def unit_cube(step=1.0):
    return rectangles([((0, 0, 0), (0, 1, 0), (1, 0, 0)), ((0, 0, 1), (1, 0, 0), (0, 1, 0)),
                       ((0, 0, 0), (1, 0, 0), (0, 0, 1)), ((0, 1, 0), (0, 0, 1), (1, 0, 0)),
                       ((0, 0, 0), (0, 0, 1), (0, 1, 0)), ((1, 0, 0), (0, 1, 0), (0, 0, 1))], step)


#: An L-shaped prism: a floor slab x in [0, 2], z in [0, 0.5] and a wall x in [0, 0.5], z up to 2, y in [-1, 1]; its
#: concave edge (floor top meets wall front) runs along x = z = 0.5.
L_PRISM = [((0, -1, 0), (0, 2, 0), (2, 0, 0)), ((2, -1, 0), (0, 2, 0), (0, 0, .5)),
           ((.5, -1, .5), (1.5, 0, 0), (0, 2, 0)), ((.5, -1, .5), (0, 2, 0), (0, 0, 1.5)),
           ((0, -1, 2), (.5, 0, 0), (0, 2, 0)), ((0, -1, 0), (0, 0, 2), (0, 2, 0)),
           ((0, 1, 0), (0, 0, .5), (2, 0, 0)), ((0, 1, .5), (0, 0, 1.5), (.5, 0, 0)),
           ((0, -1, 0), (2, 0, 0), (0, 0, .5)), ((0, -1, .5), (.5, 0, 0), (0, 0, 1.5))]


def pushed_along_the_ray(points, triangles, normals, lifted, reach, delta=1e-4):
    """An independent reference for a closed, consistently wound solid: each ray of the kernel's pattern (same
    frames and turns) starts ``delta`` of the diagonal along itself, not along the normal, so it never starts on a
    face; it is blocked when its first hit is within ``reach`` or is a back face (it started inside the solid: it
    went into the shape at the vertex). Returns (n, m) first-hit distances from the vertex, back-face flags."""
    import open3d as o3d

    from toonprep.geometry.tangents import basis_tangents

    unit = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    tangent = basis_tangents(unit)[:, :3]
    bitangent = np.cross(unit, tangent)
    turn = np.random.default_rng(0).uniform(0.0, 2.0 * math.pi, len(points))
    c, s = np.cos(turn)[:, None], np.sin(turn)[:, None]
    x, y = c * lifted[:, 0] - s * lifted[:, 1], s * lifted[:, 0] + c * lifted[:, 1]
    d = x[..., None] * tangent[:, None] + y[..., None] * bitangent[:, None] + lifted[None, :, 2, None] * unit[:, None]
    step = delta * float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(points.astype(np.float32)), o3d.core.Tensor(triangles.astype(np.uint32)))
    rays = np.concatenate([points[:, None] + d * step, d], axis=2).reshape(-1, 6).astype(np.float32)
    hit = scene.cast_rays(o3d.core.Tensor(rays))
    t = hit["t_hit"].numpy().reshape(d.shape[:2]) + step
    back = np.einsum("ijk,ijk->ij", d, hit["primitive_normals"].numpy().reshape(d.shape)) > 0.0
    return t, np.isfinite(t) & back


def pushed_occlusion(points, triangles, normals, reach, rays=64):
    """The reference's AO with the kernel's 64-ray pattern (a Fibonacci spiral over the disk, lifted)."""
    k = np.arange(rays) + 0.5
    radius, angle = np.sqrt(k / rays), k * math.pi * (3.0 - math.sqrt(5.0))
    lifted = np.column_stack([radius * np.cos(angle), radius * np.sin(angle), np.sqrt(1.0 - radius ** 2)])
    t, back = pushed_along_the_ray(points, triangles, normals, lifted, reach)
    return (np.isfinite(t) & (t <= reach) | back).mean(axis=1)


def test_a_lone_box_corner_is_open_and_a_unit_deep():
    """Every vertex of a unit cube is a corner whose inward start lies on the two side faces (it got 0 thickness);
    the outward rays of a convex corner hit nothing."""
    points, tri, normals = unit_cube()
    assert len(points) == 24
    assert ambient_occlusion(points, tri, normals, rays=256).max() == 0.0
    depth = thickness(points, tri, normals, rays=16, cone_degrees=30)
    # the rays that stay inside reach the opposite face at 1 / cos(tilt), tilt within the 30-degree cone
    assert np.all((depth >= 1.0 - 1e-4) & (depth <= 1.0 / math.cos(math.radians(30)) + 1e-4)), depth


def test_a_concave_edge_blocks_only_the_rays_into_the_wall():
    """A floor copy on the L's inner edge starts on the wall (it got 1, every ray blocked at t = 0): the rays into
    the room are open, those into the wall enter the solid: half the cosine-weighted hemisphere."""
    points, tri, normals = rectangles(L_PRISM)
    edge = (np.abs(points[:, 0] - 0.5) < 1e-9) & (np.abs(points[:, 2] - 0.5) < 1e-9) & (np.abs(points[:, 1]) < 0.99)
    assert edge.sum() == 14  # 7 positions along the edge, a floor and a wall copy each
    ao = ambient_occlusion(points, tri, normals, rays=4096)
    assert ao[edge] == pytest.approx(np.full(14, 0.5), abs=0.005)


@pytest.mark.parametrize("reach", [math.inf, 0.7])
def test_occlusion_of_an_l_prism_matches_rays_pushed_along_themselves(reach):
    """Every vertex of the L against the independent reference, also the ends of the inner edge, where it meets an
    end cap: the floor and wall copies there see a quarter of their hemisphere go into the other part's solid."""
    points, tri, normals = rectangles(L_PRISM)
    expected = pushed_occlusion(points, tri, normals, reach)
    ao = ambient_occlusion(points, tri, normals, rays=64, max_distance=reach)
    assert np.abs(ao - expected).max() <= 1.0 / 64
    assert (expected > 0.2).sum() >= 20  # not trivially open: the floor and the wall see each other
    end = (np.abs(points[:, 0] - 0.5) < 1e-9) & (np.abs(points[:, 2] - 0.5) < 1e-9) & (np.abs(points[:, 1]) > 0.99)
    assert ao[end & (np.abs(normals[:, 1]) < 0.5)] == pytest.approx(np.full(4, 0.25), abs=0.07)


def test_thickness_of_an_l_prism_matches_rays_pushed_along_themselves():
    """Thickness on the L against the same reference: a ray counts where its first hit (pushed along itself) is a
    back face, at that distance; elsewhere it left the shape at its vertex and is left out."""
    points, tri, normals = rectangles(L_PRISM)
    pattern = np.arange(16) + 0.5
    radius, angle = np.sqrt(pattern / 16) * math.sin(math.radians(30)), pattern * math.pi * (3.0 - math.sqrt(5.0))
    lifted = np.column_stack([radius * np.cos(angle), radius * np.sin(angle), -np.sqrt(1.0 - radius ** 2)])
    t, back = pushed_along_the_ray(points, tri, normals, lifted, math.inf)
    expected = np.nanmedian(np.where(back, t, np.nan), axis=1)
    depth = thickness(points, tri, normals, rays=16, cone_degrees=30)
    assert np.all(np.isfinite(expected))
    assert depth == pytest.approx(expected, rel=0.01)


def test_box_glb_corner_thickness_and_width_mask(models_dir):
    """The corpus cube (1 x 1 x 1, 24 vertices, hard normals): open, 1 deep, so the width mask is about 1."""
    from toonprep.gltf import load
    from toonprep.steps.bake_masks import Options, compute_masks

    prim = load(str(models_dir / "Box.glb")).primitives()[0]
    points, tri, normals = prim.positions.astype(np.float64), prim.triangles, prim.normals.astype(np.float64)
    depth = thickness(points, tri, normals, rays=64)
    assert np.all((depth >= 1.0 - 1e-4) & (depth <= 1.0 / math.cos(math.radians(30)) + 1e-4)), depth
    masks = compute_masks(points, tri, normals, Options(shadow_offset="ao", outline_width="thickness"))
    assert np.all(masks["offset"] == 0.5)  # nothing occludes a convex corner
    assert masks["width"].min() >= 0.2 + 0.8 * math.cos(math.radians(30))  # was 0.2 (thickness 0)


def alien_mesh(models_dir, mesh):
    from toonprep.gltf import load
    from toonprep.steps.bake_masks import _normals

    prims = [p for p in load(str(models_dir / "alien.glb")).primitives() if p.mesh_index == mesh]
    points = np.concatenate([p.positions for p in prims]).astype(np.float64)
    offsets = np.cumsum([0] + [len(p.positions) for p in prims])
    tri = np.concatenate([p.triangles.astype(np.int64) + o for p, o in zip(prims, offsets, strict=False)])
    return points, tri, np.concatenate([_normals(p) for p in prims])


def test_alien_concave_corner_vertex(models_dir):
    """alien.glb mesh 2 at (0.1, 0.26, 0.1): a floor (+y) meets a wall (-z) that ends there (its end face x = 0.1
    faces +x). The wall copy sees the floor under half its hemisphere; the floor copy sees the wall only on the side
    where it is: a quarter. A fourth copy lies only on a zero-area triangle and does not count. It was written R = 0
    (every ray of every copy blocked at t = 0)."""
    from toonprep.steps.bake_masks import Options, compute_masks

    points, tri, normals = alien_mesh(models_dir, 2)
    here = np.flatnonzero(np.all(np.abs(points - [0.1, 0.26, 0.1]) < 1e-6, axis=1))
    diagonal = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
    ao = ambient_occlusion(points, tri, normals, rays=1024, max_distance=0.25 * diagonal)
    floor, wall = (here[np.abs(normals[here] @ axis - 1.0) < 1e-6][0] for axis in ([0, 1, 0], [0, 0, -1]))
    assert ao[floor] == pytest.approx(0.25, abs=0.03) and ao[wall] == pytest.approx(0.5, abs=0.03)
    faced = np.isin(here, tri[np.linalg.norm(np.cross(points[tri[:, 1]] - points[tri[:, 0]],
                                                     points[tri[:, 2]] - points[tri[:, 0]]), axis=1) > 0])
    assert len(here) == 4 and faced.sum() == 3
    offset = compute_masks(points, tri, normals, Options(shadow_offset="ao"))["offset"][here]
    ao64 = ambient_occlusion(points, tri, normals, rays=64, max_distance=0.25 * diagonal)[here]
    assert np.all(offset == 0.5 - 0.5 * ao64[faced].mean()) and offset[0] > 0.2


@pytest.mark.parametrize("mesh", [2, 3])
def test_alien_closed_meshes_match_rays_pushed_along_themselves(models_dir, mesh):
    """alien.glb's box-modelled body parts (closed, consistently wound, hard edges everywhere: 30 and 42 of their
    vertices had AO 1) against the independent reference, every vertex on a real face."""
    points, tri, normals = alien_mesh(models_dir, mesh)
    faced = np.zeros(len(points), bool)
    faced[tri[np.linalg.norm(np.cross(points[tri[:, 1]] - points[tri[:, 0]],
                                      points[tri[:, 2]] - points[tri[:, 0]]), axis=1) > 0].reshape(-1)] = True
    reach = 0.25 * float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
    expected = pushed_occlusion(points, tri, normals, reach)
    ao = ambient_occlusion(points, tri, normals, rays=64, max_distance=reach)
    assert np.abs(ao - expected)[faced].max() <= 1.0 / 64
    assert ao[faced].max() < 1.0 and (expected[faced] > 0.2).sum() >= 20


def test_a_copy_on_no_real_face_is_left_out_of_the_position_average():
    """A cube without normals plus a zero-area sliver (three more vertices on one edge: two at its corners, one in
    between) gets the same masks at every cube vertex as the cube alone; the sliver's copies take their position's
    value, and the lone middle one is open (0.5)."""
    from toonprep.geometry.normals import vertex_normals
    from toonprep.steps.bake_masks import Options, compute_masks

    points, tri, _ = unit_cube()
    options = Options(shadow_offset="ao", outline_width="thickness")
    alone = compute_masks(points, tri, vertex_normals(points, tri), options)
    sliver = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, 0.0, 0.0]])
    more = np.concatenate([points, sliver])
    more_tri = np.concatenate([tri, [[24, 26, 25]]])
    normals = vertex_normals(more, more_tri)  # the sliver's vertices get a fallback direction
    both = compute_masks(more, more_tri, normals, options)
    for name in ("offset", "width"):
        assert np.array_equal(both[name][:24], alone[name]), name
    corner = [int(np.flatnonzero(np.all(points == p, axis=1))[0]) for p in sliver[:2]]
    assert np.array_equal(both["offset"][24:26], alone["offset"][corner]) and both["offset"][26] == 0.5
