"""Vertex attributes toonprep keeps for its own reruns and removals: data no renderer reads.

Two kinds, each owned by its module:

* the normal layers' starts, ``_TOONPREP_NORMAL_START_k`` (:mod:`toonprep.steps.normal_layers`);
* the channels a bake replaced, ``_TOONPREP_OUTLINE_ORIGINAL_<CHANNEL>`` and ``_TOONPREP_MASKS_ORIGINAL_<CHANNEL>``
  (:mod:`toonprep.steps.channel_safety`), with their morph deltas under the same name in each morph target.

Kept as attributes of the primitive (not as accessors only a record names), the file has no unused accessor and the
data travels with the vertices through tools that reorder or split them. A record in ``primitive.extras.toonprep``
names its attribute, ``{"attribute": NAME, ...}``; older toonprep versions named the accessor, ``{"accessor": i,
...}``, and those records still read. Every name starts with :data:`PREFIX`, which is how an engine plugin knows to
drop them on load (``shaders/engines/three/toonprep-three.js``) and how :func:`drop` strips them from a file to ship.
A tool may drop such an attribute and keep the record (gltfpack without ``-kv``): :func:`dropped` tells.
"""

from __future__ import annotations

import re
from typing import Any

from toonprep.gltf import Document
from toonprep.gltf.primitives import iter_primitives

#: How the name of every attribute toonprep keeps for itself begins.
PREFIX = "_TOONPREP_"
#: Any attribute toonprep keeps (the normal layers' starts and the kept originals).
ANY = re.compile(re.escape(PREFIX) + r"[A-Za-z0-9_]+")


def is_kept(name: str) -> bool:
    """Whether attribute ``name`` is one toonprep keeps for itself (no renderer reads it)."""
    return ANY.fullmatch(name) is not None


def named_attribute(entry: Any, names: re.Pattern[str]) -> str | None:
    """The attribute a record names in the attribute form (``{"attribute": NAME}`` without ``"accessor"``, NAME
    one ``names`` matches), else None (the old form, or not a record of this kind)."""
    if not isinstance(entry, dict) or "accessor" in entry:
        return None
    name = entry.get("attribute")
    return name if isinstance(name, str) and names.fullmatch(name) is not None else None


def dropped(holder: dict[str, Any], entry: Any, names: re.Pattern[str]) -> bool:
    """Whether a record names (in the attribute form) an attribute that ``holder`` (the primitive's attributes, or
    a morph target) does not have any more: a tool dropped it."""
    name = named_attribute(entry, names)
    return name is not None and name not in holder


def drop(doc: Document, names: re.Pattern[str] = ANY) -> int:
    """Remove every attribute ``names`` matches from every primitive and its morph targets (default: all that
    toonprep keeps), for a file to ship; returns how many were removed. The records stay (see :func:`dropped`)."""
    removed = 0
    for prim in iter_primitives(doc, triangles_only=False):
        targets = [t for t in prim.json.get("targets", []) if isinstance(t, dict)]
        for holder in (prim.attributes, *targets):
            for name in [name for name in holder if names.fullmatch(name)]:
                del holder[name]
                removed += 1
    return removed
