"""Normal transfer speed: a 327,680-face target (icosphere(7), 163,842 vertices) from a 20,480-face proxy
(icosphere(5), radius 1.02), best of N. Prints build / query / total for each method, and libigl's
point_mesh_squared_distance + barycentric interpolation for comparison (DESIGN.md: Blender 4.5's Data Transfer
1.74 s, libigl 0.25-0.43 s). Run: ``python benchmarks/bench_transfer.py [repeats]``.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from meshes import icosphere  # noqa: E402

from toonprep.geometry.normals import vertex_normals  # noqa: E402
from toonprep.geometry.proxies import Ellipsoid  # noqa: E402
from toonprep.geometry.transfer import MeshProxy, nearest_interpolated, transfer  # noqa: E402


def best_of(repeats, function):
    """(best wall seconds, CPU seconds of that run, result)."""
    best = (float("inf"), 0.0, None)
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        result = function()
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        if wall < best[0]:
            best = (wall, cpu, result)
    return best


def report(label, timing):
    print(f"  {label:<44} {timing[0] * 1000:8.1f} ms wall {timing[1] * 1000:8.1f} ms CPU")


def main() -> None:
    import numba

    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    target, target_triangles = icosphere(7, jitter=0.0)
    proxy_positions, proxy_triangles = icosphere(5, jitter=0.0)
    proxy_positions = proxy_positions * np.float32(1.02)
    proxy_normals = vertex_normals(proxy_positions, proxy_triangles)
    target_normals = vertex_normals(target, target_triangles)
    print(f"target {len(target_triangles):,} faces / {len(target):,} vertices; proxy {len(proxy_triangles):,} faces; "
          f"numba threads {numba.get_num_threads()}, os.cpu_count() {os.cpu_count()}; best of {repeats} "
          f"(shared machine: other jobs may be running)")

    # Warm up the numba kernels (compiled once, then cached on disk).
    nearest_interpolated(target[:10], proxy_positions, proxy_triangles, proxy_normals)

    print("nearest (interpolated)")
    build = best_of(repeats, lambda: MeshProxy.build(proxy_positions, proxy_triangles, proxy_normals))
    proxy = build[2]
    report("build (validate + BVH)", build)
    report("query (closest point + interpolation)", best_of(repeats, lambda: proxy.closest_point_normals(target)))
    total = best_of(repeats, lambda: nearest_interpolated(target, proxy_positions, proxy_triangles, proxy_normals))
    report("nearest_interpolated total (build + query)", total)
    angle = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", total[2][0], target / np.linalg.norm(
        target, axis=1, keepdims=True)), -1.0, 1.0)))
    print(f"  max angle to the analytic sphere normal: {angle.max():.3f} deg")

    print("nearest vertex")
    report("query (cKDTree build on first use + query)", best_of(repeats, lambda: transfer(
        MeshProxy.build(proxy_positions, proxy_triangles, proxy_normals), "nearest-vertex", target,
        target_normals)))

    try:
        import open3d  # noqa: F401
    except ImportError:
        print("projected: open3d not installed, skipped")
    else:
        print("projected (open3d Embree, both directions)")
        proxy.ray_normals(target[:1], target_normals[:1])  # builds the scene
        report("query (scene built)", best_of(repeats, lambda: proxy.ray_normals(target, target_normals)))
        report("transfer total (build + scene + rays)", best_of(repeats, lambda: transfer(
            MeshProxy.build(proxy_positions, proxy_triangles, proxy_normals), "projected", target,
            target_normals)))

    print("analytic ellipsoid (closest point, Newton on the Lagrange parameter)")
    ellipsoid = Ellipsoid([0.0, 0.0, 0.0], [1.1, 0.9, 0.7])
    report("closest_point_normals", best_of(repeats, lambda: ellipsoid.closest_point_normals(target)))

    try:
        import igl
    except ImportError:
        return
    print("libigl reference (point_mesh_squared_distance + barycentric interpolation)")
    v64, f64 = proxy_positions.astype(np.float64), proxy_triangles.astype(np.int64)
    n64, t64 = proxy_normals.astype(np.float64), target.astype(np.float64)

    def libigl():
        _, face, closest = igl.point_mesh_squared_distance(t64, v64, f64)
        corners = f64[face]
        weights = igl.barycentric_coordinates(closest, v64[corners[:, 0]], v64[corners[:, 1]], v64[corners[:, 2]])
        normals = np.einsum("ij,ijk->ik", weights, n64[corners])
        return normals / np.linalg.norm(normals, axis=1, keepdims=True)

    report("libigl total", best_of(repeats, libigl))


if __name__ == "__main__":
    main()
