"""toonprep bake-ramp: ramp textures from colour stops, bands or presets; atlases; embedding in a GLB."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from toonprep.errors import ToonprepError, require

NAME = "bake-ramp"
SUMMARY = "bake a toon ramp texture (colour stops, bands or a preset) to PNG, optionally into a GLB material"
EXAMPLES = """
toonprep bake-ramp --stops "0:#1b1d3a,0.5:#f2c6a0,1:#ffffff" -o skin_ramp.png
toonprep bake-ramp --stops "0:#2b2140,0.45:#8a6a88,0.5:#ffffff" --interpolation constant --hue-shift 15 -o cel.png
toonprep bake-ramp --bands 3 --floor 0.12 --linear -o bands.png
toonprep bake-ramp --preset tf2-lightwarp -o lightwarp.png --preview lightwarp_preview.png
toonprep bake-ramp --from ramps.toml -o ramps.png            # atlas + ramps.json listing the rows
toonprep bake-ramp --preset soft-skin --embed hero.glb --material Skin -o skin.png
"""

# Options that describe one ramp; each fills the ramp-table key of its name (toonprep.ramp.atlas.ramp_spec).
_SOURCE_OPTIONS = ("stops", "bands", "preset")
_RAMP_OPTIONS = (
    "interpolation",
    "blend_space",
    "floor",
    "shadow_color",
    "light_color",
    "hue_shift",
    "indexing",
    "scale",
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    source = parser.add_argument_group("ramp source (exactly one)").add_mutually_exclusive_group(required=True)
    source.add_argument("--stops", metavar="STOPS", help='colour stops "pos:colour,...", colour #rgb, #rrggbb or r,g,b')
    source.add_argument(
        "--bands", metavar="N", type=int, help="the banded shader's quantization max(ceil(x*N)/N, floor)"
    )
    source.add_argument("--preset", metavar="NAME", help="two-tone, three-band, tf2-lightwarp, soft-skin or cel-anime")
    source.add_argument(
        "--from", dest="from_file", metavar="FILE", type=Path, help="TOML file of named ramps: an atlas"
    )

    shape = parser.add_argument_group("ramp options")
    shape.add_argument(
        "--interpolation", choices=("constant", "linear", "smooth"), help="between stops (default linear)"
    )
    shape.add_argument(
        "--blend-space", choices=("srgb", "linear", "oklab"), help="space to mix stops in (default oklab)"
    )
    shape.add_argument("--floor", type=float, help="--bands: the ambient floor (default 0.12)")
    shape.add_argument("--shadow-color", metavar="COLOUR", help="--bands: colour at intensity 0 (default black)")
    shape.add_argument("--light-color", metavar="COLOUR", help="--bands: colour at intensity 1 (default white)")
    shape.add_argument(
        "--hue-shift", metavar="DEG", type=float, help="turn shadow hues cool and light hues warm (OKLCh)"
    )
    shape.add_argument(
        "--indexing",
        choices=("lambert", "half-lambert"),
        help="lighting term that indexes the ramp (recorded for shaders)",
    )
    shape.add_argument(
        "--scale", type=float, help="factor the shader applies to the lookup (default 1; tf2-lightwarp 2)"
    )

    out = parser.add_argument_group("output")
    out.add_argument("-o", "--output", type=Path, help="the ramp PNG (needed unless --embed)")
    out.add_argument("--width", type=int, default=256, help="texels along u (default 256)")
    out.add_argument("--height", type=int, default=1, help="rows (per ramp with --from; default 1)")
    out.add_argument("--linear", action="store_true", help="16-bit linear PNG instead of 8-bit sRGB")
    out.add_argument("--listing", type=Path, help="--from: where to write the JSON row listing (default: OUTPUT.json)")
    out.add_argument("--preview", type=Path, metavar="PNG", help="also render a swatch and a shaded sphere per ramp")

    embed = parser.add_argument_group("embedding")
    embed.add_argument("--embed", type=Path, metavar="IN.glb", help="add the ramp to this glTF file as a texture")
    embed.add_argument("--material", help="--embed: the material (name) whose extras.toonprep.ramp references it")
    embed.add_argument("--embed-output", type=Path, metavar="OUT.glb", help="--embed: output (default IN.toon.glb)")
    embed.add_argument("--allow-external", action="store_true", help="--embed: allow URIs outside the asset's folder")
    embed.add_argument("--compress", choices=("meshopt", "draco"), help="--embed: write the output's meshes compressed")
    embed.add_argument("--quantize-normal", type=int, metavar="BITS", help="--embed with --compress: unit-vector bits")


def _ramp_table(args: argparse.Namespace) -> dict[str, Any]:
    """The ramp table the command line describes (only the options given)."""
    return {key: getattr(args, key) for key in _SOURCE_OPTIONS + _RAMP_OPTIONS if getattr(args, key) is not None}


def _dashed(option: str) -> str:
    return "--" + option.replace("_", "-")


def _check_png_path(path: Path | None, what: str) -> None:
    require(path is None or path.suffix.lower() == ".png", f"{what} must be a .png file, not {str(path)!r}")


def _gl_sphere(ui: Any) -> Any:
    """The previewer's sphere (the toon shader itself) when an OpenGL context can be made, else None (numpy)."""
    try:
        from toonprep.preview.renderer import get_renderer
        from toonprep.preview.views import ramp_sphere

        get_renderer()
        return ramp_sphere
    except ToonprepError as err:
        ui.warn(f"--preview sphere computed without OpenGL ({err})")
        return None


def run(args: argparse.Namespace, ui: Any) -> dict[str, Any]:
    from toonprep.gltf.document import write_atomic
    from toonprep.ramp.atlas import build_atlas, load_ramps, ramp_spec
    from toonprep.ramp.png import ramp_png
    from toonprep.ramp.swatch import render_preview

    from ..common import compression_of

    require(args.output is not None or args.embed is not None, "give -o RAMP.png (or --embed IN.glb)")
    _check_png_path(args.output, "-o")
    _check_png_path(args.preview, "--preview")
    require(args.listing is None or args.from_file is not None, "--listing goes with --from")
    compression = compression_of(args)  # a bad --compress/--quantize-normal is refused before any work
    if args.embed is None:
        for option in ("material", "embed_output", "compress"):
            require(getattr(args, option) is None, f"{_dashed(option)} goes with --embed")
    else:
        require(args.material is not None, "--embed needs --material NAME")
        require(args.from_file is None, "--embed takes one ramp: use --stops, --bands or --preset, not --from")

    if args.from_file is not None:
        for option in _RAMP_OPTIONS:
            require(getattr(args, option) is None, f"{_dashed(option)} is set per ramp in the --from file")
        ramps = load_ramps(args.from_file)
    else:
        ramps = [("ramp", ramp_spec(_ramp_table(args)))]
    pixels, listing = build_atlas(ramps, args.width, args.height)
    png = ramp_png(pixels, linear=args.linear)

    summary: dict[str, Any] = {"width": listing["width"], "height": listing["height"], "linear": args.linear}
    summary["ramps"] = listing["ramps"]
    doc = embed_target = None
    if args.embed is not None:
        doc, embed_target, report = _embed(args, ui)
        summary["embedded"] = {"file": str(embed_target), **report}
    preview = None
    if args.preview is not None:
        rows = [(pixels[entry["row"]], spec) for entry, (_, spec) in zip(listing["ramps"], ramps, strict=True)]
        preview = ramp_png(render_preview(rows, sphere=_gl_sphere(ui)))

    # Everything is computed: only now write the files (each atomically).
    if args.output is not None:
        write_atomic(args.output, png)
        summary["output"] = str(args.output)
        ui.info(str(args.output))
    if args.from_file is not None:
        listing_path = args.listing or args.output.with_suffix(".json")
        write_atomic(listing_path, (json.dumps({"image": args.output.name, **listing}, indent=2) + "\n").encode())
        summary["listing"] = str(listing_path)
        ui.info(str(listing_path))
    if preview is not None:
        write_atomic(args.preview, preview)
        summary["preview"] = str(args.preview)
        ui.info(str(args.preview))
    if doc is not None:
        doc.save(embed_target, compress=compression)
        ui.info(str(embed_target))
    return summary


def _embed(args: argparse.Namespace, ui: Any) -> tuple[Any, Path, dict[str, Any]]:
    """Load --embed and add the ramp to --material (the step bakes it again: the same bytes as the PNG)."""
    from toonprep.gltf import load
    from toonprep.steps import embed_ramp

    source: Path = args.embed
    target = args.embed_output or source.with_name(source.stem + ".toon.glb")
    require(target.resolve() != source.resolve(), "--embed-output is the input: give another path")
    require(
        target.suffix.lower() in (".glb", ".gltf"), f"--embed-output must end in .glb or .gltf, not {target.name!r}"
    )
    doc = load(source, allow_outside=args.allow_external)
    for note in doc.notes:
        ui.warn(note)
    options = embed_ramp.Options(
        material=args.material, ramp=_ramp_table(args), width=args.width, height=args.height, linear=args.linear
    )
    return doc, target, embed_ramp.apply(doc, options)
