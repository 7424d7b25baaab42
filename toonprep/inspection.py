"""What a glTF file holds, as a plain dict: the data behind ``toonprep inspect``.

Split vertices (per primitive): a vertex is *split* when another vertex of its primitive has the same position
(exact weld). A split vertex is *normal-split* when the vertices at its position do not all have the same normal
(a hard edge), and *UV-only* when they share one normal but not all the same TEXCOORD_0 (a UV seam).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .gltf import Document, mesh_instances
from .gltf.primitives import MODE_NAMES, Primitive

TYPE_NAMES = {5120: "i8", 5121: "u8", 5122: "i16", 5123: "u16", 5125: "u32", 5126: "f32"}


def split_vertices(prim: Primitive, normal_tolerance: float = 1e-3) -> dict[str, int]:
    """Counts of split, normal-split and UV-only vertices of one primitive (see module docstring).

    Normals count as equal when every component is within ``normal_tolerance`` of the normal of the first vertex
    at that position (exporters round normals; a real hard edge differs by far more). UVs compare exactly.
    """
    from .geometry.weld import exact_row_groups

    positions = prim.attribute("POSITION")
    if len(positions) == 0 or not np.isfinite(positions.astype(np.float64)).all():
        return {"split": 0, "normal_split": 0, "uv_only": 0}
    group, g = exact_row_groups(positions)
    first = np.full(g, len(positions))
    np.minimum.at(first, group, np.arange(len(positions)))
    split = np.bincount(group, minlength=g)[group] > 1

    def differs(values: np.ndarray | None, tolerance: float) -> np.ndarray:
        if values is None:
            return np.zeros(len(positions), bool)
        values = values.reshape(len(values), -1).astype(np.float64)
        off = np.abs(values - values[first[group]]).max(axis=1) > tolerance
        return (np.bincount(group, weights=off, minlength=g) > 0)[group] & split

    normal = differs(prim.attribute("NORMAL"), normal_tolerance)
    uv = differs(prim.attribute("TEXCOORD_0"), 0.0) & ~normal
    return {"split": int(split.sum()), "normal_split": int(normal.sum()), "uv_only": int(uv.sum())}


def inspect_document(doc: Document, split: bool = True) -> dict[str, Any]:
    """A JSON-serialisable summary of ``doc``: scenes, nodes, meshes, primitives, skins, animations, ..."""
    gltf = doc.json
    accessors = gltf.get("accessors", [])
    meshes = []
    for m, mesh in enumerate(gltf.get("meshes", [])):
        primitives = []
        for p, raw in enumerate(mesh.get("primitives", [])):
            prim = Primitive(doc, m, p)
            mode = raw.get("mode", 4)
            entry: dict[str, Any] = {
                "index": p,
                "mode": MODE_NAMES.get(mode, str(mode)),
                "material": raw.get("material"),
                "vertices": prim.vertex_count if "POSITION" in raw.get("attributes", {}) else 0,
                "attributes": {name: _accessor_type(accessors[i]) for name, i in raw.get("attributes", {}).items()},
                "morph_targets": len(raw.get("targets", [])),
                "toonprep": raw.get("extras", {}).get("toonprep") if isinstance(raw.get("extras"), dict) else None,
            }
            if mode in (4, 5, 6) and entry["vertices"]:
                entry["triangles"] = int(prim.triangles.shape[0])
                positions = prim.attribute("POSITION")
                entry["non_finite_positions"] = int((~np.isfinite(positions.astype(np.float64))).any(axis=1).sum())
                if split:
                    entry["split_vertices"] = split_vertices(prim)
            primitives.append(entry)
        meshes.append({"index": m, "name": mesh.get("name"), "primitives": primitives})
    return {
        "asset": {k: gltf.get("asset", {}).get(k) for k in ("version", "generator") if k in gltf.get("asset", {})},
        "scenes": len(gltf.get("scenes", [])),
        "nodes": len(gltf.get("nodes", [])),
        "mesh_instances": len(mesh_instances(doc)),
        "meshes": meshes,
        "skins": [
            {"index": i, "name": s.get("name"), "joints": len(s.get("joints", []))}
            for i, s in enumerate(gltf.get("skins", []))
        ],
        "animations": [
            {"index": i, "name": a.get("name"), "channels": len(a.get("channels", []))}
            for i, a in enumerate(gltf.get("animations", []))
        ],
        "materials": [m.get("name") for m in gltf.get("materials", [])],
        "textures": len(gltf.get("textures", [])),
        "images": len(gltf.get("images", [])),
        "extensions_used": gltf.get("extensionsUsed", []),
        "extensions_required": gltf.get("extensionsRequired", []),
        "notes": list(doc.notes),
        "toonprep_steps": doc.recorded_steps(),
    }


def _accessor_type(accessor: dict[str, Any]) -> str:
    kind = TYPE_NAMES.get(accessor.get("componentType"), "?")
    norm = " normalized" if accessor.get("normalized") else ""
    sparse = " sparse" if "sparse" in accessor else ""
    return f"{accessor.get('type')} {kind}{norm}{sparse}"
