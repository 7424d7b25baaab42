"""Transfer lighting normals (NORMAL) from a proxy shape: Guilty-Gear-style face and body shading.

The selected vertices take their normals from a proxy, so the terminator of cel shading sweeps cleanly across a
face instead of following every bump. Proxies (``Options.proxy``):

* analytic ``sphere``, ``ellipsoid``, ``capsule``, ``cylinder``, ``plane``, ``box`` (edges rounded by ``radius``),
  see :mod:`toonprep.geometry.proxies`. Parameters not given are fitted to the selected vertices (least squares,
  the method of each ``fit_*`` function) and those given override the fitted ones; ``fit`` fits even when every
  required parameter is given, so the orientation (``rotation``, which is never required) comes from the fit too.
  The report gives the parameters in the options' own form (``rotation`` as the XYZ Euler angles in degrees that
  ``rotation`` takes, the matrix as ``rotation_matrix``): given back as options they make the same proxy.
  The normal is the exact surface's: at the true closest point (``nearest-interpolated``) or at the ray hit
  (``projected``).
* ``mesh:PROXY.glb[#node]``: the triangles of a glTF file (every mesh of its default scene, or of node ``node``
  (name or index) and its children), with its NORMAL (or angle-weighted normals when it has none).
* ``smoothed[:ITER]``: a Taubin-smoothed copy (ITER iterations, default 50) of each primitive's selected triangles.
* ``remeshed[:FACES]``: a closed, smooth stand-in of each mesh's selected triangles and falloff ring, holes
  closed, decimated to FACES triangles (default 500) and Loop-subdivided (:mod:`toonprep.geometry.remesh_proxy`;
  needs pymeshlab). One proxy per mesh, built from the selected part of all its primitives together (welded where
  they share positions), so a head split into material pieces gets one stand-in of the head. A mesh whose
  selection has fewer than :data:`~toonprep.geometry.remesh_proxy.MIN_TRIANGLES` distinct triangles gets none: its
  primitives keep their normals (report rows ``"skipped"``) and one warning names them.
  :func:`apply` hands back the derived proxies it built (``proxies``; ``transfer-normals --save-proxy``).

Mappings (Blender's names): ``nearest-interpolated`` (closest point of the proxy, normal interpolated),
``projected`` (the line along the vertex normal, nearest hit either way; no hit within ``max_distance`` falls back to
nearest), ``nearest-vertex`` (mesh proxies). Beyond ``max_distance`` a vertex keeps its normal.

Space (``proxy_transform``): ``object`` (default) puts the proxy in each target mesh's own coordinates (as stored,
and a mesh proxy's coordinates as stored); ``world`` puts it in world space (a target mesh placed by its first node,
skinned meshes at the bind pose, a mesh proxy by its nodes), and normals come back through the inverse transpose.

Selection, mixing, falloff, keep-sharp and how reruns replace instead of stacking are shared with ``edit-normals``
(:mod:`toonprep.steps.selection`). Only NORMAL is written (float32 VEC3); the outline channel is untouched.
"""

from __future__ import annotations

import dataclasses
import math
import re
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from toonprep.errors import require
from toonprep.geometry import proxies
from toonprep.geometry.normals import outline_normals, vertex_normals
from toonprep.geometry.remesh_proxy import DEFAULT_FACES, MIN_TRIANGLES, remeshed_proxy, weld_part
from toonprep.geometry.transfer import MeshProxy, smoothed_proxy, transfer
from toonprep.gltf import Document, mesh_instances
from toonprep.steps.normal_layers import unit_rows
from toonprep.steps.selection import Selection, Target, finish, prepare, summary

NAME = "transfer-normals"
SHAPES = ("sphere", "ellipsoid", "capsule", "cylinder", "plane", "box")
MAPPINGS = {"nearest-interpolated": "nearest", "projected": "projected", "nearest-vertex": "nearest-vertex"}
DEFAULT_SMOOTHING = 50


@dataclass
class Options(Selection):
    """The proxy and the mapping; see the module docstring. Vectors are in the proxy space (``proxy_transform``).

    ``proxy``: shape name, ``mesh:PATH[#node]``, ``smoothed[:ITER]`` or ``remeshed[:FACES]`` (default
    ``ellipsoid``). ``center``:
    (x, y, z); ``radii``: the ellipsoid's semi-axes or the box's half extents; ``radius``: sphere, capsule and
    cylinder radius, box rounding; ``axis``: capsule/cylinder axis or plane normal; ``rotation``: ellipsoid/box
    orientation as XYZ Euler angles in degrees (Blender's default order); ``half_length``: capsule spine / cylinder
    half length. ``fit``: fit to the selection even when every required parameter is given (given ones still
    override the fit). ``mapping``: ``nearest-interpolated`` (default), ``projected``, ``nearest-vertex``.
    ``max_distance``: None (default) for no limit. ``id``: the instance name (see :class:`Selection`).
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


def apply(doc: Document, options: Options, proxies: list[tuple[str, np.ndarray, np.ndarray]] | None = None
          ) -> dict[str, Any]:
    """Transfer normals from the proxy onto the selection; returns the per-primitive report and the proxy used.

    ``proxies``: a list that gets the proxy meshes the transfer used, ``(label, positions (k,3), triangles (t,3))``
    in the proxy space: one per selected primitive (smoothed; the primitive's label) or per mesh that got one
    (remeshed, ``mesh N 'name'``), or one for a ``mesh:`` proxy (``"mesh"``); the same arrays the transfer used,
    built once (``--save-proxy``). Refused for analytic shapes, and where no selected mesh gets a remeshed proxy,
    before the document changes."""
    require(options.mapping in MAPPINGS,
            f"mapping must be one of {', '.join(MAPPINGS)}, not {options.mapping!r}")
    require(options.max_distance is None or options.max_distance >= 0.0, "max distance must be >= 0")
    require(proxies is None or options.proxy.split(":")[0] not in SHAPES,
            "--save-proxy needs a mesh, smoothed or remeshed proxy")
    targets = prepare(doc, NAME, options, options.proxy_transform)
    proxy_for, described = _proxy(options, targets, saving=proxies is not None)
    method = MAPPINGS[options.mapping]
    max_distance = math.inf if options.max_distance is None else float(options.max_distance)
    proposals, skipped, used = [], {}, {}
    for i, target in enumerate(targets):
        active = target.weight > 0.0
        normals = target.normals.copy()
        found = np.zeros(len(normals), dtype=bool)
        if active.any():
            proxy = used[i] = proxy_for(target)
            if isinstance(proxy, str):  # no proxy for this target: it keeps its normals
                skipped[i] = proxy
            else:
                normals[active], found[active] = transfer(proxy, method, target.points[active],
                                                          target.normals[active], max_distance)
        proposals.append((normals, found))
    if proxies is not None:
        proxies.extend(_used_meshes(options, targets, used, proxy_for))
    rows = finish(doc, NAME, targets, proposals, options, dataclasses.asdict(options))
    for i, reason in skipped.items():
        rows[i]["beyond_max_distance"] = 0
        rows[i]["skipped"] = reason
    return summary(rows, proxy=described, id=options.id)


def _proxy(options: Options, targets: list[Target], saving: bool = False
           ) -> tuple[Callable[[Target], Any], dict[str, Any]]:
    """``(proxy for a target, description for the report)``; ``saving``: refuse a remeshed proxy that no selected
    mesh gets (nothing to save)."""
    spec = options.proxy
    if spec.startswith("mesh:"):
        mesh = _mesh_proxy(spec[5:], options.proxy_transform)
        return (lambda target: mesh), {"type": "mesh", "source": spec[5:], "triangles": len(mesh.triangles)}
    if spec == "smoothed" or spec.startswith("smoothed:"):
        iterations = _iterations(spec)
        return (lambda target: _smoothed(target, iterations)), {"type": "smoothed", "iterations": iterations}
    if spec == "remeshed" or spec.startswith("remeshed:"):
        faces = _remeshed_faces(spec)
        return _remeshed_per_mesh(targets, faces, saving), {"type": "remeshed", "faces": faces}
    require(spec in SHAPES, f"unknown proxy {spec!r}: use {', '.join(SHAPES)}, mesh:FILE[#node], smoothed[:ITER] "
                            "or remeshed[:FACES]")
    require(options.mapping != "nearest-vertex", "the nearest-vertex mapping needs a mesh or smoothed proxy")
    shape, fitted, rotation = _analytic(options, targets)
    described = {"type": spec, "fitted": fitted, **_parameters(shape)}
    if "rotation" in described:  # the angles the proxy was built from, exactly: --rotation takes them back
        described["rotation_matrix"] = described.pop("rotation")
        described["rotation"] = [float(angle) for angle in rotation]
    return (lambda target: shape), described


def _iterations(spec: str) -> int:
    match = re.fullmatch(r"smoothed(?::(\d+))?", spec)
    require(match is not None, f"bad proxy {spec!r}: use smoothed or smoothed:ITER (an integer)")
    return int(match.group(1)) if match.group(1) else DEFAULT_SMOOTHING


def _remeshed_faces(spec: str) -> int:
    match = re.fullmatch(r"remeshed(?::(\d+))?", spec)
    require(match is not None, f"bad proxy {spec!r}: use remeshed or remeshed:FACES (an integer)")
    return int(match.group(1)) if match.group(1) else DEFAULT_FACES


def _remeshed_per_mesh(targets: list[Target], faces: int, saving: bool = False
                       ) -> Callable[[Target], MeshProxy | str]:
    """For a target: the remeshed proxy of its mesh (:func:`_remeshed`, built once per mesh from all of its
    targets), or, where the mesh's selection is too small for one, the reason (a string). One warning names every
    primitive so left alone, with its mesh's triangle count; ``saving``: where no mesh with a selection got one,
    one error instead (nothing to save)."""
    by_mesh: dict[int, list[Target]] = {}
    for target in targets:
        by_mesh.setdefault(target.primitive.mesh_index, []).append(target)
    built: dict[int, MeshProxy | str] = {}
    for mesh, members in by_mesh.items():
        if any((t.weight > 0.0).any() for t in members):
            built[mesh] = _remeshed(members, faces)
    small = [(t.primitive.label, built[m]) for m, members in by_mesh.items() if isinstance(built.get(m), str)
             for t in members if (t.weight > 0.0).any()]
    require(not saving or not built or any(not isinstance(b, str) for b in built.values()),
            "no selected mesh has enough triangles for a remeshed proxy: nothing to save")
    if small:
        warnings.warn(f"the remeshed proxy needs at least {MIN_TRIANGLES} distinct selected triangles per mesh; "
                      f"these primitives keep their normals: {'; '.join(f'{label} ({why})' for label, why in small)}",
                      stacklevel=2)
    return lambda target: built[target.primitive.mesh_index]


def _remeshed(members: list[Target], faces: int) -> MeshProxy | str:
    """The closed, smooth remeshed stand-in of one mesh: the triangles with a corner of weight > 0 of all its
    primitives (``members``) together, so every vertex the transfer moves lies on (not beyond) the part the proxy
    was made from, and the material pieces of a head make one head. Primitives of one mesh share the working space;
    vertices at the same position are welded across them. Too few triangles: ``"N selected triangles"``."""
    points, triangles, offset = [], [], 0
    for target in members:
        tris = target.primitive.triangles
        points.append(target.points)
        triangles.append(tris[(target.weight > 0.0)[tris].any(axis=1)] + offset)
        offset += len(target.points)
    points, triangles = weld_part(np.concatenate(points), np.concatenate(triangles))
    if len(triangles) < MIN_TRIANGLES:
        return f"{len(triangles)} selected triangle{'s' if len(triangles) != 1 else ''} in the mesh"
    points, triangles = remeshed_proxy(points, triangles, faces)
    return MeshProxy.build(points, triangles, vertex_normals(points, triangles).astype(np.float64))


def _used_meshes(options: Options, targets: list[Target], used: dict[int, MeshProxy | str],
                 proxy_for: Callable[[Any], Any]) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """The derived proxies of :func:`apply` (``used``: target index -> the proxy it got) as its ``proxies`` list."""
    if options.proxy.startswith("mesh:"):
        mesh = proxy_for(None)  # one mesh for every target
        return [("mesh", mesh.positions, mesh.triangles)]
    if options.proxy.startswith("remeshed"):
        one = {targets[i].primitive.mesh_index: i for i in used}  # one target per mesh: they share its proxy
        built = [(_mesh_label(targets[i]), used[i]) for i in one.values()]
    else:
        built = [(targets[i].primitive.label, proxy) for i, proxy in used.items()]
    return [(label, mesh.positions, mesh.triangles) for label, mesh in built if not isinstance(mesh, str)]


def _mesh_label(target: Target) -> str:
    """``mesh N 'name'``: the target's mesh, as primitive labels begin."""
    name = target.primitive.mesh.get("name")
    return f"mesh {target.primitive.mesh_index}" + (f" {name!r}" if name else "")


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


def _analytic(options: Options, targets: list[Target]) -> tuple[Any, bool, np.ndarray]:
    """``(proxy, fitted, rotation)``: the analytic proxy from the given parameters over fitted ones (a fit runs with
    ``fit`` or when a required one is missing; ``fitted``: some parameter comes from it), and its orientation as the
    XYZ Euler angles (degrees) it was built from, so that ``--rotation`` given those angles builds the same proxy."""
    from scipy.spatial.transform import Rotation

    needs = {"sphere": ("center", "radius"), "ellipsoid": ("center", "radii"), "plane": ("center", "axis"),
             "capsule": ("center", "axis", "half_length", "radius"),
             "cylinder": ("center", "axis", "half_length", "radius"), "box": ("center", "radii")}[options.proxy]
    given = {name: getattr(options, name) for name in ("center", "radii", "radius", "axis", "rotation",
                                                       "half_length") if getattr(options, name) is not None}
    fitted = options.fit or any(name not in given for name in needs)
    parameters: dict[str, Any] = {"rotation": np.zeros(3)}
    if fitted:
        points = np.concatenate([t.points[t.selected] for t in targets] or [np.zeros((0, 3))])
        require(len(points) > 0, "nothing is selected to fit the proxy to")
        fit = {"sphere": proxies.fit_sphere, "ellipsoid": proxies.fit_ellipsoid, "capsule": proxies.fit_capsule,
               "cylinder": proxies.fit_cylinder, "plane": proxies.fit_plane, "box": proxies.fit_box}[options.proxy]
        parameters = _parameters(fit(points))
        if "rotation" in parameters:
            with warnings.catch_warnings():  # gimbal lock: the angles still give the same matrix
                warnings.simplefilter("ignore")
                parameters["rotation"] = Rotation.from_matrix(parameters["rotation"]).as_euler("xyz", degrees=True)
        fitted = any(name not in given for name in parameters)  # something of the fit is used
    parameters.update(given)
    p = parameters
    angles = np.asarray(p.get("rotation", np.zeros(3)), dtype=np.float64)
    rotation = Rotation.from_euler("xyz", angles, degrees=True).as_matrix()
    shape = options.proxy
    if shape == "sphere":
        return proxies.Sphere(p["center"], p["radius"]), fitted, angles
    if shape == "ellipsoid":
        return proxies.Ellipsoid(p["center"], p["radii"], rotation), fitted, angles
    if shape == "plane":
        return proxies.Plane(p["center"], p["axis"]), fitted, angles
    if shape == "box":
        return proxies.Box(p["center"], p["radii"], rotation, p.get("radius") or 0.0), fitted, angles
    kind = proxies.Capsule if shape == "capsule" else proxies.Cylinder
    return kind(p["center"], p["axis"], p["half_length"], p["radius"]), fitted, angles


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
    require(Path(path).exists(), f"mesh proxy file not found: {path}")
    require(not Path(path).is_dir(), f"mesh proxy {path} is a directory, not a file")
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
            normals.append(unit_rows(n @ np.linalg.inv(linear)))
            triangles.append(t + offset)
            offset += len(p)
    require(positions, f"{source}: its meshes have no triangles")
    return MeshProxy.build(np.concatenate(positions), np.concatenate(triangles), np.concatenate(normals))
