"""Simple meshes built from parameters, with the vertex layouts exporters write (split normals, UV seams).

Used by the demo model and by tests as input data. All return float64 arrays and int64 triangles with
counter-clockwise front faces (glTF's winding).
"""

from __future__ import annotations

import numpy as np


def split_flat(positions: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, ...]:
    """Every triangle with its own three vertices and its face normal (hard edges everywhere), as a flat-shaded
    export: positions, normals, uvs (planar projection on X/Z scaled to [0, 1]), triangles."""
    corners = positions[triangles.reshape(-1)]
    a, b, c = corners[0::3], corners[1::3], corners[2::3]
    normals = np.cross(b - a, c - a)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    planar = corners[:, [0, 2]]
    uvs = (planar - planar.min(axis=0)) / np.ptp(planar, axis=0).max()
    return corners, np.repeat(normals, 3, axis=0), uvs, np.arange(len(corners)).reshape(-1, 3)


def split_box(size: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> tuple[np.ndarray, ...]:
    """Box centred at 0 with 4 vertices per face (24): positions, flat normals, uvs, triangles (12, CCW outside).

    Face k (axis k // 2, sign -/+) spans u along axis (k // 2 + 1) % 3 and v = n × u; each face is UV-mapped to the
    unit square (v down, glTF's convention), so its tangent is u.
    """
    half = np.asarray(size) / 2
    positions, normals, uvs, triangles = [], [], [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sign
            u = np.zeros(3)
            u[(axis + 1) % 3] = 1.0
            v = np.cross(n, u)
            base = len(positions)
            for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                positions.append((n + u * du + v * dv) * half)
                normals.append(n)
                uvs.append(((du + 1) / 2, (1 - dv) / 2))
            triangles += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    return np.array(positions), np.array(normals), np.array(uvs), np.array(triangles)


def uv_sphere(radius: float, rings: int = 24, segments: int = 32) -> tuple[np.ndarray, ...]:
    """UV sphere with a seam column (segments + 1 vertices per ring): positions, normals, uvs, triangles."""
    theta = np.linspace(0, np.pi, rings + 1)[:, None]
    phi = np.linspace(0, 2 * np.pi, segments + 1)[None, :]
    grid = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta) * np.ones_like(phi), np.sin(theta) * np.cos(phi)], -1)
    grid[:, -1] = grid[:, 0]  # the seam column repeats the first one exactly (sin 2π is not 0 in floating point)
    grid[0], grid[-1] = (0.0, 1.0, 0.0), (0.0, -1.0, 0.0)  # exact poles (sin π is not 0 either)
    normals = grid.reshape(-1, 3)
    uvs = np.stack(np.broadcast_arrays(phi / (2 * np.pi), theta / np.pi), axis=-1).reshape(-1, 2)
    r, s = np.meshgrid(np.arange(rings), np.arange(segments), indexing="ij")
    a = r * (segments + 1) + s
    b, c, d = a + segments + 1, a + segments + 2, a + 1
    triangles = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    area = np.linalg.norm(
        np.cross(
            normals[triangles[:, 1]] - normals[triangles[:, 0]], normals[triangles[:, 2]] - normals[triangles[:, 0]]
        ),
        axis=1,
    )
    return normals * radius, normals, uvs, triangles[area > 1e-12]


def closed_cylinder(radius: float, height: float, segments: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """Indexed cylinder standing on y = 0 with centre-fan caps: positions (2·segments + 2, 3), triangles."""
    angle = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    ring = np.stack([np.cos(angle) * radius, np.zeros(segments), np.sin(angle) * radius], axis=1)
    positions = np.concatenate([ring, ring + [0, height, 0], [[0, 0, 0], [0, height, 0]]])
    i = np.arange(segments)
    j = (i + 1) % segments
    bottom, top = 2 * segments, 2 * segments + 1
    triangles = np.concatenate(
        [
            np.stack([i, i + segments, j + segments], 1),
            np.stack([i, j + segments, j], 1),
            np.stack([np.full(segments, bottom), i, j], 1),
            np.stack([np.full(segments, top), j + segments, i + segments], 1),
        ]
    )
    return positions, triangles
