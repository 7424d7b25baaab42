"""Feature edges for toon line art: creases, borders, UV seams, non-manifold and material edges.

``feature_edges`` classifies every undirected edge between two welded positions (see
``toonprep.geometry.adjacency.edge_groups``) and returns those of at least one kind, each once, as a pair of vertex
indices ready for a ``LINES`` primitive over the same vertex arrays, with a bit mask of its kinds:

- ``crease``: exactly two triangles whose face normals differ by more than ``crease_angle`` degrees. This is the
  angle between the face *normals* (0 for a flat continuation, 90 for a cube edge), as three.js ``EdgesGeometry``
  uses it, not the angle between the faces themselves as in Blender Freestyle's crease angle (180 for flat; a
  Freestyle angle ``a`` is a normal angle ``180 - a`` here). Two triangles wound against each other are compared
  with one normal reversed, so the test sees the surface's real bend.
- ``border``: exactly one triangle.
- ``non_manifold``: three or more triangles.
- ``seam``: two or more triangles whose vertices at the edge's two ends have different UVs (the positions are
  shared, the UV vertices are not). Needs ``uvs``.
- ``material``: two or more triangles from different groups (``triangle_groups``: per-triangle material or
  primitive id over a mesh made by concatenating several primitives). Needs ``triangle_groups``.

Degenerate triangles (two corners on one position, or zero area) take part in no edge.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from toonprep.errors import require
from toonprep.geometry.adjacency import _cosine, edge_groups
from toonprep.geometry.lazy_jit import njit

CREASE = 1
BORDER = 2
SEAM = 4
NON_MANIFOLD = 8
MATERIAL = 16
EDGE_KINDS = {"crease": CREASE, "border": BORDER, "seam": SEAM, "non_manifold": NON_MANIFOLD, "material": MATERIAL}
"""Name -> bit of :attr:`FeatureEdges.kinds`."""


@dataclass(frozen=True)
class FeatureEdges:
    """Feature edges of a mesh, one row per undirected position edge.

    ``vertices`` (k,2) uint32: the edge as two vertex indices of ``triangles[source[i]]``, in that triangle's
    winding order (the source is the lowest-numbered triangle on the edge). ``kinds`` (k,) uint8: OR of the
    :data:`EDGE_KINDS` bits. ``source`` (k,) uint32: the triangle the two vertices come from, so a caller that
    concatenated several primitives can tell which primitive (and vertex range) each edge belongs to.
    """

    vertices: np.ndarray
    kinds: np.ndarray
    source: np.ndarray

    def of_kind(self, kind: str) -> np.ndarray:
        """Return the (j,2) uint32 vertex pairs of the edges that have ``kind`` (a key of :data:`EDGE_KINDS`)."""
        require(kind in EDGE_KINDS, f"edge kind must be one of {', '.join(EDGE_KINDS)}, not {kind!r}")
        return self.vertices[(self.kinds & EDGE_KINDS[kind]) != 0]

    def counts(self) -> dict[str, int]:
        """Number of edges of each kind (an edge of several kinds counts in each)."""
        return {name: int(np.count_nonzero(self.kinds & bit)) for name, bit in EDGE_KINDS.items()}


def feature_edges(
    triangles: np.ndarray,
    vertex_ids: np.ndarray,
    face_normals: np.ndarray,
    crease_angle: float = 60.0,
    uvs: np.ndarray | None = None,
    uv_tolerance: float = 0.0,
    triangle_groups: np.ndarray | None = None,
) -> FeatureEdges:
    """Classify the edges of a triangle mesh (see the module docstring for the kinds).

    Inputs: ``triangles`` (m,3) integer vertex indices of the un-welded mesh; ``vertex_ids`` (n,) integer welded
    position id of every vertex; ``face_normals`` (m,3) float, unit or not (a zero or non-finite row marks a
    zero-area triangle); ``crease_angle`` in degrees, 0 to 180; ``uvs`` (n,c) float per-vertex texture coordinates
    (ends differ when any component differs by more than ``uv_tolerance``); ``triangle_groups`` (m,) integer.
    Kinds whose input is missing are not reported. Runs in O(m + n).
    """
    require(0.0 <= crease_angle <= 180.0, f"crease_angle must be 0 to 180 degrees, not {crease_angle}")
    require(uv_tolerance >= 0.0, f"uv_tolerance must be >= 0, not {uv_tolerance}")
    require(face_normals is not None, "face_normals are required")
    normals = np.ascontiguousarray(face_normals, dtype=np.float64)
    groups = edge_groups(triangles, vertex_ids, normals)
    tri = groups.triangles
    n = np.asarray(vertex_ids).shape[0]
    if uvs is None:
        uv = np.empty((0, 1), np.float64)
    else:
        uv = np.asarray(uvs, dtype=np.float64)
        uv = np.ascontiguousarray(uv.reshape(-1, 1) if uv.ndim == 1 else uv)
        require(uv.ndim == 2 and uv.shape[0] == n, f"uvs must have one row per vertex ({n}), not {uv.shape}")
    if triangle_groups is None:
        material = np.empty(0, np.int64)
    else:
        material = np.ascontiguousarray(triangle_groups, dtype=np.int64)
        require(material.shape == (tri.shape[0],), f"triangle_groups must be ({tri.shape[0]},), not {material.shape}")
    cos_crease = float(np.cos(np.radians(crease_angle)))
    kinds = _classify(
        tri, groups.corner_ids, groups.half_edges, groups.starts, normals, cos_crease, uv, uv_tolerance, material
    )
    keep = np.flatnonzero(kinds)
    first = groups.half_edges[groups.starts[keep]]
    source = first // 3
    corner = first % 3
    vertices = np.stack([tri[source, corner], tri[source, (corner + 1) % 3]], axis=1)
    return FeatureEdges(vertices, kinds[keep], source.astype(np.uint32))


@njit(cache=True)
def _classify(triangles, corner_ids, half_edges, starts, normals, cos_crease, uvs, uv_tolerance, material):
    """Kind bits of every edge group (0: an ordinary interior edge)."""
    group_count = starts.shape[0] - 1
    kinds = np.zeros(group_count, np.uint8)
    for g in range(group_count):
        s = starts[g]
        k = starts[g + 1] - s
        if k == 1:
            kinds[g] = BORDER
            continue
        h0 = half_edges[s]
        t0 = h0 // 3
        kind = 0
        if k >= 3:
            kind |= NON_MANIFOLD
        else:
            h1 = half_edges[s + 1]
            cosine = _cosine(normals, t0, h1 // 3)
            if corner_ids[t0, h0 % 3] == corner_ids[h1 // 3, h1 % 3]:  # wound against each other
                cosine = -cosine
            if cosine < cos_crease:
                kind |= CREASE
        for i in range(s + 1, s + k):
            h = half_edges[i]
            if uvs.shape[0] > 0 and _uv_ends_differ(triangles, corner_ids, uvs, uv_tolerance, h0, h):
                kind |= SEAM
            if material.shape[0] > 0 and material[h // 3] != material[t0]:
                kind |= MATERIAL
        kinds[g] = kind
    return kinds


@njit(cache=True)
def _uv_ends_differ(triangles, corner_ids, uvs, uv_tolerance, h0, h1):
    """True when half-edges h0 and h1 (on one position edge) have different UVs at either end."""
    t0, e0 = h0 // 3, h0 % 3
    t1, e1 = h1 // 3, h1 % 3
    start0, end0 = triangles[t0, e0], triangles[t0, (e0 + 1) % 3]
    start1, end1 = triangles[t1, e1], triangles[t1, (e1 + 1) % 3]
    if corner_ids[t0, e0] != corner_ids[t1, e1]:
        start1, end1 = end1, start1
    return _uvs_differ(uvs, uv_tolerance, start0, start1) or _uvs_differ(uvs, uv_tolerance, end0, end1)


@njit(cache=True)
def _uvs_differ(uvs, uv_tolerance, v0, v1):
    """True when vertices v0 and v1 have UVs further apart than the tolerance in some component (NaN: apart)."""
    if v0 == v1:
        return False
    for c in range(uvs.shape[1]):
        if not abs(uvs[v0, c] - uvs[v1, c]) <= uv_tolerance:
            return True
    return False
