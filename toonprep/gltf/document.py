"""The lossless glTF 2.0 document.

A :class:`Document` owns the glTF JSON as plain dicts and lists, the bytes of every buffer exactly as read, and
the bytes of the buffer views toonprep itself adds ("owned" views, named ``"toonprep"``). Bytes are never changed
in place: a buffer or an owned view is ``bytes`` or a read-only ``memoryview`` (a .glb's BIN chunk and the owned
views lifted out of it are views of the file's bytes, not copies), replaced whole when it changes. Loading and saving
with no edit gives equal JSON and, for .glb, the same BIN bytes. New data never rewrites existing bytes: owned
views are appended after the original data when saving. Accessors added since load that hold the same content are
written once (primitives that share vertex accessors get one new accessor, not one copy each). Owned views and
accessors that nothing references any more are dropped on save, and a file written by toonprep has its owned views
lifted back out on load, so running a step twice gives the same file as running it once.
"""

from __future__ import annotations

import contextlib
import copy
import json
import os
import urllib.parse
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import __version__
from ..errors import ToonprepError
from . import accessors as acc
from . import container
from .atomic import merge_outputs, write_atomic, write_files_atomic  # noqa: F401  (write_atomic: re-exported)

if TYPE_CHECKING:
    from .encode_compressed import Compression
    from .primitives import Primitive

OWNED = "toonprep"
#: Key in the first owned view's ``extras.toonprep``: the byteLength its buffer declared before toonprep appended to
#: it (only where that differs from the view's offset, e.g. 118342 padded to 118344), so lifting restores it exactly.
HOST_LENGTH = "hostByteLength"
#: Extensions whose presence in ``extensionsRequired`` toonprep can honour (decode or pass through untouched).
SUPPORTED_REQUIRED = {
    "KHR_draco_mesh_compression",
    "EXT_meshopt_compression",
    "KHR_mesh_quantization",
    "KHR_texture_transform",
    "KHR_texture_basisu",
    "EXT_texture_webp",
    "EXT_texture_avif",
    "KHR_materials_unlit",
    "KHR_materials_emissive_strength",
    "KHR_materials_pbrSpecularGlossiness",
    "KHR_lights_punctual",
    "EXT_mesh_gpu_instancing",
}
DEFAULT_SIZE_LIMIT = 4 << 30


class Document:
    """A glTF asset: ``json`` (plain dicts), buffer bytes, owned views, and where it came from."""

    def __init__(self, gltf: dict[str, Any], buffers: list[bytes | memoryview], base_dir: Path,
                 source: Path | None = None):
        self.json: dict[str, Any] = gltf
        self.buffers: list[bytes | memoryview] = buffers  # read-only, never changed in place
        self.base_dir = base_dir
        self.source = source
        self.allow_outside = False
        self.from_glb = False  # read from a GLB (its data-URI images stay as they are in a GLB output)
        self.notes: list[str] = []  # things the user should hear about (decoded compression, ...)
        self._owned: dict[int, bytes | memoryview] = {}
        self._added: list[dict[str, Any]] = []  # the accessor dicts add_accessor made (merged on save when equal)

    def __deepcopy__(self, memo: dict[int, Any]) -> Document:
        """A copy whose JSON and notes are copied; buffers and owned views are shared, as they are immutable
        (read-only views cannot be copied by :mod:`copy`, and need not be)."""
        clone = object.__new__(type(self))
        memo[id(self)] = clone
        for name, value in vars(self).items():
            if name == "buffers":
                value = list(value)
            elif name == "_owned":
                value = dict(value)
            else:
                value = copy.deepcopy(value, memo)
            setattr(clone, name, value)
        return clone

    # ----------------------------------------------------------------------------------------------- loading
    @classmethod
    def load(cls, path: str | os.PathLike[str], *, allow_outside: bool = False) -> Document:
        """Load a .glb or .gltf file; any problem with the input is a :class:`ToonprepError`."""
        path = Path(path)
        try:
            data = path.read_bytes()
        except OSError as err:
            raise ToonprepError(f"cannot read {str(path)!r}: {err.strerror}") from None
        if not data:
            raise ToonprepError(f"{path.name} is empty: not a glTF file")
        binary = None
        if data[:4] == container.GLB_MAGIC:
            gltf, binary = container.parse_glb(memoryview(data))  # the BIN chunk: a view of the file, no copy
        elif data.lstrip()[:1] == b"{" or data[:3] == b"\xef\xbb\xbf":
            gltf = container.parse_json(data)
        else:
            raise ToonprepError(f"{path.name} is not a glTF file (neither GLB magic nor JSON)")
        doc = cls(gltf, [], path.parent, path)
        doc.allow_outside = allow_outside
        doc.from_glb = binary is not None or data[:4] == container.GLB_MAGIC
        doc._check_structure()
        doc._load_buffers(binary, limit=max(DEFAULT_SIZE_LIMIT, 4 * len(data)))
        doc._check_views_and_accessors(file_size=len(data))
        doc._lift_owned_views()
        from .compression import decode_compression

        decode_compression(doc)
        doc._note_untriangulated()
        return doc

    def _note_untriangulated(self) -> None:
        """Points and lines primitives (except toonprep's own edge lines) are passed over by the steps: say so."""
        found = [
            f"mesh {m} primitive {p}"
            for m, mesh in enumerate(self.json.get("meshes", []))
            if not (isinstance(mesh.get("extras"), dict) and OWNED in mesh["extras"])
            for p, prim in enumerate(mesh["primitives"])
            if prim.get("mode", 4) not in (4, 5, 6)
        ]
        if found:
            listed = ", ".join(found[:3]) + (f" and {len(found) - 3} more" if len(found) > 3 else "")
            self.notes.append(f"{len(found)} points/lines primitive(s) ({listed}): the geometry steps pass over them")

    def _check_structure(self) -> None:
        from .checks import check_structure

        check_structure(self.json)
        unsupported = sorted(set(self.json.get("extensionsRequired", [])) - SUPPORTED_REQUIRED)
        if unsupported:
            raise ToonprepError(f"the file requires extension(s) toonprep cannot honour: {', '.join(unsupported)}")

    def _load_buffers(self, binary: memoryview | None, limit: int) -> None:
        for i, buffer in enumerate(self.json.get("buffers", [])):
            declared = buffer.get("byteLength")
            if not isinstance(declared, int) or declared < 0:
                raise ToonprepError(f"buffer {i} has no valid byteLength")
            uri = buffer.get("uri")
            if uri is None:
                if i != 0 or binary is None:
                    if buffer.get("extensions", {}).get("EXT_meshopt_compression", {}).get("fallback"):
                        self.buffers.append(b"")  # placeholder; only compressed views point at it
                        continue
                    raise ToonprepError(f"buffer {i} has no uri and there is no GLB BIN chunk for it")
                data = binary
            else:
                if not isinstance(uri, str):
                    raise ToonprepError(f"buffer {i} uri must be a string")
                data = container.read_uri(uri, self.base_dir, self.allow_outside, limit)
            if declared > len(data):
                raise ToonprepError(f"buffer {i} declares {declared} bytes but only {len(data)} are present")
            self.buffers.append(data)

    def _check_views_and_accessors(self, file_size: int) -> None:
        views = self.json.get("bufferViews", [])
        for i, view in enumerate(views):
            b, offset, length = view.get("buffer"), view.get("byteOffset", 0), view.get("byteLength")
            if not isinstance(b, int) or not 0 <= b < len(self.buffers):
                raise ToonprepError(f"bufferView {i} names buffer {b!r}, which does not exist")
            if not isinstance(length, int) or not isinstance(offset, int) or offset < 0 or length < 0:
                raise ToonprepError(f"bufferView {i} has an invalid byteOffset or byteLength")
            compressed = "EXT_meshopt_compression" in view.get("extensions", {})
            declared = self.json["buffers"][b]["byteLength"]  # glTF: a view lies within its buffer's byteLength
            if not compressed and offset + length > min(declared, len(self.buffers[b])):
                raise ToonprepError(f"bufferView {i} reads past the end of buffer {b}" + (
                    f" (its byteLength is {declared}, though {len(self.buffers[b])} bytes are there)"
                    if offset + length <= len(self.buffers[b]) else ""))
        zero_limit = max(64 << 20, 64 * file_size)
        for i, accessor in enumerate(self.json.get("accessors", [])):
            self._check_accessor(i, accessor, views, zero_limit)

    def _check_accessor(self, i: int, accessor: dict[str, Any], views: list[Any], zero_limit: int) -> None:
        layout = acc.layout_of(accessor)
        count = accessor.get("count")
        if not isinstance(count, int) or count < 0:
            raise ToonprepError(f"accessor {i} has an invalid count")
        view_index = accessor.get("bufferView")
        if view_index is None:
            if count * layout.element_bytes > zero_limit:
                raise ToonprepError(f"accessor {i} declares {count} elements, far more than the file can hold")
        else:
            if not isinstance(view_index, int) or not 0 <= view_index < len(views):
                raise ToonprepError(f"accessor {i} names bufferView {view_index!r}, which does not exist")
            view = views[view_index]
            stride = view.get("byteStride") or layout.element_bytes
            offset = accessor.get("byteOffset", 0)
            needed = offset + (stride * (count - 1) + layout.element_bytes if count else 0)
            if needed > view.get("byteLength", 0):
                raise ToonprepError(f"accessor {i} reads past the end of bufferView {view_index}")
        sparse = accessor.get("sparse")
        if sparse is not None:
            scount = sparse.get("count")
            if not isinstance(scount, int) or not 0 < scount <= count:
                raise ToonprepError(f"accessor {i} has an invalid sparse count")
            for part, size in (("indices", None), ("values", layout.element_bytes)):
                ref = sparse.get(part, {})
                v = ref.get("bufferView")
                if not isinstance(v, int) or not 0 <= v < len(views):
                    raise ToonprepError(f"accessor {i} sparse {part} names a missing bufferView")
                if size is None:
                    ctype = ref.get("componentType")
                    if ctype not in (5121, 5123, 5125):
                        raise ToonprepError(f"accessor {i} sparse indices have invalid componentType {ctype!r}")
                    size = acc.COMPONENT_DTYPES[ctype].itemsize
                if ref.get("byteOffset", 0) + scount * size > views[v].get("byteLength", 0):
                    raise ToonprepError(f"accessor {i} sparse {part} read past the end of bufferView {v}")
            if "EXT_meshopt_compression" not in views[sparse["indices"]["bufferView"]].get("extensions", {}):
                self._sparse_positions(i, sparse, count)  # on load, so that no command carries bad ones on

    def _lift_owned_views(self) -> None:
        """Take the bytes of views a previous toonprep run wrote out of their buffer, and drop its buffer. The
        lifted views and the buffer left are views of the bytes read (no copy)."""
        views = self.json.get("bufferViews", [])
        owned = [i for i, v in enumerate(views) if v.get("name") == OWNED]
        for i in owned:
            self._owned[i] = self.view_bytes(i)
        for b in range(len(self.buffers)):
            mine = [views[i] for i in owned if views[i]["buffer"] == b]
            if not mine:
                continue
            start = min(v.get("byteOffset", 0) for v in mine)
            others_end = max(
                (
                    v.get("byteOffset", 0) + v["byteLength"]
                    for v in views
                    if v.get("name") != OWNED and v["buffer"] == b
                ),
                default=0,
            )
            if others_end <= start:
                self.buffers[b] = memoryview(self.buffers[b])[:start]
                buffer = self.json["buffers"][b]
                buffer["byteLength"] = min(buffer["byteLength"], start)  # what is left once the views are lifted
                for view in mine:  # the length the buffer declared before toonprep padded and appended to it
                    length = view.get("extras", {}).get(OWNED, {}).get(HOST_LENGTH)
                    if isinstance(length, int) and 0 <= length <= buffer["byteLength"]:
                        buffer["byteLength"] = length
        toonprep_buffers = [  # toonprep's own buffer, or one left empty: nothing else lives there
            b
            for b, buffer in enumerate(self.json.get("buffers", []))
            if (buffer.get("name") == OWNED or not self.buffers[b])
            and all(v.get("name") == OWNED for v in views if v["buffer"] == b)
        ]
        for i in owned:  # owned views are placed anew when saving; until then they name no real buffer
            views[i]["buffer"] = 0
            extras = views[i].get("extras")
            if isinstance(extras, dict) and list(extras) == [OWNED] and list(extras[OWNED]) == [HOST_LENGTH]:
                del views[i]["extras"]  # read above; placing the views writes it again where it applies
        for b in reversed(toonprep_buffers):
            self._remove_buffer(b)

    # ----------------------------------------------------------------------------------------------- reading
    def view_bytes(self, index: int) -> memoryview:
        """The bytes of bufferView ``index`` (owned views included)."""
        if index in self._owned:
            return memoryview(self._owned[index])
        view = self.json["bufferViews"][index]
        data = self.buffers[view["buffer"]]
        offset = view.get("byteOffset", 0)
        return memoryview(data)[offset : offset + view["byteLength"]]

    def read_accessor(self, index: int) -> np.ndarray:
        """Decode accessor ``index`` to a new numpy array (see :mod:`toonprep.gltf.accessors` for conventions)."""
        accessors = self.json.get("accessors", [])
        if not isinstance(index, int) or not 0 <= index < len(accessors):
            raise ToonprepError(f"accessor {index!r} does not exist")
        accessor = accessors[index]
        layout = acc.layout_of(accessor)
        count = accessor["count"]
        view_index = accessor.get("bufferView")
        if view_index is None:
            values = np.zeros((count, *layout.shape), dtype=layout.dtype)
        else:
            stride = self.json["bufferViews"][view_index].get("byteStride") or layout.element_bytes
            try:
                values = acc.read_elements(
                    self.view_bytes(view_index), accessor.get("byteOffset", 0), count, stride, layout
                )
            except ToonprepError as err:
                raise ToonprepError(f"accessor {index} {err}") from None
        sparse = accessor.get("sparse")
        if sparse is not None:
            values = self._apply_sparse(index, values, sparse, layout)
        if accessor.get("normalized") and layout.dtype.kind in "iu":
            return acc.normalize_to_float(values)
        return values

    def _sparse_positions(self, index: int, sparse: dict[str, Any], count: int) -> np.ndarray:
        """The sparse indices of accessor ``index`` (``count`` elements), checked (in range, strictly increasing)."""
        from .checks import check_sparse_indices

        ind = sparse["indices"]
        dtype = acc.COMPONENT_DTYPES[ind["componentType"]]
        layout = acc.Layout(dtype, (), dtype.itemsize, dtype.itemsize)
        positions = acc.read_elements(
            self.view_bytes(ind["bufferView"]), ind.get("byteOffset", 0), sparse["count"], dtype.itemsize, layout
        ).astype(np.int64)
        check_sparse_indices(index, positions, count)
        return positions

    def _apply_sparse(self, index: int, values: np.ndarray, sparse: dict[str, Any], layout: acc.Layout) -> np.ndarray:
        count = sparse["count"]
        positions = self._sparse_positions(index, sparse, values.shape[0])
        val = sparse["values"]
        replacement = acc.read_elements(
            self.view_bytes(val["bufferView"]), val.get("byteOffset", 0), count, layout.element_bytes, layout
        )
        values = values.copy()
        values[positions] = replacement
        return values

    def image_bytes(self, index: int) -> tuple[bytes, str | None]:
        """The encoded bytes and mime type of image ``index`` (buffer view, data URI or file)."""
        image = self.json["images"][index]
        if "bufferView" in image:
            return bytes(self.view_bytes(image["bufferView"])), image.get("mimeType")
        uri = image.get("uri")
        if not isinstance(uri, str):
            raise ToonprepError(f"image {index} has neither bufferView nor uri")
        if uri.startswith("data:"):
            return container.decode_data_uri(uri)
        return container.read_uri(uri, self.base_dir, self.allow_outside), image.get("mimeType")

    def primitives(self, triangles_only: bool = True) -> list[Primitive]:
        """Views of every primitive (by default only triangle primitives), in file order."""
        from .primitives import iter_primitives

        return list(iter_primitives(self, triangles_only))

    # ----------------------------------------------------------------------------------------------- writing
    def add_buffer_view(self, data: bytes, *, target: int | None = None, byte_stride: int | None = None) -> int:
        """Add an owned bufferView holding ``data``; returns its index. Placed in a buffer when saving."""
        view: dict[str, Any] = {"buffer": 0, "byteOffset": 0, "byteLength": len(data), "name": OWNED}
        if byte_stride is not None:
            view["byteStride"] = byte_stride
        if target is not None:
            view["target"] = target
        views = self.json.setdefault("bufferViews", [])
        views.append(view)
        self._owned[len(views) - 1] = bytes(data)
        return len(views) - 1

    def add_accessor(
        self,
        values: np.ndarray,
        *,
        component_type: int | None = None,
        normalized: bool = False,
        accessor_type: str | None = None,
        target: int | None = None,
        bounds: bool = False,
    ) -> int:
        """Write ``values`` as a new accessor in a new owned bufferView; returns the accessor index.

        ``values`` has shape (n,), (n, k) or (n, r, c). ``component_type`` defaults to the array's dtype
        (float64 is written as FLOAT). With ``normalized`` float input is quantized (round to nearest).
        ``target`` 34962 marks vertex attributes (elements padded to 4 bytes), 34963 indices.
        ``bounds`` writes ``min``/``max`` (required for POSITION).
        """
        values = np.asarray(values)
        if component_type is None:
            dtype = np.dtype("<f4") if values.dtype.kind == "f" else values.dtype.newbyteorder("<")
            component_type = acc.COMPONENT_TYPES[np.dtype(dtype)]
        dtype = acc.COMPONENT_DTYPES[component_type]
        if normalized and values.dtype.kind == "f":
            values = acc.quantize_normalized(values, dtype)
        else:
            if values.dtype.kind == "f" and dtype.kind == "f" and not np.isfinite(values).all():
                raise ToonprepError("refusing to write NaN or infinite values into the file")
            values = values.astype(dtype, copy=False)
        if accessor_type is None:
            accessor_type = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4"}[1 if values.ndim == 1 else values.shape[1]]
        layout = acc.layout_of({"componentType": component_type, "type": accessor_type})
        stride = acc.element_stride(layout, target == acc.TARGET_ARRAY_BUFFER)
        data = acc.pack_elements(values, layout, stride)
        view = self.add_buffer_view(data, target=target, byte_stride=stride if stride != layout.element_bytes else None)
        accessor: dict[str, Any] = {
            "bufferView": view,
            "componentType": component_type,
            "count": int(values.shape[0]),
            "type": accessor_type,
        }
        if normalized:
            accessor["normalized"] = True
        if bounds:
            accessor["min"], accessor["max"] = acc.value_bounds(values)
        accessors = self.json.setdefault("accessors", [])
        accessors.append(accessor)
        self._added.append(accessor)
        return len(accessors) - 1

    def use_extension(self, name: str, required: bool = False) -> None:
        """List ``name`` in extensionsUsed (and extensionsRequired when ``required``)."""
        keys = ["extensionsUsed"] + (["extensionsRequired"] if required else [])
        for key in keys:
            names = self.json.setdefault(key, [])
            if name not in names:
                names.append(name)

    def drop_extension(self, name: str) -> None:
        """Remove ``name`` from extensionsUsed/extensionsRequired (the lists themselves go when empty)."""
        for key in ("extensionsUsed", "extensionsRequired"):
            names = self.json.get(key)
            if names and name in names:
                names.remove(name)
                if not names:
                    del self.json[key]

    def record_step(self, name: str, options: dict[str, Any]) -> None:
        """Record in ``asset.extras.toonprep`` that step ``name`` ran with ``options``; a rerun replaces it."""
        asset = self.json.setdefault("asset", {"version": "2.0"})
        created = "extras" not in asset
        extras = asset.setdefault("extras", {})
        if not isinstance(extras, dict):
            raise ToonprepError("asset.extras is not an object: cannot record toonprep's steps")
        record = extras.setdefault("toonprep", {})
        record["version"] = __version__
        if created:
            record["extras_created"] = True  # so that removing the record removes the asset.extras it made
        steps = [s for s in record.get("steps", []) if s.get("name") != name]
        steps.append({"name": name, "options": options})
        record["steps"] = steps

    def unrecord_step(self, name: str) -> None:
        """Take step ``name`` out of ``asset.extras.toonprep``. A record left with no step goes, and so does
        ``asset.extras`` when toonprep created it (an input's own ``"extras": {}`` stays)."""
        asset = self.json.get("asset", {})
        extras = asset.get("extras")
        record = extras.get("toonprep") if isinstance(extras, dict) else None
        steps = record.get("steps") if isinstance(record, dict) else None
        if not isinstance(steps, list):
            return
        steps[:] = [s for s in steps if not (isinstance(s, dict) and s.get("name") == name)]
        if not steps and set(record) <= {"version", "steps", "extras_created"}:
            del extras["toonprep"]
            if not extras and record.get("extras_created") is True:
                del asset["extras"]

    def recorded_steps(self) -> list[dict[str, Any]]:
        """The steps recorded in ``asset.extras.toonprep`` (empty when none)."""
        extras = self.json.get("asset", {}).get("extras")
        if isinstance(extras, dict) and isinstance(extras.get("toonprep"), dict):
            return list(extras["toonprep"].get("steps", []))
        return []

    # ----------------------------------------------------------------------------------------------- pruning
    def collect_garbage(self) -> None:
        """Merge the equal accessors added since load (:meth:`_share_added_accessors`), then drop owned accessors
        and owned bufferViews that nothing references any more. Accessor indices after it are the saved ones."""
        self._share_added_accessors()
        used = {value for _, _, value in _accessor_refs(self.json)}
        dead = [
            i
            for i, a in enumerate(self.json.get("accessors", []))
            if i not in used and a.get("bufferView") in self._owned
        ]
        self._remove_accessors(set(dead))
        used_views = {value for _, _, value in _view_refs(self.json)}
        self.remove_buffer_views({i for i in self._owned if i not in used_views})

    def _share_added_accessors(self) -> None:
        """Content-addressed new accessors: of the accessors :meth:`add_accessor` made that hold equal bytes with an
        equal accessor (componentType, type, normalized, count, min/max) and bufferView layout (target, byteStride),
        and that are used in the same roles (:func:`_accessor_roles`: e.g. all only as ``COLOR_0``), every reference
        (attributes, morph targets, indices, toonprep records, ...) names the first (lowest index); the others are
        left unreferenced for :meth:`collect_garbage` to drop. So primitives sharing one vertex buffer get one new
        accessor per distinct content, and no accessor gets a second role (two zero-filled sets of one primitive stay
        two: Draco, for one, cannot carry an accessor used as two attributes). The input's own accessors (those a
        previous toonprep run wrote included) are never merged or changed. Bytes are hashed only where two candidates
        agree on all the rest, length included, then compared in full (a dict keyed by the bytes)."""
        accessors, views = self.json.get("accessors", []), self.json.get("bufferViews", [])
        added = {id(a) for a in self._added}
        roles = _accessor_roles(self.json)
        groups: dict[tuple[str, str, tuple[str, ...], int], list[int]] = {}
        for i, accessor in enumerate(accessors):
            view = accessor.get("bufferView")
            if id(accessor) not in added or view not in self._owned or "sparse" in accessor:
                continue
            layout = {k: v for k, v in views[view].items() if k not in ("buffer", "byteOffset", "byteLength")}
            key = (_canonical({k: v for k, v in accessor.items() if k != "bufferView"}), _canonical(layout),
                   tuple(sorted(roles.get(i, ()))), len(self._owned[view]))
            groups.setdefault(key, []).append(i)
        first: dict[int, int] = {}
        for members in groups.values():
            if len(members) > 1:
                by_bytes: dict[bytes, int] = {}
                for i in members:  # add_buffer_view stores bytes: bytes() of them is the same object, no copy
                    kept = by_bytes.setdefault(bytes(self._owned[accessors[i]["bufferView"]]), i)
                    if kept != i:
                        first[i] = kept
        if first:
            for holder, key, value in list(_accessor_refs(self.json)):
                holder[key] = first.get(value, value)

    def _remove_accessors(self, dead: set[int]) -> None:
        """Delete accessors ``dead`` and renumber every reference; refused, before any change, where a toonprep record
        names an accessor that does not exist (it could not be renumbered)."""
        if not dead:
            return
        from .checks import check_records

        check_records(self.json)
        mapping = index_compaction(len(self.json["accessors"]), dead)
        self.json["accessors"] = [a for i, a in enumerate(self.json["accessors"]) if i not in dead]
        for holder, key, value in list(_accessor_refs(self.json)):
            holder[key] = mapping[value]

    def remove_buffer_views(self, dead: set[int]) -> None:
        """Delete bufferViews ``dead`` (nothing may reference them) and renumber every reference."""
        if not dead:
            return
        mapping = index_compaction(len(self.json["bufferViews"]), dead)
        self.json["bufferViews"] = [v for i, v in enumerate(self.json["bufferViews"]) if i not in dead]
        for holder, key, value in list(_view_refs(self.json)):
            holder[key] = mapping[value]
        self._owned = {mapping[i]: data for i, data in self._owned.items() if i not in dead}

    def remove_nodes_and_meshes(self, dead_nodes: set[int], dead_meshes: set[int], added_by: str) -> None:
        """Delete nodes ``dead_nodes`` and meshes ``dead_meshes`` and renumber every reference to nodes and meshes.

        Something that still depends on a deleted item (a surviving node drawing a dead mesh, a skin joint or an
        animation channel naming a dead node) is a :class:`ToonprepError` naming ``added_by``, before any change.
        """
        if not dead_nodes and not dead_meshes:
            return
        gltf = self.json
        live_nodes = [n for i, n in enumerate(gltf.get("nodes", [])) if i not in dead_nodes]
        for skin in gltf.get("skins", []):
            if dead_nodes & set(skin.get("joints", [])) or skin.get("skeleton") in dead_nodes:
                raise ToonprepError(f"a skin uses a node that {added_by} added; remove it first")
        for animation in gltf.get("animations", []):
            if any(c.get("target", {}).get("node") in dead_nodes for c in animation.get("channels", [])):
                raise ToonprepError(f"an animation targets a node that {added_by} added; remove it first")
        if any(node.get("mesh") in dead_meshes for node in live_nodes):
            raise ToonprepError(f"a node draws a mesh that {added_by} added; remove it first")
        node_map = index_compaction(len(gltf.get("nodes", [])), dead_nodes)
        mesh_map = index_compaction(len(gltf.get("meshes", [])), dead_meshes)
        gltf["meshes"] = [m for i, m in enumerate(gltf.get("meshes", [])) if i not in dead_meshes]
        gltf["nodes"] = live_nodes
        for node in live_nodes:
            if "mesh" in node:
                node["mesh"] = mesh_map[node["mesh"]]
            if "children" in node:
                node["children"] = [node_map[c] for c in node["children"] if c not in dead_nodes]
                if not node["children"]:
                    del node["children"]
        for scene in gltf.get("scenes", []):
            if "nodes" in scene:
                scene["nodes"] = [node_map[n] for n in scene["nodes"] if n not in dead_nodes]
        for skin in gltf.get("skins", []):
            skin["joints"] = [node_map[j] for j in skin.get("joints", [])]
            if "skeleton" in skin:
                skin["skeleton"] = node_map[skin["skeleton"]]
        for animation in gltf.get("animations", []):
            for channel in animation.get("channels", []):
                if "node" in channel.get("target", {}):
                    channel["target"]["node"] = node_map[channel["target"]["node"]]
        for key in ("meshes", "nodes"):
            if not gltf[key]:
                del gltf[key]

    def _remove_buffer(self, index: int) -> None:
        del self.json["buffers"][index]
        del self.buffers[index]
        for view in self.json.get("bufferViews", []):
            if view["buffer"] > index:
                view["buffer"] -= 1
        if not self.json["buffers"]:
            del self.json["buffers"]

    # ----------------------------------------------------------------------------------------------- saving
    def save(
        self,
        path: str | os.PathLike[str],
        compress: Compression | None = None,
        *,
        also: Mapping[Path, bytes] | None = None,
    ) -> Path:
        """Write the document to ``path`` (.glb or .gltf by suffix): every file it needs (:meth:`output_files`) and
        the files ``also`` (e.g. sidecars), all of them or none (:func:`~toonprep.gltf.atomic.write_files_atomic`).
        A fault is a :class:`ToonprepError` naming the path.
        ``compress`` writes meshes compressed (:mod:`toonprep.gltf.encode_compressed`)."""
        path = Path(path)
        write_files_atomic(merge_outputs(also, self.output_files(path, compress)))  # the main file last
        return path

    def output_files(self, path: str | os.PathLike[str], compress: Compression | None = None) -> dict[Path, bytes]:
        """Every file that saving to ``path`` writes, ``{file: bytes}``, ``path`` itself last.

        - ``.glb``: one self-contained file: every buffer in the BIN chunk, every image with a file URI (and, for a
          document that was not read from a GLB, a data URI) embedded as a buffer view. Its bytes are given as the
          list of their parts in order (:func:`~toonprep.gltf.container.glb_parts`), which
          :func:`~toonprep.gltf.atomic.write_files_atomic` writes one after another: the file is never built in
          memory (:meth:`to_glb` joins them).
        - ``.gltf``: external files are this output's own, named after it: ``<stem>.bin`` (``<stem>_<b>.bin`` for
          buffer b > 0), ``<stem>.toonprep.bin`` for toonprep's data, ``<stem>_img<i>.<ext>`` for images; data URIs
          stay embedded. Saving over the document's own source (in place) keeps the URIs of its external files and
          leaves those files alone, bit for bit, unless toonprep changed their bytes.
        - A file whose bytes would not change is not written. A needed name held by a file that is not this output's
          own (one the existing ``path`` does not reference) is refused, as is a name that is a folder.
        """
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix not in (".glb", ".gltf"):
            raise ToonprepError(f"output must end in .glb or .gltf, not {path.name!r}")
        if path.is_dir():
            raise ToonprepError(f"output {str(path)!r} is a folder: give a file name ending in .glb or .gltf")
        if compress is not None:
            from .encode_compressed import compressed_files

            return compressed_files(self, path, compress)
        if suffix == ".glb":
            return {path: self._glb_parts()}
        self.collect_garbage()
        gltf, buffers, owned_buffer = self._layout(binary_container=False)
        files = self._external_files(gltf, buffers, owned_buffer, path)
        _check_ownership(path, files)
        files = {target: data for target, data in files.items() if not _holds(target, data)}
        files[path] = container.dump_json(gltf, indent=2) + b"\n"
        return files

    def to_glb(self) -> bytes:
        """The document as GLB bytes (what :meth:`save` writes for a .glb path)."""
        return b"".join(self._glb_parts())

    def _glb_parts(self) -> list[bytes]:
        """The GLB file as the list of its parts (the buffers' and owned views' bytes themselves, not copies)."""
        self.collect_garbage()
        gltf, buffers, _ = self._layout(binary_container=True, joined=False)
        return container.glb_parts(gltf, buffers[0] if gltf.get("buffers") else None)

    def _layout(self, binary_container: bool, joined: bool = True) -> tuple[dict[str, Any], list[Any], int | None]:
        """The JSON to write and each of its buffers' bytes, owned views placed; returns (json, buffers, the
        index of the buffer holding the owned views or None). ``joined=False`` leaves that buffer as the list of
        its parts, for :func:`~toonprep.gltf.container.glb_parts`.

        GLB: buffers merged into buffer 0 (the BIN chunk) when any has a URI, then images with a URI embedded, then
        the owned views appended. .gltf: owned views go in a buffer of their own, so original buffers keep their
        bytes; URIs are set by :meth:`_external_files`.
        """
        gltf = copy.deepcopy(self.json)
        buffers = list(self.buffers)
        buffer_json = gltf.get("buffers", [])
        shift = 0  # owned views move up by the image views a GLB inserts before them
        if binary_container:
            if len(buffer_json) > 1 or (buffer_json and "uri" in buffer_json[0]):
                buffers, gltf["buffers"] = _merge_buffers(buffers, buffer_json, gltf.get("bufferViews", []))
            shift = self._embed_images(gltf, buffers)
            buffer_json = gltf.get("buffers", [])
        if not self._owned:
            return gltf, buffers, None
        if binary_container:
            host = 0
            if not buffer_json:
                buffer_json.append({"byteLength": 0})
                buffers.append(b"")
        else:
            host = len(buffer_json)
            buffer_json.append({"byteLength": 0, "name": OWNED})
            buffers.append(b"")
        gltf["buffers"] = buffer_json
        views = gltf["bufferViews"]
        declared = buffer_json[host]["byteLength"]
        chunks, buffer_json[host]["byteLength"] = self._append_owned(buffers[host], host, views, shift)
        buffers[host] = b"".join(chunks) if joined else chunks
        first = views[min(self._owned) + shift]
        if declared != first.get("byteOffset", 0):  # e.g. 118342 before padding: say so, so a lift restores it
            first["extras"] = {OWNED: {HOST_LENGTH: declared}}
        return gltf, buffers, host

    def _append_owned(
        self, data: bytes, host: int, views: list[dict[str, Any]], shift: int
    ) -> tuple[list[bytes], int]:
        """The parts of ``data`` followed by every owned view (4-byte aligned), and their length; owned view i is
        ``views[i + shift]``, placed in buffer ``host``."""
        chunks = [data]
        end = len(data)
        for index in sorted(self._owned):
            owned = self._owned[index]
            pad = -end % 4
            chunks.append(b"\0" * pad)
            end += pad
            views[index + shift] = _placed_view(views[index + shift], host, end, len(owned))
            chunks.append(owned)
            end += len(owned)
        return chunks, end

    def _embed_images(self, gltf: dict[str, Any], buffers: list[bytes]) -> int:
        """For a GLB: images with a URI become buffer views, their bytes at the end of buffer 0 (before owned data),
        their views inserted just before the first owned view, so that a step run again on the GLB gives the same
        file; returns how many views were inserted (owned view indices move up by that)."""
        images = gltf.get("images", [])
        todo = [
            i
            for i, image in enumerate(images)
            if isinstance(image.get("uri"), str) and not (image["uri"].startswith("data:") and self.from_glb)
        ]
        if not todo:
            return 0
        buffer_json = gltf.setdefault("buffers", [])
        if not buffer_json:
            buffer_json.append({"byteLength": 0})
            buffers.append(b"")
        views = gltf.setdefault("bufferViews", [])
        at = min(self._owned) if self._owned else len(views)
        chunks, end, inserted, placed = [buffers[0]], len(buffers[0]), [], {}
        for i in todo:
            uri = images[i]["uri"]
            if uri in placed:
                continue
            data, mime = self.image_bytes(i)
            mime = image_mime(data) or images[i].get("mimeType") or mime
            if mime is None:
                raise ToonprepError(f"image {i} ({uri[:60]!r}) is of an unknown type: a GLB needs its mimeType")
            pad = -end % 4
            chunks += [b"\0" * pad, data]
            end += pad
            inserted.append(
                {"buffer": 0, "byteOffset": end, "byteLength": len(data)}
                if end
                else {"buffer": 0, "byteLength": len(data)}
            )
            end += len(data)
            placed[uri] = (at + len(inserted) - 1, mime)
        for holder, key, value in list(_view_refs(gltf)):
            if value >= at:
                holder[key] = value + len(inserted)
        views[at:at] = inserted
        for i in todo:
            image = images[i]
            image["bufferView"], image["mimeType"] = placed[image.pop("uri")]
        buffers[0] = b"".join(chunks)
        buffer_json[0]["byteLength"] = end
        return len(inserted)

    def _external_files(
        self, gltf: dict[str, Any], buffers: list[bytes], owned_buffer: int | None, path: Path
    ) -> dict[Path, bytes]:
        """Set the URIs of a .gltf output's buffers and images (see :meth:`output_files`); returns the files."""
        in_place = self.source is not None and path.resolve() == self.source.resolve()
        stem, folder = path.stem, path.parent
        kept = set()  # files of the source an in-place save leaves as they are
        plan: list[tuple[list[dict[str, Any]], str, bytes]] = []  # (the items naming one file, its name, its bytes)
        buffer_json = gltf.get("buffers", [])
        for b, buffer in enumerate(buffer_json):
            uri = buffer.get("uri")
            wanted = f"{stem}.bin" if b == 0 else f"{stem}_{b}.bin"
            if b == owned_buffer:
                others = buffer_json[:b]
                if others and all(str(o.get("uri", "")).startswith("data:") for o in others):
                    buffer["uri"] = container.encode_data_uri(buffers[b])
                    continue
                wanted = f"{stem}.toonprep.bin"
            elif isinstance(uri, str) and uri.startswith("data:"):
                continue
            elif isinstance(uri, str) and in_place and _holds(self._source_file(uri), buffers[b]):
                kept.add(self._source_file(uri))
                continue
            plan.append(([buffer], wanted, buffers[b]))
        copied: dict[str, list[dict[str, Any]]] = {}  # image file -> the images that use it: one copy each
        for i, image in enumerate(gltf.get("images", [])):
            uri = image.get("uri")
            if not isinstance(uri, str) or uri.startswith("data:"):
                continue
            if in_place:
                kept.add(self._source_file(uri))
            elif uri in copied:
                copied[uri].append(image)
            else:
                copied[uri] = [image]
                data = container.read_uri(uri, self.base_dir, self.allow_outside)
                plan.append((copied[uri], f"{stem}_img{i}{_image_suffix(uri, data)}", data))
        files: dict[Path, bytes] = {}
        for users, wanted, data in plan:
            name = _free_name(wanted, folder, kept | {target.resolve() for target in files})
            for user in users:
                user["uri"] = urllib.parse.quote(name)
            files[folder / name] = data
        return files

    def _source_file(self, uri: str) -> Path:
        return container.resolve_uri(uri, self.base_dir, self.allow_outside)


def load(path: str | os.PathLike[str], *, allow_outside: bool = False) -> Document:
    """Load a glTF 2.0 file (.glb/.gltf) or, through trimesh, an OBJ/PLY/STL/OFF mesh, as a :class:`Document`."""
    suffix = Path(path).suffix.lower()
    if suffix in (".obj", ".ply", ".stl", ".off"):
        from .imports import import_mesh

        return import_mesh(Path(path))
    return Document.load(path, allow_outside=allow_outside)


def _check_ownership(path: Path, files: dict[Path, bytes]) -> None:
    """Refuse to replace a file that is not this output's own: ours are the files the existing ``path`` references."""
    clashes = [target for target in files if target.exists()]
    if not clashes:
        return
    ours = _referenced_files(path)
    for target in clashes:
        if target.is_dir():
            raise ToonprepError(f"cannot write {str(target)!r} for {path.name}: it is a folder")
        if target.resolve() not in ours:
            raise ToonprepError(
                f"cannot write {str(target)!r} for {path.name}: that file exists and is not {path.name}'s own "
                "(the existing output does not reference it); move it away or choose another output name"
            )


def _referenced_files(path: Path) -> set[Path]:
    """The external files (buffers, images) the .gltf at ``path`` references, resolved; empty when unreadable."""
    try:
        gltf = container.parse_json(path.read_bytes())
    except (OSError, ToonprepError):
        return set()
    found = set()
    for item in list(gltf.get("buffers", [])) + list(gltf.get("images", [])):
        uri = item.get("uri") if isinstance(item, dict) else None
        if isinstance(uri, str) and not uri.startswith("data:"):
            with contextlib.suppress(ToonprepError, OSError, ValueError):
                found.add(container.resolve_uri(uri, path.parent))
    return found


def _holds(path: Path, data: bytes) -> bool:
    """Whether the file at ``path`` exists with exactly these bytes (size compared first)."""
    try:
        return path.stat().st_size == len(data) and path.read_bytes() == data
    except OSError:
        return False


def _free_name(wanted: str, folder: Path, taken: set[Path]) -> str:
    """``wanted``, or ``<name>_2<suffix>``, ... when this output already uses that file (``taken``, resolved) for
    something else."""
    base, dot, ext = wanted.rpartition(".")
    name, n = wanted, 1
    while (folder / name).resolve() in taken:
        n += 1
        name = f"{base}_{n}{dot}{ext}"
    return name


_IMAGE_MAGIC = (
    (b"\x89PNG\r\n\x1a\n", "image/png"),
    (b"\xff\xd8\xff", "image/jpeg"),
    (b"\xabKTX 20\xbb\r\n\x1a\n", "image/ktx2"),
)
_IMAGE_SUFFIX = {
    "image/png": ".png",
    "image/jpeg": ".jpg",
    "image/ktx2": ".ktx2",
    "image/webp": ".webp",
    "image/avif": ".avif",
}


def image_mime(data: bytes) -> str | None:
    """The mime type of encoded image bytes by their signature (PNG, JPEG, KTX2, WebP, AVIF), or None."""
    for magic, mime in _IMAGE_MAGIC:
        if data.startswith(magic):
            return mime
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
        return "image/webp"
    if data[4:12] in (b"ftypavif", b"ftypavis"):
        return "image/avif"
    return None


def _image_suffix(uri: str, data: bytes) -> str:
    """The file suffix for a copied image: the one its URI has, else the one its bytes say."""
    suffix = Path(urllib.parse.unquote(urllib.parse.urlsplit(uri).path)).suffix
    if suffix and len(suffix) <= 6 and suffix[1:].isalnum():
        return suffix
    return _IMAGE_SUFFIX.get(image_mime(data) or "", "")


def _placed_view(view: dict[str, Any], buffer: int, offset: int, length: int) -> dict[str, Any]:
    """An owned bufferView placed at ``offset`` in ``buffer``, keys in one fixed order (stable JSON bytes)."""
    placed: dict[str, Any] = {"buffer": buffer}
    if offset:
        placed["byteOffset"] = offset
    placed["byteLength"] = length
    placed.update({key: view[key] for key in ("byteStride", "target", "name", "extensions", "extras") if key in view})
    return placed


def index_compaction(length: int, dead: set[int]) -> dict[int, int]:
    """Old index -> new index after deleting the indices in ``dead`` from a list of ``length`` items."""
    mapping, next_index = {}, 0
    for i in range(length):
        if i not in dead:
            mapping[i] = next_index
            next_index += 1
    return mapping


def _merge_buffers(
    buffers: list[bytes], buffer_json: list[dict[str, Any]], views: list[dict[str, Any]]
) -> tuple[list[bytes], list[dict[str, Any]]]:
    """Concatenate every buffer into one (8-byte aligned parts) for a GLB BIN chunk; views are rebased."""
    starts, parts, end = [], [], 0
    for data in buffers:
        pad = -end % 8
        parts.append(b"\0" * pad)
        end += pad
        starts.append(end)
        parts.append(data)
        end += len(data)
    for view in views:
        view["byteOffset"] = view.get("byteOffset", 0) + starts[view["buffer"]]
        view["buffer"] = 0
        if view["byteOffset"] == 0:
            del view["byteOffset"]
    return [b"".join(parts)], [{"byteLength": end}]


RefSite = tuple[Any, Any, int]


def _canonical(item: dict[str, Any]) -> str:
    """``item`` as JSON text with sorted keys: equal for equal dicts whatever their key order."""
    return json.dumps(item, sort_keys=True, separators=(",", ":"))


def _accessor_roles(gltf: dict[str, Any]) -> dict[int, set[str]]:
    """Accessor -> the roles primitives use it in: an attribute's name, ``target NAME`` for a morph target,
    ``indices``, ``record KEY`` for an entry of ``extras.toonprep``."""
    roles: dict[int, set[str]] = {}

    def put(index: Any, role: str) -> None:
        if isinstance(index, int):
            roles.setdefault(index, set()).add(role)

    for mesh in gltf.get("meshes", []):
        for prim in mesh.get("primitives", []):
            for name, index in prim.get("attributes", {}).items():
                put(index, name)
            put(prim.get("indices"), "indices")
            for target in prim.get("targets", []):
                for name, index in target.items():
                    put(index, f"target {name}")
            extras = prim.get("extras")
            records = extras.get(OWNED) if isinstance(extras, dict) else None
            for name, entry in records.items() if isinstance(records, dict) else ():
                if isinstance(entry, dict):
                    put(entry.get("accessor"), f"record {name}")
    return roles


def _accessor_refs(gltf: dict[str, Any]) -> Iterator[RefSite]:
    """Every place that names an accessor: (holder, key, accessor index)."""

    def item(holder: Any, key: Any) -> Iterator[RefSite]:
        if isinstance(holder.get(key) if isinstance(holder, dict) else None, int):
            yield holder, key, holder[key]

    for mesh in gltf.get("meshes", []):
        for prim in mesh.get("primitives", []):
            attrs = prim.get("attributes", {})
            for name in attrs:
                yield from item(attrs, name)
            yield from item(prim, "indices")
            for target in prim.get("targets", []):
                for name in target:
                    yield from item(target, name)
            extras = prim.get("extras")
            if isinstance(extras, dict) and isinstance(extras.get(OWNED), dict):
                for name in extras[OWNED]:
                    entry = extras[OWNED][name]
                    if isinstance(entry, dict):
                        yield from item(entry, "accessor")
    for skin in gltf.get("skins", []):
        yield from item(skin, "inverseBindMatrices")
    for animation in gltf.get("animations", []):
        for sampler in animation.get("samplers", []):
            yield from item(sampler, "input")
            yield from item(sampler, "output")
    for node in gltf.get("nodes", []):
        instancing = node.get("extensions", {}).get("EXT_mesh_gpu_instancing", {})
        for name in instancing.get("attributes", {}):
            yield from item(instancing["attributes"], name)


def _view_refs(gltf: dict[str, Any]) -> Iterator[RefSite]:
    """Every place that names a bufferView: (holder, key, view index)."""
    for accessor in gltf.get("accessors", []):
        if isinstance(accessor.get("bufferView"), int):
            yield accessor, "bufferView", accessor["bufferView"]
        sparse = accessor.get("sparse")
        if isinstance(sparse, dict):
            for part in ("indices", "values"):
                ref = sparse.get(part, {})
                if isinstance(ref.get("bufferView"), int):
                    yield ref, "bufferView", ref["bufferView"]
    for image in gltf.get("images", []):
        if isinstance(image.get("bufferView"), int):
            yield image, "bufferView", image["bufferView"]
    for mesh in gltf.get("meshes", []):
        for prim in mesh.get("primitives", []):
            draco = prim.get("extensions", {}).get("KHR_draco_mesh_compression")
            if isinstance(draco, dict) and isinstance(draco.get("bufferView"), int):
                yield draco, "bufferView", draco["bufferView"]
