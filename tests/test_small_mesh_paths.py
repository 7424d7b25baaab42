"""Small meshes take vectorised numpy paths instead of numba kernels (no numba start-up): the results must be the
same bits as the kernels', on every corpus primitive and on the cases that exercise each fallback (issue 13)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import corpus_params

from toonprep.geometry import adjacency as A
from toonprep.geometry import normals as N
from toonprep.geometry import weld as W
from toonprep.geometry.lazy_jit import SMALL
from toonprep.gltf import load


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def check_weld(words: np.ndarray) -> None:
    group, count, _ = W._hash_groups(words)
    fast_group, fast_count = W._sorted_groups(words)
    assert fast_count == count and same_bits(fast_group, group)


def check_normals(points: np.ndarray, tri: np.ndarray, group: np.ndarray, fallbacks: list[np.ndarray]) -> None:
    """Every weighting: accumulated sums, first faces and face normals, numpy path against the kernel (resolving
    has one path, numpy; the fallbacks it applies are exercised here too)."""
    points = W._as_points(points)
    tri = W._as_triangles(tri, points.shape[0])
    g = int(group.max()) + 1 if group.size else 0
    assert same_bits(N._face_normals_numpy(points, tri), N._face_normals(points, tri))
    for mode in range(len(N.WEIGHTINGS)):
        acc, first = N._accumulate(points, tri, group, g, mode)
        fast_acc, fast_first = N._accumulate_numpy(points, tri, group, g, mode)
        assert same_bits(fast_acc, acc), f"weighting {N.WEIGHTINGS[mode]}: sums differ"
        assert same_bits(fast_first, first)
        for fallback in fallbacks:
            out = N._resolve(points, tri, group, acc, first, fallback)
            assert out.dtype == np.float32 and np.isfinite(out).all()


def check_adjacency(tri: np.ndarray, ids: np.ndarray, face_normals: np.ndarray | None) -> None:
    """Every stage of triangle adjacency and edge grouping, numpy path against the kernel, with and without face
    normals, both winding rules and both border modes."""
    for normals in ([None, face_normals] if face_normals is not None else [None]):
        tri32, ids32, normals64 = A._checked_mesh(tri, ids, normals)
        corners, degenerate = A._corner_ids(tri32, ids32, normals64)
        fast_corners, fast_degenerate = A._corner_ids_numpy(tri32, ids32, normals64)
        assert same_bits(fast_corners, corners) and same_bits(fast_degenerate, degenerate)
        half_edges, starts = A._group_half_edges(corners, degenerate, ids32.shape[0])
        fast_half_edges, fast_starts = A._group_half_edges_numpy(corners, degenerate, ids32.shape[0])
        assert same_bits(fast_half_edges, half_edges) and same_bits(fast_starts, starts)
        for ignore_winding in (False, True):
            mate, *counts = A._pair_half_edges(corners, half_edges, starts, normals64, ignore_winding)
            fast_mate, *fast_counts = A._pair_half_edges_numpy(corners, half_edges, starts, normals64, ignore_winding)
            assert same_bits(fast_mate, mate) and fast_counts == list(counts)
            for repeat in (False, True):
                assert same_bits(A._adjacency_rows_numpy(tri32, mate, repeat), A._adjacency_rows(tri32, mate, repeat))


def fallbacks_of(normals: np.ndarray | None) -> list[np.ndarray]:
    found = [np.zeros((0, 3), np.float32)]
    if normals is not None:
        found += [normals.astype(np.float32), normals.astype(np.float64)]
    return found


@pytest.mark.parametrize("path", corpus_params())
def test_corpus_numpy_paths_match_the_kernels(path):
    doc = load(path)
    prims = [p for p in doc.primitives() if "POSITION" in p.attributes and p.vertex_count]
    if not prims:
        pytest.skip("no triangle primitive")
    for prim in prims:
        points = W._as_points(prim.positions)
        rows = np.ascontiguousarray(points) + np.float32(0.0)
        check_weld(rows.view(np.uint32))
        if prim.normals is not None:  # the wider rows of "same vertex" tests: position + normal
            wide = np.ascontiguousarray(np.concatenate([points, prim.normals], axis=1)) + np.float32(0.0)
            check_weld(wide.view(np.uint32))
        group, _ = W.weld_positions(points)
        for grouping in (group, np.arange(points.shape[0], dtype=np.int64)):
            check_normals(points, prim.triangles, grouping, fallbacks_of(prim.normals))
        check_adjacency(prim.triangles, group, N.face_normals(points, prim.triangles))


def test_degenerate_cancelling_and_isolated_vertices():
    """Zero-area and repeated-corner triangles, a welded double-sided sheet (the sums cancel: first face, else the
    fallback), vertices no triangle uses (+Z or the fallback), zero and NaN fallback rows, -0.0 coordinates."""
    sheet = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    points = np.concatenate([
        sheet, sheet,  # front and back of one sheet, welded by position
        [[2, 0, 0], [3, 0, 0], [4, 0, 0]],  # collinear: degenerate
        [[5, 0, 0], [6, 0, 0]],  # used twice in one triangle: degenerate
        [[-0.0, 7, 0], [0.0, 7, 0]],  # the same position once -0.0 is +0.0
        [[9, 9, 9]],  # no triangle
    ]).astype(np.float32)
    tri = np.array([[0, 1, 2], [3, 5, 4], [6, 7, 8], [9, 9, 10], [11, 12, 9], [1, 5, 11]], np.int32)
    rng = np.random.default_rng(0)
    fallback = rng.normal(size=(points.shape[0], 3))
    fallback[2] = 0.0
    fallback[6] = np.nan
    rows = np.ascontiguousarray(points) + np.float32(0.0)
    check_weld(rows.view(np.uint32))
    group, _ = W.weld_positions(points)
    assert group[11] == group[12]
    for grouping in (group, np.arange(points.shape[0], dtype=np.int64)):
        check_normals(points, tri, grouping, [np.zeros((0, 3), np.float32), fallback, fallback.astype(np.float32)])


@pytest.mark.parametrize("index_dtype", [np.int32, np.uint32, np.int64])
@pytest.mark.parametrize("point_dtype", [np.float32, np.float64])
def test_jittered_split_sphere(index_dtype, point_dtype):
    """A 20,480-triangle split sphere with jittered, partly duplicated positions, in every accepted dtype."""
    trimesh = pytest.importorskip("trimesh")
    sphere = trimesh.creation.icosphere(subdivisions=5)
    rng = np.random.default_rng(1)
    positions = (sphere.vertices + rng.normal(scale=0.003, size=sphere.vertices.shape)).astype(point_dtype)
    corners = sphere.faces.reshape(-1)
    points = positions[corners]
    tri = np.arange(corners.size, dtype=index_dtype).reshape(-1, 3)
    rows = np.ascontiguousarray(points) + point_dtype(0.0)
    check_weld(rows.view(np.uint32 if point_dtype == np.float32 else np.uint64))
    group, _ = W.weld_positions(points)
    check_normals(points, tri, group, [np.zeros((0, 3), np.float32), rng.normal(size=points.shape)])


def test_public_functions_agree_on_both_sides_of_the_threshold():
    """On a mesh above SMALL and on a patch below it, the public functions (whichever path this process's budget
    gives them) equal both the kernels and the numpy paths."""
    trimesh = pytest.importorskip("trimesh")
    sphere = trimesh.creation.icosphere(subdivisions=6)  # 81,920 triangles, 245,760 split vertices
    points = sphere.vertices.astype(np.float32)[sphere.faces.reshape(-1)]
    tri = np.arange(points.shape[0], dtype=np.uint32).reshape(-1, 3)
    none = np.zeros((0, 3), np.float32)
    for part in (tri.shape[0], 4096):  # the whole sphere (kernels), a patch of it (numpy)
        p, t = points[: 3 * part], tri[:part]
        assert (p.shape[0] >= SMALL) == (part == tri.shape[0])  # one size on each side
        group, count = W.weld_positions(p)
        words = (np.ascontiguousarray(p) + np.float32(0.0)).view(np.uint32)
        assert same_bits(W._sorted_groups(words)[0], group)
        assert same_bits(W._hash_groups(words)[0], group)
        result = N.outline_normals(p, t, group)
        for accumulate in (N._accumulate, N._accumulate_numpy):
            acc, first = accumulate(p, t, group, count, 0)
            assert same_bits(N._resolve(p, t, group, acc, first, none), result)


BUDGET = """
import numpy as np
from toonprep.geometry import lazy_jit, normals, weld
rng = np.random.default_rng(0)
points = rng.normal(size=(3000, 3)).astype(np.float32)
tri = np.arange(3000).reshape(-1, 3)
results, started = [], []
for _ in range(lazy_jit.SMALL // 3000 + 2):  # each call: 3000 rows of weld, 6000 of normals
    group, _ = weld.weld_positions(points)
    results.append(normals.outline_normals(points, tri, group).tobytes())
    started.append(lazy_jit._started)
assert len(set(results)) == 1, "the two paths gave different bits"
print(started.index(True), len(started))
"""


def test_numpy_budget_then_kernels():
    """Repeated small calls (one per morph target) take the numpy paths until SMALL work is spent, then the
    kernels; every call gives the same bits."""
    done = subprocess.run([sys.executable, "-c", BUDGET], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    first_kernel, calls = map(int, done.stdout.split())
    assert first_kernel == SMALL // 9000  # 9000 work per call: the call that would overrun the budget
    assert first_kernel < calls


def test_small_bake_never_starts_numba(tmp_path):
    """The whole command on a small asset neither imports numba nor scipy (the start-up the numpy paths avoid), nor
    do build-adjacency and the demo (model, bake, adjacency, inspect)."""
    from toonprep.demo import demo_document

    source = tmp_path / "robot.glb"
    demo_document().save(source)
    code = (
        "import sys\n"
        "from toonprep_cli.main import main\n"
        f"assert main(['bake-outline-normals', {str(source)!r}, '-o', {str(tmp_path / 'out.glb')!r}, '-q']) == 0\n"
        "assert main(['inspect', sys.argv[1]]) == 0\n"
        f"assert main(['build-adjacency', {str(source)!r}, '-o', {str(tmp_path / 'adjacency.glb')!r}, '-q']) == 0\n"
        "assert main(['demo', '--no-preview', '-q']) == 0\n"
        "heavy = [m for m in ('numba', 'scipy', 'llvmlite', 'trimesh') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
    )
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path / "cache")}
    env.pop("NUMBA_CACHE_DIR", None)
    run = subprocess.run([sys.executable, "-c", code, str(tmp_path / "out.glb")], env=env, cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert not (tmp_path / "cache").exists()


def test_adjacency_of_non_manifold_fans_windings_and_degenerates():
    """Fans of 3 to 5 triangles on one edge (some wound against the others, one with equal normals: ties), an edge
    two triangles run the same way, zero-area and repeated-corner triangles, an unused vertex, normals that
    overflow: the numpy paths give the kernels' arrays."""
    rng = np.random.default_rng(4)
    points = rng.normal(size=(40, 3))
    points[30] = points[31] = points[32]  # one position three times
    tri = [[0, 1, 2], [1, 0, 3], [0, 1, 4], [1, 0, 5], [0, 1, 2],  # a fan of 5 on edge 0-1, a repeated triangle
           [6, 7, 8], [6, 7, 9], [7, 6, 10],  # a fan of 3, two wound alike
           [11, 12, 13], [11, 12, 14],  # two triangles running one edge the same way
           [15, 16, 17], [16, 15, 18], [17, 16, 19],  # manifold
           [20, 20, 21], [30, 31, 22], [23, 24, 25], [26, 27, 28]]
    tri = np.array(tri, np.int64)
    ids, _ = W.weld_positions(points.astype(np.float32))
    normals = N.face_normals(points, tri).astype(np.float64)
    normals[15] = 0.0  # zero area
    normals[16] = [1e200, 1e200, 0.0]  # squares overflow: degenerate
    check_adjacency(tri, ids, normals)
    check_adjacency(tri[:0], ids, normals[:0])
