"""Normal and mask painting: a session over the default scene in world space, the brush kernels and stroke files.

Session (:class:`PaintSession`)
    Every triangle primitive the default scene draws is placed in world space (node transforms; skinned meshes in
    their bind pose; morph targets at rest) and its vertices become session *rows*: one row per vertex per node that
    draws it, concatenated in scene order. ``parts`` maps row ranges back to (node, mesh, primitive) and a row's
    offset in its range is the vertex index. Normals are painted in world space (float64 ``(N, 3)``, unit length,
    never NaN) and go back to each primitive's object space with the inverse-transpose of the node matrix when the
    session is written. A primitive without NORMAL starts from angle-weighted smooth vertex normals (and keeps no
    NORMAL unless painted). A mesh drawn by several nodes has a row per vertex per node; painting one copy paints
    the mesh, so the other copies follow (through object space) and the window shows what the file will hold.

Brushes (one *dab* = the brush applied once at a world point)
    The rows within ``radius`` of the point (world units, scipy cKDTree ball query) get the weight
    ``w = strength * (1 - (d / radius)^2)^2``; rows outside, and rows where ``w == 0``, are left bit-identical.

    * ``toward``: turn normals toward ``direction`` (world, unit) by the fraction ``w`` of the angle (spherical
      interpolation: ``w = 1`` gives exactly the direction).
    * ``smooth``: turn each normal toward the average of its neighbourhood on the welded edge graph: the normalised
      sum of the mean normals of its own position and of the positions one edge away.
    * ``flatten``: turn toward the ``w``-weighted average normal under the brush.
    * ``reset``: turn back toward the normals the session started from.
    * ``mask``: ``v <- (1 - w) v + w value`` in a mask channel (:func:`parse_channel`).

    Where no row is within the radius (a dab inside a face larger than the brush), the corners of the triangle
    nearest the point (within the radius) get ``w = strength * b``, ``b`` the point's barycentric coordinates.

    A *stroke* is one brush setting applied at one or more points in order (a mouse drag); undo and redo work on
    whole strokes and restore bit-identical arrays.

Split vertices and ``keep_sharp``
    Vertices of one mesh that share a position exactly (UV seams, hard-edge splits, primitive borders: welded with
    :func:`toonprep.geometry.weld.weld_positions` over all primitives of the mesh, an exact weld) are one point
    of the surface: they always get the same weight.

    * ``keep_sharp`` off (default): they also get the same target, so split normals converge and become one where a
      stroke reaches full strength (a hard edge painted over softens). ``smooth`` averages over weld groups.
    * ``keep_sharp`` on: hard edges keep their crease. A *smooth group* is a weld group's vertices that started with
      bit-identical normals; where a weld group holds several (a hard edge), ``toward`` and ``flatten`` turn all its
      normals by one rotation (the one that turns their normalised mean by the brush), so the angles between them
      are kept, and ``smooth`` averages within smooth groups only (a triangle edge never crosses a hard edge).
      Positions without a hard edge behave exactly as with ``keep_sharp`` off; ``reset`` restores each vertex.

Writing (:meth:`PaintSession.write`)
    NORMAL is written (float32, object space) only for primitives whose normals changed; rows that did not change
    keep their stored values. The session is a layer of :mod:`toonprep.steps.normal_layers` (the top layer when it is
    paint's, else a new ``paint`` layer), so a later rerun of an edit below it re-applies the paint. A mask channel
    is written only for primitives where it changed: an existing channel keeps its encoding (float, or normalized
    unsigned byte/short) and every other component and vertex as stored (a VEC3 COLOR painted in alpha becomes VEC4
    with alpha 1 elsewhere); a new COLOR_n starts white (1, 1, 1, 1), the neutral vertex colour, and a new ``_NAME``
    attribute starts at 1. The step is recorded as ``paint`` in ``asset.extras.toonprep`` (stroke and dab counts
    accumulate over sessions on one file).

No UI here: this module needs numpy and scipy only. The window is :mod:`toonprep.paint.window` (ray picking and dab
spacing in :mod:`toonprep.paint.pick`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from toonprep.errors import ToonprepError, require

if TYPE_CHECKING:
    from toonprep.gltf import Document, Primitive

NAME = "paint"
BRUSHES = ("toward", "smooth", "flatten", "reset", "mask")
DEFAULT_CHANNEL = "color.a"
STROKES_FORMAT = "toonprep-strokes"
STROKES_VERSION = 1
#: Direction modes of the toward brush in the window (``d`` cycles them): toward the viewer, the light, or an axis.
DIRECTION_MODES = ("view", "light", "+x", "-x", "+y", "-y", "+z", "-z")
#: Default brush radius as a fraction of the scene's bounding radius.
DEFAULT_RADIUS_FRACTION = 0.06
_COMPONENTS = "rgba"
_STROKE_KEYS = {"brush", "points", "point", "radius", "strength", "direction", "channel", "value", "keep_sharp"}
#: Where a primitive lists the mask channels painted into it: ``extras.toonprep.paint_masks = {attribute:
#: {"components": "a", "created": bool}}`` (components painted so far, ``x`` for a SCALAR; created: paint made the
#: attribute). bake-outline-normals reads it to know that a COLOR alpha holds a width and the channel is paint's.
PAINT_MASKS = "paint_masks"


# --------------------------------------------------------------------------------------------------- brushes, strokes
def parse_channel(text: str) -> tuple[str, int | None]:
    """``(attribute, component)`` of a mask channel name; component ``None`` means a scalar attribute.

    ``color.r|g|b|a`` is COLOR_0's component, ``color_N.c`` (or ``COLOR_N.c``) COLOR_N's, and ``_NAME`` a custom
    SCALAR attribute (glTF requires custom attribute names to start with an underscore).
    """
    name = text.strip()
    if name.startswith("_"):
        require(len(name) > 1 and name[1:].replace("_", "a").isalnum(), f"bad mask channel {text!r}")
        return name, None
    base, dot, component = name.partition(".")
    base = base.lower()
    number = "0" if base == "color" else base[len("color_") :] if base.startswith("color_") else ""
    if not dot or not number.isdigit() or len(component) != 1 or component.lower() not in _COMPONENTS:
        raise ToonprepError(f"bad mask channel {text!r}: use color.r|g|b|a, color_N.r|g|b|a or _NAME")
    return f"COLOR_{int(number)}", _COMPONENTS.index(component.lower())


def channel_name(attribute: str, component: int | None) -> str:
    """The canonical text of a mask channel (inverse of :func:`parse_channel`): ``color.a``, ``color_1.r``, ``_W``."""
    if component is None:
        return attribute
    number = int(attribute[len("COLOR_") :])
    return ("color" if number == 0 else f"color_{number}") + "." + _COMPONENTS[component]


def _finite_vector(value: Any, what: str) -> tuple[float, float, float]:
    require(
        isinstance(value, (list, tuple, np.ndarray))
        and len(value) == 3
        and all(isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) for v in value),
        f"{what} must be 3 numbers",
    )
    vector = tuple(float(v) for v in value)
    require(all(math.isfinite(v) for v in vector), f"{what} must be finite")
    return vector  # type: ignore[return-value]


@dataclass(frozen=True)
class Brush:
    """Settings of a stroke.

    ``kind`` one of :data:`BRUSHES`; ``radius`` world units > 0; ``strength`` in [0, 1]; ``direction`` the world
    direction of ``toward`` (normalised here unless its length is within 1e-12 of 1; ``None`` = not chosen yet);
    ``channel`` and ``value`` (in [0, 1]) the mask brush's channel (:func:`parse_channel`, stored canonically) and
    value (default 0: a mask starts at the neutral 1, so the first stroke shows); ``keep_sharp`` as in the module
    docstring.
    """

    kind: str = "toward"
    radius: float = 1.0
    strength: float = 0.5
    direction: tuple[float, float, float] | None = None
    channel: str = DEFAULT_CHANNEL
    value: float = 0.0
    keep_sharp: bool = False

    def __post_init__(self) -> None:
        require(self.kind in BRUSHES, f"unknown brush {self.kind!r}; brushes: {', '.join(BRUSHES)}")
        require(math.isfinite(self.radius) and self.radius > 0.0, f"brush radius must be > 0, got {self.radius}")
        require(0.0 <= self.strength <= 1.0, f"brush strength must be in [0, 1], got {self.strength}")
        require(0.0 <= self.value <= 1.0, f"mask value must be in [0, 1], got {self.value}")
        object.__setattr__(self, "channel", channel_name(*parse_channel(self.channel)))
        if self.direction is not None:
            vector = np.asarray(_finite_vector(self.direction, "brush direction"))
            length = float(np.linalg.norm(vector))
            require(length > 0.0, "brush direction must not be the zero vector")
            if abs(length - 1.0) > 1e-12:  # a unit vector is kept as given, so a recorded stroke replays exactly
                vector = vector / length
            object.__setattr__(self, "direction", tuple(float(v) for v in vector))


@dataclass(frozen=True)
class Stroke:
    """A brush applied at ``points`` (world, in order; at least one). A ``toward`` stroke needs a direction."""

    brush: Brush
    points: tuple[tuple[float, float, float], ...]

    def __post_init__(self) -> None:
        require(len(self.points) > 0, "a stroke needs at least one point")
        object.__setattr__(self, "points", tuple(_finite_vector(p, "stroke point") for p in self.points))
        require(self.brush.kind != "toward" or self.brush.direction is not None, "a toward stroke needs a direction")

    def to_json(self) -> dict[str, Any]:
        """The stroke as a strokes-file entry (every field that applies, explicitly)."""
        b = self.brush
        entry: dict[str, Any] = {"brush": b.kind, "radius": b.radius, "strength": b.strength}
        if b.kind == "toward":
            entry["direction"] = list(b.direction)  # type: ignore[arg-type]
        if b.kind == "mask":
            entry["channel"], entry["value"] = b.channel, b.value
        entry["keep_sharp"] = b.keep_sharp
        entry["points"] = [list(p) for p in self.points]
        return entry


def strokes_to_json(strokes: Sequence[Stroke]) -> dict[str, Any]:
    """A strokes file's content (see docs/commands/paint.md for the format)."""
    return {
        "format": STROKES_FORMAT,
        "version": STROKES_VERSION,
        "space": "world",
        "strokes": [s.to_json() for s in strokes],
    }


def _number(value: Any, what: str) -> float:
    require(isinstance(value, (int, float)) and not isinstance(value, bool), f"{what} must be a number")
    return float(value)


def strokes_from_json(data: Any, defaults: Brush, source: str = "strokes") -> list[Stroke]:
    """Strokes from a strokes file's content; fields a stroke omits come from ``defaults``.

    Raises :class:`ToonprepError` naming ``source`` and the stroke for any bad or unknown field.
    """
    require(isinstance(data, dict), f"{source}: not a strokes file (expected a JSON object)")
    require(data.get("format") == STROKES_FORMAT, f"{source}: not a strokes file (format must be {STROKES_FORMAT!r})")
    require(data.get("version") == STROKES_VERSION, f"{source}: unsupported strokes version {data.get('version')!r}")
    require(data.get("space", "world") == "world", f"{source}: space must be 'world'")
    unknown = set(data) - {"format", "version", "space", "strokes"}
    require(not unknown, f"{source}: unknown key(s) {', '.join(sorted(unknown))}")
    items = data.get("strokes")
    require(isinstance(items, list), f"{source}: 'strokes' must be a list")
    strokes = []
    for i, item in enumerate(items):
        where = f"{source}: stroke {i + 1}"
        try:
            strokes.append(_stroke_from_json(item, defaults))
        except ToonprepError as err:
            raise ToonprepError(f"{where}: {err}") from None
    return strokes


def _stroke_from_json(item: Any, defaults: Brush) -> Stroke:
    require(isinstance(item, dict), "must be an object")
    unknown = set(item) - _STROKE_KEYS
    require(not unknown, f"unknown key(s) {', '.join(sorted(unknown))}")
    require(("points" in item) != ("point" in item), "give 'points' (a list of [x, y, z]) or one 'point'")
    points = item["points"] if "points" in item else [item["point"]]
    require(isinstance(points, list) and points, "'points' must be a non-empty list of [x, y, z]")
    kind = item.get("brush", defaults.kind)
    require(isinstance(kind, str), "'brush' must be a string")
    require("direction" not in item or kind == "toward", "'direction' applies to toward strokes only")
    require(("channel" not in item and "value" not in item) or kind == "mask", "'channel'/'value' are for mask strokes")
    keep_sharp = item.get("keep_sharp", defaults.keep_sharp)
    require(isinstance(keep_sharp, bool), "'keep_sharp' must be true or false")
    channel = item.get("channel", defaults.channel)
    require(isinstance(channel, str), "'channel' must be a string")
    direction = _finite_vector(item["direction"], "'direction'") if "direction" in item else defaults.direction
    if kind == "toward" and direction is None:
        raise ToonprepError("a toward stroke needs a direction (in the file, or --direction X,Y,Z|light)")
    brush = Brush(
        kind=kind,
        radius=_number(item["radius"], "'radius'") if "radius" in item else defaults.radius,
        strength=_number(item["strength"], "'strength'") if "strength" in item else defaults.strength,
        direction=direction if kind == "toward" else None,
        channel=channel,
        value=_number(item["value"], "'value'") if "value" in item else defaults.value,
        keep_sharp=keep_sharp,
    )
    return Stroke(brush, tuple(_finite_vector(p, "a point") for p in points))


def load_strokes(path: Path, defaults: Brush) -> list[Stroke]:
    """Read a strokes file (JSON); fields a stroke omits come from ``defaults``."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as err:
        raise ToonprepError(f"cannot read {str(path)!r}: {err.strerror}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ToonprepError(f"{Path(path).name} is not valid JSON: {err}") from None
    return strokes_from_json(data, defaults, Path(path).name)


def encode_strokes(strokes: Sequence[Stroke]) -> bytes:
    """The bytes of a strokes file holding ``strokes`` (what :func:`save_strokes` writes)."""
    return (json.dumps(strokes_to_json(strokes), indent=1) + "\n").encode()


def save_strokes(path: Path, strokes: Sequence[Stroke]) -> None:
    """Write ``strokes`` as a strokes file, atomically."""
    from toonprep.gltf import write_atomic

    write_atomic(Path(path), encode_strokes(strokes))


# --------------------------------------------------------------------------------------------------- array helpers
def _transform(matrix: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """``matrix`` (3, 3) applied to each row of ``vectors`` (n, 3): (n, 3) float64 (4x faster than ``@`` here)."""
    return np.einsum("ij,nj->ni", matrix, vectors)


def _unit_or_zero(vectors: np.ndarray) -> np.ndarray:
    """Rows normalised; rows of (near) zero length become zero."""
    length = np.sqrt(np.einsum("ij,ij->i", vectors, vectors))[:, None]
    ok = length > 1e-300
    return np.where(ok, vectors / np.where(ok, length, 1.0), 0.0)


def _previous_record(doc: Document) -> dict[str, Any]:
    """What earlier paint sessions recorded in the file (counts and names), so a new record adds to it."""
    steps = [s.get("options") for s in doc.recorded_steps() if isinstance(s, dict) and s.get("name") == NAME]
    options = steps[0] if steps and isinstance(steps[0], dict) else {}

    def count(key: str) -> int:
        value = options.get(key)
        return value if isinstance(value, int) and not isinstance(value, bool) and value >= 0 else 0

    def names(key: str) -> list[str]:
        value = options.get(key)
        return [v for v in value if isinstance(v, str)] if isinstance(value, list) else []

    return {"strokes": count("strokes"), "dabs": count("dabs"), "brushes": names("brushes"),
            "channels": names("channels")}


def _bad_rows(vectors: np.ndarray) -> np.ndarray:
    """Rows (n,) bool that are no direction: a NaN or infinite component, or all zero."""
    return ~np.isfinite(vectors).all(axis=1) | ~(np.abs(vectors).sum(axis=1) > 0.0)


def _sum_rows(owner: np.ndarray, vectors: np.ndarray, count: int) -> np.ndarray:
    """(count, 3) sums of ``vectors`` rows grouped by ``owner``."""
    return np.column_stack([np.bincount(owner, vectors[:, k], count) for k in range(3)])


def _csr(labels: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows of each label: ``(ptr (count + 1,), rows)``, label ``j`` owning ``rows[ptr[j]:ptr[j + 1]]``."""
    ptr = np.zeros(count + 1, dtype=np.int64)
    np.cumsum(np.bincount(labels, minlength=count), out=ptr[1:])
    return ptr, np.argsort(labels, kind="stable")


def _gather(ptr: np.ndarray, members: np.ndarray, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every member of each of ``keys`` in a CSR: ``(owner, member)``, ``owner`` indexing ``keys``."""
    starts = ptr[keys]
    counts = ptr[keys + 1] - starts
    owner = np.repeat(np.arange(len(keys)), counts)
    offsets = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
    return owner, members[np.repeat(starts, counts) + offsets]


def _graph(units: np.ndarray, count: int, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CSR of the unit graph: units joined by a triangle edge, each unit listed as its own neighbour too
    (neighbours of a unit sorted, each once; scipy's sparse matrix does the merging, 9x faster than np.unique)."""
    from scipy import sparse

    a = units[triangles].reshape(-1)
    b = units[triangles[:, [1, 2, 0]]].reshape(-1)
    other = a != b
    own = np.arange(count, dtype=np.int64)
    rows = np.concatenate([a[other], b[other], own])
    columns = np.concatenate([b[other], a[other], own])
    graph = sparse.csr_matrix((np.ones(len(rows), dtype=np.int8), (rows, columns)), shape=(count, count))
    graph.sum_duplicates()
    return graph.indptr.astype(np.int64), graph.indices.astype(np.int64)


def _closest_on_triangles(point: np.ndarray, corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each triangle (k, 3, 3), the barycentric coordinates (k, 3) of its point nearest ``point`` (the
    projection onto its plane, clamped into the triangle by the nearest point of its edges when outside) and that
    point (k, 3)."""
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    e1, e2 = b - a, c - a
    normal = np.cross(e1, e2)
    area2 = np.einsum("ij,ij->i", normal, normal)
    safe = np.where(area2 > 0, area2, 1.0)
    rel = point - a
    v = np.einsum("ij,ij->i", np.cross(rel, e2), normal) / safe
    w = np.einsum("ij,ij->i", np.cross(e1, rel), normal) / safe
    bary = np.column_stack([1.0 - v - w, v, w])
    outside = (bary < 0).any(axis=1) | (area2 <= 0)
    if outside.any():  # the nearest point of the three edges
        best = np.full((int(outside.sum()), 3), np.nan)
        best_d = np.full(len(best), np.inf)
        for i, j in ((0, 1), (1, 2), (2, 0)):
            p, q = corners[outside, i], corners[outside, j]
            edge = q - p
            length2 = np.einsum("ij,ij->i", edge, edge)
            t = np.clip(np.einsum("ij,ij->i", point - p, edge) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
            d = np.linalg.norm(p + t[:, None] * edge - point, axis=1)
            closer = d < best_d
            coords = np.zeros((len(t), 3))
            coords[:, i], coords[:, j] = 1.0 - t, t
            best[closer], best_d[closer] = coords[closer], d[closer]
        bary[outside] = best
    return bary, np.einsum("kj,kjd->kd", bary, corners)


def _perpendicular(vectors: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to each unit row."""
    axis = np.eye(3)[np.argmin(np.abs(vectors), axis=1)]
    return _unit_or_zero(np.cross(vectors, axis))


# --------------------------------------------------------------------------------------------------- the session
@dataclass(frozen=True)
class Part:
    """Session rows ``[start, start + count)``: primitive ``primitive`` of mesh ``mesh`` as node ``node`` draws it.

    ``instance`` indexes the session's node matrices; ``material`` is the primitive's material index or None.
    """

    node: int
    mesh: int
    primitive: int
    start: int
    count: int
    instance: int
    material: int | None
    label: str

    @property
    def rows(self) -> slice:
        """The part's rows as a slice of the session arrays."""
        return slice(self.start, self.start + self.count)


@dataclass
class _Channel:
    attribute: str
    component: int | None
    initial: np.ndarray
    values: np.ndarray


@dataclass
class _Change:
    """What one dab overwrote: the rows and their previous normals or mask values."""

    rows: np.ndarray
    normals: np.ndarray | None = None
    channel: str | None = None
    values: np.ndarray | None = None


@dataclass
class _Active:
    brush: Brush
    points: list[tuple[float, float, float]] = field(default_factory=list)
    changes: list[_Change] = field(default_factory=list)


class PaintSession:
    """Painting state over a document's default scene (module docstring).

    Read-only arrays for viewers and tests: ``positions`` (N, 3) float64 world; ``normals`` (N, 3) float64 world,
    current; ``original_normals`` the normals the session started from; ``triangles`` (M, 3) int64 rows; ``parts``.
    Change them only through strokes (:meth:`apply`, or :meth:`begin_stroke` / :meth:`dab` / :meth:`end_stroke`),
    :meth:`undo` and :meth:`redo`. ``notes`` lists what the user should hear (primitives without NORMAL, nodes
    skipped).
    """

    def __init__(self, doc: Document):
        from scipy.spatial import cKDTree

        from toonprep.gltf import mesh_instances
        from toonprep.preview.camera import bounding_sphere

        self.doc = doc
        self.notes: list[str] = []
        by_mesh: dict[int, list[Primitive]] = {}
        for prim in doc.primitives(triangles_only=True):
            by_mesh.setdefault(prim.mesh_index, []).append(prim)
        self._stored_normals: dict[tuple[int, int], np.ndarray | None] = {}
        self._usable_normals: dict[tuple[int, int], np.ndarray] = {}
        meshes: dict[int, dict[str, Any]] = {}
        parts: list[Part] = []
        positions, normals, triangles, welds, smooths, hards, instance_of_row = [], [], [], [], [], [], []
        to_world, to_object = [], []
        rows = units = 0
        for inst in mesh_instances(doc):
            if inst.mesh not in by_mesh:
                continue
            linear = inst.world[:3, :3]
            det = float(np.linalg.det(linear))
            if not math.isfinite(det) or abs(det) < 1e-30:
                self.notes.append(f"node {inst.node} has a singular transform: its mesh {inst.mesh} is not shown")
                continue
            data = meshes.get(inst.mesh) or meshes.setdefault(inst.mesh, self._mesh_data(by_mesh[inst.mesh]))
            normal_matrix = np.linalg.inv(linear).T
            instance = len(to_world)
            to_world.append(normal_matrix)
            to_object.append(linear.T)
            for prim, p, n, t in zip(by_mesh[inst.mesh], data["positions"], data["normals"], data["triangles"],
                                     strict=True):
                parts.append(
                    Part(inst.node, inst.mesh, prim.index, rows, len(p), instance, prim.json.get("material"),
                         f"{prim.label} (node {inst.node})")
                )
                positions.append(_transform(linear, p.astype(np.float64)) + inst.world[:3, 3])
                normals.append(_unit_or_zero(_transform(normal_matrix, n)))
                triangles.append(t + rows)
                instance_of_row.append(np.full(len(p), instance, dtype=np.int64))
                rows += len(p)
            welds.append(data["weld"] + units)
            smooths.append(data["smooth"] + units)  # smooth ids never exceed the vertex count either
            hards.append(data["hard"])
            units += data["vertices"]
        require(bool(parts), "nothing to paint: the default scene draws no triangle mesh")
        self.parts = parts
        self.positions = np.concatenate(positions)
        self.original_normals = np.concatenate(normals)
        self.normals = self.original_normals.copy()
        self.triangles = np.concatenate(triangles)
        self._weld = np.concatenate(welds)
        self._smooth = np.concatenate(smooths)
        self._hard = np.concatenate(hards)
        self._unit_count = units
        self._instance = np.concatenate(instance_of_row)
        self._to_world = np.array(to_world)
        self._to_object = np.array(to_object)
        self._primitives = {(p.mesh_index, p.index): p for prims in by_mesh.values() for p in prims}
        # Canonical vertex ids (mesh, primitive, vertex) link the copies of an instanced mesh.
        first: dict[tuple[int, int], Part] = {}
        base: dict[tuple[int, int], int] = {}
        canonical = np.empty(rows, dtype=np.int64)
        for part in parts:
            key = (part.mesh, part.primitive)
            if key not in first:
                base[key] = sum(p.count for p in first.values())
                first[key] = part
            canonical[part.rows] = base[key] + np.arange(part.count)
        self._primary = first
        self._canonical = canonical
        self._instanced = len(first) < len(parts)
        self._links = _csr(canonical, int(canonical.max()) + 1) if self._instanced else None
        self._graphs: dict[bool, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}
        self._channels: dict[str, _Channel] = {}
        self._attributes: dict[tuple[tuple[int, int], str], tuple[np.ndarray | None, dict[str, Any]]] = {}
        self._tree = cKDTree(self.positions, balanced_tree=False, compact_nodes=False)  # builds 2x faster
        self._centroids: Any = None  # triangle centroids' tree, built on the first dab that needs it
        self.center, self.bound_radius = bounding_sphere(self.positions)
        self._undo: list[tuple[Stroke, list[_Change]]] = []
        self._redo: list[Stroke] = []
        self._active: _Active | None = None
        self._version = self._written = 0
        self._previous = _previous_record(doc)

    def _mesh_data(self, prims: list[Primitive]) -> dict[str, Any]:
        """Object-space arrays of one mesh's triangle primitives, its weld groups and smooth groups."""
        from toonprep.geometry.normals import vertex_normals
        from toonprep.geometry.weld import exact_row_groups, weld_positions

        positions = [p.positions for p in prims]
        triangles = [p.triangles for p in prims]
        normals = []
        for prim, pos, tri in zip(prims, positions, triangles, strict=True):
            stored = prim.normals
            key = (prim.mesh_index, prim.index)
            self._stored_normals[key] = None if stored is None else stored.copy()
            if stored is None:
                self.notes.append(f"{prim.label} has no NORMAL: painting starts from smooth vertex normals")
                usable = vertex_normals(pos, tri).astype(np.float64)
            else:
                usable = stored.astype(np.float64)
                bad = _bad_rows(usable)
                if bad.any():
                    self.notes.append(f"{prim.label}: {int(bad.sum())} NaN or zero normals replaced by vertex normals")
                    usable[bad] = vertex_normals(pos, tri)[bad]
                usable = _unit_or_zero(usable)
            self._usable_normals[key] = usable
            normals.append(usable)
        all_positions = np.concatenate(positions)
        weld, weld_count = weld_positions(all_positions)
        smooth, smooth_count = exact_row_groups(np.column_stack([weld.astype(np.float64), np.concatenate(normals)]))
        weld_of_smooth = np.empty(smooth_count, dtype=np.int64)
        weld_of_smooth[smooth] = weld
        hard = (np.bincount(weld_of_smooth, minlength=weld_count) > 1)[weld]  # positions with several normals
        return {
            "positions": positions,
            "triangles": triangles,
            "normals": normals,
            "weld": weld,
            "smooth": smooth,
            "hard": hard,
            "vertices": len(all_positions),
        }

    # ------------------------------------------------------------------------------------------------ queries
    @property
    def default_radius(self) -> float:
        """A brush radius that suits the scene: :data:`DEFAULT_RADIUS_FRACTION` of its bounding radius."""
        return max(DEFAULT_RADIUS_FRACTION * self.bound_radius, 1e-6)

    @property
    def strokes(self) -> list[Stroke]:
        """The strokes that make the current state, in order (undone strokes excluded)."""
        return [stroke for stroke, _ in self._undo]

    @property
    def redo_count(self) -> int:
        """How many undone strokes :meth:`redo` can apply again."""
        return len(self._redo)

    @property
    def dirty(self) -> bool:
        """Whether the state differs from what :meth:`write` last put into the document (or from the start)."""
        return self._version != self._written

    def mask(self, channel: str) -> np.ndarray:
        """Current values (N,) float64 of a mask channel (read from the document on first use; absent: 1)."""
        return self._channel(channel).values

    # ------------------------------------------------------------------------------------------------ strokes
    def apply(self, stroke: Stroke) -> np.ndarray:
        """Apply a whole stroke (one undo step); returns the rows it wrote (sorted, unique)."""
        self.begin_stroke(stroke.brush)
        changed = [self.dab(point) for point in stroke.points]
        self.end_stroke()
        return np.unique(np.concatenate(changed))

    def begin_stroke(self, brush: Brush) -> None:
        """Start a stroke with ``brush`` (a toward brush needs its direction); dabs follow with :meth:`dab`."""
        require(self._active is None, "a stroke is already in progress")
        require(brush.kind != "toward" or brush.direction is not None, "a toward stroke needs a direction")
        if brush.kind == "mask":
            self._channel(brush.channel)  # a bad channel fails here, before anything changes
        self._active = _Active(brush)

    def dab(self, point: Sequence[float]) -> np.ndarray:
        """Apply the active stroke's brush at world ``point``; returns the rows it wrote (int64, unique): those
        under the brush with a weight > 0, and their copies in other instances of the mesh."""
        require(self._active is not None, "no stroke in progress")
        where = _finite_vector(point, "a dab point")
        self._active.points.append(where)
        change = self._dab(self._active.brush, np.asarray(where))
        if change is None:
            return np.zeros(0, dtype=np.int64)
        self._active.changes.append(change)
        self._version += 1
        return change.rows

    def end_stroke(self) -> Stroke | None:
        """Finish the active stroke and push it on the undo stack (clearing redo); None when it had no dab."""
        require(self._active is not None, "no stroke in progress")
        active, self._active = self._active, None
        if not active.points:
            return None
        stroke = Stroke(active.brush, tuple(active.points))
        self._undo.append((stroke, active.changes))
        self._redo.clear()
        self._version += 1
        return stroke

    def undo(self) -> np.ndarray | None:
        """Undo the last stroke (arrays bit-identical to before it); returns the rows restored, None if none."""
        if not self._undo or self._active is not None:
            return None
        stroke, changes = self._undo.pop()
        for change in reversed(changes):
            if change.normals is not None:
                self.normals[change.rows] = change.normals
            else:
                self._channels[change.channel].values[change.rows] = change.values  # type: ignore[index]
        self._redo.append(stroke)
        self._version += 1
        return np.unique(np.concatenate([c.rows for c in changes])) if changes else np.zeros(0, dtype=np.int64)

    def redo(self) -> np.ndarray | None:
        """Apply the last undone stroke again; returns the rows it wrote, None if nothing to redo."""
        if not self._redo or self._active is not None:
            return None
        stroke = self._redo.pop()
        pending = list(self._redo)
        rows = self.apply(stroke)
        self._redo = pending
        return rows

    # ------------------------------------------------------------------------------------------------ brushes
    def _dab(self, brush: Brush, point: np.ndarray) -> _Change | None:
        rows = np.asarray(self._tree.query_ball_point(point, brush.radius, return_sorted=True), dtype=np.int64)
        d2 = np.square(self.positions[rows] - point).sum(axis=1)
        falloff = np.maximum(1.0 - d2 / (brush.radius * brush.radius), 0.0)
        weight = brush.strength * falloff * falloff
        inside = weight > 0.0
        rows, weight = rows[inside], weight[inside]
        if rows.size == 0:
            rows, weight = self._face_corners(point, brush)
            if rows.size == 0:
                return None
        if brush.kind == "mask":
            return self._mask_dab(brush, rows, weight)
        new = self._brushed(brush, rows, weight)
        if new is None:
            return None
        affected, source = self._spread(rows, weight)
        change = _Change(affected, normals=self.normals[affected].copy())
        values = new[source]
        copies = affected != rows[source]
        if copies.any():  # other copies of an instanced mesh: the same normal through object space
            rotate = self._instance[rows[source[copies]]]
            objects = _unit_or_zero(np.einsum("nij,nj->ni", self._to_object[rotate], values[copies]))
            values[copies] = _unit_or_zero(np.einsum("nij,nj->ni", self._to_world[self._instance[affected[copies]]],
                                                     objects))
        self.normals[affected] = values
        return change

    def _face_corners(self, point: np.ndarray, brush: Brush) -> tuple[np.ndarray, np.ndarray]:
        """A dab with no vertex under the brush (inside a face larger than the brush): the corners of the triangle
        nearest the point (among those of the 8 nearest centroids), weighted ``strength`` times the point's
        barycentric coordinates, so the face's shading changes. Empty when the point is farther than the radius
        from that triangle."""
        if self._centroids is None:
            from scipy.spatial import cKDTree

            self._centroids = cKDTree(self.positions[self.triangles].mean(axis=1))
        count = min(8, len(self.triangles))
        _, nearest = self._centroids.query(point, k=count)
        nearest = np.atleast_1d(nearest)
        corners = self.positions[self.triangles[nearest]]  # (k, 3, 3)
        bary, closest = _closest_on_triangles(point, corners)
        distance = np.linalg.norm(closest - point, axis=1)
        best = int(np.argmin(distance))
        if distance[best] > brush.radius:
            return np.zeros(0, dtype=np.int64), np.zeros(0)
        rows, order = np.unique(self.triangles[nearest[best]], return_index=True)
        weight = brush.strength * bary[best][order]
        keep = weight > 0.0
        return rows[keep].astype(np.int64), weight[keep]

    def _brushed(self, brush: Brush, rows: np.ndarray, weight: np.ndarray) -> np.ndarray | None:
        """New normals (k, 3) for ``rows`` under ``weight``; None when the brush has no direction here."""
        from toonprep.geometry.normal_edits import mix_normals

        current = self.normals[rows]
        if brush.kind == "reset":
            return mix_normals(current, self.original_normals[rows], weight)
        if brush.kind == "smooth":
            return mix_normals(current, self._smoothed(rows, brush.keep_sharp), weight)
        if brush.kind == "toward":
            target = np.asarray(brush.direction, dtype=np.float64)
        else:  # flatten
            target = _unit_or_zero((weight[:, None] * current).sum(axis=0)[None, :])[0]
            if not target.any():
                return None
        new = mix_normals(current, np.broadcast_to(target, current.shape), weight)
        hard = self._hard[rows] if brush.keep_sharp else np.zeros(len(rows), dtype=bool)
        if hard.any():
            new[hard] = self._turn_together(rows[hard], weight[hard], target, new[hard])
        return new

    def _smoothed(self, rows: np.ndarray, keep_sharp: bool) -> np.ndarray:
        """Per row, the normalised sum of the mean normals of its unit and the units one edge away (0 if none)."""
        labels = self._smooth if keep_sharp else self._weld
        if keep_sharp not in self._graphs:
            self._graphs[keep_sharp] = (*_graph(labels, self._unit_count, self.triangles),
                                        *_csr(labels, self._unit_count))
        graph_ptr, graph_units, member_ptr, member_rows = self._graphs[keep_sharp]
        units, row_unit = np.unique(labels[rows], return_inverse=True)
        owner, neighbour = _gather(graph_ptr, graph_units, units)
        needed, neighbour_index = np.unique(neighbour, return_inverse=True)
        member_owner, members = _gather(member_ptr, member_rows, needed)
        means = _unit_or_zero(_sum_rows(member_owner, self.normals[members], len(needed)))
        return _unit_or_zero(_sum_rows(owner, means[neighbour_index], len(units)))[row_unit]

    def _turn_together(self, rows: np.ndarray, weight: np.ndarray, target: np.ndarray,
                       fallback: np.ndarray) -> np.ndarray:
        """keep_sharp on hard-edge rows: each weld group's normals turned by the rotation that takes their
        normalised mean toward ``target`` by the brush weight (``fallback`` rows where the mean cancels)."""
        from toonprep.geometry.normal_edits import mix_normals

        groups, inverse = np.unique(self._weld[rows], return_inverse=True)
        current = self.normals[rows]
        mean = _unit_or_zero(_sum_rows(inverse, current, len(groups)))
        has_mean = mean.any(axis=1)
        mean[~has_mean] = target
        group_weight = np.zeros(len(groups))
        group_weight[inverse] = weight
        turned = mix_normals(mean, np.broadcast_to(target, mean.shape), group_weight)
        axis = np.cross(mean, turned)
        sine = np.linalg.norm(axis, axis=1)
        cosine = np.einsum("ij,ij->i", mean, turned)
        axis = np.where((sine > 1e-12)[:, None], axis / np.maximum(sine, 1e-300)[:, None], _perpendicular(mean))
        k, s, c = axis[inverse], sine[inverse, None], cosine[inverse, None]
        rotated = current * c + np.cross(k, current) * s + k * np.einsum("ij,ij->i", k, current)[:, None] * (1.0 - c)
        return np.where(has_mean[inverse][:, None], _unit_or_zero(rotated), fallback)

    def _mask_dab(self, brush: Brush, rows: np.ndarray, weight: np.ndarray) -> _Change:
        channel = self._channel(brush.channel)
        new = (1.0 - weight) * channel.values[rows] + weight * brush.value
        affected, source = self._spread(rows, weight)
        change = _Change(affected, channel=brush.channel, values=channel.values[affected].copy())
        channel.values[affected] = new[source]
        return change

    def _spread(self, rows: np.ndarray, weight: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rows a dab writes, and for each the index (into ``rows``) of the brushed row it copies: the copies of an
        instanced mesh follow the copy the brush weighs most."""
        if not self._instanced:
            return rows, np.arange(len(rows))
        order = np.argsort(-weight, kind="stable")
        canonical, first = np.unique(self._canonical[rows[order]], return_index=True)
        owner, affected = _gather(*self._links, canonical)  # type: ignore[misc]
        return affected, order[first][owner]

    # ------------------------------------------------------------------------------------------------ channels
    def _channel(self, name: str) -> _Channel:
        attribute, component = parse_channel(name)
        name = channel_name(attribute, component)
        if name not in self._channels:
            values = np.ones(len(self.positions))
            for part in self.parts:
                stored, _ = self._stored_attribute((part.mesh, part.primitive), attribute, component)
                if stored is not None and component is None:
                    values[part.rows] = stored
                elif stored is not None and component < stored.shape[1]:
                    values[part.rows] = stored[:, component]
            self._channels[name] = _Channel(attribute, component, values.copy(), values)
        return self._channels[name]

    def _stored_attribute(self, key: tuple[int, int], attribute: str,
                          component: int | None) -> tuple[np.ndarray | None, dict[str, Any]]:
        """A mask attribute as the file holds it, read once (before anything is written): (float64 values or None
        when absent, the encoding to write it back with). Checks that the channel can be painted."""
        if (key, attribute) not in self._attributes:
            prim = self._primitives[key]
            index = prim.attributes.get(attribute)
            if index is None:
                number = int(attribute[len("COLOR_") :]) if attribute.startswith("COLOR_") else 0
                require(number == 0 or f"COLOR_{number - 1}" in prim.attributes,
                        f"{prim.label} has no COLOR_{number - 1}: glTF numbers colour sets from 0, "
                        f"so COLOR_{number} can only follow one in the file")
                self._attributes[(key, attribute)] = (None, {})
            else:
                accessor = self.doc.json["accessors"][index]
                kind, ctype = accessor.get("type"), accessor.get("componentType")
                require(ctype == 5126 or bool(accessor.get("normalized")),
                        f"{prim.label}: {attribute} is neither float nor normalized: cannot paint a mask into it")
                if component is None:
                    require(kind == "SCALAR", f"{prim.label}: {attribute} is {kind}; mask attributes are SCALAR")
                else:
                    require(kind in ("VEC3", "VEC4"), f"{prim.label}: {attribute} is {kind}, not a colour")
                encoding = {"component_type": ctype, "normalized": bool(accessor.get("normalized"))}
                self._attributes[(key, attribute)] = (prim.attribute(attribute).astype(np.float64), encoding)
        return self._attributes[(key, attribute)]

    def _write_attribute(self, prim: Primitive, part: Part, attribute: str, channels: list[_Channel]) -> int:
        """Write the painted channels of one attribute of the primitive (other values as stored); returns the
        number of vertices changed (0: nothing written)."""
        rows = part.rows
        changes = [(c, c.values[rows] != c.initial[rows]) for c in channels]
        changed = np.logical_or.reduce([mask for _, mask in changes])
        if not changed.any():
            return 0
        stored, encoding = self._attributes[((part.mesh, part.primitive), attribute)]
        if stored is None:
            array = np.ones(part.count) if channels[0].component is None else np.ones((part.count, 4))
        else:
            array = stored.copy()
            if array.ndim == 2 and array.shape[1] == 3 and any(c.component == 3 for c in channels):
                array = np.column_stack([array, np.ones(part.count)])  # glTF: a VEC3 colour has alpha 1
        for channel, mask in changes:
            column = array if channel.component is None else array[:, channel.component]
            column[mask] = channel.values[rows][mask]
        if not encoding or encoding["component_type"] == 5126:
            array = array.astype(np.float32)
        prim.set_attribute(attribute, array, **encoding)
        masks = prim.toonprep_extras().get(PAINT_MASKS)
        masks = prim.toonprep_extras()[PAINT_MASKS] = masks if isinstance(masks, dict) else {}
        before = masks.get(attribute) if isinstance(masks.get(attribute), dict) else {}
        now = str(before.get("components", "")) + "".join(
            "x" if c.component is None else _COMPONENTS[c.component] for c, mask in changes if mask.any())
        masks[attribute] = {"components": "".join(c for c in "rgbax" if c in now),
                            "created": before.get("created") is True or stored is None}
        return int(changed.sum())

    # ------------------------------------------------------------------------------------------------ writing
    def write(self) -> dict[str, Any]:
        """Write painted normals and mask channels into the document and record the step; returns the report.

        Report: ``strokes``, ``dabs``, and ``primitives``: one entry per primitive written (``label``, ``mesh``,
        ``primitive``, ``normals``: vertices changed, ``channels``: {attribute: vertices changed}).
        """
        from toonprep.steps.channel_safety import migrate_originals
        from toonprep.steps.normal_layers import migrate, paint_key, write_layer

        require(self._active is None, "finish the stroke before writing")
        written: dict[tuple[int, int], dict[str, Any]] = {}
        for key, part in self._primary.items():
            prim = self._primitives[key]
            entry = {"label": prim.label, "mesh": key[0], "primitive": key[1], "normals": 0, "channels": {}}
            rows = part.rows
            changed = (self.normals[rows] != self.original_normals[rows]).any(axis=1)
            if changed.any():
                stored, usable = self._stored_normals[key], self._usable_normals[key]
                out = usable.astype(np.float32) if stored is None else stored.copy()
                bad = _bad_rows(out)
                out[bad] = usable[bad]
                to_object = self._to_object[part.instance]
                out[changed] = _unit_or_zero(_transform(to_object, self.normals[rows][changed]))
                write_layer(prim, paint_key(prim), out)  # painting is a normal edit like the others
                entry["normals"] = int(changed.sum())
            for attribute in sorted({c.attribute for c in self._channels.values()}):
                painted = [c for c in self._channels.values() if c.attribute == attribute]
                count = self._write_attribute(prim, part, attribute, painted)
                if count:
                    entry["channels"][attribute] = count
            if entry["normals"] or entry["channels"]:
                written[key] = entry
        migrate(self.doc)  # an older toonprep's layer starts become vertex attributes (also when no normal changed)
        migrate_originals(self.doc)  # kept originals, and bake-masks' set as baked once a mask changed it
        strokes = self.strokes
        before = self._previous
        options = {
            "strokes": before["strokes"] + len(strokes),
            "dabs": before["dabs"] + sum(len(s.points) for s in strokes),
            "brushes": sorted(set(before["brushes"]) | {s.brush.kind for s in strokes}),
            "channels": sorted(set(before["channels"]) | {s.brush.channel for s in strokes if s.brush.kind == "mask"}),
        }
        self.doc.record_step(NAME, options)
        self._written = self._version
        return {
            "strokes": len(strokes),
            "dabs": sum(len(s.points) for s in strokes),
            "primitives": list(written.values()),
        }
