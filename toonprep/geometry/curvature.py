"""Principal curvatures per vertex (libigl's quadric fitting, ``igl.principal_curvature``).

``principal_curvatures(positions, triangles, groups=None, radius=5) -> (k_max (n,), k_min (n,))`` float64
    The two principal curvatures of the surface at each vertex, in 1 / model units, ``k_max >= k_min``, of the
    signed kind libigl computes (Panozzo et al. 2010: a quadric fitted to the ``radius``-ring around the vertex; a
    sphere of radius r gives 1/r for both with triangles wound counter-clockwise seen from outside).
    ``groups`` (n,) in [0, g) welds vertices first (``toonprep.geometry.weld.weld_positions``): a split mesh (UV
    seams, hard edges) would otherwise read every seam as a border, where the fit is one-sided. Every copy of a
    position gets the same values. Vertices no triangle uses, and those libigl reports as bad, get 0.
"""

from __future__ import annotations

import numpy as np

from toonprep.errors import require
from toonprep.geometry.proxies import as_vectors
from toonprep.geometry.weld import _as_triangles


def principal_curvatures(
    positions: np.ndarray, triangles: np.ndarray, groups: np.ndarray | None = None, radius: int = 5
) -> tuple[np.ndarray, np.ndarray]:
    """(k_max, k_min) per vertex (see the module docstring)."""
    import igl

    points = as_vectors("positions", positions)
    tri = _as_triangles(triangles, len(points)).astype(np.int64)
    require(int(radius) >= 1, f"the curvature radius must be >= 1 ring, got {radius}")
    n = len(points)
    if groups is None:
        groups = np.arange(n)
    groups = np.asarray(groups, dtype=np.int64)
    require(groups.shape == (n,), "groups must give one group per vertex")
    # one vertex per group (the first of each), triangles on those; unused groups are dropped for libigl
    g = int(groups.max()) + 1 if n else 0
    welded_tri = groups[tri]
    welded_tri = welded_tri[(welded_tri[:, 0] != welded_tri[:, 1]) & (welded_tri[:, 1] != welded_tri[:, 2])
                            & (welded_tri[:, 0] != welded_tri[:, 2])]
    used = np.zeros(g, bool)
    used[welded_tri.reshape(-1)] = True
    k_max, k_min = np.zeros(n), np.zeros(n)
    if not used.any():
        return k_max, k_min
    representative = np.full(g, -1, np.int64)
    representative[groups[::-1]] = np.arange(n)[::-1]  # the first vertex of each group
    compact = np.cumsum(used) - 1
    _, _, pv1, pv2, bad = igl.principal_curvature(
        np.ascontiguousarray(points[representative[used]]), np.ascontiguousarray(compact[welded_tri]), int(radius))
    pv1, pv2 = np.asarray(pv1, np.float64), np.asarray(pv2, np.float64)
    good = np.isfinite(pv1) & np.isfinite(pv2)
    good[np.asarray(bad, np.int64)] = False
    high, low = np.where(good, np.maximum(pv1, pv2), 0.0), np.where(good, np.minimum(pv1, pv2), 0.0)
    live = used[groups]
    k_max[live] = high[compact[groups[live]]]
    k_min[live] = low[compact[groups[live]]]
    return k_max, k_min
