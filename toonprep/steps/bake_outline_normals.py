"""Bake smoothed outline normals (inverted-hull extrusion directions) into a channel engines read.

The outline normal of a vertex is the angle-weighted normal of the mesh *welded by position*, so every copy of a
position (UV seams, hard edges, one primitive per material) gets the same direction and the hull does not tear; the
lighting NORMAL is left as it is. Computation (:mod:`toonprep.geometry.weld`, :mod:`toonprep.geometry.normals`):

* Scope: ``primitive`` welds each primitive alone; ``mesh`` (default) welds all triangle primitives of a glTF mesh
  together (object space); ``scene`` welds every mesh drawn by the default scene in world space (skinned meshes in
  their bind pose; a mesh drawn by several nodes uses its first node; meshes no node draws are baked per mesh).
  Results go back to each mesh's object space through the inverse of the normal matrix.
* Weld: bit-identical positions (``weld_tolerance = 0``), or within ``weld_tolerance`` model units (a triangle with
  two corners that close collapses and adds nothing; no other triangle loses a corner to the weld). The exact weld
  joins every copy of a position, also the corners of a triangle that already has two identical corners (it has zero
  area and contributes nothing either way).
* A vertex left without a direction (only degenerate triangles; front and back of a welded double-sided sheet
  cancelling) keeps its own NORMAL, else the normal of a face it belongs to. A primitive without NORMAL gets one
  first (see :func:`missing_normals`), written to the file with a NORMAL delta for every morph target that moves
  positions (the generated normals of the morphed shape, of the same kind, minus the base's), and the report says
  so.
* Morph targets: for each target that moves positions, the outline normals of the morphed shape (same welding) are
  encoded like the base, and their difference from the stored base is written as that target's delta of the channel,
  so at weight 1 the channel decodes exactly to the morphed shape's encoding (octahedral codes blend linearly, so
  in-between weights of the ``uv`` target are approximate).

Storage (``target``; defaults per target in parentheses; :data:`DECODE` gives each decode formula):

* ``attribute``: float VEC3 ``name`` (``_OUTLINE_NORMAL``), object space (or tangent space).
* ``tangent``: TANGENT.xyz = outline normal (object space), w kept from an existing TANGENT, else 1.
* ``color[:N]``: COLOR_N VEC4 (unorm8; or unorm16, float): ``rgb = n * 0.5 + 0.5`` in tangent space (or object),
  alpha = ``width`` (a constant, or copied from a channel); without one, the alpha where it holds a width toonprep
  knows (an earlier bake's, bake-masks' width mask, or a mask ``toonprep paint`` recorded in
  ``extras.toonprep.paint_masks``), else the
  preset's width (``liltoon``: 1), else the existing alpha, else 1.
* ``uv[:N]``: TEXCOORD_N octahedral (float ``[-1, 1]``, or unorm16 ``[0, 1]`` read as ``e * 2 - 1``), tangent space
  (or object).

Tangent space uses the vertex's TANGENT frame as shaders build it (``N``, ``T``, ``B = cross(N, T) * w``,
:func:`toonprep.geometry.tangents.to_tangent_space`). Without TANGENT, one is generated and written: MikkTSpace-style
from NORMAL and the normal texture's TEXCOORD (TEXCOORD_0 without one; v flipped, glTF convention), or, where that
TEXCOORD is missing (or is the target), from NORMAL alone (:func:`toonprep.geometry.tangents.basis_tangents`, the
branchless orthonormal basis of Duff et al. 2017: deterministic, the same tangent for the same normal); the report
row's ``tangent_frame`` and notes say which. COLOR_N and TEXCOORD_N sets must be contiguous in glTF: a set beyond
the next free one is refused unless ``fill_sets`` (the ``unity-uv`` preset) adds the missing lower sets (COLOR
white, TEXCOORD zero), which the report lists.

Compensation (``compensate``): a hull pushed along a smoothed normal is thinner than its width where the faces
turn away from that normal (cube corner 0.58, 90-degree edge 0.71). Each vertex then gets the push of
:func:`toonprep.geometry.hull_width.mitre_outline`: the shortest push that moves every face of its welded position
at least the width (where three faces meet, the mitre of their offset planes; its direction replaces the smoothed
one), clamped to :data:`COMPENSATE_CLAMP`, stored as the length of the ``attribute`` vector (its decode, ``n =
value.xyz``, keeps the length: shaders must not normalise it). The other targets are refused: glTF requires a unit
TANGENT.xyz, octahedral codes and colour rgb hold unit vectors, and COLOR alpha already holds the width mask (a factor
multiplied in would compound on every re-bake that keeps the alpha). Morph targets get the push of their own shape.

Safety: a channel that holds data toonprep did not write is replaced only with ``overwrite`` (``next_free`` stores
COLOR/TEXCOORD outline normals in the next free set instead); so is TANGENT for the ``tangent`` target when the
material has a normal texture. A COLOR set that is constant white (exporters' default) or that ``toonprep paint``
created for a width mask holds no such data, nor a set that holds only masks toonprep wrote (bake-masks', white
elsewhere: :func:`toonprep.steps.channel_safety.holds_only_masks`; its width in alpha is kept, a bake-masks mask in
rgb is replaced and the report says so). Nothing is lost for good: the replaced channel (its accessor and its
morph deltas, untouched) is kept as the vertex attribute ``_TOONPREP_OUTLINE_ORIGINAL_CHANNEL`` (of each morph
target too), which ``primitive.extras.toonprep["outline_normals.original.CHANNEL"]`` (and ``...CHANNEL.target.T``)
names (:mod:`toonprep.steps.channel_safety`: no accessor only extras name; files of older versions, which named the
accessor, still read and are moved to this form), and put back, at its place among the attributes, when a later bake
no longer writes that channel, or by :func:`remove`. What a run wrote is listed in
``primitive.extras.toonprep.outline_normals``; a rerun first undoes it (the same as :func:`remove` does for one
primitive), so running twice gives the same file, and
replacing a channel once authorises its later re-bakes. What other steps did since stays theirs: a generated NORMAL
that an edit replaced (``outline_normals.generated.NORMAL`` names the one bake wrote), and a higher COLOR/TEXCOORD
set (the set bake leaves below it becomes neutral: white, zeros).
"""

from __future__ import annotations

import dataclasses
import re
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from toonprep.errors import ToonprepError, require
from toonprep.geometry.encodings import encode_unit_to_color, octahedral_encode, octahedral_encode_unorm, quantize_unorm
from toonprep.geometry.hull_width import mitre_outline
from toonprep.geometry.normals import WEIGHTINGS, face_normals, outline_normals, vertex_normals
from toonprep.geometry.tangents import basis_tangents, generate_tangents, to_tangent_space
from toonprep.geometry.weld import kept_triangles, weld_positions
from toonprep.gltf import Document, Primitive, mesh_instances
from toonprep.steps.channel_safety import (
    bake_order,
    describe_data,
    holds_only_masks,
    insert_key,
    kept_originals,
    masks_width_in_alpha,
    migrate_originals,
    neutral_set,
    next_color_set,
    pack_originals,
    painted_mask,
    release_entries,
    stamp_order,
    superseded_masks,
    unpack_originals,
)

NAME = "bake-outline-normals"
RECORD = "outline_normals"
SCOPES = ("primitive", "mesh", "scene")
TARGETS = ("attribute", "tangent", "color", "uv")
SPACES = ("object", "tangent")
ENCODINGS = {
    "attribute": ("float",),
    "tangent": ("float",),
    "color": ("unorm8", "unorm16", "float"),
    "uv": ("octahedral", "unorm16"),
}
DEFAULT_SPACE = {"attribute": "object", "tangent": "object", "color": "tangent", "uv": "tangent"}
#: How a shader gets the outline normal ``n`` back from each target and encoding (then, in tangent space,
#: ``n = T * n.x + B * n.y + N * n.z`` with ``T = normalize(TANGENT.xyz)``, ``B = cross(N, T) * TANGENT.w``).
DECODE = {
    ("attribute", "float"): "n = ATTRIBUTE.xyz",
    ("tangent", "float"): "n = TANGENT.xyz",
    ("color", "unorm8"): "n = COLOR.rgb * 2 - 1 (COLOR = c / 255), width = COLOR.a",
    ("color", "unorm16"): "n = COLOR.rgb * 2 - 1 (COLOR = c / 65535), width = COLOR.a",
    ("color", "float"): "n = COLOR.rgb * 2 - 1, width = COLOR.a",
    ("uv", "octahedral"): "n = oct_decode(UV); oct_decode(e): v = (e, 1 - |e.x| - |e.y|); "
    "if v.z < 0: v.xy = (1 - |v.yx|) * sign(v.xy); n = normalize(v)",
    ("uv", "unorm16"): "n = oct_decode(UV * 2 - 1) (UV = c / 65535)",
}
#: Engine conventions; explicit options override a preset's values.
PRESETS: dict[str, dict[str, Any]] = {
    "liltoon": {"target": "color:0", "space": "tangent", "encoding": "unorm8", "default_width": 1.0},
    "unity-uv": {"target": "uv:3", "space": "tangent", "encoding": "octahedral", "fill_sets": True},
    "tangent": {"target": "tangent", "space": "object", "encoding": "float"},
    "threejs": {"target": "attribute", "name": "_OUTLINE_NORMAL", "space": "object", "encoding": "float"},
}
UNSIGNED_BYTE, UNSIGNED_SHORT = 5121, 5123
#: Largest width factor ``compensate`` stores (a face 75.5 degrees or more from the outline normal).
COMPENSATE_CLAMP = 4.0
_CHANGED_DEGREES = 0.01  # a vertex "changed direction" when its outline normal is farther than this from NORMAL


@dataclass
class Options:
    """What to bake and where. ``None`` means "from the preset, else the target's default".

    ``preset``: one of :data:`PRESETS` (default none). ``target``: ``attribute`` (default), ``tangent``,
    ``color[:N]``, ``uv[:N]`` (N defaults to 0). ``name``: the attribute name for ``attribute`` (default
    ``_OUTLINE_NORMAL``; must start with ``_``). ``space``: ``object`` or ``tangent`` (default :data:`DEFAULT_SPACE`).
    ``encoding``: one of :data:`ENCODINGS` for the target (default the first). ``width``: COLOR alpha: a number in
    [0, 1], or a channel component to copy (``color.r``, ``color:1.a``, ``_WIDTH``, ``_WIDTH.x``); default: keep the
    alpha when it holds a width toonprep knows (an earlier bake's, or a mask painted by ``toonprep paint``), else the
    preset's width (``liltoon``: 1), else the channel's alpha, else 1. ``scope``: ``primitive``, ``mesh`` (default),
    ``scene``. ``weighting``: ``angle`` (default), ``area``, ``uniform``. ``weld_tolerance``: model units, 0
    (default) = exact. ``morph_targets``: write morph-target deltas of the channel (default True). ``overwrite``:
    allow replacing channels that hold data (default False; the replaced channel is kept in the record and comes
    back when the bake is redone elsewhere or removed, :func:`remove`). ``next_free``: when the COLOR/TEXCOORD
    target holds data, store in the next free set of that kind instead (default False). ``fill_sets``: allow a set
    number beyond the next free one by adding the missing lower sets (COLOR white, TEXCOORD zero; default False,
    the ``unity-uv`` preset sets it). ``compensate``: push along the mitre of the faces and store the factor that
    keeps the width constant at hard edges and corners as the vector's length (attribute target only); default False.
    """

    preset: str | None = None
    target: str | None = None
    name: str | None = None
    space: str | None = None
    encoding: str | None = None
    width: float | str | None = None
    scope: str = "mesh"
    weighting: str = "angle"
    weld_tolerance: float = 0.0
    morph_targets: bool = True
    overwrite: bool = False
    next_free: bool = False
    fill_sets: bool | None = None
    compensate: bool = False


@dataclass(frozen=True)
class Plan:
    """Options resolved against the preset and defaults: the channel, its space and encoding, the width source."""

    target: str
    channel: str
    set_index: int
    space: str
    encoding: str
    width: float | str | None  # explicit width (a number or a channel component)
    default_width: float | None = None  # the preset's width where the alpha holds no width toonprep knows
    fill_sets: bool = False

    @property
    def decode(self) -> str:
        return DECODE[(self.target, self.encoding)].replace("ATTRIBUTE", self.channel)


def plan_of(options: Options) -> Plan:
    """Resolve and check ``options`` (a :class:`ToonprepError` names the bad one)."""
    preset: dict[str, Any] = {}
    if options.preset is not None:
        require(options.preset in PRESETS, f"unknown preset {options.preset!r}; presets: {', '.join(PRESETS)}")
        preset = PRESETS[options.preset]

    def pick(key: str, default: Any) -> Any:
        value = getattr(options, key)
        return value if value is not None else preset.get(key, default)

    target_text = str(pick("target", "attribute"))
    match = re.fullmatch(r"(attribute|tangent|color|uv)(?::(\d+))?", target_text)
    require(match is not None, f"target must be attribute, tangent, color[:N] or uv[:N], got {target_text!r}")
    target, number = match.group(1), match.group(2)
    require(number is None or target in ("color", "uv"), f"only color and uv targets take a set number: {target_text}")
    set_index = int(number or 0)
    name = pick("name", None)
    require(name is None or target == "attribute", "name applies to the attribute target only")
    if target == "attribute":
        name = name or "_OUTLINE_NORMAL"
        require(re.fullmatch(r"_[A-Za-z0-9_]+", name) is not None,
                f"a custom attribute name must start with '_' and use letters, digits and '_', got {name!r}")
        channel = name
    else:
        channel = {"tangent": "TANGENT", "color": f"COLOR_{set_index}", "uv": f"TEXCOORD_{set_index}"}[target]
    space = pick("space", DEFAULT_SPACE[target])
    require(space in SPACES, f"space must be object or tangent, got {space!r}")
    require(not (target == "tangent" and space == "tangent"), "the tangent target stores object-space normals only")
    encoding = pick("encoding", ENCODINGS[target][0])
    if target == "uv" and encoding == "float":
        encoding = "octahedral"  # uv is always octahedral; float names its plain form
    require(encoding in ENCODINGS[target],
            f"encoding for the {target} target must be one of {', '.join(ENCODINGS[target])}, got {encoding!r}")
    width = pick("width", None)
    require(width is None or target == "color", "width is stored in COLOR alpha: it needs a color target")
    if isinstance(width, str):
        try:
            width = float(width)
        except ValueError:
            require(_WIDTH_SOURCE.fullmatch(width) is not None,
                    f"width must be a number in [0, 1] or a channel such as color.r or _WIDTH, got {width!r}")
    if isinstance(width, float):
        require(0.0 <= width <= 1.0, f"width must lie in [0, 1], got {width}")
    require(not options.compensate or target == "attribute",
            f"compensate stores the width factor as the outline vector's length, which the {target} target cannot "
            f"hold (tangent: glTF requires a unit TANGENT.xyz; uv: octahedral unit vectors; color: unit rgb, and its "
            f"alpha is the width mask); use the attribute target (the threejs preset, the default)")
    require(options.scope in SCOPES, f"scope must be one of {', '.join(SCOPES)}, got {options.scope!r}")
    require(options.weighting in WEIGHTINGS, f"weighting must be one of {', '.join(WEIGHTINGS)}")
    require(np.isfinite(options.weld_tolerance) and options.weld_tolerance >= 0, "weld tolerance must be >= 0")
    default_width = preset.get("default_width")
    fill_sets = bool(pick("fill_sets", False))
    return Plan(target, channel, set_index, space, encoding, width, default_width, fill_sets)


def _retargeted(plan: Plan, set_index: int) -> Plan:
    """``plan`` with its COLOR/TEXCOORD set number changed (``next_free``)."""
    prefix = plan.channel.rsplit("_", 1)[0]
    return dataclasses.replace(plan, channel=f"{prefix}_{set_index}", set_index=set_index)


_WIDTH_SOURCE = re.compile(r"(?:color(?::(\d+))?\.([rgba]))|(?:(_[A-Za-z0-9_]+)(?:\.([xyzw]))?)")


@dataclass
class _Job:
    """One primitive: what it needs and what it gets."""

    prim: Primitive
    plan: Plan  # the options' plan, or one redirected to the next free set (``next_free``)
    ours: set[str]  # channels a previous run wrote
    view: dict[str, int]  # the attributes as they are once a previous run's work is undone (:func:`_restored`)
    normals: np.ndarray | None
    tangents: np.ndarray | None = None  # (n, 4) frame for tangent space
    tangent_frame: str | None = None  # where the frame comes from: "TANGENT", "TEXCOORD_k" or "NORMAL"
    fill: list[str] = field(default_factory=list)  # missing lower COLOR/TEXCOORD sets
    width: np.ndarray | None = None  # COLOR alpha
    previous: np.ndarray | None = None  # the target channel's values where it holds data (TANGENT's w)
    notes: list[str] = field(default_factory=list)
    computed_normals: bool = False  # the primitive had no NORMAL: the computed one is written too
    redirect: str = ""  # the note saying where next_free put the outline normals
    flat_normals: bool = False  # ... and it holds flat face normals

    @property
    def generates_tangents(self) -> bool:
        return self.tangent_frame not in (None, "TANGENT")


def apply(doc: Document, options: Options) -> dict[str, Any]:
    """Bake into every triangle primitive with POSITION; returns the report (see :func:`_report_row`)."""
    plan = plan_of(options)
    prims = [p for p in doc.primitives(triangles_only=True) if "POSITION" in p.attributes and p.vertex_count > 0]
    jobs = [_prepare(prim, plan, options) for prim in prims]  # every refusal happens before any change
    notes: list[str] = []
    for job in jobs:
        if job.plan.channel != plan.channel:  # next_free: an engine reading plan.channel will not find it
            notes.append(f"{job.prim.label}: {job.redirect}")
            doc.notes.append(notes[-1])  # where a batch run lists what each file needs the user to hear
    results = _outline_by_scope(doc, prims, [job.normals for job in jobs], options, notes)
    rows = [_store(job, options, *results[i]) for i, job in enumerate(jobs)]
    migrate_originals(doc)  # originals an older version kept by accessor only, on primitives not baked here too
    doc.record_step(NAME, dataclasses.asdict(options))
    changed = sum(row["changed"] for row in rows)
    written = sorted({row["channel"] for row in rows})
    return {
        "primitives": rows,
        "channel": written[0] if len(written) == 1 else plan.channel,  # where next_free put it, when one place
        "channels": written or [plan.channel],
        "space": plan.space,
        "encoding": plan.encoding,
        "decode": plan.decode,
        "notes": notes,
        "totals": {"primitives": len(rows), "vertices": sum(r["vertices"] for r in rows), "changed": changed},
    }


# ------------------------------------------------------------------------------------------------ undoing
def remove(doc: Document) -> dict[str, Any]:
    """Undo every bake in ``doc``: remove the channels bake-outline-normals wrote (the outline channel and its
    morph deltas, a generated NORMAL or TANGENT, added COLOR/TEXCOORD sets), put back the channels it replaced
    (the same accessors, so the same JSON and bytes as in its input, at their place among the attributes), and
    drop its record (and ``primitive.extras`` where the bake created it; see :meth:`Document.unrecord_step`).
    A NORMAL bake generated that a later edit replaced is the edit's and stays; a COLOR/TEXCOORD set bake added
    below one another step added since becomes a neutral set (white, zero) so the sets stay contiguous.
    bake-masks' width, where it took the alpha of the outline's COLOR set, stays in the set put back (or a new
    white one: :func:`toonprep.steps.bake_masks.take_back`).
    Returns ``{"primitives": n, "restored": [channel, ...]}`` (n = primitives that had a bake)."""
    from toonprep.steps import bake_masks

    count, restored = 0, []
    for prim in doc.primitives(triangles_only=False):
        if _record(prim) is not None or _kept(prim):
            count += 1
            unpack_originals(prim)
            masks = bake_masks.held_by_outline(prim, (_record(prim) or {}).get("channels", []))
            restored += _unbake(prim)[0]
            if masks is not None:
                bake_masks.take_back(prim, *masks)  # bake-masks' width in the set's alpha stays
            pack_originals(prim)
    migrate_originals(doc)
    doc.unrecord_step(NAME)
    return {"primitives": count, "restored": restored}


def _kept(prim: Primitive) -> dict[str, dict[str, Any]]:
    """The replaced originals kept in ``primitive.extras.toonprep``: entries named ``outline_normals.original...``,
    as ``{"accessor": i, "channel": name, "position": k[, "target": t]}`` (k: the key's place in the attributes or
    target dict; the record names the vertex attribute that holds accessor i:
    :func:`toonprep.steps.channel_safety.kept_originals`)."""
    return kept_originals(prim, RECORD)


_ORIGINAL = f"{RECORD}.original."
#: ``{"accessor": i}``: the NORMAL bake generated, so that a NORMAL an edit put there since is not taken for bake's.
_GENERATED_NORMAL = f"{RECORD}.generated.NORMAL"
#: In a restored view: a COLOR/TEXCOORD set that undoing the bake has to fill (a neutral set keeps the sets
#: contiguous where another step added a higher one after the bake).
_NEUTRAL = -1


def _restored(prim: Primitive) -> tuple[dict[str, int], list[dict[str, int]]]:
    """(attributes, morph targets) as they are once the previous bake is undone (the document is not changed)."""
    record = _record(prim) or {}
    ours = set(record.get("channels", []))
    attributes = {k: v for k, v in prim.attributes.items() if k not in ours}
    targets = [{k: v for k, v in t.items() if k not in ours} for t in prim.json.get("targets", [])]
    for entry in sorted(_kept(prim).values(), key=lambda e: e["position"]):
        holder = attributes if "target" not in entry else targets[entry["target"]]
        insert_key(holder, entry["position"], entry["channel"], entry["accessor"])
    for name in _gaps(attributes):
        attributes[name] = _NEUTRAL
    return attributes, targets


def _gaps(attributes: dict[str, Any]) -> list[str]:
    """COLOR_k / TEXCOORD_k missing below a set that is present."""
    missing = []
    for prefix in ("COLOR", "TEXCOORD"):
        numbers = [int(k[len(prefix) + 1:]) for k in attributes if re.fullmatch(rf"{prefix}_\d+", k)]
        missing += [f"{prefix}_{k}" for k in range(max(numbers, default=-1)) if f"{prefix}_{k}" not in attributes]
    return missing


def _unbake(prim: Primitive, prune: bool = True) -> tuple[list[str], list[str]]:
    """Undo the previous bake on ``prim`` (see :func:`remove`); returns (the channels put back, the neutral sets
    added where a set the bake wrote is gone but a higher one another step added stays). ``prune`` drops
    ``extras.toonprep`` and ``extras`` when they are left empty."""
    record = _record(prim) or {}
    kept = _kept(prim)
    for name in record.get("channels", []):
        prim.remove_attribute(name)
    restored = []
    for entry in sorted(kept.values(), key=lambda e: e["position"]):
        if "target" in entry:
            holder = prim.json["targets"][entry["target"]]
        else:
            holder = prim.attributes
            restored.append(entry["channel"])
        insert_key(holder, entry["position"], entry["channel"], entry["accessor"])
    neutral = _gaps(prim.attributes)
    for name in neutral:
        neutral_set(prim, name)
    keys = [RECORD, _GENERATED_NORMAL, *kept]
    if prune:
        release_entries(prim, keys, record.get("extras_created") is True)
    else:
        owned = prim.toonprep_extras()
        for key in keys:
            owned.pop(key, None)
    return restored, neutral


def _keep_original(prim: Primitive, view: dict[str, int], targets: list[dict[str, int]], channel: str) -> dict:
    """Entries that keep ``channel``'s accessor and its morph deltas as the restored view holds them."""
    entries: dict[str, dict[str, Any]] = {}
    if view.get(channel, _NEUTRAL) >= 0:
        entries[_ORIGINAL + channel] = {"accessor": view[channel], "channel": channel,
                                        "position": list(view).index(channel)}
    for t, target in enumerate(targets):
        if channel in target:
            entries[f"{_ORIGINAL}{channel}.target.{t}"] = {
                "accessor": target[channel], "channel": channel, "position": list(target).index(channel), "target": t}
    return entries


# ------------------------------------------------------------------------------------------------ checks
def _prepare(prim: Primitive, plan: Plan, options: Options) -> _Job:
    record = _record(prim)
    ours = set(record.get("channels", [])) if record else set()
    view, _ = _restored(prim)
    job = _Job(prim, plan, ours, view, prim.normals)
    if "NORMAL" not in view:
        job.normals, job.flat_normals = _generated_normals(prim.positions, prim.triangles)
        job.computed_normals = True
        job.notes.append(_NORMAL_NOTES[job.flat_normals])
    if job.normals is not None and not np.isfinite(job.normals).all():
        bad = ~np.isfinite(job.normals).all(axis=1)
        job.normals = np.where(bad[:, None], 0.0, job.normals).astype(np.float32)
        job.notes.append(f"{int(bad.sum())} NORMAL values are NaN or infinite: treated as zero")
    channel = plan.channel
    occupant = None if channel in ours else _occupant(prim, view, channel)
    if occupant is not None and not options.overwrite:
        free = _next_free(view, channel)
        if options.next_free and plan.target in ("color", "uv"):
            job.plan = plan = _retargeted(plan, free)
            job.redirect = f"{channel} holds {occupant}: outline normals stored in {plan.channel} instead"
            job.notes.append(job.redirect)
            channel, occupant = plan.channel, None
        else:
            raise ToonprepError(f"{prim.label}: {channel} already holds {occupant}; pass --overwrite to replace it "
                                f"(it is kept in the file and comes back when the bake is redone elsewhere), or "
                                f"choose another target")
    superseded = superseded_masks(prim, channel, plan.width is None) if plan.target == "color" else []
    if superseded and channel not in ours:
        job.notes.append(f"{channel} held bake-masks' {' and '.join(superseded)} mask: replaced by the outline "
                         f"normal and width (kept in the file, back when this bake is removed)")
        _warn_superseded(prim, channel, superseded)
    if plan.target == "tangent" and not options.overwrite and _normal_texture(prim):  # even over our own TANGENT
        raise ToonprepError(f"{prim.label}: its material has a normal texture, which needs TANGENT for the normal "
                            f"map's frame; pass --overwrite to store the outline normal there anyway")
    if plan.target in ("color", "uv"):
        prefix = channel.rsplit("_", 1)[0]
        job.fill = [f"{prefix}_{k}" for k in range(plan.set_index) if f"{prefix}_{k}" not in view]
        free = _next_free(view, channel)
        if job.fill and not plan.fill_sets:
            raise ToonprepError(f"{prim.label}: {channel} would leave {', '.join(job.fill)} empty (glTF numbers "
                                f"{prefix} sets from 0 without gaps); use --target {plan.target}:{free}, or "
                                f"--fill-sets to add them ({'white' if prefix == 'COLOR' else 'zero'})")
    if view.get(channel, _NEUTRAL) >= 0:
        job.previous = prim.doc.read_accessor(view[channel])
        require(job.previous.shape[0] == prim.vertex_count,
                f"{prim.label}: {channel} has {job.previous.shape[0]} values for {prim.vertex_count} vertices")
    if plan.space == "tangent":
        _tangent_frame(job)
    if isinstance(plan.width, str):
        job.width = _read_width(prim, plan.width)
    elif plan.target == "color" and plan.width is None:
        job.width = _default_width(job)
    return job


#: --weld-tolerance collapsing triangles that hold more than this fraction of a bake's surface area is warned about
#: (a tolerance above the size of the mesh's features: those triangles add no outline normal, and where all collapse
#: the lighting normals are used). Slivers the tolerance is meant to close hold next to no area.
COLLAPSE_WARNING_FRACTION = 0.01


def _warn_collapsed(prims: list, points: np.ndarray, triangles: np.ndarray, kept: np.ndarray,
                    tolerance: float) -> None:
    def area(tri: np.ndarray) -> float:
        p = points[tri].astype(np.float64)
        return float(np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum())

    if len(kept) == len(triangles):
        return
    total = area(triangles)
    collapsed = total - area(kept)
    if collapsed > COLLAPSE_WARNING_FRACTION * total or not len(kept):
        where = prims[0].label if len(prims) == 1 else f"{len(prims)} primitives welded together"
        warnings.warn(f"{where}: --weld-tolerance {tolerance:g} collapses {len(triangles) - len(kept)} of "
                      f"{len(triangles)} triangles (two corners within it; {collapsed / (total or 1.0):.0%} of the "
                      "area), which add no outline normal"
                      + ("; with none left, the lighting normals are used" if not len(kept) else "")
                      + ": is the tolerance larger than the mesh's smallest features?")


def _warn_superseded(prim: Primitive, channel: str, superseded: list[str]) -> None:
    """Warn that the COLOR target replaces bake-masks' ``superseded`` masks in ``channel`` (an offset in rgb, a
    width in alpha an explicit ``--width`` replaces): what is lost from the shaded result and how to keep it."""
    keep, free = [], next_color_set(prim)
    if "offset" in superseded:
        keep.append(f"to keep the offset, bake the masks into another COLOR set (bake-masks --offset-channel "
                    f"color:{free}.r --width-channel color:{free}.a); a width alone shares this set (bake-masks "
                    f"after this bake with --outline-width only)")
    if "width" in superseded:
        keep.append("to keep the width mask in alpha, leave out --width")
    warnings.warn(f"{prim.label}: the outline bake in {channel} replaces bake-masks' {' and '.join(superseded)} "
                  f"mask there (kept in the file, back when this bake is removed); {'; '.join(keep)}",
                  UserWarning, stacklevel=2)


def _next_free(view: dict[str, int], channel: str) -> int:
    prefix = channel.rsplit("_", 1)[0]
    k = 0
    while f"{prefix}_{k}" in view:
        k += 1
    return k


def _occupant(prim: Primitive, view: dict[str, int], channel: str) -> str | None:
    """What ``channel`` holds in the restored view that must not be replaced without ``overwrite``; None when it
    is free: absent, a COLOR set that is constant white (1, 1, 1[, 1]: exporters' default, the identity on the
    base colour), or a COLOR set that ``toonprep paint`` created and painted in alpha only (a width mask)."""
    if view.get(channel, _NEUTRAL) < 0:
        return None
    if channel.startswith("COLOR_"):
        values = prim.doc.read_accessor(view[channel])
        if values.size and bool(np.all(values.astype(np.float64) == 1.0)):
            return None
        mask = painted_mask(prim, channel)
        if mask is not None and mask.get("created") is True:
            painted = str(mask.get("components", ""))
            if set(painted) <= {"a"}:
                return None
            return f"masks toonprep paint painted ({', '.join(painted)})"
        if holds_only_masks(prim, channel, values):
            return None  # bake-masks' set: its width (alpha) is kept, a mask in rgb is superseded (kept in the file)
    return describe_data(prim, channel)


def _default_width(job: _Job) -> np.ndarray:
    """COLOR alpha without an explicit width: the alpha where it holds a width toonprep knows (this channel is an
    earlier bake's, or ``toonprep paint`` painted its alpha), else the preset's width, else the alpha the channel
    already has, else 1."""
    prim, plan = job.prim, job.plan
    count = prim.vertex_count
    current = prim.attribute(plan.channel) if plan.channel in job.ours else None
    painted = "a" in str((painted_mask(prim, plan.channel) or {}).get("components", ""))
    painted = painted or masks_width_in_alpha(prim, plan.channel)  # bake-masks' width: the same alpha
    for values, known in ((current, True), (job.previous, painted)):
        if known and values is not None and values.reshape(count, -1).shape[1] == 4:
            return values.reshape(count, -1)[:, 3].astype(np.float64)
    if plan.default_width is not None:
        return np.full(count, plan.default_width)
    if job.previous is not None and job.previous.reshape(count, -1).shape[1] == 4:
        return job.previous.reshape(count, -1)[:, 3].astype(np.float64)
    return np.ones(count)


def _tangent_frame(job: _Job) -> None:
    """The frame tangent-space outline normals are stored in: the file's TANGENT, else tangents generated
    MikkTSpace-style from the normal texture's TEXCOORD (TEXCOORD_0 without one), else, without a usable TEXCOORD,
    the orthonormal basis of the normal alone (:func:`toonprep.geometry.tangents.basis_tangents`)."""
    prim, view = job.prim, job.view
    if "TANGENT" in view:
        job.tangents = prim.doc.read_accessor(view["TANGENT"]).astype(np.float64)
        job.tangent_frame = "TANGENT"
        require(job.tangents.shape == (prim.vertex_count, 4), f"{prim.label}: TANGENT is not a VEC4")
        no_frame = int((np.linalg.norm(np.cross(_unit(job.normals.astype(np.float64)),
                                                _unit(job.tangents[:, :3])), axis=1) < 1e-6).sum())
        if no_frame:
            job.notes.append(f"{no_frame} vertices have a TANGENT along NORMAL (or zero): no tangent frame, "
                             f"so shaders cannot decode their outline normal (stored for a substitute frame)")
        return
    texture = _normal_texture(prim)
    uv = f"TEXCOORD_{(texture or {}).get('texCoord', 0)}"
    if view.get(uv, _NEUTRAL) >= 0 and uv != job.plan.channel:
        job.tangents = _generate_tangents(prim, job.normals, prim.doc.read_accessor(view[uv]))  # not a bake's
        job.tangent_frame = uv
        return
    job.tangents = basis_tangents(job.normals).astype(np.float64)
    job.tangent_frame = "NORMAL"
    why = f"{uv} is the target" if uv in view else f"no {uv}"
    job.notes.append(f"TANGENT generated from NORMAL alone ({why}: orthonormal basis of Duff et al. 2017)"
                     + ("; the normal texture has no UVs to follow" if texture else ""))


_NORMAL_NOTES = {
    True: "no NORMAL: wrote flat face normals (each vertex lies on faces of one direction), as glTF shades it",
    False: "no NORMAL: wrote angle-weighted vertex normals (flat shading, glTF's default, would need split "
    "vertices here)",
}


def missing_normals(positions: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, str]:
    """NORMAL for a primitive that has none, and the note saying which kind it is.

    glTF shades such a primitive flat. Flat normals are exact per vertex when every vertex belongs only to faces
    of one direction (a fully split mesh, as exporters write flat-shaded models); otherwise flat shading would need
    split vertices, and the corner-angle weighted vertex normals are used instead.
    """
    normals, flat = _generated_normals(positions, triangles)
    return normals, _NORMAL_NOTES[flat]


def _generated_normals(
    positions: np.ndarray, triangles: np.ndarray, flat: bool | None = None
) -> tuple[np.ndarray, bool]:
    """(normals, whether they are flat) as :func:`missing_normals` chooses; ``flat`` forces the kind (morph
    targets get the kind their base got)."""
    faces = face_normals(positions, triangles)
    corners = triangles.reshape(-1)
    flat_normals = np.zeros((len(positions), 3), np.float32)
    flat_normals[corners] = np.repeat(faces, 3, axis=0)
    if flat is None:
        agree = np.einsum("ij,ij->i", flat_normals[corners], np.repeat(faces, 3, axis=0)) > 1 - 1e-6
        live = np.repeat(np.abs(faces).sum(axis=1) > 0, 3)
        used = np.zeros(len(positions), bool)
        used[corners[live]] = True
        flat = bool(np.all(agree | ~live) and used.all())
    if flat:
        return flat_normals, True
    return vertex_normals(positions, triangles, "angle"), False


def _record(prim: Primitive) -> dict[str, Any] | None:
    """``extras.toonprep.outline_normals`` (what the previous bake wrote), its ``channels`` a list of names."""
    extras = prim.json.get("extras")
    owned = extras.get("toonprep") if isinstance(extras, dict) else None
    entry = owned.get(RECORD) if isinstance(owned, dict) else None
    if not isinstance(entry, dict):
        return None
    channels = entry.get("channels")
    channels = [c for c in channels if isinstance(c, str)] if isinstance(channels, list) else []
    generated = owned.get(_GENERATED_NORMAL)
    if isinstance(generated, dict) and generated.get("accessor") != prim.attributes.get("NORMAL"):
        channels = [c for c in channels if c != "NORMAL"]  # an edit replaced the NORMAL bake generated: not ours
    return {**entry, "channels": channels}


def _normal_texture(prim: Primitive) -> dict[str, Any] | None:
    material = prim.material or {}
    texture = material.get("normalTexture")
    return texture if isinstance(texture, dict) else None


def _read_width(prim: Primitive, source: str) -> np.ndarray:
    match = _WIDTH_SOURCE.fullmatch(source)
    assert match is not None  # checked by plan_of
    if match.group(2) is not None:
        name, component = f"COLOR_{match.group(1) or 0}", "rgba".index(match.group(2))
    else:
        name, component = match.group(3), "xyzw".index(match.group(4) or "x")
    values = prim.attribute(name)
    require(values is not None, f"{prim.label} has no {name} to read the width from")
    values = values.reshape(values.shape[0], -1)
    require(component < values.shape[1], f"{prim.label}: {name} has no component {source.rsplit('.', 1)[-1]}")
    width = values[:, component].astype(np.float64)
    require(bool(np.isfinite(width).all()), f"{prim.label}: {name} holds NaN or infinite values")
    return np.clip(width, 0.0, 1.0)


# ------------------------------------------------------------------------------------------------ computing
def _outline_by_scope(
    doc: Document, prims: list[Primitive], normals: list[np.ndarray], options: Options, notes: list[str]
) -> list[tuple[np.ndarray, dict[int, np.ndarray], int]]:
    """Per primitive: (outline normals (n, 3) float32 object space, {target: morphed outline normals}, groups).
    ``normals``: each primitive's lighting normals (its NORMAL, or the one bake generates), the fallback direction."""
    by_mesh: dict[int, list[int]] = {}
    for i, prim in enumerate(prims):
        by_mesh.setdefault(prim.mesh_index, []).append(i)
    if options.scope == "primitive":
        sets = [[(i, None)] for i in range(len(prims))]
    elif options.scope == "mesh":
        sets = [[(i, None) for i in members] for members in by_mesh.values()]
    else:
        world: dict[int, np.ndarray] = {}
        first_node: dict[int, int] = {}
        for instance in mesh_instances(doc):
            if instance.mesh in world:
                notes.append(f"mesh {instance.mesh} is drawn by several nodes: welded where node "
                             f"{first_node[instance.mesh]} puts it")
                continue
            world[instance.mesh], first_node[instance.mesh] = instance.world, instance.node
        scene = [(i, world[m]) for m, members in by_mesh.items() if m in world for i in members]
        alone = [m for m in by_mesh if m not in world]
        if alone:
            notes.append(f"mesh(es) {', '.join(map(str, alone))} are not in the scene: welded per mesh")
        sets = ([scene] if scene else []) + [[(i, None) for i in by_mesh[m]] for m in alone]
    results: list[Any] = [None] * len(prims)
    for members in sets:
        for i, result in _bake_set([prims[i] for i, _ in members], [normals[i] for i, _ in members],
                                   [m for _, m in members], options):
            results[members[i][0]] = result
    return results


def _bake_set(
    prims: list[Primitive], normals: list[np.ndarray], matrices: list[np.ndarray | None], options: Options
) -> list[tuple[int, tuple[np.ndarray, dict[int, np.ndarray], int]]]:
    """Weld the primitives together (in world space where a matrix is given) and compute their outline normals."""
    base = [prim.positions for prim in prims]
    triangles, start = [], 0
    for prim, matrix in zip(prims, matrices, strict=True):
        tri = prim.triangles + start if start else prim.triangles
        if matrix is not None and np.linalg.det(matrix[:3, :3]) < 0:
            tri = tri[:, [0, 2, 1]]  # a mirroring node flips the front faces (glTF 3.7.4)
        triangles.append(tri)
        start += prim.vertex_count
    all_triangles = _joined(triangles)
    fallback = None
    if any(n is not None for n in normals):
        fallback = _joined([
            _to_world_normals(n if n is not None else np.zeros((len(p), 3)), m)
            for n, p, m in zip(normals, base, matrices, strict=True)
        ])
    points = _joined([_to_world_points(p, m) for p, m in zip(base, matrices, strict=True)])
    groups, _ = weld_positions(points, options.weld_tolerance, all_triangles if options.weld_tolerance > 0 else None)
    if options.weld_tolerance > 0:  # a triangle the weld collapsed (two corners within it) adds no normal
        kept = kept_triangles(all_triangles, groups)
        _warn_collapsed(prims, points, all_triangles, kept, options.weld_tolerance)
        all_triangles = kept
    world = outline_normals(points, all_triangles, groups, options.weighting, fallback)
    offsets = np.cumsum([0] + [p.vertex_count for p in prims])
    factors: list[dict[int | None, np.ndarray]] = [{} for _ in prims]  # None: the base shape; t: morph target t

    def compensated(shape_points: np.ndarray, shape: np.ndarray, key: int | None, members) -> None:
        if options.compensate:
            turned, factor = mitre_outline(shape_points, all_triangles, groups, shape, COMPENSATE_CLAMP)
            shape[:] = turned  # the direction of the shortest push, the mitre at a corner
            for k in members:
                factors[k][key] = factor[offsets[k]:offsets[k + 1]]

    compensated(points, world, None, range(len(prims)))
    morphed: list[dict[int, np.ndarray]] = [{} for _ in prims]
    if options.morph_targets:
        for mesh in sorted({p.mesh_index for p in prims}):
            members = [k for k, p in enumerate(prims) if p.mesh_index == mesh]
            for t in range(prims[members[0]].target_count):
                deltas = {k: prims[k].target_attribute(t, "POSITION") for k in members}
                if all(d is None or not d.any() for d in deltas.values()):
                    continue
                moved = points.copy()
                for k, delta in deltas.items():
                    if delta is not None:
                        moved[offsets[k]:offsets[k + 1]] = _to_world_points(base[k] + delta, matrices[k])
                shape = outline_normals(moved, all_triangles, groups, options.weighting, fallback)
                compensated(moved, shape, t, members)
                for k in members:
                    morphed[k][t] = _to_object_normals(shape[offsets[k]:offsets[k + 1]], matrices[k])
    out = []
    for k, matrix in enumerate(matrices):
        part = slice(offsets[k], offsets[k + 1])
        count = int(np.count_nonzero(np.bincount(groups[part])))
        out.append((k, (_to_object_normals(world[part], matrix), morphed[k], count, factors[k])))
    return out


def _joined(arrays: list[np.ndarray]) -> np.ndarray:
    """``np.concatenate(arrays)`` without copying a lone array (one primitive per mesh, the common case)."""
    return arrays[0] if len(arrays) == 1 else np.concatenate(arrays)


def _to_world_points(points: np.ndarray, matrix: np.ndarray | None) -> np.ndarray:
    if matrix is None:
        return points
    return points.astype(np.float64) @ matrix[:3, :3].T + matrix[:3, 3]


def _to_world_normals(normals: np.ndarray, matrix: np.ndarray | None) -> np.ndarray:
    if matrix is None:
        return normals
    return _unit(normals.astype(np.float64) @ np.linalg.inv(matrix[:3, :3]))  # inverse transpose, on row vectors


def _to_object_normals(normals: np.ndarray, matrix: np.ndarray | None) -> np.ndarray:
    if matrix is None:
        return normals
    return _unit(normals.astype(np.float64) @ matrix[:3, :3]).astype(np.float32)


def _unit(v: np.ndarray) -> np.ndarray:
    """Rows normalised; zero rows stay zero."""
    length = np.sqrt(np.einsum("ij,ij->i", v, v))[:, None]
    return v / np.where(length > 0, length, 1.0)


# ------------------------------------------------------------------------------------------------ storing
def _store(job: _Job, options: Options, outline: np.ndarray, morphed: dict[int, np.ndarray], groups: int,
           factors: dict[int | None, np.ndarray]) -> dict[str, Any]:
    prim, plan = job.prim, job.plan
    unpack_originals(prim)  # the kept originals by accessor while the bake works (attributes again at the end)
    sequence = bake_order(prim)
    view, targets = _restored(prim)
    created = "extras" not in prim.json or (_record(prim) or {}).get("extras_created") is True
    entries: dict[str, dict[str, Any]] = {RECORD: {}}
    entries.update(_keep_original(prim, view, targets, plan.channel))  # the channel this bake replaces
    owned = prim.toonprep_extras()
    place = list(owned).index(RECORD) if RECORD in owned else len(owned)
    restored, neutral = _unbake(prim, prune=False)
    for name in restored:
        if name != plan.channel:
            job.notes.append(f"{name} put back as it was before the previous bake replaced it")
    written = [plan.channel]
    for name in neutral:
        if name != plan.channel:
            written.insert(-1, name)
            job.notes.append(f"{name} kept as a neutral set: a higher set was added after the previous bake")
    normal_deltas = 0
    if job.computed_normals:
        prim.set_attribute("NORMAL", job.normals)
        written.insert(0, "NORMAL")
        entries[_GENERATED_NORMAL] = {"accessor": prim.attributes["NORMAL"]}
        normal_deltas = _write_normal_deltas(job)
    if job.generates_tangents:
        prim.set_attribute("TANGENT", job.tangents.astype(np.float32))
        written.insert(0, "TANGENT")
        if job.tangent_frame != "NORMAL":
            job.notes.append(f"TANGENT generated from NORMAL and {job.tangent_frame} (MikkTSpace-style)")
    for name in job.fill:
        count = prim.vertex_count
        if name.startswith("COLOR_"):
            prim.set_attribute(name, np.full((count, 4), 255, np.uint8), normalized=True)
        else:
            prim.set_attribute(name, np.zeros((count, 2), np.float32))
        written.insert(-1, name)
        kind = "white" if name.startswith("COLOR_") else "zero"
        job.notes.append(f"{name} added ({kind}): glTF needs contiguous {name.split('_')[0]} sets")
    code = _encode(plan, job, outline, job.normals, job.tangents, factors.get(None))[0]
    for target in prim.json.get("targets", []):
        target.pop(plan.channel, None)  # a replaced channel's deltas are kept in the record
    _set(prim, plan, code)  # in the replaced channel's place among the attributes, else last
    stored = _decoded(plan, code)
    deltas = 0
    for t, shape in sorted(morphed.items()):
        normals_t, tangents_t = _morphed_frame(prim, t, job)
        delta = _encode(plan, job, shape, normals_t, tangents_t, factors.get(t, factors.get(None)))[1] - stored
        if plan.target == "color":
            delta[:, 3] = 0.0  # the width does not morph
        if np.abs(delta).max() > 0:
            prim.set_target_attribute(t, plan.channel, delta.astype(np.float32))
            deltas += 1
    if any(key.startswith(_ORIGINAL) for key in entries):
        job.notes.append(f"{plan.channel}'s previous data is kept in the file (restored when the bake is redone "
                         f"elsewhere or removed)")
    entries[RECORD] = {"channels": written, "space": plan.space, "encoding": plan.encoding, "scope": options.scope}
    if created:
        entries[RECORD]["extras_created"] = True  # the primitive had no extras: remove() drops them again
    items = [(k, v) for k, v in owned.items() if k not in entries]
    owned.clear()
    owned.update(items[:place] + list(entries.items()) + items[place:])
    stamp_order(prim, sequence, RECORD)
    pack_originals(prim)
    return _report_row(job, outline, groups, deltas, normal_deltas)


def _write_normal_deltas(job: _Job) -> int:
    """NORMAL deltas for the NORMAL bake generated, one per morph target that moves positions: the generated
    normals of the morphed shape (of the base's kind, flat or smooth) minus the base's. Returns how many."""
    prim, written = job.prim, 0
    positions, triangles = prim.positions, prim.triangles
    for t in range(prim.target_count):
        moved = prim.target_attribute(t, "POSITION")
        if moved is None or not moved.any():
            continue
        shape, _ = _generated_normals(positions + moved, triangles, job.flat_normals)
        delta = shape.astype(np.float32) - job.normals.astype(np.float32)
        if np.abs(delta).max() > 0:
            prim.set_target_attribute(t, "NORMAL", delta)
            written += 1
    return written


def _generate_tangents(prim: Primitive, normals: np.ndarray, uv: np.ndarray) -> np.ndarray:
    uv = uv.reshape(prim.vertex_count, -1)[:, :2].astype(np.float64)
    flipped = np.stack([uv[:, 0], 1.0 - uv[:, 1]], axis=1)  # glTF v points down; the normal map's +Y is up
    return generate_tangents(prim.positions, normals, flipped, prim.triangles).astype(np.float64)


def _morphed_frame(prim: Primitive, t: int, job: _Job) -> tuple[np.ndarray | None, np.ndarray | None]:
    """NORMAL and TANGENT of morph target ``t`` at weight 1 (the base frame where the target has no delta)."""
    normals, tangents = job.normals, job.tangents
    d_normal = prim.target_attribute(t, "NORMAL")
    if normals is not None and d_normal is not None:
        normals = normals + d_normal
    d_tangent = None if job.generates_tangents else prim.target_attribute(t, "TANGENT")
    if tangents is not None and d_tangent is not None:
        tangents = tangents.copy()
        tangents[:, :3] += d_tangent
    return normals, tangents


def _encode(
    plan: Plan, job: _Job, n: np.ndarray, normals: np.ndarray | None, tangents: np.ndarray | None,
    factor: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(what the accessor stores, the exact value it stands for, as the accessor decodes) for normals ``n``;
    ``factor`` (n,): the compensation of each vertex (the vector's length; attribute and tangent targets)."""
    local = to_tangent_space(n, normals, tangents).astype(np.float64) if plan.space == "tangent" else n
    count = n.shape[0]
    if factor is not None and plan.target in ("attribute", "tangent"):
        local = np.asarray(local, np.float64) * factor[:, None]
    if plan.target == "attribute":
        return local, local
    if plan.target == "tangent":
        before = job.previous
        w = before[:, 3:4] if before is not None and before.ndim == 2 and before.shape[1] == 4 else np.ones((count, 1))
        value = np.concatenate([local, np.where(w < 0, -1.0, 1.0)], axis=1)
        return value, value[:, :3]
    if plan.target == "color":
        alpha = job.width if job.width is not None else np.full(count, float(plan.width))
        rgba = np.concatenate([encode_unit_to_color(np.clip(local, -1.0, 1.0)), alpha[:, None]], axis=1)
        if plan.encoding == "float":
            return rgba, rgba
        bits = 8 if plan.encoding == "unorm8" else 16
        return quantize_unorm(rgba, bits), rgba
    if plan.encoding == "octahedral":
        coordinates = octahedral_encode(local)
        return coordinates, coordinates
    codes = octahedral_encode_unorm(local, 16)
    return codes, octahedral_encode(local) * 0.5 + 0.5


def _decoded(plan: Plan, code: np.ndarray) -> np.ndarray:
    """What the accessor holding ``code`` decodes to (the morph deltas are taken against it)."""
    if code.dtype.kind == "u":
        return code / float(np.iinfo(code.dtype).max)
    return code[:, :3] if plan.target == "tangent" else code


def _set(prim: Primitive, plan: Plan, code: np.ndarray) -> None:
    if code.dtype == np.uint8:
        prim.set_attribute(plan.channel, code, component_type=UNSIGNED_BYTE, normalized=True)
    elif code.dtype == np.uint16:
        prim.set_attribute(plan.channel, code, component_type=UNSIGNED_SHORT, normalized=True)
    else:
        prim.set_attribute(plan.channel, code.astype(np.float32, copy=False))


def _report_row(job: _Job, outline: np.ndarray, groups: int, deltas: int, normal_deltas: int) -> dict[str, Any]:
    """vertices, weld groups, vertices whose outline normal differs from the lighting normal by more than 0.01
    degrees, the largest such angle, the channel written, morph-target deltas written (of the channel, and of a
    generated NORMAL), the tangent frame (None in object space; "TANGENT": the file's; "TEXCOORD_k": generated
    MikkTSpace-style; "NORMAL": generated from the normal alone), notes."""
    prim, plan = job.prim, job.plan
    changed, largest = _changed_and_largest(job.normals, outline)
    return {
        "mesh": prim.mesh_index,
        "primitive": prim.index,
        "label": prim.label,
        "vertices": prim.vertex_count,
        "weld_groups": groups,
        "changed": changed,
        "max_angle_deg": round(largest, 4),
        "channel": plan.channel,
        "morph_target_deltas": deltas,
        "normal_morph_deltas": normal_deltas,
        "tangent_frame": job.tangent_frame,
        "notes": job.notes,
    }


def _changed_and_largest(a: np.ndarray, unit: np.ndarray, block: int = 65536) -> tuple[int, float]:
    """How many rows of ``a`` point more than ``_CHANGED_DEGREES`` away from the unit rows ``unit``, and the largest
    angle (0 without rows). Taken ``block`` rows at a time, so that the temporaries stay in the cache: each row's
    angle is computed on its own, so the figures are those of one pass over all rows."""
    changed, largest = 0, []
    for start in range(0, a.shape[0], block):
        angle = _angle_degrees(a[start : start + block], unit[start : start + block])
        changed += int(np.count_nonzero(angle > _CHANGED_DEGREES))
        largest.append(angle.max())
    return changed, float(np.max(largest)) if largest else 0.0


def _angle_degrees(a: np.ndarray, unit: np.ndarray) -> np.ndarray:
    """Angles between the directions of rows of ``a`` and of unit rows ``unit`` (a zero row of ``a`` gives 60).

    From the chord between the unit vectors, ``2 asin(|a - b| / 2)``, which stays accurate for small angles."""
    d = _unit(np.asarray(a, dtype=np.float32)) - unit
    chord = np.sqrt(np.einsum("ij,ij->i", d, d))
    return np.degrees(2.0 * np.arcsin(np.minimum(chord * 0.5, 1.0)))
