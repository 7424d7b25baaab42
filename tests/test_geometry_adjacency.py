"""triangle_adjacency against trimesh, analytic cases and a brute-force O(m^2) reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from toonprep.errors import ToonprepError
from toonprep.geometry.adjacency import edge_groups, triangle_adjacency


def reference_adjacency(tri, ids, border, normals, ignore_winding):
    """Plain-Python statement of the contract; for every edge it scans all triangles (O(m^2))."""
    m = len(tri)
    pid = [[int(ids[v]) for v in row] for row in tri]

    def degenerate(t):
        if len(set(pid[t])) < 3:
            return True
        if normals is None:
            return False
        squared = sum(float(x) ** 2 for x in normals[t])
        return not (0.0 < squared < math.inf)

    def cosine(t0, t1):
        dot = sum(float(normals[t0][i]) * float(normals[t1][i]) for i in range(3))
        sq0 = sum(float(x) ** 2 for x in normals[t0])
        sq1 = sum(float(x) ** 2 for x in normals[t1])
        return dot / math.sqrt(sq0 * sq1)

    def ends(h):
        t, e = divmod(h, 3)
        return pid[t][e], pid[t][(e + 1) % 3]

    mate = {}
    report = dict(triangles=m, border_edges=0, non_manifold_edges=0, inconsistent_windings=0)
    report["degenerate_triangles"] = sum(degenerate(t) for t in range(m))
    seen = set()
    for h in range(3 * m):
        if degenerate(h // 3) or frozenset(ends(h)) in seen:
            continue
        seen.add(frozenset(ends(h)))
        members = [g for g in range(3 * m) if not degenerate(g // 3) and set(ends(g)) == set(ends(h))]
        if len(members) == 1:
            report["border_edges"] += 1
            continue
        if len(members) == 2 and ends(members[0]) == ends(members[1]):
            report["inconsistent_windings"] += 1
        if len(members) >= 3:
            report["non_manifold_edges"] += 1
        candidates = [
            (i, j) for a, i in enumerate(members) for j in members[a + 1 :] if ignore_winding or ends(i) != ends(j)
        ]
        if len(members) >= 3 and normals is not None:
            # flattest first: the cosine, reversed for a pair wound against each other; stable: ties keep (i, j)
            candidates.sort(key=lambda p: -cosine(p[0] // 3, p[1] // 3) * (-1 if ends(p[0]) == ends(p[1]) else 1))
        for i, j in candidates:
            if i not in mate and j not in mate:
                mate[i] = j
                mate[j] = i
    out = np.zeros((m, 6), np.uint32)
    for t in range(m):
        for e in range(3):
            out[t, 2 * e] = tri[t][e]
            if 3 * t + e in mate:
                u, f = divmod(mate[3 * t + e], 3)
                out[t, 2 * e + 1] = tri[u][(f + 2) % 3]
            else:
                out[t, 2 * e + 1] = tri[t][e] if border == "repeat" else tri[t][(e + 2) % 3]
    return out, report


def neighbour_slots(adjacency, triangles_per_split_vertex=3):
    """For a fully split mesh (vertex v belongs to triangle v // 3): the triangle named by every slot."""
    return adjacency[:, 1::2].astype(np.int64) // triangles_per_split_vertex


def split_copy(positions, faces):
    """The same mesh with every triangle owning its three vertices; vertex_ids = the original vertex index."""
    ids = np.asarray(faces).reshape(-1)
    return positions[ids], np.arange(ids.size).reshape(-1, 3), ids


def check_symmetric_split(adjacency, ids, ignore_winding=False):
    """On a split mesh (vertex 3u+c is corner c of triangle u): if slot e of t names a corner of u != t, then u's slot
    on the edge off that corner names t, the two edges join the same positions, and they run in opposite directions
    unless ``ignore_winding``. Returns the number of slots that name another triangle."""
    tri = adjacency[:, 0::2].astype(np.int64)
    pid = ids[tri]
    pairs = 0
    for t in range(adjacency.shape[0]):
        for e in range(3):
            u, c = divmod(int(adjacency[t, 2 * e + 1]), 3)
            if u == t:
                continue
            f = (c + 1) % 3
            assert adjacency[u, 2 * f + 1] // 3 == t
            edge_t = (pid[t, e], pid[t, (e + 1) % 3])
            edge_u = (pid[u, f], pid[u, (f + 1) % 3])
            assert set(edge_t) == set(edge_u)
            if not ignore_winding:
                assert edge_t == edge_u[::-1]
            pairs += 1
    return pairs


def test_closed_manifold_matches_trimesh_face_adjacency():
    sphere = trimesh.creation.icosphere(subdivisions=2)
    faces = np.asarray(sphere.faces)
    adjacency, report = triangle_adjacency(faces, np.arange(len(sphere.vertices)))
    assert adjacency.shape == (len(faces), 6) and adjacency.dtype == np.uint32
    np.testing.assert_array_equal(adjacency[:, 0::2], faces)
    covered = np.zeros((len(faces), 3), bool)
    for (f0, f1), (u0, u1) in zip(sphere.face_adjacency, sphere.face_adjacency_unshared, strict=True):
        for face, unshared, other in ((f0, u0, u1), (f1, u1, u0)):
            e = (list(faces[face]).index(unshared) + 1) % 3  # the edge that does not touch `unshared`
            assert adjacency[face, 2 * e + 1] == other
            covered[face, e] = True
    assert covered.all()
    assert report == dict(
        triangles=len(faces), border_edges=0, non_manifold_edges=0, inconsistent_windings=0, degenerate_triangles=0
    )


def test_split_sphere_is_symmetric_and_equals_indexed():
    sphere = trimesh.creation.icosphere(subdivisions=2)
    faces = np.asarray(sphere.faces)
    indexed, _ = triangle_adjacency(faces, np.arange(len(sphere.vertices)))
    _, split_tri, ids = split_copy(np.asarray(sphere.vertices), faces)
    split, report = triangle_adjacency(split_tri, ids)
    np.testing.assert_array_equal(ids[split], indexed)
    assert check_symmetric_split(split, ids) == 3 * len(faces)
    assert report["border_edges"] == 0


def cube_split_by_normals():
    """trimesh's 8-vertex box and the same box with 4 vertices per side (24), as exporters write flat shading."""
    box = trimesh.creation.box()
    faces = np.asarray(box.faces)
    side = np.argmax(np.abs(box.face_normals), axis=1) * 2 + (box.face_normals.max(axis=1) > 0.5)
    keys = np.stack([np.repeat(side, 3), faces.reshape(-1)], axis=1)
    unique, inverse = np.unique(keys, axis=0, return_inverse=True)
    split_faces = inverse.reshape(-1, 3)
    original = unique[:, 1]  # vertex_ids of the 24 vertices: their index in the welded box
    return box, faces, split_faces, original


def test_cube_split_by_normals_matches_welded_cube():
    box, faces, split_faces, ids = cube_split_by_normals()
    assert len(ids) == 24
    welded, welded_report = triangle_adjacency(faces, np.arange(8))
    split, split_report = triangle_adjacency(split_faces, ids, face_normals=box.face_normals)
    np.testing.assert_array_equal(ids[split], welded)
    assert split_report == welded_report
    # Every opposite corner is a split vertex of a triangle that runs the same edge (by position) backwards.
    pid = ids[split_faces]
    for t in range(12):
        for e in range(3):
            edge = (pid[t, e], pid[t, (e + 1) % 3])
            owners = [
                u
                for u in range(12)
                if u != t
                and split[t, 2 * e + 1] in split_faces[u]
                and any((pid[u, f], pid[u, (f + 1) % 3]) == edge[::-1] for f in range(3))
            ]
            assert owners


def test_single_triangle_borders():
    tri = np.array([[4, 7, 9]])
    ids = np.arange(10)
    opposite, report = triangle_adjacency(tri, ids, border="opposite")
    repeat, _ = triangle_adjacency(tri, ids, border="repeat")
    np.testing.assert_array_equal(opposite, [[4, 9, 7, 4, 9, 7]])  # the triangle itself, reversed
    np.testing.assert_array_equal(repeat, [[4, 4, 7, 7, 9, 9]])  # the edge's start vertex
    assert report["border_edges"] == 3


def test_quad_interior_edge_and_borders():
    # 3---2
    # | / |     triangles (0,1,2) and (0,2,3) share edge 0-2
    # 0---1
    tri = np.array([[0, 1, 2], [0, 2, 3]])
    adjacency, report = triangle_adjacency(tri, np.arange(4))
    np.testing.assert_array_equal(adjacency, [[0, 2, 1, 0, 2, 3], [0, 1, 2, 0, 3, 2]])
    assert report["border_edges"] == 4


def fan(degrees):
    """Positions: vertices 0 and 1 on the x axis, then one wing vertex per angle (degrees) around that axis."""
    angles = np.radians(degrees)
    wings = np.stack([np.full(len(angles), 0.5), np.cos(angles), np.sin(angles)], axis=1)
    return np.vstack([[0.0, 0, 0], [1.0, 0, 0], wings])


FAN_OF_FOUR = np.array([[0, 1, 2], [0, 1, 3], [1, 0, 4], [1, 0, 5]])
"""Over ``fan([0, 90, 270, 180])``: t0 (wing 0) and t1 (wing 90) run 0->1, t2 (wing 270) and t3 (wing 180) 1->0."""


def test_non_manifold_fan_pairs_flattest_continuation():
    positions = fan([0, 90, 270, 180])
    normals = trimesh.triangles.normals(positions[FAN_OF_FOUR])[0]
    adjacency, report = triangle_adjacency(FAN_OF_FOUR, np.arange(6), face_normals=normals)
    assert report["non_manifold_edges"] == 1 and report["border_edges"] == 8
    # t0 and t3 form a flat sheet (normal cosine 1), so do t1 and t2; t0-t2 and t1-t3 bend 90 degrees.
    assert adjacency[0, 1] == 5 and adjacency[3, 1] == 2
    assert adjacency[1, 1] == 4 and adjacency[2, 1] == 3


def test_non_manifold_fan_without_normals_takes_lowest_indices():
    adjacency, _ = triangle_adjacency(FAN_OF_FOUR, np.arange(6))
    # Opposite directions only: (t0, t2) first, then (t1, t3).
    assert adjacency[0, 1] == 4 and adjacency[2, 1] == 2 and adjacency[1, 1] == 5 and adjacency[3, 1] == 3


def test_non_manifold_odd_fan_leaves_one_border_and_stays_symmetric():
    # t0 wing 0 runs 0->1; t1 (wing 90) and t2 (wing 200) run 1->0. t2 bends 20 degrees from t0, t1 bends 90.
    positions = fan([0, 90, 200])
    tri = np.array([[0, 1, 2], [1, 0, 3], [1, 0, 4]])
    normals = trimesh.triangles.normals(positions[tri])[0]
    _, split_tri, ids = split_copy(positions, tri)
    adjacency, report = triangle_adjacency(split_tri, ids, face_normals=normals)
    assert report["non_manifold_edges"] == 1
    assert check_symmetric_split(adjacency, ids) == 2
    np.testing.assert_array_equal(neighbour_slots(adjacency)[:, 0], [2, 1, 0])  # t1 keeps a border value


def test_inconsistent_winding_counted_and_paired_only_on_request():
    tri = np.array([[0, 1, 2], [0, 1, 3]])  # both run 0 -> 1
    strict, report = triangle_adjacency(tri, np.arange(4))
    assert report["inconsistent_windings"] == 1
    np.testing.assert_array_equal(strict[:, 1], [2, 3])  # border: own opposite vertex
    loose, report = triangle_adjacency(tri, np.arange(4), ignore_winding=True)
    assert report["inconsistent_windings"] == 1
    np.testing.assert_array_equal(loose[:, 1], [3, 2])


def test_degenerate_triangles_are_nobodys_neighbour():
    tri = np.array([[0, 1, 2], [2, 1, 3], [1, 2, 4], [2, 1, 5]])
    ids = np.array([0, 1, 2, 3, 4, 2])  # vertex 5 sits on vertex 2: triangle 3 has two corners on one position
    normals = np.array([[0, 0, 1.0], [0, 0, 1], [0, 0, 0], [0, 0, 1]])  # triangle 2 has zero area
    adjacency, report = triangle_adjacency(tri, ids, face_normals=normals)
    assert report["degenerate_triangles"] == 2 and report["non_manifold_edges"] == 0
    assert adjacency[0, 3] == 3 and adjacency[1, 1] == 0  # the only real pair
    np.testing.assert_array_equal(adjacency[2, 1::2], tri[2, [2, 0, 1]])
    np.testing.assert_array_equal(adjacency[3, 1::2], tri[3, [2, 0, 1]])
    groups = edge_groups(tri, ids, normals)
    assert groups.degenerate.tolist() == [False, False, True, True]
    assert len(groups.half_edges) == 6 and len(groups.starts) == 6  # 5 position edges, one shared


def test_empty_mesh():
    adjacency, report = triangle_adjacency(np.zeros((0, 3), np.uint32), np.zeros(0, np.int64))
    assert adjacency.shape == (0, 6) and report["triangles"] == 0


@pytest.mark.parametrize(
    "triangles, ids, kwargs, message",
    [
        ([[0, 1, 3]], [0, 1, 2], {}, "outside the 3 vertices"),
        ([[0, 1, -1]], [0, 1, 2], {}, "outside the 3 vertices"),
        ([[0, 1]], [0, 1, 2], {}, "must be (m,3)"),
        ([[0, 1, 2]], [0, 1, 5], {}, "vertex ids span"),
        ([[0.0, 1, 2]], [0, 1, 2], {}, "must be integers"),
        ([[0, 1, 2]], [0, 1, 2], {"border": "mirror"}, "border must be one of"),
        ([[0, 1, 2]], [0, 1, 2], {"face_normals": np.zeros((2, 3))}, "face_normals must be (1,3)"),
    ],
)
def test_bad_input_raises_one_line(triangles, ids, kwargs, message):
    with pytest.raises(ToonprepError, match=message.replace("(", r"\(").replace(")", r"\)")):
        triangle_adjacency(np.array(triangles), np.array(ids), **kwargs)


small_normals = st.lists(st.sampled_from([-1, 0, 1, 2]), min_size=3, max_size=3)


@st.composite
def small_meshes(draw, split):
    """Few positions, many collisions: borders, fans, inconsistent windings and degenerate triangles all occur."""
    positions = draw(st.integers(3, 5))
    m = draw(st.integers(1, 16))
    if split:
        n = 3 * m
        triangles = np.arange(n).reshape(m, 3)
    else:
        n = draw(st.integers(3, 9))
        triangles = np.array(
            draw(st.lists(st.lists(st.integers(0, n - 1), min_size=3, max_size=3), min_size=m, max_size=m))
        )
    ids = np.array(draw(st.lists(st.integers(0, min(positions, n) - 1), min_size=n, max_size=n)))
    normals = draw(st.none() | st.lists(small_normals, min_size=m, max_size=m).map(np.array))
    return triangles, ids, normals


@settings(max_examples=300, deadline=None)
@given(mesh=small_meshes(split=False), border=st.sampled_from(["opposite", "repeat"]), ignore_winding=st.booleans())
def test_matches_brute_force_reference(mesh, border, ignore_winding):
    triangles, ids, normals = mesh
    got, report = triangle_adjacency(triangles, ids, border, normals, ignore_winding)
    expected, expected_report = reference_adjacency(triangles.tolist(), ids, border, normals, ignore_winding)
    np.testing.assert_array_equal(got, expected)
    assert report == expected_report


@settings(max_examples=200, deadline=None)
@given(mesh=small_meshes(split=True), ignore_winding=st.booleans())
def test_random_split_meshes_are_symmetric(mesh, ignore_winding):
    triangles, ids, normals = mesh
    got, _ = triangle_adjacency(triangles, ids, face_normals=normals, ignore_winding=ignore_winding)
    check_symmetric_split(got, ids, ignore_winding)
    expected, _ = reference_adjacency(triangles.tolist(), ids, "opposite", normals, ignore_winding)
    np.testing.assert_array_equal(got, expected)


def test_hub_vertex_fan_larger_than_insertion_sort():
    # A disc of 200 triangles around vertex 0: the bucket of position 0 takes the merge-sort path.
    count = 200
    rim = np.arange(1, count + 1)
    tri = np.stack([np.zeros(count, int), rim, np.roll(rim, -1)], axis=1)
    adjacency, report = triangle_adjacency(tri, np.arange(count + 1))
    assert report["border_edges"] == count and report["non_manifold_edges"] == 0
    # Triangle k is (0, rim[k], rim[k+1]). Across spoke (0, rim[k]) lies triangle k-1, whose corner off that spoke
    # is rim[k-1]; across spoke (rim[k+1], 0) lies triangle k+1, corner rim[k+2].
    np.testing.assert_array_equal(adjacency[:, 1], np.roll(rim, 1))
    np.testing.assert_array_equal(adjacency[:, 5], np.roll(rim, -2))
    np.testing.assert_array_equal(adjacency[:, 3], tri[:, 0])  # rim edges are borders: own opposite vertex
