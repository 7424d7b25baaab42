"""Width compensation for inverted hulls: which way, and how far, to push a vertex so the hull keeps its width.

A hull pushes each vertex by ``w * d``; a face with unit normal ``m`` then moves off its plane by ``w * (m . d)`` at
that corner, which is thinner than ``w`` along a smoothed unit normal ``d = n`` wherever the faces lean away from it
(a cube corner: ``cos 54.7 = 0.58`` of it, a 90-degree edge: 0.71). The faces of a vertex are the non-degenerate
triangles with a corner in its weld group (``groups`` (n,) in [0, g), :func:`toonprep.geometry.weld.weld_positions`).

``compensation_factors(positions, triangles, groups, outline, clamp=4.0) -> (n,) float64 in [1, clamp]``
    The length for a given unit direction ``outline``: the largest ``1 / cos(theta)`` over the faces,
    ``cos(theta) = n . m``, so every face moves at least ``w`` off its plane and the one that leans most exactly
    ``w``. ``cos(theta) <= 1 / clamp`` (a face at or beyond 90 - acos(1/clamp) degrees, e.g. the two sides of a thin
    fin) gives ``clamp``. A vertex of no non-degenerate triangle gets 1.

``mitre_outline(positions, triangles, groups, outline, clamp=4.0) -> (directions (n, 3) unit, factors (n,))``
    Also turns the direction: towards the shortest push ``d`` with ``m . d >= 1`` for every face ``m`` of the
    vertex. Where three faces meet (a box or prism corner, the inner corner of an L) that is the mitre, the point
    where the three offset planes meet, so every face moves exactly ``w`` (two faces along an edge: their bisector,
    ``1 / cos`` of half the angle). Where more faces meet it is the centre of the smallest cone around their normals,
    and the faces that bound that cone move exactly ``w``, the others more; where three faces are almost parallel the
    exact intersection of their planes would fly off sideways, the shortest push does not. ``d`` is found by pairwise
    Frank-Wolfe iterations for the point ``c`` of the normals' convex hull nearest the origin, ``d = c / |c|^2``
    (they stop once ``|d|`` is within :data:`TOLERANCE` of the shortest); the direction kept is ``c / |c|`` and the
    length is :func:`compensation_factors` along it, so every face moves at least ``w`` whether or not they converged.
    Smooth surfaces are left alone: where the push along the smoothed ``outline`` is at most ``1 + BEND[0]`` (no face
    leans more than 11.4 degrees from it) the direction is ``outline``, bit for bit, and the factor is
    :func:`compensation_factors`; from there to ``1 + BEND[1]`` the direction blends from ``outline`` to ``c / |c|``.
    A vertex also keeps ``outline`` wherever the turned push would not be shorter (a spike whose shortest push is
    clamped anyway, a position whose normals hold the origin in their hull, as the two sides of a fin do: no push
    serves both, it gets ``clamp``), so no push is longer than along ``outline``. Every copy of a position gets the
    same direction and length, so the hull stays closed at split vertices.
"""

from __future__ import annotations

import numpy as np

from toonprep.errors import require
from toonprep.geometry.normals import face_normals

#: Relative excess over the shortest push at which the direction search stops.
TOLERANCE = 1e-3
#: At most this many Frank-Wolfe steps per vertex (most stop within 20).
ITERATIONS = 200
#: The direction turns where the push along the smoothed normal is longer than 1 + BEND[0], fully from 1 + BEND[1].
BEND = (0.02, 0.05)


def compensation_factors(
    positions: np.ndarray, triangles: np.ndarray, groups: np.ndarray, outline: np.ndarray, clamp: float = 4.0
) -> np.ndarray:
    """Per-vertex hull width factors along the given directions (see the module docstring)."""
    require(clamp >= 1.0, f"the compensation clamp must be >= 1, got {clamp}")
    faces, tri = _live_faces(positions, triangles)
    return _largest_secant(faces, tri, np.asarray(groups, dtype=np.int64), np.asarray(outline, np.float64), clamp)


def mitre_outline(
    positions: np.ndarray, triangles: np.ndarray, groups: np.ndarray, outline: np.ndarray, clamp: float = 4.0
) -> tuple[np.ndarray, np.ndarray]:
    """Per-vertex unit push directions and their lengths (see the module docstring)."""
    require(clamp >= 1.0, f"the compensation clamp must be >= 1, got {clamp}")
    faces, tri = _live_faces(positions, triangles)
    group = np.asarray(groups, dtype=np.int64)
    smoothed = np.asarray(outline, dtype=np.float64)
    before = _largest_secant(faces, tri, group, smoothed, clamp)
    if not tri.size:
        return smoothed.copy(), before
    by_group = np.ones(int(group.max()) + 1)
    by_group[group] = before
    owner = group[tri].reshape(-1)
    corner_face = np.repeat(np.arange(len(tri)), 3)
    bent = by_group[owner] > 1.0 + BEND[0]  # the groups that may turn: their smoothed push is longer than 1 + BEND[0]
    owner, corner_face = owner[bent], corner_face[bent]
    order = np.argsort(owner, kind="stable")  # (group, face) pairs, one run per group
    owner, normal = owner[order], faces[corner_face[order]]
    turned = np.zeros((len(by_group), 3))
    if owner.size:
        starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
        nearest = _nearest_hull_points(normal, starts, clamp)
        size = np.linalg.norm(nearest, axis=1, keepdims=True)
        turned[owner[starts]] = np.divide(nearest, size, out=np.zeros_like(nearest), where=size > 0)
    share = np.clip((before - 1.0 - BEND[0]) / (BEND[1] - BEND[0]), 0.0, 1.0)[:, None]
    blend = (1.0 - share) * smoothed + share * turned[group]
    size = np.linalg.norm(blend, axis=1, keepdims=True)
    directions = np.divide(blend, size, out=smoothed.copy(), where=size > 1e-6)
    after = _largest_secant(faces, tri, group, directions, clamp)
    # smooth, or not shorter than along the smoothed normal: keep that (copies of a position choose alike)
    keep = (share[:, 0] == 0) | ~(after < before)
    directions[keep] = smoothed[keep]
    return directions, np.where(keep, before, after)


def _live_faces(positions: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(unit face normals float64, triangles int64) of the non-degenerate triangles."""
    tri = np.asarray(triangles, dtype=np.int64)
    faces = face_normals(positions, tri).astype(np.float64)
    live = np.abs(faces).sum(axis=1) > 0
    return faces[live], tri[live]


def _largest_secant(faces: np.ndarray, tri: np.ndarray, group: np.ndarray, n: np.ndarray, clamp: float) -> np.ndarray:
    """Per vertex: the largest ``1 / cos`` between the directions ``n`` and the faces of its group, in [1, clamp]."""
    cosine = np.einsum("mk,mck->mc", faces, n[tri])  # (m, 3): each corner's direction against its face
    factor = np.where(cosine > 1.0 / clamp, 1.0 / np.maximum(cosine, 1.0 / clamp), clamp)
    g = int(group.max()) + 1 if group.size else 0
    best = np.ones(g)
    owner = group[tri].reshape(-1)
    order = np.argsort(owner, kind="stable")  # a segmented max: sort by group, reduce each run
    owner, values = owner[order], factor.reshape(-1)[order]
    if owner.size:
        starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
        best[owner[starts]] = np.maximum(np.maximum.reduceat(values, starts), 1.0)
    return best[group]


def _nearest_hull_points(normal: np.ndarray, starts: np.ndarray, clamp: float) -> np.ndarray:
    """Per run ``normal[starts[i]:starts[i + 1]]`` (unit vectors): the point of their convex hull nearest the origin.

    Pairwise Frank-Wolfe (weight moves from the run's member farthest along the current point to the nearest one,
    with exact line search; it converges linearly on a polytope, plain Frank-Wolfe zigzags), from the runs' means,
    all runs at once. A run stops once the push its point gives is within :data:`TOLERANCE` of the shortest (the
    duality gap ``|c|^2 - min m.c`` against ``min m.c``), once ``1 / |c|`` (a lower bound of the shortest push)
    reaches ``clamp``, or after :data:`ITERATIONS` steps."""
    lengths = np.diff(np.r_[starts, len(normal)])
    run_of = np.repeat(np.arange(len(starts)), lengths)
    weight = np.repeat(1.0 / lengths, lengths)  # the point as a convex combination of its run
    point = np.add.reduceat(normal, starts, axis=0) / lengths[:, None]
    todo = np.arange(len(starts))  # runs still iterating, and their pairs
    pairs, index = normal, np.arange(len(normal))
    for _ in range(ITERATIONS):
        if not todo.size:
            break
        c = point[todo]
        local_starts = np.flatnonzero(np.r_[True, run_of[1:] != run_of[:-1]])
        local = np.repeat(np.arange(len(todo)), np.diff(np.r_[local_starts, len(run_of)]))
        dots = np.einsum("pk,pk->p", pairs, c[local])
        low = np.minimum.reduceat(dots, local_starts)
        square = np.einsum("rk,rk->r", c, c)
        done = (square - low <= TOLERANCE * low) | (square * clamp * clamp <= 1.0)
        w = weight[index]
        held = np.where(w > 0, dots, -np.inf)
        high = np.maximum.reduceat(held, local_starts)
        toward, away = _first(dots <= low[local], local), _first(held >= high[local], local)
        step = pairs[toward] - pairs[away]
        reach = np.einsum("rk,rk->r", step, step)
        gamma = np.minimum((high - low) / np.where(reach > 0, reach, 1.0), w[away])
        gamma[done] = 0.0
        point[todo] = c + gamma[:, None] * step
        weight[index[toward]] += gamma
        weight[index[away]] -= gamma
        going = ~done & (reach > 0)
        todo = todo[going]
        keep = going[local]
        pairs, run_of, index = pairs[keep], run_of[keep], index[keep]
    return point


def _first(mask: np.ndarray, run: np.ndarray) -> np.ndarray:
    """Index of the first True of ``mask`` in each run (``run`` sorted; every run has one)."""
    at = np.flatnonzero(mask)
    return at[np.r_[True, run[at[1:]] != run[at[:-1]]]]
