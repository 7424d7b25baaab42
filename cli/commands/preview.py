"""toonprep preview: render the toon result offscreen with the shaders in shaders/ (PNG, turntable GIF, compare)."""

from __future__ import annotations

import argparse
import re
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from toonprep.errors import ToonprepError, require

if TYPE_CHECKING:

    from toonprep.preview.renderer import RenderOptions

NAME = "preview"
SUMMARY = "render the toon-shaded model offscreen (OpenGL via EGL) to a PNG, a turntable GIF or a before/after pair"
EXAMPLES = """
toonprep preview hero.toon.glb -o hero.png
toonprep preview hero.glb --compare hero.toon.glb -o before_after.png      # same camera, side by side
toonprep preview hero.toon.glb --turntable 36 --gif hero.gif --size 400x400
toonprep preview hero.toon.glb --outline hull,geometry --spec --rim --bands 4 -o hero.png
toonprep preview hero.toon.glb --ramp skin_ramp.png --camera 45,15 --light 0.3,1,0.4 -o hero.png
toonprep preview hero.toon.glb --outline-source normal -o raw_hull.png      # the hull from the lighting normals
toonprep preview hero.toon.glb --normals --outline none -o normals.png
toonprep preview fox.glb --pose Run:0.4 -o fox_run.png
"""

OUTLINES = ("hull", "geometry", "screen", "none")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", metavar="INPUT", type=Path, help="glTF (.glb/.gltf) or OBJ/PLY/STL/OFF file")
    parser.add_argument("-o", "--output", type=Path, help="PNG to write (default: INPUT's stem + .preview.png beside "
                                                          "it, unless only --gif is asked for)")
    parser.add_argument("--allow-external", action="store_true", help="allow URIs outside the asset's folder")

    view = parser.add_argument_group("view")
    view.add_argument("--size", default="768x768", metavar="WxH", help="image size in pixels (default 768x768)")
    view.add_argument("--camera", default="30,20", metavar="AZ,EL[,DIST]",
                      help="azimuth and elevation in degrees (azimuth 0 looks at the model's front, +Z; elevation "
                           "90 looks down) and optional distance in world units (default 30,20, auto-framed)")
    view.add_argument("--fov", type=float, default=35.0, metavar="DEG", help="vertical field of view (default 35)")
    view.add_argument("--background", default="#ffffff", metavar="COLOUR",
                      help="#rgb, #rrggbb, #rrggbbaa, r,g,b[,a] (sRGB floats 0..1) or transparent (default #ffffff)")
    view.add_argument("--samples", default="auto", metavar="N|auto",
                      help="MSAA samples, 0 = none; auto (default): 4, or 0 when the model has more than one "
                           "triangle per two pixels of the image (llvmpipe's MSAA costs per triangle drawn)")
    view.add_argument("--pose", metavar="ANIM:T",
                      help="sample animation ANIM (index or name) at T seconds instead of the bind pose")

    shading = parser.add_argument_group("shading")
    shading.add_argument("--light", default="0.4,0.75,0.55", metavar="X,Y,Z",
                         help="world-space direction toward the light (default 0.4,0.75,0.55)")
    shading.add_argument("--bands", type=int, default=3, metavar="N",
                         help="diffuse bands, ceil(I*N)/N over the ambient floor; 0 = smooth (default 3)")
    shading.add_argument("--ambient", type=float, default=0.12, metavar="A", help="ambient floor (default 0.12)")
    shading.add_argument("--ramp", metavar="FILE|embedded",
                         help="ramp PNG for every material, or 'embedded': each material's ramp from embed-ramp")
    shading.add_argument("--ramp-indexing", choices=("lambert", "half-lambert"), default="half-lambert",
                         help="--ramp FILE: the lighting term the ramp is read with (default half-lambert)")
    shading.add_argument("--ramp-scale", type=float, default=1.0, metavar="K",
                         help="--ramp FILE: factor applied to the lookup (2 for a TF2-style lightwarp; default 1)")
    shading.add_argument("--spec", action="store_true", help="hard specular step(0.5, pow(N.H, 48))")
    shading.add_argument("--rim", action="store_true", help="Fresnel rim smoothstep(0.55, 1, 1 - N.V)")
    add_style_arguments(shading)

    outline = parser.add_argument_group("outlines")
    outline.add_argument("--outline", default="hull", metavar="MODES",
                         help="hull, geometry, screen, several joined by commas, or none (default hull)")
    outline.add_argument("--outline-source", default="auto", metavar="SOURCE",
                         help="what the hull follows: auto (what bake-outline-normals recorded), normal (the "
                              "lighting normals) or a channel _OUTLINE_NORMAL, TANGENT, COLOR_n, TEXCOORD_n "
                              "with optional :object or :tangent (default auto)")
    outline.add_argument("--outline-width", type=float, default=2.0, metavar="W",
                         help="hull and silhouette width in pixels (default 2)")
    outline.add_argument("--outline-world-width", type=float, metavar="W",
                         help="hull width in world units instead of pixels (it then thins with distance)")
    outline.add_argument("--outline-distance-scaling", metavar="D,KMIN,KMAX",
                         help="hull width times clamp(distance / D, KMIN, KMAX) (distance from the camera in world "
                              "units; keeps world-width outlines visible far away)")
    outline.add_argument("--outline-color", default="#120e17", metavar="COLOUR", help="outline colour (#120e17)")
    outline.add_argument("--edge-operator", choices=("sobel", "roberts"), default="sobel",
                         help="screen-space edges: gradient operator (default sobel)")
    outline.add_argument("--edge-thresholds", default="0.05,0.5", metavar="DEPTH,NORMAL",
                         help="screen-space edges: relative depth and normal-difference thresholds (0.05,0.5)")

    output = parser.add_argument_group("more pictures")
    output.add_argument("--compare", type=Path, metavar="OTHER",
                        help="render OTHER beside INPUT with the same camera (INPUT left, OTHER right)")
    output.add_argument("--label", action="store_true",
                        help="write each panel's file name and outline source in its corner (as toonprep view)")
    output.add_argument("--turntable", type=int, metavar="N", help="N frames around the model (needs --gif)")
    output.add_argument("--gif", type=Path, metavar="OUT.gif", help="write the turntable here")
    output.add_argument("--frame-ms", type=int, default=80, metavar="MS", help="turntable frame time (default 80)")
    output.add_argument("--normals", nargs="?", const="outline", choices=("outline", "normal"),
                        help="draw normals as short lines: outline (what the hull follows; the default) or normal")
    output.add_argument("--normals-length", type=float, metavar="L",
                        help="line length in world units (default 5%% of the model's bounding radius)")


def add_style_arguments(group: argparse._ArgumentGroup, cycle_key: str | None = None) -> None:
    """The style options (--style and what hatching and dither read), shared by preview and the view window;
    ``cycle_key`` names the window's key that cycles the style."""
    cycles = f"; {cycle_key} cycles them" if cycle_key else ""
    group.add_argument("--style", choices=("toon", "hatching", "dither"), default="toon",
                       help=f"toon (bands), hatching (a tonal art map read by the shade) or dither (1-bit){cycles}")
    group.add_argument("--dither", choices=("bayer", "blue-noise"), default="bayer",
                       help="--style dither: threshold map, ordered 8x8 Bayer or 64x64 blue noise (default bayer)")
    group.add_argument("--tam", type=Path, metavar="TAM.json",
                       help="--style hatching: the listing bake-ramp --hatching wrote (default: its default TAM)")
    group.add_argument("--hatch-scale", type=float, default=256.0, metavar="PX",
                       help="--style hatching: screen pixels one TAM tile spans (default 256)")
    group.add_argument("--hatch-uv", type=float, metavar="TILES",
                       help="--style hatching: map the TAM by the mesh's TEXCOORD, TILES per UV unit")
    group.add_argument("--ink-color", default="#120e17", metavar="COLOUR", help="hatching/dither ink (#120e17)")
    group.add_argument("--paper-color", default="#ffffff", metavar="COLOUR", help="dither paper (#ffffff)")


def parse_size(text: str) -> tuple[int, int]:
    """``"WxH"`` -> (W, H), each 1..16384."""
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    require(match is not None, f"--size must be WxH in pixels, e.g. 768x768, got {text!r}")
    width, height = int(match.group(1)), int(match.group(2))
    require(1 <= width <= 16384 and 1 <= height <= 16384, f"--size must be 1..16384 pixels a side, got {text!r}")
    return width, height


def parse_rgba(text: str, what: str) -> tuple[float, float, float, float]:
    """A display (sRGB) colour with alpha: #rgb, #rrggbb, #rrggbbaa, r,g,b[,a] floats in 0..1, or transparent."""
    text = text.strip()
    if text.lower() == "transparent":
        return 1.0, 1.0, 1.0, 0.0
    match = re.fullmatch(r"#([0-9a-fA-F]{3}|[0-9a-fA-F]{6}|[0-9a-fA-F]{8})", text)
    if match:
        digits = match.group(1)
        if len(digits) == 3:
            digits = "".join(d * 2 for d in digits)
        values = [int(digits[i : i + 2], 16) / 255.0 for i in range(0, len(digits), 2)]
    else:
        try:
            values = [float(v) for v in text.split(",")]
        except ValueError:
            values = []
        if len(values) not in (3, 4) or not all(0.0 <= v <= 1.0 for v in values):
            raise ToonprepError(f"{what} must be #rgb, #rrggbb, #rrggbbaa, r,g,b[,a] in 0..1 or transparent, "
                                f"got {text!r}")
    return tuple(values + [1.0] * (4 - len(values)))  # type: ignore[return-value]


def parse_outlines(text: str) -> tuple[str, ...]:
    """``--outline`` value -> the renderer's outline modes."""
    modes = tuple(m.strip() for m in text.split(",") if m.strip())
    unknown = [m for m in modes if m not in OUTLINES]
    require(bool(modes) and not unknown, f"--outline takes {', '.join(OUTLINES)} (comma-separated), got {text!r}")
    require("none" not in modes or len(modes) == 1, "--outline none cannot be combined with other modes")
    return () if modes == ("none",) else modes


def render_options(args: argparse.Namespace) -> RenderOptions:
    """The renderer options the command-line arguments ask for (the ramp file is read here too)."""
    from toonprep.preview.renderer import Ramp, RenderOptions

    from ..common import parse_floats

    ramp = None
    if args.ramp is not None and args.ramp != "embedded":
        from toonprep.preview.images import decode_ramp

        require(args.ramp_scale > 0, f"--ramp-scale must be positive, got {args.ramp_scale}")
        path = Path(args.ramp)
        require(path.is_file(), f"ramp file {path} not found")
        try:
            pixels = decode_ramp(path.read_bytes())
        except ToonprepError:
            raise ToonprepError(f"--ramp {str(path)!r} is not an image toonprep can read (a PNG ramp)") from None
        ramp = Ramp(pixels, half_lambert=args.ramp_indexing == "half-lambert", scale=args.ramp_scale)
    depth_threshold, normal_threshold = parse_floats(args.edge_thresholds, 2, "--edge-thresholds")
    scaling = None
    if args.outline_distance_scaling is not None:
        scaling = parse_floats(args.outline_distance_scaling, 3, "--outline-distance-scaling")
        require(scaling[0] > 0 and 0 <= scaling[1] <= scaling[2],
                "--outline-distance-scaling needs D > 0 and 0 <= KMIN <= KMAX")
    world_width = args.outline_world_width
    require(args.outline_width > 0 and (world_width is None or world_width > 0), "outline widths must be positive")
    require(args.bands >= 0, f"--bands must be >= 0, got {args.bands}")
    require(0.0 <= args.ambient <= 1.0, f"--ambient must be in 0..1, got {args.ambient}")
    samples = None if args.samples == "auto" else _int_or_none(args.samples)
    require(args.samples == "auto" or (samples is not None and samples >= 0),
            f"--samples must be auto or a whole number >= 0, got {args.samples!r}")
    require(args.normals_length is None or args.normals_length > 0, "--normals-length must be positive")
    style = _style_options(args)
    return RenderOptions(**style,
        size=parse_size(args.size),
        background=parse_rgba(args.background, "--background"),
        light_direction=parse_floats(args.light, 3, "--light"),
        bands=args.bands,
        ambient=args.ambient,
        ramp=ramp,
        specular=args.spec,
        rim=args.rim,
        outlines=parse_outlines(args.outline),
        outline_color=parse_rgba(args.outline_color, "--outline-color"),
        outline_width=world_width if world_width is not None else args.outline_width,
        outline_width_space="world" if world_width is not None else "screen",
        outline_distance_scaling=scaling,
        silhouette_width=args.outline_width,
        edge_operator=args.edge_operator,
        edge_depth_threshold=depth_threshold,
        edge_normal_threshold=normal_threshold,
        samples=samples,
        normals=args.normals or "none",
        normals_length=args.normals_length,
    )


def _style_options(args: argparse.Namespace) -> dict[str, Any]:
    """RenderOptions fields of --style and its options (the TAM baked from --tam's recorded spec)."""
    require(args.tam is None or args.style == "hatching", "--tam goes with --style hatching")
    require(args.hatch_scale > 0 and (args.hatch_uv is None or args.hatch_uv > 0), "hatch scales must be positive")
    tam = None
    if args.tam is not None:
        import json

        from toonprep.ramp.hatching import bake_tam, spec_from_listing

        try:
            listing = json.loads(args.tam.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            raise ToonprepError(f"cannot read the TAM listing {args.tam}: {err}") from None
        tam = bake_tam(spec_from_listing(listing, f"{args.tam}: "))
    return dict(style=args.style, dither=args.dither, hatching=tam, hatch_tile_pixels=args.hatch_scale,
                hatch_uv_scale=args.hatch_uv, ink_color=parse_rgba(args.ink_color, "--ink-color")[:3],
                paper_color=parse_rgba(args.paper_color, "--paper-color")[:3])


def _int_or_none(text: str) -> int | None:
    try:
        return int(text)
    except ValueError:
        return None


def run(args: argparse.Namespace, ui: Any) -> dict[str, Any]:
    from toonprep.gltf import load
    from toonprep.gltf.atomic import write_files_atomic
    from toonprep.preview.images import encode_gif, encode_png
    from toonprep.preview.views import render_views

    from ..common import check_outputs, load_document, parse_floats

    require((args.turntable is None) == (args.gif is None), "--turntable N and --gif OUT.gif go together")
    require(args.turntable is None or 1 <= args.turntable <= 720, "--turntable needs 1..720 frames")
    require(args.frame_ms > 0, f"--frame-ms must be positive, got {args.frame_ms}")
    camera = parse_floats(args.camera, 3 if args.camera.count(",") == 2 else 2, "--camera AZ,EL[,DIST]")
    require(0.0 < args.fov < 180.0, f"--fov must be between 0 and 180 degrees, got {args.fov}")
    output = args.output
    if output is None and args.gif is None:
        output = args.input.with_name(args.input.stem + ".preview.png")
    require(output is None or output.suffix.lower() == ".png", f"-o must be a .png file, not {str(output)!r}")
    require(args.gif is None or args.gif.suffix.lower() == ".gif", f"--gif must be a .gif file, not {str(args.gif)!r}")
    check_outputs({"-o": output, "--gif": args.gif}, {"INPUT": args.input, "--compare": args.compare,
                                                       "--ramp": Path(args.ramp) if args.ramp else None,
                                                       "--tam": args.tam})
    options = render_options(args)
    start = time.perf_counter()
    documents = [load_document(args, ui)]
    if args.compare is not None:
        documents.append(load(args.compare, allow_outside=args.allow_external))
    views = render_views(
        documents, options, camera[0], camera[1], camera[2] if len(camera) == 3 else None, args.fov,
        args.turntable or 0, args.outline_source, args.ramp == "embedded", args.pose,
        names=[p.name for p in (args.input, args.compare) if p is not None] if args.label else None,
    )
    for note in views["notes"]:
        ui.warn(note)
    summary: dict[str, Any] = {
        "input": str(args.input),
        "compare": str(args.compare) if args.compare is not None else None,
        "size": list(views["image"].shape[1::-1]),
        "camera": views["camera"],
        "renderer": views["renderer"],
        "primitives": views["rows"][0],
    }
    if args.compare is not None:
        summary["compare_primitives"] = views["rows"][1]
    files: dict[Path, bytes] = {}  # every picture encoded, then written all together or none
    if output is not None:
        files[output] = encode_png(views["image"])
        summary["output"] = str(output)
    if args.gif is not None:
        files[args.gif] = encode_gif(views["frames"], args.frame_ms)
        summary["gif"] = str(args.gif)
        summary["frames"] = len(views["frames"])
    write_files_atomic(files)
    if output is not None:
        ui.info(str(output))
    if args.gif is not None:
        ui.info(f"{args.gif} ({len(views['frames'])} frames)")
    summary["seconds"] = round(time.perf_counter() - start, 3)
    return summary
