"""Channel safety shared by the steps that write vertex channels (bake-outline-normals, bake-masks).

Both steps follow one rule: a channel (or a component of a COLOR set) that holds data toonprep did not write is
replaced only when the user asks (``overwrite``), and what is replaced is kept in the file and comes back when the
bake is removed. This module holds what both need to apply it:

* who wrote a channel: :func:`toonprep_entry` reads a step's record in ``primitive.extras.toonprep``;
  :func:`outline_channels` lists what bake-outline-normals wrote, :func:`masks_record` what bake-masks wrote,
  :func:`painted_mask` what ``toonprep paint`` painted;
* how two toonprep steps share one COLOR set: its alpha is the outline width in both conventions (bake-masks'
  ``width`` in ``a``, bake-outline-normals' COLOR target), so one bake keeps the other's width there
  (:func:`masks_width_in_alpha`), while its rgb is the outline normal once bake-outline-normals writes the set
  (a bake-masks mask there is then superseded: :func:`superseded_masks`); where bake-masks came first, the set
  the outline bake keeps holds the masks (:func:`masks_under_outline`);
* how to say what a channel holds in a refusal (:func:`describe_data`);
* how to put a channel back or keep sets contiguous: :func:`insert_key`, :func:`neutral_set`;
* where a replaced channel is kept (:func:`kept_originals`, :func:`unpack_originals`, :func:`pack_originals`): a bake
  that replaces a channel keeps its accessor (and its morph deltas) to put back. The record
  ``primitive.extras.toonprep["outline_normals.original.CHANNEL"]`` (``...CHANNEL.target.T`` for morph target T's
  deltas; bake-masks: ``"masks.original.COLOR_N"``) is ``{"attribute": NAME, "channel": CHANNEL, "position": k[,
  "target": T]}`` (k: the channel's place among the attributes), and the accessor is the vertex attribute NAME of
  the primitive (of morph target T): ``_TOONPREP_OUTLINE_ORIGINAL_CHANNEL`` / ``_TOONPREP_MASKS_ORIGINAL_COLOR_N``
  (:mod:`toonprep.steps.kept_attributes`), so that no accessor is left that only extras name (the validator's
  UNUSED_OBJECT). These attributes sit after the others. Older versions wrote ``{"accessor": i, ...}`` instead;
  those records still read, and every write of either bake moves the whole document to the attribute form
  (:func:`migrate_originals`). While a bake changes a primitive its originals are in the accessor form
  (:func:`unpack_originals` before, :func:`pack_originals` after), so the steps' logic sees no kept attribute. The
  set as baked that bake-masks' record names, where no attribute holds it any more (paint changed the set since),
  is the attribute ``_TOONPREP_MASKS_BAKED_COLOR_N`` too (:data:`MASKS_BAKED`);
* which bake came first (:func:`bake_order`): each bake writes ``"order"`` (0, 1: first, second) into its record.

Readers (the previewer, the three.js module) apply the same sharing rule: where the outline normal is read from the
COLOR set bake-masks wrote, only its alpha counts, once, as the width.
"""

from __future__ import annotations

import re
import warnings
from typing import Any

import numpy as np

from toonprep.gltf import Document, Primitive
from toonprep.gltf.primitives import iter_primitives
from toonprep.paint import PAINT_MASKS
from toonprep.steps import kept_attributes

#: The keys of the steps' records in ``primitive.extras.toonprep``.
OUTLINE_RECORD = "outline_normals"
MASKS_RECORD = "masks"
#: The vertex attribute that keeps the channel a bake replaced: ORIGINAL_ATTRIBUTE[record] + channel.
ORIGINAL_ATTRIBUTE = {OUTLINE_RECORD: f"{kept_attributes.PREFIX}OUTLINE_ORIGINAL_",
                      MASKS_RECORD: f"{kept_attributes.PREFIX}MASKS_ORIGINAL_"}
_ORIGINAL_NAME = re.compile(f"{re.escape(kept_attributes.PREFIX)}(?:OUTLINE|MASKS)_ORIGINAL_[A-Za-z0-9_]+")
#: Where bake-masks' record keeps the set as baked when no attribute holds it any more (paint changed the live set
#: since): MASKS_BAKED + channel, the same accessor as the record's ``accessor``.
MASKS_BAKED = f"{kept_attributes.PREFIX}MASKS_BAKED_"
_KEPT_NAME = re.compile(f"{re.escape(kept_attributes.PREFIX)}(?:(?:OUTLINE|MASKS)_ORIGINAL|MASKS_BAKED)_[A-Za-z0-9_]+")
_ORIGINAL_KEY = re.compile(r"(outline_normals|masks)\.original\.([A-Za-z0-9_]+)(?:\.target\.(0|[1-9][0-9]*))?")
#: The key, in each bake's record, of its place in :func:`bake_order`.
ORDER = "order"


def toonprep_entry(prim: Primitive, key: str) -> dict[str, Any] | None:
    """``primitive.extras.toonprep[key]`` when it is an object, else None (nothing there, or another tool wrote
    something else: it is then ignored, not followed)."""
    extras = prim.json.get("extras")
    owned = extras.get("toonprep") if isinstance(extras, dict) else None
    entry = owned.get(key) if isinstance(owned, dict) else None
    return entry if isinstance(entry, dict) else None


def painted_mask(prim: Primitive, channel: str) -> dict[str, Any] | None:
    """What ``toonprep paint`` recorded about its masks in ``channel`` (``extras.toonprep.paint_masks[channel]``:
    ``{"components": "a", "created": bool}``), or None."""
    masks = toonprep_entry(prim, PAINT_MASKS)
    entry = masks.get(channel) if masks is not None else None
    return entry if isinstance(entry, dict) else None


def outline_channels(prim: Primitive) -> list[str]:
    """The channels bake-outline-normals' record (``extras.toonprep.outline_normals.channels``) says it wrote."""
    channels = (toonprep_entry(prim, OUTLINE_RECORD) or {}).get("channels")
    return [c for c in channels if isinstance(c, str)] if isinstance(channels, list) else []


def masks_record(prim: Primitive) -> dict[str, Any] | None:
    """bake-masks' record ``extras.toonprep.masks`` (``{"channel": "COLOR_0", "components": "ra", "offset": "r",
    "width": "a", "accessor": k}``) where it is whole: a string channel and components and an accessor index that
    exists (a record another tool damaged is ignored)."""
    entry = toonprep_entry(prim, MASKS_RECORD)
    accessors = len(prim.doc.json.get("accessors", []))
    if (entry is not None and isinstance(entry.get("channel"), str) and isinstance(entry.get("components"), str)
            and isinstance(entry.get("accessor"), int) and 0 <= entry["accessor"] < accessors):
        return entry
    return None


def masks_width_in_alpha(prim: Primitive, channel: str) -> bool:
    """Whether bake-masks' outline-width mask is the alpha of COLOR set ``channel`` (a width toonprep knows, which
    bake-outline-normals' COLOR target keeps as its own width)."""
    record = masks_record(prim)
    return record is not None and record["channel"] == channel and record.get("width") == "a"


def superseded_masks(prim: Primitive, channel: str, width_kept: bool = True) -> list[str]:
    """The bake-masks masks (``"offset"``, ``"width"``) in COLOR set ``channel`` that bake-outline-normals' COLOR
    target replaces: rgb becomes the outline normal and alpha the outline width, so every mask but a width in
    alpha that the bake keeps (``width_kept``: no explicit width given)."""
    record = masks_record(prim)
    if record is None or record["channel"] != channel:
        return []
    return [mask for mask in ("offset", "width") if record.get(mask) in tuple("rgba")
            and not (width_kept and mask == "width" and record[mask] == "a")]


def toonprep_components(prim: Primitive, channel: str) -> str:
    """The components of COLOR set ``channel`` that hold masks toonprep wrote: the ones bake-masks' record lists
    for the set (only where it wrote the set), plus ``a`` where ``toonprep paint`` painted the alpha (a width)."""
    record = masks_record(prim)
    if record is None or record["channel"] != channel:
        return ""
    painted = "a" if "a" in str((painted_mask(prim, channel) or {}).get("components", "")) else ""
    return "".join(c for c in "rgba" if c in record["components"] or c == painted)


def holds_only_masks(prim: Primitive, channel: str, values: np.ndarray) -> bool:
    """Whether COLOR set ``channel`` (its ``values``) holds nothing but masks toonprep wrote: bake-masks wrote it
    and every component is one :func:`toonprep_components` names or is white (1) at every vertex. Such a set is no
    one's unknown data: bake-outline-normals' COLOR target may take it without ``overwrite`` (keeping the width)."""
    known = toonprep_components(prim, channel)
    if not known:
        return False
    columns = np.asarray(values, np.float64).reshape(prim.vertex_count, -1)
    return all(c in known or bool(np.all(columns[:, i] == 1.0)) for i, c in enumerate("rgba"[:columns.shape[1]]))


def describe_data(prim: Primitive, channel: str) -> str:
    """What ``channel`` holds, in words for a refusal: vertex colours, texture coordinates (and which of the
    material's textures read them), tangents, or data."""
    if channel.startswith("COLOR_"):
        return "vertex colours" + (" (COLOR_0 multiplies the base colour)" if channel == "COLOR_0" else "")
    if channel.startswith("TEXCOORD_"):
        used = sorted(_textures_on(prim.material or {}, int(channel.split("_")[1])))
        return "texture coordinates" + (f" used by the material's {', '.join(used)}" if used else "")
    if channel == "TANGENT":
        return "tangents"
    return "data"


def _textures_on(node: Any, texcoord: int) -> set[str]:
    """Names of the texture references (``{"index": i, "texCoord": k}``) in a material that read set ``texcoord``."""
    found: set[str] = set()
    if isinstance(node, dict):
        for key, value in node.items():
            if isinstance(value, dict) and "index" in value and value.get("texCoord", 0) == texcoord:
                found.add(key)
            found |= _textures_on(value, texcoord)
    return found


def insert_key(holder: dict[str, Any], position: int, key: str, value: Any) -> None:
    """Put ``key: value`` at ``position`` among the keys of ``holder`` (in place; a channel put back where it was,
    so the attributes' JSON is the input's)."""
    items = [(k, v) for k, v in holder.items() if k != key]
    items.insert(min(position, len(items)), (key, value))
    holder.clear()
    holder.update(items)


def next_color_set(prim: Primitive) -> int:
    """The number of the first COLOR set ``prim`` lacks (where a new set goes)."""
    k = 0
    while f"COLOR_{k}" in prim.attributes:
        k += 1
    return k


def neutral_set(prim: Primitive, name: str) -> None:
    """Write a neutral set ``name``: COLOR white (unorm8, the identity on the base colour) or TEXCOORD zeros; what
    keeps COLOR/TEXCOORD sets contiguous where a higher set stays."""
    if name.startswith("COLOR_"):
        prim.set_attribute(name, np.full((prim.vertex_count, 4), 255, np.uint8), normalized=True)
    else:
        prim.set_attribute(name, np.zeros((prim.vertex_count, 2), np.float32))


def release_entries(prim: Primitive, keys: list[str], extras_created: bool) -> None:
    """Drop a step's ``keys`` from ``primitive.extras.toonprep`` as its bake is undone: ``extras.toonprep`` goes
    when left empty, and ``extras`` too where the step created it (``extras_created``). Where another step's record
    (bake-outline-normals', bake-masks') stays, it takes over ``extras_created`` (and becomes the first in
    :func:`bake_order`), so whichever bake is removed last leaves the primitive's JSON as it was before the first,
    in either order."""
    owned = prim.toonprep_extras()
    sequence = bake_order(prim)
    for key in keys:
        owned.pop(key, None)
    if owned:
        for key in (OUTLINE_RECORD, MASKS_RECORD):
            if extras_created and isinstance(owned.get(key), dict):
                owned[key]["extras_created"] = True
        stamp_order(prim, sequence)
        return
    del prim.json["extras"]["toonprep"]
    if not prim.json["extras"] and extras_created:
        del prim.json["extras"]


def bake_order(prim: Primitive) -> list[str]:
    """The bakes' records on ``prim`` (:data:`OUTLINE_RECORD`, :data:`MASKS_RECORD`, those that are objects), the
    first baked first: by the ``"order"`` each bake writes in its record (:func:`stamp_order`); records without one
    (files of older versions) by their place in ``extras.toonprep``, before those with one."""
    extras = prim.json.get("extras")
    owned = extras.get("toonprep") if isinstance(extras, dict) else None
    if not isinstance(owned, dict):
        return []
    keys = list(owned)

    def place(key: str) -> tuple[int, int]:
        order = owned[key].get(ORDER)
        return (order if isinstance(order, int) and not isinstance(order, bool) else -1), keys.index(key)

    return sorted((k for k in (OUTLINE_RECORD, MASKS_RECORD) if isinstance(owned.get(k), dict)), key=place)


def stamp_order(prim: Primitive, sequence: list[str], key: str | None = None) -> None:
    """Write ``"order"`` 0, 1, ... into the bakes' records in the order ``sequence`` (a :func:`bake_order` taken
    before the change) gives, with ``key`` last where it is new (not in ``sequence``): a bake that keeps its record
    (a re-bake) keeps its place, a new one comes after the others."""
    owned = prim.toonprep_extras()
    ordered = list(sequence)
    if key is not None and key not in ordered:
        ordered.append(key)
    for order, name in enumerate(k for k in ordered if isinstance(owned.get(k), dict)):
        owned[name][ORDER] = order


def masks_under_outline(prim: Primitive, channel: str) -> dict[str, Any] | None:
    """bake-outline-normals' kept set ``outline_normals.original.CHANNEL`` where it is bake-masks' set: bake-masks
    wrote COLOR set ``channel`` before bake-outline-normals took it, so the set the outline bake puts back when it
    is removed or moves holds the masks (a bake-masks re-bake updates that set; removing bake-masks first hands it
    the set as it was before the masks). Which bake came first: :func:`bake_order` (each step keeps its place when
    it re-bakes, and a new record comes last). Returns the entry (in the accessor form: the record itself where
    :func:`unpack_originals` made it so, as during a bake, else a copy), or None (no such set, or bake-masks came
    second: its masks are then in the live set only)."""
    record = masks_record(prim)
    if record is None or record["channel"] != channel or channel not in outline_channels(prim):
        return None
    key = f"{OUTLINE_RECORD}.original.{channel}"
    entry = kept_originals(prim, OUTLINE_RECORD).get(key)
    order = bake_order(prim)  # both records are there (objects in extras.toonprep)
    if entry is None or order.index(MASKS_RECORD) > order.index(OUTLINE_RECORD):
        return None
    real = toonprep_entry(prim, key)
    return real if real is not None and real.get("accessor") == entry["accessor"] else entry


def masks_original_to_outline(prim: Primitive, channel: str, accessor: int | None) -> None:
    """bake-masks is undone on COLOR set ``channel`` that bake-outline-normals has written since: the set the
    outline bake keeps to put back (``outline_normals.original.CHANNEL``: the masked set) becomes the set as it was
    before bake-masks (``accessor``), or none where bake-masks created the set, so removing the outline bake later
    gives back the file as it was before both. (On a primitive :func:`unpack_originals` made ready.)"""
    key = f"{OUTLINE_RECORD}.original.{channel}"
    owned = prim.toonprep_extras()
    entry = owned.get(key)
    if not isinstance(entry, dict):
        return
    if accessor is None:
        del owned[key]
    else:
        entry["accessor"] = accessor
        entry.pop("attribute", None)


# ------------------------------------------------------------------------------------------------ kept originals
def original_attribute(key: str) -> tuple[str, int | None] | None:
    """(the vertex attribute, the morph target or None) that keeps the original a record key names
    (``outline_normals.original.COLOR_0`` -> ``_TOONPREP_OUTLINE_ORIGINAL_COLOR_0`` of the primitive;
    ``...COLOR_0.target.1`` -> the same name in morph target 1), or None where ``key`` names no kept original."""
    match = _ORIGINAL_KEY.fullmatch(key)
    if match is None:
        return None
    return ORIGINAL_ATTRIBUTE[match.group(1)] + match.group(2), int(match.group(3)) if match.group(3) else None


def kept_originals(prim: Primitive, record: str | None = None) -> dict[str, dict[str, Any]]:
    """The kept originals recorded on ``prim`` (of bake ``record``, or of both), key -> ``{"accessor": i, "channel":
    name, "position": k[, "target": t]}``, from either form of the record (see the module docstring): a new dict
    for an entry in the attribute form. Entries another tool damaged, or whose attribute it dropped, are left out
    (not followed)."""
    extras = prim.json.get("extras")
    owned = extras.get("toonprep") if isinstance(extras, dict) else None
    if not isinstance(owned, dict):
        return {}
    accessors = len(prim.doc.json.get("accessors", []))
    targets = prim.json.get("targets") or []
    found = {}
    for key, entry in owned.items():
        where = original_attribute(key) if record is None or key.startswith(f"{record}.original.") else None
        if where is None or not isinstance(entry, dict):
            continue
        name, target = where
        holder = prim.attributes if target is None else targets[target] if target < len(targets) else None
        if not isinstance(holder, dict) or entry.get("target") != target:
            continue
        accessor = entry["accessor"] if "accessor" in entry else holder.get(name) if entry.get("attribute") == name \
            else None
        if (_is_int(accessor) and 0 <= accessor < accessors and isinstance(entry.get("channel"), str)
                and _is_int(entry.get("position"))):
            rest = {k: v for k, v in entry.items() if k not in ("accessor", "attribute")}
            found[key] = {"accessor": accessor, **rest}
    return found


def unpack_originals(prim: Primitive) -> None:
    """Before a bake changes ``prim``: its kept originals in the accessor form (the records name their accessors,
    the ``_TOONPREP_*_ORIGINAL_*`` attributes are taken out), so the bake sees the attributes as they are without
    them. A record whose attribute a tool dropped goes, with one warning (what it kept cannot come back)."""
    extras = prim.json.get("extras")
    owned = extras.get("toonprep") if isinstance(extras, dict) else None
    if not isinstance(owned, dict):
        return
    resolved, lost = kept_originals(prim), []
    for key in [k for k in owned if original_attribute(k) is not None]:
        if key in resolved:
            owned[key] = resolved[key]
        elif dropped_original(prim, key, owned[key]):
            entry = owned.pop(key)
            lost.append(entry["channel"] if isinstance(entry.get("channel"), str) else key)
    _remove_original_attributes(prim)
    if lost:
        warnings.warn(f"{prim.label}: the kept original of {', '.join(map(str, lost))} is gone (attribute "
                      f"{kept_attributes.PREFIX}*_ORIGINAL_* dropped by another tool?): removing the bake cannot put "
                      "it back", stacklevel=3)


def pack_originals(prim: Primitive) -> None:
    """After a bake changed ``prim``: each kept original becomes its vertex attribute (:func:`original_attribute`,
    after the other attributes, in the order of the records) and its record names the attribute; a kept attribute
    no record names any more goes. Also what moves a record of an older version to the attribute form. bake-masks'
    record keeps naming its accessor (the set as baked); where no attribute holds that accessor (paint changed the
    set since), it is the attribute :data:`MASKS_BAKED` + channel too, so that no accessor is left unused."""
    resolved = kept_originals(prim)
    _remove_original_attributes(prim)
    if resolved:
        owned, targets = prim.toonprep_extras(), prim.json.get("targets") or []
        for key, entry in resolved.items():
            name, target = original_attribute(key)
            (prim.attributes if target is None else targets[target])[name] = entry["accessor"]
            owned[key] = {"attribute": name, **{k: v for k, v in entry.items() if k != "accessor"}}
    record = masks_record(prim)
    if record is not None and record["accessor"] not in prim.attributes.values():  # painted since: the set as baked
        prim.attributes[MASKS_BAKED + record["channel"]] = record["accessor"]  # (the record names it too)


def migrate_originals(doc: Document) -> None:
    """:func:`pack_originals` on every primitive of ``doc`` that records a kept original: what each bake does when
    it writes, so a file of an older version comes out in the attribute form whole."""
    for prim in iter_primitives(doc, triangles_only=False):
        extras = prim.json.get("extras")
        owned = extras.get("toonprep") if isinstance(extras, dict) else None
        if isinstance(owned, dict) and any(original_attribute(k) is not None or k == MASKS_RECORD for k in owned):
            pack_originals(prim)


def dropped_original(prim: Primitive, key: str, entry: Any) -> bool:
    """Whether the record ``key`` keeps an original in an attribute the primitive (its morph target) does not have
    any more: a tool dropped it (gltfpack without ``-kv``)."""
    where = original_attribute(key)
    if where is None:
        return False
    targets = prim.json.get("targets") or []
    holder = prim.attributes if where[1] is None else targets[where[1]] if where[1] < len(targets) else {}
    return isinstance(holder, dict) and kept_attributes.dropped(holder, entry, _ORIGINAL_NAME)


def drop_originals(doc: Document) -> int:
    """Remove every kept original's attribute (and :data:`MASKS_BAKED`'s) for a file to ship; the records stay, and
    removing a bake then cannot put back what it replaced; returns how many were removed."""
    return kept_attributes.drop(doc, _KEPT_NAME)


def _remove_original_attributes(prim: Primitive) -> None:
    targets = [t for t in prim.json.get("targets", []) if isinstance(t, dict)]
    for holder in (prim.attributes, *targets):
        for name in [name for name in holder if _KEPT_NAME.fullmatch(name)]:
            del holder[name]


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)
