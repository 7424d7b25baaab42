"""A view of one mesh primitive for the steps: attributes as arrays, triangles, morph targets, writing back.

Conventions: ``positions``/``normals`` are float32 (n, 3) in the mesh's object space, exactly as stored
(KHR_mesh_quantization integers converted to float without scale: the scale lives in the node transform).
``triangles`` is int64 (m, 3) in glTF winding (counter-clockwise front faces); non-indexed primitives get
generated indices, and triangle strips and fans are converted to lists (the file keeps its own indices).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ToonprepError
from . import accessors as acc

if TYPE_CHECKING:
    from .document import Document

TRIANGLES, TRIANGLE_STRIP, TRIANGLE_FAN = 4, 5, 6
MODE_NAMES = {
    0: "points",
    1: "lines",
    2: "line loop",
    3: "line strip",
    4: "triangles",
    5: "triangle strip",
    6: "triangle fan",
}


class Primitive:
    """One primitive of one mesh of a :class:`~toonprep.gltf.document.Document`."""

    def __init__(self, doc: Document, mesh_index: int, index: int):
        self.doc = doc
        self.mesh_index = mesh_index
        self.index = index
        self.json: dict[str, Any] = doc.json["meshes"][mesh_index]["primitives"][index]

    # -------------------------------------------------------------------------------------------- identity
    @property
    def mesh(self) -> dict[str, Any]:
        return self.doc.json["meshes"][self.mesh_index]

    @property
    def label(self) -> str:
        """Human name used in messages: ``mesh 2 'Body' primitive 0``."""
        name = self.mesh.get("name")
        return f"mesh {self.mesh_index}" + (f" {name!r}" if name else "") + f" primitive {self.index}"

    @property
    def mode(self) -> int:
        return self.json.get("mode", TRIANGLES)

    @property
    def material(self) -> dict[str, Any] | None:
        index = self.json.get("material")
        return None if index is None else self.doc.json["materials"][index]

    # -------------------------------------------------------------------------------------------- reading
    @property
    def attributes(self) -> dict[str, int]:
        return self.json.setdefault("attributes", {})

    @property
    def vertex_count(self) -> int:
        if "POSITION" not in self.attributes:
            raise ToonprepError(f"{self.label} has no POSITION attribute")
        return int(self.doc.json["accessors"][self.attributes["POSITION"]]["count"])

    def attribute(self, name: str) -> np.ndarray | None:
        """Attribute ``name`` decoded (see :mod:`toonprep.gltf.accessors`), or ``None`` when absent."""
        index = self.attributes.get(name)
        if index is None:
            return None
        values = self.doc.read_accessor(index)
        if values.shape[0] != self.vertex_count:
            raise ToonprepError(f"{self.label}: {name} has {values.shape[0]} values for {self.vertex_count} vertices")
        return values

    @property
    def positions(self) -> np.ndarray:
        """(n, 3) float32 positions; NaN or infinite values are a :class:`ToonprepError`."""
        values = self.attribute("POSITION")
        if values is None:
            raise ToonprepError(f"{self.label} has no POSITION attribute")
        values = values.astype(np.float32, copy=False)
        bad = ~np.isfinite(values).all(axis=1)
        if bad.any():
            raise ToonprepError(
                f"{self.label} has {int(bad.sum())} NaN or infinite positions (first: vertex {int(np.argmax(bad))})"
            )
        return values

    @property
    def normals(self) -> np.ndarray | None:
        """(n, 3) float32 NORMAL, or ``None``."""
        values = self.attribute("NORMAL")
        return None if values is None else values.astype(np.float32, copy=False)

    @property
    def triangles(self) -> np.ndarray:
        """(m, 3) int64 corner indices (strips and fans converted; indices checked against the vertex count)."""
        n = self.vertex_count
        if "indices" in self.json:
            indices = self.doc.read_accessor(self.json["indices"]).reshape(-1).astype(np.int64)
            if indices.size and (indices.max() >= n):
                raise ToonprepError(f"{self.label}: index {int(indices.max())} is out of range ({n} vertices)")
        else:
            indices = np.arange(n, dtype=np.int64)
        return corners_to_triangles(indices, self.mode, self.label)

    @property
    def target_count(self) -> int:
        return len(self.json.get("targets", []))

    def target_attribute(self, target: int, name: str) -> np.ndarray | None:
        """Morph target ``target``'s displacement for ``name`` (float32), or ``None`` when absent."""
        index = self.json.get("targets", [])[target].get(name)
        if index is None:
            return None
        values = self.doc.read_accessor(index)
        if values.shape[0] != self.vertex_count:
            raise ToonprepError(f"{self.label}: morph target {target} {name} has {values.shape[0]} values for "
                                f"{self.vertex_count} vertices")
        return values.astype(np.float32, copy=False)

    # -------------------------------------------------------------------------------------------- writing
    def set_attribute(self, name: str, values: np.ndarray, **encoding: Any) -> int:
        """Store ``values`` as attribute ``name`` in a new accessor (see ``Document.add_accessor``)."""
        self._check_count(values, name)
        index = self.doc.add_accessor(values, target=acc.TARGET_ARRAY_BUFFER, bounds=name == "POSITION", **encoding)
        self.attributes[name] = index
        return index

    def set_target_attribute(self, target: int, name: str, values: np.ndarray, **encoding: Any) -> int:
        """Store ``values`` as morph target ``target``'s displacement of ``name``."""
        self._check_count(values, name)
        index = self.doc.add_accessor(values, target=acc.TARGET_ARRAY_BUFFER, bounds=name == "POSITION", **encoding)
        self.json["targets"][target][name] = index
        return index

    def remove_attribute(self, name: str) -> None:
        """Drop attribute ``name`` (and its morph-target deltas) from the primitive."""
        self.attributes.pop(name, None)
        for target in self.json.get("targets", []):
            target.pop(name, None)

    def toonprep_extras(self) -> dict[str, Any]:
        """``primitive.extras.toonprep`` (created on demand): where steps reference what they stored."""
        extras = self.json.setdefault("extras", {})
        if not isinstance(extras, dict):
            raise ToonprepError(f"{self.label}: extras is not an object")
        return extras.setdefault("toonprep", {})

    def _check_count(self, values: np.ndarray, name: str) -> None:
        if np.asarray(values).shape[0] != self.vertex_count:
            raise ToonprepError(
                f"{self.label}: {name} needs {self.vertex_count} values, got {np.asarray(values).shape[0]}"
            )


def corners_to_triangles(indices: np.ndarray, mode: int, label: str = "primitive") -> np.ndarray:
    """Triangle list (m, 3) from the index sequence of a triangles/strip/fan primitive.

    Corner orders are glTF's (3.7.2.1): strip triangle i is ``(v_i, v_{i+1}, v_{i+2})`` when i is even and
    ``(v_i, v_{i+2}, v_{i+1})`` when odd; fan triangle i is ``(v_{i+1}, v_{i+2}, v_0)``. Incomplete trailing
    corners are ignored.
    """
    if mode == TRIANGLES:
        usable = indices.size - indices.size % 3
        return indices[:usable].reshape(-1, 3)
    if mode not in (TRIANGLE_STRIP, TRIANGLE_FAN):
        raise ToonprepError(f"{label} is {MODE_NAMES.get(mode, f'mode {mode}')}, not triangles")
    m = max(indices.size - 2, 0)
    i = np.arange(m)
    if mode == TRIANGLE_STRIP:
        odd = (i % 2).astype(bool)
        return np.stack([indices[i], indices[i + 1 + odd], indices[i + 2 - odd]], axis=1)
    return np.stack([indices[i + 1], indices[i + 2], np.full(m, indices[0] if m else 0)], axis=1)


def iter_primitives(doc: Document, triangles_only: bool = True) -> Iterator[Primitive]:
    """Every primitive of every mesh, in file order; by default only triangle primitives (modes 4, 5, 6)."""
    for m, mesh in enumerate(doc.json.get("meshes", [])):
        for p, prim in enumerate(mesh.get("primitives", [])):
            if not triangles_only or prim.get("mode", TRIANGLES) in (TRIANGLES, TRIANGLE_STRIP, TRIANGLE_FAN):
                yield Primitive(doc, m, p)
