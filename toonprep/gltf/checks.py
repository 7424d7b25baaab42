"""Structural checks of the glTF JSON done once on load, so later code can index without guarding.

Each check raises :class:`ToonprepError` with a message naming the offending object. Only what toonprep reads is
checked (references between objects, types of the fields used); the Khronos validator remains the full check.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..errors import ToonprepError
from .accessors import COMPONENT_DTYPES, TYPE_SHAPES, layout_of


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_index(value: Any, length: int) -> bool:
    return _is_int(value) and 0 <= value < length


#: Accessor types glTF allows for each standard attribute semantic (prefix match for _N sets).
SEMANTIC_TYPES = {
    "POSITION": ("VEC3",),
    "NORMAL": ("VEC3",),
    "TANGENT": ("VEC4",),
    "TEXCOORD_": ("VEC2",),
    "COLOR_": ("VEC3", "VEC4"),
    "JOINTS_": ("VEC4",),
    "WEIGHTS_": ("VEC4",),
    "_TOONPREP_NORMAL_START_": ("VEC3",),  # toonprep's own: the normals a normal layer starts from
}

#: The accessor types glTF allows for a morph target's deltas of each semantic (a name ending in ``_`` is the
#: ``_n`` family); a custom attribute's deltas may be of any type.
TARGET_TYPES = {
    "POSITION": ("VEC3",),
    "NORMAL": ("VEC3",),
    "TANGENT": ("VEC3",),
    "TEXCOORD_": ("VEC2",),
    "COLOR_": ("VEC3", "VEC4"),
}


#: The componentTypes glTF allows for primitive indices: UNSIGNED_BYTE, _SHORT, _INT. Any other (FLOAT, the signed
#: types) would be read as garbage vertex numbers, so it is refused.
INDEX_TYPES = (5121, 5123, 5125)


def _check_stride(i: int, accessor: dict[str, Any], views: list[dict[str, Any]]) -> None:
    """An accessor's elements must fit in its view's ``byteStride`` (glTF: the stride is at least the element
    size): a smaller stride makes consecutive elements overlap, and reading them gives garbage."""
    stride = views[accessor["bufferView"]].get("byteStride") if "bufferView" in accessor else None
    kind, shape = accessor.get("componentType"), accessor.get("type")
    if stride is None or not (_is_int(kind) and kind in COMPONENT_DTYPES and isinstance(shape, str)
                              and shape in TYPE_SHAPES):
        return  # no stride, or an unknown type the view checks report
    size = layout_of(accessor).element_bytes
    if size > stride:
        raise ToonprepError(f"accessor {i} has {size}-byte elements ({accessor['type']}) but bufferView "
                            f"{accessor['bufferView']} has byteStride {stride}: the elements would overlap")


def check_sparse_indices(i: int, positions: Any, count: int) -> None:
    """Sparse ``positions`` (the indices of accessor ``i``, of ``count`` elements) must lie in the accessor and
    strictly increase, as glTF requires: a repeated index leaves open which value is meant, and a file written on
    would carry the error to every loader."""
    if positions.size and (positions.min() < 0 or positions.max() >= count):
        raise ToonprepError(f"accessor {i} sparse indices point outside the accessor")
    steps = positions[1:] <= positions[:-1]
    if steps.any():
        at = int(steps.argmax())
        raise ToonprepError(f"accessor {i} sparse indices do not strictly increase (index {at + 1} is "
                            f"{int(positions[at + 1])} after {int(positions[at])}), as glTF requires")


def _numbers(value: Any, count: int) -> bool:
    return (
        isinstance(value, list)
        and len(value) == count
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    )


def _objects(gltf: dict[str, Any], key: str) -> list[dict[str, Any]]:
    items = gltf.get(key, [])
    if not isinstance(items, list):
        raise ToonprepError(f"glTF JSON '{key}' must be an array")
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise ToonprepError(f"{key}[{i}] must be an object")
    return items


def check_structure(gltf: dict[str, Any]) -> None:
    """Check the top-level arrays and every reference toonprep follows."""
    keys = (
        "accessors",
        "bufferViews",
        "buffers",
        "meshes",
        "nodes",
        "scenes",
        "skins",
        "materials",
        "images",
        "textures",
        "animations",
        "samplers",
        "cameras",
    )
    counts = {key: len(_objects(gltf, key)) for key in keys}
    for key in ("extensionsUsed", "extensionsRequired"):
        if key in gltf and not (isinstance(gltf[key], list) and all(isinstance(v, str) for v in gltf[key])):
            raise ToonprepError(f"glTF JSON '{key}' must be an array of strings")
    for i, view in enumerate(gltf.get("bufferViews", [])):
        if not _is_int(view.get("byteOffset", 0)) or not _is_int(view.get("byteLength")):
            raise ToonprepError(f"bufferView {i} has an invalid byteOffset or byteLength")
        if "byteStride" in view and not (isinstance(view["byteStride"], int) and 4 <= view["byteStride"] <= 252):
            raise ToonprepError(f"bufferView {i} has an invalid byteStride")
    for i, accessor in enumerate(gltf.get("accessors", [])):
        if not _is_int(accessor.get("byteOffset", 0)) or accessor.get("byteOffset", 0) < 0:
            raise ToonprepError(f"accessor {i} has an invalid byteOffset")
        if not _is_int(accessor.get("count")) or accessor["count"] < 0:
            raise ToonprepError(f"accessor {i} has an invalid count")
        if "bufferView" in accessor and not _is_index(accessor["bufferView"], counts["bufferViews"]):
            raise ToonprepError(f"accessor {i} names bufferView {accessor['bufferView']!r}, which does not exist")
        _check_stride(i, accessor, gltf.get("bufferViews", []))
        sparse = accessor.get("sparse")
        if sparse is not None and not (
            isinstance(sparse, dict)
            and _is_int(sparse.get("count"))
            and all(
                isinstance(sparse.get(part), dict)
                and _is_index(sparse[part].get("bufferView"), counts["bufferViews"])
                and _is_int(sparse[part].get("byteOffset", 0))
                and sparse[part].get("byteOffset", 0) >= 0
                for part in ("indices", "values")
            )
        ):
            raise ToonprepError(f"accessor {i} has an invalid sparse object")
    for a, animation in enumerate(gltf.get("animations", [])):
        for key in ("channels", "samplers"):
            items = animation.get(key, [])
            if not isinstance(items, list) or not all(isinstance(x, dict) for x in items):
                raise ToonprepError(f"animation {a} {key} must be an array of objects")
        for sampler in animation.get("samplers", []):
            if not all(_is_index(sampler.get(k), counts["accessors"]) for k in ("input", "output")):
                raise ToonprepError(f"animation {a} has a sampler naming a missing accessor")
    for m, mesh in enumerate(gltf.get("meshes", [])):
        primitives = mesh.get("primitives")
        if not isinstance(primitives, list) or not all(isinstance(p, dict) for p in primitives):
            raise ToonprepError(f"mesh {m} must have a primitives array of objects")
        for p, prim in enumerate(primitives):
            _check_primitive(prim, f"mesh {m} primitive {p}", counts, gltf.get("accessors", []))
    for n, node in enumerate(gltf.get("nodes", [])):
        _check_node(node, n, counts)
    for s, scene in enumerate(gltf.get("scenes", [])):
        roots = scene.get("nodes", [])
        if not isinstance(roots, list) or not all(_is_index(r, counts["nodes"]) for r in roots):
            raise ToonprepError(f"scene {s} names nodes that do not exist")
    if "scene" in gltf and not _is_index(gltf["scene"], counts["scenes"]):
        raise ToonprepError(f"the default scene {gltf['scene']!r} does not exist")
    for s, skin in enumerate(gltf.get("skins", [])):
        joints = skin.get("joints", [])
        if not isinstance(joints, list) or not all(_is_index(j, counts["nodes"]) for j in joints):
            raise ToonprepError(f"skin {s} names joints that do not exist")
        if "inverseBindMatrices" in skin and not _is_index(skin["inverseBindMatrices"], counts["accessors"]):
            raise ToonprepError(f"skin {s} names a missing inverseBindMatrices accessor")
    for i, image in enumerate(gltf.get("images", [])):
        if "bufferView" in image and not _is_index(image["bufferView"], counts["bufferViews"]):
            raise ToonprepError(f"image {i} names a missing bufferView")
    for i, texture in enumerate(gltf.get("textures", [])):
        if "source" in texture and not _is_index(texture["source"], counts["images"]):
            raise ToonprepError(f"texture {i} names image {texture['source']!r}, which does not exist")
    if not isinstance(gltf.get("asset", {}).get("extras", {}), (dict, list, str, int, float, bool, type(None))):
        raise ToonprepError("asset.extras is invalid")


def _check_primitive(prim: dict[str, Any], where: str, counts: dict[str, int], accessors: list[dict[str, Any]]) -> None:
    attributes = prim.get("attributes", {})
    if not isinstance(attributes, dict):
        raise ToonprepError(f"{where}: attributes must be an object")
    for name, index in attributes.items():
        if not _is_index(index, counts["accessors"]):
            raise ToonprepError(f"{where}: attribute {name} names accessor {index!r}, which does not exist")
        for semantic, types in SEMANTIC_TYPES.items():
            if (name == semantic or (semantic.endswith("_") and name.startswith(semantic))) and accessors[index].get(
                "type"
            ) not in types:
                raise ToonprepError(f"{where}: {name} must be {' or '.join(types)}, accessor {index} is not")
    if "indices" in prim and not _is_index(prim["indices"], counts["accessors"]):
        raise ToonprepError(f"{where}: indices name accessor {prim['indices']!r}, which does not exist")
    if "indices" in prim and accessors[prim["indices"]].get("type") != "SCALAR":
        raise ToonprepError(f"{where}: the indices accessor must be SCALAR")
    if "indices" in prim and accessors[prim["indices"]].get("componentType") not in INDEX_TYPES:
        raise ToonprepError(f"{where}: the indices accessor {prim['indices']} has componentType "
                            f"{accessors[prim['indices']].get('componentType')!r}; glTF indices are unsigned "
                            "integers (5121 UNSIGNED_BYTE, 5123 UNSIGNED_SHORT or 5125 UNSIGNED_INT)")
    if "material" in prim and not _is_index(prim["material"], counts["materials"]):
        raise ToonprepError(f"{where}: material {prim['material']!r} does not exist")
    if not _is_index(prim.get("mode", 4), 7):
        raise ToonprepError(f"{where}: invalid mode {prim.get('mode')!r}")
    targets = prim.get("targets", [])
    if not isinstance(targets, list) or not all(isinstance(t, dict) for t in targets):
        raise ToonprepError(f"{where}: targets must be an array of objects")
    for t, target in enumerate(targets):
        for name, index in target.items():
            if not _is_index(index, counts["accessors"]):
                raise ToonprepError(f"{where}: morph target {t} {name} names a missing accessor")
            if name in ("POSITION", "NORMAL", "TANGENT") and accessors[index].get("type") != "VEC3":
                raise ToonprepError(f"{where}: morph target {t} {name} must be VEC3, accessor {index} is not")
    for key in ("extensions", "extras"):
        if key in prim and not isinstance(prim[key], (dict, list, str, int, float, bool, type(None))):
            raise ToonprepError(f"{where}: invalid {key}")
    if "extensions" in prim and not isinstance(prim["extensions"], dict):
        raise ToonprepError(f"{where}: extensions must be an object")
    draco = prim.get("extensions", {}).get("KHR_draco_mesh_compression")
    if draco is not None and not (
        isinstance(draco, dict)
        and _is_index(draco.get("bufferView"), counts["bufferViews"])
        and isinstance(draco.get("attributes"), dict)
        and all(_is_int(v) for v in draco["attributes"].values())
    ):
        raise ToonprepError(f"{where}: invalid KHR_draco_mesh_compression object")


def check_records(gltf: dict[str, Any]) -> None:
    """Raise the first of :func:`stale_records` (one error line naming the primitive and the record), if any.

    Not part of :func:`check_structure`: a file that went through a tool that prunes or renumbers accessors
    (gltfpack, glTF-Transform) keeps stale records, and ``check``/``inspect`` must still read it to report that.
    The commands that change a file check them on load (one error line before any work), and a save that renumbers
    accessors checks them first (``Document._remove_accessors``): never a KeyError, and never a record followed to
    an accessor that is missing or of another type or row count than what it kept. Nothing more is checked: a record
    left naming another accessor of an allowed type and the same count (a masks record moved to a TANGENT, VEC4 with
    one row per vertex) is not detected here."""
    for m, mesh in enumerate(gltf.get("meshes", [])):
        for p, prim in enumerate(mesh.get("primitives", [])):
            for problem in stale_records(prim, gltf.get("accessors", [])):
                raise ToonprepError(f"mesh {m} primitive {p}: {problem.message}")


@dataclass(frozen=True)
class StaleRecord:
    """One toonprep record (``primitive.extras.toonprep[key]``) that cannot be followed: ``missing`` where it names
    no accessor at all (an index out of range, not an index; or malformed outline ``channels``), else it names an
    accessor whose type or count is not what the record holds (another tool renumbered the accessors)."""

    key: str
    message: str
    missing: bool


def stale_records(prim: dict[str, Any], accessors: list[dict[str, Any]]) -> list[StaleRecord]:
    """toonprep's own records in one primitive's JSON that no longer hold: every ``accessor`` an entry names (the
    masks and adjacency records, the kept ``*.original.*`` sets, the generated NORMAL, old-form normal layers; ``null``
    is a layer whose start is computed) exists and has the type and row count of what the record kept, and the
    outline record's ``channels`` are attribute names. Only type and count: another accessor of the same shape
    passes.

    What a record kept: ``adjacency`` a SCALAR of 6 indices per triangle; every other entry one row per vertex (the
    POSITION count), of the types its ``channel`` allows (:data:`SEMANTIC_TYPES`; :data:`TARGET_TYPES` in a morph
    ``target``; any type for a custom channel), or VEC3 for the normals of a layer (``layer``) or a ``*.NORMAL``
    key."""
    extras = prim.get("extras")
    records = extras.get("toonprep") if isinstance(extras, dict) else None
    if not isinstance(records, dict):
        return []
    problems = []
    outline = records.get("outline_normals")
    if isinstance(outline, dict) and "channels" in outline and not (
        isinstance(outline["channels"], list) and all(isinstance(c, str) for c in outline["channels"])
    ):
        problems.append(StaleRecord("outline_normals", "toonprep record 'outline_normals': channels must be a list "
                                    f"of attribute names, not {outline['channels']!r}", True))
    for key, entry in records.items():
        if not (isinstance(entry, dict) and "accessor" in entry and entry["accessor"] is not None):
            continue
        index = entry["accessor"]
        if not _is_int(index):
            problems.append(StaleRecord(key, f"toonprep record {key!r}: accessor must be an index, not {index!r}",
                                        True))
        elif not _is_index(index, len(accessors)):
            problems.append(StaleRecord(key, f"toonprep record {key!r} names accessor {index}, which does not exist",
                                        True))
        else:
            types, count = _recorded_shape(prim, key, entry, accessors)
            found = (accessors[index].get("type"), accessors[index].get("count"))
            if (types is not None and found[0] not in types) or (count is not None and found[1] != count):
                kept = f"{' or '.join(types) if types else 'any type'}, {'?' if count is None else count} rows"
                problems.append(StaleRecord(key, f"toonprep record {key!r} names accessor {index} ({found[0]}, "
                                            f"{found[1]} rows), not what it kept ({kept}): a later tool renumbered "
                                            "the accessors", False))
    return problems


def _recorded_shape(prim: dict[str, Any], key: str, entry: dict[str, Any],
                    accessors: list[dict[str, Any]]) -> tuple[tuple[str, ...] | None, int | None]:
    """(accessor types, count) the accessor of record ``key`` was written with; None where it cannot be told."""
    position = prim.get("attributes", {}).get("POSITION")
    vertices = accessors[position].get("count") if _is_index(position, len(accessors)) else None
    if key == "adjacency":
        corners = accessors[prim["indices"]].get("count") if "indices" in prim else vertices
        triangles = corners // 3 if _is_int(corners) and prim.get("mode", 4) == 4 else None
        return ("SCALAR",), None if triangles is None else 6 * triangles
    channel = entry.get("channel")
    if isinstance(channel, str) and "target" in entry:
        return _types_of(TARGET_TYPES, channel), vertices
    if not isinstance(channel, str):
        channel = "NORMAL" if "layer" in entry or key.endswith(".NORMAL") else None
    return _types_of(SEMANTIC_TYPES, channel), vertices


def _types_of(table: dict[str, tuple[str, ...]], channel: str | None) -> tuple[str, ...] | None:
    """The types ``table`` allows for attribute ``channel`` (a key ending in ``_`` matches the ``_n`` family);
    None (any type) for a channel it does not name."""
    return next((t for s, t in table.items() if channel == s or (
        s.endswith("_") and channel is not None and channel.startswith(s))), None)


def _check_node(node: dict[str, Any], n: int, counts: dict[str, int]) -> None:
    for key, kind in (("mesh", "meshes"), ("skin", "skins"), ("camera", "cameras")):
        if key in node and not _is_index(node[key], counts[kind]):
            raise ToonprepError(f"node {n} names {key} {node[key]!r}, which does not exist")
    children = node.get("children", [])
    if not isinstance(children, list) or not all(_is_index(c, counts["nodes"]) for c in children):
        raise ToonprepError(f"node {n} names children that do not exist")
    for key, size in (("matrix", 16), ("translation", 3), ("rotation", 4), ("scale", 3)):
        if key in node and not _numbers(node[key], size):
            raise ToonprepError(f"node {n} {key} must be {size} numbers")
    if "extensions" in node and not isinstance(node["extensions"], dict):
        raise ToonprepError(f"node {n} extensions must be an object")
