"""Document -> renderer draw items: what the default scene shows, as plain arrays with world matrices.

- Every node of the default scene that has a mesh, with its world matrix; skinned meshes in their bind pose
  (``world(joint_0) @ inverseBindMatrix_0``), or posed by an animation sampled at a time (:class:`Pose`).
- Morph targets at their default weights (``node.weights``, else ``mesh.weights``; animated weights with a pose),
  applied to POSITION, NORMAL, TANGENT and to the outline channel's own deltas.
- Materials: ``baseColorFactor``, ``baseColorTexture`` (its ``texCoord``; ``KHR_texture_transform`` is not
  applied), ``alphaMode`` MASK cut-off, ``doubleSided``; COLOR_0 multiplies the base colour unless it is the outline
  channel or the masks set. With ``embedded_ramps`` a material's ``extras.toonprep.ramp`` (written by embed-ramp)
  becomes its ramp.
- bake-masks' shadow offset and outline width (``primitive.extras.toonprep.masks`` names the COLOR set and its
  components): :func:`baked_masks`.
- Geometry-shader adjacency from ``primitive.extras.toonprep.adjacency`` (written by build-adjacency).
- The outline normal: :func:`outline_source`.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from toonprep.errors import ToonprepError, require
from toonprep.preview.images import decode_image
from toonprep.preview.renderer import DrawItem, Ramp

if TYPE_CHECKING:
    from toonprep.gltf import Document, Primitive

#: Where bake-outline-normals lists what it wrote in a primitive: ``extras.toonprep.outline_normals`` =
#: ``{"channels": [..., CHANNEL], "space": "object" | "tangent", "encoding": ..., "scope": ...}`` (channel last).
OUTLINE_RECORD = "outline_normals"
_UNORM_TYPES = (5121, 5123)  # UNSIGNED_BYTE, UNSIGNED_SHORT


@dataclass(frozen=True)
class OutlineSource:
    """Where a primitive's outline normal lives: ``attribute`` (None: the lighting NORMAL), its decoding
    (renderer ``DrawItem.outline_encoding``: "vector", "color" or "octahedral") and whether it is in tangent space."""

    attribute: str | None = None
    encoding: str = "vector"
    tangent_space: bool = False

    def describe(self) -> str:
        """``"COLOR_0 (color, tangent space)"`` or ``"NORMAL"``: for messages and reports."""
        if self.attribute is None:
            return "NORMAL"
        return f"{self.attribute} ({self.encoding}, {'tangent' if self.tangent_space else 'object'} space)"


def channel_source(attribute: str, space: str | None = None) -> OutlineSource:
    """The source for an attribute name: COLOR_n decodes as colour, TEXCOORD_n as octahedral, anything else
    (``_OUTLINE_NORMAL``, TANGENT) as a vector. ``space`` "object"/"tangent"; None takes the bake step's default
    (tangent for COLOR/TEXCOORD, object otherwise)."""
    if attribute.startswith("COLOR_"):
        encoding = "color"
    elif attribute.startswith("TEXCOORD_"):
        encoding = "octahedral"
    else:
        encoding = "vector"
    require(space in (None, "object", "tangent"), f"outline space must be 'object' or 'tangent', got {space!r}")
    tangent = space == "tangent" if space is not None else encoding != "vector"
    return OutlineSource(attribute, encoding, tangent)


def parse_outline_source(text: str) -> str | OutlineSource:
    """``--outline-source`` value: "auto", "normal", or ``CHANNEL[:object|tangent]`` (e.g. ``COLOR_0``,
    ``TEXCOORD_3:object``, ``_OUTLINE_NORMAL``, ``TANGENT``; COLOR/TEXCOORD/TANGENT in any letter case)."""
    if text in ("auto", "normal"):
        return text
    name, _, space = text.partition(":")
    upper = name.upper()
    if re.fullmatch(r"(COLOR|TEXCOORD)_\d+|TANGENT", upper):
        name = upper
    require(bool(re.fullmatch(r"(COLOR|TEXCOORD)_\d+|TANGENT|_\w+", name)),
            f"--outline-source must be auto, normal or a channel such as _OUTLINE_NORMAL, TANGENT, COLOR_0, "
            f"TEXCOORD_3 (optionally :object or :tangent), got {text!r}")
    return channel_source(name, space or None)


def outline_source(prim: Primitive, requested: str | OutlineSource = "auto") -> OutlineSource:
    """The outline normal of ``prim`` for ``requested`` (:func:`parse_outline_source`).

    "auto" takes what bake-outline-normals recorded in the primitive (:data:`OUTLINE_RECORD`), else a
    ``_OUTLINE_NORMAL`` attribute, else the lighting NORMAL. A named channel the primitive lacks, or a tangent-space
    one without NORMAL and TANGENT, falls back to NORMAL (the caller reports the difference).
    """
    if requested == "normal":
        return OutlineSource()
    source: OutlineSource | None = requested if isinstance(requested, OutlineSource) else None
    if requested == "auto":
        extras = prim.json.get("extras")
        record = extras.get("toonprep", {}).get(OUTLINE_RECORD) if isinstance(extras, dict) else None
        channels = record.get("channels") if isinstance(record, dict) else None
        if isinstance(channels, list) and channels and isinstance(channels[-1], str):
            space = record.get("space")
            source = channel_source(channels[-1], space if space in ("object", "tangent") else None)
        if source is None or source.attribute not in prim.attributes:
            source = channel_source("_OUTLINE_NORMAL") if "_OUTLINE_NORMAL" in prim.attributes else OutlineSource()
    if source is None or source.attribute not in prim.attributes:
        return OutlineSource()
    if source.tangent_space and not {"NORMAL", "TANGENT"} <= set(prim.attributes):
        return OutlineSource()
    return source


@dataclass(frozen=True)
class Pose:
    """Sample animation ``animation`` (index or name) at ``time`` seconds (clamped to its range)."""

    animation: int | str
    time: float


def parse_pose(text: str) -> Pose:
    """``--pose ANIM:T``: an animation index or name, and a time in seconds (``0:1.5``, ``Walk:0.25``)."""
    name, sep, time = text.rpartition(":")
    try:
        seconds = float(time)
    except ValueError:
        seconds = float("nan")
    require(bool(sep and name) and np.isfinite(seconds), f"--pose must be ANIM:SECONDS, got {text!r}")
    return Pose(int(name) if name.isdigit() else name, seconds)


@dataclass
class SceneItems:
    """What :func:`draw_items` returns: the items, one report row per item, and notes for the user."""

    items: list[DrawItem] = field(default_factory=list)
    rows: list[dict[str, Any]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def draw_items(doc: Document, outline: str | OutlineSource = "auto", embedded_ramps: bool = False,
               pose: Pose | None = None) -> SceneItems:
    """Draw items for the default scene of ``doc`` (module docstring). Non-triangle primitives are not drawn."""
    from toonprep.gltf import mesh_instances

    result = SceneItems()
    gltf = doc.json
    animated = _sample_pose(doc, pose) if pose is not None else None
    worlds = _posed_worlds(gltf, animated[0]) if animated is not None else None
    images: dict[int, np.ndarray | None] = {}
    primitives = {(p.mesh_index, p.index): p for p in doc.primitives(triangles_only=False)}
    skipped = 0
    for instance in mesh_instances(doc):
        mesh = gltf["meshes"][instance.mesh]
        node = gltf["nodes"][instance.node]
        weights = node.get("weights", mesh.get("weights", []))
        if not isinstance(weights, list) or not all(isinstance(w, (int, float)) for w in weights):
            raise ToonprepError(f"node {instance.node}: morph weights must be a list of numbers, not {weights!r:.40}")
        if animated is not None and instance.node in animated[1]:
            weights = list(animated[1][instance.node])
        skin_matrices = None
        if instance.skin is not None and worlds is not None:
            skin_matrices = _joint_matrices(doc, instance.skin, worlds)
        model = worlds[instance.node] if worlds is not None and instance.skin is None else instance.world
        for p in range(len(mesh.get("primitives", []))):
            prim = primitives[(instance.mesh, p)]
            if prim.mode not in (4, 5, 6):
                skipped += 1
                continue
            item, row = _primitive_item(doc, prim, outline, weights, embedded_ramps, images, result.notes)
            if skin_matrices is not None:
                item = dataclasses.replace(_skinned(item, prim, skin_matrices), model=np.eye(4))
            else:
                item = dataclasses.replace(item, model=model)
            result.items.append(item)
            result.rows.append({"node": instance.node, "label": prim.label, **row})
    if skipped:
        result.notes.append(f"{skipped} point or line primitive(s) are not drawn")
    return result


def _primitive_item(doc, prim, outline, weights, embedded_ramps, images, notes) -> tuple[DrawItem, dict]:
    """The primitive's draw item in object space (morphed) and its report row."""
    positions = prim.positions
    normals = prim.normals
    tangents = prim.attribute("TANGENT")
    source = outline_source(prim, outline)
    if isinstance(outline, OutlineSource) and source != outline:
        notes.append(f"{prim.label} has no usable {outline.describe()}: its hull follows NORMAL")
    values = {"POSITION": positions, "NORMAL": normals, "TANGENT": tangents}
    if source.attribute is not None:
        values[source.attribute] = prim.attribute(source.attribute)
    values = _morphed(prim, values, weights)
    positions, normals, tangents = values["POSITION"], values["NORMAL"], values["TANGENT"]
    if normals is not None:
        length = np.linalg.norm(normals, axis=1, keepdims=True)
        normals = np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)
    outline_values = values.get(source.attribute) if source.attribute is not None else None
    unorm = False
    described = source.describe()
    if source.attribute is not None:
        accessor = doc.json["accessors"][prim.attributes[source.attribute]]
        unorm = bool(accessor.get("normalized")) and accessor.get("componentType") in _UNORM_TYPES
    elif normals is None:  # flat-shaded (no NORMAL): the hull follows normals averaged over the shared indices
        from toonprep.geometry.normals import vertex_normals

        outline_values = vertex_normals(positions, prim.triangles)
        described = "vertex normals (no NORMAL)"
    material = prim.material or {}
    pbr = material.get("pbrMetallicRoughness", {}) if isinstance(material, dict) else None
    texture_info = pbr.get("baseColorTexture") if isinstance(pbr, dict) else None
    try:  # what a shader reads from the material: malformed values are one clear error, not a crash
        factor = tuple(float(v) for v in pbr.get("baseColorFactor", (1.0, 1.0, 1.0, 1.0)))
        tex_coord = int(texture_info.get("texCoord", 0)) if isinstance(texture_info, dict) else 0
        if len(factor) != 4:
            raise ValueError
    except (AttributeError, TypeError, ValueError):
        raise ToonprepError(f"{prim.label}: its material is malformed (pbrMetallicRoughness must be an object, "
                            "baseColorFactor 4 numbers, baseColorTexture.texCoord a set number)") from None
    texture = uvs = None
    if isinstance(texture_info, dict):
        texture = _texture_image(doc, texture_info.get("index"), images, notes)
        uvs = prim.attribute(f"TEXCOORD_{tex_coord}")
        if uvs is None:
            texture = None
    if uvs is None:
        uvs = prim.attribute("TEXCOORD_0")  # hatching in UV space reads it (hatch_uv_scale), textured or not
    masks, mask_set = baked_masks(prim)
    if mask_set is not None and mask_set == source.attribute:  # the outline's own COLOR set (both bakes share it):
        masks = None  # its alpha, the width both write, counts once as the outline's; its rgb is the outline normal
    colors = prim.attribute("COLOR_0") if source.attribute != "COLOR_0" and mask_set != "COLOR_0" else None
    ramp = _embedded_ramp(doc, material, images, notes) if embedded_ramps else None
    triangles = prim.triangles
    adjacency = _adjacency(doc, prim, len(triangles), notes)
    item = DrawItem(
        positions=positions,
        triangles=triangles,
        normals=normals,
        uvs=None if uvs is None else uvs.astype(np.float32, copy=False),
        colors=None if colors is None else colors.astype(np.float32, copy=False),
        tangents=None if tangents is None else tangents.astype(np.float32, copy=False),
        outline=None if outline_values is None else outline_values.astype(np.float32, copy=False),
        outline_encoding=source.encoding,
        outline_tangent_space=source.tangent_space,
        outline_unorm=unorm,
        adjacency=adjacency,
        base_color_factor=factor,
        base_color_texture=texture,
        alpha_cutoff=float(material.get("alphaCutoff", 0.5)) if material.get("alphaMode") == "MASK" else None,
        double_sided=bool(material.get("doubleSided", False)),
        ramp=ramp,
        masks=masks,
    )
    row = {"triangles": int(item.triangles.shape[0]), "outline_normal": described,
           "adjacency": adjacency is not None, "ramp": ramp is not None}
    return item, row


def baked_masks(prim: Primitive) -> tuple[np.ndarray | None, str | None]:
    """((n, 2) float32 (shadow offset, outline width) or None, the COLOR set holding them) from bake-masks'
    record ``primitive.extras.toonprep.masks`` (``{"channel": "COLOR_N", "offset": "r", "width": "a"}``); a mask
    not baked reads neutral (0.5, 1). A record naming a set or component the primitive lacks is ignored."""
    extras = prim.json.get("extras")
    owned = extras.get("toonprep") if isinstance(extras, dict) else None
    record = owned.get("masks") if isinstance(owned, dict) else None
    channel = record.get("channel") if isinstance(record, dict) else None
    if not isinstance(channel, str) or channel not in prim.attributes:
        return None, None
    values = prim.attribute(channel).reshape(prim.vertex_count, -1)
    out = np.tile(np.array([0.5, 1.0], np.float32), (prim.vertex_count, 1))
    for column, mask in enumerate(("offset", "width")):
        component = record.get(mask)
        if isinstance(component, str) and component in "rgba" and len(component) == 1 \
                and "rgba".index(component) < values.shape[1]:
            out[:, column] = values[:, "rgba".index(component)]
    return out, channel


def _morphed(prim: Primitive, values: dict[str, np.ndarray | None], weights: list[float]) -> dict:
    """``values`` plus the weighted morph-target deltas of each name (the arrays are not modified in place)."""
    result = dict(values)
    for target, weight in enumerate(weights[: prim.target_count]):
        if weight == 0.0:
            continue
        for name, base in values.items():
            delta = prim.target_attribute(target, name) if base is not None else None
            if delta is not None:
                width = min(base.shape[1], delta.shape[1])
                morphed = result[name].astype(np.float32, copy=True)
                morphed[:, :width] += np.float32(weight) * delta[:, :width]
                result[name] = morphed
    return result


def _texture_image(doc: Document, index: Any, images: dict, notes: list[str]) -> np.ndarray | None:
    """RGBA uint8 image of texture ``index`` (decoded once per image), or None with a note."""
    textures = doc.json.get("textures", [])
    if not isinstance(index, int) or not 0 <= index < len(textures):
        return None
    source = textures[index].get("source")
    if source is None:
        notes.append(f"texture {index} has no PNG/JPEG source (only an extension's): drawn without it")
        return None
    if source not in images:
        try:
            images[source] = decode_image(doc.image_bytes(source)[0])
        except ToonprepError as err:
            notes.append(f"image {source} cannot be decoded ({err}): drawn without it")
            images[source] = None
    return images[source]


def _embedded_ramp(doc: Document, material: dict, images: dict, notes: list[str]) -> Ramp | None:
    extras = material.get("extras")
    record = extras.get("toonprep", {}).get("ramp") if isinstance(extras, dict) else None
    if not isinstance(record, dict):
        return None
    image = _texture_image(doc, record.get("texture"), images, notes)
    if image is None:
        return None
    return Ramp(image[..., :3], half_lambert=record.get("indexing", "half-lambert") == "half-lambert",
                scale=float(record.get("scale", 1.0)), v=float(record.get("v", 0.5)))


def _adjacency(doc: Document, prim: Primitive, triangles: int, notes: list[str]) -> np.ndarray | None:
    """(m,6) uint32 adjacency of ``primitive.extras.toonprep.adjacency``, or None (a stale one with a note)."""
    extras = prim.json.get("extras")
    record = extras.get("toonprep", {}).get("adjacency") if isinstance(extras, dict) else None
    if not isinstance(record, dict) or not isinstance(record.get("accessor"), int):
        return None
    indices = doc.read_accessor(record["accessor"]).reshape(-1)
    if indices.size != 6 * triangles or (indices.size and int(indices.max()) >= prim.vertex_count):
        notes.append(f"{prim.label}: its adjacency buffer does not match its {triangles} triangles: not drawn "
                     f"(run build-adjacency again)")
        return None
    return indices.reshape(-1, 6).astype(np.uint32)


# ------------------------------------------------------------------------------------------------ animation


def _sample_pose(doc: Document, pose: Pose) -> tuple[dict[int, dict[str, np.ndarray]], dict[int, np.ndarray]]:
    """(node -> sampled TRS values, node -> sampled morph weights) of the animation at the pose's time."""
    animations = doc.json.get("animations", [])
    names = [a.get("name") for a in animations]
    index = pose.animation if isinstance(pose.animation, int) else (
        names.index(pose.animation) if pose.animation in names else None)
    listing = ", ".join(f"{i}" + (f" {n!r}" if n else "") for i, n in enumerate(names)) or "none"
    require(index is not None and 0 <= index < len(animations),
            f"no animation {pose.animation!r} in the file (animations: {listing})")
    animation = animations[index]
    trs: dict[int, dict[str, np.ndarray]] = {}
    weights: dict[int, np.ndarray] = {}
    for channel in animation.get("channels", []):
        target = channel.get("target", {})
        node, path = target.get("node"), target.get("path")
        if node is None or path not in ("translation", "rotation", "scale", "weights"):
            continue
        sampler = animation["samplers"][channel["sampler"]]
        times = doc.read_accessor(sampler["input"]).astype(np.float64).reshape(-1)
        values = doc.read_accessor(sampler["output"]).astype(np.float64)
        values = values.reshape(len(times) * (3 if sampler.get("interpolation") == "CUBICSPLINE" else 1), -1)
        value = _interpolate(times, values, pose.time, sampler.get("interpolation", "LINEAR"), path == "rotation")
        if path == "weights":
            weights[node] = value
        else:
            trs.setdefault(node, {})[path] = value
    return trs, weights


def _interpolate(times: np.ndarray, values: np.ndarray, t: float, mode: str, rotation: bool) -> np.ndarray:
    """glTF sampler at time ``t`` (clamped): STEP, LINEAR (slerp for rotations) or CUBICSPLINE (Hermite)."""
    require(len(times) > 0, "animation sampler without keyframes")
    cubic = mode == "CUBICSPLINE"
    keys = values.reshape(len(times), 3, -1)[:, 1] if cubic else values
    if t <= times[0] or len(times) == 1:
        return keys[0]
    if t >= times[-1]:
        return keys[-1]
    i = int(np.searchsorted(times, t, side="right")) - 1
    span = times[i + 1] - times[i]
    s = (t - times[i]) / span if span > 0 else 0.0
    if mode == "STEP":
        return keys[i]
    if cubic:
        triples = values.reshape(len(times), 3, -1)
        p0, m0 = triples[i, 1], triples[i, 2] * span
        p1, m1 = triples[i + 1, 1], triples[i + 1, 0] * span
        s2, s3 = s * s, s * s * s
        value = (2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * m0 + (-2 * s3 + 3 * s2) * p1 + (s3 - s2) * m1
        return value / np.linalg.norm(value) if rotation else value
    a, b = keys[i], keys[i + 1]
    if not rotation:
        return (1 - s) * a + s * b
    dot = float(np.dot(a, b))
    if dot < 0.0:
        b, dot = -b, -dot
    if dot > 0.9995:
        value = (1 - s) * a + s * b
    else:
        angle = np.arccos(dot)
        value = (np.sin((1 - s) * angle) * a + np.sin(s * angle) * b) / np.sin(angle)
    return value / np.linalg.norm(value)


def _posed_worlds(gltf: dict, trs: dict[int, dict[str, np.ndarray]]) -> dict[int, np.ndarray]:
    """World matrices with the sampled TRS values replacing the nodes' own (a matrix node keeps its matrix)."""
    from toonprep.gltf import world_matrices

    nodes = []
    for i, node in enumerate(gltf.get("nodes", [])):
        if i in trs and "matrix" not in node:
            node = {**node, **{path: value.tolist() for path, value in trs[i].items()}}
        nodes.append(node)
    return world_matrices({**gltf, "nodes": nodes})


def _joint_matrices(doc: Document, skin_index: int, worlds: dict[int, np.ndarray]) -> np.ndarray:
    """(J,4,4) float64 skinning matrices ``world(joint_j) @ inverseBindMatrix_j`` (object -> world)."""
    skin = doc.json["skins"][skin_index]
    joints = skin.get("joints", [])
    ibm = (doc.read_accessor(skin["inverseBindMatrices"]).astype(np.float64) if "inverseBindMatrices" in skin
           else np.tile(np.eye(4), (len(joints), 1, 1)))
    require(len(ibm) >= len(joints), f"skin {skin_index} has fewer inverse bind matrices than joints")
    return np.stack([worlds[j] @ ibm[k] for k, j in enumerate(joints)]) if joints else np.eye(4)[None]


def _skinned(item: DrawItem, prim: Primitive, matrices: np.ndarray) -> DrawItem:
    """The item with linear-blend skinning applied on the CPU (positions, normals, tangents, object-space outline
    vectors), in world space. Weights of every JOINTS_n/WEIGHTS_n set are used; they are normalised to sum 1."""
    joint_sets, weight_sets = [], []
    n = 0
    while f"JOINTS_{n}" in prim.attributes and f"WEIGHTS_{n}" in prim.attributes:
        joint_sets.append(prim.attribute(f"JOINTS_{n}").astype(np.int64))
        weight_sets.append(prim.attribute(f"WEIGHTS_{n}").astype(np.float64))
        n += 1
    if not joint_sets:
        return item
    joints, weights = np.concatenate(joint_sets, axis=1), np.concatenate(weight_sets, axis=1)
    require(int(joints.max()) < len(matrices), f"{prim.label}: JOINTS name a joint the skin does not have")
    total = weights.sum(axis=1, keepdims=True)
    weights = np.divide(weights, total, out=np.zeros_like(weights), where=total > 0).astype(np.float32)
    rows = matrices[:, :3, :].astype(np.float32)  # (J,3,4)
    blended = np.einsum("vk,vkij->vij", weights, rows[joints])  # (n,3,4) per-vertex matrix

    def points(p: np.ndarray) -> np.ndarray:
        return np.einsum("vij,vj->vi", blended[:, :, :3], p) + blended[:, :, 3]

    def vectors(v: np.ndarray | None) -> np.ndarray | None:
        return None if v is None else np.einsum("vij,vj->vi", blended[:, :, :3], v[:, :3])

    tangents = item.tangents
    if tangents is not None:
        tangents = np.concatenate([vectors(tangents), tangents[:, 3:]], axis=1)
    outline = item.outline
    if outline is not None and item.outline_encoding == "vector" and not item.outline_tangent_space:
        outline = vectors(outline)
    return dataclasses.replace(item, positions=points(item.positions), normals=vectors(item.normals),
                               tangents=tangents, outline=outline)
