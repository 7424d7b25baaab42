"""Small meshes and documents the tests build themselves (no files needed)."""

from __future__ import annotations

import numpy as np

from toonprep.gltf.build import add_material, add_mesh, new_document


def split_cube(size: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Axis-aligned cube centred at 0, 24 vertices (4 per face), flat normals: (positions, normals, triangles)."""
    h = size / 2
    positions, normals, triangles = [], [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sign
            u = np.zeros(3)
            u[(axis + 1) % 3] = 1
            v = np.cross(n, u)
            base = len(positions)
            for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                positions.append(n * h + (u * du + v * dv) * h)
                normals.append(n)
            triangles += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    return np.array(positions, np.float32), np.array(normals, np.float32), np.array(triangles, np.int64)


def cube_document():
    """A one-cube document with split normals and a material."""
    positions, normals, triangles = split_cube()
    doc = new_document("test cube")
    material = add_material(doc, "Red", (0.8, 0.1, 0.1, 1.0))
    add_mesh(doc, "Cube", {"POSITION": positions, "NORMAL": normals}, triangles, material=material)
    return doc
