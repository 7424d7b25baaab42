"""The built-in example: a small hard-edged toon robot that needs every toonprep step, made without any file.

Parts (one mesh each, so scope/material behaviour shows): a bevel-less box body (24 vertices, split normals, the
classic inverted-hull tear), a smooth UV-sphere head with a UV seam, and a flat-shaded cylinder hat; every part has
TEXCOORD_0, so tangent-space bakes work. Units: metres, Y up, about 1.6 m tall.
"""

from __future__ import annotations

import numpy as np

from .gltf import Document
from .gltf.build import add_material, add_mesh, new_document


def _flat(positions: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, ...]:
    """Split every triangle into its own three vertices with the face normal (hard edges everywhere); UVs are the
    planar projection on X/Z scaled to [0, 1]."""
    corners = positions[triangles.reshape(-1)]
    a, b, c = corners[0::3], corners[1::3], corners[2::3]
    normals = np.cross(b - a, c - a)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    planar = corners[:, [0, 2]]
    uvs = (planar - planar.min(axis=0)) / np.ptp(planar, axis=0).max()
    return corners, np.repeat(normals, 3, axis=0), uvs, np.arange(len(corners)).reshape(-1, 3)


def _box(size: tuple[float, float, float]) -> tuple[np.ndarray, ...]:
    """Box with 4 vertices per face (24), flat normals, each face UV-mapped to the unit square, centred at 0."""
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


def _uv_sphere(radius: float, rings: int = 24, segments: int = 32) -> tuple[np.ndarray, ...]:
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


def _cylinder(radius: float, height: float, segments: int = 20) -> tuple[np.ndarray, np.ndarray]:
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


#: The demo's main job, as a pipeline file would say it (see toonprep.pipeline).
DEMO_PIPELINE = {"step": [{"name": "bake-outline-normals"}, {"name": "build-adjacency"}]}


def demo_document() -> Document:
    """The toon robot as a new document (see module docstring)."""
    doc = new_document("demo robot")
    body_p, body_n, body_uv, body_t = _box((0.6, 0.8, 0.4))
    add_mesh(
        doc,
        "Body",
        {"POSITION": body_p, "NORMAL": body_n, "TEXCOORD_0": body_uv},
        body_t,
        material=add_material(doc, "Coat", (0.85, 0.32, 0.25, 1.0)),
        translation=(0, 0.6, 0),
    )
    head_p, head_n, head_uv, head_t = _uv_sphere(0.28)
    add_mesh(
        doc,
        "Head",
        {"POSITION": head_p, "NORMAL": head_n, "TEXCOORD_0": head_uv},
        head_t,
        material=add_material(doc, "Skin", (0.96, 0.80, 0.66, 1.0)),
        translation=(0, 1.25, 0),
    )
    hat_p, hat_n, hat_uv, hat_t = _flat(*_cylinder(0.2, 0.18))
    add_mesh(
        doc,
        "Hat",
        {"POSITION": hat_p, "NORMAL": hat_n, "TEXCOORD_0": hat_uv},
        hat_t,
        material=add_material(doc, "Hat", (0.2, 0.22, 0.35, 1.0)),
        translation=(0, 1.45, 0),
    )
    return doc
