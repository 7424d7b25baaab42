"""A closed, smooth stand-in of part of a mesh, for normal transfer (``transfer-normals --proxy remeshed[:FACES]``).

:func:`remeshed_proxy` takes triangles (the selected part of a mesh) and returns a new, coarser triangle mesh:

1. weld: vertices of one ``groups`` id (same position) become one, degenerate and repeated triangles go;
2. close every hole (MeshLab's hole filling, any size), so a face cut off at the neck, and the eye and mouth
   openings, become one closed shell and the proxy has no border for the transfer to fall off;
3. quadric edge-collapse decimation to ``faces`` triangles (Garland-Heckbert, normals preserved, optimal vertex
   placement): what is left of the face is its big forms (skull, cheeks, nose, brow, chin). Inputs of more than
   32·FACES triangles are first vertex-clustered to about 16·FACES (5x faster than collapsing every edge by
   quadrics; the clusters are far below the final triangle size);
4. ``smoothing_steps`` Taubin steps (lambda 0.5, mu -0.53: smoothing without shrinking), which melt the
   decimation's creases;
5. ``subdivisions`` rounds of Loop subdivision (4x the triangles each), so the proxy is a smooth surface whose
   normals turn gradually instead of facet by facet.

Chosen by measurement on LeePerrySmith.glb (docs/commands/transfer-normals.md): 500 faces gave fewer shadow
islands than 1000 or 2000; plain (or HC) Laplacian steps gave about as few but shrink the proxy off the surface
(a capped sphere lost 13% of its radius and its normals tilted up to 30°); MeshLab's screened Poisson
reconstruction took 18 s for the head and left border edges.

Returns float64 positions (k, 3) and int64 triangles (t, 3), counter-clockwise outward like the input: at most
``faces · 4^subdivisions`` triangles (fewer where the decimation stopped short), no border edge.
The normals the transfer reads are the angle-weighted vertex normals of this mesh.

pymeshlab (GPL, the optional ``meshlab`` extra) does steps 2 to 5; without it, :class:`ToonprepError` says how to
install it. Its ``Mesh`` takes and gives numpy arrays, so no Python loop touches vertices here.
"""

from __future__ import annotations

import numpy as np

from toonprep.errors import ToonprepError, require

DEFAULT_FACES = 500
SMOOTHING_STEPS = 30
SUBDIVISIONS = 2
CLUSTER_ABOVE = 32  # inputs of more than CLUSTER_ABOVE·FACES triangles are vertex-clustered before the decimation


def _pymeshlab():
    try:
        import pymeshlab
    except ImportError:
        raise ToonprepError("the remeshed proxy needs pymeshlab (GPL): pip install 'toonprep[meshlab]'") from None
    return pymeshlab


def weld_part(positions: np.ndarray, triangles: np.ndarray, groups: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
    """``(points (k,3), triangles (t,3))``: the triangles on welded, compacted vertices (``groups[i]`` = weld id
    of vertex i; exact position weld when None); triangles with a repeated corner and duplicates are dropped."""
    positions = np.asarray(positions, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64)
    if groups is None:
        _, groups = np.unique(positions, axis=0, return_inverse=True)
    groups = np.asarray(groups, dtype=np.int64).reshape(-1)
    welded = groups[triangles]
    keep = (welded[:, 0] != welded[:, 1]) & (welded[:, 1] != welded[:, 2]) & (welded[:, 0] != welded[:, 2])
    welded = welded[keep]
    # duplicates regardless of the starting corner (same cyclic order): rotate so the smallest id comes first
    first = np.argmin(welded, axis=1)
    rolled = np.take_along_axis(welded, (first[:, None] + np.arange(3)) % 3, axis=1)
    _, unique_rows = np.unique(rolled, axis=0, return_index=True)
    welded = welded[np.sort(unique_rows)]
    used, compact = np.unique(welded, return_inverse=True)
    points = np.zeros((int(groups.max(initial=-1)) + 1, 3))
    points[groups] = positions
    return points[used], compact.reshape(-1, 3)


def remeshed_proxy(positions: np.ndarray, triangles: np.ndarray, faces: int = DEFAULT_FACES,
                   groups: np.ndarray | None = None, smoothing_steps: int = SMOOTHING_STEPS,
                   subdivisions: int = SUBDIVISIONS) -> tuple[np.ndarray, np.ndarray]:
    """The closed, smooth proxy of ``triangles`` over ``positions`` (module docstring). ``faces`` >= 20."""
    require(int(faces) >= 20, f"a remeshed proxy needs at least 20 faces, got {faces}")
    require(int(smoothing_steps) >= 0 and int(subdivisions) >= 0, "smoothing steps and subdivisions must be >= 0")
    points, tris = weld_part(positions, triangles, groups)
    require(len(tris) >= 4, "the remeshed proxy needs at least 4 selected triangles")
    ml = _pymeshlab()
    ms = ml.MeshSet()
    ms.add_mesh(ml.Mesh(vertex_matrix=points, face_matrix=tris.astype(np.int32)))

    def repair_and_close() -> None:
        ms.meshing_repair_non_manifold_edges()
        ms.meshing_repair_non_manifold_vertices()
        ms.meshing_close_holes(maxholesize=max(30, 4 * ms.current_mesh().vertex_number()), selfintersection=False,
                               newfaceselected=False)

    try:
        repair_and_close()
        if len(tris) > CLUSTER_ABOVE * faces:  # pre-simplify by vertex clustering to about 16·FACES triangles
            corners = points[tris]
            area = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]),
                                        axis=1).sum()
            diagonal = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
            cell = np.sqrt(2.0 * area / (CLUSTER_ABOVE / 2 * faces))
            ms.meshing_decimation_clustering(threshold=ml.PercentageValue(100.0 * cell / max(diagonal, 1e-30)))
            repair_and_close()
        if ms.current_mesh().face_number() > faces:
            ms.meshing_decimation_quadric_edge_collapse(targetfacenum=int(faces), preservenormal=True,
                                                        optimalplacement=True, qualitythr=0.3, autoclean=True)
            repair_and_close()  # the collapse can leave a non-manifold edge, which subdivision refuses
        if smoothing_steps > 0:
            ms.apply_coord_taubin_smoothing(lambda_=0.5, mu=-0.53, stepsmoothnum=int(smoothing_steps))
        if subdivisions > 0:
            ms.meshing_surface_subdivision_loop(iterations=int(subdivisions), threshold=ml.PercentageValue(0.0))
    except ml.PyMeshLabException as err:
        raise ToonprepError(f"remeshed proxy: MeshLab failed: {str(err).splitlines()[0]}") from None
    mesh = ms.current_mesh()
    out_points = np.asarray(mesh.vertex_matrix(), dtype=np.float64)
    out_tris = np.asarray(mesh.face_matrix(), dtype=np.int64)
    require(len(out_tris) > 0 and bool(np.isfinite(out_points).all()), "remeshed proxy: MeshLab returned no surface")
    return out_points, out_tris


def border_edges(triangles: np.ndarray) -> int:
    """Number of edges used by exactly one triangle (0 for a closed mesh)."""
    edges = np.sort(np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return int((counts == 1).sum())
