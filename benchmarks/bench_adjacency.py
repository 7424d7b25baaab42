"""Print best-of-5 timings of triangle_adjacency (indexed and fully split) and feature_edges.

Run: ``python benchmarks/bench_adjacency.py``. The mesh is ``icosphere(8)`` (1,310,720 triangles). The weld that
gives the split mesh its vertex ids is timed on its own line, apart from the adjacency step. Reference on this
machine (2 cores): meshoptimizer's C++ ``generateAdjacencyIndexBuffer`` 0.38 s indexed / 0.59 s split (it welds
inside). The numba kernels are compiled (or loaded from cache) by a warm-up call before timing.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from meshes import icosphere  # noqa: E402

from toonprep.geometry.adjacency import triangle_adjacency  # noqa: E402
from toonprep.geometry.edges import feature_edges  # noqa: E402

REPEATS = 5


def best_of(function, repeats: int = REPEATS) -> tuple[float, object]:
    """Best wall-clock seconds of ``repeats`` calls, and the last result."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        result = function()
        best = min(best, time.perf_counter() - start)
    return best, result


def weld(positions: np.ndarray) -> tuple[np.ndarray, str]:
    """Position ids from toonprep's weld kernel, or np.unique when that module is not there."""
    try:
        from toonprep.geometry.weld import weld_positions
    except ImportError:
        _, ids = np.unique(positions, axis=0, return_inverse=True)
        return ids.reshape(-1), "np.unique"
    return weld_positions(positions)[0], "weld_positions"


def face_normals(positions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Un-normalised face normals (cross products), enough for both kernels."""
    corners = positions[triangles].astype(np.float64)
    return np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])


def main() -> None:
    tiny = np.array([[0, 1, 2]])
    triangle_adjacency(tiny, np.arange(3), face_normals=np.ones((1, 3)))
    feature_edges(tiny, np.arange(3), np.ones((1, 3)))

    positions, triangles = icosphere(8)
    normals = face_normals(positions, triangles)
    split_positions, split_triangles = icosphere(8, split=True)
    seconds, (split_ids, how) = best_of(lambda: weld(split_positions))
    print(f"icosphere(8): {len(triangles):,} triangles; best of {REPEATS}; shared 2-core machine")
    print(f"  weld, split mesh ({len(split_positions):,} vertices, {how}): {seconds:.3f} s (not in the lines below)")
    meshes = {
        f"indexed ({len(positions):,} vertices)": (triangles, np.arange(len(positions)), 0.35),
        f"split ({len(split_positions):,} vertices)": (split_triangles, split_ids, 0.50),
    }
    for name, (tri, ids, goal) in meshes.items():
        seconds, (_, report) = best_of(lambda: triangle_adjacency(tri, ids))  # noqa: B023
        print(f"  adjacency {name}: {seconds:.3f} s (goal {goal:.2f} s)  {report}")
        seconds, _ = best_of(lambda: triangle_adjacency(tri, ids, face_normals=normals))  # noqa: B023
        print(f"  adjacency {name}, with face normals: {seconds:.3f} s")
        for angle in (60.0, 1.0):
            seconds, edges = best_of(lambda: feature_edges(tri, ids, normals, crease_angle=angle))  # noqa: B023
            print(f"  feature edges {name}, crease {angle:g} deg: {seconds:.3f} s  {edges.counts()}")


if __name__ == "__main__":
    main()
