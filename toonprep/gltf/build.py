"""Building documents from arrays: new files (imports, the demo model, tests) without any template.

``add_mesh`` appends one mesh with one triangle primitive and a node that draws it (added to scene 0).
Attribute arrays are written as glTF expects them: POSITION/NORMAL float32 VEC3, TANGENT VEC4, TEXCOORD_n VEC2,
COLOR_n VEC3/VEC4; indices as uint16 when they fit, else uint32.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from .accessors import TARGET_ARRAY_BUFFER, TARGET_ELEMENT_ARRAY_BUFFER
from .document import Document


def new_document(generator: str = "", base_dir: Path | None = None) -> Document:
    """An empty glTF 2.0 document with one empty scene."""
    gltf: dict[str, Any] = {
        "asset": {"version": "2.0", "generator": f"toonprep {__version__}" + (f" ({generator})" if generator else "")},
        "scene": 0,
        "scenes": [{"nodes": []}],
    }
    return Document(gltf, [], base_dir or Path.cwd())


def add_material(doc: Document, name: str, base_color: tuple[float, float, float, float] = (1, 1, 1, 1)) -> int:
    """Append a metallic-roughness material with a base colour factor; returns its index."""
    materials = doc.json.setdefault("materials", [])
    materials.append(
        {"name": name, "pbrMetallicRoughness": {"baseColorFactor": list(base_color), "metallicFactor": 0.0}}
    )
    return len(materials) - 1


def add_mesh(
    doc: Document,
    name: str,
    attributes: dict[str, np.ndarray],
    triangles: np.ndarray,
    *,
    material: int | None = None,
    translation: tuple[float, float, float] | None = None,
) -> int:
    """Append mesh ``name`` (one triangle primitive) and a node drawing it; returns the mesh index."""
    written = {
        key: doc.add_accessor(
            np.asarray(values, dtype=np.float32), target=TARGET_ARRAY_BUFFER, bounds=key == "POSITION"
        )
        for key, values in attributes.items()
    }
    flat = np.asarray(triangles).reshape(-1)
    index_type = np.uint16 if flat.size == 0 or flat.max() < 65535 else np.uint32
    primitive: dict[str, Any] = {
        "attributes": written,
        "indices": doc.add_accessor(flat.astype(index_type), target=TARGET_ELEMENT_ARRAY_BUFFER),
    }
    if material is not None:
        primitive["material"] = material
    meshes = doc.json.setdefault("meshes", [])
    meshes.append({"name": name, "primitives": [primitive]})
    node: dict[str, Any] = {"name": name, "mesh": len(meshes) - 1}
    if translation is not None:
        node["translation"] = [float(v) for v in translation]
    nodes = doc.json.setdefault("nodes", [])
    nodes.append(node)
    doc.json["scenes"][0]["nodes"].append(len(nodes) - 1)
    return len(meshes) - 1
