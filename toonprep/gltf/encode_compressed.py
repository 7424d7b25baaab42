"""Compressed output: EXT_meshopt_compression (with KHR_mesh_quantization) or KHR_draco_mesh_compression.

:func:`compressed_files` takes the layout a plain save would write (one buffer, as for .glb) and compresses the
vertex attributes, morph targets and index buffers of its meshes. Everything else (images, skins, animations,
materials, extras, extensions) keeps its bytes. Every encoded block is decoded again before it is written, so what
readers get is what the bounds below were checked against; an encoder that cannot carry something is refused with
one line (:class:`ToonprepError`) instead of losing it.

meshopt (:data:`MESHOPT`), per accessor, by what it holds:

* unit vectors (NORMAL, TANGENT and ``_`` attributes whose every row has length 1, e.g. ``_OUTLINE_NORMAL``): the
  octahedral filter at ``normal_bits`` (int8 storage up to 8 bits, int16 above, normalized; KHR_mesh_quantization);
  TANGENT.w keeps its sign. Bound: at most :func:`normal_bound_degrees` (``360° / 2^bits``; 0.35° at the default
  10 bits) between the decoded and the original direction.
* other floats (POSITION, TEXCOORD_n, morph-target deltas, other ``_`` attributes): the exponential filter
  (float32 stays float32) with ``float_bits`` mantissa bits and one exponent per vector. Bound: each component
  within ``2^(1 - bits)`` times the largest component magnitude of its vector (3.1e-5 at the default 16 bits).
  Equal vectors stay bit-identical, so positions welded in the input (an outline hull) stay welded.
* float COLOR_n in [0, 1]: unsigned short normalized (within 1/131070).
* integers (JOINTS, unorm8 colours, quantized input) and WEIGHTS_n: exact; so is a channel a bake replaced and
  keeps to put back (``_TOONPREP_OUTLINE_ORIGINAL_*``, ``_TOONPREP_MASKS_ORIGINAL_*``, ``_TOONPREP_MASKS_BAKED_*``,
  with their morph deltas; :mod:`toonprep.steps.channel_safety`), whatever its type.
* indices: the same triangles in the same order and winding; a triangle may start at another corner (the triangle
  codec's choice) except in primitives with an adjacency buffer, whose corners it follows (kept exactly, as are
  adjacency buffers themselves).

Draco (:data:`DRACO`), per triangle-list primitive: POSITION quantized to ``position_bits`` over its bounding cube
(within ``extent / 2^bits``), NORMAL at ``normal_bits`` (Draco's octahedral quantization, checked against
:func:`normal_bound_degrees`), every other attribute as a lossless generic attribute. Draco may reorder and merge
the vertices of a primitive whose order nothing else depends on (no morph targets, nothing in extras but its own
attributes) when every decoded triangle matches an original one corner by corner; otherwise the order is kept
exactly (morph targets stay plain accessors and adjacency buffers keep matching). Each primitive gets its own copy of
accessors it shares, cut to the vertices it uses. Refused: signed-integer attributes (DracoPy cannot store them),
sparse attributes, and a primitive whose order-keeping encoding does not decode exactly.
"""

from __future__ import annotations

import copy
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ToonprepError
from . import accessors as acc
from . import container

if TYPE_CHECKING:
    from .document import Document

MESHOPT = "EXT_meshopt_compression"
DRACO = "KHR_draco_mesh_compression"
QUANTIZATION = "KHR_mesh_quantization"
METHODS = ("meshopt", "draco")
_FLOAT = 5126
_UNIT_TOLERANCE = 1e-3  # a custom attribute is a unit vector when every row's length is within this of 1
#: A channel a bake replaced, kept to come back bit for bit when the bake is removed: stored exactly.
_KEPT_EXACT = re.compile(r"_TOONPREP_(?:(?:OUTLINE|MASKS)_ORIGINAL|MASKS_BAKED)_[A-Za-z0-9_]+")


@dataclass(frozen=True)
class Compression:
    """What ``--compress`` asks for. ``method``: ``meshopt`` or ``draco``. ``normal_bits``: unit-vector bits (meshopt
    octahedral filter 2-16, Draco 1-30; default 10). ``float_bits``: meshopt exponential-filter mantissa bits (1-24,
    default 16). ``position_bits``: Draco POSITION quantization (1-30, default 16)."""

    method: str = "meshopt"
    normal_bits: int = 10
    float_bits: int = 16
    position_bits: int = 16

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ToonprepError(f"compression must be one of {', '.join(METHODS)}, not {self.method!r}")
        low, high = (2, 16) if self.method == "meshopt" else (1, 30)
        if not (isinstance(self.normal_bits, int) and low <= self.normal_bits <= high):
            raise ToonprepError(f"--quantize-normal for {self.method} must be {low} to {high} bits")
        if not 1 <= self.float_bits <= 24 or not 1 <= self.position_bits <= 30:
            raise ToonprepError("float bits must be 1 to 24 and position bits 1 to 30")


def normal_bound_degrees(bits: int) -> float:
    """The stated bound on the angle between a unit vector and its meshopt octahedral encoding at ``bits``."""
    return 360.0 / 2.0**bits


def float_bound(bits: int) -> float:
    """The stated bound of the exponential filter: error / largest |component| of the vector."""
    return 2.0 ** (1 - bits)


def compressed_files(doc: Document, path: Path, settings: Compression) -> dict[Path, bytes]:
    """The files saving ``doc`` to ``path`` with compression writes, ``path`` last: a self-contained .glb, or a
    .gltf with one ``<stem>.bin`` (images embedded in it, as in the .glb)."""
    gltf, binary = container.parse_glb(doc.to_glb())
    gltf, binary = compress_layout(gltf, binary or b"", settings)
    if path.suffix.lower() == ".glb":
        return {path: container.build_glb(gltf, binary)}
    from .document import _check_ownership

    gltf["buffers"][0]["uri"] = f"{path.stem}.bin"
    files = {path.parent / f"{path.stem}.bin": binary}
    _check_ownership(path, files)  # a <stem>.bin that is not this output's own is refused, as for plain saves
    return {**files, path: container.dump_json(gltf, indent=2) + b"\n"}


def compress_layout(gltf: dict[str, Any], binary: bytes, settings: Compression) -> tuple[dict[str, Any], bytes]:
    """Compress the meshes of a one-buffer layout (``gltf`` names buffer 0 = ``binary``); returns new json and bytes."""
    gltf = copy.deepcopy(gltf)
    if not gltf.get("meshes"):
        return gltf, binary
    layout = _Layout(gltf, binary)
    if settings.method == "meshopt":
        _encode_meshopt(layout, settings)
    else:
        _encode_draco(layout, settings)
    return layout.finish()


# ------------------------------------------------------------------------------------------------ the layout
class _Layout:
    """The JSON and the one buffer being rewritten: compressed blocks go first, kept views follow unchanged."""

    def __init__(self, gltf: dict[str, Any], binary: bytes):
        self.gltf, self.binary = gltf, binary
        self.blocks: list[tuple[dict[str, Any], dict[str, Any], bytes]] = []  # (gets byteOffset, its view, bytes)
        self.replaced: set[int] = set()  # accessors this encoder replaced: dropped once nothing names them
        self.fallback = 0  # bytes of the meshopt fallback buffer
        self.used: set[str] = set()
        self.pending: dict[int, bytes] = {}  # plain views added here (placed as blocks), by view index

    def view(self, index: int) -> memoryview:
        if index in self.pending:
            return memoryview(self.pending[index])
        view = self.gltf["bufferViews"][index]
        if view.get("buffer", 0) != 0:
            raise ToonprepError(f"bufferView {index} is not in the file's one buffer: cannot compress")
        start = view.get("byteOffset", 0)
        return memoryview(self.binary)[start : start + view["byteLength"]]

    def raw(self, index: int) -> np.ndarray:
        """Accessor ``index`` as stored (integers stay integers, nothing normalized)."""
        accessor = self.gltf["accessors"][index]
        layout = acc.layout_of(accessor)
        stride = self.gltf["bufferViews"][accessor["bufferView"]].get("byteStride") or layout.element_bytes
        return acc.read_elements(
            self.view(accessor["bufferView"]), accessor.get("byteOffset", 0), accessor["count"], stride, layout
        )

    def add_accessor(self, values: np.ndarray, template: dict[str, Any], vertex: bool) -> int:
        """A new plain accessor like ``template`` (type, component type, normalized) holding ``values`` as stored."""
        accessor = {k: template[k] for k in ("componentType", "normalized", "type", "name") if k in template}
        layout = acc.layout_of(accessor)
        stride = acc.element_stride(layout, vertex)
        data = acc.pack_elements(values, layout, stride)
        view: dict[str, Any] = {"buffer": 0, "byteLength": len(data)}
        if stride != layout.element_bytes:
            view["byteStride"] = stride
        self.gltf["bufferViews"].append(view)
        self.pending[len(self.gltf["bufferViews"]) - 1] = data
        self.add_block(data, view)
        accessor.update(bufferView=len(self.gltf["bufferViews"]) - 1, count=len(values))
        if "min" in template or "max" in template:
            accessor["min"], accessor["max"] = acc.value_bounds(values)
        self.gltf["accessors"].append(accessor)
        return len(self.gltf["accessors"]) - 1

    def add_block(self, data: bytes, holder: dict[str, Any], view: dict[str, Any] | None = None) -> None:
        """Bytes to place at the start of buffer 0; ``holder`` (``view``, or its meshopt extension) gets the offset.
        Placed only if the view is still used when the layout is finished."""
        self.blocks.append((holder, holder if view is None else view, data))

    def finish(self) -> tuple[dict[str, Any], bytes]:
        """Drop replaced accessors and views nothing uses any more, place the blocks then the kept views in buffer 0,
        add the fallback buffer."""
        from .document import _accessor_refs, _view_refs, index_compaction

        gltf = self.gltf
        dead_accessors = self.replaced - {value for _, _, value in _accessor_refs(gltf)}
        if dead_accessors:
            renumber = index_compaction(len(gltf["accessors"]), dead_accessors)
            gltf["accessors"] = [a for i, a in enumerate(gltf["accessors"]) if i not in dead_accessors]
            for holder, key, value in list(_accessor_refs(gltf)):
                holder[key] = renumber[value]
        views = gltf.get("bufferViews", [])
        used = {value for _, _, value in _view_refs(gltf)}
        dead = set(range(len(views))) - used
        mapping = index_compaction(len(views), dead)
        for holder, key, value in list(_view_refs(gltf)):
            holder[key] = mapping[value]
        kept = [(i, v) for i, v in enumerate(views) if i not in dead]
        parts: list[bytes] = []
        end = 0
        alive = {id(view) for _, view in kept}
        placed = {id(view) for _, view, _ in self.blocks}
        for holder, view, data in self.blocks:
            if id(view) not in alive:
                continue
            pad = -end % 4
            parts.append(b"\0" * pad)
            holder["byteOffset"] = end + pad
            parts.append(data)
            end += pad + len(data)
        for _, view in kept:
            if MESHOPT in view.get("extensions", {}) or id(view) in placed:
                continue
            old = view.get("byteOffset", 0)
            pad = (old % 4 - end) % 4  # keep each view's alignment phase
            parts.append(b"\0" * pad)
            parts.append(self.binary[old : old + view["byteLength"]])
            end += pad
            view["byteOffset"] = end
            end += view["byteLength"]
            if view["byteOffset"] == 0:
                del view["byteOffset"]
        new_views = [v for _, v in kept]
        if new_views:
            gltf["bufferViews"] = new_views
        elif "bufferViews" in gltf:
            del gltf["bufferViews"]
        binary = b"".join(parts)
        buffers = [{"byteLength": len(binary)}]
        if self.fallback:
            buffers.append({"byteLength": self.fallback, "extensions": {MESHOPT: {"fallback": True}}})
        gltf["buffers"] = buffers
        for name in sorted(self.used):
            for key in ("extensionsUsed", "extensionsRequired"):
                names = gltf.setdefault(key, [])
                if name not in names:
                    names.append(name)
        return gltf, binary


def _mesh_roles(gltf: dict[str, Any]) -> dict[int, str]:
    """Accessor -> role (attribute name, ``target``, ``triangles`` or ``indices``) for accessors only meshes use.

    Accessors that skins, animations or instancing also read, sparse ones, ones without a bufferView, and ones used
    in two different roles are left out (they keep their bytes).
    """
    roles: dict[int, str] = {}
    conflict: set[int] = set()

    def put(index: Any, role: str) -> None:
        if isinstance(index, int):
            if {roles.setdefault(index, role), role} == {"triangles", "indices"}:
                roles[index] = "indices"  # one index buffer drawn as triangles and as something else
            elif roles[index] != role:
                conflict.add(index)

    for mesh in gltf.get("meshes", []):
        for prim in mesh.get("primitives", []):
            for name, index in prim.get("attributes", {}).items():
                put(index, name)
            put(prim.get("indices"), "triangles" if prim.get("mode", 4) == 4 else "indices")
            for target in prim.get("targets", []):
                for name, index in target.items():
                    put(index, name if _KEPT_EXACT.fullmatch(name) else "target")
            adjacency = _extras_entries(prim).get("adjacency")
            if adjacency is not None:
                put(adjacency["accessor"], "indices")
    others = {a for skin in gltf.get("skins", []) for a in [skin.get("inverseBindMatrices")]}
    others |= {s.get(k) for a in gltf.get("animations", []) for s in a.get("samplers", []) for k in ("input", "output")}
    for node in gltf.get("nodes", []):
        others |= set(node.get("extensions", {}).get("EXT_mesh_gpu_instancing", {}).get("attributes", {}).values())
    accessors = gltf.get("accessors", [])
    return {
        i: role
        for i, role in roles.items()
        if i not in conflict
        and i not in others
        and "sparse" not in accessors[i]
        and isinstance(accessors[i].get("bufferView"), int)
        and accessors[i]["count"] > 0
        and (role not in ("triangles", "indices") or accessors[i]["type"] == "SCALAR")
    }


def _extras_entries(prim: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """``primitive.extras.toonprep`` entries that name an accessor: ``adjacency`` (an index buffer) and vertex data
    toonprep keeps (a channel a bake replaced, where a normal layer starts). Others pass through untouched; so do
    accessors only extras name (not compressed)."""
    extras = prim.get("extras")
    entries = extras.get("toonprep") if isinstance(extras, dict) else None
    if not isinstance(entries, dict):
        return {}
    return {k: e for k, e in entries.items() if isinstance(e, dict) and isinstance(e.get("accessor"), int)}


# ------------------------------------------------------------------------------------------------ meshopt
def _encode_meshopt(layout: _Layout, settings: Compression) -> None:
    try:
        import meshopt
    except ImportError:
        raise ToonprepError("--compress meshopt needs the meshopt package (pip install meshopt)") from None
    gltf = layout.gltf
    corner_bound = {  # index buffers whose corner order an adjacency buffer follows: kept exactly
        prim.get("indices") for mesh in gltf["meshes"] for prim in mesh["primitives"] if "adjacency" in
        _extras_entries(prim)}
    for index, role in sorted(_mesh_roles(gltf).items()):
        accessor = gltf["accessors"][index]
        values = layout.raw(index)
        if role in ("triangles", "indices"):
            data, size, mode, stored = _meshopt_indices(meshopt, values, role == "triangles",
                                                        index not in corner_bound)
            component = 5123 if size == 2 else 5125
            filter_name, normalized, stride = "NONE", False, None
        else:
            encoded = _meshopt_attribute(meshopt, accessor, role, values, settings)
            stored, component, normalized, filter_name = encoded
            stride = stored.shape[1]
            data = meshopt.encode_gltf_buffer(stored, "ATTRIBUTES")
            mode, size = "ATTRIBUTES", stride
            decoded = meshopt.decode_gltf_buffer(data, len(stored), stride, "ATTRIBUTES", filter_name)
            if filter_name == "NONE" and not np.array_equal(decoded.reshape(stored.shape), stored):
                raise ToonprepError(f"accessor {index}: meshopt did not give back the data it encoded")
            stored = decoded.reshape(stored.shape)
            _check_bound(index, values, stored, filter_name, settings)
        view: dict[str, Any] = {"buffer": 1, "byteLength": len(stored.reshape(-1).view(np.uint8))}
        view["byteOffset"] = layout.fallback
        layout.fallback += view["byteLength"] + (-view["byteLength"] % 4)
        if stride is not None:
            view["byteStride"] = stride
        view["target"] = acc.TARGET_ELEMENT_ARRAY_BUFFER if mode != "ATTRIBUTES" else acc.TARGET_ARRAY_BUFFER
        ext: dict[str, Any] = {"buffer": 0, "byteLength": len(data), "byteStride": size, "count": len(stored),
                               "mode": mode}
        if filter_name != "NONE":
            ext["filter"] = filter_name
        view["extensions"] = {MESHOPT: ext}
        layout.add_block(data, ext, view)
        gltf["bufferViews"].append(view)
        accessor["bufferView"] = len(gltf["bufferViews"]) - 1
        accessor.pop("byteOffset", None)
        accessor["componentType"] = component
        if normalized:
            accessor["normalized"] = True
        if filter_name == "OCTAHEDRAL":
            layout.used.add(QUANTIZATION)
        if "min" in accessor or "max" in accessor or role == "POSITION":
            typed = _typed(stored, accessor)
            accessor["min"], accessor["max"] = acc.value_bounds(typed)
        layout.used.add(MESHOPT)


def _meshopt_indices(meshopt: Any, values: np.ndarray, triangles: bool, may_turn: bool
                     ) -> tuple[bytes, int, str, np.ndarray]:
    """(encoded bytes, index size, mode, indices as stored). The triangle codec keeps the triangles and their order
    but may start a triangle at another corner (same winding): used where that gives the same indices back, or where
    ``may_turn`` (no adjacency buffer follows the corners) and every triangle is only turned; else the sequence
    codec, exact."""
    size = 2 if values.dtype.itemsize <= 2 else 4
    stored = values.astype(np.uint16 if size == 2 else np.uint32)
    if triangles and len(stored) % 3 == 0:
        data = meshopt.encode_gltf_buffer(stored, "TRIANGLES")
        decoded = meshopt.decode_gltf_buffer(data, len(stored), size, "TRIANGLES")
        if np.array_equal(decoded, stored) or (may_turn and _turned(stored.reshape(-1, 3), decoded.reshape(-1, 3))):
            return data, size, "TRIANGLES", decoded
    data = meshopt.encode_gltf_buffer(stored, "INDICES")
    if not np.array_equal(meshopt.decode_gltf_buffer(data, len(stored), size, "INDICES"), stored):
        raise ToonprepError("meshopt did not give back the indices it encoded")
    return data, size, "INDICES", stored


def _turned(triangles: np.ndarray, other: np.ndarray) -> bool:
    """Whether every row of ``other`` is the same row of ``triangles`` started at one of its corners."""
    return bool(np.all((other == triangles).all(axis=1) | (other == np.roll(triangles, 1, axis=1)).all(axis=1)
                       | (other == np.roll(triangles, 2, axis=1)).all(axis=1)))


def _meshopt_attribute(
    meshopt: Any, accessor: dict[str, Any], role: str, values: np.ndarray, settings: Compression
) -> tuple[np.ndarray, int, bool, str]:
    """(rows of bytes to encode, componentType, normalized, filter) for one vertex attribute or morph target."""
    count = len(values)
    flat = values.reshape(count, -1)
    component = accessor["componentType"]
    if component != _FLOAT or role.startswith("WEIGHTS_") or _KEPT_EXACT.fullmatch(role):
        layout = acc.layout_of(accessor)
        stride = acc.element_stride(layout, True)
        rows = np.frombuffer(acc.pack_elements(values, layout, stride), np.uint8).reshape(count, stride)
        return rows, component, bool(accessor.get("normalized")), "NONE"
    floats = flat.astype(np.float64)
    if _is_unit(role, floats):
        four = np.ones((count, 4), np.float32)
        four[:, :3] = floats[:, :3]
        if floats.shape[1] == 4:
            four[:, 3] = np.where(floats[:, 3] < 0, -1.0, 1.0)
        stride = 4 if settings.normal_bits <= 8 else 8
        rows = meshopt.encode_filter_oct(four, stride, settings.normal_bits)
        return rows.view(np.uint8).reshape(count, stride), 5120 if stride == 4 else 5122, True, "OCTAHEDRAL"
    if role.startswith("COLOR_") and floats.size and floats.min() >= 0.0 and floats.max() <= 1.0:
        codes = acc.quantize_normalized(floats, np.dtype("<u2"))
        layout = acc.layout_of({"componentType": 5123, "type": accessor["type"]})
        stride = acc.element_stride(layout, True)
        rows = np.frombuffer(acc.pack_elements(codes, layout, stride), np.uint8).reshape(count, stride)
        return rows, 5123, True, "NONE"
    finite = np.where(np.isfinite(flat), flat, 0.0).astype(np.float32)
    rows = meshopt.encode_filter_exp(finite, settings.float_bits, "SharedVector")
    return rows.view(np.uint8).reshape(count, -1), _FLOAT, False, "EXPONENTIAL"


def _check_bound(index: int, values: np.ndarray, decoded: np.ndarray, filter_name: str, settings: Compression) -> None:
    """Refuse to write a filtered accessor whose decoded data is outside the stated bound (a guard, never expected)."""
    original = values.reshape(len(values), -1).astype(np.float64)
    if filter_name == "OCTAHEDRAL":
        codes = decoded.view(np.int8 if decoded.shape[1] == 4 else np.int16).reshape(len(values), 4)
        got = np.maximum(codes[:, :3] / float(np.iinfo(codes.dtype).max), -1.0)
        cosine = np.einsum("ij,ij->i", got, original[:, :3]) / np.maximum(
            np.linalg.norm(got, axis=1) * np.linalg.norm(original[:, :3], axis=1), 1e-30)
        error = float(np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0))).max(initial=0.0))
        ok = error <= normal_bound_degrees(settings.normal_bits)
    elif filter_name == "EXPONENTIAL":
        got = decoded.view(np.float32).reshape(original.shape).astype(np.float64)
        finite = np.where(np.isfinite(original), original, 0.0)
        scale = np.abs(finite).max(axis=1, initial=0.0)
        error = float((np.abs(got - finite).max(axis=1, initial=0.0) - float_bound(settings.float_bits) * scale).max(
            initial=0.0))
        ok = error <= 0.0
    else:
        return
    if not ok:
        raise ToonprepError(f"accessor {index}: meshopt's {filter_name.lower()} filter missed its stated bound")


def _is_unit(role: str, floats: np.ndarray) -> bool:
    """NORMAL, TANGENT or a ``_`` attribute whose every row is a unit vector (TANGENT-like w of +-1 in a 4th column);
    one zero, NaN or unnormalized row keeps the whole accessor on the exponential filter, which keeps it as it is."""
    if not (role in ("NORMAL", "TANGENT") or role.startswith("_")) or floats.shape[1] not in (3, 4) or not len(floats):
        return False
    lengths = np.sqrt(np.einsum("ij,ij->i", floats[:, :3], floats[:, :3]))
    unit = bool(np.all(np.abs(lengths - 1.0) <= _UNIT_TOLERANCE))
    return unit and (floats.shape[1] == 3 or bool(np.all(np.abs(np.abs(floats[:, 3]) - 1.0) <= _UNIT_TOLERANCE)))


def _typed(rows: np.ndarray, accessor: dict[str, Any]) -> np.ndarray:
    """Decoded rows of bytes as the accessor's component type (padding columns dropped)."""
    layout = acc.layout_of(accessor)
    if rows.ndim == 1:
        return rows
    data = np.ascontiguousarray(rows).view(np.uint8).reshape(len(rows), -1)
    return acc.read_elements(data.tobytes(), 0, len(rows), data.shape[1], layout)


# ------------------------------------------------------------------------------------------------ draco
def _encode_draco(layout: _Layout, settings: Compression) -> None:
    try:
        import DracoPy
    except ImportError:
        raise ToonprepError("--compress draco needs DracoPy (pip install DracoPy)") from None
    gltf = layout.gltf
    roles = _mesh_roles(gltf)
    for m, mesh in enumerate(gltf["meshes"]):
        for p, prim in enumerate(mesh["primitives"]):
            if prim.get("mode", 4) != 4:
                continue  # strips, fans, lines and points stay uncompressed
            where = f"mesh {m} primitive {p}"
            attributes = prim.get("attributes", {})
            if "POSITION" not in attributes:
                continue
            for name, index in attributes.items():
                if index not in roles:
                    raise ToonprepError(f"{where}: Draco cannot carry {name} (sparse, shared with a skin or animation, "
                                        f"or without data); use --compress meshopt")
                if gltf["accessors"][index]["componentType"] in (5120, 5122):
                    raise ToonprepError(f"{where}: Draco (DracoPy) cannot carry the signed-integer attribute {name}; "
                                        f"use --compress meshopt")
            if "indices" in prim and prim["indices"] not in roles:
                raise ToonprepError(f"{where}: Draco cannot carry its sparse or shared index buffer")
            _own_accessors(gltf, prim, layout.replaced)
            _drop_unused_vertices(layout, prim)
            _draco_primitive(DracoPy, layout, prim, where, settings)
    layout.used.add(DRACO)


def _own_accessors(gltf: dict[str, Any], prim: dict[str, Any], replaced: set[int]) -> None:
    """A Draco primitive decodes its own copy of its data: its attribute and index accessors become copies, the
    originals are marked ``replaced`` (kept while another primitive, Draco'd or not, still names them)."""
    accessors = gltf["accessors"]
    slots = [(prim["attributes"], name) for name in prim["attributes"]]
    slots += [(prim, "indices")] if "indices" in prim else []
    copies: dict[int, int] = {}
    for holder, key in slots:
        replaced.add(holder[key])
        accessors.append(copy.deepcopy(accessors[holder[key]]))
        copies[holder[key]] = holder[key] = len(accessors) - 1
    for entry in _extras_entries(prim).values():  # extras naming the primitive's NORMAL keep naming it
        entry["accessor"] = copies.get(entry["accessor"], entry["accessor"])


def _drop_unused_vertices(layout: _Layout, prim: dict[str, Any]) -> None:
    """Give a primitive that uses only some of its vertices (one vertex buffer shared by several primitives) new
    accessors with just those, in their order: attributes, morph targets, indices, and what extras name (adjacency
    renumbered, vertex data kept in extras cut to the same rows). Draco keeps every vertex it is given, so each
    primitive would carry the whole buffer."""
    from .document import Document

    gltf = layout.gltf
    accessors = gltf["accessors"]
    attributes = prim["attributes"]
    count = accessors[attributes["POSITION"]]["count"]
    faces = layout.raw(prim["indices"]).astype(np.int64) if "indices" in prim else np.arange(count)
    used = np.unique(faces)
    if len(used) == count:
        return
    renumber = np.zeros(count, np.int64)
    renumber[used] = np.arange(len(used))
    layout.replaced |= {*attributes.values(), *(i for t in prim.get("targets", []) for i in t.values())}
    layout.replaced |= {prim["indices"]} if "indices" in prim else set()
    subset: dict[int, int] = {}
    for name, index in list(attributes.items()):
        subset[index] = attributes[name] = layout.add_accessor(layout.raw(index)[used], accessors[index], vertex=True)
    reader = Document(gltf, [layout.binary], Path("."))
    reader._owned = {}
    for target in prim.get("targets", []):
        for name, index in list(target.items()):
            values = reader.read_accessor(index)[used].astype(np.float32)
            template = {"componentType": _FLOAT, "type": accessors[index]["type"], "min": 0}
            target[name] = layout.add_accessor(values, template, vertex=True)
    if "indices" in prim:
        index = prim["indices"]
        prim["indices"] = layout.add_accessor(renumber[faces].astype(acc.layout_of(accessors[index]).dtype),
                                              accessors[index], vertex=False)
    for key, entry in _extras_entries(prim).items():
        index = entry["accessor"]
        if index in subset:  # the primitive's own attribute
            entry["accessor"] = subset[index]
            continue
        layout.replaced.add(index)
        if key == "adjacency":
            values = layout.raw(index)
            entry["accessor"] = layout.add_accessor(renumber[values].astype(values.dtype), accessors[index],
                                                    vertex=False)
        elif accessors[index]["count"] == count:  # vertex data kept in extras: the same rows as the vertices
            plain = "bufferView" in accessors[index] and "sparse" not in accessors[index]
            values = layout.raw(index) if plain else reader.read_accessor(index).astype(np.float32)
            template = accessors[index] if plain else {"componentType": _FLOAT, "type": accessors[index]["type"]}
            entry["accessor"] = layout.add_accessor(values[used], template, vertex=True)


def _draco_primitive(DracoPy: Any, layout: _Layout, prim: dict[str, Any], where: str, settings: Compression) -> None:
    """Encode one primitive as a Draco block: reordered for Draco's best ratio where nothing depends on the vertex
    and triangle order (no morph targets, nothing in extras but the primitive's own attributes) and the result checks
    out corner by corner, else with the order kept; checked against the bounds either way."""
    gltf = layout.gltf
    accessors = gltf["accessors"]
    attributes = prim["attributes"]
    positions = layout.raw(attributes["POSITION"]).astype(np.float64)
    count = len(positions)
    faces = layout.raw(prim["indices"]).astype(np.int64) if "indices" in prim else np.arange(count)
    faces = faces[: len(faces) - len(faces) % 3].reshape(-1, 3)
    normals = layout.raw(attributes["NORMAL"]).astype(np.float64) if "NORMAL" in attributes else None
    generic: dict[int, np.ndarray] = {}
    ids: dict[str, int] = {}
    for k, (name, index) in enumerate(sorted(attributes.items())):
        if name not in ("POSITION", "NORMAL"):
            generic[100 + k] = np.ascontiguousarray(layout.raw(index).reshape(count, -1))
            ids[name] = 100 + k
    grid = _DracoGrid(positions, settings.position_bits)
    own = set(attributes.values())
    referenced = any(e["accessor"] not in own for e in _extras_entries(prim).values())  # order-bound data
    result = None
    if not prim.get("targets") and not referenced:
        data, decoded = _draco_round_trip(DracoPy, positions, faces, normals, generic, grid, settings, False, where)
        result = _draco_match(positions, faces, generic, decoded, grid, data)
        if result is not None and _normal_error(normals, decoded, result[2], result[3]) > normal_bound_degrees(
                settings.normal_bits):
            result = None  # corners paired wrongly (copies of one triangle with different normals): keep order
    if result is None:
        data, decoded = _draco_round_trip(DracoPy, positions, faces, normals, generic, grid, settings, True, where)
        out_faces = np.asarray(decoded.faces, np.int64).reshape(-1, 3)
        exact = len(np.asarray(decoded.points)) == count and np.array_equal(out_faces, faces) and all(
            np.array_equal(np.asarray(decoded.get_attribute_by_unique_id(u)["data"]).reshape(v.shape), v)
            for u, v in generic.items())
        if not exact:
            raise ToonprepError(f"{where}: Draco did not give back its vertices, triangles or attributes exactly; "
                                f"use --compress meshopt")
        result = (data, decoded, np.arange(count), np.arange(count))
    data, decoded, before, after = result
    out_points = np.asarray(decoded.points, np.float64).reshape(-1, 3)
    kept = len(out_points)
    if _normal_error(normals, decoded, before, after) > normal_bound_degrees(settings.normal_bits):
        raise ToonprepError(f"{where}: Draco's NORMAL quantization missed its stated bound; use --compress meshopt")
    for attribute in decoded.attributes:
        if attribute["attribute_type"] == 0:
            ids["POSITION"] = attribute["unique_id"]
        elif attribute["attribute_type"] == 1 and normals is not None:
            ids["NORMAL"] = attribute["unique_id"]
    for name, index in attributes.items():
        accessor = accessors[index]
        accessor["count"] = kept
        if "min" in accessor or "max" in accessor or name == "POSITION":
            values = np.asarray(decoded.get_attribute_by_unique_id(ids[name])["data"])
            accessor["min"], accessor["max"] = acc.value_bounds(
                values.astype(acc.layout_of(accessor).dtype).reshape(kept, -1))
    for index in list(attributes.values()) + ([prim["indices"]] if "indices" in prim else []):
        accessors[index].pop("bufferView", None)
        accessors[index].pop("byteOffset", None)
    if "indices" not in prim:  # Draco always stores triangles: give the primitive an index accessor
        accessors.append({"componentType": 5125 if kept > 65535 else 5123, "count": faces.size, "type": "SCALAR"})
        prim["indices"] = len(accessors) - 1
    else:
        accessors[prim["indices"]]["count"] = faces.size
    view = {"buffer": 0, "byteLength": len(data)}
    gltf["bufferViews"].append(view)
    extension = {"bufferView": len(gltf["bufferViews"]) - 1, "attributes": {n: ids[n] for n in sorted(ids)}}
    prim.setdefault("extensions", {})[DRACO] = extension
    layout.add_block(data, view)


def _normal_error(normals: np.ndarray | None, decoded: Any, before: np.ndarray, after: np.ndarray) -> float:
    """Largest angle (degrees) between original unit NORMALs ``before`` and decoded ones ``after`` (0 without)."""
    if normals is None:
        return 0.0
    got = np.asarray(decoded.normals, np.float64).reshape(-1, 3)[after]
    want = normals[before]
    cosine = np.einsum("ij,ij->i", got, want) / np.maximum(
        np.linalg.norm(got, axis=1) * np.linalg.norm(want, axis=1), 1e-30)
    unit = np.abs(np.linalg.norm(want, axis=1) - 1.0) <= _UNIT_TOLERANCE
    return float(np.degrees(np.arccos(np.clip(cosine[unit], -1.0, 1.0))).max(initial=0.0))


@dataclass(frozen=True)
class _DracoGrid:
    """Draco's POSITION quantization grid, given explicitly so that a vertex's grid cell can be recomputed."""

    origin: np.ndarray
    extent: float
    bits: int

    def __init__(self, positions: np.ndarray, bits: int):
        origin = positions.min(axis=0) if len(positions) else np.zeros(3)
        extent = float(np.ptp(positions, axis=0).max()) if len(positions) else 0.0
        object.__setattr__(self, "origin", origin.astype(np.float32).astype(np.float64))
        object.__setattr__(self, "extent", extent if extent > 0 else 1.0)
        object.__setattr__(self, "bits", bits)

    def cells(self, positions: np.ndarray) -> np.ndarray:
        """(n, 3) int64 grid cell of each position."""
        step = self.extent / ((1 << self.bits) - 1)
        return np.floor((positions - self.origin) / step + 0.5).astype(np.int64)


def _draco_round_trip(DracoPy: Any, positions: np.ndarray, faces: np.ndarray, normals: np.ndarray | None,
                      generic: dict[int, np.ndarray], grid: _DracoGrid, settings: Compression, keep_order: bool,
                      where: str) -> tuple[bytes, Any]:
    try:
        data = DracoPy.encode(
            positions, faces.astype(np.uint32), quantization_bits=settings.position_bits, compression_level=7,
            quantization_range=grid.extent, quantization_origin=grid.origin.tolist(), preserve_order=keep_order,
            normals=normals, normal_quantization_bits=settings.normal_bits if normals is not None else None,
            generic_attributes=generic or None,
        )
        return data, DracoPy.decode(data)
    except Exception as err:  # DracoPy raises its own types
        raise ToonprepError(f"{where}: Draco cannot encode it ({err})") from None


def _draco_match(positions: np.ndarray, faces: np.ndarray, generic: dict[int, np.ndarray], decoded: Any,
                 grid: _DracoGrid, data: bytes) -> tuple[bytes, Any, np.ndarray, np.ndarray] | None:
    """``(data, decoded, original vertex, decoded vertex)`` per corner when the reordered result holds the same
    triangles (same winding; any order and rotation) of the same corners, else None. A decoded vertex stands for the
    original vertices within half a grid step (plus float slack) whose other attributes are equal bit for bit;
    they must all be copies of one vertex (same position bits and attributes), which Draco may have merged."""
    from scipy.spatial import cKDTree

    out_points = np.asarray(decoded.points, np.float64).reshape(-1, 3)
    out_faces = np.asarray(decoded.faces, np.int64).reshape(-1, 3)
    if out_faces.shape != faces.shape or not len(out_points):
        return None

    def rows(values: list[np.ndarray], n: int) -> np.ndarray:
        parts = [np.ascontiguousarray(v).reshape(n, -1).view(np.uint8).reshape(n, -1) for v in values]
        return np.concatenate(parts, axis=1) if parts else np.zeros((n, 0), np.uint8)

    try:
        attributes = rows([v for v in generic.values()], len(positions))
        out_attributes = rows([np.asarray(decoded.get_attribute_by_unique_id(u)["data"]).astype(v.dtype)
                               for u, v in generic.items()], len(out_points))
    except (ValueError, TypeError):
        return None
    _, copies = np.unique(np.concatenate([positions.astype(np.float32).view(np.uint8).reshape(len(positions), -1),
                                          attributes], axis=1), axis=0, return_inverse=True)
    copies = copies.reshape(-1)  # original vertex -> which vertex it is a copy of
    step = grid.extent / ((1 << grid.bits) - 1)
    candidates = cKDTree(positions).query_ball_point(out_points, 0.51 * step + 1e-6 * grid.extent, p=np.inf)
    counts = np.fromiter((len(c) for c in candidates), dtype=np.int64, count=len(out_points))
    if not counts.all():
        return None
    near = np.concatenate([np.asarray(c, dtype=np.int64) for c in candidates])
    owner = np.repeat(np.arange(len(out_points)), counts)
    same = (attributes[near] == out_attributes[owner]).all(axis=1)
    low = np.full(len(out_points), np.iinfo(np.int64).max)
    high = np.full(len(out_points), -1)
    np.minimum.at(low, owner[same], copies[near[same]])
    np.maximum.at(high, owner[same], copies[near[same]])
    if (high < 0).any() or (low != high).any():  # no original, or originals that are not copies of one vertex
        return None
    source = high
    original, packed = _canonical(copies[faces], faces), _canonical(source[out_faces], out_faces)
    if not np.array_equal(original[0], packed[0]):
        return None
    return data, decoded, original[1].reshape(-1), packed[1].reshape(-1)


def _canonical(keys: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Triangles (as corner keys, and as vertices) rotated to start at their smallest key, then sorted."""
    turn = (np.argmin(keys, axis=1)[:, None] + np.arange(3)) % 3
    keys, faces = np.take_along_axis(keys, turn, 1), np.take_along_axis(faces, turn, 1)
    order = np.lexsort(keys.T[::-1])
    return keys[order], faces[order]
