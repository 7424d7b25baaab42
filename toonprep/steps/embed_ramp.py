"""Embed a ramp texture in the document and point a material at it.

The ramp is baked from a ramp table (see :mod:`toonprep.ramp.atlas`) to PNG bytes
(:func:`toonprep.ramp.png.ramp_png`), stored in a new bufferView as an image
(``mimeType: image/png``) with a texture and a sampler that reads it the way ramps must be read
(NEAREST min/mag filters, so no mipmaps, CLAMP_TO_EDGE on both axes). The material gets

    "extras": {"toonprep": {"ramp": {"texture": T, "indexing": "half-lambert", "scale": 1.0, "v": 0.5}}}

``texture`` is the texture index, ``indexing`` the lighting term to look the ramp up with
(``lambert``: u = max(N·L, 0); ``half-lambert``: u = 0.5·N·L + 0.5), ``scale`` what the shader
multiplies the lookup by (2 for a TF2-style lightwarp), ``v`` the row to sample. Nothing else in
the file changes. three.js's GLTFLoader puts material extras in ``material.userData``, and the
texture (loaded with ``parser.getDependency('texture', T)``) is a ``MeshToonMaterial.gradientMap``.

Running the step again on its own output replaces the ramp it embedded for that material (same
texture, image and sampler indices, new bytes) instead of adding a second one.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from toonprep.errors import ToonprepError, require
from toonprep.gltf import Document
from toonprep.gltf.document import OWNED

NAME = "embed-ramp"
NEAREST = 9728
CLAMP_TO_EDGE = 33071
RAMP_SAMPLER = {"magFilter": NEAREST, "minFilter": NEAREST, "wrapS": CLAMP_TO_EDGE, "wrapT": CLAMP_TO_EDGE}


@dataclass
class Options:
    """What to embed where.

    ``material``: the material's name (or its index as a decimal string when no material has that
    name); required. ``ramp``: a ramp table as in :func:`toonprep.ramp.atlas.ramp_spec` (default
    the ``two-tone`` preset). ``width`` (256) × ``height`` (1) texels; ``linear``: 16-bit linear
    PNG instead of 8-bit sRGB (False).
    """

    material: str = ""
    ramp: dict[str, Any] = field(default_factory=lambda: {"preset": "two-tone"})
    width: int = 256
    height: int = 1
    linear: bool = False


def ramp_png_bytes(options: Options) -> tuple[bytes, str, float]:
    """Bake the options' ramp: (PNG bytes, indexing, scale). The same bytes :func:`apply` embeds."""
    from toonprep.ramp.atlas import ramp_spec
    from toonprep.ramp.bake import bake_ramp
    from toonprep.ramp.png import ramp_png

    spec = ramp_spec(options.ramp)
    return ramp_png(bake_ramp(spec, options.width, options.height), linear=options.linear), spec.indexing, spec.scale


def find_material(doc: Document, name: str) -> int:
    """Index of the material called ``name`` (or numbered ``name``); one clear error when none or several match."""
    materials = doc.json.get("materials", [])
    matches = [i for i, m in enumerate(materials) if isinstance(m, dict) and m.get("name") == name]
    if not matches and name.isdigit() and int(name) < len(materials):
        matches = [int(name)]
    if not matches:
        names = ", ".join(repr(m.get("name", f"#{i}")) for i, m in enumerate(materials)) or "none"
        raise ToonprepError(f"no material {name!r} in the file (materials: {names})")
    require(len(matches) == 1, f"{len(matches)} materials are called {name!r}: give the index instead")
    return matches[0]


def _own_ramp_texture(doc: Document, material: dict[str, Any]) -> int | None:
    """The texture a previous run embedded for ``material``, if it is still toonprep's own."""
    extras = material.get("extras")
    previous = extras.get(OWNED, {}).get("ramp") if isinstance(extras, dict) else None
    texture = previous.get("texture") if isinstance(previous, dict) else None
    textures, images = doc.json.get("textures", []), doc.json.get("images", [])
    if not isinstance(texture, int) or not 0 <= texture < len(textures):
        return None
    source = textures[texture].get("source")
    if not isinstance(source, int) or not 0 <= source < len(images):
        return None
    view = images[source].get("bufferView")
    views = doc.json.get("bufferViews", [])
    owned = isinstance(view, int) and 0 <= view < len(views) and views[view].get("name") == OWNED
    return texture if owned and isinstance(textures[texture].get("sampler"), int) else None


def apply(doc: Document, options: Options) -> dict[str, Any]:
    """Embed the ramp and reference it from the material; returns what was written (JSON-ready)."""
    require(options.material != "", "embedding a ramp needs a material name")
    png, indexing, scale = ramp_png_bytes(options)  # first: a bad ramp leaves the document as it was
    index = find_material(doc, options.material)
    material = doc.json["materials"][index]
    extras = material.get("extras", {})
    require(isinstance(extras, dict), f"material {options.material!r} has extras that are not an object")
    require(
        isinstance(extras.get(OWNED, {}), dict),
        f"material {options.material!r} has extras.toonprep that is not an object",
    )
    view = doc.add_buffer_view(png)
    texture = _own_ramp_texture(doc, material)
    replaced = texture is not None
    if texture is None:
        images = doc.json.setdefault("images", [])
        images.append({"name": f"toonprep ramp ({material.get('name', index)})", "mimeType": "image/png"})
        samplers = doc.json.setdefault("samplers", [])
        samplers.append(dict(RAMP_SAMPLER))
        textures = doc.json.setdefault("textures", [])
        textures.append({"sampler": len(samplers) - 1, "source": len(images) - 1})
        texture = len(textures) - 1
    textures = doc.json["textures"]
    image = doc.json["images"][textures[texture]["source"]]
    image["bufferView"] = view  # a replaced image's old view is unreferenced now: dropped when saving
    v = 0.5  # every row of a single ramp is the same; sample the middle
    material["extras"] = extras
    extras.setdefault(OWNED, {})["ramp"] = {"texture": texture, "indexing": indexing, "scale": scale, "v": v}
    doc.record_step(NAME, dataclasses.asdict(options))
    return {
        "material": index,
        "texture": texture,
        "image": textures[texture]["source"],
        "sampler": textures[texture]["sampler"],
        "indexing": indexing,
        "scale": scale,
        "png_bytes": len(png),
        "replaced": replaced,
    }
