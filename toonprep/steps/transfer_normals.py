"""Transfer lighting normals (NORMAL) from a proxy shape: Guilty-Gear-style face and body shading.

The selected vertices take their normals from a proxy, so the terminator of cel shading sweeps cleanly across a
face instead of following every bump. Proxies (``Options.proxy``):

* analytic ``sphere``, ``ellipsoid``, ``capsule``, ``cylinder``, ``plane``, ``box`` (edges rounded by ``radius``),
  see :mod:`toonprep.geometry.proxies`. Parameters not given are fitted to the selected vertices (least squares,
  the method of each ``fit_*`` function); those given override the fitted ones, ``fit`` refits everything.
  The normal is the exact surface's: at the true closest point (``nearest-interpolated``) or at the ray hit
  (``projected``).
* ``mesh:PROXY.glb[#node]``: the triangles of a glTF file (every mesh of its default scene, or of node ``node``
  (name or index) and its children), with its NORMAL (or angle-weighted normals when it has none).
* ``smoothed[:ITER]``: a Taubin-smoothed copy (ITER iterations, default 50) of each primitive's selected triangles.

Mappings (Blender's names): ``nearest-interpolated`` (closest point of the proxy, normal interpolated),
``projected`` (the line along the vertex normal, nearest hit either way; no hit within ``max_distance`` falls back to
nearest), ``nearest-vertex`` (mesh proxies). Beyond ``max_distance`` a vertex keeps its normal.

Space (``proxy_transform``): ``object`` (default) puts the proxy in each target mesh's own coordinates (as stored,
and a mesh proxy's coordinates as stored); ``world`` puts it in world space (a target mesh placed by its first node,
skinned meshes at the bind pose, a mesh proxy by its nodes), and normals come back through the inverse transpose.

Selection, mixing, falloff and keep-sharp are shared with ``edit-normals`` (:class:`Selection`). Only NORMAL is
written (float32 VEC3); the outline channel is untouched. What a step starts from is kept: the first run stores the
primitive's NORMAL accessor as it was in ``extras.toonprep["transfer-normals"] = {"accessor": i}`` (``None``: there
was no NORMAL, and the angle-weighted normals stand in), and a rerun starts from it again, so rerunning replaces
instead of stacking; a primitive that a rerun no longer selects gets that NORMAL back. A rerun also forgets what
later normal steps (``edit-normals``) based on a primitive it rewrites, as their result is gone.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from toonprep.errors import require
from toonprep.geometry import proxies
from toonprep.geometry.normal_edits import MIX_MODES, border_falloff, keep_sharp, mix_normals, smooth_groups
from toonprep.geometry.normals import outline_normals, vertex_normals
from toonprep.geometry.transfer import MeshProxy, smoothed_proxy, transfer
from toonprep.geometry.weld import weld_positions
from toonprep.gltf import Document, Primitive, mesh_instances

NAME = "transfer-normals"
NORMAL_STEPS = ("transfer-normals", "edit-normals")
SHAPES = ("sphere", "ellipsoid", "capsule", "cylinder", "plane", "box")
MAPPINGS = {"nearest-interpolated": "nearest", "projected": "projected", "nearest-vertex": "nearest-vertex"}
SPACES = ("object", "world")
DEFAULT_SMOOTHING = 50


@dataclass
class Selection:
    """Which vertices an edit reaches and how strongly (shared by ``transfer-normals`` and ``edit-normals``).

    Primitive filters (all that are given must match; within one, any listed value): ``mesh`` names or indices,
    ``primitive`` indices within their mesh, ``material`` names. With none, every triangle primitive is selected.
    ``mask``: per-vertex weight from ``color.r`` (COLOR_0's r; also ``.g .b .a``), ``ATTRIBUTE[.c]`` (``_MASK``,
    ``COLOR_1.a``, channel ``r g b a``/``x y z w``/``0-3``; scalar attributes need none) or ``joint:NAME[,NAME]``
    (skin weight of those joints); values are clipped to [0, 1]; a primitive without the source gets 0 (and no
    selected primitive having it is an error).
    ``mask_invert`` uses ``1 - value``; ``mask_threshold`` T turns the weight into 0/1 (``value >= T``).
    ``mix``: ``blend`` (default; spherical interpolation by the weight), ``copy`` (weight > 0 replaces) or ``add``
    (``normalize(n + w * new)``), see :func:`toonprep.geometry.normal_edits.mix_normals`. ``factor`` scales the
    weight (default 1). ``falloff`` D > 0 extends the edit beyond the selection's border, fading to nothing over the
    edge-path distance D (model units, object space). ``keep_sharp``: vertices on hard edges (one position, several
    normals) keep their normals.
    """

    mesh: tuple[str, ...] = ()
    primitive: tuple[int, ...] = ()
    material: tuple[str, ...] = ()
    mask: str | None = None
    mask_invert: bool = False
    mask_threshold: float | None = None
    mix: str = "blend"
    factor: float = 1.0
    falloff: float = 0.0
    keep_sharp: bool = False


@dataclass
class Options(Selection):
    """The proxy and the mapping; see the module docstring. Vectors are in the proxy space (``proxy_transform``).

    ``proxy``: shape name, ``mesh:PATH[#node]`` or ``smoothed[:ITER]`` (default ``ellipsoid``). ``center``:
    (x, y, z); ``radii``: the ellipsoid's semi-axes or the box's half extents; ``radius``: sphere, capsule and
    cylinder radius, box rounding; ``axis``: capsule/cylinder axis or plane normal; ``rotation``: ellipsoid/box
    orientation as XYZ Euler angles in degrees (Blender's default order); ``half_length``: capsule spine / cylinder
    half length. ``fit``: refit every parameter to the selection. ``mapping``: ``nearest-interpolated`` (default),
    ``projected``, ``nearest-vertex``. ``max_distance``: None (default) for no limit.
    """

    proxy: str = "ellipsoid"
    center: tuple[float, float, float] | None = None
    radii: tuple[float, float, float] | None = None
    radius: float | None = None
    axis: tuple[float, float, float] | None = None
    rotation: tuple[float, float, float] | None = None
    half_length: float | None = None
    fit: bool = False
    mapping: str = "nearest-interpolated"
    max_distance: float | None = None
    proxy_transform: str = "object"


# --- the shared machinery of the normal steps ---------------------------------------------------------------------


@dataclass
class Target:
    """One triangle primitive the step may change, in the working space (object or world).

    ``base`` (n,3) float32 is what the step starts from (object space); ``weight`` (n,) the final mix weight;
    ``selected`` (n,) the selection before falloff; ``points``/``normals`` the positions and unit base normals in
    the working space; ``linear`` the 3x3 object-to-working matrix.
    """

    primitive: Primitive
    base: np.ndarray
    base_accessor: int | None
    had_entry: bool
    weight: np.ndarray
    selected: np.ndarray
    groups: np.ndarray
    points: np.ndarray
    linear: np.ndarray
    sharp_kept: int = 0

    @cached_property
    def normals(self) -> np.ndarray:
        """The base normals in the working space, unit (n,3) float64."""
        return self.to_working_normals(self.base.astype(np.float64))

    def to_working_normals(self, normals: np.ndarray) -> np.ndarray:
        """Object-space normals to unit working-space normals (inverse transpose)."""
        return _unit_rows(normals @ np.linalg.inv(self.linear))

    def to_object_normals(self, normals: np.ndarray) -> np.ndarray:
        """Working-space normals to unit object-space normals."""
        return _unit_rows(normals @ self.linear)


def _unit_rows(vectors: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(vectors, axis=1, keepdims=True)
    return np.divide(vectors, length, out=np.zeros_like(vectors), where=length > 0.0)


def check_selection(selection: Selection, space: str) -> None:
    """Refuse bad selection/mix values with one clear line."""
    require(selection.mix in MIX_MODES, f"mix must be one of {', '.join(MIX_MODES)}, not {selection.mix!r}")
    require(0.0 <= selection.factor <= 1.0, f"factor must lie in [0, 1], got {selection.factor}")
    require(math.isfinite(selection.falloff) and selection.falloff >= 0.0,
            f"falloff must be a distance >= 0, got {selection.falloff}")
    require(selection.mask_threshold is None or math.isfinite(selection.mask_threshold),
            "mask threshold must be a number")
    require(space in SPACES, f"space must be one of {', '.join(SPACES)}, not {space!r}")


def prepare(doc: Document, step: str, selection: Selection, space: str) -> list[Target]:
    """Every triangle primitive that is selected now or that ``step`` changed before, with its base and weight."""
    check_selection(selection, space)
    candidates = [p for p in doc.primitives(triangles_only=True) if "POSITION" in p.attributes]
    chosen = _filter_primitives(doc, candidates, selection)
    worlds = {}
    if space == "world":
        for instance in mesh_instances(doc):
            worlds.setdefault(instance.mesh, instance.world)
    masks = _MaskSource(doc, selection.mask) if selection.mask else None
    masked = False  # some chosen primitive has the mask's source
    targets = []
    for prim in candidates:
        entry = _entries(prim).get(step)
        if prim not in chosen and entry is None:
            continue
        base, base_accessor = _base(prim, entry)
        selected = np.zeros(prim.vertex_count)
        if prim in chosen:
            selected = masks.values(prim) if masks else np.ones(prim.vertex_count)
            masked |= selected is not None
            if selected is None:
                selected = np.zeros(prim.vertex_count)
            if selection.mask_invert:
                selected = 1.0 - selected
            if selection.mask_threshold is not None:
                selected = (selected >= selection.mask_threshold).astype(np.float64)
        positions, triangles = prim.positions, prim.triangles
        groups, _ = weld_positions(positions)
        weight = selected * selection.factor
        if selection.falloff > 0.0 and (selected > 0.0).any():
            ring = border_falloff(positions, triangles, selected > 0.0, selection.falloff, groups)
            weight = np.where(selected > 0.0, weight, selection.factor * ring)
        sharp_kept = 0
        if selection.keep_sharp:
            movable = keep_sharp(groups, smooth_groups(groups, base))
            sharp_kept = int(((weight > 0.0) & ~movable).sum())
            weight = np.where(movable, weight, 0.0)
        world = worlds.get(prim.mesh_index, np.eye(4)) if space == "world" else np.eye(4)
        linear = np.asarray(world[:3, :3], dtype=np.float64)
        require(abs(np.linalg.det(linear)) > 1e-12, f"{prim.label} has a singular world transform")
        points = positions.astype(np.float64) @ linear.T + world[:3, 3]
        targets.append(Target(prim, base, base_accessor, entry is not None, weight, selected > 0.0, groups, points,
                              linear, sharp_kept))
    require(chosen, "the selection matches no triangle primitive with positions")
    require(masks is None or masked, f"no selected primitive has the mask source {selection.mask!r}")
    return targets


def finish(doc: Document, step: str, targets: list[Target], proposals: list[tuple[np.ndarray, np.ndarray]],
           mix: str, options: dict[str, Any]) -> list[dict[str, Any]]:
    """Mix each proposal (working-space normals, found mask) into its base, write NORMAL (or restore the base where
    nothing is selected any more), forget later normal steps' bases on rewritten primitives, record the step.
    Returns the per-primitive report rows."""
    recorded = [s.get("name") for s in doc.recorded_steps()]
    later = (set(recorded[recorded.index(step) + 1:]) & set(NORMAL_STEPS)) - {step} if step in recorded else set()
    rows = []
    for target, (proposal, found) in zip(targets, proposals, strict=True):
        prim = target.primitive
        weight = np.where(found, target.weight, 0.0)
        active = weight > 0.0
        row = {"mesh": prim.mesh_index, "primitive": prim.index, "label": prim.label, "vertices": prim.vertex_count,
               "selected": int((target.weight > 0.0).sum()), "changed": 0,
               "beyond_max_distance": int(((target.weight > 0.0) & ~found).sum()), "sharp_kept": target.sharp_kept}
        if not active.any():
            if target.had_entry:  # a previous run's edit: give the base back
                _forget(prim, {step} | later)
                if target.base_accessor is None:
                    prim.attributes.pop("NORMAL", None)
                else:
                    prim.attributes["NORMAL"] = target.base_accessor
                row["restored"] = True
            rows.append(row)
            continue
        new = target.to_object_normals(proposal).astype(np.float32)
        mixed = mix_normals(target.base, new, weight, mix)
        row["changed"] = int((mixed != target.base).any(axis=1).sum())
        prim.set_attribute("NORMAL", mixed)
        _forget(prim, later)
        prim.toonprep_extras()[step] = {"accessor": target.base_accessor}
        rows.append(row)
    doc.record_step(step, options)
    return rows


def summary(rows: list[dict[str, Any]], **extra: Any) -> dict[str, Any]:
    """The JSON report: per-primitive rows, totals of the counts, and ``extra`` (the proxy, ...)."""
    keys = ("vertices", "selected", "changed", "beyond_max_distance", "sharp_kept")
    return {"primitives": rows, "totals": {key: sum(row[key] for row in rows) for key in keys}, **extra}


def _forget(prim: Primitive, steps: set[str]) -> None:
    """Drop the normal bases ``steps`` stored on ``prim``; extras left empty go too."""
    entries = _entries(prim)
    for name in steps:
        entries.pop(name, None)
    extras = prim.json.get("extras")
    if isinstance(extras, dict) and extras.get("toonprep") == {}:
        del extras["toonprep"]
        if not extras:
            del prim.json["extras"]


def _entries(prim: Primitive) -> dict[str, Any]:
    extras = prim.json.get("extras")
    if isinstance(extras, dict) and isinstance(extras.get("toonprep"), dict):
        return extras["toonprep"]
    return {}


def _base(prim: Primitive, entry: Any) -> tuple[np.ndarray, int | None]:
    """The normals a normal step starts from: the stored base of an earlier run, else the current NORMAL (else the
    angle-weighted vertex normals), with the accessor they come from (None when computed)."""
    if entry is not None:
        require(isinstance(entry, dict) and "accessor" in entry, f"{prim.label}: malformed toonprep normal base")
        accessor = entry["accessor"]
    else:
        accessor = prim.attributes.get("NORMAL")
    if accessor is None:
        return vertex_normals(prim.positions, prim.triangles), None
    values = prim.doc.read_accessor(accessor).astype(np.float32)
    require(values.shape == (prim.vertex_count, 3), f"{prim.label}: NORMAL must be VEC3 per vertex")
    require(bool(np.isfinite(values).all()), f"{prim.label}: NORMAL contains NaN or infinite values")
    return values, accessor


def _filter_primitives(doc: Document, candidates: list[Primitive], selection: Selection) -> list[Primitive]:
    meshes = doc.json.get("meshes", [])
    names = [m.get("name") for m in meshes]
    for wanted in selection.mesh:
        require(wanted in names or (wanted.isdigit() and int(wanted) < len(meshes)),
                f"no mesh named {wanted!r}; meshes: {', '.join(repr(n) for n in names if n) or 'none named'}")
    materials = [m.get("name") for m in doc.json.get("materials", [])]
    for wanted in selection.material:
        require(wanted in materials,
                f"no material named {wanted!r}; materials: {', '.join(repr(n) for n in materials if n) or 'none'}")

    def matches(prim: Primitive) -> bool:
        if selection.mesh and not any(w == names[prim.mesh_index] or w == str(prim.mesh_index)
                                      for w in selection.mesh):
            return False
        if selection.primitive and prim.index not in selection.primitive:
            return False
        material = (prim.material or {}).get("name")
        return not selection.material or material in selection.material

    return [p for p in candidates if matches(p)]


class _MaskSource:
    """Per-vertex weights named by a ``--mask`` spec (see :class:`Selection`)."""

    CHANNELS = {c: i for i, c in enumerate("rgba")} | {c: i for i, c in enumerate("xyzw")} | {
        str(i): i for i in range(4)}

    def __init__(self, doc: Document, spec: str):
        self.doc = doc
        self.spec = spec
        if spec.startswith("joint:"):
            self.joints = [name.strip() for name in spec[6:].split(",") if name.strip()]
            require(self.joints, f"mask {spec!r} names no joint")
            nodes = [n.get("name") for n in doc.json.get("nodes", [])]
            for joint in self.joints:
                require(joint in nodes, f"mask {spec!r}: no node named {joint!r}")
            self.skins = {i.mesh: i.skin for i in mesh_instances(doc) if i.skin is not None}
            return
        self.joints = None
        name, _, channel = spec.partition(".")
        self.attribute = "COLOR_0" if name.lower() == "color" else name
        require(not channel or channel in self.CHANNELS, f"mask {spec!r}: channel must be one of r g b a / x y z w")
        self.channel = self.CHANNELS.get(channel) if channel else None

    def values(self, prim: Primitive) -> np.ndarray | None:
        """Weights (n,) in [0, 1], or None when the primitive lacks the source (attribute, or skin)."""
        if self.joints is not None:
            return self._joint_weights(prim)
        values = prim.attribute(self.attribute)
        if values is None:
            return None
        values = np.asarray(values, dtype=np.float64)
        if values.ndim == 2:
            require(self.channel is not None, f"mask {self.spec!r}: {self.attribute} has {values.shape[1]} "
                                              f"components; name one, e.g. {self.attribute}.r")
            require(self.channel < values.shape[1], f"mask {self.spec!r}: {self.attribute} has no such channel")
            values = values[:, self.channel]
        require(bool(np.isfinite(values).all()), f"{prim.label}: mask {self.spec!r} has NaN or infinite values")
        return np.clip(values, 0.0, 1.0)

    def _joint_weights(self, prim: Primitive) -> np.ndarray | None:
        skin = self.skins.get(prim.mesh_index)
        if skin is None or "JOINTS_0" not in prim.attributes:
            return None
        total = np.zeros(prim.vertex_count)
        joint_nodes = self.doc.json["skins"][skin].get("joints", [])
        nodes = self.doc.json["nodes"]
        slots = [i for i, node in enumerate(joint_nodes) if nodes[node].get("name") in self.joints]
        k = 0
        while (joints := prim.attribute(f"JOINTS_{k}")) is not None:
            weights = prim.attribute(f"WEIGHTS_{k}")
            require(weights is not None, f"{prim.label} has JOINTS_{k} but no WEIGHTS_{k}")
            total += np.where(np.isin(joints, slots), weights, 0.0).sum(axis=1)
            k += 1
        return np.clip(total, 0.0, 1.0)


# --- the transfer ------------------------------------------------------------------------------------------------


def apply(doc: Document, options: Options) -> dict[str, Any]:
    """Transfer normals from the proxy onto the selection; returns the per-primitive report and the proxy used."""
    require(options.mapping in MAPPINGS,
            f"mapping must be one of {', '.join(MAPPINGS)}, not {options.mapping!r}")
    require(options.max_distance is None or options.max_distance >= 0.0, "max distance must be >= 0")
    targets = prepare(doc, NAME, options, options.proxy_transform)
    proxy_for, described = _proxy(options, targets)
    method = MAPPINGS[options.mapping]
    max_distance = math.inf if options.max_distance is None else float(options.max_distance)
    proposals = []
    for target in targets:
        active = target.weight > 0.0
        normals = target.normals.copy()
        found = np.zeros(len(normals), dtype=bool)
        if active.any():
            proxy = proxy_for(target)
            normals[active], found[active] = transfer(proxy, method, target.points[active], target.normals[active],
                                                      max_distance)
        proposals.append((normals, found))
    rows = finish(doc, NAME, targets, proposals, options.mix, dataclasses.asdict(options))
    return summary(rows, proxy=described)


def _proxy(options: Options, targets: list[Target]) -> tuple[Callable[[Target], Any], dict[str, Any]]:
    """``(proxy for a target, description for the report)``."""
    spec = options.proxy
    if spec.startswith("mesh:"):
        mesh = _mesh_proxy(spec[5:], options.proxy_transform)
        return (lambda target: mesh), {"type": "mesh", "source": spec[5:], "triangles": len(mesh.triangles)}
    if spec == "smoothed" or spec.startswith("smoothed:"):
        iterations = _iterations(spec)
        return (lambda target: _smoothed(target, iterations)), {"type": "smoothed", "iterations": iterations}
    require(spec in SHAPES, f"unknown proxy {spec!r}: use {', '.join(SHAPES)}, mesh:FILE[#node] or smoothed[:ITER]")
    require(options.mapping != "nearest-vertex", "the nearest-vertex mapping needs a mesh or smoothed proxy")
    shape, fitted = _analytic(options, targets)
    return (lambda target: shape), {"type": spec, "fitted": fitted, **_parameters(shape)}


def _iterations(spec: str) -> int:
    match = re.fullmatch(r"smoothed(?::(\d+))?", spec)
    require(match is not None, f"bad proxy {spec!r}: use smoothed or smoothed:ITER (an integer)")
    return int(match.group(1)) if match.group(1) else DEFAULT_SMOOTHING


def _smoothed(target: Target, iterations: int) -> MeshProxy:
    """Taubin-smoothed copy of the target's selected triangles (any corner selected), welded normals."""
    prim = target.primitive
    triangles = prim.triangles
    keep = target.selected[triangles].any(axis=1)
    require(keep.any(), f"{prim.label}: no selected triangle to smooth for the smoothed proxy")
    triangles = triangles[keep]
    smoothed = smoothed_proxy(target.points, triangles, iterations, groups=target.groups)
    normals = outline_normals(smoothed, triangles, target.groups).astype(np.float64)
    return MeshProxy.build(smoothed, triangles, normals)


def _analytic(options: Options, targets: list[Target]) -> tuple[Any, bool]:
    """The analytic proxy: given parameters over fitted ones (fitted when ``fit`` or when any is missing)."""
    needs = {"sphere": ("center", "radius"), "ellipsoid": ("center", "radii"), "plane": ("center", "axis"),
             "capsule": ("center", "axis", "half_length", "radius"),
             "cylinder": ("center", "axis", "half_length", "radius"), "box": ("center", "radii")}[options.proxy]
    given = {name: getattr(options, name) for name in ("center", "radii", "radius", "axis", "rotation",
                                                       "half_length") if getattr(options, name) is not None}
    fitted = options.fit or any(name not in given for name in needs)
    parameters: dict[str, Any] = {}
    if fitted:
        points = np.concatenate([t.points[t.selected] for t in targets] or [np.zeros((0, 3))])
        require(len(points) > 0, "nothing is selected to fit the proxy to")
        fit = {"sphere": proxies.fit_sphere, "ellipsoid": proxies.fit_ellipsoid, "capsule": proxies.fit_capsule,
               "cylinder": proxies.fit_cylinder, "plane": proxies.fit_plane, "box": proxies.fit_box}[options.proxy]
        parameters = _parameters(fit(points))
    if "rotation" in given:
        from scipy.spatial.transform import Rotation

        given["rotation"] = Rotation.from_euler("xyz", given.pop("rotation"), degrees=True).as_matrix()
    parameters.update(given)
    shape = options.proxy
    p = parameters
    if shape == "sphere":
        return proxies.Sphere(p["center"], p["radius"]), fitted
    if shape == "ellipsoid":
        return proxies.Ellipsoid(p["center"], p["radii"], p.get("rotation", np.eye(3))), fitted
    if shape == "plane":
        return proxies.Plane(p["center"], p["axis"]), fitted
    if shape == "box":
        return proxies.Box(p["center"], p["radii"], p.get("rotation", np.eye(3)), p.get("radius") or 0.0), fitted
    kind = proxies.Capsule if shape == "capsule" else proxies.Cylinder
    return kind(p["center"], p["axis"], p["half_length"], p["radius"]), fitted


def _parameters(shape: Any) -> dict[str, Any]:
    """A proxy's parameters under the option names, JSON-ready (rotation as a 3x3 list)."""
    names = {"centre": "center", "radii": "radii", "half_extents": "radii", "radius": "radius", "axis": "axis",
             "normal": "axis", "rotation": "rotation", "half_length": "half_length"}
    result = {}
    for field in dataclasses.fields(shape):
        value = getattr(shape, field.name)
        result[names[field.name]] = value.tolist() if isinstance(value, np.ndarray) else float(value)
    return result


def _mesh_proxy(source: str, space: str) -> MeshProxy:
    """Triangles of ``FILE[#node]`` (positions as stored, or in world space), with their normals."""
    from toonprep.gltf import load

    path, _, node_spec = source.partition("#")
    require(path != "", "mesh proxy needs a file: mesh:PROXY.glb[#node]")
    require(Path(path).is_file(), f"mesh proxy file not found: {path}")
    doc = load(path)
    nodes = doc.json.get("nodes", [])
    placed = [(i.mesh, i.world) for i in mesh_instances(doc)]
    if node_spec:
        names = [n.get("name") for n in nodes]
        if node_spec in names:
            root = names.index(node_spec)
        else:
            require(node_spec.isdigit() and int(node_spec) < len(nodes), f"{path} has no node {node_spec!r}")
            root = int(node_spec)
        subtree, stack = set(), [root]
        while stack:
            index = stack.pop()
            subtree.add(index)
            stack.extend(nodes[index].get("children", []))
        placed = [(i.mesh, i.world) for i in mesh_instances(doc) if i.node in subtree]
    elif not placed:  # no scene: every mesh, unplaced
        placed = [(m, np.eye(4)) for m in range(len(doc.json.get("meshes", [])))]
    if space == "object":  # coordinates as stored: each mesh once
        placed = list({mesh: (mesh, np.eye(4)) for mesh, _ in placed}.values())
    positions, normals, triangles, offset = [], [], [], 0
    for mesh, world in placed:
        for prim in doc.primitives(triangles_only=True):
            if prim.mesh_index != mesh or "POSITION" not in prim.attributes:
                continue
            p, t = prim.positions.astype(np.float64), prim.triangles
            n = (prim.normals if prim.normals is not None else vertex_normals(p, t)).astype(np.float64)
            linear = world[:3, :3]
            positions.append(p @ linear.T + world[:3, 3])
            normals.append(_unit_rows(n @ np.linalg.inv(linear)))
            triangles.append(t + offset)
            offset += len(p)
    require(positions, f"{source}: its meshes have no triangles")
    return MeshProxy.build(np.concatenate(positions), np.concatenate(triangles), np.concatenate(normals))
