"""bake-masks kernel speed: ambient occlusion with 64 rays on a 100,489-vertex torus (317 x 317 grid, R = 1,
r = 0.4: rays from the inner half hit the far side, unlike a convex sphere where every ray escapes at once), with
the default range (a quarter of the bounding diagonal) and unlimited; thickness (16 inward rays) and libigl's
principal curvatures on the same mesh; AO and thickness on a 99,846-vertex cube split at its edges (hard normals: the
vertices on its edges and corners start on a neighbouring face, so their rays are cast again and every hit along them
listed). Best of N, wall and CPU seconds (the development machine is shared: CPU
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


def split_cube(n: int = 129):
    """A unit cube, each face an n x n grid of its own vertices with the face normal (flat-shaded export)."""
    points, tris, normals = [], [], []
    i, j = np.meshgrid(np.linspace(0.0, 1.0, n), np.linspace(0.0, 1.0, n), indexing="ij")
    a = (np.arange(n - 1)[:, None] * n + np.arange(n - 1)[None, :]).reshape(-1)
    quad = np.concatenate([np.stack([a, a + n, a + n + 1], 1), np.stack([a, a + n + 1, a + 1], 1)])
    for axis in range(3):
        for side in (0.0, 1.0):
            face = np.insert(np.stack([i.reshape(-1), j.reshape(-1)], 1), axis, side, axis=1)
            normal = np.zeros(3)
            normal[axis] = 1.0 if side else -1.0
            tris.append(quad + sum(len(p) for p in points))
            points.append(face)
            normals.append(np.tile(normal, (len(face), 1)))
    points, tri, normals = np.concatenate(points), np.concatenate(tris), np.concatenate(normals)
    cross = np.cross(points[tri[:, 1]] - points[tri[:, 0]], points[tri[:, 2]] - points[tri[:, 0]])
    flip = np.einsum("ij,ij->i", cross, normals[tri[:, 0]]) < 0  # wind every triangle counter-clockwise from outside
    tri[flip] = tri[flip][:, [0, 2, 1]]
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
    cube = split_cube()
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
        ("split cube: AO 64 rays, diagonal/4",
         lambda: ambient_occlusion(*cube, rays=64, max_distance=math.sqrt(3) / 4)),
        ("split cube: thickness 16 rays", lambda: thickness(*cube, rays=16)),
    ]
    for name, function in cases:
        wall, cpu = best_of(repeats, function)
        print(f"  {name:42s} {wall:6.2f} s wall  {cpu:6.2f} s CPU")


if __name__ == "__main__":
    main()
