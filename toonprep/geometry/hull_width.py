"""Width compensation for inverted hulls: how much longer the push must be so the hull keeps its width.

``compensation_factors(positions, triangles, groups, outline, clamp=4.0) -> (n,) float64 in [1, clamp]``
    A hull pushes each vertex by ``w * n`` along its unit outline normal ``n``; a face with unit normal ``m`` then
    moves off its plane by ``w * cos(theta)``, ``cos(theta) = n . m``, so it is thinner than ``w`` wherever ``n``
    leans away from it (a cube corner: 0.58 of it, a 90-degree edge: 0.71). The factor of a vertex is the largest
    ``1 / cos(theta)`` over the non-degenerate triangles with a corner in its weld group (``groups`` (n,) in
    [0, g), :func:`toonprep.geometry.weld.weld_positions`), so pushing by ``w * factor * n`` moves every such face at
    least ``w`` off its plane, and the one that leans most exactly ``w``. ``cos(theta) <= 1 / clamp`` (a face at
    or beyond 90 - acos(1/clamp) degrees, e.g. the two sides of a thin fin) gives ``clamp``. Every copy of a
    position gets the same factor; a vertex of no non-degenerate triangle gets 1.
"""

from __future__ import annotations

import numpy as np

from toonprep.errors import require
from toonprep.geometry.normals import face_normals


def compensation_factors(
    positions: np.ndarray, triangles: np.ndarray, groups: np.ndarray, outline: np.ndarray, clamp: float = 4.0
) -> np.ndarray:
    """Per-vertex hull width factors (see the module docstring)."""
    require(clamp >= 1.0, f"the compensation clamp must be >= 1, got {clamp}")
    tri = np.asarray(triangles, dtype=np.int64)
    group = np.asarray(groups, dtype=np.int64)
    n = np.asarray(outline, dtype=np.float64)
    faces = face_normals(positions, tri).astype(np.float64)
    live = np.abs(faces).sum(axis=1) > 0
    tri, faces = tri[live], faces[live]
    cosine = np.einsum("mk,mck->mc", faces, n[tri])  # (m, 3): each corner's outline normal against its face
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
