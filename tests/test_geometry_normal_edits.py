"""Normal edits and mixing against independent oracles: geometric identities of slerp, exact edge-path distances on
a grid, finite-difference gradients, loop-based neighbour averages, libigl's angle-weighted normals."""

from __future__ import annotations

import igl
import numpy as np
import pytest
import trimesh

from toonprep.errors import ToonprepError
from toonprep.geometry.normal_edits import (
    MIX_MODES,
    align,
    border_falloff,
    directional,
    flatten,
    keep_sharp,
    mix_normals,
    radial,
    reset,
    smooth,
    smooth_groups,
)
from toonprep.geometry.weld import weld_positions

RNG = np.random.default_rng(5)


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def angle(a, b):
    return np.arccos(np.clip(np.einsum("ij,ij->i", unit(a), unit(b)), -1.0, 1.0))


@pytest.mark.parametrize("mode", MIX_MODES)
def test_weight_zero_is_bit_identical(mode):
    original = (RNG.normal(size=(1000, 3)) * 3).astype(np.float32)  # not even unit length
    new = unit(RNG.normal(size=(1000, 3)))
    weight = np.where(RNG.random(1000) < 0.5, 0.0, RNG.random(1000))
    result = mix_normals(original, new, weight, mode)
    assert result.dtype == np.float32
    untouched = weight == 0
    assert result[untouched].tobytes() == original[untouched].tobytes()
    assert np.isfinite(result).all()
    np.testing.assert_allclose(np.linalg.norm(result[~untouched], axis=1), 1.0, atol=1e-6)


def test_blend_moves_the_angle_linearly_in_the_common_plane():
    original = unit(RNG.normal(size=(2000, 3)))
    new = unit(RNG.normal(size=(2000, 3)))
    weight = RNG.random(2000)
    result = mix_normals(original, new, weight, "blend")
    total = angle(original, new)
    np.testing.assert_allclose(angle(original, result), weight * total, atol=1e-7)
    np.testing.assert_allclose(angle(result, new), (1 - weight) * total, atol=1e-7)
    np.testing.assert_allclose(np.einsum("ij,ij->i", result, np.cross(original, new)), 0.0, atol=1e-9)
    np.testing.assert_allclose(mix_normals(original, new, np.ones(2000), "blend"), new, rtol=0, atol=1e-15)


def test_blend_of_opposite_normals_turns_by_the_weight():
    original = np.array([[0.0, 0.0, 1.0]] * 5)
    weight = np.array([0.1, 0.25, 0.5, 0.75, 0.9])
    result = mix_normals(original, -original, weight, "blend")
    np.testing.assert_allclose(angle(original, result), weight * np.pi, atol=1e-9)


def test_copy_and_add():
    original = unit(RNG.normal(size=(100, 3)))
    new = RNG.normal(size=(100, 3)) * 2
    weight = RNG.uniform(0.01, 1.0, 100)
    np.testing.assert_allclose(mix_normals(original, new, weight, "copy"), unit(new))
    np.testing.assert_allclose(mix_normals(original, new, weight, "add"), unit(original + weight[:, None] * unit(new)))
    cancelled = mix_normals(original[:1], -original[:1], np.ones(1), "add")
    np.testing.assert_array_equal(cancelled, original[:1])


@pytest.mark.parametrize("bad", [
    lambda: mix_normals(np.zeros((2, 3)), np.zeros((2, 3)), np.array([0.0, 1.5])),
    lambda: mix_normals(np.zeros((2, 3)), np.zeros((2, 3)), np.array([0.0, np.nan])),
    lambda: mix_normals(np.zeros((2, 3)), np.zeros((3, 3)), np.zeros(2)),
    lambda: mix_normals(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros(2), "multiply"),
    lambda: align(np.zeros((2, 3)), [0, 0, 0]),
    lambda: radial(np.zeros((2, 3)), np.zeros((2, 3)), [0, 0, 0], radii=[1, 0, 1]),
])
def test_bad_input_is_refused(bad):
    with pytest.raises(ToonprepError):
        bad()


def grid(nx=21, ny=5, spacing=0.1):
    """A flat grid in z = 0 with diagonal edges; row-major vertices."""
    xs, ys = np.meshgrid(np.arange(nx) * spacing, np.arange(ny) * spacing)
    positions = np.column_stack([xs.ravel(), ys.ravel(), np.zeros(nx * ny)])
    quads = [(j * nx + i, j * nx + i + 1, (j + 1) * nx + i + 1, (j + 1) * nx + i)
             for j in range(ny - 1) for i in range(nx - 1)]
    triangles = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    return positions, triangles


def smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def test_border_falloff_follows_edge_paths_and_is_monotonic():
    positions, triangles = grid()
    selected = positions[:, 0] <= 0.5 + 1e-9
    weight = border_falloff(positions, triangles, selected, 0.4)
    # On a grid the shortest edge path from the selected block runs along x, so its length is x - 0.5.
    np.testing.assert_allclose(weight, 1.0 - smoothstep((positions[:, 0] - 0.5) / 0.4), atol=1e-12)
    order = np.argsort(positions[:, 0], kind="stable")
    assert (np.diff(weight[order]) <= 1e-15).all()
    assert (weight[selected] == 1.0).all() and (weight[positions[:, 0] >= 0.9 - 1e-9] == 0.0).all()
    np.testing.assert_array_equal(border_falloff(positions, triangles, selected, 0.0), selected.astype(float))


def test_border_falloff_crosses_seams_but_not_gaps():
    positions, triangles = grid()
    split = positions[triangles.reshape(-1)]  # every triangle separate: the weld joins them again
    split_triangles = np.arange(len(split)).reshape(-1, 3)
    selected = split[:, 0] <= 0.5 + 1e-9
    weight = border_falloff(split, split_triangles, selected, 0.4)
    np.testing.assert_allclose(weight, 1.0 - smoothstep((split[:, 0] - 0.5) / 0.4), atol=1e-12)
    # A second sheet 1 mm above, not connected: graph distance is infinite, so it gets no weight.
    lifted = positions + [0.0, 0.0, 0.001]
    both = np.concatenate([positions, lifted])
    both_triangles = np.concatenate([triangles, triangles + len(positions)])
    chosen = np.zeros(len(both), dtype=bool)
    chosen[: len(positions)] = True
    assert (border_falloff(both, both_triangles, chosen, 0.4)[len(positions):] == 0.0).all()


def test_radial_with_radii_is_the_level_set_gradient():
    points = RNG.normal(size=(200, 3))
    centre, radii = np.array([0.1, 0.2, -0.3]), np.array([1.0, 0.5, 0.25])

    def level(p):
        return np.square((p - centre) / radii).sum(axis=1)

    h = 1e-6
    gradient = np.column_stack([(level(points + h * e) - level(points - h * e)) / (2 * h) for e in np.eye(3)])
    own = np.tile([0.0, 0.0, 1.0], (200, 1))
    np.testing.assert_allclose(radial(own, points, centre, radii), unit(gradient), atol=1e-6)
    np.testing.assert_allclose(radial(own, points, centre), unit(points - centre), atol=1e-12)
    np.testing.assert_array_equal(radial(own[:1], centre[None], centre), own[:1])  # at the centre: unchanged


def test_directional_align_flatten():
    points = RNG.normal(size=(100, 3))
    own = unit(RNG.normal(size=(100, 3)))
    target = np.array([2.0, 0.0, 1.0])
    towards = directional(own, points, target)
    np.testing.assert_allclose(np.einsum("ij,ij->i", towards, target - points), np.linalg.norm(target - points, axis=1))
    parallel = directional(own, points, target, parallel=True)
    np.testing.assert_allclose(parallel, np.tile(unit(target - points.mean(axis=0)), (100, 1)))
    np.testing.assert_allclose(align(own, [0, 2, 0]), np.tile([0.0, 1.0, 0.0], (100, 1)))
    axis = unit(np.array([1.0, 1.0, 0.0]))
    flat = flatten(own, axis)
    np.testing.assert_allclose(flat @ axis, 0.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", flat, np.cross(own, axis)), 0.0, atol=1e-12)  # same plane
    np.testing.assert_allclose(np.einsum("ij,ij->i", flat, own), np.linalg.norm(own - np.outer(own @ axis, axis),
                                                                                  axis=1), atol=1e-12)
    np.testing.assert_array_equal(flatten(axis[None], axis), axis[None])
    np.testing.assert_array_equal(flatten(-axis[None], axis), -axis[None])


def test_smooth_matches_a_loop_over_neighbours():
    mesh = trimesh.creation.icosphere(1)
    positions = np.asarray(mesh.vertices)[mesh.faces.reshape(-1)]  # split: 3 vertices per triangle
    triangles = np.arange(len(positions)).reshape(-1, 3)
    normals = unit(positions + RNG.normal(scale=0.3, size=positions.shape))
    group, count = weld_positions(positions)
    neighbours = [set() for _ in range(count)]
    for a, b, c in group[triangles]:
        neighbours[a] |= {a, b, c}
        neighbours[b] |= {a, b, c}
        neighbours[c] |= {a, b, c}
    expected = normals.copy()
    for _ in range(2):
        mean = np.array([expected[group == g].mean(axis=0) for g in range(count)])
        expected = unit(np.array([mean[sorted(neighbours[g])].sum(axis=0) for g in group]))
    result = smooth(normals, positions, triangles, 2)
    np.testing.assert_allclose(result, expected, atol=1e-12)
    assert angle(result, positions).mean() < angle(normals, positions).mean()


def test_reset_is_libigls_angle_weighted_normal():
    mesh = trimesh.creation.icosphere(2)
    positions = np.asarray(mesh.vertices) * RNG.uniform(0.8, 1.2, size=(len(mesh.vertices), 1))
    faces = np.asarray(mesh.faces)
    expected = igl.per_vertex_normals(positions, faces, igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_ANGLE)
    np.testing.assert_allclose(reset(positions, faces), expected, atol=1e-6)


def test_keep_sharp_freezes_hard_edges_only():
    # A split cube: every corner position holds three vertices with different normals -> all frozen.
    box = trimesh.creation.box()
    positions = np.asarray(box.vertices)[box.faces.reshape(-1)]
    normals = np.repeat(np.asarray(box.face_normals), 3, axis=0)
    group, _ = weld_positions(positions)
    assert not keep_sharp(group, smooth_groups(group, normals)).any()
    # A UV seam: two vertices at one position with the same normal -> movable; plus a lone vertex.
    positions = np.array([[0, 0, 0], [0, 0, 0], [1, 0, 0], [2, 0, 0], [2, 0, 0]], dtype=float)
    normals = np.array([[0, 0, 1], [0, 0, 1], [0, 1, 0], [1, 0, 0], [0, 1, 0]], dtype=float)
    group, _ = weld_positions(positions)
    smooth_ids = smooth_groups(group, normals)
    assert smooth_ids[0] == smooth_ids[1] and smooth_ids[3] != smooth_ids[4]
    np.testing.assert_array_equal(keep_sharp(group, smooth_ids), [True, True, True, False, False])
