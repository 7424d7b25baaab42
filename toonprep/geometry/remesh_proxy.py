"""A closed, smooth stand-in of part of a mesh, for normal transfer (``transfer-normals --proxy remeshed[:FACES]``).

:func:`remeshed_proxy` takes triangles (the selected part of a mesh) and returns a new, coarser triangle mesh:

1. weld: vertices of one ``groups`` id (same position) become one, degenerate and repeated triangles go;
2. close every hole (MeshLab's hole filling, any size), so a face cut off at the neck becomes one closed shell and
   the proxy has no border for the transfer to fall off;
3. quadric edge-collapse decimation to ``faces`` triangles (Garland-Heckbert, normals preserved, optimal vertex
   placement): what is left of the face is its big forms (skull, cheeks, nose, brow, lips, chin) as a low-poly
   sculpt. Inputs of more than 32·FACES triangles are first vertex-clustered to about 16·FACES (5x faster than
   collapsing every edge by quadrics; the clusters are far below the final triangle size);
4. after every step that can leave them, non-manifold edges and vertices are repaired, pieces of fewer than 2%
   of the largest piece's triangles are dropped (a collapse can pinch off a two-triangle sliver, on which
   MeshLab's Loop subdivision refuses to run, or crashes); before the repairs the mesh is put in a canonical order
   (MeshLab's clustering orders its triangles differently from run to run, and the repairs and the collapse
   depend on the order: without this, two runs on the same head gave different proxies);
5. ``smoothing_steps`` Taubin steps (lambda 0.5, mu -0.53), none by default;
6. ``subdivisions`` rounds of Loop subdivision (4x the triangles each): the low-poly sculpt becomes a smooth
   surface close to Loop's limit surface, whose normals turn gradually instead of facet by facet.

Chosen by measurement on LeePerrySmith.glb (docs/commands/transfer-normals.md, tests/test_remeshed_proxy.py):
Loop subdivision of the decimated mesh alone keeps the nose, brow and lips as clean shadow shapes; 30 Taubin steps
on the 500-triangle mesh (the earlier default) melt the nose into the cheek and dig the eye sockets into pits that
show as spots (form error on the nose 25 instead of 12, see the docs); 300 faces lose the nose, 1000 keep more
of the small forms. Also measured and dropped: isotropic remeshing to the same triangle count (the nose goes), an
outward-only mean-curvature flow to fill the eye sockets (fills the sides of the nose too), smoothing only the
sharp valleys (eye slits and mouth line, but also the sides of the nose), plain or HC Laplacian
smoothing (shrinks the proxy: a capped sphere lost 13% of its radius), screened Poisson reconstruction (18 s for
the head, border edges left).

Returns float64 positions (k, 3) and int64 triangles (t, 3), counter-clockwise outward like the input: at most
``faces · 4^subdivisions`` triangles (fewer where the decimation stopped short), no border edge.
The normals the transfer reads are the angle-weighted vertex normals of this mesh.

pymeshlab (GPL, the optional ``meshlab`` extra) does steps 2 to 6; without it, :class:`ToonprepError` says how to
install it. Its ``Mesh`` takes and gives numpy arrays, so no Python loop touches vertices here.
"""

from __future__ import annotations

import numpy as np

from toonprep.errors import ToonprepError, require

DEFAULT_FACES = 500
SMOOTHING_STEPS = 0
SUBDIVISIONS = 2
CLUSTER_ABOVE = 32  # inputs of more than CLUSTER_ABOVE·FACES triangles are vertex-clustered before the decimation
MIN_TRIANGLES = 4  # the fewest distinct triangles (after the weld) a proxy is built from: a closed shell's minimum
SLIVER = 0.02  # pieces with fewer triangles than this fraction of the largest piece's are dropped


def _pymeshlab():
    try:
        import pymeshlab
    except ImportError:
        raise ToonprepError("the remeshed proxy needs pymeshlab (GPL): pip install 'toonprep[meshlab]'") from None
    return pymeshlab


def weld_part(positions: np.ndarray, triangles: np.ndarray, groups: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
    """``(points (k,3), triangles (t,3))``: the triangles on welded, compacted vertices (``groups[i]`` = weld id
    of vertex i; exact position weld when None); triangles with a repeated corner and duplicates are dropped
    (:func:`distinct_triangles` order)."""
    positions = np.asarray(positions, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64)
    if groups is None:
        _, groups = np.unique(positions, axis=0, return_inverse=True)
    groups = np.asarray(groups, dtype=np.int64).reshape(-1)
    used, compact = np.unique(distinct_triangles(groups[triangles]), return_inverse=True)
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
    require(len(tris) >= MIN_TRIANGLES, f"the remeshed proxy needs at least {MIN_TRIANGLES} distinct triangles, "
                                        f"got {len(tris)}")
    ml = _pymeshlab()
    ms = ml.MeshSet()
    ms.add_mesh(ml.Mesh(vertex_matrix=points, face_matrix=tris.astype(np.int32)))

    def repair_and_close() -> None:
        # MeshLab's vertex clustering orders its output triangles differently from run to run, and the repairs and
        # the quadric collapse depend on that order: a canonical order first makes the proxy reproducible
        current = ms.current_mesh()
        canonical = canonical_order(current.vertex_matrix(), current.face_matrix())
        ms.clear()
        ms.add_mesh(ml.Mesh(vertex_matrix=canonical[0], face_matrix=canonical[1].astype(np.int32)))
        ms.meshing_repair_non_manifold_edges()
        ms.meshing_repair_non_manifold_vertices()
        ms.meshing_close_holes(maxholesize=max(30, 4 * ms.current_mesh().vertex_number()), selfintersection=False,
                               newfaceselected=False)
        sizes = piece_sizes(np.asarray(ms.current_mesh().face_matrix(), dtype=np.int64))
        if sizes.size > 1:
            ms.meshing_remove_connected_component_by_face_number(
                mincomponentsize=int(np.ceil(SLIVER * sizes.max())), removeunref=True)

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


def canonical_order(points: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The same mesh with its vertices in lexicographic order of position (equal positions merged) and its
    triangles, each turned to start at its smallest vertex id (orientation kept), sorted and without repeats; only
    the positions matter for the result, not the order they came in."""
    unique, inverse = np.unique(np.asarray(points, dtype=np.float64), axis=0, return_inverse=True)
    return unique, distinct_triangles(inverse.reshape(-1)[np.asarray(triangles, dtype=np.int64)])


def distinct_triangles(triangles: np.ndarray) -> np.ndarray:
    """``triangles`` (t, 3) without those that repeat a corner, each turned to start at its smallest id (the
    orientation is kept), sorted, and without repeats (the same corners in the same cyclic order)."""
    tris = np.asarray(triangles, dtype=np.int64)
    tris = tris[(tris[:, 0] != tris[:, 1]) & (tris[:, 1] != tris[:, 2]) & (tris[:, 0] != tris[:, 2])]
    first = np.argmin(tris, axis=1)
    return np.unique(np.take_along_axis(tris, (first[:, None] + np.arange(3)) % 3, axis=1), axis=0)


def piece_sizes(triangles: np.ndarray) -> np.ndarray:
    """Triangle count of each edge-connected piece of ``triangles`` (t, 3), in no particular order."""
    from scipy import sparse
    from scipy.sparse.csgraph import connected_components

    if len(triangles) == 0:
        return np.zeros(0, dtype=np.int64)
    edges = np.sort(np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), axis=1)
    _, edge_id = np.unique(edges, axis=0, return_inverse=True)
    faces = np.tile(np.arange(len(triangles)), 3)
    # triangles and edges as one bipartite graph: a piece is a component of it
    k = len(triangles)
    graph = sparse.coo_matrix((np.ones(len(faces)), (faces, k + edge_id.reshape(-1))),
                              shape=(k + int(edge_id.max()) + 1,) * 2)
    _, label = connected_components(graph, directed=False)
    return np.bincount(label[:k])


def border_edges(triangles: np.ndarray) -> int:
    """Number of edges used by exactly one triangle (0 for a closed mesh)."""
    edges = np.sort(np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return int((counts == 1).sum())
