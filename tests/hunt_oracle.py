"""An independent reader of glTF files and the data-loss oracle of the hunt (tests/test_data_loss_hunt.py).

Nothing here imports toonprep: the files are parsed (GLB container, data URIs, files beside the asset), and every
accessor is decoded by its own code path (a vectorised byte gather, unlike toonprep's strided views), so a bug in
toonprep's reader cannot hide the same bug in its writer. Draco primitives are decoded with DracoPy directly.

:func:`compare` checks that an output keeps what an input held, by *meaning*, not by index: a primitive's
attributes are compared by semantic (accessors may be renumbered, re-encoded or moved), morph targets by target and
semantic, animation samplers, skins and images by their decoded content, and every other object by its JSON with
toonprep's own marks (``extras.toonprep``, the attributes it keeps for itself ``_TOONPREP_*``, the
nodes and meshes it adds) taken out. :class:`Allowance` says what
toonprep was asked to write, so it may differ.
"""

from __future__ import annotations

import base64
import json
import re
import struct
import urllib.parse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

OWNED = "toonprep"
#: Attributes toonprep keeps for itself (toonprep.steps.kept_attributes): where a normal layer starts
#: (_TOONPREP_NORMAL_START_k, rewritten by every layer rerun) and the channels a bake replaced
#: (_TOONPREP_OUTLINE_ORIGINAL_*, _TOONPREP_MASKS_ORIGINAL_*, in morph targets too): toonprep's records.
LAYER_START = re.compile(r"_TOONPREP_[A-Za-z0-9_]+")
_DTYPES = {5120: "<i1", 5121: "<u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
_SHAPES = {"SCALAR": (1, 1), "VEC2": (2, 1), "VEC3": (3, 1), "VEC4": (4, 1), "MAT2": (2, 2), "MAT3": (3, 3),
           "MAT4": (4, 4)}
#: Extensions toonprep decodes on load and removes (the output is uncompressed by design).
DECODED_EXTENSIONS = {"KHR_draco_mesh_compression", "EXT_meshopt_compression"}
ALL = None  # an allowance for every component of an attribute


@dataclass
class Asset:
    """A parsed glTF file: its JSON and the bytes of every buffer and image (external files and data URIs read
    when the file is, so a later write to those files does not change what this asset holds)."""

    path: Path
    json: dict[str, Any]
    buffers: list[bytes]
    images: dict[int, bytes] = field(default_factory=dict)  # bytes of images with a URI, read with the file

    def external_files(self) -> set[Path]:
        """Files beside the asset that it references (buffers and images with a relative URI)."""
        found = set()
        for item in self.json.get("buffers", []) + self.json.get("images", []):
            uri = item.get("uri")
            if isinstance(uri, str) and not uri.startswith("data:"):
                found.add((self.path.parent / urllib.parse.unquote(uri)).resolve())
        return found


def _uri_bytes(uri: str, folder: Path) -> bytes:
    if uri.startswith("data:"):
        header, _, payload = uri.partition(",")
        return base64.b64decode(payload) if header.endswith(";base64") else urllib.parse.unquote_to_bytes(payload)
    return (folder / urllib.parse.unquote(uri)).read_bytes()


def read_asset(path: Path) -> Asset:
    """Parse a .glb or .gltf file (GLB header and chunks checked) with the buffers it references."""
    path = Path(path)
    data = path.read_bytes()
    binary = None
    if data[:4] == b"glTF":
        version, length = struct.unpack_from("<II", data, 4)
        assert version == 2 and length == len(data), f"{path.name}: bad GLB header"
        offset, chunks = 12, []
        while offset < len(data):
            size, kind = struct.unpack_from("<II", data, offset)
            chunks.append((kind, data[offset + 8 : offset + 8 + size]))
            offset += 8 + size  # chunk lengths are multiples of 4
        assert chunks and chunks[0][0] == 0x4E4F534A, f"{path.name}: first GLB chunk is not JSON"
        gltf = json.loads(chunks[0][1].decode("utf-8"))
        binary = next((chunk for kind, chunk in chunks[1:] if kind == 0x004E4942), None)
    else:
        gltf = json.loads(data.decode("utf-8-sig"))
    buffers = []
    for i, buffer in enumerate(gltf.get("buffers", [])):
        if "uri" in buffer:
            buffers.append(_uri_bytes(buffer["uri"], path.parent))
        else:
            assert i == 0 and binary is not None, f"{path.name}: buffer {i} has no data"
            buffers.append(binary)
    images = {i: _uri_bytes(image["uri"], path.parent) for i, image in enumerate(gltf.get("images", []))
              if isinstance(image.get("uri"), str)}
    return Asset(path, gltf, buffers, images)


def _view_slice(asset: Asset, view_index: int) -> tuple[np.ndarray, int]:
    view = asset.json["bufferViews"][view_index]
    data = np.frombuffer(asset.buffers[view["buffer"]], dtype=np.uint8)
    start = view.get("byteOffset", 0)
    return data[start : start + view["byteLength"]], view.get("byteStride", 0)


def _gather(raw: np.ndarray, offset: int, count: int, stride: int, dtype: np.dtype, rows: int, cols: int) -> np.ndarray:
    """(count, cols, rows) values from ``raw``: element i, column c starts at offset + i*stride + c*column_bytes."""
    size = dtype.itemsize
    column_bytes = rows * size + (-(rows * size) % 4 if cols > 1 else 0)
    element = np.arange(count, dtype=np.int64)[:, None, None] * stride
    column = np.arange(cols, dtype=np.int64)[None, :, None] * column_bytes
    within = np.arange(rows * size, dtype=np.int64)[None, None, :]
    picked = raw[offset + element + column + within]  # fancy indexing: a copy, bounds checked by numpy
    return picked.reshape(count, cols * rows * size).copy().view(dtype).reshape(count, cols, rows)


def decode_accessor(asset: Asset, index: int) -> np.ndarray:
    """Accessor ``index`` as float64 (FLOAT and normalized integers) or int64, shape (count, components).

    Matrices are flattened column by column, as stored.
    """
    accessor = asset.json["accessors"][index]
    dtype = np.dtype(_DTYPES[accessor["componentType"]])
    rows, cols = _SHAPES[accessor["type"]]
    count = accessor["count"]
    if "bufferView" in accessor:
        raw, stride = _view_slice(asset, accessor["bufferView"])
        element_bytes = cols * (rows * dtype.itemsize + (-(rows * dtype.itemsize) % 4 if cols > 1 else 0))
        values = _gather(raw, accessor.get("byteOffset", 0), count, stride or element_bytes, dtype, rows, cols)
    else:
        values = np.zeros((count, cols, rows), dtype=dtype)
    values = values.reshape(count, rows * cols)
    sparse = accessor.get("sparse")
    if sparse is not None:
        n = sparse["count"]
        ind = sparse["indices"]
        raw, _ = _view_slice(asset, ind["bufferView"])
        idx_dtype = np.dtype(_DTYPES[ind["componentType"]])
        where = _gather(raw, ind.get("byteOffset", 0), n, idx_dtype.itemsize, idx_dtype, 1, 1).reshape(n)
        raw, _ = _view_slice(asset, sparse["values"]["bufferView"])
        element_bytes = cols * (rows * dtype.itemsize + (-(rows * dtype.itemsize) % 4 if cols > 1 else 0))
        replacement = _gather(raw, sparse["values"].get("byteOffset", 0), n, element_bytes, dtype, rows, cols)
        values = values.copy()
        values[where.astype(np.int64)] = replacement.reshape(n, rows * cols)
    return _as_numbers(values, accessor.get("normalized", False))


def _as_numbers(values: np.ndarray, normalized: bool) -> np.ndarray:
    if values.dtype.kind == "f":
        return values.astype(np.float64)
    if not normalized:
        return values.astype(np.int64)
    info = np.iinfo(values.dtype)
    scaled = values.astype(np.float64) / info.max
    return scaled if info.min == 0 else np.maximum(scaled, -1.0)


def _draco(asset: Asset, prim: dict[str, Any]) -> dict[str, np.ndarray]:
    """A Draco primitive's attributes (by semantic) and ``"indices"``, decoded with DracoPy."""
    import DracoPy

    ext = prim["extensions"]["KHR_draco_mesh_compression"]
    raw, _ = _view_slice(asset, ext["bufferView"])
    mesh = DracoPy.decode(raw.tobytes())
    out = {}
    for name, unique_id in ext["attributes"].items():
        accessor = asset.json["accessors"][prim["attributes"][name]]
        data = np.asarray(mesh.get_attribute_by_unique_id(unique_id)["data"])
        data = data.reshape(accessor["count"], -1)
        if data.dtype.kind == "f":
            out[name] = data.astype(np.float32).astype(np.float64)  # the accessor stores float32
        else:
            typed = data.astype(_DTYPES[accessor["componentType"]])
            out[name] = _as_numbers(typed, accessor.get("normalized", False))
    out["indices"] = np.asarray(mesh.faces).reshape(-1, 1).astype(np.int64)
    return out


# ------------------------------------------------------------------------------------------------ what a file holds
def strip_owned(value: Any) -> Any:
    """A copy of a JSON object without its ``extras.toonprep``; an ``extras`` left empty (or empty already, which
    says nothing) is dropped, so ``"extras": {}`` and no extras compare equal."""
    if not isinstance(value, dict):
        return value
    out = dict(value)
    extras = out.get("extras")
    if isinstance(extras, dict):
        extras = {k: v for k, v in extras.items() if k != OWNED}
        if extras:
            out["extras"] = extras
        else:
            del out["extras"]
    return out


def is_owned(item: Any) -> bool:
    """Whether a node or mesh is one toonprep added (its extras carry a ``toonprep`` entry)."""
    return isinstance(item, dict) and isinstance(item.get("extras"), dict) and OWNED in item["extras"]


def primitive_content(asset: Asset, mesh: int, index: int) -> dict[str, Any]:
    """Attributes by semantic, ``indices``, morph targets and the other keys of one primitive, decoded."""
    prim = asset.json["meshes"][mesh]["primitives"][index]
    draco = _draco(asset, prim) if "KHR_draco_mesh_compression" in prim.get("extensions", {}) else {}
    own = {name: a for name, a in prim.get("attributes", {}).items() if not LAYER_START.fullmatch(name)}
    attributes = {name: draco.get(name) if name in draco else decode_accessor(asset, a) for name, a in own.items()}
    indices = draco.get("indices")
    if indices is None and "indices" in prim:
        indices = decode_accessor(asset, prim["indices"])
    own_targets = [{name: a for name, a in target.items() if not LAYER_START.fullmatch(name)}
                   for target in prim.get("targets", [])]
    targets = [{name: decode_accessor(asset, a) for name, a in target.items()} for target in own_targets]
    meta = {name: accessor_meta(asset, a) for name, a in own.items()}
    meta["indices"] = accessor_meta(asset, prim["indices"]) if "indices" in prim else {}
    for t, target in enumerate(own_targets):
        meta.update({f"{name} (morph target {t})": accessor_meta(asset, a) for name, a in target.items()})
    rest = strip_owned({k: v for k, v in prim.items() if k not in ("attributes", "indices", "targets")})
    extensions = {k: v for k, v in rest.get("extensions", {}).items() if k not in DECODED_EXTENSIONS}
    rest.pop("extensions", None)
    if extensions:
        rest["extensions"] = extensions
    return {"attributes": attributes, "indices": indices, "targets": targets, "rest": rest, "meta": meta}


def accessor_meta(asset: Asset, index: int) -> dict[str, Any]:
    """What an accessor says besides its data: ``name``, ``extras``, ``extensions`` (kept when data moves)."""
    accessor = asset.json["accessors"][index]
    return {key: accessor[key] for key in ("name", "extras", "extensions") if key in accessor}


# ------------------------------------------------------------------------------------------------ what may change
@dataclass
class Allowance:
    """What toonprep was asked to write, so the oracle lets it differ from the input.

    ``attributes``: semantic -> ``ALL`` (every component) or a set of component numbers, for every primitive;
    ``scoped``: the same for the primitives of one mesh (key: mesh index) or one primitive (key: (mesh, primitive)).
    A semantic allowed here may also change in morph targets.
    """

    attributes: dict[str, set[int] | None] = field(default_factory=dict)
    scoped: dict[Any, dict[str, set[int] | None]] = field(default_factory=dict)

    def allow(self, semantic: str, components: set[int] | None = ALL, mesh: int | None = None,
              primitive: tuple[int, int] | None = None) -> None:
        key = primitive if primitive is not None else mesh
        table = self.attributes if key is None else self.scoped.setdefault(key, {})
        _merge(table, semantic, components)

    def for_primitive(self, mesh: int, primitive: int) -> dict[str, set[int] | None]:
        merged = dict(self.attributes)
        for key in (mesh, (mesh, primitive)):
            for semantic, components in self.scoped.get(key, {}).items():
                _merge(merged, semantic, components)
        return merged


def _merge(table: dict[str, set[int] | None], semantic: str, components: set[int] | None) -> None:
    if semantic in table and (table[semantic] is ALL or components is ALL):
        table[semantic] = ALL
    elif semantic not in table and components is ALL:
        table[semantic] = ALL
    else:
        table[semantic] = set(table.get(semantic) or set()) | set(components)


def same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    """Equal shapes and values (NaN equal to NaN)."""
    if a is None or b is None:
        return a is None and b is None
    return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f" and b.dtype.kind == "f"))


def describe(a: np.ndarray, b: np.ndarray) -> str:
    """Where two arrays differ, in a few words."""
    if a.shape != b.shape:
        return f"shape {a.shape} -> {b.shape}"
    differ = ~np.isclose(a, b, rtol=0, atol=0, equal_nan=True) if a.dtype.kind == "f" else a != b
    rows = np.flatnonzero(differ.any(axis=1)) if differ.ndim == 2 else np.flatnonzero(differ)
    first = int(rows[0])
    return f"{len(rows)} of {len(a)} values differ (first: row {first}: {a[first].tolist()} -> {b[first].tolist()})"


def compare(before: Asset, after: Asset, allowance: Allowance | None = None, skip_owned: bool = False) -> list[str]:
    """Everything ``before`` holds that ``after`` lost or changed outside ``allowance``; one line per problem.

    ``skip_owned``: ``before`` is itself a toonprep output; what toonprep added to it (nodes and meshes marked as
    its own, animation channels driving them, images in its own buffer views) may be replaced.
    """
    allowance = allowance or Allowance()
    problems: list[str] = []
    a, b = before.json, after.json
    problems += _compare_top(a, b, skip_owned)
    problems += _compare_nodes(a, b, skip_owned)
    for m, mesh in enumerate(a.get("meshes", [])):
        if skip_owned and is_owned(mesh):
            continue
        if m >= len(b.get("meshes", [])):
            problems.append(f"mesh {m} is gone")
            continue
        other = b["meshes"][m]
        if strip_owned({k: v for k, v in mesh.items() if k != "primitives"}) != strip_owned(
            {k: v for k, v in other.items() if k != "primitives"}
        ):
            problems.append(f"mesh {m}: its JSON (name, weights, extras, extensions) changed")
        if len(mesh["primitives"]) != len(other["primitives"]):
            problems.append(f"mesh {m}: {len(mesh['primitives'])} primitives became {len(other['primitives'])}")
            continue
        for p in range(len(mesh["primitives"])):
            problems += _compare_primitive(f"mesh {m} primitive {p}", primitive_content(before, m, p),
                                           primitive_content(after, m, p), allowance.for_primitive(m, p))
    problems += _compare_skins(before, after)
    problems += _compare_animations(before, after, skip_owned)
    problems += _compare_images(before, after, skip_owned)
    return problems


def _compare_top(a: dict[str, Any], b: dict[str, Any], skip_owned: bool) -> list[str]:
    problems = []
    if strip_owned(a.get("asset", {})) != strip_owned(b.get("asset", {})):
        problems.append(f"asset changed: {strip_owned(a.get('asset'))} -> {strip_owned(b.get('asset'))}")
    for key in ("extensionsUsed", "extensionsRequired"):
        lost = set(a.get(key, [])) - DECODED_EXTENSIONS - set(b.get(key, []))
        if lost:
            problems.append(f"{key} lost {sorted(lost)}")
    if strip_owned({"extras": a.get("extras")}) != strip_owned({"extras": b.get("extras")}):
        problems.append("the file's extras (other than toonprep's) changed")
    if a.get("extensions") != b.get("extensions"):
        problems.append("the file's extensions changed")
    if a.get("scene") != b.get("scene"):
        problems.append(f"scene changed: {a.get('scene')} -> {b.get('scene')}")
    ramps = {r.get("texture") for m in a.get("materials", []) if isinstance(r := _ramp(m), dict)}
    for key in ("materials", "textures", "samplers", "cameras"):
        items, others = a.get(key, []), b.get(key, [])
        for i, item in enumerate(items):
            if skip_owned and key == "textures" and i in ramps:
                continue
            if i >= len(others) or strip_owned(item) != strip_owned(others[i]):
                problems.append(f"{key[:-1]} {i} changed or is gone")
    handled = {"asset", "extensionsUsed", "extensionsRequired", "extras", "extensions", "scene", "scenes", "nodes",
               "meshes", "materials", "textures", "samplers", "cameras", "images", "skins", "animations",
               "accessors", "bufferViews", "buffers"}
    for key in sorted(set(a) - handled):
        if a[key] != b.get(key):
            problems.append(f"top-level {key!r} changed")
    return problems


def _ramp(material: Any) -> Any:
    extras = material.get("extras") if isinstance(material, dict) else None
    return extras.get(OWNED, {}).get("ramp") if isinstance(extras, dict) and isinstance(extras.get(OWNED), dict) \
        else None


def _compare_nodes(a: dict[str, Any], b: dict[str, Any], skip_owned: bool) -> list[str]:
    problems = []
    nodes, others = a.get("nodes", []), b.get("nodes", [])
    owned = {i for i, node in enumerate(others) if is_owned(node)}
    owned_before = {i for i, node in enumerate(nodes) if is_owned(node)}
    if not skip_owned:  # toonprep's nodes are compared like the others
        owned -= owned_before
        owned_before = set()
    for i, node in enumerate(nodes):
        if i in owned_before:
            continue
        if i >= len(others) or i in owned:
            problems.append(f"node {i} is gone (or became toonprep's)")
            continue
        other, node = _without_children(others[i], owned), _without_children(node, owned_before)
        if strip_owned(node) != strip_owned(other):
            problems.append(f"node {i} changed: {node} -> {others[i]}")
    for i in range(len(nodes), len(others)):
        if i not in owned:
            problems.append(f"node {i} was added and is not marked as toonprep's")
    for s, scene in enumerate(a.get("scenes", [])):
        other = b.get("scenes", [])[s] if s < len(b.get("scenes", [])) else None
        if other is None:
            problems.append(f"scene {s} is gone")
            continue
        kept, scene = dict(other), dict(scene)
        if "nodes" in kept:
            kept["nodes"] = [n for n in kept["nodes"] if n not in owned]
        if "nodes" in scene:
            scene["nodes"] = [n for n in scene["nodes"] if n not in owned_before]
        if strip_owned(scene) != strip_owned(kept):
            problems.append(f"scene {s} changed")
    return problems


def _without_children(node: dict[str, Any], dropped: set[int]) -> dict[str, Any]:
    node = dict(node)
    if "children" in node:
        node["children"] = [c for c in node["children"] if c not in dropped]
        if not node["children"]:
            del node["children"]
    return node


def _compare_primitive(where: str, before: dict[str, Any], after: dict[str, Any],
                       allowed: dict[str, set[int] | None]) -> list[str]:
    problems = []
    if before["rest"] != after["rest"]:
        problems.append(f"{where}: mode/material/extras/extensions changed: {before['rest']} -> {after['rest']}")
    if not same(before["indices"], after["indices"]):
        problems.append(f"{where}: indices changed")
    for key, meta in before["meta"].items():
        if meta and key.split(" ")[0] not in allowed and after["meta"].get(key) != meta:
            problems.append(f"{where}: the {key} accessor's name/extras/extensions changed: {meta} -> "
                            f"{after['meta'].get(key)}")
    for semantic, values in before["attributes"].items():
        kept = after["attributes"].get(semantic)
        if semantic in allowed and allowed[semantic] is ALL:
            continue
        if kept is None:
            problems.append(f"{where}: {semantic} is gone")
            continue
        if semantic in allowed:  # some components may change: the others must hold
            others = [c for c in range(values.shape[1]) if c not in allowed[semantic]]
            if kept.shape[0] != values.shape[0] or kept.shape[1] < values.shape[1]:
                problems.append(f"{where}: {semantic} shape {values.shape} -> {kept.shape}")
            elif not same(values[:, others], kept[:, others]):
                problems.append(f"{where}: {semantic} components {others} changed: "
                                f"{describe(values[:, others], kept[:, others])}")
            continue
        if not same(values, kept):
            problems.append(f"{where}: {semantic} changed: {describe(values, kept)}")
    if len(before["targets"]) != len(after["targets"]):
        problems.append(f"{where}: {len(before['targets'])} morph targets became {len(after['targets'])}")
        return problems
    for t, (target, other) in enumerate(zip(before["targets"], after["targets"], strict=True)):
        for semantic, values in target.items():
            if semantic in allowed:
                continue
            if semantic not in other:
                problems.append(f"{where}: morph target {t} lost {semantic}")
            elif not same(values, other[semantic]):
                problems.append(f"{where}: morph target {t} {semantic} changed: {describe(values, other[semantic])}")
    return problems


def _compare_skins(before: Asset, after: Asset) -> list[str]:
    problems = []
    others = after.json.get("skins", [])
    for s, skin in enumerate(before.json.get("skins", [])):
        if s >= len(others):
            problems.append(f"skin {s} is gone")
            continue
        other = others[s]
        plain = {k: v for k, v in skin.items() if k != "inverseBindMatrices"}
        if strip_owned(plain) != strip_owned({k: v for k, v in other.items() if k != "inverseBindMatrices"}):
            problems.append(f"skin {s} changed")
        if ("inverseBindMatrices" in skin) != ("inverseBindMatrices" in other):
            problems.append(f"skin {s}: inverseBindMatrices added or lost")
        elif "inverseBindMatrices" in skin and not same(decode_accessor(before, skin["inverseBindMatrices"]),
                                                          decode_accessor(after, other["inverseBindMatrices"])):
            problems.append(f"skin {s}: inverseBindMatrices changed")
    return problems


def _compare_animations(before: Asset, after: Asset, skip_owned: bool) -> list[str]:
    """Every channel and sampler of the input, decoded; channels toonprep adds must target its own nodes."""
    problems = []
    others = after.json.get("animations", [])
    owned_nodes = {i for i, node in enumerate(after.json.get("nodes", [])) if is_owned(node)}
    owned_before = {i for i, node in enumerate(before.json.get("nodes", [])) if is_owned(node)} if skip_owned \
        else set()
    for n, animation in enumerate(before.json.get("animations", [])):
        if n >= len(others):
            problems.append(f"animation {n} is gone")
            continue
        other = others[n]
        rest = {k: v for k, v in animation.items() if k not in ("channels", "samplers")}
        if strip_owned(rest) != strip_owned({k: v for k, v in other.items() if k not in ("channels", "samplers")}):
            problems.append(f"animation {n}: name/extras changed")
        channels = [c for c in animation.get("channels", []) if c.get("target", {}).get("node") not in owned_before]
        kept = other.get("channels", [])
        if kept[: len(channels)] != channels:
            problems.append(f"animation {n}: channels changed")
        for c in kept[len(channels) :]:
            if c.get("target", {}).get("node") not in owned_nodes:
                problems.append(f"animation {n}: an added channel targets node {c.get('target', {}).get('node')}, "
                                "which is not toonprep's")
        for s, sampler in enumerate(animation.get("samplers", [])):
            if s >= len(other.get("samplers", [])):
                problems.append(f"animation {n} sampler {s} is gone")
                continue
            mine = other["samplers"][s]
            if sampler.get("interpolation", "LINEAR") != mine.get("interpolation", "LINEAR"):
                problems.append(f"animation {n} sampler {s}: interpolation changed")
            for key in ("input", "output"):
                if not same(decode_accessor(before, sampler[key]), decode_accessor(after, mine[key])):
                    problems.append(f"animation {n} sampler {s}: {key} changed")
                if accessor_meta(before, sampler[key]) != accessor_meta(after, mine[key]):
                    problems.append(f"animation {n} sampler {s}: the {key} accessor's name/extras changed")
    return problems


def image_content(asset: Asset, index: int) -> tuple[bytes, str | None]:
    image = asset.json["images"][index]
    if "bufferView" in image:
        raw, _ = _view_slice(asset, image["bufferView"])
        return raw.tobytes(), image.get("mimeType")
    data = asset.images.get(index)
    return (data if data is not None else _uri_bytes(image["uri"], asset.path.parent)), image.get("mimeType")


def _compare_images(before: Asset, after: Asset, skip_owned: bool) -> list[str]:
    problems = []
    others = after.json.get("images", [])
    views = before.json.get("bufferViews", [])
    for i, image in enumerate(before.json.get("images", [])):
        if skip_owned and isinstance(image.get("bufferView"), int) and views[image["bufferView"]].get("name") == OWNED:
            continue
        if i >= len(others):
            problems.append(f"image {i} is gone")
            continue
        data, mime = image_content(before, i)
        kept, kept_mime = image_content(after, i)
        if data != kept:
            problems.append(f"image {i}: its bytes changed ({len(data)} -> {len(kept)} bytes)")
        if (mime or kept_mime) and mime != kept_mime and mime is not None:
            problems.append(f"image {i}: mimeType {mime} -> {kept_mime}")
        if image.get("name") != others[i].get("name") or strip_owned(image).get("extras") != strip_owned(
            others[i]
        ).get("extras"):
            problems.append(f"image {i}: name/extras changed")
    return problems
