"""The built-in example: a small hard-edged toon robot that needs every toonprep step, made without any file.

Parts (one mesh each, so scope/material behaviour shows): a bevel-less box body (24 vertices, split normals, the
classic inverted-hull tear), a smooth UV-sphere head with a UV seam, and a flat-shaded cylinder hat; every part has
TEXCOORD_0, so tangent-space bakes work. Units: metres, Y up, about 1.6 m tall.
"""

from __future__ import annotations

from .geometry.shapes import closed_cylinder, split_box, split_flat, uv_sphere
from .gltf import Document
from .gltf.build import add_material, add_mesh, new_document

#: The demo's main job, as a pipeline file would say it (see toonprep.pipeline).
DEMO_PIPELINE = {"step": [{"name": "bake-outline-normals"}, {"name": "build-adjacency"}]}


def demo_document() -> Document:
    """The toon robot as a new document (see module docstring)."""
    doc = new_document("demo robot")
    parts = [  # mesh, material, base colour, (positions, normals, uvs, triangles), node translation
        ("Body", "Coat", (0.85, 0.32, 0.25, 1.0), split_box((0.6, 0.8, 0.4)), (0, 0.6, 0)),
        ("Head", "Skin", (0.96, 0.80, 0.66, 1.0), uv_sphere(0.28), (0, 1.25, 0)),
        ("Hat", "Hat", (0.2, 0.22, 0.35, 1.0), split_flat(*closed_cylinder(0.2, 0.18)), (0, 1.45, 0)),
    ]
    for name, material, color, (positions, normals, uvs, triangles), translation in parts:
        attributes = {"POSITION": positions, "NORMAL": normals, "TEXCOORD_0": uvs}
        add_mesh(doc, name, attributes, triangles, material=add_material(doc, material, color), translation=translation)
    return doc
