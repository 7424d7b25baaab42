"""OBJ, PLY, STL and OFF input through trimesh, turned into a :class:`~toonprep.gltf.document.Document`.

Each trimesh geometry becomes one glTF mesh with one triangle primitive (POSITION, NORMAL when the file had
normals, TEXCOORD_0 when it had UVs, with V flipped to glTF's top-left origin) and one node. Output is glTF.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ToonprepError
from .build import add_mesh, new_document


def import_mesh(path: Path):
    """Read ``path`` with trimesh (no processing: vertices stay as in the file) and build a document."""
    try:
        import trimesh

        loaded = trimesh.load(str(path), process=False, maintain_order=True)
    except ImportError:
        raise ToonprepError("reading OBJ/PLY/STL/OFF needs trimesh (pip install trimesh)") from None
    except Exception as err:  # trimesh raises many types for unreadable files
        raise ToonprepError(f"cannot read {path.name}: {err}") from None
    geometries = list(loaded.geometry.items()) if hasattr(loaded, "geometry") else [(path.stem, loaded)]
    geometries = [(name, g) for name, g in geometries if hasattr(g, "faces") and len(g.faces)]
    if not geometries:
        raise ToonprepError(f"{path.name} holds no triangle mesh")
    doc = new_document(f"from {path.suffix[1:].upper()}", path.parent)
    doc.source = path
    for name, geometry in geometries:
        vertices = np.asarray(geometry.vertices, dtype=np.float32)
        if not np.isfinite(vertices).all():
            raise ToonprepError(f"{path.name}: {name} has NaN or infinite positions")
        attributes = {"POSITION": vertices}
        if "vertex_normals" in getattr(geometry, "_cache", {}):  # only normals the file itself had
            attributes["NORMAL"] = np.asarray(geometry.vertex_normals, dtype=np.float32)
        uv = getattr(getattr(geometry, "visual", None), "uv", None)
        if uv is not None and len(uv) == len(vertices):
            uv = np.asarray(uv, dtype=np.float32).copy()
            uv[:, 1] = 1.0 - uv[:, 1]
            attributes["TEXCOORD_0"] = uv
        add_mesh(doc, str(name), attributes, np.asarray(geometry.faces))
    return doc
