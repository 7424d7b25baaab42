"""Triangle adjacency: the six-index-per-triangle buffer that geometry-shader silhouettes draw.

``triangle_adjacency`` writes, for each triangle ``(v0, v1, v2)``, the row ``[v0, a01, v1, a12, v2, a20]`` used by
OpenGL ``GL_TRIANGLES_ADJACENCY``, Direct3D ``TRIANGLELIST_ADJ`` and Vulkan ``TRIANGLE_LIST_WITH_ADJACENCY`` (the
layout of meshoptimizer's ``generateAdjacencyIndexBuffer`` and DirectXMesh's ``GenerateGSAdjacency``). ``aXY`` is
the corner of the neighbouring triangle that is not on edge XY, given as that triangle's own vertex index, so the
attributes of both sides of a UV or normal seam stay intact.

Neighbours are found by *position id*: the caller welds positions (``toonprep.geometry.weld``) and passes, for every
vertex, the id of its welded position. Two triangles are neighbours across an edge when they share both position
ids of the edge and traverse it in opposite directions.

``edge_groups`` is the shared first step: it sorts the half-edges of a mesh by undirected position edge, so that
``triangle_adjacency`` and ``toonprep.geometry.edges`` see the same edges.

Small meshes take vectorised numpy paths instead of the numba kernels (no numba start-up; work = half-edges +
vertices, see :func:`~toonprep.geometry.lazy_jit.prefer_numpy`); they give the same arrays bit for bit
(tests/test_small_mesh_paths.py).
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import numpy as np

from toonprep.errors import require
from toonprep.geometry.lazy_jit import njit, prefer_numpy

BORDER_MODES = ("opposite", "repeat")

# Buckets up to this size are sorted by insertion sort; larger ones (fans around a hub vertex) by merge sort.
_INSERTION_SORT_MAX = 32


class EdgeGroups(NamedTuple):
    """Half-edges of a mesh grouped by undirected position edge (see :func:`edge_groups`)."""

    triangles: np.ndarray
    """(m,3) uint32: the validated triangles (C-contiguous)."""
    corner_ids: np.ndarray
    """(m,3) int32: the position id of every triangle corner."""
    degenerate: np.ndarray
    """(m,) bool: triangles left out of every group (two corners on one position id, or zero area)."""
    half_edges: np.ndarray
    """(E,) int32: half-edge ids ``h = 3*t + e`` (edge from corner ``e`` to corner ``(e+1) % 3`` of triangle ``t``)
    of the non-degenerate triangles, sorted by (smaller position id, larger position id, h)."""
    starts: np.ndarray
    """(G+1,) int32: group ``g`` (one undirected position edge) is ``half_edges[starts[g]:starts[g+1]]``."""


def edge_groups(triangles: np.ndarray, vertex_ids: np.ndarray, face_normals: np.ndarray | None = None) -> EdgeGroups:
    """Group the half-edges of ``triangles`` by the undirected edge between two welded positions.

    ``triangles`` (m,3) integer vertex indices into ``vertex_ids`` (n,) integer, which maps every vertex to its
    welded position id (0 <= id < n; vertices with equal ids are at the same position). ``face_normals`` (m,3), if
    given, marks triangles whose row is zero or not finite as zero-area; without it only triangles with two corners on
    one position id count as degenerate. Degenerate triangles belong to no group. Runs in O(m + n).
    """
    tri, ids, normals = _checked_mesh(triangles, vertex_ids, face_normals)
    kernels = _NUMPY if prefer_numpy(3 * tri.shape[0] + ids.shape[0]) else _KERNELS
    corner_ids, degenerate = kernels.corner_ids(tri, ids, normals)
    half_edges, starts = kernels.group_half_edges(corner_ids, degenerate, ids.shape[0])
    return EdgeGroups(tri, corner_ids, degenerate, half_edges, starts)


def triangle_adjacency(
    triangles: np.ndarray,
    vertex_ids: np.ndarray,
    border: Literal["opposite", "repeat"] = "opposite",
    face_normals: np.ndarray | None = None,
    ignore_winding: bool = False,
) -> tuple[np.ndarray, dict[str, int]]:
    """Return ``(adjacency (m,6) uint32, report)`` for a triangle list.

    Inputs: ``triangles`` (m,3) integer vertex indices; ``vertex_ids`` (n,) integer welded position id of every vertex
    (see :func:`edge_groups`); ``face_normals`` (m,3) float, unit or not (e.g. raw cross products), optional.

    Row ``t`` is ``[v0, a01, v1, a12, v2, a20]`` with ``(v0, v1, v2) = triangles[t]`` and ``aXY`` the vertex of the
    neighbouring triangle opposite edge XY (an index into the same vertex array, i.e. the neighbour's own corner).

    - Neighbours share both position ids of the edge and traverse it in the opposite direction. A triangle pair that
      shares an edge in the *same* direction (wound against each other) is counted in ``inconsistent_windings`` and is
      paired only if ``ignore_winding``.
    - An edge without a neighbour (a border, an unpaired triangle at a non-manifold edge, a degenerate triangle's
      edges) is filled per ``border``: ``"opposite"`` (DirectXMesh) puts the triangle's own vertex opposite the edge
      (the neighbour is the triangle itself, reversed: v2 for edge 01); ``"repeat"`` (meshoptimizer) puts the edge's
      start vertex (v0 for edge 01).
    - Non-manifold edges (3+ triangles): each triangle gets at most one neighbour across the edge. Pairs are chosen
      greedily by the flattest continuation: the largest cosine between their face normals, or, for a pair that runs
      the edge the same way (paired only with ``ignore_winding``), between one normal and the reverse of the other
      (the test extract-edges uses for creases); ties and a missing ``face_normals`` go to the lowest triangle
      indices. The relation is symmetric: t names t' across an edge iff t' names t across it.
    - Degenerate triangles (two corners on one position id, or a zero or non-finite ``face_normals`` row) are never
      anyone's neighbour and have border values on all three edges.

    Report (ints): ``triangles`` (m), ``border_edges`` (edges of exactly one triangle), ``non_manifold_edges`` (edges of
    3+ triangles), ``inconsistent_windings`` (edges of exactly two triangles traversing it in the same direction),
    ``degenerate_triangles``. Degenerate triangles are left out of the edge counts.
    """
    require(border in BORDER_MODES, f"border must be one of {', '.join(BORDER_MODES)}, not {border!r}")
    tri, ids, normals = _checked_mesh(triangles, vertex_ids, face_normals)
    kernels = _NUMPY if prefer_numpy(3 * tri.shape[0] + ids.shape[0]) else _KERNELS
    corner_ids, degenerate = kernels.corner_ids(tri, ids, normals)
    half_edges, starts = kernels.group_half_edges(corner_ids, degenerate, ids.shape[0])
    mate, border_edges, non_manifold, inconsistent = kernels.pair_half_edges(
        corner_ids, half_edges, starts, normals, bool(ignore_winding)
    )
    adjacency = kernels.adjacency_rows(tri, mate, border == "repeat")
    report = {
        "triangles": int(tri.shape[0]),
        "border_edges": int(border_edges),
        "non_manifold_edges": int(non_manifold),
        "inconsistent_windings": int(inconsistent),
        "degenerate_triangles": int(np.count_nonzero(degenerate)),
    }
    return adjacency, report


def _checked_mesh(
    triangles: np.ndarray, vertex_ids: np.ndarray, face_normals: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate the inputs; return (uint32 triangles, int32 ids, float64 normals or an empty (0,3) array)."""
    triangles = np.asarray(triangles)
    vertex_ids = np.asarray(vertex_ids)
    require(triangles.ndim == 2 and triangles.shape[1] == 3, f"triangles must be (m,3), not {triangles.shape}")
    require(vertex_ids.ndim == 1, f"vertex_ids must be (n,), not {vertex_ids.shape}")
    require(triangles.dtype.kind in "iu" or triangles.size == 0, f"triangles must be integers, not {triangles.dtype}")
    require(
        vertex_ids.dtype.kind in "iu" or vertex_ids.size == 0, f"vertex_ids must be integers, not {vertex_ids.dtype}"
    )
    n = vertex_ids.shape[0]
    require(
        n < 2**31 and 3 * triangles.shape[0] < 2**31, "mesh too large: this kernel indexes up to 2**31 - 1 half-edges"
    )
    if triangles.size:
        low, high = int(triangles.min()), int(triangles.max())
        require(low >= 0 and high < n, f"triangle indices span {low}..{high}, outside the {n} vertices")
    if n:
        low, high = int(vertex_ids.min()), int(vertex_ids.max())
        require(low >= 0 and high < n, f"vertex ids span {low}..{high}, outside 0..{n - 1}")
    if face_normals is None:
        normals = np.empty((0, 3), np.float64)
    else:
        normals = np.ascontiguousarray(face_normals, dtype=np.float64)
        require(
            normals.shape == (triangles.shape[0], 3),
            f"face_normals must be ({triangles.shape[0]},3), not {normals.shape}",
        )
    tri = np.ascontiguousarray(triangles, dtype=np.uint32)
    ids = np.ascontiguousarray(vertex_ids, dtype=np.int32)
    return tri, ids, normals


@njit(cache=True)
def _corner_ids(triangles, vertex_ids, normals):
    """Position id of every corner, and the degenerate-triangle mask."""
    m = triangles.shape[0]
    check_area = normals.shape[0] > 0
    corner_ids = np.empty((m, 3), np.int32)
    degenerate = np.zeros(m, np.bool_)
    for t in range(m):
        a = vertex_ids[triangles[t, 0]]
        b = vertex_ids[triangles[t, 1]]
        c = vertex_ids[triangles[t, 2]]
        corner_ids[t, 0] = a
        corner_ids[t, 1] = b
        corner_ids[t, 2] = c
        bad = a == b or b == c or c == a
        if check_area and not bad:
            squared = normals[t, 0] ** 2 + normals[t, 1] ** 2 + normals[t, 2] ** 2
            bad = not (squared > 0.0 and squared < np.inf)
        degenerate[t] = bad
    return corner_ids, degenerate


@njit(cache=True)
def _group_half_edges(corner_ids, degenerate, id_count):
    """Counting sort of half-edges by smaller position id, then a stable sort of each bucket by the larger one."""
    m = corner_ids.shape[0]
    bucket = np.zeros(id_count + 1, np.int32)
    for t in range(m):
        if degenerate[t]:
            continue
        for e in range(3):
            a = corner_ids[t, e]
            b = corner_ids[t, (e + 1) % 3]
            bucket[min(a, b) + 1] += 1
    for i in range(id_count):
        bucket[i + 1] += bucket[i]
    total = bucket[id_count]
    half_edges = np.empty(total, np.int32)
    far = np.empty(total, np.int32)
    fill = bucket[:id_count].copy()
    for t in range(m):
        if degenerate[t]:
            continue
        for e in range(3):
            a = corner_ids[t, e]
            b = corner_ids[t, (e + 1) % 3]
            lo = min(a, b)
            slot = fill[lo]
            fill[lo] = slot + 1
            half_edges[slot] = 3 * t + e
            far[slot] = max(a, b)
    starts = np.empty(total + 1, np.int32)
    groups = 0
    for u in range(id_count):
        s = bucket[u]
        f = bucket[u + 1]
        if f - s <= _INSERTION_SORT_MAX:
            for i in range(s + 1, f):
                key = far[i]
                value = half_edges[i]
                j = i - 1
                while j >= s and far[j] > key:
                    far[j + 1] = far[j]
                    half_edges[j + 1] = half_edges[j]
                    j -= 1
                far[j + 1] = key
                half_edges[j + 1] = value
        else:
            perm = np.argsort(far[s:f], kind="mergesort")
            half_edges[s:f] = half_edges[s:f][perm]
            far[s:f] = far[s:f][perm]
        for i in range(s, f):
            if i == s or far[i] != far[i - 1]:
                starts[groups] = i
                groups += 1
    starts[groups] = total
    return half_edges, starts[: groups + 1].copy()


@njit(cache=True)
def _runs_forward(corner_ids, h):
    """True when half-edge h runs from the smaller position id to the larger."""
    t = h // 3
    e = h % 3
    return corner_ids[t, e] < corner_ids[t, (e + 1) % 3]


@njit(cache=True)
def _pair_half_edges(corner_ids, half_edges, starts, normals, ignore_winding):
    """Partner half-edge of every half-edge (-1: none) and the border / non-manifold / inconsistent edge counts."""
    mate = np.full(corner_ids.shape[0] * 3, -1, np.int32)
    borders = 0
    non_manifold = 0
    inconsistent = 0
    for g in range(starts.shape[0] - 1):
        s = starts[g]
        k = starts[g + 1] - s
        if k == 1:
            borders += 1
        elif k == 2:
            h0 = half_edges[s]
            h1 = half_edges[s + 1]
            opposite = _runs_forward(corner_ids, h0) != _runs_forward(corner_ids, h1)
            if not opposite:
                inconsistent += 1
            if opposite or ignore_winding:
                mate[h0] = h1
                mate[h1] = h0
        else:
            non_manifold += 1
            _pair_fan(corner_ids, half_edges[s : s + k], normals, ignore_winding, mate)
    return mate, borders, non_manifold, inconsistent


@njit(cache=True)
def _pair_fan(corner_ids, fan, normals, ignore_winding, mate):
    """Pair the half-edges of one non-manifold edge greedily by flatness (ties: lowest half-edge ids): the cosine
    between the face normals, negated for a pair that runs the edge the same way (only with ``ignore_winding``)."""
    k = fan.shape[0]
    pair_count = k * (k - 1) // 2
    first = np.empty(pair_count, np.int64)
    second = np.empty(pair_count, np.int64)
    score = np.empty(pair_count, np.float64)
    have_normals = normals.shape[0] > 0
    count = 0
    for i in range(k):
        for j in range(i + 1, k):
            same = _runs_forward(corner_ids, fan[i]) == _runs_forward(corner_ids, fan[j])
            if same and not ignore_winding:
                continue
            first[count] = fan[i]
            second[count] = fan[j]
            cosine = _cosine(normals, fan[i] // 3, fan[j] // 3) if have_normals else 0.0
            score[count] = -cosine if same else cosine  # wound against each other: one normal faces the other way
            count += 1
    for c in np.argsort(-score[:count], kind="mergesort"):
        h0 = first[c]
        h1 = second[c]
        if mate[h0] < 0 and mate[h1] < 0:
            mate[h0] = h1
            mate[h1] = h0


@njit(cache=True)
def _cosine(normals, t0, t1):
    """Cosine of the angle between the (non-zero) face normals of triangles t0 and t1 (shared with edges.py)."""
    dot = normals[t0, 0] * normals[t1, 0] + normals[t0, 1] * normals[t1, 1] + normals[t0, 2] * normals[t1, 2]
    sq0 = normals[t0, 0] ** 2 + normals[t0, 1] ** 2 + normals[t0, 2] ** 2
    sq1 = normals[t1, 0] ** 2 + normals[t1, 1] ** 2 + normals[t1, 2] ** 2
    return dot / np.sqrt(sq0 * sq1)


@njit(cache=True)
def _adjacency_rows(triangles, mate, repeat):
    """The (m,6) rows from the partner half-edges; unpartnered edges get the border value."""
    m = triangles.shape[0]
    out = np.empty((m, 6), np.uint32)
    for t in range(m):
        for e in range(3):
            out[t, 2 * e] = triangles[t, e]
            h = mate[3 * t + e]
            if h >= 0:
                out[t, 2 * e + 1] = triangles[h // 3, (h % 3 + 2) % 3]
            elif repeat:
                out[t, 2 * e + 1] = triangles[t, e]
            else:
                out[t, 2 * e + 1] = triangles[t, (e + 2) % 3]
    return out


# ------------------------------------------------------------------------------------------------ numpy paths
# The kernels above, vectorised, for small meshes: the same comparisons and float64 operations, and the same orders
# (sorts are stable where the kernels' are), so the arrays are bit-identical.


def _corner_ids_numpy(triangles, vertex_ids, normals):
    """:func:`_corner_ids` vectorised."""
    corner_ids = vertex_ids[triangles]
    a, b, c = corner_ids[:, 0], corner_ids[:, 1], corner_ids[:, 2]
    degenerate = (a == b) | (b == c) | (c == a)
    if normals.shape[0] > 0:
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is a degenerate triangle, as in the kernel
            squared = normals[:, 0] ** 2 + normals[:, 1] ** 2 + normals[:, 2] ** 2
        degenerate |= ~((squared > 0.0) & (squared < np.inf))
    return corner_ids, degenerate


def _group_half_edges_numpy(corner_ids, degenerate, id_count):
    """:func:`_group_half_edges` by one stable sort on (smaller id, larger id); half-edges start in id order."""
    live = np.flatnonzero(~degenerate)
    h = (3 * live[:, None] + np.arange(3)).reshape(-1)
    start = corner_ids[live].reshape(-1)
    end = corner_ids[live][:, [1, 2, 0]].reshape(-1)
    low, high = np.minimum(start, end), np.maximum(start, end)
    order = np.lexsort((high, low))
    low, high = low[order], high[order]
    first = np.ones(order.shape[0], dtype=bool)  # a half-edge that starts a group
    first[1:] = (low[1:] != low[:-1]) | (high[1:] != high[:-1])
    starts = np.append(np.flatnonzero(first), order.shape[0]).astype(np.int32)
    return h[order].astype(np.int32), starts


def _runs_forward_numpy(corner_ids, h):
    """:func:`_runs_forward` on an array of half-edges."""
    t, e = h // 3, h % 3
    return corner_ids[t, e] < corner_ids[t, (e + 1) % 3]


def _pair_half_edges_numpy(corner_ids, half_edges, starts, normals, ignore_winding):
    """:func:`_pair_half_edges`: edges of two triangles vectorised, non-manifold fans (rare) one by one."""
    mate = np.full(corner_ids.shape[0] * 3, -1, np.int32)
    size = np.diff(starts)
    two = starts[:-1][size == 2]
    h0, h1 = half_edges[two], half_edges[two + 1]
    opposite = _runs_forward_numpy(corner_ids, h0) != _runs_forward_numpy(corner_ids, h1)
    paired = opposite | ignore_winding
    mate[h0[paired]] = h1[paired]
    mate[h1[paired]] = h0[paired]
    fans = np.flatnonzero(size >= 3)
    for g in fans:
        _pair_fan_numpy(corner_ids, half_edges[starts[g] : starts[g + 1]], normals, ignore_winding, mate)
    return mate, int(np.count_nonzero(size == 1)), int(fans.shape[0]), int(np.count_nonzero(~opposite))


def _pair_fan_numpy(corner_ids, fan, normals, ignore_winding, mate):
    """:func:`_pair_fan`: the candidate pairs in the kernel's (i, j) order, scored alike, taken greedily."""
    i, j = np.triu_indices(fan.shape[0], 1)
    forward = _runs_forward_numpy(corner_ids, fan)
    same = forward[i] == forward[j]
    keep = ~same | ignore_winding
    first, second, same = fan[i[keep]], fan[j[keep]], same[keep]
    if normals.shape[0] > 0:
        n0, n1 = normals[first // 3], normals[second // 3]
        with np.errstate(over="ignore", invalid="ignore"):
            dot = n0[:, 0] * n1[:, 0] + n0[:, 1] * n1[:, 1] + n0[:, 2] * n1[:, 2]
            sq0 = n0[:, 0] ** 2 + n0[:, 1] ** 2 + n0[:, 2] ** 2
            sq1 = n1[:, 0] ** 2 + n1[:, 1] ** 2 + n1[:, 2] ** 2
            cosine = dot / np.sqrt(sq0 * sq1)
        score = np.where(same, -cosine, cosine)
    else:
        score = np.zeros(first.shape[0])
    for c in np.argsort(-score, kind="stable").tolist():
        a, b = first[c], second[c]
        if mate[a] < 0 and mate[b] < 0:
            mate[a] = b
            mate[b] = a


def _adjacency_rows_numpy(triangles, mate, repeat):
    """:func:`_adjacency_rows` vectorised."""
    m = triangles.shape[0]
    out = np.empty((m, 6), np.uint32)
    out[:, 0::2] = triangles
    partner = mate.reshape(m, 3)
    h = np.maximum(partner, 0)
    across = triangles[h // 3, (h % 3 + 2) % 3]
    border = triangles if repeat else triangles[:, [2, 0, 1]]
    out[:, 1::2] = np.where(partner >= 0, across, border)
    return out


class _Path(NamedTuple):
    corner_ids: object
    group_half_edges: object
    pair_half_edges: object
    adjacency_rows: object


_KERNELS = _Path(_corner_ids, _group_half_edges, _pair_half_edges, _adjacency_rows)
_NUMPY = _Path(_corner_ids_numpy, _group_half_edges_numpy, _pair_half_edges_numpy, _adjacency_rows_numpy)

__all__ = ["BORDER_MODES", "EdgeGroups", "edge_groups", "triangle_adjacency"]
