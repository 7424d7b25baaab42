"""Per-vertex tangent frames (MikkTSpace approach, or from the normal alone) and conversion of vectors to and from
tangent space.

Frame convention (glTF, Blender, Unity, three.js): ``tangent = (Tx, Ty, Tz, w)`` with ``w = +1 or -1``; the
bitangent is ``B = cross(N, T) * w``. Tangent-space coordinates are ``x`` along T, ``y`` along B, ``z`` along N.
"""

from __future__ import annotations

import numpy as np

from toonprep.errors import require
from toonprep.geometry.lazy_jit import njit
from toonprep.geometry.weld import _as_points, _as_triangles, exact_row_groups


def generate_tangents(
    positions: np.ndarray, normals: np.ndarray, uvs: np.ndarray, triangles: np.ndarray
) -> np.ndarray:
    """Per-vertex tangents ``(n, 4)`` float32: unit ``xyz`` orthogonal to the vertex normal, ``w = +1 or -1``.

    Inputs: ``positions`` and ``normals`` ``(n, 3)``, ``uvs`` ``(n, 2)`` used as given (``T`` follows increasing u,
    ``B`` increasing v; glTF's TEXCOORD has v pointing *down* the image while the glTF normal-texture convention has
    +Y up, so for glTF pass ``(u, 1 - v)``), ``triangles`` ``(m, 3)``.

    The MikkTSpace approach, per vertex: each triangle with non-zero 3D area and non-zero UV area gives
    ``dP/du`` and ``dP/dv`` (from its edge and UV differences); at each corner they are projected onto the plane
    orthogonal to that vertex's normal, normalised, and weighted by the corner angle measured in that plane. Corners
    whose position, normal and uv are bit-identical are one vertex (as MikkTSpace merges them), so a split mesh gets
    the same frames as the indexed one. The weighted sum of ``dP/du`` is projected again and normalised: that is T.
    ``w`` is the sign of the angle-weighted sum of the triangles' UV orientations (sign of the signed UV area),
    ``+1`` on ties; with normals that agree with the winding this makes ``cross(N, T) * w`` point along ``dP/dv``.

    Differences from the reference implementation: MikkTSpace splits a vertex whose triangles have opposite UV
    orientation (mirror seams sharing vertices) or that are not connected around it into several frames; here a
    vertex keeps one frame and the majority orientation wins. Triangles with zero UV area are ignored here (the
    reference borrows frames from neighbours). A vertex left with no tangent direction, or with a zero normal's
    projection, gets a fixed unit vector orthogonal to its normal (``+X`` projected, or ``+Y`` when the normal is
    within 26 degrees of the X axis) and ``w = +1``. Magnitudes (MikkTSpace's ``fMagS``) are not returned.
    """
    points = _as_points(positions)
    n = points.shape[0]
    tri = _as_triangles(triangles, n)
    normal = _vectors(normals, n, 3, "normals")
    uv = _vectors(uvs, n, 2, "uvs")
    unit_normal = _unit_rows(normal)
    group, g = exact_row_groups(np.concatenate([points.astype(np.float64), normal, uv], axis=1))
    acc = _accumulate_tangents(points, unit_normal, uv, tri, group, g)[group]
    t = acc[:, :3] - unit_normal * (acc[:, :3] * unit_normal).sum(1, keepdims=True)
    length = np.linalg.norm(t, axis=1)
    lost = ~(length > 1e-12 * np.linalg.norm(acc[:, :3], axis=1)) | (length == 0)
    out = np.empty((n, 4), dtype=np.float32)
    out[:, :3] = _unit_rows(t)
    out[lost, :3] = _any_tangent(unit_normal[lost])
    out[:, 3] = np.where((acc[:, 3] >= 0) | lost, 1.0, -1.0)
    return out


def basis_tangents(normals: np.ndarray) -> np.ndarray:
    """Per-vertex tangents ``(n, 4)`` float32 built from the normal alone, for meshes without UVs.

    The branchless orthonormal basis of Duff et al., "Building an Orthonormal Basis, Revisited" (JCGT 2017): with
    ``N = (x, y, z)`` normalised (in float64), ``s = copysign(1, z)``, ``a = -1 / (s + z)``, ``b = x * y * a``,
    ``T = (1 + s * x * x * a, s * b, -s * x)`` and ``w = +1``; the shader's ``B = cross(N, T) * w`` is then
    ``(b, s + y * y * a, -y)``, so ``(T, B, N)`` is a right-handed orthonormal frame. A zero normal is taken as +Z
    (as :func:`to_tangent_space` does). ``T`` is a function of the normal only, so vertices with bit-identical
    normals (welded copies of one position) get bit-identical tangents, and the result does not depend on vertex
    order. The frame turns continuously with the normal except across ``z = 0`` where ``s`` flips sign (a
    rotation about N, harmless for per-vertex data decoded in the same frame it was encoded in).
    """
    array = np.asarray(normals)
    require(array.ndim == 2 and array.shape[1] == 3, f"normals must have shape (n, 3), got {array.shape}")
    nrm = _vectors(array, array.shape[0], 3, "normals")
    if np.shares_memory(nrm, array):
        nrm = nrm.copy()  # normalised in place below
    scale = np.abs(nrm).max(axis=1)  # scaled to a largest component of 1 first: no underflow for tiny normals
    zero = ~(scale > 0)
    nrm /= np.where(zero, 1.0, scale)[:, None]
    nrm[zero] = (0.0, 0.0, 1.0)
    nrm /= np.sqrt(np.einsum("ij,ij->i", nrm, nrm))[:, None]
    x, y, z = nrm[:, 0], nrm[:, 1], nrm[:, 2]
    s = np.copysign(1.0, z)
    a = -1.0 / (s + z)
    sx = s * x
    out = np.empty((nrm.shape[0], 4), dtype=np.float32)
    out[:, 0] = 1.0 + sx * x * a
    out[:, 1] = sx * y * a  # s * b
    out[:, 2] = -sx
    out[:, 3] = 1.0
    return out


def to_tangent_space(vectors: np.ndarray, normals: np.ndarray, tangents: np.ndarray) -> np.ndarray:
    """Tangent-space coordinates ``(x, y, z)`` ``(n, 3)`` float32 of ``vectors`` ``(n, 3)``: the solution of
    ``x*T + y*B + z*N = v`` in the frame shaders build, so :func:`from_tangent_space` (and a shader) gets ``v`` back.

    The frame, as glTF viewers, Unity and three.js build it in the vertex shader: ``N = normalize(normals)``,
    ``T = normalize(tangents[:, :3])``, ``B = cross(N, T) * w`` with ``w = -1`` when ``tangents[:, 3] < 0`` else
    ``+1``. It is not re-orthogonalised (shaders do not do it either): when ``T`` is orthogonal to ``N`` the
    coordinates are the dot products ``(v.T, v.B, v.N)``, otherwise the 3x3 system is solved. A zero normal becomes
    +Z, and a zero tangent or one within 1e-6 rad of the normal's direction (no frame) is replaced by the fixed
    orthogonal vector of :func:`generate_tangents`, so the result is always finite.
    """
    t, b, nrm, v = _frame_and_vectors(vectors, normals, tangents)
    frame = np.stack([t, b, nrm], axis=2)  # columns T, B, N
    return np.linalg.solve(frame, v[:, :, None])[:, :, 0].astype(np.float32)


def from_tangent_space(coordinates: np.ndarray, normals: np.ndarray, tangents: np.ndarray) -> np.ndarray:
    """``x*T + y*B + z*N`` ``(n, 3)`` float32, the frame of :func:`to_tangent_space` (what a shader computes)."""
    t, b, nrm, c = _frame_and_vectors(coordinates, normals, tangents)
    return (c[:, :1] * t + c[:, 1:2] * b + c[:, 2:3] * nrm).astype(np.float32)


def _vectors(values: np.ndarray, n: int, width: int, what: str) -> np.ndarray:
    array = np.asarray(values)
    require(array.shape == (n, width), f"{what} must have shape ({n}, {width}), got {array.shape}")
    require(np.issubdtype(array.dtype, np.number), f"{what} must be numbers, got {array.dtype}")
    array = array.astype(np.float64, copy=False)
    require(bool(np.isfinite(array).all()), f"{what} contain NaN or infinite values")
    return array


def _unit_rows(v: np.ndarray) -> np.ndarray:
    """Rows normalised; zero rows stay zero."""
    length = np.linalg.norm(v, axis=1, keepdims=True)
    return np.divide(v, length, out=np.zeros_like(v), where=length > 0)


def _any_tangent(normal: np.ndarray) -> np.ndarray:
    """A unit vector orthogonal to each unit (or zero) normal: +X projected, or +Y for normals near X."""
    axis = np.zeros_like(normal)
    near_x = np.abs(normal[:, 0]) > 0.9
    axis[~near_x, 0] = 1.0
    axis[near_x, 1] = 1.0
    return _unit_rows(axis - normal * (axis * normal).sum(1, keepdims=True))


def _frame_and_vectors(vectors, normals, tangents):
    """The shader frame ``(T, B, N)`` of :func:`to_tangent_space` and the vectors, all float64 ``(n, 3)``."""
    v = np.asarray(vectors, dtype=np.float64)
    require(v.ndim == 2 and v.shape[1] == 3, f"vectors must have shape (n, 3), got {v.shape}")
    n = v.shape[0]
    nrm = _unit_rows(_vectors(normals, n, 3, "normals"))
    nrm[~nrm.any(axis=1), 2] = 1.0
    tan4 = _vectors(tangents, n, 4, "tangents")
    t = _unit_rows(tan4[:, :3])
    no_frame = np.linalg.norm(np.cross(nrm, t), axis=1) < 1e-6
    t[no_frame] = _any_tangent(nrm[no_frame])
    b = np.cross(nrm, t) * np.where(tan4[:, 3] < 0, -1.0, 1.0)[:, None]
    return t, b, nrm, v


@njit(cache=True, inline="always")
def _edge(points, a, b):
    return (np.float64(points[b, 0]) - points[a, 0], np.float64(points[b, 1]) - points[a, 1],
            np.float64(points[b, 2]) - points[a, 2])


@njit(cache=True, inline="always")
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, inline="always")
def _cross_length(a, b):
    x = a[1] * b[2] - a[2] * b[1]
    y = a[2] * b[0] - a[0] * b[2]
    z = a[0] * b[1] - a[1] * b[0]
    return np.sqrt(x * x + y * y + z * z)


@njit(cache=True, inline="always")
def _project(v, nrm):
    """``v`` with its component along the unit (or zero) vector ``nrm`` removed."""
    d = _dot(v, nrm)
    return (v[0] - d * nrm[0], v[1] - d * nrm[1], v[2] - d * nrm[2])


@njit(cache=True)
def _accumulate_tangents(points, normal, uv, tri, group, g):
    """Per corner group: sum of angle * unit projected dP/du (columns 0-2) and of angle * UV orientation (3)."""
    acc = np.zeros((g, 4), dtype=np.float64)
    for f in range(tri.shape[0]):
        corners = (tri[f, 0], tri[f, 1], tri[f, 2])
        e1 = _edge(points, corners[0], corners[1])
        e2 = _edge(points, corners[0], corners[2])
        du1, dv1 = uv[corners[1], 0] - uv[corners[0], 0], uv[corners[1], 1] - uv[corners[0], 1]
        du2, dv2 = uv[corners[2], 0] - uv[corners[0], 0], uv[corners[2], 1] - uv[corners[0], 1]
        det = du1 * dv2 - du2 * dv1
        if det == 0.0 or _cross_length(e1, e2) == 0.0:
            continue
        dpdu = ((e1[0] * dv2 - e2[0] * dv1) / det, (e1[1] * dv2 - e2[1] * dv1) / det,
                (e1[2] * dv2 - e2[2] * dv1) / det)
        orientation = 1.0 if det > 0.0 else -1.0
        for k in range(3):
            v = corners[k]
            nv = (normal[v, 0], normal[v, 1], normal[v, 2])
            s = _project(dpdu, nv)
            s_length = np.sqrt(_dot(s, s))
            if s_length == 0.0:
                continue
            # Corner angle between the two edges leaving v, measured in v's tangent plane.
            a = _project(_edge(points, v, corners[(k + 1) % 3]), nv)
            b = _project(_edge(points, v, corners[(k + 2) % 3]), nv)
            angle = np.arctan2(_cross_length(a, b), _dot(a, b))
            q = group[v]
            acc[q, 0] += angle * s[0] / s_length
            acc[q, 1] += angle * s[1] / s_length
            acc[q, 2] += angle * s[2] / s_length
            acc[q, 3] += angle * orientation
    return acc
