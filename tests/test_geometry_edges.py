"""feature_edges against analytic cubes, trimesh's dihedral angles and boundaries, and a brute-force reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from toonprep.errors import ToonprepError
from toonprep.geometry.edges import BORDER, CREASE, MATERIAL, NON_MANIFOLD, SEAM, feature_edges


def position_edges(result, ids, kind=None):
    """The edges (of one kind, or all) as a set of frozensets of position ids."""
    pairs = result.vertices if kind is None else result.of_kind(kind)
    return {frozenset(ids[pair].tolist()) for pair in pairs}


def cube_edges(vertices):
    """The 12 edges of an axis-aligned cube: vertex pairs that differ in exactly one coordinate."""
    n = len(vertices)
    return {
        frozenset((i, j))
        for i in range(n)
        for j in range(i + 1, n)
        if np.count_nonzero(vertices[i] != vertices[j]) == 1
    }


def split_cube():
    """trimesh's box with 4 vertices per side: (box, split faces (12,3), vertex_ids (24,), side of each vertex)."""
    box = trimesh.creation.box()
    faces = np.asarray(box.faces)
    side = np.argmax(np.abs(box.face_normals), axis=1) * 2 + (box.face_normals.max(axis=1) > 0.5)
    keys = np.stack([np.repeat(side, 3), faces.reshape(-1)], axis=1)
    unique, inverse = np.unique(keys, axis=0, return_inverse=True)
    return box, inverse.reshape(-1, 3), unique[:, 1], unique[:, 0]


def test_cube_creases_are_its_12_edges_at_60_none_at_100():
    box = trimesh.creation.box()
    faces, ids = np.asarray(box.faces), np.arange(8)
    expected = cube_edges(np.asarray(box.vertices))
    assert len(expected) == 12
    at_60 = feature_edges(faces, ids, box.face_normals, crease_angle=60)
    assert position_edges(at_60, ids, "crease") == expected
    assert at_60.counts() == dict(crease=12, border=0, seam=0, non_manifold=0, material=0)
    assert len(feature_edges(faces, ids, box.face_normals, crease_angle=100).vertices) == 0


def test_split_cube_creases_and_seams():
    box, faces, ids, side = split_cube()
    expected = cube_edges(np.asarray(box.vertices))
    result = feature_edges(faces, ids, box.face_normals)
    assert position_edges(result, ids, "crease") == expected
    assert result.counts()["border"] == 0
    # UVs equal per position: the sides are split only by normals, so no seam.
    shared = np.asarray(box.vertices)[ids, :2]
    assert feature_edges(faces, ids, box.face_normals, uvs=shared).counts()["seam"] == 0
    # Every side its own UV island: all 12 cube edges are seams, the diagonals inside a side are not.
    island = shared + side[:, None] * 10.0
    seams = feature_edges(faces, ids, box.face_normals, uvs=island)
    assert position_edges(seams, ids, "seam") == expected
    np.testing.assert_array_equal(seams.kinds, CREASE | SEAM)


def test_creases_match_trimesh_dihedral_angles():
    sphere = trimesh.creation.icosphere(subdivisions=2)
    rng = np.random.default_rng(3)
    sphere.vertices += rng.normal(scale=0.05, size=sphere.vertices.shape)
    faces, ids = np.asarray(sphere.faces), np.arange(len(sphere.vertices))
    angles = np.degrees(sphere.face_adjacency_angles)  # angle between the two face normals
    for threshold in (5.0, 15.0, 30.0):
        expected = {frozenset(edge.tolist()) for edge in sphere.face_adjacency_edges[angles > threshold]}
        assert 0 < len(expected) < len(angles)
        result = feature_edges(faces, ids, sphere.face_normals, crease_angle=threshold)
        assert position_edges(result, ids, "crease") == expected


def test_borders_match_trimesh_boundary_and_follow_winding():
    grid = trimesh.creation.box().subdivide().subdivide()
    keep = ~np.all(grid.vertices[grid.faces][:, :, 2] > 0.49, axis=1)  # no lid: an open box, a square border
    faces = np.asarray(grid.faces)[keep]
    ids = np.arange(len(grid.vertices))
    sorted_edges = np.sort(trimesh.geometry.faces_to_edges(faces), axis=1)
    expected = {
        frozenset(e.tolist()) for e in sorted_edges[trimesh.grouping.group_rows(sorted_edges, 1)].reshape(-1, 2)
    }
    normals = trimesh.triangles.normals(np.asarray(grid.vertices)[faces])[0]
    result = feature_edges(faces, ids, normals)
    assert position_edges(result, ids, "border") == expected and len(expected) == 16
    for (a, b), t in zip(result.of_kind("border"), result.source[(result.kinds & BORDER) != 0], strict=True):
        row = list(faces[t])
        assert row[(row.index(a) + 1) % 3] == b  # in the source triangle's winding order


def test_non_manifold_fan():
    tri = np.array([[0, 1, 2], [1, 0, 3], [1, 0, 4]])
    normals = np.array([[0, 0, 1.0], [0, 1, 0], [0, -1, 0]])
    result = feature_edges(tri, np.arange(5), normals)
    fan = result.of_kind("non_manifold")
    np.testing.assert_array_equal(fan, [[0, 1]])
    assert result.counts()["border"] == 6 and result.counts()["crease"] == 0


def test_material_edges_over_concatenated_primitives():
    # Two primitives, each with its own vertices, meeting along the edge x = 1 (positions 1 and 4).
    positions = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [1, 0, 0], [2, 0, 0], [2, 1, 0], [1, 1, 0.0]])
    tri = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    ids = np.array([0, 1, 2, 3, 1, 4, 5, 2])
    normals = np.tile([0, 0, 1.0], (4, 1))
    result = feature_edges(tri, ids, normals, triangle_groups=np.array([0, 0, 1, 1]))
    np.testing.assert_array_equal(result.of_kind("material"), [[1, 2]])
    material = (result.kinds & MATERIAL) != 0
    assert result.source[material].tolist() == [0]  # the lowest triangle: primitive 0's own vertices
    assert result.counts() == dict(crease=0, border=6, seam=0, non_manifold=0, material=1)
    assert positions[result.of_kind("border")].shape == (6, 2, 3)
    without = feature_edges(tri, ids, normals)
    assert without.counts()["material"] == 0


def test_wound_against_each_other_compares_the_real_bend():
    tri = np.array([[0, 1, 2], [0, 1, 3]])  # both run 0 -> 1 across a flat square
    normals = np.array([[0, 0, 1.0], [0, 0, -1.0]])
    assert feature_edges(tri, np.arange(4), normals).counts()["crease"] == 0


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(crease_angle=200), "crease_angle must be"),
        (dict(uvs=np.zeros((2, 2))), "uvs must have one row per vertex"),
        (dict(triangle_groups=np.zeros(3)), "triangle_groups must be"),
        (dict(face_normals=None), "face_normals are required"),
        (dict(uv_tolerance=-1), "uv_tolerance must be"),
    ],
)
def test_bad_input_raises_one_line(kwargs, message):
    arguments = dict(triangles=np.array([[0, 1, 2]]), vertex_ids=np.arange(3), face_normals=np.array([[0, 0, 1.0]]))
    arguments.update(kwargs)
    with pytest.raises(ToonprepError, match=message):
        feature_edges(**arguments)
    with pytest.raises(ToonprepError, match="edge kind must be"):
        feature_edges(np.array([[0, 1, 2]]), np.arange(3), np.array([[0, 0, 1.0]])).of_kind("ridge")


def reference_kinds(tri, ids, normals, crease_angle, uvs, groups):
    """Plain-Python statement of the contract: {frozenset(position ids): (kind bits, source triangle, pair)}."""
    m = len(tri)
    pid = [[int(ids[v]) for v in row] for row in tri]
    alive = [len(set(pid[t])) == 3 and sum(float(x) ** 2 for x in normals[t]) > 0 for t in range(m)]
    result = {}
    for t in range(m):
        for e in range(3):
            key = frozenset((pid[t][e], pid[t][(e + 1) % 3]))
            if not alive[t] or key in result:
                continue
            members = [
                (u, f)
                for u in range(m)
                for f in range(3)
                if alive[u] and frozenset((pid[u][f], pid[u][(f + 1) % 3])) == key
            ]
            kind = 0
            if len(members) == 1:
                kind = BORDER
            elif len(members) >= 3:
                kind = NON_MANIFOLD
            else:
                (t0, e0), (t1, e1) = members
                n0, n1 = np.asarray(normals[t0], float), np.asarray(normals[t1], float)
                cosine = float(n0 @ n1) / math.sqrt(float(n0 @ n0) * float(n1 @ n1))
                if pid[t0][e0] == pid[t1][e1]:
                    cosine = -cosine
                if math.degrees(math.acos(max(-1.0, min(1.0, cosine)))) > crease_angle + 1e-9:
                    kind = CREASE
            if len(members) >= 2:
                t0, e0 = members[0]
                uv_at = {pid[t0][c]: tuple(uvs[tri[t0][c]]) for c in (e0, (e0 + 1) % 3)}
                for u, f in members[1:]:
                    if any(uv_at[pid[u][c]] != tuple(uvs[tri[u][c]]) for c in (f, (f + 1) % 3)):
                        kind |= SEAM
                    if groups[u] != groups[t0]:
                        kind |= MATERIAL
            if kind:
                result[key] = (kind, members[0][0], (tri[t][e], tri[t][(e + 1) % 3]))
    return result


@st.composite
def labelled_meshes(draw):
    positions = draw(st.integers(3, 5))
    m = draw(st.integers(1, 14))
    n = draw(st.integers(3, 9))
    tri = draw(st.lists(st.lists(st.integers(0, n - 1), min_size=3, max_size=3), min_size=m, max_size=m))
    ids = np.array(draw(st.lists(st.integers(0, min(positions, n) - 1), min_size=n, max_size=n)))
    axis = st.sampled_from([-1, 0, 1])
    normals = draw(st.lists(st.lists(axis, min_size=3, max_size=3), min_size=m, max_size=m))
    uvs = draw(st.lists(st.lists(st.sampled_from([0.0, 0.5]), min_size=2, max_size=2), min_size=n, max_size=n))
    groups = draw(st.lists(st.integers(0, 1), min_size=m, max_size=m))
    return tri, ids, np.array(normals, float), np.array(uvs), np.array(groups)


@settings(max_examples=300, deadline=None)
@given(mesh=labelled_meshes(), crease_angle=st.sampled_from([0.0, 30.0, 60.0, 100.0, 150.0]))
def test_matches_brute_force_reference(mesh, crease_angle):
    tri, ids, normals, uvs, groups = mesh
    # Normals on the axes/diagonals of a cube give angles 0, 45, 54.7, 60, 90, ...; keep thresholds away from them.
    result = feature_edges(np.array(tri), ids, normals, crease_angle + 1.0, uvs, triangle_groups=groups)
    expected = reference_kinds(tri, ids, normals, crease_angle + 1.0, uvs, groups)
    got = {
        frozenset(ids[pair].tolist()): (int(kind), int(source), tuple(pair.tolist()))
        for pair, kind, source in zip(result.vertices, result.kinds, result.source, strict=True)
    }
    assert len(got) == len(result.vertices)  # each position edge once
    assert got == {key: (kind, source, tuple(map(int, pair))) for key, (kind, source, pair) in expected.items()}
