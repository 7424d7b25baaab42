"""Node hierarchy: world transforms of nodes, mesh instances, and the bind-pose space of skinned meshes.

Matrices are float64 (4, 4), column-vector convention (``p_world = M @ [x, y, z, 1]``), as glTF stores them
column-major. Skinned meshes ignore their node's transform (glTF 2.0 §3.7.3.3): their bind-pose space is given by
``world(joint_0) @ inverseBindMatrix_0`` at the rest pose, which is the same matrix for every joint of a rigid bind.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ToonprepError

if TYPE_CHECKING:
    from .document import Document


def local_matrix(node: dict[str, Any]) -> np.ndarray:
    """The node's local transform from ``matrix`` or from translation/rotation (x, y, z, w)/scale."""
    if "matrix" in node:
        values = np.asarray(node["matrix"], dtype=np.float64)
        if values.shape != (16,):
            raise ToonprepError("node matrix must have 16 numbers")
        return values.reshape(4, 4).T
    t = np.asarray(node.get("translation", [0, 0, 0]), dtype=np.float64)
    x, y, z, w = np.asarray(node.get("rotation", [0, 0, 0, 1]), dtype=np.float64)
    s = np.asarray(node.get("scale", [1, 1, 1]), dtype=np.float64)
    rotation = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    matrix = np.eye(4)
    matrix[:3, :3] = rotation * s[None, :]
    matrix[:3, 3] = t
    return matrix


def world_matrices(gltf: dict[str, Any]) -> dict[int, np.ndarray]:
    """World matrix of every node reachable from any root (all scenes); cycles are a :class:`ToonprepError`."""
    nodes = gltf.get("nodes", [])
    parents: dict[int, int] = {}
    for i, node in enumerate(nodes):
        for child in node.get("children", []):
            if not isinstance(child, int) or not 0 <= child < len(nodes):
                raise ToonprepError(f"node {i} names child {child!r}, which does not exist")
            if child in parents or child == i:
                raise ToonprepError(f"node {child} has more than one parent or is its own child")
            parents[child] = i
    result: dict[int, np.ndarray] = {}
    stack = [(i, np.eye(4)) for i in range(len(nodes)) if i not in parents]
    while stack:
        index, parent = stack.pop()
        if index in result:
            raise ToonprepError(f"node hierarchy has a cycle through node {index}")
        result[index] = parent @ local_matrix(nodes[index])
        stack.extend((child, result[index]) for child in nodes[index].get("children", []))
    if len(result) != len(nodes):
        raise ToonprepError("node hierarchy has a cycle")
    return result


def scene_nodes(gltf: dict[str, Any]) -> list[int]:
    """Nodes of the default scene (``scene``, else scene 0, else every node), parents before children."""
    nodes = gltf.get("nodes", [])
    scenes = gltf.get("scenes", [])
    if scenes:
        roots = list(scenes[gltf.get("scene", 0)].get("nodes", []))
    else:
        children = {c for n in nodes for c in n.get("children", [])}
        roots = [i for i in range(len(nodes)) if i not in children]
    order, stack = [], list(reversed(roots))
    while stack:
        index = stack.pop()
        order.append(index)
        stack.extend(reversed(nodes[index].get("children", [])))
    return order


@dataclass(frozen=True)
class MeshInstance:
    """A node that draws a mesh: ``world`` maps the mesh's object space to world (bind pose when skinned)."""

    node: int
    mesh: int
    world: np.ndarray
    skin: int | None


def mesh_instances(doc: Document) -> list[MeshInstance]:
    """Every node of the default scene that has a mesh, with its world (or bind-pose) matrix."""
    gltf = doc.json
    worlds = world_matrices(gltf)
    instances = []
    for index in scene_nodes(gltf):
        node = gltf["nodes"][index]
        if "mesh" not in node:
            continue
        skin = node.get("skin")
        world = bind_matrix(doc, skin, worlds) if skin is not None else worlds[index]
        instances.append(MeshInstance(index, node["mesh"], world, skin))
    return instances


def bind_matrix(doc: Document, skin_index: int, worlds: dict[int, np.ndarray] | None = None) -> np.ndarray:
    """Object space -> world at the rest pose for a skinned mesh: ``world(joint_0) @ IBM_0``."""
    gltf = doc.json
    worlds = worlds if worlds is not None else world_matrices(gltf)
    skin = gltf["skins"][skin_index]
    joints = skin.get("joints", [])
    if not joints:
        return np.eye(4)
    ibm = np.eye(4)
    if "inverseBindMatrices" in skin:
        matrices = doc.read_accessor(skin["inverseBindMatrices"])
        ibm = matrices[0].astype(np.float64)
    return worlds[joints[0]] @ ibm
