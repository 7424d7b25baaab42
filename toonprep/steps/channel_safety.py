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
* how to put a channel back or keep sets contiguous: :func:`insert_key`, :func:`neutral_set`.

Readers (the previewer, the three.js module) apply the same sharing rule: where the outline normal is read from the
COLOR set bake-masks wrote, only its alpha counts, once, as the width.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from toonprep.gltf import Primitive
from toonprep.paint import PAINT_MASKS

#: The keys of the steps' records in ``primitive.extras.toonprep``.
OUTLINE_RECORD = "outline_normals"
MASKS_RECORD = "masks"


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
    (bake-outline-normals', bake-masks') stays, it takes over ``extras_created``, so whichever bake is removed
    last leaves the primitive's JSON as it was before the first, in either order."""
    owned = prim.toonprep_extras()
    for key in keys:
        owned.pop(key, None)
    if owned:
        for key in (OUTLINE_RECORD, MASKS_RECORD):
            if extras_created and isinstance(owned.get(key), dict):
                owned[key]["extras_created"] = True
        return
    del prim.json["extras"]["toonprep"]
    if not prim.json["extras"] and extras_created:
        del prim.json["extras"]


def masks_under_outline(prim: Primitive, channel: str) -> dict[str, Any] | None:
    """bake-outline-normals' kept set ``outline_normals.original.CHANNEL`` where it is bake-masks' set: bake-masks
    wrote COLOR set ``channel`` before bake-outline-normals took it, so the set the outline bake puts back when it
    is removed or moves holds the masks (a bake-masks re-bake updates that set; removing bake-masks first hands it
    the set as it was before the masks). Which bake came first: the order of their records in
    ``extras.toonprep`` (each step keeps its record's place when it re-bakes, and a record is added last). Returns
    the entry, or None (no such set, or bake-masks came second: its masks are then in the live set only)."""
    record = masks_record(prim)
    entry = toonprep_entry(prim, f"{OUTLINE_RECORD}.original.{channel}")
    if record is None or record["channel"] != channel or entry is None or channel not in outline_channels(prim):
        return None
    keys = list(prim.json["extras"]["toonprep"])  # both records are there (objects in extras.toonprep)
    if keys.index(MASKS_RECORD) > keys.index(OUTLINE_RECORD) or not isinstance(entry.get("accessor"), int):
        return None
    return entry if 0 <= entry["accessor"] < len(prim.doc.json.get("accessors", [])) else None


def masks_original_to_outline(prim: Primitive, channel: str, accessor: int | None) -> None:
    """bake-masks is undone on COLOR set ``channel`` that bake-outline-normals has written since: the set the
    outline bake keeps to put back (``outline_normals.original.CHANNEL``: the masked set) becomes the set as it was
    before bake-masks (``accessor``), or none where bake-masks created the set, so removing the outline bake later
    gives back the file as it was before both."""
    key = f"{OUTLINE_RECORD}.original.{channel}"
    owned = prim.toonprep_extras()
    entry = owned.get(key)
    if not isinstance(entry, dict):
        return
    if accessor is None:
        del owned[key]
    else:
        entry["accessor"] = accessor
