"""Normal edits and the selection math shared by ``transfer-normals`` and ``edit-normals``.

An edit is two steps: an operation proposes new unit normals for every vertex (:func:`radial`, :func:`directional`,
:func:`align`, :func:`flatten`, :func:`smooth`, :func:`reset`, or a transfer from a proxy), then
:func:`mix_normals` combines them with the original normals under a per-vertex weight in [0, 1] (selection x factor
x :func:`border_falloff`). A weight of 0 leaves a row bit-identical, so vertices outside the selection never change.
:func:`keep_sharp` removes vertices on hard edges from the weight, so split normals stay split.

"Welded" below means vertices grouped by position (``groups`` from
:func:`toonprep.geometry.weld.weld_positions`; computed as an exact weld when not given). Operations return float64
``(n, 3)`` unit rows; rows where an operation has no direction (a point at the centre, a normal along the flattening
axis) keep the given normal.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from toonprep.errors import require
from toonprep.geometry.proxies import as_unit, as_vector, as_vectors

MIX_MODES = ("copy", "blend", "add")
MixMode = Literal["copy", "blend", "add"]


def _unit_rows(vectors: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Rows normalised; rows of zero length take ``fallback``'s row (normalised by the caller if needed)."""
    length = np.linalg.norm(vectors, axis=1, keepdims=True)
    return np.where(length > 0.0, vectors / np.where(length > 0.0, length, 1.0), fallback)


def mix_normals(original: np.ndarray, new: np.ndarray, weight: np.ndarray, mode: MixMode = "blend") -> np.ndarray:
    """Mix ``new`` normals into ``original`` ones, row by row, under ``weight`` (n,) in [0, 1].

    * ``"copy"``: rows with ``weight > 0`` become ``new`` (normalised); the weight only selects.
    * ``"blend"``: spherical interpolation from ``original`` to ``new`` by ``weight`` (both normalised first), so
      the angle moves linearly with the weight; opposite normals turn about a fixed perpendicular of ``original``.
    * ``"add"``: ``normalize(original + weight * new)`` (a cancelled sum keeps ``original``).

    Returns an array of ``original``'s shape and float dtype (float64 for integer input). Rows with ``weight == 0``,
    and rows whose ``new`` is zero, are copied bit for bit from ``original``; a zero ``original`` row takes ``new``.
    """
    require(mode in MIX_MODES, f"mix mode must be one of {', '.join(MIX_MODES)}, got {mode!r}")
    source = np.asarray(original)
    o = as_vectors("original normals", source)
    n = as_vectors("new normals", new)
    require(n.shape == o.shape, f"new normals must have shape {o.shape}, got {n.shape}")
    w = np.asarray(weight, dtype=np.float64)
    require(w.shape == (len(o),), f"weights must have shape ({len(o)},), got {w.shape}")
    require(bool(np.isfinite(w).all()) and bool(((w >= 0.0) & (w <= 1.0)).all()), "weights must lie in [0, 1]")
    n_length = np.linalg.norm(n, axis=1, keepdims=True)
    moves = (w > 0.0) & (n_length[:, 0] > 0.0)
    n_unit = n / np.where(n_length > 0.0, n_length, 1.0)
    o_unit = _unit_rows(o, n_unit)
    wc = w[:, None]
    if mode == "copy":
        mixed = n_unit
    elif mode == "add":
        mixed = _unit_rows(o_unit + wc * n_unit, o_unit)
    else:
        mixed = _slerp(o_unit, n_unit, wc)
    dtype = source.dtype if np.issubdtype(source.dtype, np.floating) else np.float64
    return np.where(moves[:, None], mixed.astype(dtype), source.astype(dtype, copy=False))


def _slerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Spherical interpolation of unit rows ``a`` -> ``b`` at ``t`` (n,1); exact ends at t = 0 and t = 1."""
    cosine = np.clip(np.einsum("ij,ij->i", a, b), -1.0, 1.0)[:, None]
    angle = np.arccos(cosine)
    sine = np.sin(angle)
    general = sine > 1e-6
    safe = np.where(general, sine, 1.0)
    result = np.where(general, (np.sin((1.0 - t) * angle) * a + np.sin(t * angle) * b) / safe, (1.0 - t) * a + t * b)
    opposite = ~general[:, 0] & (cosine[:, 0] < 0.0)
    if opposite.any():
        side = np.cross(a[opposite], np.eye(3)[np.argmin(np.abs(a[opposite]), axis=1)])
        side /= np.linalg.norm(side, axis=1, keepdims=True)
        turn = math.pi * t[opposite]
        result[opposite] = np.cos(turn) * a[opposite] + np.sin(turn) * side
    result = _unit_rows(result, b)
    return np.where(t == 1.0, b, result)


def welded_edges(positions: np.ndarray, triangles: np.ndarray, groups: np.ndarray | None = None):
    """The edge graph of a mesh welded by position: ``(points (n,3) float64, groups (n,) int64, count, a, b)``.

    ``groups`` (n,) are weld ids (exact weld when None); ``a < b`` (int64) are the unique undirected edges between
    distinct groups, from the triangles' sides.
    """
    from toonprep.geometry.weld import _as_triangles, weld_positions

    points = as_vectors("positions", positions)
    tri = _as_triangles(triangles, len(points)).astype(np.int64, copy=False)
    if groups is None:
        group, count = weld_positions(points)
    else:
        group = np.asarray(groups)
        require(group.shape == (len(points),) and np.issubdtype(group.dtype, np.integer) and
                (group.size == 0 or group.min() >= 0), f"groups must be ({len(points)},) integers >= 0")
        group = group.astype(np.int64, copy=False)
        count = int(group.max()) + 1 if group.size else 0
    corners = group[tri]
    a = corners[:, [0, 1, 2]].reshape(-1)
    b = corners[:, [1, 2, 0]].reshape(-1)
    low, high = np.minimum(a, b), np.maximum(a, b)
    base = np.int64(max(count, 1))
    edges = np.unique(low[low != high] * base + high[low != high])
    return points, group, count, edges // base, edges % base


def edge_adjacency(count: int, a: np.ndarray, b: np.ndarray):
    """Symmetric 0/1 adjacency matrix (count x count, scipy CSR) of the undirected edges ``a``-``b``."""
    from scipy import sparse

    return sparse.csr_matrix((np.ones(2 * len(a)), (np.r_[a, b], np.r_[b, a])), shape=(count, count))


def border_falloff(
    positions: np.ndarray,
    triangles: np.ndarray,
    selected: np.ndarray,
    distance: float,
    groups: np.ndarray | None = None,
) -> np.ndarray:
    """Weight (n,) float64: 1 on the selection, falling smoothly to 0 at ``distance`` outside its border.

    ``selected`` (n,) bool. The distance of a vertex is the shortest path along the welded mesh's edges (Euclidean
    edge lengths, model units; scipy's multi-source Dijkstra) to the nearest selected vertex, so it follows the
    surface and never jumps across a gap such as lips or fingers (along edges it is at most ~1.3x the true geodesic
    distance on regular meshes). The weight is ``1 - smoothstep(0, distance, d)``: non-increasing in ``d``, 1 at the
    border (vertices sharing a position with a selected vertex included), 0 from ``distance`` on. ``distance = 0``
    returns the selection as 0/1.
    """
    from scipy import sparse
    from scipy.sparse.csgraph import dijkstra

    points, group, count, a, b = welded_edges(positions, triangles, groups)
    mask = np.asarray(selected)
    require(mask.shape == (len(points),) and mask.dtype == bool, f"selection must be a ({len(points)},) bool array")
    distance = float(distance)
    require(math.isfinite(distance) and distance >= 0.0, "falloff distance must be a finite number >= 0")
    if distance == 0.0 or not mask.any():
        return mask.astype(np.float64)
    welded = np.zeros((count, 3))
    welded[group] = points
    # Zero-length edges are dropped by scipy's graph routines, so every edge gets a tiny positive floor.
    length = np.maximum(np.linalg.norm(welded[a] - welded[b], axis=1), np.finfo(np.float64).tiny)
    graph = sparse.csr_matrix((length, (a, b)), shape=(count, count))
    sources = np.unique(group[mask])
    d = dijkstra(graph, directed=False, indices=sources, min_only=True, limit=distance)[group]
    x = np.clip(d / distance, 0.0, 1.0)
    weight = 1.0 - x * x * (3.0 - 2.0 * x)
    weight[mask] = 1.0
    return weight


def radial(normals: np.ndarray, points: np.ndarray, centre, radii=None) -> np.ndarray:
    """Normals pointing away from ``centre``: ``normalize((p - centre) / radii^2)`` (``radii`` (3,) optional).

    With ``radii`` the normal is that of the concentric axis-aligned ellipsoid through the point (spherize onto
    an ellipsoid); without, the plain radial direction. A point at the centre keeps its normal.
    """
    own = as_vectors("normals", normals)
    offset = as_vectors("points", points) - as_vector("centre", centre)
    if radii is not None:
        scale = as_vector("radii", radii)
        require(bool((scale > 0.0).all()), "radii must be positive")
        offset = offset / scale**2
    return _unit_rows(offset, own)


def directional(normals: np.ndarray, points: np.ndarray, target, parallel: bool = False) -> np.ndarray:
    """Normals pointing at the point ``target``: ``normalize(target - p)``; with ``parallel`` every normal is
    ``normalize(target - centroid of points)``. A point at the target (or a centroid there) keeps its normal."""
    own = as_vectors("normals", normals)
    where = as_vectors("points", points)
    goal = as_vector("target", target)
    if parallel:
        where = np.broadcast_to(where.mean(axis=0) if len(where) else goal, where.shape)
    return _unit_rows(goal - where, own)


def align(normals: np.ndarray, axis) -> np.ndarray:
    """Every normal set to the unit ``axis`` (3,); shape of ``normals`` (n,3)."""
    own = as_vectors("normals", normals)
    return np.broadcast_to(as_unit("axis", axis), own.shape).copy()


def flatten(normals: np.ndarray, axis) -> np.ndarray:
    """Normals with their component along ``axis`` removed, normalised: ``normalize(n - (n.a) a)``.

    Shading then ignores that direction (for example vertical variation on hair). A normal parallel to the axis
    (within 1e-9 rad) keeps its direction.
    """
    own = as_vectors("normals", normals)
    a = as_unit("axis", axis)
    rest = own - (own @ a)[:, None] * a
    parallel = np.linalg.norm(rest, axis=1) <= 1e-9 * np.linalg.norm(own, axis=1)  # what is left is rounding
    return _unit_rows(np.where(parallel[:, None], 0.0, rest), own)


def smooth(normals: np.ndarray, positions: np.ndarray, triangles: np.ndarray, iterations: int,
           groups: np.ndarray | None = None) -> np.ndarray:
    """Laplacian smoothing of directions on the welded edge graph, ``iterations`` times.

    Each iteration replaces a welded vertex's direction by the normalised mean of its own mean normal and its
    neighbours' (uniform weights), and gives it to every vertex of the group, so split normals at one position
    become one (combine with :func:`keep_sharp` to keep hard edges). A mean that cancels keeps the previous direction.
    """
    from scipy import sparse

    own = as_vectors("normals", normals)
    points, group, count, a, b = welded_edges(positions, triangles, groups)
    require(own.shape == points.shape, "normals must match positions")
    iterations = int(iterations)
    require(iterations >= 0, f"smoothing iterations must be >= 0, got {iterations}")
    members = np.maximum(np.bincount(group, minlength=count), 1)
    neighbours = edge_adjacency(count, a, b) + sparse.identity(count, format="csr")
    current = _unit_rows(own, np.array([0.0, 0.0, 1.0]))
    for _ in range(iterations):
        mean = np.column_stack([np.bincount(group, current[:, k], count) for k in range(3)]) / members[:, None]
        current = _unit_rows((neighbours @ mean)[group], current)
    return current


def reset(positions: np.ndarray, triangles: np.ndarray, weighting: str = "angle") -> np.ndarray:
    """The default vertex normals of the mesh as float64 (n,3): :func:`toonprep.geometry.normals.vertex_normals`
    (``weighting`` "angle", "area" or "uniform"; per vertex index, so split vertices keep their hard edges)."""
    from toonprep.geometry.normals import vertex_normals

    return vertex_normals(positions, triangles, weighting).astype(np.float64)


def smooth_groups(groups: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Smooth-group id (n,) int64 per vertex: vertices of one weld group with bit-identical normals share an id.

    ``groups`` (n,) weld ids; ``normals`` (n,3) the original normals (compared exactly, -0.0 == +0.0).
    """
    from toonprep.geometry.weld import exact_row_groups

    own = as_vectors("normals", normals)
    group = np.asarray(groups)
    require(group.shape == (len(own),) and np.issubdtype(group.dtype, np.integer), "groups must match the normals")
    return exact_row_groups(np.column_stack([group.astype(np.float64), own]))[0]


def keep_sharp(groups: np.ndarray, smooth_ids: np.ndarray) -> np.ndarray:
    """Mask (n,) bool of the vertices an edit may move while keeping hard edges.

    A weld group whose vertices all share one smooth group (same position, same original normal: a UV seam or no
    split at all) may move; a weld group holding several smooth groups sits on a hard edge, and its vertices keep
    their original normals, so the edge stays sharp. Multiply the mix weight by this mask.
    """
    group = np.asarray(groups, dtype=np.int64)
    smooth_id = np.asarray(smooth_ids, dtype=np.int64)
    require(group.shape == smooth_id.shape and group.ndim == 1, "groups and smooth ids must be (n,) arrays")
    if group.size == 0:
        return np.zeros(0, dtype=bool)
    pairs = np.unique(np.column_stack([group, smooth_id]), axis=0)
    per_group = np.bincount(pairs[:, 0], minlength=int(group.max()) + 1)
    return per_group[group] == 1
