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
toonprep bake-ramp --hatching -o tam.png                       # tonal art map atlas + tam.json
toonprep bake-ramp --hatching --levels 8 --cross-hatch none --angle 30 --tiles -o hatch.png   # hatch_t0_m0.png ...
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
    source.add_argument("--hatching", action="store_true",
                        help="a tonal art map for hatching (stroke textures per tone, nested, with mips)")

    hatch = parser.add_argument_group("hatching (with --hatching)")
    hatch.add_argument("--tones", metavar="T,T,...", help="ink coverage of each level, ascending in (0, 0.95]")
    hatch.add_argument("--levels", type=int, metavar="N", help="N levels with evenly spaced tones (default 6)")
    hatch.add_argument("--hatch-size", type=int, default=256, metavar="N", help="texels a side of mip 0 (256)")
    hatch.add_argument("--min-size", type=int, default=32, metavar="N", help="smallest mip level (default 32)")
    hatch.add_argument("--stroke-width", type=float, default=1.5, metavar="TEXELS",
                       help="stroke width in texels, at every mip (default 1.5)")
    hatch.add_argument("--stroke-length", type=float, default=0.3, metavar="F",
                       help="stroke length as a fraction of the texture side (default 0.3)")
    hatch.add_argument("--angle", type=float, default=45.0, metavar="DEG", help="stroke angle (default 45)")
    hatch.add_argument("--angle-jitter", type=float, default=4.0, metavar="DEG", help="random +- (default 4)")
    hatch.add_argument("--cross-hatch", default="0.5", metavar="TONE|none",
                       help="tones above TONE add strokes at --cross-angle (default 0.5)")
    hatch.add_argument("--cross-angle", type=float, default=90.0, metavar="DEG",
                       help="cross strokes' angle to the first ones (default 90)")
    hatch.add_argument("--seed", type=int, default=1, help="stroke placement seed (default 1)")
    hatch.add_argument("--tiles", action="store_true",
                       help="one PNG per level and mip (OUTPUT_t<k>_m<m>.png) instead of one atlas")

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
    from toonprep.gltf.atomic import Outputs, write_files_atomic
    from toonprep.ramp.atlas import build_atlas, load_ramps, ramp_spec
    from toonprep.ramp.png import ramp_png
    from toonprep.ramp.swatch import render_preview

    from ..common import compression_of

    require(args.output is not None or args.embed is not None, "give -o RAMP.png (or --embed IN.glb)")
    _check_png_path(args.output, "-o")
    _check_png_path(args.preview, "--preview")
    require(args.listing is None or args.from_file is not None, "--listing goes with --from")
    compression = compression_of(args)  # a bad --compress/--quantize-normal is refused before any work
    if args.hatching:
        return _run_hatching(args, ui)
    for option in _HATCH_OPTIONS:
        require(getattr(args, option) in (None, False), f"{_dashed(option)} goes with --hatching")
    if args.embed is None:
        for option in ("material", "embed_output", "compress"):
            require(getattr(args, option) is None, f"{_dashed(option)} goes with --embed")
    else:
        require(args.material is not None, "--embed needs --material NAME")
        require(args.from_file is None, "--embed takes one ramp: use --stops, --bands or --preset, not --from")

    listing_path = (args.listing or args.output.with_suffix(".json")) if args.from_file is not None else None
    embed_target = _embed_target(args) if args.embed is not None else None
    _distinct(args, {"--listing": listing_path, "--embed-output": embed_target})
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
    doc = None
    if args.embed is not None:
        doc, report = _embed(args, ui)
        summary["embedded"] = {"file": str(embed_target), **report}
    preview = None
    if args.preview is not None:
        rows = [(pixels[entry["row"]], spec) for entry, (_, spec) in zip(listing["ramps"], ramps, strict=True)]
        preview = ramp_png(render_preview(rows, sphere=_gl_sphere(ui)))

    # Everything is computed: only now write the files, all of them or none (the glTF, which may be compressed and
    # may have external files, through its own save with the others as extra files).
    files = Outputs(others="--embed-output")
    if args.output is not None:
        files.add(args.output, png, "-o")
        summary["output"] = str(args.output)
    if listing_path is not None:
        files.add(listing_path, (json.dumps({"image": args.output.name, **listing}, indent=2) + "\n").encode(),
                  "--listing")
        summary["listing"] = str(listing_path)
    if preview is not None:
        files.add(args.preview, preview, "--preview")
        summary["preview"] = str(args.preview)
    if doc is not None:
        doc.save(embed_target, compress=compression, also=files)
    else:
        write_files_atomic(files)
    for path in [*files, *([embed_target] if doc is not None else [])]:
        ui.info(str(path))
    return summary


def _distinct(args: argparse.Namespace, outputs: dict[str, Path | None]) -> None:
    """No output of bake-ramp is another output or one of its inputs (refused before any work)."""
    from ..common import check_outputs

    check_outputs({"-o": args.output, "--preview": args.preview, **outputs},
                   {"--from": getattr(args, "from_file", None), "--embed": getattr(args, "embed", None)})


_HATCH_OPTIONS = ("tones", "levels", "tiles")


def hatch_spec(args: argparse.Namespace) -> Any:
    """The :class:`toonprep.ramp.hatching.HatchSpec` the --hatching options describe (checked)."""
    from toonprep.ramp.hatching import HatchSpec, even_tones

    from ..common import parse_floats

    require(args.tones is None or args.levels is None, "give --tones or --levels, not both")
    if args.tones is not None:
        tones = parse_floats(args.tones, args.tones.count(",") + 1, "--tones")
    else:
        levels = 6 if args.levels is None else args.levels
        require(1 <= levels <= 16, f"--levels must be 1..16, got {levels}")
        tones = even_tones(levels)
    cross = args.cross_hatch.strip().lower()
    try:
        cross_tone = None if cross == "none" else float(cross)
    except ValueError:
        raise ToonprepError(f"--cross-hatch takes a tone or none, got {args.cross_hatch!r}") from None
    spec = HatchSpec(tones=tones, size=args.hatch_size, min_size=args.min_size, stroke_width=args.stroke_width,
                     stroke_length=args.stroke_length, angle=args.angle, angle_jitter=args.angle_jitter,
                     cross_hatch=cross_tone, cross_angle=args.cross_angle, seed=args.seed)
    spec.check()
    return spec


def _run_hatching(args: argparse.Namespace, ui: Any) -> dict[str, Any]:
    """bake-ramp --hatching: the TAM as an atlas + listing, or one PNG per level and mip."""
    from dataclasses import asdict

    import numpy as np

    from toonprep.gltf.atomic import write_files_atomic
    from toonprep.ramp.hatching import bake_tam, tam_atlas, tam_images
    from toonprep.ramp.png import encode_png

    require(args.output is not None, "--hatching needs -o OUTPUT.png")
    for option in _RAMP_OPTIONS + ("embed", "preview", "linear"):
        require(getattr(args, option) in (None, False), f"{_dashed(option)} does not apply to --hatching")
    require(args.listing is None or not args.tiles, "--listing goes with the atlas, not --tiles")
    _distinct(args, {"--listing": args.listing or args.output.with_suffix(".json")})
    spec = hatch_spec(args)
    tam = bake_tam(spec)
    atlas, listing = tam_atlas(tam)
    listing = {"image": args.output.name, **listing, "spec": asdict(spec)}

    def png(grey: np.ndarray) -> bytes:
        return encode_png(np.repeat(np.where(grey[..., None] > 0.5, 255, 0).astype(np.uint8), 3, axis=2))

    files: list[tuple[Path, bytes]] = []
    if args.tiles:
        for m, levels in enumerate(tam_images(tam)):
            for k, image in enumerate(levels):
                files.append((args.output.with_name(f"{args.output.stem}_t{k}_m{m}.png"), png(image)))
        listing.pop("image")
        for level in listing["levels"]:
            for tile in level["tiles"]:
                tile["image"] = files[tile["mip"] * len(spec.tones) + listing["levels"].index(level)][0].name
    else:
        files.append((args.output, png(atlas)))
    listing_path = args.listing or args.output.with_suffix(".json")
    files.append((listing_path, (json.dumps(listing, indent=2) + "\n").encode()))
    write_files_atomic(dict(files))  # everything is computed: only now write, all of them or none
    for path, _ in files:
        ui.info(str(path))
    return {"hatching": True, "tones": list(spec.tones), "coverage": tam.coverage.round(4).tolist(),
            "sizes": tam.sizes, "files": [str(path) for path, _ in files], "listing": str(listing_path)}


def _embed_target(args: argparse.Namespace) -> Path:
    """Where --embed writes (--embed-output, default IN.toon.glb beside IN), checked before any work."""
    source: Path = args.embed
    target = args.embed_output or source.with_name(source.stem + ".toon.glb")
    require(target.resolve() != source.resolve(), "--embed-output is the input: give another path")
    require(
        target.suffix.lower() in (".glb", ".gltf"), f"--embed-output must end in .glb or .gltf, not {target.name!r}"
    )
    return target


def _embed(args: argparse.Namespace, ui: Any) -> tuple[Any, dict[str, Any]]:
    """Load --embed and add the ramp to --material (the step bakes it again: the same bytes as the PNG)."""
    from toonprep.gltf import load
    from toonprep.steps import embed_ramp

    doc = load(args.embed, allow_outside=args.allow_external)
    for note in doc.notes:
        ui.warn(note)
    options = embed_ramp.Options(
        material=args.material, ramp=_ramp_table(args), width=args.width, height=args.height, linear=args.linear
    )
    return doc, embed_ramp.apply(doc, options)
