"""toonprep bake-outline-normals: smoothed normals for inverted-hull outlines, in the channel an engine reads."""

from __future__ import annotations

import argparse
from typing import Any

NAME = "bake-outline-normals"
SUMMARY = "bake position-welded (seam-free) outline normals into an attribute, TANGENT, COLOR or TEXCOORD channel"
EXAMPLES = """
toonprep bake-outline-normals hero.glb                             # _OUTLINE_NORMAL, object space (three.js)
toonprep bake-outline-normals hero.glb --preset liltoon --overwrite # COLOR_0 rgb tangent space, alpha = width
toonprep bake-outline-normals hero.glb --preset unity-uv -o hero_uv.glb   # TEXCOORD_3 octahedral, tangent space
toonprep bake-outline-normals hero.glb --target color:1 --encoding unorm16 --width color.a
toonprep bake-outline-normals scan.glb --weld-tolerance 1e-4 --scope scene --json
"""

# Kept here (not imported from the step) so that --help needs no numpy.
_DECODE_HELP = (
    "decode: attribute/tangent float: n = value.xyz; color: n = rgb * 2 - 1 (unorm: rgb = c / 255 or c / 65535; "
    "the neutral value (0, 0, 1) is stored as (0.5, 0.5, 1)), alpha = width; uv octahedral: v = (e, 1 - |e.x| - "
    "|e.y|), if v.z < 0: v.xy = (1 - |v.yx|) * sign(v.xy), n = normalize(v), with e = uv (float) or uv * 2 - 1 "
    "(unorm16, uv = c / 65535); tangent space: n = T*n.x + B*n.y + N*n.z, T = normalize(TANGENT.xyz), "
    "B = cross(N, T) * TANGENT.w"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ..common import add_document_io

    add_document_io(parser)
    where = parser.add_argument_group("where the outline normal is stored")
    where.add_argument(
        "--preset",
        choices=("liltoon", "unity-uv", "tangent", "threejs"),
        help="engine convention: liltoon = COLOR_0 rgb tangent space unorm8, alpha = width (kept where it holds a "
        "width painted by toonprep paint or baked earlier, else 1); unity-uv = TEXCOORD_3 octahedral float, tangent "
        "space (adds missing lower TEXCOORD sets); tangent = TANGENT.xyz object space; threejs = _OUTLINE_NORMAL "
        "float object space (the default). Explicit options override the preset",
    )
    where.add_argument(
        "--target",
        metavar="TARGET",
        help="attribute (default, float VEC3 named by --name), tangent (TANGENT.xyz, w kept or 1), color[:N] "
        "(COLOR_N rgb, alpha = width), uv[:N] (TEXCOORD_N, octahedral)",
    )
    where.add_argument("--name", help="attribute name for --target attribute (default _OUTLINE_NORMAL; starts with _)")
    where.add_argument(
        "--space",
        choices=("object", "tangent"),
        help="object (default for attribute/tangent) or tangent, relative to the vertex's TANGENT frame (default "
        "for color/uv; without TANGENT one is generated MikkTSpace-style from NORMAL and TEXCOORD, or from NORMAL "
        "alone when there is no TEXCOORD, and written)",
    )
    where.add_argument(
        "--encoding",
        choices=("float", "unorm8", "unorm16", "octahedral"),
        help="attribute/tangent: float; color: unorm8 (default), unorm16, float; uv: octahedral (float, default), "
        "unorm16. " + _DECODE_HELP,
    )
    where.add_argument(
        "--width",
        metavar="SOURCE",
        help="outline-width mask for COLOR alpha: a number in [0, 1] (1 = full width), or a channel to copy: "
        "color.r, color:1.a, _WIDTH, _WIDTH.x (default: keep an alpha toonprep painted or baked, else the preset's "
        "width, else the channel's alpha, else 1)",
    )
    where.add_argument(
        "--overwrite",
        action="store_true",
        help="allow replacing a channel that holds data toonprep did not write (vertex colours, used UVs, TANGENT); "
        "the replaced data is kept in the file and comes back when the bake is redone to another target",
    )
    where.add_argument(
        "--next-free",
        action="store_true",
        help="when the COLOR/TEXCOORD target holds data, store in the next free set of that kind instead (and say "
        "so) rather than stop",
    )
    where.add_argument(
        "--fill-sets",
        action="store_true",
        default=None,
        help="allow color:N / uv:N beyond the next free set by adding the missing lower sets (COLOR white, TEXCOORD "
        "zero); without it such a target is refused (the unity-uv preset sets it)",
    )
    how = parser.add_argument_group("how the outline normal is computed")
    how.add_argument(
        "--scope",
        choices=("primitive", "mesh", "scene"),
        default="mesh",
        help="weld each primitive alone, all primitives of a mesh (default), or every mesh of the scene in world "
        "space (skinned meshes in bind pose)",
    )
    how.add_argument(
        "--weighting",
        choices=("angle", "area", "uniform"),
        default="angle",
        help="face-normal weights: corner angle (default, as Blender and MikkTSpace), triangle area, or 1",
    )
    how.add_argument(
        "--weld-tolerance",
        type=float,
        default=0.0,
        metavar="D",
        help="weld positions within D model units (never two corners of one triangle; default 0: bit-identical)",
    )
    how.add_argument(
        "--compensate",
        action="store_true",
        help="keep the hull width constant at hard edges and corners: push each vertex along the mitre of the faces "
        "at its position (where their offset planes meet), stored as the outline vector's direction and length "
        "(clamped to 4); attribute target only (threejs preset: its decode keeps the length)",
    )
    how.add_argument(
        "--no-morph-targets",
        action="store_true",
        help="do not write morph-target deltas of the channel (default: one per target that moves positions)",
    )


def run(args: argparse.Namespace, ui: Any) -> dict[str, Any]:
    from toonprep.steps import bake_outline_normals as step

    from ..common import load_document, output_path, save_document

    options = step.Options(
        preset=args.preset,
        target=args.target,
        name=args.name,
        space=args.space,
        encoding=args.encoding,
        width=args.width,
        scope=args.scope,
        weighting=args.weighting,
        weld_tolerance=args.weld_tolerance,
        morph_targets=not args.no_morph_targets,
        overwrite=args.overwrite,
        next_free=args.next_free,
        fill_sets=args.fill_sets,
        compensate=args.compensate,
    )
    step.plan_of(options)  # refuse bad options before reading the file
    output_path(args)
    doc = load_document(args, ui)
    report = step.apply(doc, options)
    for note in report["notes"]:
        ui.warn(note)
    for row in report["primitives"]:
        ui.detail(
            f"{row['label']}: {row['vertices']} vertices, {row['weld_groups']} weld groups, {row['changed']} changed "
            f"direction (largest {row['max_angle_deg']:.2f} deg), {row['morph_target_deltas']} morph deltas"
        )
        for note in row["notes"]:
            ui.info(f"{row['label']}: {note}")
    totals = report["totals"]
    ui.info(
        f"outline normals in {', '.join(report['channels'])} ({report['space']} space, {report['encoding']}) for "
        f"{totals['primitives']} primitive(s), {totals['vertices']} vertices, {totals['changed']} changed direction"
    )
    report["output"] = str(save_document(doc, args, ui))
    return report
