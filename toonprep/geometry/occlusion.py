"""Per-vertex ray-cast terms: ambient occlusion and local thickness (open3d's Embree ``RaycastingScene``).

``ambient_occlusion(positions, triangles, normals, rays=64, max_distance=inf, seed=0) -> (n,) float64 in [0, 1]``
    The cosine-weighted fraction of the hemisphere around each vertex normal that the mesh blocks within
    ``max_distance``: 0 open, 1 fully enclosed. Directions are ``rays`` stratified samples of the unit disk lifted
    to the hemisphere (Malley's method: a uniform point ``(x, y)`` of the disk gives ``(x, y, sqrt(1 - x^2 - y^2))``,
    cosine-distributed), the same pattern for every vertex turned about its normal by an angle drawn from a
    ``seed``-ed generator, so the result is deterministic. Rays start ``1e-5 * bounding diagonal`` off the surface
    along the normal, so a vertex does not hit its own faces. A vertex with a zero normal gets 0.

``thickness(positions, triangles, normals, rays=16, cone_degrees=30, seed=0) -> (n,) float64``
    The local thickness of the shape behind each vertex (the shape-diameter function of Shapira et al. 2008): the
    median distance to the first hit of ``rays`` rays cast inward, in a cone of half-angle ``cone_degrees`` about
    ``-normal``. Rays that hit nothing are left out; a vertex none of whose rays hit gets ``inf``. Model units.

Both need open3d (the ``open3d`` extra and Debian's ``libusb-1.0-0``); a missing one is a ``ToonprepError``.
Rays are cast in chunks of about 4M, so memory stays around 100 MB whatever the mesh size.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from toonprep.errors import require
from toonprep.geometry.lazy_jit import njit
from toonprep.geometry.proxies import as_vectors
from toonprep.geometry.tangents import basis_tangents
from toonprep.geometry.transfer import _open3d
from toonprep.geometry.weld import _as_triangles

_CHUNK_RAYS = 1 << 22
_OFFSET = 1e-5  # ray start above the surface, as a fraction of the bounding-box diagonal


def ambient_occlusion(
    positions: np.ndarray, triangles: np.ndarray, normals: np.ndarray, rays: int = 64,
    max_distance: float = math.inf, seed: int = 0,
) -> np.ndarray:
    """Cosine-weighted occluded fraction of each vertex's hemisphere (see the module docstring)."""
    points, tri, unit = _inputs(positions, triangles, normals)
    require(int(rays) >= 1, f"the number of rays must be >= 1, got {rays}")
    require(float(max_distance) > 0.0, f"the maximum distance must be > 0, got {max_distance}")
    pattern = _disk_pattern(int(rays))
    lifted = np.column_stack([pattern, np.sqrt(np.maximum(0.0, 1.0 - (pattern ** 2).sum(axis=1)))])
    blocked = _cast(points, tri, unit, lifted, seed, occlusion=True, limit=float(max_distance))
    live = np.einsum("ij,ij->i", unit, unit) > 0.0
    return np.where(live, blocked.mean(axis=1), 0.0)


def thickness(
    positions: np.ndarray, triangles: np.ndarray, normals: np.ndarray, rays: int = 16, cone_degrees: float = 30.0,
    seed: int = 0,
) -> np.ndarray:
    """Median inward hit distance of each vertex (see the module docstring)."""
    points, tri, unit = _inputs(positions, triangles, normals)
    require(int(rays) >= 1, f"the number of rays must be >= 1, got {rays}")
    require(0.0 <= float(cone_degrees) < 90.0, f"the cone half-angle must lie in [0, 90) degrees, got {cone_degrees}")
    pattern = _disk_pattern(int(rays)) * math.sin(math.radians(float(cone_degrees)))  # uniform over the cone's disk
    lifted = np.column_stack([pattern, -np.sqrt(1.0 - (pattern ** 2).sum(axis=1))])  # about -normal
    distance = _cast(points, tri, unit, lifted, seed, occlusion=False, limit=math.inf, outward=-1.0)
    distance = np.where(np.isfinite(distance), distance, np.nan)
    hit_any = np.isfinite(distance).any(axis=1)
    out = np.full(len(points), np.inf)
    if hit_any.any():
        out[hit_any] = np.nanmedian(distance[hit_any], axis=1)
    return out


def _inputs(positions, triangles, normals):
    points = as_vectors("positions", positions).astype(np.float64)
    unit = as_vectors("normals", normals).astype(np.float64)
    require(unit.shape == points.shape, "positions and normals must have the same shape")
    tri = _as_triangles(triangles, len(points))
    length = np.linalg.norm(unit, axis=1, keepdims=True)
    unit = np.divide(unit, length, out=np.zeros_like(unit), where=length > 0.0)
    return points, tri, unit


def _disk_pattern(count: int) -> np.ndarray:
    """``count`` points spread evenly over the unit disk (a Fibonacci spiral: equal area per point)."""
    k = np.arange(count) + 0.5
    radius = np.sqrt(k / count)
    angle = k * math.pi * (3.0 - math.sqrt(5.0))
    return np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])


def _cast(points, tri, unit, lifted, seed, *, occlusion, limit, outward=1.0):
    """Cast the frame-local directions ``lifted`` (m, 3) from every vertex; (n, m) bool blocked (``occlusion``) or
    float hit distances (inf: no hit)."""
    o3d = _open3d()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(points.astype(np.float32)), o3d.core.Tensor(tri.astype(np.uint32)))
    n, m = len(points), len(lifted)
    out = np.zeros((n, m), bool) if occlusion else np.full((n, m), np.inf, np.float32)
    if n == 0 or len(tri) == 0:
        return out
    diagonal = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0))) or 1.0
    start = points + unit * (outward * _OFFSET * diagonal)
    tangent = basis_tangents(np.where(np.abs(unit).sum(axis=1, keepdims=True) > 0, unit, [0.0, 0.0, 1.0]))[:, :3]
    bitangent = np.cross(unit, tangent)
    turn = np.random.default_rng(seed).uniform(0.0, 2.0 * math.pi, n)
    step = max(1, _CHUNK_RAYS // m)
    buffer = np.empty((min(n, step) * m, 6), np.float32)
    frames = np.stack([tangent, bitangent, unit], axis=1)  # (n, 3, 3): rows T, B, N
    pattern = np.ascontiguousarray(lifted, dtype=np.float64)
    for lo in range(0, n, step):
        hi = min(n, lo + step)
        rays = buffer[: (hi - lo) * m]
        _fill_rays(start[lo:hi], frames[lo:hi], turn[lo:hi], pattern, rays)
        tensor = o3d.core.Tensor.from_numpy(rays)
        if occlusion:
            out[lo:hi] = scene.test_occlusions(tensor, tfar=limit).numpy().reshape(hi - lo, m)
        else:
            out[lo:hi] = scene.cast_rays(tensor)["t_hit"].numpy().reshape(hi - lo, m)
    return out


@njit(cache=True, parallel=True)
def _fill_rays(start, frames, turn, pattern, rays):  # pragma: no cover - compiled
    """rays[i * m + k] = (start_i, the pattern's direction k turned by turn_i about N, in frame i)."""
    m = pattern.shape[0]
    for i in prange(start.shape[0]):
        c, s = math.cos(turn[i]), math.sin(turn[i])
        for k in range(m):
            x = c * pattern[k, 0] - s * pattern[k, 1]
            y = s * pattern[k, 0] + c * pattern[k, 1]
            z = pattern[k, 2]
            row = i * m + k
            for a in range(3):
                rays[row, a] = start[i, a]
                rays[row, 3 + a] = x * frames[i, 0, a] + y * frames[i, 1, a] + z * frames[i, 2, a]
