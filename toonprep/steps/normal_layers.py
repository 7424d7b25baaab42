"""The normal edits of a primitive as an ordered stack of *layers* over the NORMAL it had before the first one.

Every step that writes a primitive's lighting normals is a layer: ``transfer-normals``, ``edit-normals`` and a
``paint`` session. Each instance has a key: the step's name, or ``STEP:ID`` for a named instance (``--as ID``,
``id = "ID"`` in a pipeline), and paint's later layers ``paint:2``, ``paint:3``, ... Layer k's result is layer k+1's
start; the top layer's result is NORMAL.

Where a layer starts is kept as a vertex attribute of the primitive, ``_TOONPREP_NORMAL_START_k`` for the layer at
place k of the stack (0 the bottom), so that the file has no unused accessor and the starts travel with the
vertices through tools that reorder or split them. A start equal to NORMAL (or to another layer's start) names the
same accessor: nothing is stored twice. The layer is recorded in
``primitive.extras.toonprep[KEY] = {"attribute": "_TOONPREP_NORMAL_START_k", "layer": k}``; the bottom layer of a
primitive that had no NORMAL has ``{"accessor": null, "layer": 0}`` and no attribute (its angle-weighted vertex
normals stand in). Morph targets get no start attributes: a layer edits the base NORMAL only and leaves the NORMAL
morph deltas as they are, so there is nothing of theirs to keep.

Older toonprep versions named the start accessor in the entry itself (``{"accessor": i, "layer": n}``, and before
that ``{"accessor": i}`` alone, ordered as the file's recorded steps). Those files read and rerun as before, and any
layer write moves every primitive of the document to the attribute form (:func:`migrate`). Where the entry names an
attribute the primitive does not have any more (a tool dropped it, e.g. gltfpack without ``-kv``), the layer starts
from the current NORMAL, with one warning: a rerun then stacks on the edits above it instead of replacing its own.

:func:`write_layer` makes new normals a layer's result:

* a new key becomes the top layer, starting from the current NORMAL (a layer that changes nothing is kept too, so
  that its rerun starts below the edits made after it; it writes no accessor);
* an existing key is recomputed from its own start (the caller's business) and every layer above it is *re-applied*
  in order by :func:`reapply`: what a later layer did is carried onto its new start instead of being lost;
* ``None`` removes the layer (it changes nothing any more) and the layers above are re-applied to its start; the
  primitive's NORMAL comes back bit for bit, and its start attributes go, when no layer is left.
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from toonprep.errors import require
from toonprep.geometry.lazy_jit import njit
from toonprep.geometry.normals import vertex_normals
from toonprep.gltf import Document, Primitive
from toonprep.gltf.accessors import TARGET_ARRAY_BUFFER
from toonprep.gltf.primitives import iter_primitives
from toonprep.steps import kept_attributes

LAYER_STEPS = ("transfer-normals", "edit-normals", "paint")
PAINT = "paint"
_UNWRITTEN = -1  # normals computed here that no accessor holds yet
#: The vertex attribute that holds the start of the layer at place k: START_ATTRIBUTE + str(k).
START_ATTRIBUTE = "_TOONPREP_NORMAL_START_"
_START_NAME = re.compile(re.escape(START_ATTRIBUTE) + r"(0|[1-9][0-9]*)")


@dataclass(frozen=True)
class Layer:
    """One normal edit on a primitive: its key, the accessor it starts from (None: computed normals), its place."""

    key: str
    start: int | None
    place: int


def layer_key(step: str, instance: str | None) -> str:
    """The key of a step instance: ``step`` unnamed, ``step:instance`` named."""
    return step if instance is None else f"{step}:{instance}"


def layers(prim: Primitive) -> list[Layer]:
    """The primitive's normal layers, bottom first (a start attribute another tool dropped is taken over first:
    see the module docstring)."""
    entries = _entries(prim)
    if any(_dropped(prim, key, entry) for key, entry in entries.items()):
        _adopt_dropped_starts(prim.doc)
    recorded = [s.get("name") for s in prim.doc.recorded_steps() if isinstance(s, dict)]
    found = []
    for key, entry in entries.items():
        step = key.partition(":")[0]
        if step not in LAYER_STEPS:
            continue
        if isinstance(entry, dict) and "accessor" not in entry and "attribute" in entry:
            name = entry["attribute"]
            require(isinstance(name, str) and _START_NAME.fullmatch(name) is not None and name in prim.attributes,
                    f"{prim.label}: malformed toonprep normal layer {key!r} (extras.toonprep)")
            start = prim.attributes[name]
        else:
            start = entry.get("accessor", _UNWRITTEN) if isinstance(entry, dict) else _UNWRITTEN
        require(start is None or (isinstance(start, int) and not isinstance(start, bool) and start >= 0),
                f"{prim.label}: malformed toonprep normal layer {key!r} (extras.toonprep)")
        place = entry.get("layer")
        if not isinstance(place, int) or isinstance(place, bool):  # written before layers had places
            place = (recorded.index(step) if step in recorded else -1) - len(recorded) - 1
        found.append(Layer(key, start, place))
    return sorted(found, key=lambda layer: (layer.place, layer.key))


def find_layer(prim: Primitive, key: str) -> Layer | None:
    """Layer ``key`` of the primitive, or None."""
    return next((layer for layer in layers(prim) if layer.key == key), None)


def start_normals(prim: Primitive, layer: Layer | None) -> np.ndarray:
    """What a layer starts from, (n,3) float32: its recorded start, or for a new layer (None) the current NORMAL
    (the angle-weighted vertex normals where there is none)."""
    return read_normals(prim, layer.start if layer is not None else prim.attributes.get("NORMAL"))


def read_normals(prim: Primitive, accessor: int | None) -> np.ndarray:
    """Accessor ``accessor`` as per-vertex normals (n,3) float32; None: the angle-weighted vertex normals."""
    if accessor is None:
        return vertex_normals(prim.positions, prim.triangles)
    values = prim.doc.read_accessor(accessor).astype(np.float32)
    named = " and ".join(name for name, index in prim.attributes.items() if index == accessor) or "the start normals"
    require(values.shape == (prim.vertex_count, 3), f"{prim.label}: {named} (accessor {accessor}) must be VEC3 per "
            "vertex")
    require(bool(np.isfinite(values).all()), f"{prim.label}: NORMAL contains NaN or infinite values")
    return values


def paint_key(prim: Primitive) -> str:
    """The layer a paint session writes: the top layer when it is paint's, else a new paint layer on top."""
    stack = layers(prim)
    if stack and stack[-1].key.partition(":")[0] == PAINT:
        return stack[-1].key
    used = {layer.key for layer in stack}
    if PAINT not in used:
        return PAINT
    n = 2
    while f"{PAINT}:{n}" in used:
        n += 1
    return f"{PAINT}:{n}"


def write_layer(prim: Primitive, key: str, result: np.ndarray | None) -> None:
    """Make ``result`` ((n,3) float32, object space) layer ``key``'s result, or remove the layer (None); re-apply
    the layers above it, write NORMAL and the start attributes (see the module docstring); every other primitive of
    the document written by an older toonprep gets its starts as attributes too (:func:`migrate`)."""
    _write_layer(prim, key, result)
    _store_starts(prim)
    _drop_empty_extras(prim)
    migrate(prim.doc)


def _write_layer(prim: Primitive, key: str, result: np.ndarray | None) -> None:
    """:func:`write_layer` with the starts it changes named by accessor in the entries (``_store_starts`` turns
    them into attributes)."""
    stack = layers(prim)
    index = next((i for i, layer in enumerate(stack) if layer.key == key), None)
    if index is None:
        if result is None:
            return
        place = stack[-1].place + 1 if stack else 0
        start = prim.attributes.get("NORMAL")
        prim.toonprep_extras()[key] = {"accessor": start, "layer": max(place, 0)}
        result = np.ascontiguousarray(result, dtype=np.float32)
        if result.tobytes() != read_normals(prim, start).tobytes():  # a layer that changes nothing writes nothing
            prim.set_attribute("NORMAL", result)
        return
    entries = _entries(prim)
    start = stack[index].start
    if result is None:
        current, accessor = read_normals(prim, start), start
        del entries[key]
    else:
        current = np.ascontiguousarray(result, dtype=np.float32)
        accessor = start if current.tobytes() == read_normals(prim, start).tobytes() else _UNWRITTEN
    above = stack[index + 1 :]
    for j, upper in enumerate(above):
        if accessor == upper.start:
            return  # this layer starts where it did: it and everything above are unchanged
        old_start = read_normals(prim, upper.start)
        if current.tobytes() == old_start.tobytes():
            return
        old_result = read_normals(prim, above[j + 1].start if j + 1 < len(above) else prim.attributes.get("NORMAL"))
        if accessor == _UNWRITTEN:
            accessor = prim.doc.add_accessor(current, target=TARGET_ARRAY_BUFFER)
        entries[upper.key] = {"accessor": accessor, "layer": upper.place}
        carried = reapply(old_start, old_result, current)
        current, accessor = carried, accessor if carried.tobytes() == current.tobytes() else _UNWRITTEN
    if accessor == _UNWRITTEN:
        prim.set_attribute("NORMAL", current)
    elif accessor is None and not _stands_on_normal(prim):
        prim.attributes.pop("NORMAL", None)  # it had none (morph targets are left as they are)
    elif accessor is None:  # it had none, but TANGENT or NORMAL morph deltas (a bake's) now need one: the start
        prim.set_attribute("NORMAL", current)
    else:
        prim.attributes["NORMAL"] = accessor


def migrate(doc: Document) -> None:
    """Give every primitive whose layer entries name their start accessor (files of older toonprep versions) its
    starts as vertex attributes; the entries name the attributes then. Primitives in the current form are left as
    they are."""
    for prim in iter_primitives(doc, triangles_only=False):
        entries = _entries(prim)
        if any(isinstance(entry, dict) and isinstance(entry.get("accessor"), int) for key, entry in entries.items()
               if key.partition(":")[0] in LAYER_STEPS):
            _store_starts(prim)


def drop_starts(doc: Document) -> int:
    """Remove every primitive's layer start attributes, for a file to ship (an engine that uploads every attribute
    spends 12 bytes a vertex on each); returns how many were removed. The layer entries stay: a rerun on the file
    then starts each layer from the current NORMAL, with a warning (see the module docstring), instead of taking
    the layers for new ones."""
    return kept_attributes.drop(doc, _START_NAME)  # (the kept originals of the bakes: channel_safety.drop_originals)


def _store_starts(prim: Primitive) -> None:
    """Rewrite the primitive's layer entries and start attributes from its stack: the layer at place k (renumbered
    0, 1, ...) gets ``{"attribute": START_ATTRIBUTE + k, "layer": k}`` and that attribute names its start accessor;
    a computed start (None) keeps ``{"accessor": null}``. Start attributes of no layer are removed."""
    stack = layers(prim)
    for name in [name for name in prim.attributes if _START_NAME.fullmatch(name)]:
        del prim.attributes[name]
    entries = _entries(prim)
    for place, layer in enumerate(stack):
        if layer.start is None:
            entries[layer.key] = {"accessor": None, "layer": place}
            continue
        name = f"{START_ATTRIBUTE}{place}"
        prim.attributes[name] = layer.start
        entries[layer.key] = {"attribute": name, "layer": place}


def _dropped(prim: Primitive, key: str, entry: Any) -> bool:
    """Whether ``key`` is a layer whose entry names a start attribute the primitive does not have."""
    return key.partition(":")[0] in LAYER_STEPS and kept_attributes.dropped(prim.attributes, entry, _START_NAME)


def _adopt_dropped_starts(doc: Document) -> None:
    """Every layer whose start attribute is gone starts from the primitive's current NORMAL from now on (the
    angle-weighted vertex normals where it has none); one warning for the document."""
    lost, where = 0, []
    for prim in iter_primitives(doc, triangles_only=False):
        entries = _entries(prim)
        missing = [key for key, entry in entries.items() if _dropped(prim, key, entry)]
        for key in missing:
            if "NORMAL" in prim.attributes:
                prim.attributes[entries[key]["attribute"]] = prim.attributes["NORMAL"]
            else:
                entries[key] = {"accessor": None, "layer": entries[key].get("layer")}
        lost += len(missing)
        where += [prim.label] if missing else []
    if lost:
        warnings.warn(f"{lost} normal layer(s) on {', '.join(where)} lost the normals they start from (attribute "
                      f"{START_ATTRIBUTE}k dropped by another tool?): they start from the current NORMAL, so a rerun "
                      "stacks on the later edits instead of replacing its own", stacklevel=2)


def _stands_on_normal(prim: Primitive) -> bool:
    """True when the primitive holds data that glTF only allows with a NORMAL: TANGENT, or NORMAL morph deltas."""
    targets = prim.json.get("targets") or []
    return "TANGENT" in prim.attributes or any(isinstance(t, dict) and "NORMAL" in t for t in targets)


def reapply(old_start: np.ndarray, old_result: np.ndarray, new_start: np.ndarray) -> np.ndarray:
    """A layer's change carried onto a new start: (n,3) float32 from three (n,3) arrays.

    A row the layer did not change (``old_result == old_start``) takes ``new_start``; a row whose start did not
    change keeps ``old_result`` bit for bit; any other row is ``new_start`` turned by the smallest rotation that took
    ``old_start`` to ``old_result`` (where they are opposite, a half turn about an axis perpendicular to the old
    start; where any of the three is zero, ``old_result``). One pass over the rows (numba).
    """
    rows = [np.ascontiguousarray(x, dtype=np.float32) for x in (old_start, old_result, new_start)]
    out = np.empty_like(rows[2])
    _reapply_rows(*rows, out)
    return out


@njit(cache=True)
def _unit3(x: float, y: float, z: float) -> tuple[float, float, float, float]:
    length = math.sqrt(x * x + y * y + z * z)
    if length == 0.0:
        return 0.0, 0.0, 0.0, 0.0
    return x / length, y / length, z / length, length


@njit(cache=True)
def _same(x: np.ndarray, y: np.ndarray, i: int) -> bool:
    return x[i, 0] == y[i, 0] and x[i, 1] == y[i, 1] and x[i, 2] == y[i, 2]


@njit(cache=True)
def _reapply_rows(old_start: np.ndarray, old_result: np.ndarray, new_start: np.ndarray, out: np.ndarray) -> None:
    for i in range(len(out)):
        if _same(old_result, old_start, i):
            out[i, 0], out[i, 1], out[i, 2] = new_start[i, 0], new_start[i, 1], new_start[i, 2]
            continue
        if _same(new_start, old_start, i):
            out[i, 0], out[i, 1], out[i, 2] = old_result[i, 0], old_result[i, 1], old_result[i, 2]
            continue
        a0, a1, a2, la = _unit3(float(old_start[i, 0]), float(old_start[i, 1]), float(old_start[i, 2]))
        b0, b1, b2, lb = _unit3(float(old_result[i, 0]), float(old_result[i, 1]), float(old_result[i, 2]))
        v0, v1, v2, lv = _unit3(float(new_start[i, 0]), float(new_start[i, 1]), float(new_start[i, 2]))
        if la == 0.0 or lb == 0.0 or lv == 0.0:
            out[i, 0], out[i, 1], out[i, 2] = old_result[i, 0], old_result[i, 1], old_result[i, 2]
            continue
        k0, k1, k2, sine = _unit3(a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)
        cosine = a0 * b0 + a1 * b1 + a2 * b2
        if sine < 1e-12 and cosine > 0.0:  # the same direction: no turn
            k0, k1, k2, sine, cosine = 0.0, 0.0, 0.0, 0.0, 1.0
        elif sine < 1e-12:  # opposite: a half turn about a perpendicular through a's least coordinate axis
            if abs(a0) <= abs(a1) and abs(a0) <= abs(a2):
                k0, k1, k2, _ = _unit3(0.0, a2, -a1)
            elif abs(a1) <= abs(a2):
                k0, k1, k2, _ = _unit3(-a2, 0.0, a0)
            else:
                k0, k1, k2, _ = _unit3(a1, -a0, 0.0)
            sine, cosine = 0.0, -1.0
        kv = (k0 * v0 + k1 * v1 + k2 * v2) * (1.0 - cosine)  # Rodrigues: v cos + (k x v) sin + k (k.v)(1 - cos)
        r0, r1, r2, _ = _unit3(v0 * cosine + (k1 * v2 - k2 * v1) * sine + k0 * kv,
                               v1 * cosine + (k2 * v0 - k0 * v2) * sine + k1 * kv,
                               v2 * cosine + (k0 * v1 - k1 * v0) * sine + k2 * kv)
        out[i, 0], out[i, 1], out[i, 2] = r0, r1, r2


def unit_rows(vectors: np.ndarray) -> np.ndarray:
    """Rows scaled to unit length; zero rows stay zero."""
    length = np.linalg.norm(vectors, axis=1, keepdims=True)
    return np.divide(vectors, length, out=np.zeros_like(vectors), where=length > 0.0)


def _entries(prim: Primitive) -> dict[str, Any]:
    extras = prim.json.get("extras")
    if isinstance(extras, dict) and isinstance(extras.get("toonprep"), dict):
        return extras["toonprep"]
    return {}


def _drop_empty_extras(prim: Primitive) -> None:
    extras = prim.json.get("extras")
    if isinstance(extras, dict) and extras.get("toonprep") == {}:
        del extras["toonprep"]
        if not extras:
            del prim.json["extras"]
