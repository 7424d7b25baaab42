"""Benchmark meshes: the 1,310,720-triangle jittered icosphere used for every speed goal.

``icosphere(8)`` has 655,362 vertices (indexed); ``split=True`` gives every triangle its own three vertices
(3,932,160 vertices), as exporters do for hard-edged or UV-seamed meshes.
"""

from __future__ import annotations

import numpy as np


def icosphere(subdivisions: int = 8, split: bool = False, jitter: float = 0.002, seed: int = 0):
    """Return ``(positions (n,3) float32, triangles (m,3) uint32)`` of a unit icosphere with jittered vertices."""
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    rng = np.random.default_rng(seed)
    positions = np.asarray(sphere.vertices, dtype=np.float64)
    positions += rng.normal(scale=jitter, size=positions.shape)
    triangles = np.asarray(sphere.faces, dtype=np.uint32)
    positions = positions.astype(np.float32)
    if split:
        positions = positions[triangles.reshape(-1)]
        triangles = np.arange(positions.shape[0], dtype=np.uint32).reshape(-1, 3)
    return positions, triangles
