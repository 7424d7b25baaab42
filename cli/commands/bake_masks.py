"""toonprep bake-masks: Guilty-Gear vertex-colour masks (shadow-threshold offset, outline width) in a COLOR set."""

from __future__ import annotations

import argparse
from typing import Any

NAME = "bake-masks"
SUMMARY = "bake a shadow-threshold offset (ambient occlusion) and an outline-width mask into COLOR_N components"
EXAMPLES = """
toonprep bake-masks hero.glb --shadow-offset ao --outline-width curvature       # COLOR_0 R offset, A width
toonprep bake-masks hero.glb --preset guilty-gear --shadow-offset ao --rays 128 --max-distance 0.05
toonprep bake-masks hero.glb --outline-width thickness --width-range 0.3:1 --width-channel color:1.a
toonprep bake-masks hero.glb --shadow-offset ao --overwrite   # also over painted vertices and real colours
"""


def _range(text: str) -> tuple[float, float]:
    lo, sep, hi = text.partition(":")
    try:
        return float(lo), float(hi if sep else lo)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO:HI, got {text!r}") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ..common import add_document_io

    add_document_io(parser)
    what = parser.add_argument_group("what is baked")
    what.add_argument("--shadow-offset", choices=("ao",),
                      help="ao: ambient occlusion o as the threshold offset 0.5 - 0.5 * strength * o (0.5 neutral; "
                      "shaders light with N.L + (2 * offset - 1))")
    what.add_argument("--outline-width", choices=("curvature", "thickness", "ao"),
                      help="outline-width mask: thin where the principal curvature (libigl) is high, where the "
                      "shape is thin (inward rays), or where it is occluded; spans --width-range")
    what.add_argument("--rays", type=int, default=64, metavar="N", help="rays per vertex (default 64)")
    what.add_argument("--max-distance", type=float, metavar="D",
                      help="occlusion range in model units (default a quarter of the mesh's bounding diagonal)")
    what.add_argument("--offset-strength", type=float, default=1.0, metavar="S",
                      help="how far full occlusion moves the offset below 0.5, in [0, 1] (default 1: down to 0)")
    what.add_argument("--width-range", type=_range, default=(0.2, 1.0), metavar="LO:HI",
                      help="the width mask's range within [0, 1] (default 0.2:1)")
    what.add_argument("--curvature-radius", type=int, default=5, metavar="RINGS",
                      help="rings of neighbours libigl fits the curvature over (default 5)")
    what.add_argument("--thickness-cone", type=float, default=30.0, metavar="DEG",
                      help="half-angle of the inward thickness rays (default 30)")
    what.add_argument("--seed", type=int, default=0, help="seed of the ray pattern's rotations (default 0)")
    where = parser.add_argument_group("where it is stored")
    where.add_argument("--preset", choices=("guilty-gear",),
                       help="guilty-gear: COLOR_0 R = offset, A = width (also the default)")
    where.add_argument("--offset-channel", metavar="color[:N].c", help="component for the offset (default color:0.r)")
    where.add_argument("--width-channel", metavar="color[:N].c", help="component for the width (default color:0.a)")
    where.add_argument("--encoding", choices=("unorm8", "unorm16", "float"), default="unorm8",
                       help="of a COLOR set the bake creates (an existing set keeps its own; default unorm8)")
    where.add_argument("--overwrite", action="store_true",
                       help="write components that hold data (vertex colours, masks paint painted) and re-bake "
                       "vertices painted since the last bake; the set as it was is kept in the file")


def run(args: argparse.Namespace, ui: Any) -> dict[str, Any]:
    from toonprep.steps import bake_masks as step

    from ..common import load_document, output_path, save_document

    options = step.Options(
        shadow_offset=args.shadow_offset, outline_width=args.outline_width, preset=args.preset,
        offset_channel=args.offset_channel, width_channel=args.width_channel, rays=args.rays,
        max_distance=args.max_distance, offset_strength=args.offset_strength, width_range=args.width_range,
        curvature_radius=args.curvature_radius, thickness_cone=args.thickness_cone, seed=args.seed,
        encoding=args.encoding, overwrite=args.overwrite,
    )
    step.plan_of(options)  # refuse bad options before reading the file
    output_path(args)
    doc = load_document(args, ui)
    report = step.apply(doc, options)
    for row in report["primitives"]:
        parts = [f"{mask} ({row[mask]['component']}) {row[mask]['min']:.2f}..{row[mask]['max']:.2f}"
                 for mask in ("offset", "width") if mask in row]
        ui.detail(f"{row['label']}: {row['vertices']} vertices, {', '.join(parts)}"
                  + (f", {row['kept_painted']} painted vertices kept" if row["kept_painted"] else ""))
    totals = report["totals"]
    masks = ", ".join(f"{mask} in {report['channel']}.{c}" for mask, c in report["components"].items())
    ui.info(f"{masks} for {totals['primitives']} primitive(s), {totals['vertices']} vertices"
            + (f"; {totals['kept_painted']} painted vertices kept (--overwrite re-bakes them)"
               if totals["kept_painted"] else ""))
    report["output"] = str(save_document(doc, args, ui))
    return report
