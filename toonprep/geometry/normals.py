"""Face normals, vertex normals and outline normals (vertex normals of the welded mesh, scattered back).

Conventions: triangles are counter-clockwise seen from the front, so the face normal is
``normalize(cross(p1 - p0, p2 - p0))``. A triangle is *degenerate* when that cross product is exactly zero (computed
in float64; for float32 input the test is exact: it is zero exactly when the three corners are collinear).
Degenerate triangles contribute nothing to any vertex. Weightings of a face's unit normal at a corner:

* ``"angle"`` (default): the corner angle, as Blender, MikkTSpace and libigl's angle weighting do; it does not
  depend on how a polygon was triangulated.
* ``"area"``: the triangle area.
* ``"uniform"``: 1 per triangle.
"""

from __future__ import annotations

import numpy as np

from toonprep.errors import require
from toonprep.geometry.lazy_jit import njit, prefer_numpy
from toonprep.geometry.weld import _as_points, _as_triangles

WEIGHTINGS = ("angle", "area", "uniform")

# A group whose weighted sum is shorter than this fraction of its total weight has no direction (for example the
# front and back of a welded double-sided sheet cancel out); it falls back as documented in outline_normals.
_CANCELLED = 1e-6


def face_normals(positions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Unit normals ``(m, 3)`` float32 of the triangles ``(m, 3)`` over ``positions`` ``(n, 3)``.

    ``normalize(cross(p1 - p0, p2 - p0))`` computed in float64; a degenerate triangle gets ``(0, 0, 0)``.
    """
    points = _as_points(positions)
    tri = _as_triangles(triangles, points.shape[0])
    return (_face_normals_numpy if prefer_numpy(tri.shape[0]) else _face_normals)(points, tri)


def vertex_normals(
    positions: np.ndarray,
    triangles: np.ndarray,
    weighting: str = "angle",
    fallback: np.ndarray | None = None,
) -> np.ndarray:
    """Unit vertex normals ``(n, 3)`` float32 of an indexed triangle mesh: the weighted sum of the unit normals of
    the non-degenerate triangles around each vertex, normalised.

    Vertices that share a position but not an index are *not* averaged (see :func:`outline_normals` for that).
    A vertex left without a direction gets one as described in :func:`outline_normals`; never NaN.
    """
    points = _as_points(positions)
    n = points.shape[0]
    return outline_normals(points, triangles, np.arange(n, dtype=np.int64), weighting, fallback)


def outline_normals(
    positions: np.ndarray,
    triangles: np.ndarray,
    groups: np.ndarray,
    weighting: str = "angle",
    fallback: np.ndarray | None = None,
) -> np.ndarray:
    """Normals of the welded mesh, scattered back to every vertex: ``(n, 3)`` float32, unit length.

    ``groups`` ``(n,)`` integer in ``[0, g)`` (from :func:`toonprep.geometry.weld.weld_positions`) says which welded
    vertex each vertex is. Every corner of every non-degenerate triangle adds the triangle's weighted unit normal to
    its group; each group's sum is normalised and given to all its vertices, so vertices in one group (one position:
    UV seams, hard edges, split meshes) get exactly the same direction and an inverted hull does not crack. With
    ``groups = arange(n)`` this is :func:`vertex_normals`.

    A group whose sum has no direction (no non-degenerate triangle, or a sum shorter than 1e-6 of its total weight,
    as when the two sides of a welded double-sided sheet cancel) gives each of its vertices, in this order:
    ``fallback[i]`` normalised (``fallback`` ``(n, 3)``, typically the vertex's own NORMAL) when it is finite and
    non-zero; else the unit normal of the first non-degenerate triangle (in triangle order) with a corner in the
    group; else ``(0, 0, 1)``.
    """
    points = _as_points(positions)
    n = points.shape[0]
    tri = _as_triangles(triangles, n)
    require(weighting in WEIGHTINGS, f"normal weighting must be one of {', '.join(WEIGHTINGS)}, got {weighting!r}")
    group = np.asarray(groups)
    require(group.shape == (n,), f"groups must have shape ({n},), got {group.shape}")
    require(np.issubdtype(group.dtype, np.integer), f"groups must be integers, got {group.dtype}")
    group = group.astype(np.int64, copy=False)
    g = int(group.max()) + 1 if n else 0
    require(n == 0 or int(group.min()) >= 0, "groups must be >= 0")
    if fallback is None:
        fallback_rows = np.zeros((0, 3), dtype=np.float32)
    else:
        fallback_rows = np.asarray(fallback)
        require(fallback_rows.shape == (n, 3), f"fallback must have shape ({n}, 3), got {fallback_rows.shape}")
        if fallback_rows.dtype != np.float32:  # float32 is read as float64 by the kernels, without a copy here
            fallback_rows = fallback_rows.astype(np.float64, copy=False)
    mode = WEIGHTINGS.index(weighting)
    # No numba start-up for small meshes: the numpy path gives the same bits. Resolving is numpy at every size.
    accumulate = _accumulate_numpy if prefer_numpy(3 * tri.shape[0] + n) else _accumulate
    acc, first_face = accumulate(points, tri, group, g, mode)
    return _resolve(points, tri, group, acc, first_face, fallback_rows)


def _face_normals(points, tri):
    """:func:`face_normals` by :func:`_face_normals_kernel` (the array is made here: see :func:`_accumulate`)."""
    out = np.zeros((tri.shape[0], 3), dtype=np.float32)
    _face_normals_kernel(points, tri, out)
    return out


@njit(cache=True)
def _face_normals_kernel(points, tri, out):
    """:func:`_face_normals`' loop: fills ``out`` (zeros) where a triangle is not degenerate."""
    for t in range(tri.shape[0]):
        nx, ny, nz, length = _triangle_cross(points, tri, t)
        if length > 0.0:
            out[t, 0] = nx / length
            out[t, 1] = ny / length
            out[t, 2] = nz / length


@njit(cache=True)
def _triangle_cross(points, tri, t):
    """``cross(p1 - p0, p2 - p0)`` in float64 and its length."""
    a, b, c = tri[t, 0], tri[t, 1], tri[t, 2]
    ux = np.float64(points[b, 0]) - points[a, 0]
    uy = np.float64(points[b, 1]) - points[a, 1]
    uz = np.float64(points[b, 2]) - points[a, 2]
    vx = np.float64(points[c, 0]) - points[a, 0]
    vy = np.float64(points[c, 1]) - points[a, 1]
    vz = np.float64(points[c, 2]) - points[a, 2]
    nx = uy * vz - uz * vy
    ny = uz * vx - ux * vz
    nz = ux * vy - uy * vx
    return nx, ny, nz, np.sqrt(nx * nx + ny * ny + nz * nz)


def _atan_unit_poly(small):
    """``atan(small)`` for ``small`` in [0, 1], a scalar or an array: ``small * P(small^2)``, max error 2.8e-10 rad
    (least-squares Chebyshev fit). Estrin's scheme: the terms are independent, so the latency is a third of Horner's
    (the kernel loop is latency-bound). One expression for the kernel and the numpy path, so both give the same bits.
    """
    s = small * small
    s2 = s * s
    s4 = s2 * s2
    q0 = (0.9999999996145259 - 0.3333332366562724 * s) + (0.1999959585418113 - 0.14279048416971454 * s) * s2
    q1 = (0.11053784753542825 - 0.08796117557912167 * s) + (0.0671011398869363 - 0.044273668249025906 * s) * s2
    q2 = (0.02220345488350471 - 0.007166164876353808 * s) + 0.0010844927459682852 * s2
    return small * (q0 + q1 * s4 + q2 * (s4 * s4))


_atan_unit = njit(cache=True)(_atan_unit_poly)  # the kernels' scalar version


@njit(cache=True)
def _corner_angle(sine, cosine):
    """``atan2(sine, cosine)`` for ``sine > 0`` (both scaled alike), in [0, pi], error below 1e-9 rad.

    A polynomial instead of ``np.arctan2``, which is 3 times slower and dominated angle-weighted normals."""
    c = abs(cosine)
    low = c if c < sine else sine  # min and max as numba's builtins pick them, without compiling those
    high = c if c > sine else sine
    angle = _atan_unit(low / high)
    angle = 0.5 * np.pi - angle if sine > c else angle
    return np.pi - angle if cosine < 0.0 else angle


def _accumulate(points, tri, group, g, mode):
    """Per group: weighted sum of unit face normals (columns 0-2), total weight (column 3), first face touching it
    (``(acc (g, 4) float32, first_face (g,) int64)``). mode 0: corner angle, 1: area, 2: uniform.

    The arrays are made here and filled by :func:`_accumulate_kernel`, so that the kernel compiles no numpy
    allocation (each costs numba 0.05-0.3 s to compile on an empty cache)."""
    acc = np.zeros((g, 4), dtype=np.float32)  # float32 halves the random-access traffic; terms are float64
    first_face = np.full(g, -1, dtype=np.int64)
    _accumulate_kernel(points, tri, group, mode, acc, first_face)
    return acc, first_face


@njit(cache=True)
def _accumulate_kernel(points, tri, group, mode, acc, first_face):
    """:func:`_accumulate`'s loop: adds into ``acc`` (zeros) and sets ``first_face`` (all -1)."""
    for t in range(tri.shape[0]):
        nx, ny, nz, length = _triangle_cross(points, tri, t)
        if length == 0.0:
            continue
        inverse = 1.0 / length
        nx *= inverse
        ny *= inverse
        nz *= inverse
        a, b, c = tri[t, 0], tri[t, 1], tri[t, 2]
        if mode == 0:
            # Angle at a corner = atan2(|e1 x e2|, e1 . e2); |e1 x e2| is the same `length` at all three corners.
            ab0 = np.float64(points[b, 0]) - points[a, 0]
            ab1 = np.float64(points[b, 1]) - points[a, 1]
            ab2 = np.float64(points[b, 2]) - points[a, 2]
            ac0 = np.float64(points[c, 0]) - points[a, 0]
            ac1 = np.float64(points[c, 1]) - points[a, 1]
            ac2 = np.float64(points[c, 2]) - points[a, 2]
            bc0 = ac0 - ab0
            bc1 = ac1 - ab1
            bc2 = ac2 - ab2
            wa = _corner_angle(length, ab0 * ac0 + ab1 * ac1 + ab2 * ac2)
            wb = _corner_angle(length, -(ab0 * bc0 + ab1 * bc1 + ab2 * bc2))
            wc = np.pi - wa - wb
            if wc < 0.0:
                wc = 0.0
        elif mode == 1:
            wa = wb = wc = 0.5 * length
        else:
            wa = wb = wc = 1.0
        for v, w in ((a, wa), (b, wb), (c, wc)):
            k = group[v]
            acc[k, 0] += w * nx
            acc[k, 1] += w * ny
            acc[k, 2] += w * nz
            acc[k, 3] += w
            if first_face[k] < 0:
                first_face[k] = t


# ------------------------------------------------------------------------------------------------ numpy paths
# The kernels above, vectorised, for small meshes (lazy_jit.prefer_numpy): the same float64 operations in the same order
# (float32 stores where the kernels store float32, sums in the kernels' order), so the results are bit-identical.


def _crosses_numpy(points, tri):
    """Per triangle: corner positions' float64 edges ``p1 - p0``, ``p2 - p0``, their cross product and its length."""
    p = points.astype(np.float64, copy=False)
    a, b, c = p[tri[:, 0]], p[tri[:, 1]], p[tri[:, 2]]
    u, v = b - a, c - a
    nx = u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1]
    ny = u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2]
    nz = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    return u, v, nx, ny, nz, np.sqrt(nx * nx + ny * ny + nz * nz)


def _face_normals_numpy(points, tri):
    _, _, nx, ny, nz, length = _crosses_numpy(points, tri)
    out = np.zeros((tri.shape[0], 3), dtype=np.float32)
    keep = length > 0.0
    out[keep] = np.stack([nx[keep] / length[keep], ny[keep] / length[keep], nz[keep] / length[keep]], axis=1)
    return out


def _corner_angle_numpy(sine, cosine):
    """:func:`_corner_angle` on arrays."""
    c = np.abs(cosine)
    angle = _atan_unit_poly(np.minimum(sine, c) / np.maximum(sine, c))
    angle = np.where(sine > c, 0.5 * np.pi - angle, angle)
    return np.where(cosine < 0.0, np.pi - angle, angle)


def _accumulate_numpy(points, tri, group, g, mode):
    """:func:`_accumulate` vectorised; ``np.add.at`` adds in index order, one float32 rounding per term, as the
    kernel's ``acc[k] += w * n`` does."""
    u, v, nx, ny, nz, length = _crosses_numpy(points, tri)
    live = np.flatnonzero(length != 0.0)
    u, v, length = u[live], v[live], length[live]
    inverse = 1.0 / length
    unit = np.stack([nx[live] * inverse, ny[live] * inverse, nz[live] * inverse], axis=1)
    if mode == 0:
        bc = v - u
        wa = _corner_angle_numpy(length, u[:, 0] * v[:, 0] + u[:, 1] * v[:, 1] + u[:, 2] * v[:, 2])
        wb = _corner_angle_numpy(length, -(u[:, 0] * bc[:, 0] + u[:, 1] * bc[:, 1] + u[:, 2] * bc[:, 2]))
        wc = np.maximum(np.pi - wa - wb, 0.0)
        weights = np.stack([wa, wb, wc], axis=1)  # (live, 3 corners)
    elif mode == 1:
        weights = np.repeat((0.5 * length)[:, None], 3, axis=1)
    else:
        weights = np.ones((live.shape[0], 3))
    terms = np.empty((live.shape[0], 3, 4))  # per corner: w * n (3), w
    terms[:, :, :3] = weights[:, :, None] * unit[:, None, :]
    terms[:, :, 3] = weights
    corners = group[tri[live].reshape(-1)]
    acc = np.zeros((g, 4), dtype=np.float32)
    np.add.at(acc, corners, terms.reshape(-1, 4))
    first_face = np.full(g, tri.shape[0], dtype=np.int64)
    np.minimum.at(first_face, corners, np.repeat(live, 3))
    first_face[first_face == tri.shape[0]] = -1
    return acc, first_face


# ------------------------------------------------------------------------------------------------ resolving
def _resolve(points, tri, group, acc, first_face, fallback):
    """Normalise each group's sum (float32 length of the float32 sums) and scatter it to the vertices, applying the
    documented fallbacks: ``(n, 3)`` float32. numpy at every size: the scatter is one ``np.take``, as fast as a
    kernel's loop, and a kernel fewer to compile on an empty cache."""
    g = acc.shape[0]
    length = np.sqrt(acc[:, 0] * acc[:, 0] + acc[:, 1] * acc[:, 1] + acc[:, 2] * acc[:, 2])
    defined = length.astype(np.float64) > np.float64(_CANCELLED) * acc[:, 3].astype(np.float64)
    direction = np.zeros((g, 3), dtype=np.float32)
    direction[defined] = acc[defined, :3] / length[defined, None]
    faced = ~defined & (first_face >= 0)
    _, _, nx, ny, nz, flen = _crosses_numpy(points, tri[first_face[faced]])
    direction[faced] = np.stack([nx / flen, ny / flen, nz / flen], axis=1)
    direction[~defined & ~faced, 2] = 1.0
    out = np.take(direction, group, axis=0)
    if fallback.shape[0] == group.shape[0] and not defined.all():
        f = fallback[~defined[group]].astype(np.float64)
        flen = np.sqrt(f[:, 0] * f[:, 0] + f[:, 1] * f[:, 1] + f[:, 2] * f[:, 2])
        usable = (flen > 0.0) & np.isfinite(flen)
        rows = np.flatnonzero(~defined[group])[usable]
        out[rows] = f[usable] / flen[usable, None]
    return out
