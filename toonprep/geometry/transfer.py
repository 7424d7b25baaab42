"""Normal transfer from a proxy onto a target: nearest (interpolated), nearest vertex, and projected (ray cast).

A proxy is either an analytic shape from :mod:`toonprep.geometry.proxies` or a triangle mesh wrapped in
:class:`MeshProxy`; both answer ``closest_point_normals`` and ``ray_normals``. :func:`transfer` runs one method for
either kind; :func:`nearest_interpolated`, :func:`nearest_vertex` and :func:`projected` are the mesh-proxy calls on
plain arrays.

Methods:

* ``"nearest"``: the closest point of the proxy surface; on a mesh the normal there is the barycentric mix of the
  proxy's vertex normals (Blender's "Nearest Face Interpolated").
* ``"nearest-vertex"``: the normal of the closest proxy vertex (mesh proxies only).
* ``"projected"``: the proxy surface hit by the line through the target point along its own normal, nearest hit in
  either direction (Blender's "Projected Face Interpolated"); targets whose line misses fall back to ``"nearest"``.

``max_distance`` (model units): a target point farther than that from the point it would take its normal from keeps
its own normal; such rows are ``found = False``. Nearest-point queries on a mesh use a bounding volume hierarchy
(median split, numba, parallel over points) and exact point-triangle distances; ray casts use open3d's Embree scene.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Literal, NamedTuple

import numpy as np
from numba import prange

from toonprep.errors import ToonprepError, require
from toonprep.geometry.lazy_jit import njit
from toonprep.geometry.proxies import as_vectors
from toonprep.geometry.weld import _as_triangles

METHODS = ("nearest", "nearest-vertex", "projected")
Method = Literal["nearest", "nearest-vertex", "projected"]

_LEAF_SIZE = 4
_STACK_SIZE = 64  # the tree is balanced (median split), so its depth is log2(triangles / leaf size) + 1 < 64


class _Bvh(NamedTuple):
    """Median-split BVH over the triangles of non-zero area, in leaf order ("slots")."""

    triangle: np.ndarray  # (k,) int64: the proxy triangle of each slot
    corners: np.ndarray  # (k,3,3) float64: corner positions per slot
    normal_corners: np.ndarray  # (k,3,3) float64: corner vertex normals per slot
    node_lo: np.ndarray  # (nodes,3) box minimum
    node_hi: np.ndarray  # (nodes,3) box maximum
    node_child: np.ndarray  # (nodes,) first child (the second is next to it), -1 for a leaf
    node_start: np.ndarray  # (nodes,) a leaf's first slot
    node_count: np.ndarray  # (nodes,) a leaf's slot count


@dataclass(frozen=True, eq=False)
class MeshProxy:
    """A triangle mesh used as a proxy, with its acceleration structures. Build it with :meth:`build`.

    ``positions`` (m,3) float64, ``triangles`` (k,3) int64, ``vertex_normals`` (m,3) float64. The BVH over the
    triangles of non-zero area is built at once; the KD-tree over the vertices and the Embree scene on first use.
    """

    positions: np.ndarray
    triangles: np.ndarray
    vertex_normals: np.ndarray
    _bvh: _Bvh

    @classmethod
    def build(cls, positions: np.ndarray, triangles: np.ndarray, vertex_normals: np.ndarray) -> MeshProxy:
        """Validate the proxy mesh and build its BVH.

        ``positions`` (m,3) and ``vertex_normals`` (m,3) finite reals (normals need not be unit length: the
        interpolated normal is normalised, and falls back to the face normal where the mix cancels out),
        ``triangles`` (k,3) integers in ``[0, m)``. Raises :class:`ToonprepError` when no triangle has area.
        """
        positions = as_vectors("proxy positions", positions)
        vertex_normals = as_vectors("proxy vertex normals", vertex_normals)
        require(vertex_normals.shape == positions.shape, "proxy vertex normals must match proxy positions")
        tri = _as_triangles(triangles, len(positions)).astype(np.int64, copy=False)
        corners = positions[tri]
        area2 = np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
        keep = np.flatnonzero(area2 > 0.0)
        if keep.size == 0:
            raise ToonprepError("the proxy mesh has no triangle with non-zero area")
        corners = corners[keep]
        order, node_lo, node_hi, node_child, node_start, node_count = _build_bvh(
            corners.min(axis=1), corners.max(axis=1), corners.mean(axis=1), _LEAF_SIZE
        )
        keep = keep[order]
        bvh = _Bvh(keep, np.ascontiguousarray(corners[order]), np.ascontiguousarray(vertex_normals[tri[keep]]),
                   node_lo, node_hi, node_child, node_start, node_count)
        return cls(positions, tri, vertex_normals, bvh)

    def closest(self, points: np.ndarray, max_distance: float = math.inf) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact closest point on the proxy surface for each of ``points`` (n,3).

        Returns ``(triangle (n,) int64, barycentric (n,3) float64, distance (n,) float64)``: the closest point is
        ``barycentric @ positions[triangles[triangle]]``. Points with no surface within ``max_distance`` get
        ``triangle = -1``, zero barycentrics and distance inf. Among equally close triangles the first one met wins.
        """
        slot, barycentric, d2 = self._query(points, max_distance)
        found = slot >= 0
        return np.where(found, self._bvh.triangle[slot], -1), barycentric, np.where(found, np.sqrt(d2), math.inf)

    def closest_point_normals(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Closest surface points (n,3) and the interpolated unit normals there (n,3), float64."""
        slot, barycentric, _ = self._query(points, math.inf)
        return _interpolate(slot, barycentric, self._bvh.corners, self._bvh.normal_corners)

    def _query(self, points, max_distance):
        """``(slot, barycentric, squared distance)``; ``slot`` indexes the BVH's triangle order, -1: none found."""
        points = np.ascontiguousarray(as_vectors("points", points))
        max_distance = float(max_distance)
        require(max_distance >= 0.0, f"max_distance must be >= 0, got {max_distance}")
        slot = np.empty(len(points), dtype=np.int64)
        barycentric = np.empty((len(points), 3))
        d2 = np.empty(len(points))
        _closest_query(points, max_distance * max_distance, *self._bvh[3:], self._bvh.corners, slot, barycentric, d2)
        return slot, barycentric, d2

    def nearest_vertex_normals(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest proxy vertex (n,3) and its normal, normalised (n,3), float64 (KD-tree on all cores; ties: any).

        Zero vertex normals stay zero; :func:`transfer` treats such rows as not found.
        """
        _, index = self._kdtree.query(as_vectors("points", points), workers=-1)
        normals = self.vertex_normals[index]
        length = np.linalg.norm(normals, axis=1, keepdims=True)
        return self.positions[index], np.divide(normals, length, out=np.zeros_like(normals), where=length > 0.0)

    def ray_normals(
        self, origins: np.ndarray, directions: np.ndarray, max_distance: float = math.inf
    ) -> tuple[np.ndarray, np.ndarray]:
        """Nearest hit along ``+-direction`` within ``max_distance`` (Embree, float32); ``(hit (n,), normals (n,3))``.

        The normal at a hit is the barycentric mix of the hit triangle's vertex normals; zeros where there is no hit.
        A zero direction never hits.
        """
        origins = as_vectors("ray origins", origins)
        directions = as_vectors("ray directions", directions)
        require(origins.shape == directions.shape, "ray origins and directions must have the same shape")
        max_distance = float(max_distance)
        require(max_distance >= 0.0, f"max_distance must be >= 0, got {max_distance}")
        o3d = _open3d()
        lengths = np.linalg.norm(directions, axis=1, keepdims=True)
        units = np.divide(directions, lengths, out=np.zeros_like(directions), where=lengths > 0.0)
        rays = np.concatenate([np.hstack([origins, units]), np.hstack([origins, -units])]).astype(np.float32)
        result = self._scene.cast_rays(o3d.core.Tensor(rays))
        t = result["t_hit"].numpy().reshape(2, -1)
        uv = result["primitive_uvs"].numpy().astype(np.float64).reshape(2, -1, 2)
        primitive = result["primitive_ids"].numpy().astype(np.int64).reshape(2, -1)
        rows = np.arange(len(origins))
        side = (t[1] < t[0]).astype(np.int64)
        distance = t[side, rows]
        hit = (lengths[:, 0] > 0.0) & np.isfinite(distance) & (distance <= max_distance)
        slot = np.where(hit, primitive[side, rows], -1)
        u, v = uv[side, rows, 0], uv[side, rows, 1]
        barycentric = np.column_stack([1.0 - u - v, u, v])
        return hit, _interpolate(slot, barycentric, self._bvh.corners, self._bvh.normal_corners)[1]

    @cached_property
    def _kdtree(self):
        from scipy.spatial import cKDTree

        return cKDTree(self.positions)

    @cached_property
    def _scene(self):
        o3d = _open3d()
        scene = o3d.t.geometry.RaycastingScene()
        corners = self._bvh.corners.reshape(-1, 3).astype(np.float32)  # in slot order: primitive ids are slots
        scene.add_triangles(o3d.core.Tensor(corners), o3d.core.Tensor(np.arange(len(corners), dtype=np.uint32)
                                                                          .reshape(-1, 3)))
        return scene


def _open3d():
    # Start numba's thread pool first: open3d loads its own older libtbb, and numba would then warn about it.
    _interpolate(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3, 3)))
    try:
        import open3d
    except ImportError as error:  # the package, or Debian's libusb-1.0-0 it loads at import, is missing
        raise ToonprepError(
            f"projected transfer needs open3d: pip install 'toonprep[open3d]' (and apt-get install libusb-1.0-0); "
            f"import failed: {error}"
        ) from None
    return open3d


def transfer(
    proxy,
    method: Method,
    target_points: np.ndarray,
    target_normals: np.ndarray,
    max_distance: float = math.inf,
) -> tuple[np.ndarray, np.ndarray]:
    """Transfer normals from ``proxy`` (a :class:`MeshProxy` or an analytic proxy) onto target points.

    ``target_points`` and ``target_normals`` are (n,3) in the proxy's space; ``method`` is one of :data:`METHODS`
    (see the module docstring). Returns ``(normals (n,3) float64, found (n,) bool)``: unit normals from the proxy
    where ``found``, and ``target_normals`` (as float64) elsewhere: beyond ``max_distance``, or where the proxy gives
    no direction (a zero vertex normal).
    """
    require(method in METHODS, f"unknown transfer method {method!r}; expected one of {', '.join(METHODS)}")
    points = as_vectors("target points", target_points)
    own = as_vectors("target normals", target_normals)
    require(own.shape == points.shape, "target normals must match target points")
    max_distance = float(max_distance)
    require(max_distance >= 0.0, f"max_distance must be >= 0, got {max_distance}")
    if method == "nearest-vertex":
        require(isinstance(proxy, MeshProxy), "the nearest-vertex method needs a mesh proxy")
        source, normals = proxy.nearest_vertex_normals(points)
        found = (np.linalg.norm(normals, axis=1) > 0.0) & (np.linalg.norm(points - source, axis=1) <= max_distance)
    else:
        if method == "projected":
            found, normals = proxy.ray_normals(points, own, max_distance)
        else:
            found, normals = np.zeros(len(points), dtype=bool), np.zeros_like(points)
        rest = np.flatnonzero(~found)
        if rest.size:
            source, normals[rest] = proxy.closest_point_normals(points[rest])
            found[rest] = np.linalg.norm(points[rest] - source, axis=1) <= max_distance
    return np.where(found[:, None], normals, own), found


def _mesh_transfer(method, target_points, proxy_positions, proxy_triangles, proxy_vertex_normals, max_distance,
                   target_normals):
    points = as_vectors("target points", target_points)
    if target_normals is None:
        require(math.isinf(max_distance), "a finite max_distance needs the target normals, which far points keep")
        target_normals = np.zeros_like(points)
    proxy = MeshProxy.build(proxy_positions, proxy_triangles, proxy_vertex_normals)
    return transfer(proxy, method, points, target_normals, max_distance)


def nearest_interpolated(
    target_points: np.ndarray,
    proxy_positions: np.ndarray,
    proxy_triangles: np.ndarray,
    proxy_vertex_normals: np.ndarray,
    *,
    max_distance: float = math.inf,
    target_normals: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Normal at the closest point of the proxy mesh, interpolated barycentrically from its vertex normals.

    Arrays as in :meth:`MeshProxy.build` and :func:`transfer`; ``target_normals`` (n,3) is needed with a finite
    ``max_distance`` (points beyond it keep them). Returns ``(normals (n,3) float64, found (n,) bool)``.
    """
    return _mesh_transfer("nearest", target_points, proxy_positions, proxy_triangles, proxy_vertex_normals,
                          max_distance, target_normals)


def nearest_vertex(
    target_points: np.ndarray,
    proxy_positions: np.ndarray,
    proxy_triangles: np.ndarray,
    proxy_vertex_normals: np.ndarray,
    *,
    max_distance: float = math.inf,
    target_normals: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Normal of the nearest proxy vertex (scipy cKDTree); arguments and result as :func:`nearest_interpolated`."""
    return _mesh_transfer("nearest-vertex", target_points, proxy_positions, proxy_triangles, proxy_vertex_normals,
                          max_distance, target_normals)


def projected(
    target_points: np.ndarray,
    target_normals: np.ndarray,
    proxy_positions: np.ndarray,
    proxy_triangles: np.ndarray,
    proxy_vertex_normals: np.ndarray,
    *,
    max_distance: float = math.inf,
) -> tuple[np.ndarray, np.ndarray]:
    """Normal where the line along each target normal meets the proxy (nearest hit either way; open3d/Embree),
    interpolated from the proxy's vertex normals; misses fall back to :func:`nearest_interpolated`.

    Returns ``(normals (n,3) float64, found (n,) bool)``; rows not found keep ``target_normals``.
    """
    return _mesh_transfer("projected", target_points, proxy_positions, proxy_triangles, proxy_vertex_normals,
                          max_distance, target_normals)


def smoothed_proxy(positions: np.ndarray, triangles: np.ndarray, iterations: int,
                   lam: float = 0.5, mu: float = -0.53, groups: np.ndarray | None = None) -> np.ndarray:
    """Taubin-smoothed copy of a mesh's positions, for use as a derived proxy (``smoothed[:ITER]``).

    ``positions`` (n,3), ``triangles`` (m,3) integers. Vertices at the same position are welded first (``groups``
    from :func:`toonprep.geometry.weld.weld_positions`, an exact weld when None) so seams stay closed. Each
    iteration is a shrinking step ``x += lam * L x`` and an inflating step ``x += mu * L x`` with the uniform
    Laplacian ``L x_i = mean of the neighbours' x - x_i`` on the welded edge graph (Taubin 1995; ``lam > 0 > mu``,
    ``|mu| > lam``). Open borders are smoothed like the interior; isolated vertices stay put. Returns float64
    positions (n,3), one row per input vertex.
    """
    from scipy import sparse

    from toonprep.geometry.normal_edits import edge_adjacency, welded_edges

    iterations = int(iterations)
    require(iterations >= 0, f"smoothing iterations must be >= 0, got {iterations}")
    require(lam > 0.0 > mu and -mu > lam, f"Taubin factors need lam > 0 > mu and |mu| > lam, got {lam}, {mu}")
    points, group, count, a, b = welded_edges(positions, triangles, groups)
    adjacency = edge_adjacency(count, a, b)
    degree = np.asarray(adjacency.sum(axis=1)).reshape(-1)
    average = sparse.diags(np.divide(1.0, degree, out=np.zeros(count), where=degree > 0)) @ adjacency
    welded = np.zeros((count, 3))
    welded[group] = points
    has_neighbours = (degree > 0)[:, None]
    for _ in range(iterations):
        for factor in (lam, mu):
            welded = welded + factor * np.where(has_neighbours, average @ welded - welded, 0.0)
    return welded[group]


# --- BVH kernels -------------------------------------------------------------------------------------------------


@njit(cache=True)
def _select(order, centroid, axis, start, end, kth):
    """Reorder ``order[start:end]`` so that ``order[kth]`` has the kth smallest centroid coordinate (quickselect)."""
    lo, hi = start, end - 1
    while lo < hi:
        pivot = centroid[order[(lo + hi) // 2], axis]
        i, j = lo, hi
        while i <= j:
            while centroid[order[i], axis] < pivot:
                i += 1
            while centroid[order[j], axis] > pivot:
                j -= 1
            if i <= j:
                order[i], order[j] = order[j], order[i]
                i += 1
                j -= 1
        if kth <= j:
            hi = j
        elif kth >= i:
            lo = i
        else:
            return


@njit(cache=True)
def _build_bvh(tri_lo, tri_hi, centroid, leaf_size):
    """Median-split BVH over triangle boxes; node ``c = child[i]`` has children ``c`` and ``c + 1`` (-1: a leaf of
    ``count[i]`` triangles ``order[start[i]:start[i] + count[i]]``). Returns (order, lo, hi, child, start, count)."""
    k = tri_lo.shape[0]
    capacity = max(2 * k, 1)
    order = np.arange(k)
    node_lo = np.empty((capacity, 3))
    node_hi = np.empty((capacity, 3))
    child = np.full(capacity, -1, dtype=np.int64)
    start = np.zeros(capacity, dtype=np.int64)
    count = np.zeros(capacity, dtype=np.int64)
    todo = np.empty((capacity, 3), dtype=np.int64)  # (node, start, end)
    todo[0, 0], todo[0, 1], todo[0, 2] = 0, 0, k
    pending, used = 1, 1
    while pending > 0:
        pending -= 1
        node, s, e = todo[pending, 0], todo[pending, 1], todo[pending, 2]
        c_lo = np.full(3, np.inf)
        c_hi = np.full(3, -np.inf)
        for d in range(3):
            node_lo[node, d] = np.inf
            node_hi[node, d] = -np.inf
        for j in range(s, e):
            t = order[j]
            for d in range(3):
                node_lo[node, d] = min(node_lo[node, d], tri_lo[t, d])
                node_hi[node, d] = max(node_hi[node, d], tri_hi[t, d])
                c_lo[d] = min(c_lo[d], centroid[t, d])
                c_hi[d] = max(c_hi[d], centroid[t, d])
        if e - s <= leaf_size:
            start[node], count[node] = s, e - s
            continue
        axis = np.argmax(c_hi - c_lo)
        mid = (s + e) // 2
        _select(order, centroid, axis, s, e, mid)
        child[node] = used
        todo[pending, 0], todo[pending, 1], todo[pending, 2] = used, s, mid
        todo[pending + 1, 0], todo[pending + 1, 1], todo[pending + 1, 2] = used + 1, mid, e
        pending += 2
        used += 2
    return (order, node_lo[:used].copy(), node_hi[:used].copy(), child[:used].copy(), start[:used].copy(),
            count[:used].copy())


@njit(cache=True, inline="always")
def _box_distance2(p0, p1, p2, lo, hi, node):
    g0 = max(lo[node, 0] - p0, 0.0, p0 - hi[node, 0])
    g1 = max(lo[node, 1] - p1, 0.0, p1 - hi[node, 1])
    g2 = max(lo[node, 2] - p2, 0.0, p2 - hi[node, 2])
    return g0 * g0 + g1 * g1 + g2 * g2


@njit(cache=True, inline="always")
def _point_triangle(p0, p1, p2, corners, t):
    """Closest point of triangle ``corners[t]`` (a, b, c) to p by Voronoi regions (Ericson, Real-Time Collision
    Detection 5.1.5); returns (squared distance, u, v, w) with closest point u a + v b + w c."""
    a0, a1, a2 = corners[t, 0, 0], corners[t, 0, 1], corners[t, 0, 2]
    b0, b1, b2 = corners[t, 1, 0], corners[t, 1, 1], corners[t, 1, 2]
    c0, c1, c2 = corners[t, 2, 0], corners[t, 2, 1], corners[t, 2, 2]
    ab0, ab1, ab2 = b0 - a0, b1 - a1, b2 - a2
    ac0, ac1, ac2 = c0 - a0, c1 - a1, c2 - a2
    ap0, ap1, ap2 = p0 - a0, p1 - a1, p2 - a2
    d1 = ab0 * ap0 + ab1 * ap1 + ab2 * ap2
    d2 = ac0 * ap0 + ac1 * ap1 + ac2 * ap2
    bp0, bp1, bp2 = p0 - b0, p1 - b1, p2 - b2
    d3 = ab0 * bp0 + ab1 * bp1 + ab2 * bp2
    d4 = ac0 * bp0 + ac1 * bp1 + ac2 * bp2
    cp0, cp1, cp2 = p0 - c0, p1 - c1, p2 - c2
    d5 = ab0 * cp0 + ab1 * cp1 + ab2 * cp2
    d6 = ac0 * cp0 + ac1 * cp1 + ac2 * cp2
    vc = d1 * d4 - d3 * d2
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4
    if d1 <= 0.0 and d2 <= 0.0:
        u, v, w = 1.0, 0.0, 0.0
    elif d3 >= 0.0 and d4 <= d3:
        u, v, w = 0.0, 1.0, 0.0
    elif d6 >= 0.0 and d5 <= d6:
        u, v, w = 0.0, 0.0, 1.0
    elif vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        u, w = 1.0 - v, 0.0
    elif vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        u, v = 1.0 - w, 0.0
    elif va <= 0.0 and d4 - d3 >= 0.0 and d5 - d6 >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        u, v = 0.0, 1.0 - w
    else:
        total = va + vb + vc
        v = vb / total
        w = vc / total
        u = 1.0 - v - w
    q0 = u * a0 + v * b0 + w * c0 - p0
    q1 = u * a1 + v * b1 + w * c1 - p1
    q2 = u * a2 + v * b2 + w * c2 - p2
    return q0 * q0 + q1 * q1 + q2 * q2, u, v, w


@njit(cache=True, parallel=True)
def _interpolate(slot, barycentric, corners, normal_corners):
    """Points ``sum_k b_k corners[slot, k]`` and unit normals ``sum_k b_k normal_corners[slot, k]`` (the face normal
    where that mix is nearly zero); zero rows where ``slot < 0``. Returns (points (n,3), normals (n,3))."""
    n = slot.shape[0]
    points = np.zeros((n, 3))
    normals = np.zeros((n, 3))
    for i in prange(n):
        t = slot[i]
        if t < 0:
            continue
        scale = 0.0
        for k in range(3):
            for d in range(3):
                points[i, d] += barycentric[i, k] * corners[t, k, d]
                normals[i, d] += barycentric[i, k] * normal_corners[t, k, d]
                scale = max(scale, abs(normal_corners[t, k, d]))
        length = np.sqrt(normals[i, 0] ** 2 + normals[i, 1] ** 2 + normals[i, 2] ** 2)
        if length <= 1e-12 * scale:
            e1 = corners[t, 1] - corners[t, 0]
            e2 = corners[t, 2] - corners[t, 0]
            normals[i, 0] = e1[1] * e2[2] - e1[2] * e2[1]
            normals[i, 1] = e1[2] * e2[0] - e1[0] * e2[2]
            normals[i, 2] = e1[0] * e2[1] - e1[1] * e2[0]
            length = np.sqrt(normals[i, 0] ** 2 + normals[i, 1] ** 2 + normals[i, 2] ** 2)
        for d in range(3):
            normals[i, d] /= length
    return points, normals


@njit(cache=True, parallel=True)
def _closest_query(points, max_d2, node_lo, node_hi, child, start, count, corners, out_tri, out_bary, out_d2):
    """Closest triangle (index into ``corners``' order, -1 if none within ``max_d2``) for every point."""
    n = points.shape[0]
    block = 256
    for chunk in prange((n + block - 1) // block):
        stack = np.empty(_STACK_SIZE, dtype=np.int64)
        stack_d2 = np.empty(_STACK_SIZE)
        best_t = -1
        for i in range(chunk * block, min(n, (chunk + 1) * block)):
            p0, p1, p2 = points[i, 0], points[i, 1], points[i, 2]
            best, bu, bv, bw = max_d2, 0.0, 0.0, 0.0
            if best_t >= 0:  # the previous point's triangle: usually near, so a tight first bound
                d2, u, v, w = _point_triangle(p0, p1, p2, corners, best_t)
                if d2 <= best:
                    best, bu, bv, bw = d2, u, v, w
                else:
                    best_t = -1
            stack[0] = 0
            stack_d2[0] = _box_distance2(p0, p1, p2, node_lo, node_hi, 0)
            top = 1
            while top > 0:
                top -= 1
                node = stack[top]
                if stack_d2[top] > best:
                    continue
                first = child[node]
                if first < 0:
                    for j in range(start[node], start[node] + count[node]):
                        d2, u, v, w = _point_triangle(p0, p1, p2, corners, j)
                        if d2 < best or (best_t < 0 and d2 <= best):
                            best, best_t, bu, bv, bw = d2, j, u, v, w
                    continue
                d_first = _box_distance2(p0, p1, p2, node_lo, node_hi, first)
                d_second = _box_distance2(p0, p1, p2, node_lo, node_hi, first + 1)
                near, far, d_near, d_far = first, first + 1, d_first, d_second
                if d_second < d_first:
                    near, far, d_near, d_far = first + 1, first, d_second, d_first
                if d_far <= best:
                    stack[top] = far
                    stack_d2[top] = d_far
                    top += 1
                if d_near <= best:
                    stack[top] = near
                    stack_d2[top] = d_near
                    top += 1
            out_tri[i] = best_t
            out_bary[i, 0], out_bary[i, 1], out_bary[i, 2] = bu, bv, bw
            out_d2[i] = best
