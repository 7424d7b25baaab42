"""Decoding compressed glTF input on load: KHR_draco_mesh_compression (DracoPy), EXT_meshopt_compression (meshopt).

Decoded data goes into new owned buffer views, the extension is removed from the file, and a note tells the user
that the output is uncompressed unless the command is given ``--compress`` (see docs/compression.md for which
downstream tools keep which toon channel).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ToonprepError
from . import accessors as acc

if TYPE_CHECKING:
    from .document import Document

DRACO = "KHR_draco_mesh_compression"
MESHOPT = "EXT_meshopt_compression"
RECOMPRESS = (
    "the output is uncompressed unless you pass --compress meshopt|draco, which keeps every toon channel "
    "(docs/compression.md: which downstream tools keep which channel)"
)


def decode_compression(doc: Document) -> None:
    """Decode every Draco primitive and meshopt buffer view of ``doc`` in place."""
    if any(MESHOPT in v.get("extensions", {}) for v in doc.json.get("bufferViews", [])):
        _decode_meshopt(doc)
    if any(DRACO in p.get("extensions", {}) for m in doc.json.get("meshes", []) for p in m.get("primitives", [])):
        _decode_draco(doc)


def _strip(holder: dict[str, Any], name: str) -> None:
    extensions = holder.get("extensions", {})
    extensions.pop(name, None)
    if not extensions and "extensions" in holder:
        del holder["extensions"]


def _decode_draco(doc: Document) -> None:
    try:
        import DracoPy
    except ImportError:
        raise ToonprepError("the file uses Draco compression: install DracoPy (pip install DracoPy)") from None
    accessors = doc.json.get("accessors", [])
    draco_views: set[int] = set()
    for m, mesh in enumerate(doc.json.get("meshes", [])):
        for p, prim in enumerate(mesh.get("primitives", [])):
            ext = prim.get("extensions", {}).get(DRACO)
            if ext is None:
                continue
            where = f"mesh {m} primitive {p}"
            view = ext.get("bufferView")
            if not isinstance(view, int) or not 0 <= view < len(doc.json.get("bufferViews", [])):
                raise ToonprepError(f"{where}: Draco extension names a missing bufferView")
            try:
                decoded = DracoPy.decode(bytes(doc.view_bytes(view)))
            except Exception as err:  # DracoPy raises its own types for corrupt data
                raise ToonprepError(f"{where}: Draco data cannot be decoded ({err})") from None
            draco_views.add(view)
            for name, unique_id in ext.get("attributes", {}).items():
                attribute = decoded.get_attribute_by_unique_id(unique_id)
                if attribute is None or name not in prim.get("attributes", {}):
                    raise ToonprepError(f"{where}: Draco attribute {name} (id {unique_id}) is missing")
                _fill(doc, accessors, prim["attributes"][name], np.asarray(attribute["data"]), where, name)
            if "indices" in prim:
                faces = np.asarray(decoded.faces).reshape(-1)
                _fill(doc, accessors, prim["indices"], faces, where, "indices")
            _strip(prim, DRACO)
    _remove_unreferenced(doc, draco_views)
    doc.drop_extension(DRACO)
    doc.notes.append(f"decoded {DRACO}: {RECOMPRESS}")


def _fill(
    doc: Document, accessors: list[dict[str, Any]], index: int, values: np.ndarray, where: str, name: str
) -> None:
    accessor = accessors[index]
    layout = acc.layout_of(accessor)
    if values.size != accessor["count"] * layout.components:
        raise ToonprepError(
            f"{where}: Draco {name} has {values.shape[0]} values, accessor {index} expects {accessor['count']}"
        )
    values = values.reshape(accessor["count"], *layout.shape)
    if accessor.get("normalized") and values.dtype.kind == "f" and layout.dtype.kind in "iu":
        values = acc.quantize_normalized(values, layout.dtype)
    vertex = name != "indices"
    stride = acc.element_stride(layout, vertex)
    data = acc.pack_elements(values.astype(layout.dtype), layout, stride)
    target = acc.TARGET_ARRAY_BUFFER if vertex else acc.TARGET_ELEMENT_ARRAY_BUFFER
    accessor["bufferView"] = doc.add_buffer_view(
        data, target=target, byte_stride=stride if stride != layout.element_bytes else None
    )
    accessor.pop("byteOffset", None)
    if "min" in accessor or "max" in accessor:  # quantized decoding moves the bounds slightly
        accessor["min"], accessor["max"] = acc.value_bounds(values.astype(layout.dtype))


def _decode_meshopt(doc: Document) -> None:
    try:
        import meshopt
    except ImportError:
        raise ToonprepError("the file uses EXT_meshopt_compression: install meshopt (pip install meshopt)") from None
    from .document import OWNED

    for i, view in enumerate(doc.json["bufferViews"]):
        ext = view.get("extensions", {}).get(MESHOPT)
        if ext is None:
            continue
        try:
            b, offset, length = ext["buffer"], ext.get("byteOffset", 0), ext["byteLength"]
            count, stride = ext["count"], ext["byteStride"]
            source = doc.buffers[b][offset : offset + length]
            if len(source) != length:
                raise ToonprepError(f"bufferView {i}: meshopt data reads past the end of buffer {b}")
            decoded = meshopt.decode_gltf_buffer(bytes(source), count, stride, ext["mode"], ext.get("filter", "NONE"))
        except ToonprepError:
            raise
        except Exception as err:
            raise ToonprepError(f"bufferView {i}: meshopt data cannot be decoded ({err})") from None
        data = np.ascontiguousarray(decoded).tobytes()
        if len(data) != view["byteLength"]:
            raise ToonprepError(
                f"bufferView {i}: meshopt data decodes to {len(data)} bytes, expected {view['byteLength']}"
            )
        doc._owned[i] = data
        view["name"] = OWNED
        _strip(view, MESHOPT)
    fallbacks = [
        b
        for b, buffer in enumerate(doc.json.get("buffers", []))
        if buffer.get("extensions", {}).get(MESHOPT, {}).get("fallback")
    ]
    for view in doc.json["bufferViews"]:
        if view["buffer"] in fallbacks:
            view["buffer"] = 0
    for b in reversed(fallbacks):
        doc._remove_buffer(b)
    doc.drop_extension(MESHOPT)
    doc.notes.append(f"decoded {MESHOPT}: {RECOMPRESS}")


def _remove_unreferenced(doc: Document, candidates: set[int]) -> None:
    from .document import _view_refs

    used = {value for _, _, value in _view_refs(doc.json)}
    doc.remove_buffer_views(candidates - used)
