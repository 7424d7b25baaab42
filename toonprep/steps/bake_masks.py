"""Bake the Guilty-Gear vertex-colour masks: a shadow-threshold offset and an outline-width scale, in COLOR_N.

Arc System Works' Guilty Gear Xrd (GDC 2015) steers its toon look with per-vertex colours artists paint: R biases
the light/shadow threshold (areas that fall into shadow sooner), A scales the outline width (thin at tips and inner
corners). This step computes a first version to paint over (``toonprep paint``):

* ``shadow_offset="ao"``: per-vertex ambient occlusion ``o`` in [0, 1] (:func:`toonprep.geometry.occlusion.
  ambient_occlusion`: ``rays`` cosine-weighted rays within ``max_distance``), stored as
  ``offset = 0.5 - 0.5 * offset_strength * o``: 0.5 is neutral, lower falls into shadow sooner. A shader reads
  it as ``N.L + (2 * offset - 1)`` (toon.frag, toonprep-three.js), so a fully occluded vertex with strength 1 is in
  shadow whatever the light.
* ``outline_width``: ``curvature`` (the largest principal curvature magnitude ``|k|`` from libigl,
  :mod:`toonprep.geometry.curvature`; ``t = |k| / q95``, thin where it bends most), ``thickness`` (median inward
  ray distance, :func:`toonprep.geometry.occlusion.thickness`; ``t = d / q95``, thin where the shape is thin) or
  ``ao`` (``t = o``, thin in occluded corners); ``q95`` is the mesh's 95th percentile, so the mapping does not
  depend on the model's units. ``width = hi - (hi - lo) * t`` for curvature and ao, ``lo + (hi - lo) * t`` for
  thickness, with ``t`` clamped to [0, 1] and ``(lo, hi) = width_range``.

Everything is computed per glTF mesh (all its triangle primitives together, object space, base pose), on the mesh
welded by position (:func:`toonprep.geometry.weld.weld_positions`), so every copy of a split vertex gets one value
(the mean over its copies that are a corner of a non-degenerate triangle: a copy only on a zero-area sliver has no
normal of its own; a position with none is open, AO 0, and has no thickness).

Where (``offset_channel`` / ``width_channel``, ``color[:N].c``, both in one COLOR set; the ``guilty-gear`` preset
and the default: ``color:0.r`` and ``color:0.a``): only those components are written, the others keep what the set
holds (white for a new set). A new set is unorm8 (``encoding``); an existing one keeps its encoding (a VEC3 becomes
VEC4 with alpha 1).

Safety (the rules of bake-outline-normals): a component holds data unless the set is absent or constant white, an
earlier bake-masks wrote it, or ``toonprep paint`` created the set and did not paint it; writing a component that
holds data (vertex colours, a mask paint painted, bake-outline-normals' outline normal) needs ``overwrite``; the
alpha of bake-outline-normals' COLOR target is a width, which the width mask may take
(:mod:`toonprep.steps.channel_safety`: the two bakes share a set's alpha, in either order). The set as it
was before the first bake is kept as the vertex attribute ``_TOONPREP_MASKS_ORIGINAL_COLOR_N``, which
``primitive.extras.toonprep["masks.original.COLOR_N"]`` names (the same accessor, no copy;
:mod:`toonprep.steps.channel_safety`), and put back by :func:`remove` or when a later bake writes another set (under
a later outline bake, :func:`remove` puts the alpha back and hands the outline bake the set as it was, so it gives
back the input when removed too; :func:`take_back` keeps the width when the outline bake is removed first). A
re-bake into a set a later outline bake took writes the masks into the set that bake keeps to put back
(``outline_normals.original.COLOR_N``, :func:`toonprep.steps.channel_safety.masks_under_outline`) and the width
into the live alpha, so moving or removing the outline bake brings back the latest masks
(:func:`_store_under_outline`). What the bake wrote is recorded in ``primitive.extras.toonprep.masks`` =
``{"channel": "COLOR_0", "components": "ra", "offset": "r", "width": "a", "accessor": k, "order": 0}`` (order:
:func:`toonprep.steps.channel_safety.bake_order`; k: the set's values as baked: the set's own accessor, or a copy
where vertices painted since keep their paint); a mask an earlier bake wrote and this one does not stays recorded.
The previewer reads it.
Layering: on a re-bake, a vertex whose component no longer holds the baked value (someone painted it since) keeps
its paint unless ``overwrite``; the others get the new bake. So a re-bake with the same options gives the same file
byte for byte, and paint over a bake survives re-baking.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from toonprep.errors import ToonprepError, require
from toonprep.geometry.encodings import quantize_unorm
from toonprep.geometry.normals import face_normals, vertex_normals
from toonprep.geometry.weld import weld_positions
from toonprep.gltf import Document, Primitive
from toonprep.gltf.accessors import TARGET_ARRAY_BUFFER
from toonprep.steps.channel_safety import (
    MASKS_RECORD,
    bake_order,
    describe_data,
    insert_key,
    kept_originals,
    masks_original_to_outline,
    masks_record,
    masks_under_outline,
    migrate_originals,
    neutral_set,
    next_color_set,
    outline_channels,
    pack_originals,
    painted_mask,
    release_entries,
    stamp_order,
    unpack_originals,
)

NAME = "bake-masks"
RECORD = MASKS_RECORD
_ORIGINAL = f"{RECORD}.original."
SHADOW_OFFSETS = ("ao",)
OUTLINE_WIDTHS = ("curvature", "thickness", "ao")
ENCODINGS = ("unorm8", "unorm16", "float")
PRESETS: dict[str, dict[str, Any]] = {
    "guilty-gear": {"offset_channel": "color:0.r", "width_channel": "color:0.a"},
}
#: How a shader reads the masks (the previewer's toon.frag / outline_hull.vert and toonprep-three.js do this).
DECODE = {
    "offset": "N.L' = N.L + (2 * offset - 1) (0.5 neutral; then bands or ramp as usual)",
    "width": "hull width = outline width * width",
}
_CHANNEL = re.compile(r"color(?::(\d+))?\.([rgba])")
UNSIGNED_BYTE, UNSIGNED_SHORT, FLOAT = 5121, 5123, 5126


@dataclass
class Options:
    """What to bake and where.

    ``shadow_offset``: ``ao`` or None. ``outline_width``: ``curvature``, ``thickness``, ``ao`` or None (at least
    one of the two). ``preset``: ``guilty-gear`` (R offset, A width of COLOR_0; also the default). ``offset_channel``
    / ``width_channel``: ``color[:N].c`` (c in rgba; one COLOR set for both). ``rays``: rays per vertex (64).
    ``max_distance``: occlusion range in model units (None: a quarter of the mesh's bounding diagonal).
    ``offset_strength``: in [0, 1], how far full occlusion moves the offset from 0.5 (1: to 0). ``width_range``:
    (lo, hi) in [0, 1] the width mask spans (0.2, 1). ``curvature_radius``: rings libigl fits the quadric over (5).
    ``thickness_cone``: half-angle in degrees of the inward rays (30). ``seed``: of the ray rotations (0).
    ``encoding``: of a new COLOR set (unorm8). ``overwrite``: write components that hold data, and re-bake
    vertices painted since (default False).
    """

    shadow_offset: str | None = None
    outline_width: str | None = None
    preset: str | None = None
    offset_channel: str | None = None
    width_channel: str | None = None
    rays: int = 64
    max_distance: float | None = None
    offset_strength: float = 1.0
    width_range: tuple[float, float] = (0.2, 1.0)
    curvature_radius: int = 5
    thickness_cone: float = 30.0
    seed: int = 0
    encoding: str = "unorm8"
    overwrite: bool = False


@dataclass(frozen=True)
class Plan:
    channel: str  # COLOR_N
    set_index: int
    components: dict[str, int]  # "offset"/"width" -> component index


def plan_of(options: Options) -> Plan:
    """Resolve and check ``options`` (a :class:`ToonprepError` names the bad one)."""
    require(options.shadow_offset is not None or options.outline_width is not None,
            "nothing to bake: give a shadow offset (ao) and/or an outline width (curvature, thickness, ao)")
    require(options.shadow_offset in (None, *SHADOW_OFFSETS),
            f"shadow offset must be one of {', '.join(SHADOW_OFFSETS)}, got {options.shadow_offset!r}")
    require(options.outline_width in (None, *OUTLINE_WIDTHS),
            f"outline width must be one of {', '.join(OUTLINE_WIDTHS)}, got {options.outline_width!r}")
    preset = PRESETS["guilty-gear"]
    if options.preset is not None:
        require(options.preset in PRESETS, f"unknown preset {options.preset!r}; presets: {', '.join(PRESETS)}")
        preset = PRESETS[options.preset]
    wanted = {"offset": options.shadow_offset, "width": options.outline_width}
    sets, components = set(), {}
    for mask, text in (("offset", options.offset_channel or preset["offset_channel"]),
                       ("width", options.width_channel or preset["width_channel"])):
        match = _CHANNEL.fullmatch(str(text))
        require(match is not None, f"{mask} channel must be color[:N].r|g|b|a, got {text!r}")
        if wanted[mask] is not None:
            sets.add(int(match.group(1) or 0))
            components[mask] = "rgba".index(match.group(2))
    require(len(sets) == 1, "the offset and width masks go in one COLOR set")
    require(len(set(components.values())) == len(components), "the offset and width masks need different components")
    require(int(options.rays) >= 1, f"rays must be >= 1, got {options.rays}")
    require(options.max_distance is None or (math.isfinite(options.max_distance) and options.max_distance > 0),
            f"max distance must be > 0, got {options.max_distance}")
    require(0.0 <= options.offset_strength <= 1.0, f"offset strength must lie in [0, 1], got {options.offset_strength}")
    lo, hi = (float(v) for v in options.width_range)
    require(0.0 <= lo <= hi <= 1.0, f"width range must be lo:hi with 0 <= lo <= hi <= 1, got {lo}:{hi}")
    require(int(options.curvature_radius) >= 1, "curvature radius must be >= 1 ring")
    require(0.0 <= options.thickness_cone < 90.0, "thickness cone must lie in [0, 90) degrees")
    require(options.encoding in ENCODINGS, f"encoding must be one of {', '.join(ENCODINGS)}")
    number = sets.pop()
    return Plan(f"COLOR_{number}", number, components)


# ------------------------------------------------------------------------------------------------ computing
def compute_masks(positions: np.ndarray, triangles: np.ndarray, normals: np.ndarray, options: Options
                  ) -> dict[str, np.ndarray]:
    """The mask values (float64 in [0, 1]) of one mesh: ``{"offset": (n,), "width": (n,)}`` for those asked for.
    ``normals``: lighting normals (the hemisphere of the occlusion rays, the inward direction of thickness)."""
    from toonprep.geometry.occlusion import ambient_occlusion, thickness

    points = np.asarray(positions, np.float64)
    groups, _ = weld_positions(points, 0.0)
    diagonal = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0))) if len(points) else 1.0
    reach = options.max_distance if options.max_distance is not None else 0.25 * (diagonal or 1.0)
    unit = np.asarray(normals, np.float64)
    faced = _on_a_face(points, triangles)
    occlusion: np.ndarray | None = None

    def ao() -> np.ndarray:
        nonlocal occlusion
        if occlusion is None:
            occlusion = _per_group(ambient_occlusion(points, triangles, unit, options.rays, reach, options.seed),
                                   groups, faced, 0.0)
        return occlusion

    out: dict[str, np.ndarray] = {}
    if options.shadow_offset == "ao":
        out["offset"] = 0.5 - 0.5 * options.offset_strength * ao()
    lo, hi = (float(v) for v in options.width_range)
    if options.outline_width == "ao":
        out["width"] = hi - (hi - lo) * ao()
    elif options.outline_width == "curvature":
        from toonprep.geometry.curvature import principal_curvatures

        k_max, k_min = principal_curvatures(points, triangles, groups, options.curvature_radius)
        bend = np.maximum(np.abs(k_max), np.abs(k_min))
        out["width"] = hi - (hi - lo) * _normalised(bend)
    elif options.outline_width == "thickness":
        depth = _per_group(thickness(points, triangles, unit, options.rays, options.thickness_cone, options.seed),
                           groups, faced, math.inf)
        out["width"] = lo + (hi - lo) * np.where(np.isfinite(depth), _normalised(depth), 1.0)
    return out


def _per_group(values: np.ndarray, groups: np.ndarray, faced: np.ndarray, empty: float) -> np.ndarray:
    """The mean of the finite values over the ``faced`` copies of each position, for every copy (split vertices get
    one value; a copy on no real face has no normal of its own to cast from and is left out); ``empty`` where a
    position has none."""
    g = int(groups.max()) + 1 if len(groups) else 0
    finite = np.isfinite(values) & faced
    total = np.bincount(groups, np.where(finite, values, 0.0), g)
    count = np.bincount(groups, finite.astype(np.float64), g)
    mean = np.divide(total, count, out=np.full(g, float(empty)), where=count > 0)
    return mean[groups]


def _on_a_face(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(n,) bool: vertices that are a corner of a non-degenerate triangle."""
    tri = np.asarray(triangles, np.int64).reshape(-1, 3)
    live = (face_normals(points, tri) != 0.0).any(axis=1)
    return np.bincount(tri[live].reshape(-1), minlength=len(points)) > 0


def _normalised(values: np.ndarray) -> np.ndarray:
    """``values / q95`` clamped to [0, 1] (q95: the 95th percentile of the finite values; 0 where it is 0)."""
    finite = values[np.isfinite(values)]
    scale = float(np.percentile(finite, 95)) if finite.size else 0.0
    if scale <= 0.0:
        return np.zeros_like(values)
    return np.clip(np.where(np.isfinite(values), values, scale) / scale, 0.0, 1.0)


# ------------------------------------------------------------------------------------------------ applying
def apply(doc: Document, options: Options) -> dict[str, Any]:
    """Bake into every triangle primitive with POSITION; returns the report (one row per primitive)."""
    plan = plan_of(options)
    prims = [p for p in doc.primitives(triangles_only=True) if "POSITION" in p.attributes and p.vertex_count > 0]
    for prim in prims:  # every refusal before any change
        _check(prim, plan, options)
    by_mesh: dict[int, list[Primitive]] = {}
    for prim in prims:
        by_mesh.setdefault(prim.mesh_index, []).append(prim)
    rows = []
    for members in by_mesh.values():
        positions = [p.positions.astype(np.float64) for p in members]
        normals = [_normals(p) for p in members]
        offsets = np.cumsum([0] + [len(p) for p in positions])
        triangles = np.concatenate([p.triangles.astype(np.int64) + offsets[k] for k, p in enumerate(members)])
        masks = compute_masks(np.concatenate(positions), triangles, np.concatenate(normals), options)
        for k, prim in enumerate(members):
            part = {name: values[offsets[k]:offsets[k + 1]] for name, values in masks.items()}
            rows.append(_store(prim, plan, options, part))
    migrate_originals(doc)  # originals an older version kept by accessor only, on primitives not baked here too
    doc.record_step(NAME, dataclasses.asdict(options))
    return {
        "primitives": rows,
        "channel": plan.channel,
        "components": {mask: "rgba"[c] for mask, c in plan.components.items()},
        "decode": {mask: DECODE[mask] for mask in plan.components},
        "totals": {"primitives": len(rows), "vertices": sum(r["vertices"] for r in rows),
                   "kept_painted": sum(r["kept_painted"] for r in rows)},
    }


def _normals(prim: Primitive) -> np.ndarray:
    normals = prim.normals
    if normals is None or not np.isfinite(normals).all():
        return vertex_normals(prim.positions, prim.triangles, "angle").astype(np.float64)
    return normals.astype(np.float64)


def _original(prim: Primitive, channel: str) -> dict[str, Any] | None:
    """The set as it was before the first bake (``extras.toonprep["masks.original.COLOR_N"]``, kept as the vertex
    attribute ``_TOONPREP_MASKS_ORIGINAL_COLOR_N``: :func:`toonprep.steps.channel_safety.kept_originals`), where
    whole: ``{"accessor": i, "channel": "COLOR_N", "position": k}``."""
    return kept_originals(prim, RECORD).get(_ORIGINAL + channel)


def _occupied(prim: Primitive, channel: str, component: int, mask_name: str) -> str | None:
    """What component ``component`` of ``channel`` holds that needs ``overwrite`` to take mask ``mask_name``
    (``offset``/``width``); None when it is free."""
    name = "rgba"[component]
    record = masks_record(prim)
    ours = record is not None and record["channel"] == channel
    outline = channel in prim.attributes and channel in outline_channels(prim)
    if outline and not (mask_name == "width" and name == "a"):  # bake-outline-normals' set shares only its width
        return (f"bake-outline-normals' outline {'width' if name == 'a' else 'normal (rgb)'}; the set's alpha can "
                f"take the width mask alone")
    if ours and name in record["components"]:
        return None  # an earlier bake-masks wrote it (paint over it is layered, see _store)
    mask = painted_mask(prim, channel)
    if mask is not None and name in str(mask.get("components", "")):
        return f"a mask toonprep paint painted ({channel}.{name})"
    if outline:
        return None  # the outline width bake-outline-normals wrote in alpha: the width mask takes its place
    if ours:
        original = _original(prim, channel)
        if original is None:
            return None  # the bake created the set: its other components are white
        values = prim.doc.read_accessor(original["accessor"])
    else:
        if channel not in prim.attributes:
            return None
        if mask is not None and mask.get("created") is True:
            return None  # paint made the set and did not paint this component
        values = prim.attribute(channel)
    values = _rgba(values, prim.vertex_count) if values.reshape(prim.vertex_count, -1).shape[1] == 4 else values
    if component >= values.reshape(prim.vertex_count, -1).shape[1]:
        return None  # a VEC3 colour has no alpha to lose
    if bool(np.all(values.reshape(prim.vertex_count, -1)[:, component].astype(np.float64) == 1.0)):
        return None  # white, as exporters write a colour set nobody painted: the identity on the base colour
    return describe_data(prim, channel)


def _check(prim: Primitive, plan: Plan, options: Options) -> None:
    channel = plan.channel
    if channel not in prim.attributes:
        below, record = f"COLOR_{plan.set_index - 1}", masks_record(prim)
        leaves = record is not None and record["channel"] == below and _goes_with_the_bake(prim, record)
        require(plan.set_index == 0 or (below in prim.attributes and not leaves),
                f"{prim.label} has no COLOR_{plan.set_index - 1}" + (" once the bake moves off it (it made it)"
                                                                     if leaves else "")
                + f": glTF numbers colour sets from 0 without gaps, so use COLOR_"
                f"{plan.set_index - 1 if leaves else next_color_set(prim)} (--preset or --offset-channel/"
                f"--width-channel color:N.c)")
    else:
        accessor = prim.doc.json["accessors"][prim.attributes[channel]]
        require(accessor.get("componentType") == FLOAT or bool(accessor.get("normalized")),
                f"{prim.label}: {channel} is neither float nor normalized")
    if options.overwrite:
        return
    for mask, component in plan.components.items():
        held = _occupied(prim, channel, component, mask)
        if held is not None:
            raise ToonprepError(f"{prim.label}: {channel}.{'rgba'[component]} ({mask} mask) already holds {held}; "
                                f"pass --overwrite to replace it (the set is kept in the file and comes back with "
                                f"remove), or choose another channel")


def held_by_outline(prim: Primitive, channels: list[str]) -> tuple[str, np.ndarray] | None:
    """(bake-masks' set, its values) where the set is one of ``channels`` bake-outline-normals wrote (the masks'
    width then lives in the outline's alpha): what :func:`take_back` puts back once the outline bake is removed."""
    record = masks_record(prim)
    if record is None or record["channel"] not in channels or record["channel"] not in prim.attributes:
        return None
    return record["channel"], _rgba(prim.attribute(record["channel"]), prim.vertex_count)


def take_back(prim: Primitive, channel: str, values: np.ndarray) -> None:
    """bake-outline-normals was removed from ``channel``, whose ``values`` (:func:`held_by_outline`) held
    bake-masks' components: the ones that still hold what bake-masks wrote go into the set as the removal left
    it (the set before the outline bake, or a new white set), which becomes the set bake-masks keeps as the one
    before it, so removing bake-masks later gives back the file as it was before both. Nothing is written where
    the set the removal put back already holds them (bake-masks came first: its own set is back)."""
    record, n = masks_record(prim), prim.vertex_count
    baked = _rgba(prim.doc.read_accessor(record["accessor"]), n)
    carried = ["rgba".index(c) for c in record["components"]
               if np.array_equal(values[:, "rgba".index(c)], baked[:, "rgba".index(c)])]
    had = channel in prim.attributes
    base = _rgba(prim.attribute(channel), n) if had else np.ones((n, 4))
    if not carried or np.array_equal(base[:, carried], values[:, carried]):
        return
    owned = prim.toonprep_extras()
    if had:
        owned[_ORIGINAL + channel] = {"accessor": prim.attributes[channel], "channel": channel,
                                      "position": list(prim.attributes).index(channel)}
    else:
        owned.pop(_ORIGINAL + channel, None)
    out = base.copy()
    out[:, carried] = values[:, carried]
    record["accessor"] = _write(prim, channel, out, _encoding(prim, channel, Options()))


def _goes_with_the_bake(prim: Primitive, record: dict[str, Any]) -> bool:
    """Whether undoing the bake ``record`` describes removes its set (:func:`_unbake`): the bake made it, no
    outline bake took it since, and no vertex was painted there since."""
    channel, n = record["channel"], prim.vertex_count
    if channel not in prim.attributes or channel in outline_channels(prim) or _original(prim, channel) is not None:
        return False
    return bool(np.array_equal(_rgba(prim.attribute(channel), n), _rgba(prim.doc.read_accessor(record["accessor"]), n)))


def _store(prim: Primitive, plan: Plan, options: Options, masks: dict[str, np.ndarray]) -> dict[str, Any]:
    """Write the masks into the primitive (see the module docstring); returns its report row."""
    unpack_originals(prim)  # the kept originals by accessor while the bake works (attributes again at the end)
    record = masks_record(prim)
    if record is not None and (record["channel"] != plan.channel or plan.channel not in prim.attributes):
        _unbake(prim)  # the bake moves to another set (the old one goes back as it was), or its set is gone
        record = None  # (an outline bake that held it was removed): a fresh bake, nothing painted to keep
    sequence = bake_order(prim)
    created = "extras" not in prim.json or (record or {}).get("extras_created") is True
    channel, n = plan.channel, prim.vertex_count
    had = channel in prim.attributes
    under = masks_under_outline(prim, channel)  # bake-outline-normals took the set since and keeps it to put back
    live = _rgba(prim.attribute(channel), n) if had else np.ones((n, 4))
    current = _rgba(prim.doc.read_accessor(under["accessor"]), n) if under is not None else live
    baked_before = _rgba(prim.doc.read_accessor(record["accessor"]), n) if record is not None else None
    owned = prim.toonprep_extras()
    if had and record is None and _original(prim, channel) is None:
        owned[_ORIGINAL + channel] = {"accessor": prim.attributes[channel], "channel": channel,
                                      "position": list(prim.attributes).index(channel)}
    values, pure, kept = current.copy(), current.copy(), 0
    layout = {mask: "rgba"[c] for mask, c in plan.components.items()}
    for mask in ("offset", "width"):  # a mask an earlier bake wrote and this one does not: still the bake's
        earlier = (record or {}).get(mask)
        if mask not in layout and earlier in tuple("rgba") and earlier not in layout.values():
            layout[mask] = earlier
            pure[:, "rgba".index(earlier)] = baked_before[:, "rgba".index(earlier)]
    for mask, component in plan.components.items():
        new = masks[mask]
        pure[:, component] = new
        if baked_before is not None and not options.overwrite and "rgba"[component] in record["components"]:
            painted = current[:, component] != baked_before[:, component]
            kept += int(painted.sum())
            values[:, component] = np.where(painted, current[:, component], new)
        else:
            values[:, component] = new
    if under is not None:  # the masks go into the set the outline bake keeps; its width (alpha) into the live set
        stored, baked, kept = _store_under_outline(prim, channel, under, record, values, pure, live, current,
                                                   plan, options, kept)
    else:
        encoding = _encoding(prim, channel, options)
        same = had and prim.attribute(channel).reshape(n, -1).shape[1] == 4 and \
            _same(values, current, encoding)
        stored = prim.attributes[channel] if same else _write(prim, channel, values, encoding)  # unchanged: kept
        baked = stored if np.array_equal(_decode(values, encoding), _decode(pure, encoding)) else \
            prim.doc.add_accessor(_encode(pure, encoding), **_accessor_encoding(encoding))
    owned[RECORD] = {"channel": channel, "components": "".join(c for c in "rgba" if c in layout.values()),
                     **{mask: layout[mask] for mask in ("offset", "width") if mask in layout}, "accessor": baked}
    if created:
        owned[RECORD]["extras_created"] = True
    stamp_order(prim, sequence, RECORD)
    pack_originals(prim)
    row = {"mesh": prim.mesh_index, "primitive": prim.index, "label": prim.label, "vertices": n,
           "channel": channel, "kept_painted": kept}
    for mask, component in plan.components.items():
        column = masks[mask]
        row[mask] = {"component": "rgba"[component], "min": round(float(column.min()), 4),
                     "mean": round(float(column.mean()), 4), "max": round(float(column.max()), 4)}
    return row


def _store_under_outline(prim: Primitive, channel: str, under: dict[str, Any], record: dict[str, Any],
                         values: np.ndarray, pure: np.ndarray, live: np.ndarray, kept_set: np.ndarray,
                         plan: Plan, options: Options, kept: int) -> tuple[int, int, int]:
    """A re-bake into COLOR set ``channel`` that bake-outline-normals took after the first bake (``under``: its
    ``outline_normals.original.CHANNEL`` entry, the masked set it puts back when removed or moved): that kept set
    (``kept_set``, its values) gets the new masks (``values``, with paint layered as in :func:`_store`), in a new
    accessor the entry then names, so switching the outline's target or removing it brings back these masks, not
    the earlier ones. The live set gets what it shares with them: the width in alpha, where the alpha still holds
    the kept set's (not painted or set by the outline's ``--width`` since; everywhere with ``overwrite``), and a
    component written with ``overwrite`` into the outline normal. Unchanged values keep their accessors (a re-bake
    with the same options gives the same file). Returns (the kept set's accessor, the pure bake's accessor, the
    painted vertices kept)."""
    n, doc = prim.vertex_count, prim.doc
    encoding = _encoding_of(doc, under["accessor"])
    lower = under["accessor"]
    if not _same(values, kept_set, encoding):
        lower = doc.add_accessor(_encode(values, encoding), target=TARGET_ARRAY_BUFFER,
                                 **_accessor_encoding(encoding))
        under["accessor"] = lower
    if _same(pure, values, encoding):
        baked = lower
    elif _same(pure, _rgba(doc.read_accessor(record["accessor"]), n), encoding):
        baked = record["accessor"]
    else:
        baked = doc.add_accessor(_encode(pure, encoding), **_accessor_encoding(encoding))
    out, painted = live.copy(), np.zeros(n, bool)
    live_encoding = _encoding(prim, channel, options)
    for component in plan.components.values():
        if component == 3:
            held = (_encode(live[:, 3], live_encoding) != _encode(kept_set[:, 3], live_encoding))
            held &= not options.overwrite
            painted |= held
            out[:, 3] = np.where(held, live[:, 3], values[:, 3])
        else:  # only with overwrite (the outline normal is refused otherwise): written as without the outline bake
            out[:, component] = values[:, component]
    if not _same(out, live, live_encoding):
        _write(prim, channel, out, live_encoding)
    return lower, baked, kept + int(painted.sum())


def _rgba(values: np.ndarray, n: int) -> np.ndarray:
    values = np.asarray(values, np.float64).reshape(n, -1)
    return values if values.shape[1] == 4 else np.column_stack([values, np.ones(n)])


def _encoding(prim: Primitive, channel: str, options: Options) -> str:
    if channel in prim.attributes:
        return _encoding_of(prim.doc, prim.attributes[channel])
    return options.encoding


def _encoding_of(doc: Document, accessor: int) -> str:
    """The encoding (unorm8, unorm16, float) of a COLOR accessor."""
    ctype = doc.json["accessors"][accessor].get("componentType")
    return {UNSIGNED_BYTE: "unorm8", UNSIGNED_SHORT: "unorm16"}.get(ctype, "float")


def _encode(values: np.ndarray, encoding: str) -> np.ndarray:
    if encoding == "float":
        return values.astype(np.float32)
    return quantize_unorm(values, 8 if encoding == "unorm8" else 16)


def _decode(values: np.ndarray, encoding: str) -> np.ndarray:
    code = _encode(values, encoding)
    return code / float(np.iinfo(code.dtype).max) if code.dtype.kind == "u" else code.astype(np.float64)


def _same(a: np.ndarray, b: np.ndarray, encoding: str) -> bool:
    """Whether ``a`` and ``b`` store the same codes in ``encoding``."""
    return bool(np.array_equal(_encode(a, encoding), _encode(b, encoding)))


def _accessor_encoding(encoding: str) -> dict[str, Any]:
    if encoding == "float":
        return {}
    return {"component_type": UNSIGNED_BYTE if encoding == "unorm8" else UNSIGNED_SHORT, "normalized": True}


def _write(prim: Primitive, channel: str, values: np.ndarray, encoding: str) -> int:
    return prim.set_attribute(channel, _encode(values, encoding), **_accessor_encoding(encoding))


# ------------------------------------------------------------------------------------------------ undoing
def remove(doc: Document) -> dict[str, Any]:
    """Undo every bake-masks in ``doc``: a set it created is removed (a neutral white set stays where a higher
    COLOR set follows), a set it wrote into gets its accessor from before the bake back (the same JSON and bytes),
    and the record goes. Where a component was painted since the bake, the set keeps the painted vertices and gets
    the pre-bake values elsewhere. Returns ``{"primitives": n, "kept_painted": vertices}``."""
    count = kept = 0
    for prim in doc.primitives(triangles_only=False):
        if masks_record(prim) is not None:
            count += 1
            unpack_originals(prim)
            kept += _unbake(prim)
            pack_originals(prim)
    migrate_originals(doc)
    doc.unrecord_step(NAME)
    return {"primitives": count, "kept_painted": kept}


def _unbake(prim: Primitive) -> int:
    """Undo the bake on ``prim`` (see :func:`remove`); returns the painted vertices kept."""
    record = masks_record(prim)
    channel, n = record["channel"], prim.vertex_count
    original = _original(prim, channel)
    kept = 0
    under = masks_under_outline(prim, channel) is not None  # bake-masks came first: the outline bake keeps its set
    if channel in prim.attributes:
        shared = channel in outline_channels(prim)  # bake-outline-normals wrote the set since: its rgb is theirs
        current = _rgba(prim.attribute(channel), n)
        baked = _rgba(prim.doc.read_accessor(record["accessor"]), n)
        before = _rgba(prim.doc.read_accessor(original["accessor"]), n) if original else np.ones((n, 4))
        painted = np.zeros(n, bool)
        values = current.copy()
        for c in ("rgba".index(k) for k in record["components"] if not shared or k == record.get("width") == "a"):
            changed = current[:, c] != baked[:, c]
            painted |= changed
            values[:, c] = np.where(changed, current[:, c], before[:, c])
        kept = int(painted.sum())
        foreign = not np.array_equal(current[:, _others(record)], baked[:, _others(record)])  # painted there since
        if shared:  # the width goes back to the alpha before the masks; the outline bake keeps the set before them
            if not np.array_equal(values, current):
                _write(prim, channel, values, _encoding(prim, channel, Options()))
            if under:
                masks_original_to_outline(prim, channel, original["accessor"] if original else None)
        elif kept or foreign:  # the set keeps what was painted since, in the bake's components or the others
            _write(prim, channel, values, _encoding(prim, channel, Options()))
        elif original is not None:
            insert_key(prim.attributes, original["position"], channel, original["accessor"])
        else:
            prim.remove_attribute(channel)
            if f"COLOR_{_set_number(channel) + 1}" in prim.attributes:
                neutral_set(prim, channel)  # sets stay contiguous
    release_entries(prim, [RECORD, _ORIGINAL + channel], record.get("extras_created") is True)
    return kept


def _others(record: dict[str, Any]) -> list[int]:
    """The components of the set the bake did not write."""
    return [c for c in range(4) if "rgba"[c] not in record["components"]]


def _set_number(channel: str) -> int:
    """The set number of ``COLOR_N``."""
    return int(channel.rsplit("_", 1)[1])
