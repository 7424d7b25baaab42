"""Pure geometry for the paint window: screen rays, ray-mesh picking and arc-length dab spacing (numpy only).

* :func:`screen_ray` turns a window pixel into a world ray through a :class:`toonprep.preview.camera.Camera`.
* :class:`Picker` intersects rays with a fixed triangle mesh (Moeller-Trumbore over every triangle at once, the
  triangle edges precomputed): the nearest hit in front of the eye, either facing.
* :func:`spaced_points` places dabs along a drag at even steps of surface length, so a fast stroke leaves no gap.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from toonprep.preview.camera import Camera


def screen_ray(camera: Camera, x: float, y: float, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(origin, unit direction) in world space of the ray through pixel (x, y) of an image of ``size`` (width,
    height) seen by ``camera``; (x, y) in pixels from the bottom-left corner, pixel centres at +0.5."""
    width, height = size
    inverse = np.linalg.inv(camera.projection_matrix(width / height) @ camera.view_matrix())
    ndc = np.array([2.0 * (x + 0.5) / width - 1.0, 2.0 * (y + 0.5) / height - 1.0])
    near = inverse @ np.array([ndc[0], ndc[1], -1.0, 1.0])
    far = inverse @ np.array([ndc[0], ndc[1], 1.0, 1.0])
    near, far = near[:3] / near[3], far[:3] / far[3]
    direction = far - near
    return near, direction / np.linalg.norm(direction)


class Picker:
    """Ray picking on a triangle mesh: ``positions`` (n, 3) world, ``triangles`` (m, 3) indices (fixed)."""

    def __init__(self, positions: np.ndarray, triangles: np.ndarray):
        corners = np.asarray(positions, dtype=np.float64)[np.asarray(triangles)]
        self._origin = np.ascontiguousarray(corners[:, 0])
        self._edge1 = np.ascontiguousarray(corners[:, 1] - corners[:, 0])
        self._edge2 = np.ascontiguousarray(corners[:, 2] - corners[:, 0])

    def pick(self, origin: np.ndarray, direction: np.ndarray) -> tuple[np.ndarray, int] | None:
        """(world point, triangle index) of the nearest hit of the ray at distance > 0, or None."""
        p = np.cross(direction, self._edge2)
        det = np.einsum("ij,ij->i", self._edge1, p)
        ok = np.abs(det) > 1e-300
        inv = np.divide(1.0, det, out=np.zeros_like(det), where=ok)
        t_vec = origin - self._origin
        u = np.einsum("ij,ij->i", t_vec, p) * inv
        ok &= (u >= 0.0) & (u <= 1.0)
        candidates = np.flatnonzero(ok)
        if candidates.size == 0:
            return None
        q = np.cross(t_vec[candidates], self._edge1[candidates])
        v = (q @ direction) * inv[candidates]
        t = np.einsum("ij,ij->i", q, self._edge2[candidates]) * inv[candidates]
        hit = (v >= 0.0) & (u[candidates] + v <= 1.0) & (t > 0.0)
        if not hit.any():
            return None
        best = np.flatnonzero(hit)[np.argmin(t[hit])]
        return origin + t[best] * direction, int(candidates[best])


def spaced_points(start: np.ndarray, end: np.ndarray, step: float,
                  surface: Callable[[float], np.ndarray | None]) -> list[np.ndarray]:
    """Dab points from ``start`` (the last dab, excluded) toward ``end`` (the point under the pointer now), each one
    ``step`` of surface length after the one before.

    ``surface(f)`` gives the surface point at fraction ``f`` in [0, 1] of the pointer's path since ``start`` (the
    window picks under the pointer position interpolated on screen) or None off the surface. The path is measured
    as a polyline through surface points at even fractions, as many pieces as ``step`` fits in the straight
    distance (about one pick per dab), and the dabs are placed where the accumulated length reaches multiples of
    ``step``; what is left over (< step) waits for the next movement (the caller keeps the last dab as ``start``).
    """
    if not np.linalg.norm(end - start) > 0.0:
        return []
    fractions, points = [0.0], [np.asarray(start, dtype=np.float64)]
    pieces = max(1, int(np.ceil(np.linalg.norm(end - start) / step)))
    for f in np.linspace(0.0, 1.0, pieces + 1)[1:]:
        point = end if f == 1.0 else surface(float(f))
        if point is not None:
            fractions.append(float(f))
            points.append(np.asarray(point, dtype=np.float64))
    path = np.array(points)
    lengths = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    targets = np.arange(step, lengths[-1] + 1e-12 * step, step)
    out = []
    for target in targets:
        k = int(np.searchsorted(lengths, target))
        k = min(max(k, 1), len(lengths) - 1)
        piece = lengths[k] - lengths[k - 1]
        a = (target - lengths[k - 1]) / piece if piece > 0 else 1.0
        out.append(path[k - 1] + a * (path[k] - path[k - 1]))
    return out
