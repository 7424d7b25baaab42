"""Weld vertices that share a position: exact (bit patterns) or within a distance tolerance.

The result is a *grouping*, not a new mesh: ``group_of_vertex[i]`` names the welded vertex that vertex ``i`` belongs
to. Kernels that want "the mesh as if welded" (outline normals, adjacency) take the grouping and scatter their result
back, so the caller's vertex layout (UV seams, split normals) is never changed.
"""

from __future__ import annotations

import numpy as np

from toonprep.errors import ToonprepError, require
from toonprep.geometry.lazy_jit import njit, prefer_numpy

_BATCH = 128  # rows hashed and prefetched together in _hash_groups
_NO_TRIANGLES = (np.zeros((0, 3), np.int64), np.zeros(1, np.int64), np.zeros(0, np.int64))  # unconstrained unions


def weld_positions(
    positions: np.ndarray,
    tolerance: float = 0.0,
    triangles: np.ndarray | None = None,
) -> tuple[np.ndarray, int]:
    """Group vertices that share a position; return ``(group_of_vertex (n,) int64 in [0, g), g)``.

    ``positions`` is ``(n, 3)`` real (float32 is compared as float32, anything else as float64); non-finite values are
    refused. Group ids are numbered by first occurrence: vertex 0 is in group 0 and each new group gets the next id in
    vertex order, so the result is deterministic and ``positions[first vertex of each group]`` is a welded mesh.

    * ``tolerance == 0`` (default): exact weld. Two vertices are welded when their coordinates are bit-identical after
      ``-0.0`` is replaced by ``+0.0``. Hash table on the bit patterns, O(n).
    * ``tolerance = D > 0`` (model units): vertices at Euclidean distance ``<= D`` are welded, and welding is
      transitive (connected components of the "within D" graph), so a group may be wider than D along a chain of
      close points. Pairs come from a KD-tree, so there is no grid and no split at cell borders.

    Bit-identical positions are always one group, at any tolerance, also when two corners of a zero-area sliver
    triangle share one: splitting such a position would cut every edge through it (adjacency, feature edges and
    brushes would see a false border); kernels that need it treat the sliver itself as degenerate instead.

    ``triangles`` ``(m, 3)`` integer applies only to ``tolerance > 0``, where it decides which triangles collapse:

    1. A triangle with two corners at distance ``<= D`` (bit-identical ones included) is *collapsed*: under the
       tolerance it has no area, like a triangle with two equal corners under the exact weld. Each such pair of its
       corners is welded unconditionally (connected components), so a collapsed triangle always ends up with two
       corners in one group: adjacency and feature edges see two corners on one position id (degenerate), outline
       normals leave it out (:func:`kept_triangles`). This keeps a jittered split pole or a near-duplicate sliver
       from splitting a position.
    2. A triangle whose corners are in three groups after step 1 keeps them: the remaining candidate welds (all
       pairs within ``D``) are taken one at a time in order of increasing distance, ties by the two positions in
       lexicographic order (so the result does not depend on vertex or triangle order), and a weld is refused when
       the two groups together would hold two corners of one such triangle. Two positions within the tolerance that
       stay apart were kept apart by this rule; it only acts on chains (corners more than ``D`` apart joined through
       points between them).

    Without refusals the result equals the unconstrained weld. At ``tolerance == 0`` ``triangles`` is only checked.
    :func:`kept_triangles` gives the triangles that did not collapse.
    """
    points = _as_points(positions)
    tolerance = float(tolerance)
    require(np.isfinite(tolerance) and tolerance >= 0.0, f"weld tolerance must be finite and >= 0, got {tolerance}")
    n = points.shape[0]
    tri = None if triangles is None else _as_triangles(triangles, n)
    if n == 0:
        return np.zeros(0, dtype=np.int64), 0

    exact, g = exact_row_groups(points)
    if tolerance == 0.0:
        return exact, g

    from scipy.spatial import cKDTree

    first = np.full(g, n, dtype=np.int64)  # the first vertex of each exact group: its position
    np.minimum.at(first, exact, np.arange(n, dtype=np.int64))
    where = points[first]
    pairs = cKDTree(where).query_pairs(tolerance, output_type="ndarray").astype(np.int64, copy=False)
    edge_a, edge_b = pairs[:, 0], pairs[:, 1]
    if tri is None:
        root = _union_edges(g, edge_a, edge_b, *_NO_TRIANGLES, False)
        return _first_occurrence_labels(root[exact])
    corners = exact[tri]  # triangles over exact groups
    close = _close_corner_pairs(where, corners, tolerance)
    # 1. collapsed triangles: weld their close corner pairs, unconditionally (connected components: order-free)
    forced_a = corners[close]  # corner k of a close pair (k, k+1)
    forced_b = corners[:, [1, 2, 0]][close]
    node = (_union_edges(g, forced_a, forced_b, *_NO_TRIANGLES, False) if forced_a.size  # exact group -> its
            else np.arange(g, dtype=np.int64))  # collapsed cluster (itself where no triangle collapses)
    # 2. the other welds, nearest first, refused where they would collapse a triangle that still has three clusters
    clustered = node[corners]
    live = (clustered[:, 0] != clustered[:, 1]) & (clustered[:, 1] != clustered[:, 2])
    live &= clustered[:, 2] != clustered[:, 0]
    rank = np.empty(g, dtype=np.int64)  # position order of the exact groups: the tie-break
    rank[np.lexsort((where[:, 2], where[:, 1], where[:, 0]))] = np.arange(g)
    low, high = np.minimum(rank[edge_a], rank[edge_b]), np.maximum(rank[edge_a], rank[edge_b])
    d2 = np.square(where[edge_a].astype(np.float64) - where[edge_b]).sum(axis=1)
    order = np.lexsort((high, low, d2))
    offsets, corner_triangle = _vertex_triangles(clustered[live], g)
    root = _union_edges(g, node[edge_a][order], node[edge_b][order], clustered[live], offsets, corner_triangle, True)
    return _first_occurrence_labels(root[node[exact]])


def kept_triangles(triangles: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """The rows of ``triangles`` ``(m, 3)`` whose three corners are in three different ``groups`` (from
    :func:`weld_positions`): the triangles of the welded mesh that did not collapse, in their order."""
    tri = np.asarray(triangles)
    c = np.asarray(groups)[tri]
    return tri[(c[:, 0] != c[:, 1]) & (c[:, 1] != c[:, 2]) & (c[:, 2] != c[:, 0])]


def _close_corner_pairs(where: np.ndarray, corners: np.ndarray, tolerance: float) -> np.ndarray:
    """``(m, 3)`` bool: column k says corners k and (k + 1) % 3 (exact groups at ``where``) are within the tolerance
    (Euclidean distance in float64, ``d**2 <= tolerance**2``)."""
    p = where[corners].astype(np.float64, copy=False)  # (m, 3 corners, 3 coordinates)
    d2 = np.square(p - p[:, [1, 2, 0]]).sum(axis=2)
    return d2 <= tolerance * tolerance


def exact_row_groups(rows: np.ndarray) -> tuple[np.ndarray, int]:
    """Group identical rows of a real ``(n, k)`` array: ``(group (n,) int64, g)``, ids by first occurrence.

    Rows are compared bit for bit after ``-0.0`` becomes ``+0.0`` (float32 as float32, other dtypes as float64).
    Used by :func:`weld_positions` and for "same vertex" tests on wider rows (position + normal + uv).
    Small inputs are grouped by sorting (numpy, no numba start-up; work = rows, see
    :func:`~toonprep.geometry.lazy_jit.prefer_numpy`), others by the hash kernel; both give the same result.
    """
    rows = np.asarray(rows)
    require(rows.ndim == 2, f"expected an (n, k) array, got shape {rows.shape}")
    dtype = np.float32 if rows.dtype == np.float32 else np.float64
    canonical = np.ascontiguousarray(rows, dtype=dtype) + dtype(0.0)  # -0.0 + 0.0 == +0.0
    words = canonical.view(np.uint32 if dtype == np.float32 else np.uint64)
    if prefer_numpy(words.shape[0]):
        return _sorted_groups(words)
    group, count, _ = _hash_groups(words)
    return group, count


def _sorted_groups(words: np.ndarray) -> tuple[np.ndarray, int]:
    """:func:`_hash_groups`'s grouping (equal rows of unsigned words, ids by first occurrence) by a stable sort."""
    n, k = words.shape
    if n == 0:
        return np.zeros(0, dtype=np.int64), 0
    order = np.lexsort(words.T[::-1]) if k > 1 else np.argsort(words[:, 0], kind="stable")
    ordered = words[order]
    new = np.empty(n, dtype=bool)  # a sorted row that starts a run of equal rows
    new[0] = True
    np.any(ordered[1:] != ordered[:-1], axis=1, out=new[1:])
    run = np.cumsum(new) - 1  # run number of each sorted row
    first = order[new]  # lexsort is stable: the first row of a run is that value's first occurrence
    rank = np.empty(first.shape[0], dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(first.shape[0])
    group = np.empty(n, dtype=np.int64)
    group[order] = rank[run]
    return group, int(first.shape[0])


def _as_points(positions: np.ndarray) -> np.ndarray:
    """Checked ``(n, 3)`` finite positions: float32 kept, anything else as float64 (shared by the geometry kernels)."""
    points = np.asarray(positions)
    require(points.ndim == 2 and points.shape[1] == 3, f"positions must have shape (n, 3), got {points.shape}")
    require(np.issubdtype(points.dtype, np.number) and not np.iscomplexobj(points), "positions must be real numbers")
    if points.dtype != np.float32:
        points = points.astype(np.float64, copy=False)
    require(bool(np.isfinite(points).all()), "positions contain NaN or infinite values")
    return np.ascontiguousarray(points)


def _as_triangles(triangles: np.ndarray, n: int) -> np.ndarray:
    """Checked ``(m, 3)`` triangle indices into ``n`` vertices: int32, uint32 and int64 kept, others as int64."""
    tri = np.asarray(triangles)
    require(tri.ndim == 2 and tri.shape[1] == 3, f"triangles must have shape (m, 3), got {tri.shape}")
    require(np.issubdtype(tri.dtype, np.integer), f"triangle indices must be integers, got {tri.dtype}")
    if tri.size and (int(tri.min()) < 0 or int(tri.max()) >= n):
        raise ToonprepError(f"triangle indices must lie in [0, {n}), got [{int(tri.min())}, {int(tri.max())}]")
    return np.ascontiguousarray(tri, dtype=tri.dtype if tri.dtype in (np.int32, np.uint32, np.int64) else np.int64)


def _vertex_triangles(tri: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """CSR of the triangles around each vertex: ``corner_triangle[offsets[v]:offsets[v+1]]``."""
    corners = tri.reshape(-1)
    order = np.argsort(corners, kind="stable")
    offsets = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(corners, minlength=n), out=offsets[1:])
    return offsets, order // 3


def _hash_groups(words: np.ndarray) -> tuple[np.ndarray, int, int]:
    """Group equal rows of ``words`` (unsigned words, C order) with :func:`_hash_kernel`: ``(group (n,) int64,
    count, touched)``, ids by first occurrence. The arrays are made here, so the kernel compiles no numpy
    allocation (each costs numba 0.05-0.3 s to compile on an empty cache)."""
    n, k = words.shape
    capacity = 16
    while capacity < 2 * n:
        capacity *= 2
    table = np.full(capacity, -1, dtype=np.int32)  # slot -> group id
    representative = np.empty((n, k), dtype=words.dtype)  # group id -> its row, filled in id order
    group = np.empty(n, dtype=np.int64)
    slots = np.empty(_BATCH, dtype=np.uint64)
    count, touched = _hash_kernel(words, table, representative, group, slots)
    return group, count, touched


@njit(cache=True)
def _hash_kernel(words, table, representative, group, slots):
    """Open-addressing (linear probing) hash of each row of unsigned words into ``table`` (a power of two of
    slots, all -1); writes ``group`` and returns ``(count, touched)``.

    Rows go in batches of ``slots.shape[0]``: hash a batch, touch its table slots in a tight loop (independent loads
    that the CPU overlaps, a software prefetch), then insert. This takes a third off the time on tables larger than
    the cache."""
    n, k = words.shape
    batch = slots.shape[0]
    mask = np.uint64(table.shape[0] - 1)
    count = 0
    touched = 0
    for start in range(0, n, batch):
        stop = start + batch if start + batch < n else n
        for i in range(start, stop):
            h = np.uint64(0x9E3779B97F4A7C15)
            for j in range(k):
                h = (h ^ np.uint64(words[i, j])) * np.uint64(0x100000001B3)
            h ^= h >> np.uint64(33)
            h *= np.uint64(0xFF51AFD7ED558CCD)
            h ^= h >> np.uint64(33)
            slots[i - start] = h & mask
        for b in range(stop - start):
            touched += table[slots[b]]
        for i in range(start, stop):
            slot = slots[i - start]
            while True:
                gid = table[slot]
                if gid < 0:
                    table[slot] = count
                    for j in range(k):  # element by element: a row assignment costs numba 2 s more to compile
                        representative[count, j] = words[i, j]
                    group[i] = count
                    count += 1
                    break
                same = True
                for j in range(k):
                    if representative[gid, j] != words[i, j]:
                        same = False
                        break
                if same:
                    group[i] = gid
                    break
                slot = (slot + np.uint64(1)) & mask
    return count, touched  # returning `touched` keeps the prefetch loads from being optimised away


@njit(cache=True)
def _find(parent, v):
    while parent[v] != v:
        parent[v] = parent[parent[v]]
        v = parent[v]
    return v


@njit(cache=True)
def _union_edges(n, edge_a, edge_b, triangles, offsets, corner_triangle, constrained):
    """Union-find over the edges in the given order; with ``constrained`` a union is refused when the two sets
    together would hold two different corners of one triangle. Returns the root of every vertex."""
    parent = np.arange(n)
    size = np.ones(n, dtype=np.int64)
    head = np.arange(n)  # members of a set: linked list head[root] -> next_member[...] -> -1
    tail = np.arange(n)
    next_member = np.full(n, -1, dtype=np.int64)
    for e in range(edge_a.shape[0]):
        ra = _find(parent, edge_a[e])
        rb = _find(parent, edge_b[e])
        if ra == rb:
            continue
        if size[ra] < size[rb]:
            ra, rb = rb, ra
        if constrained:
            conflict = False
            v = head[rb]
            while v >= 0 and not conflict:
                for c in range(offsets[v], offsets[v + 1]):
                    t = corner_triangle[c]
                    for k in range(3):
                        w = triangles[t, k]
                        if w != v and _find(parent, w) == ra:
                            conflict = True
                v = next_member[v]
            if conflict:
                continue
        parent[rb] = ra
        size[ra] += size[rb]
        next_member[tail[ra]] = head[rb]
        tail[ra] = tail[rb]
    root = np.empty(n, dtype=np.int64)
    for v in range(n):
        root[v] = _find(parent, v)
    return root


@njit(cache=True)
def _first_occurrence_labels(labels):
    """Renumber arbitrary labels in [0, n) so that ids appear in order of first occurrence."""
    n = labels.shape[0]
    new_id = np.full(n, -1, dtype=np.int64)
    out = np.empty(n, dtype=np.int64)
    count = 0
    for i in range(n):
        label = labels[i]
        if new_id[label] < 0:
            new_id[label] = count
            count += 1
        out[i] = new_id[label]
    return out, count
