"""bake-masks kernel speed: ambient occlusion with 64 rays on a 100,489-vertex torus (317 x 317 grid, R = 1,
r = 0.4: rays from the inner half hit the far side, unlike a convex sphere where every ray escapes at once), with
the default range (a quarter of the bounding diagonal) and unlimited; thickness (16 inward rays) and libigl's
principal curvatures on the same mesh. Best of N, wall and CPU seconds (the development machine is shared: CPU
time says what the work costs), and the load average. Goal (issue 15): AO with 64 rays on 100k vertices <= 3 s.
Run: ``python benchmarks/bench_masks.py [repeats]``.
"""

from __future__ import annotations

import math
import os
import sys
import time

import numpy as np

from toonprep.geometry.curvature import principal_curvatures
from toonprep.geometry.occlusion import ambient_occlusion, thickness


def torus(n: int = 317, big: float = 1.0, small: float = 0.4):
    u, w = np.meshgrid(np.linspace(0, 2 * np.pi, n, endpoint=False), np.linspace(0, 2 * np.pi, n, endpoint=False))
    points = np.stack([(big + small * np.cos(w)) * np.cos(u), (big + small * np.cos(w)) * np.sin(u),
                       small * np.sin(w)], -1).reshape(-1, 3)
    normals = np.stack([np.cos(w) * np.cos(u), np.cos(w) * np.sin(u), np.sin(w)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n), np.arange(n))
    a, b, c, d = j * n + i, j * n + (i + 1) % n, ((j + 1) % n) * n + (i + 1) % n, ((j + 1) % n) * n + i
    tri = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return points, tri, normals


def best_of(repeats, function):
    best = (math.inf, 0.0)
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        function()
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        best = min(best, (wall, cpu))
    return best


def main() -> None:
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    points, tri, normals = torus()
    diagonal = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
    ambient_occlusion(points, tri[:10], normals, rays=1)  # compile the ray kernel, load open3d
    print(f"torus: {len(points):,} vertices, {len(tri):,} triangles; load average {os.getloadavg()[0]:.1f} "
          f"on {os.cpu_count()} cores; best of {repeats}")
    cases = [
        ("AO 64 rays, range diagonal/4 (default)",
         lambda: ambient_occlusion(points, tri, normals, rays=64, max_distance=diagonal / 4)),
        ("AO 64 rays, unlimited range", lambda: ambient_occlusion(points, tri, normals, rays=64)),
        ("thickness 16 rays", lambda: thickness(points, tri, normals, rays=16)),
        ("principal curvatures (libigl, 5 rings)", lambda: principal_curvatures(points, tri)),
    ]
    for name, function in cases:
        wall, cpu = best_of(repeats, function)
        print(f"  {name:42s} {wall:6.2f} s wall  {cpu:6.2f} s CPU")


if __name__ == "__main__":
    main()
