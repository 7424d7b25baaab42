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
    body_p, body_n, body_uv, body_t = split_box((0.6, 0.8, 0.4))
    add_mesh(
        doc,
        "Body",
        {"POSITION": body_p, "NORMAL": body_n, "TEXCOORD_0": body_uv},
        body_t,
        material=add_material(doc, "Coat", (0.85, 0.32, 0.25, 1.0)),
        translation=(0, 0.6, 0),
    )
    head_p, head_n, head_uv, head_t = uv_sphere(0.28)
    add_mesh(
        doc,
        "Head",
        {"POSITION": head_p, "NORMAL": head_n, "TEXCOORD_0": head_uv},
        head_t,
        material=add_material(doc, "Skin", (0.96, 0.80, 0.66, 1.0)),
        translation=(0, 1.25, 0),
    )
    hat_p, hat_n, hat_uv, hat_t = split_flat(*closed_cylinder(0.2, 0.18))
    add_mesh(
        doc,
        "Hat",
        {"POSITION": hat_p, "NORMAL": hat_n, "TEXCOORD_0": hat_uv},
        hat_t,
        material=add_material(doc, "Hat", (0.2, 0.22, 0.35, 1.0)),
        translation=(0, 1.45, 0),
    )
    return doc
