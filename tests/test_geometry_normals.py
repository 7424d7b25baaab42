"""Normals against independent oracles: analytic cube corners, libigl's per_vertex_normals on the welded mesh."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from toonprep.errors import ToonprepError
from toonprep.geometry.normals import face_normals, outline_normals, vertex_normals
from toonprep.geometry.shapes import split_box
from toonprep.geometry.weld import weld_positions

MODELS = Path("/work/shared/models")
MODEL_FILES = [
    "DamagedHelmet.glb", "Duck.glb", "LeePerrySmith.glb", "alien.glb", "cakeBirthday.glb", "SuzanneDraco.glb",
    "pirate_quantized.glb", "Fox.glb", "ShapeCollection.glb", "10_custom_normals/10_custom_normals.gltf",
]


def split_cube() -> tuple[np.ndarray, np.ndarray]:
    """Unit cube [-1, 1]^3 with 4 vertices per face (24, hard edges) and 12 counter-clockwise triangles."""
    positions, _, _, triangles = split_box((2.0, 2.0, 2.0))
    return positions, triangles


def test_split_cube_outline_normals_are_corner_diagonals():
    positions, triangles = split_cube()
    fn = face_normals(positions, triangles)
    centroid_dir = positions[triangles].mean(axis=1)
    assert np.all((fn * centroid_dir).sum(1) > 0.99)  # outward, counter-clockwise
    group, g = weld_positions(positions)
    assert g == 8
    n = outline_normals(positions, triangles, group)
    assert n.dtype == np.float32
    np.testing.assert_allclose(n, np.sign(positions) / np.sqrt(3), atol=1e-7)


def test_split_cube_vertex_normals_are_face_normals():
    positions, triangles = split_cube()
    expected = np.zeros_like(positions)
    expected[triangles.reshape(-1)] = np.repeat(face_normals(positions, triangles), 3, axis=0)
    np.testing.assert_allclose(vertex_normals(positions, triangles), expected, atol=1e-7)


def load_model(name: str) -> tuple[np.ndarray, np.ndarray]:
    trimesh = pytest.importorskip("trimesh")
    path = MODELS / name
    if not path.exists():
        pytest.skip(f"{path} is not available")
    mesh = trimesh.load(path, force="mesh", process=False)
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def igl_normals(positions: np.ndarray, triangles: np.ndarray, weighting: str) -> np.ndarray:
    """libigl's vertex normals; degenerate triangles (zero cross product) are removed first, as documented."""
    igl = pytest.importorskip("igl")
    p = positions.astype(np.float64)
    cross = np.cross(p[triangles[:, 1]] - p[triangles[:, 0]], p[triangles[:, 2]] - p[triangles[:, 0]])
    keep = np.linalg.norm(cross, axis=1) > 0
    kind = {
        "angle": igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_ANGLE,
        "area": igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_AREA,
        "uniform": igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_UNIFORM,
    }[weighting]
    return igl.per_vertex_normals(p, triangles[keep].astype(np.int64), kind)


@pytest.mark.parametrize("name", MODEL_FILES)
def test_outline_normals_equal_libigl_on_the_welded_mesh(name):
    positions, triangles = load_model(name)
    group, g = weld_positions(positions)
    first = np.full(g, len(positions))
    np.minimum.at(first, group, np.arange(len(positions)))
    reference = igl_normals(positions[first], group[triangles], "angle")[group]
    ours = outline_normals(positions, triangles, group)
    assert np.isfinite(ours).all()
    np.testing.assert_allclose(ours, reference, atol=1e-5)


@pytest.mark.parametrize("weighting", ["angle", "area", "uniform"])
def test_vertex_normals_equal_libigl(weighting):
    positions, triangles = load_model("Duck.glb")
    np.testing.assert_allclose(
        vertex_normals(positions, triangles, weighting), igl_normals(positions, triangles, weighting), atol=1e-5
    )


def test_face_normals_equal_numpy_cross():
    positions, triangles = load_model("LeePerrySmith.glb")
    p = positions.astype(np.float64)
    cross = np.cross(p[triangles[:, 1]] - p[triangles[:, 0]], p[triangles[:, 2]] - p[triangles[:, 0]])
    np.testing.assert_allclose(face_normals(positions, triangles), cross / np.linalg.norm(cross, axis=1)[:, None],
                               atol=1e-6)


def test_degenerate_triangles_contribute_nothing():
    positions, triangles = split_cube()
    extra = np.array([[-1, -1, -1], [0, 0, 0], [1, 1, 1], [-1, -1, -1]], dtype=np.float32)  # collinear + a point
    positions2 = np.concatenate([positions, extra])
    base = len(positions)
    degenerate = np.array([[base, base + 1, base + 2], [base + 3, base + 3, base + 1], [0, 0, 0]], dtype=np.uint32)
    triangles2 = np.concatenate([triangles, degenerate])
    fn = face_normals(positions2, triangles2)
    np.testing.assert_array_equal(fn[-3:], 0.0)
    group, _ = weld_positions(positions2)
    n = outline_normals(positions2, triangles2, group)
    np.testing.assert_allclose(n[:base], np.sign(positions) / np.sqrt(3), atol=1e-7)
    np.testing.assert_allclose(n[[base, base + 2, base + 3]], np.sign(extra[[0, 2, 3]]) / np.sqrt(3), atol=1e-7)
    # (0, 0, 0) lies on degenerate triangles only: no face direction, no fallback -> +Z.
    np.testing.assert_array_equal(n[base + 1], [0.0, 0.0, 1.0])
    own = np.tile(np.float32([0.0, 1.0, 0.0]), (len(positions2), 1))
    np.testing.assert_array_equal(outline_normals(positions2, triangles2, group, fallback=own)[base + 1], [0, 1, 0])


def test_cancelled_double_sided_sheet_uses_fallback_then_first_face():
    quad = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=np.float32)
    positions = np.concatenate([quad, quad])
    triangles = np.array([[0, 1, 2], [0, 2, 3], [4, 6, 5], [4, 7, 6]], dtype=np.uint32)  # front +Z, back -Z
    group, g = weld_positions(positions)
    assert g == 4
    no_fallback = outline_normals(positions, triangles, group)
    np.testing.assert_array_equal(no_fallback, np.tile([0.0, 0.0, 1.0], (8, 1)))  # first face is the front
    own = np.concatenate([np.tile([0, 0, 2.0], (4, 1)), np.tile([0, 0, -3.0], (4, 1))])
    own[0] = np.nan  # unusable fallback -> first face
    with_fallback = outline_normals(positions, triangles, group, fallback=own)
    expected = np.concatenate([np.tile([0, 0, 1.0], (4, 1)), np.tile([0, 0, -1.0], (4, 1))])
    np.testing.assert_array_equal(with_fallback, expected)


def test_unreferenced_vertex_gets_its_fallback_or_plus_z():
    positions, triangles = split_cube()
    positions = np.concatenate([positions, np.float32([[5, 5, 5]])])
    n = vertex_normals(positions, triangles)
    np.testing.assert_array_equal(n[-1], [0, 0, 1])
    fallback = np.zeros_like(positions)
    fallback[-1] = [3, 0, 4]
    np.testing.assert_allclose(vertex_normals(positions, triangles, fallback=fallback)[-1], [0.6, 0, 0.8])


def test_outline_normals_are_unit_and_shared_within_groups_on_a_split_mesh():
    trimesh = pytest.importorskip("trimesh")
    sphere = trimesh.creation.icosphere(subdivisions=3)
    positions = np.asarray(sphere.vertices, dtype=np.float32)[sphere.faces.reshape(-1)]
    triangles = np.arange(len(positions)).reshape(-1, 3)
    group, g = weld_positions(positions)
    n = outline_normals(positions, triangles, group, weighting="area")
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-6)
    assert all(np.ptp(n[group == k], axis=0).max() == 0.0 for k in range(0, g, 37))
    np.testing.assert_allclose(n, positions / np.linalg.norm(positions, axis=1)[:, None], atol=2e-2)


@pytest.mark.parametrize(
    "kwargs",
    [{"weighting": "cotangent"}, {"groups": np.zeros(3, np.int64)}, {"groups": np.full(24, -1)},
     {"groups": np.zeros(24)}, {"fallback": np.zeros((3, 3))}],
)
def test_bad_input_is_refused(kwargs):
    positions, triangles = split_cube()
    args = {"groups": np.arange(24), **kwargs}
    with pytest.raises(ToonprepError):
        outline_normals(positions, triangles, **args)
