"""Small meshes and documents the tests build themselves (no files needed)."""

from __future__ import annotations

import numpy as np

from toonprep.geometry.shapes import split_box
from toonprep.gltf.build import add_material, add_mesh, new_document


def split_cube(size: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Axis-aligned cube centred at 0, 24 vertices (4 per face), flat normals: (positions, normals, triangles)."""
    positions, normals, _, triangles = split_box((size, size, size))
    return positions.astype(np.float32), normals.astype(np.float32), triangles


def cube_document():
    """A one-cube document with split normals and a material."""
    positions, normals, triangles = split_cube()
    doc = new_document("test cube")
    material = add_material(doc, "Red", (0.8, 0.1, 0.1, 1.0))
    add_mesh(doc, "Cube", {"POSITION": positions, "NORMAL": normals}, triangles, material=material)
    return doc
