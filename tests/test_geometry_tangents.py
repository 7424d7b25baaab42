"""Tangent frames against analytic surfaces (planes, a cylinder), real models, and round trips."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from toonprep.errors import ToonprepError
from toonprep.geometry.tangents import basis_tangents, from_tangent_space, generate_tangents, to_tangent_space

MODELS = Path("/work/shared/models")


def rotation(seed: int) -> np.ndarray:
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def flat_grid(u_of_xy, v_of_xy, seed=0):
    """A 4x4 vertex grid in the rotated z = 0 plane, normals +z rotated, UVs from the given functions of (x, y)."""
    x, y = np.meshgrid(np.linspace(0, 1, 4), np.linspace(0, 1, 4), indexing="ij")
    x, y = x.ravel(), y.ravel()
    r = rotation(seed)
    positions = np.stack([x, y, np.zeros_like(x)], 1) @ r.T
    normals = np.tile(r[:, 2], (16, 1))
    uvs = np.stack([u_of_xy(x, y), v_of_xy(x, y)], 1)
    idx = np.arange(16).reshape(4, 4)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    triangles = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return positions, normals, uvs, triangles, r


@pytest.mark.parametrize("seed", range(3))
def test_flat_grid_tangent_is_dpdu_even_for_a_skewed_layout(seed):
    positions, normals, uvs, triangles, r = flat_grid(lambda x, y: 2 * x + 0.5 * y + 3, lambda x, y: y - 1, seed)
    # u = 2x + y/2, v = y  =>  dP/du = x-axis / 2, dP/dv = (-1/4, 1): T is the rotated x axis.
    tangents = generate_tangents(positions, normals, uvs, triangles)
    assert tangents.dtype == np.float32 and tangents.shape == (16, 4)
    np.testing.assert_allclose(tangents[:, :3], np.tile(r[:, 0], (16, 1)), atol=1e-6)
    np.testing.assert_array_equal(tangents[:, 3], 1.0)


def test_mirrored_uvs_flip_handedness_and_keep_b_along_dpdv():
    positions, normals, uvs, triangles, r = flat_grid(lambda x, y: 1 - x, lambda x, y: y, seed=4)
    tangents = generate_tangents(positions, normals, uvs, triangles)
    np.testing.assert_allclose(tangents[:, :3], np.tile(-r[:, 0], (16, 1)), atol=1e-6)
    np.testing.assert_array_equal(tangents[:, 3], -1.0)
    bitangent = np.cross(normals, tangents[:, :3]) * tangents[:, 3:]
    np.testing.assert_allclose(bitangent, np.tile(r[:, 1], (16, 1)), atol=1e-6)  # dP/dv direction


def test_cylinder_tangents_follow_the_circumference():
    columns, rows = 24, 5
    theta = np.linspace(0, 2 * np.pi, columns + 1)  # seam: first and last column share positions, not uvs
    z = np.linspace(-1, 1, rows)
    th, zz = np.meshgrid(theta, z, indexing="ij")
    th, zz = th.ravel(), zz.ravel()
    positions = np.stack([np.cos(th), np.sin(th), zz], 1).astype(np.float32)
    normals = np.stack([np.cos(th), np.sin(th), np.zeros_like(th)], 1)
    uvs = np.stack([np.repeat(np.arange(columns + 1) / columns, rows), (zz + 1) / 2], 1)
    idx = np.arange((columns + 1) * rows).reshape(columns + 1, rows)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    triangles = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    tangents = generate_tangents(positions, normals, uvs, triangles)
    np.testing.assert_allclose(tangents[:, :3], np.stack([-np.sin(th), np.cos(th), 0 * th], 1), atol=1e-6)
    np.testing.assert_array_equal(tangents[:, 3], 1.0)


def load_textured(name: str):
    trimesh = pytest.importorskip("trimesh")
    path = MODELS / name
    if not path.exists():
        pytest.skip(f"{path} is not available")
    mesh = trimesh.load(path, force="mesh", process=False)
    return (np.asarray(mesh.vertices), np.asarray(mesh.vertex_normals), np.asarray(mesh.visual.uv),
            np.asarray(mesh.faces))


@pytest.mark.parametrize("name", ["Duck.glb", "DamagedHelmet.glb", "LeePerrySmith.glb"])
def test_real_model_frames_are_orthonormal_and_follow_the_uv_gradient(name):
    positions, normals, uvs, triangles = load_textured(name)
    tangents = generate_tangents(positions, normals, uvs, triangles)
    t, w = tangents[:, :3].astype(np.float64), tangents[:, 3]
    unit_n = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    assert np.isfinite(tangents).all() and set(np.unique(w)) <= {-1.0, 1.0}
    np.testing.assert_allclose(np.linalg.norm(t, axis=1), 1.0, atol=1e-6)
    np.testing.assert_allclose((t * unit_n).sum(1), 0.0, atol=1e-6)
    # Oracle per triangle corner: the face's own dP/du and dP/dv (independent 2x2 solve with numpy).
    p, uv = positions[triangles], uvs[triangles]
    edges = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]], 1)  # (m, 2, 3)
    duv = np.stack([uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]], 1)  # (m, 2, 2)
    det = np.linalg.det(duv)
    # Vertices whose triangles have opposite UV orientation (mirror seams) keep one frame here: leave them out.
    orientation_sum, count = np.zeros(len(positions)), np.zeros(len(positions))
    np.add.at(orientation_sum, triangles, np.sign(det)[:, None])
    np.add.at(count, triangles, 1)
    mixed = np.abs(orientation_sum) < count
    good = (np.abs(det) > 1e-12) & ~mixed[triangles].any(axis=1)
    dp = np.linalg.solve(duv[good], edges[good])  # rows: dP/du, dP/dv
    corner_t, corner_w = t[triangles[good]], w[triangles[good]]
    bitangent = np.cross(unit_n[triangles[good]], corner_t) * corner_w[..., None]
    agree_t = (corner_t * dp[:, None, 0]).sum(-1) > 0
    agree_b = (bitangent * dp[:, None, 1]).sum(-1) > 0
    assert agree_t.mean() > 0.995 and agree_b.mean() > 0.995


def test_split_corners_get_the_frames_of_the_indexed_mesh():
    positions, normals, uvs, triangles = load_textured("Duck.glb")
    indexed = generate_tangents(positions, normals, uvs, triangles)
    corners = triangles.reshape(-1)
    split_triangles = np.arange(len(corners)).reshape(-1, 3)
    split = generate_tangents(positions[corners], normals[corners], uvs[corners], split_triangles)
    np.testing.assert_allclose(split, indexed[corners], atol=1e-6)


def test_uv_degenerate_triangles_get_a_fallback_frame():
    positions, normals, _, triangles, r = flat_grid(lambda x, y: x, lambda x, y: y, seed=2)
    tangents = generate_tangents(positions, normals, np.zeros((16, 2)), triangles)
    assert np.isfinite(tangents).all()
    np.testing.assert_allclose(np.linalg.norm(tangents[:, :3], axis=1), 1.0, atol=1e-6)
    np.testing.assert_allclose(tangents[:, :3] @ r[:, 2], 0.0, atol=1e-6)
    np.testing.assert_array_equal(tangents[:, 3], 1.0)


def shader_decode(c: np.ndarray, normals: np.ndarray, tangents: np.ndarray) -> np.ndarray:
    """The GLSL of shaders/outline_normal.glsl, written out with numpy."""
    n = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    t = tangents[:, :3] / np.linalg.norm(tangents[:, :3], axis=1, keepdims=True)
    b = np.cross(n, t) * tangents[:, 3:]
    return t * c[:, :1] + b * c[:, 1:2] + n * c[:, 2:3]


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), arrays(np.float64, (8, 3), elements=st.floats(-10, 10)))
def test_tangent_space_round_trip_matches_the_shader_frame(seed, vectors):
    rng = np.random.default_rng(seed)
    normals = rng.normal(size=(8, 3))
    tangents = np.concatenate([rng.normal(size=(8, 3)), rng.choice([-1.0, 1.0], size=(8, 1))], 1)
    # Keep frames well conditioned (T at least 30 degrees away from N), as real tangents are.
    cosine = np.abs((normals * tangents[:, :3]).sum(1)) / np.linalg.norm(normals, axis=1)
    cosine /= np.linalg.norm(tangents[:, :3], axis=1)
    tangents[cosine > 0.85, :3] = np.cross(normals[cosine > 0.85], [0.3, 0.4, 0.5])
    local = to_tangent_space(vectors, normals, tangents)
    np.testing.assert_allclose(shader_decode(local.astype(np.float64), normals, tangents), vectors, atol=1e-4)
    np.testing.assert_allclose(from_tangent_space(local, normals, tangents), vectors, atol=1e-4)


def test_orthonormal_frames_give_dot_products_and_keep_lengths():
    rng = np.random.default_rng(3)
    normals = rng.normal(size=(50, 3))
    t = np.cross(normals, rng.normal(size=(50, 3)))
    tangents = np.concatenate([t, np.where(rng.random((50, 1)) < 0.5, -1.0, 1.0)], 1)
    vectors = rng.normal(size=(50, 3))
    n_hat = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    t_hat = t / np.linalg.norm(t, axis=1, keepdims=True)
    b_hat = np.cross(n_hat, t_hat) * tangents[:, 3:]
    expected = np.stack([(vectors * t_hat).sum(1), (vectors * b_hat).sum(1), (vectors * n_hat).sum(1)], 1)
    np.testing.assert_allclose(to_tangent_space(vectors, normals, tangents), expected, atol=1e-5)


def test_tangent_space_axes_are_x_t_y_b_z_n():
    normals = np.array([[0.0, 0.0, 2.0], [0.0, 0.0, 1.0]])
    tangents = np.array([[3.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, -1.0]])
    for vector, expected in (([1, 0, 0], [[1, 0, 0], [1, 0, 0]]), ([0, 1, 0], [[0, 1, 0], [0, -1, 0]]),
                             ([0, 0, 1], [[0, 0, 1], [0, 0, 1]])):
        np.testing.assert_allclose(to_tangent_space(np.tile(vector, (2, 1)), normals, tangents), expected, atol=1e-7)


def test_degenerate_frames_stay_finite():
    normals = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    tangents = np.array([[1.0, 0.0, 0.0, 1.0], [0.0, 3.0, 0.0, 1.0]])  # zero normal; tangent parallel to normal
    vectors = np.array([[0.3, -0.2, 0.9], [0.1, 0.7, -0.4]])
    local = to_tangent_space(vectors, normals, tangents)
    assert np.isfinite(local).all()
    np.testing.assert_allclose(from_tangent_space(local, normals, tangents), vectors, atol=1e-6)


def test_bad_input_is_refused():
    positions, normals, uvs, triangles, _ = flat_grid(lambda x, y: x, lambda x, y: y)
    with pytest.raises(ToonprepError):
        generate_tangents(positions, normals, uvs[:, :1], triangles)
    with pytest.raises(ToonprepError):
        generate_tangents(positions, normals * np.nan, uvs, triangles)
    with pytest.raises(ToonprepError):
        to_tangent_space(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)))


# ------------------------------------------------------------------------------------- frame from the normal alone
def duff_frame(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Duff et al. 2017, listing 3, written out per vector in plain Python (the reference for the vectorised one)."""
    x, y, z = (float(c) for c in n)
    sign = math.copysign(1.0, z)
    a = -1.0 / (sign + z)
    b = x * y * a
    return np.array([1.0 + sign * x * x * a, sign * b, -sign * x]), np.array([b, sign + y * y * a, -y])


@settings(max_examples=300, deadline=None)
@given(arrays(np.float64, (3,), elements=st.floats(-1e3, 1e3)))
def test_basis_tangents_give_duffs_right_handed_orthonormal_frame(v):
    largest = np.abs(v).max()
    n = v / largest / np.linalg.norm(v / largest) if largest > 0 else np.array([0.0, 0.0, 1.0])  # no underflow
    tangent = basis_tangents(v[None, :])[0].astype(np.float64)
    t_ref, b_ref = duff_frame(n)
    np.testing.assert_allclose(tangent[:3], t_ref, atol=1e-6)
    assert tangent[3] == 1.0
    bitangent = np.cross(n, tangent[:3]) * tangent[3]  # what shaders build
    np.testing.assert_allclose(bitangent, b_ref, atol=1e-6)
    assert abs(np.linalg.norm(tangent[:3]) - 1) < 1e-6 and abs(tangent[:3] @ n) < 1e-6
    assert np.linalg.det(np.stack([tangent[:3], bitangent, n])) > 0.999


def test_basis_tangents_at_the_poles_zero_normals_and_signed_zero():
    normals = np.array([[0, 0, 1], [0, 0, -1], [0, 0, -0.0], [0, 0, 0], [-0.0, -0.0, -0.0], [1e-30, 0, -1]])
    tangents = basis_tangents(normals)
    assert np.isfinite(tangents).all()
    np.testing.assert_allclose(np.linalg.norm(tangents[:, :3], axis=1), 1.0, atol=1e-7)
    np.testing.assert_array_equal(tangents[3], [1, 0, 0, 1])  # a zero normal is +Z, as in to_tangent_space
    frame = np.cross(np.array([[0, 0, 1], [0, 0, -1]], float), tangents[:2, :3])
    assert (np.abs(frame).sum(axis=1) > 0.99).all()


def test_basis_tangents_are_a_function_of_the_normal_and_round_trip_through_the_shader_frame():
    rng = np.random.default_rng(3)
    normals = rng.normal(size=(5000, 3)).astype(np.float32)
    shuffled = rng.permutation(len(normals))
    np.testing.assert_array_equal(basis_tangents(normals)[shuffled], basis_tangents(normals[shuffled]))
    doubled = np.concatenate([normals, normals * 3.0])  # same direction, other length: same frame
    tangents = basis_tangents(doubled)
    np.testing.assert_allclose(tangents[:5000], tangents[5000:], atol=1e-7)
    vectors = rng.normal(size=(5000, 3))
    local = to_tangent_space(vectors, normals, tangents[:5000])
    np.testing.assert_allclose(from_tangent_space(local, normals, tangents[:5000]), vectors, rtol=1e-4, atol=1e-4)


def test_basis_tangents_refuse_bad_input():
    with pytest.raises(ToonprepError, match="shape"):
        basis_tangents(np.zeros((4, 2)))
    with pytest.raises(ToonprepError, match="NaN"):
        basis_tangents(np.array([[np.nan, 0, 1]]))
