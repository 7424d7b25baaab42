"""Extract feature edges (creases, borders, material boundaries, UV seams, non-manifold edges) as glTF LINES.

For every mesh that a node draws, the edges of all its triangle primitives are found together (see
:mod:`toonprep.geometry.edges`; positions welded exactly or within ``weld_tolerance``, so edges run across UV and
normal seams and between primitives). The result is a new mesh ``<mesh name>_toonprep_edges`` with one ``LINES``
primitive per source primitive and edge kind. Each reuses its source primitive's POSITION accessor (and
JOINTS_n/WEIGHTS_n (a JOINTS_n naming zero-weight joints is copied with those set to 0), and the POSITION
morph-target deltas with the mesh's default weights and an animation channel
per channel that animates the source node's weights, so skinned and morphed meshes keep their lines on the surface)
with a new index accessor, has no material (an engine gives lines its own), and says what it holds::

    "extras": {"toonprep": {"edge_kind": "crease", "source_primitive": 0}}

Every node that draws the mesh gets a node ``<node name>_toonprep_edges`` drawing the edges mesh: a child with no
transform of its own, or for a skinned node a root node with the same skin (a skinned mesh ignores every node
transform, so a root node draws the same and keeps the validator's skinned-mesh-not-root warning away). An edge of
two selected kinds is in both primitives. A rerun first removes the nodes and meshes the previous run added (marked
``extras.toonprep.edges``).
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from toonprep.errors import require
from toonprep.geometry.edges import EDGE_KINDS, feature_edges
from toonprep.geometry.normals import face_normals
from toonprep.geometry.weld import weld_positions
from toonprep.gltf import Document, Primitive
from toonprep.gltf.accessors import TARGET_ARRAY_BUFFER, TARGET_ELEMENT_ARRAY_BUFFER
from toonprep.gltf.document import OWNED

NAME = "extract-edges"
LINES = 1
SUFFIX = "_toonprep_edges"
UNSIGNED_SHORT, UNSIGNED_INT = 5123, 5125


@dataclass
class Options:
    """Which edges to extract.

    ``types``: kinds to write, any of ``crease``, ``border``, ``material``, ``seam``, ``non_manifold`` (also
    spelled ``non-manifold``); default crease, border, material. ``crease_angle``: degrees between the two face
    normals above which an edge is a crease (default 60; 0 for a flat continuation, 90 at a cube's edge).
    ``weld_tolerance``: positions within this distance (model units) are one position (default 0: exact).
    ``uv``: the texture-coordinate attribute seams compare (default TEXCOORD_0).
    """

    types: tuple[str, ...] = ("crease", "border", "material")
    crease_angle: float = 60.0
    weld_tolerance: float = 0.0
    uv: str = "TEXCOORD_0"


def edge_kinds(types: tuple[str, ...] | list[str] | str) -> tuple[str, ...]:
    """Normalise a list of kinds (or a comma-separated string): ``-`` becomes ``_``, duplicates go, order stays."""
    if isinstance(types, str):
        types = [t for t in types.split(",") if t.strip()]
    kinds = tuple(dict.fromkeys(t.strip().replace("-", "_") for t in types))
    require(kinds, "no edge types given")
    for kind in kinds:
        require(kind in EDGE_KINDS, f"unknown edge type {kind!r}; types: {', '.join(EDGE_KINDS)}")
    return kinds


def apply(doc: Document, options: Options) -> dict[str, Any]:
    """Replace the previous run's edge nodes and meshes with new ones; returns the per-mesh report."""
    kinds = edge_kinds(options.types)
    require(0.0 <= options.crease_angle <= 180.0, f"crease angle must be 0 to 180 degrees, not {options.crease_angle}")
    remove_previous(doc)
    nodes = doc.json.get("nodes", [])
    drawn: dict[int, list[int]] = {}
    for n, node in enumerate(nodes):
        if isinstance(node.get("mesh"), int):
            drawn.setdefault(node["mesh"], []).append(n)
    report = []
    for mesh_index in sorted(drawn):
        prims = [p for p in doc.primitives(triangles_only=True) if p.mesh_index == mesh_index]
        prims = [p for p in prims if "POSITION" in p.attributes]
        if not prims:
            continue
        per_primitive, counts = mesh_edges(prims, kinds, options)
        row: dict[str, Any] = {"mesh": mesh_index, "name": doc.json["meshes"][mesh_index].get("name"), **counts}
        primitives = []
        for prim, by_kind in zip(prims, per_primitive, strict=True):
            used = {kind: pairs for kind, pairs in by_kind.items() if len(pairs)}
            attributes = _vertex_attributes(doc, prim) if used else {}
            primitives += [_lines_primitive(doc, prim, attributes, kind, pairs) for kind, pairs in used.items()]
        if primitives:
            edges_mesh = _add_edges_mesh(doc, mesh_index, primitives)
            row["edges_mesh"] = edges_mesh
            row["nodes"] = [_add_edges_node(doc, n, edges_mesh) for n in drawn[mesh_index]]
        report.append(row)
    doc.record_step(NAME, dataclasses.asdict(dataclasses.replace(options, types=kinds)))
    totals = {kind: sum(row[kind] for row in report) for kind in kinds}
    return {"meshes": report, "totals": totals}


def mesh_edges(
    prims: list[Primitive], kinds: tuple[str, ...], options: Options
) -> tuple[list[dict[str, np.ndarray]], dict[str, int]]:
    """Feature edges of several primitives of one mesh, found on their concatenation.

    Returns, per primitive, ``{kind: (k,2) uint32 vertex pairs of that primitive}`` for each kind in ``kinds``,
    and the count of each kind over the mesh. Material edges separate primitives with different ``material``
    indices; seams compare ``options.uv`` (not computed when no primitive has it; a primitive without it counts as
    UV (0, 0)).
    """
    positions = [p.positions for p in prims]
    vertex_offsets = np.cumsum([0] + [len(p) for p in positions])
    triangles = [p.triangles for p in prims]
    triangle_offsets = np.cumsum([0] + [len(t) for t in triangles])
    all_positions = np.concatenate(positions)
    all_triangles = np.concatenate([t + offset for t, offset in zip(triangles, vertex_offsets[:-1], strict=True)])
    ids, _ = weld_positions(all_positions, options.weld_tolerance, all_triangles)
    uvs = [None if (u := p.attribute(options.uv)) is None else u.reshape(len(u), -1) for p in prims]
    uv = None
    widths = {u.shape[1] for u in uvs if u is not None}
    if widths:
        require(len(widths) == 1, f"{options.uv} has a different number of components in different primitives")
        width = widths.pop()
        uv = np.concatenate(
            [np.zeros((len(p), width)) if u is None else u for p, u in zip(positions, uvs, strict=True)]
        )
    materials = np.repeat(
        [-1 if p.json.get("material") is None else p.json["material"] for p in prims], np.diff(triangle_offsets)
    )
    found = feature_edges(
        all_triangles,
        ids,
        face_normals(all_positions, all_triangles),
        crease_angle=options.crease_angle,
        uvs=uv,
        triangle_groups=materials,
    )
    owner = np.searchsorted(triangle_offsets, found.source, side="right") - 1
    per_primitive: list[dict[str, np.ndarray]] = [{} for _ in prims]
    for kind in kinds:
        selected = (found.kinds & EDGE_KINDS[kind]) != 0
        for i in range(len(prims)):
            mine = selected & (owner == i)
            per_primitive[i][kind] = (found.vertices[mine] - vertex_offsets[i]).astype(np.uint32)
    counts = found.counts()
    return per_primitive, {kind: counts[kind] for kind in kinds}


def _vertex_attributes(doc: Document, prim: Primitive) -> dict[str, int]:
    """The accessors the lines of ``prim`` use: its POSITION and skinning attributes, shared.

    Except a JOINTS_n that names a joint with zero weight (harmless, but the validator warns on every use of it):
    the lines get a copy with those joint indices set to 0, which deforms the same.
    """
    attributes = {}
    for name, index in prim.attributes.items():
        if name.startswith("JOINTS_"):
            joints, weights = prim.attribute(name), prim.attribute("WEIGHTS_" + name.removeprefix("JOINTS_"))
            unused = (weights == 0) & (joints != 0) if weights is not None else None
            if unused is not None and unused.any():
                component = doc.json["accessors"][index]["componentType"]
                index = doc.add_accessor(
                    np.where(unused, 0, joints), component_type=component, target=TARGET_ARRAY_BUFFER
                )
        if name == "POSITION" or name.startswith(("JOINTS_", "WEIGHTS_")):
            attributes[name] = index
    return attributes


def _lines_primitive(
    doc: Document, prim: Primitive, attributes: dict[str, int], kind: str, pairs: np.ndarray
) -> dict[str, Any]:
    """A LINES primitive over ``prim``'s vertices (the given attribute accessors) drawing ``pairs``."""
    flat = pairs.reshape(-1)
    component = UNSIGNED_SHORT if int(flat.max()) < 65535 else UNSIGNED_INT
    lines: dict[str, Any] = {
        "attributes": dict(attributes),
        "indices": doc.add_accessor(flat, component_type=component, target=TARGET_ELEMENT_ARRAY_BUFFER),
        "mode": LINES,
        "extras": {OWNED: {"edge_kind": kind, "source_primitive": prim.index}},
    }
    targets = prim.json.get("targets", [])
    if targets and all("POSITION" in t for t in targets):
        lines["targets"] = [{"POSITION": t["POSITION"]} for t in targets]
    return lines


def _add_edges_mesh(doc: Document, mesh_index: int, primitives: list[dict[str, Any]]) -> int:
    """Append the edges mesh of mesh ``mesh_index``; returns its index."""
    source = doc.json["meshes"][mesh_index]
    with_targets = [p for p in primitives if "targets" in p]
    if len(with_targets) != len(primitives):  # every primitive of a mesh needs the same number of targets
        for p in with_targets:
            del p["targets"]
    mesh: dict[str, Any] = {
        "name": f"{source.get('name') or f'mesh{mesh_index}'}{SUFFIX}",  # a name that is not a string: as text
        "primitives": primitives,
        "extras": {OWNED: {"edges": {"source_mesh": mesh_index}}},
    }
    if with_targets and len(with_targets) == len(primitives) and "weights" in source:
        mesh["weights"] = list(source["weights"])
    meshes = doc.json["meshes"]
    meshes.append(mesh)
    return len(meshes) - 1


def _add_edges_node(doc: Document, node_index: int, edges_mesh: int) -> int:
    """Add the node drawing ``edges_mesh`` for node ``node_index``: its child, or for a skinned node a root node
    with the same skin in every scene that shows it (a skinned mesh ignores every node transform)."""
    nodes = doc.json["nodes"]
    source = nodes[node_index]
    node: dict[str, Any] = {
        "name": f"{source.get('name') or f'node{node_index}'}{SUFFIX}",  # a name that is not a string: as text
        "mesh": edges_mesh,
        "extras": {OWNED: {"edges": {"source_node": node_index}}},
    }
    if "skin" in source:
        node["skin"] = source["skin"]
    morphed = "targets" in doc.json["meshes"][edges_mesh]["primitives"][0]
    if morphed and "weights" in source:
        node["weights"] = list(source["weights"])
    instancing = source.get("extensions", {}).get("EXT_mesh_gpu_instancing")
    if instancing is not None:
        node["extensions"] = {"EXT_mesh_gpu_instancing": copy.deepcopy(instancing)}
    nodes.append(node)
    index = len(nodes) - 1
    if morphed:  # the edges follow the source node's animated morph weights
        for animation in doc.json.get("animations", []):
            channels = animation.get("channels", [])
            for channel in list(channels):
                if channel.get("target", {}).get("node") == node_index and channel["target"].get("path") == "weights":
                    target = {"node": index, "path": "weights"}
                    channels.append({"sampler": channel["sampler"], "target": target, "extras": {OWNED: {"edges": {}}}})
    if "skin" not in source:
        source.setdefault("children", []).append(index)
        return index
    parents = {child: p for p, other in enumerate(nodes) for child in other.get("children", [])}
    root = node_index
    while root in parents:
        root = parents[root]
    for scene in doc.json.get("scenes", []):
        if root in scene.get("nodes", []):
            scene["nodes"].append(index)
    return index


def remove_previous(doc: Document) -> None:
    """Remove the nodes and meshes a previous run added (``extras.toonprep.edges``), renumbering references.

    Their index accessors become unreferenced and are dropped when saving; the animation channels it added for
    them go too. A node of ours that a skin or another animation channel names is refused (something else has come
    to depend on it).
    """
    gltf = doc.json
    dead_meshes = {i for i, mesh in enumerate(gltf.get("meshes", [])) if _is_ours(mesh)}
    dead_nodes = {i for i, node in enumerate(gltf.get("nodes", [])) if _is_ours(node)}
    for animation in gltf.get("animations", []):
        animation["channels"] = [c for c in animation.get("channels", []) if not _is_ours(c)]
    doc.remove_nodes_and_meshes(dead_nodes, dead_meshes, "a previous extract-edges run")


def _is_ours(item: Any) -> bool:
    extras = item.get("extras") if isinstance(item, dict) else None
    return isinstance(extras, dict) and isinstance(extras.get(OWNED), dict) and "edges" in extras[OWNED]
