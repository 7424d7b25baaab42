"""toonprep extract-edges: feature edges (creases, borders, material boundaries, seams) as glTF LINES."""

from __future__ import annotations

import argparse
from typing import Any

NAME = "extract-edges"
SUMMARY = "write crease, border, material, seam and non-manifold edges as LINES primitives in child nodes"
EXAMPLES = """
toonprep extract-edges hero.glb                          # creases above 60 deg, borders, material edges
toonprep extract-edges hero.glb --crease-angle 35 -o hero_lines.glb
toonprep extract-edges hero.glb --types crease,seam --json
toonprep extract-edges scan.glb --types non-manifold,border --weld-tolerance 1e-5
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ..common import add_document_io

    add_document_io(parser)
    parser.add_argument(
        "--types",
        default="crease,border,material",
        metavar="LIST",
        help="comma-separated kinds: crease, border, material, seam, non-manifold (default crease,border,material)",
    )
    parser.add_argument(
        "--crease-angle",
        type=float,
        default=60.0,
        metavar="DEG",
        help="a crease is an edge whose two face normals differ by more than DEG degrees (default 60; flat is 0, "
        "a cube edge 90; the angle between normals as in three.js, not between faces as in Blender Freestyle)",
    )
    parser.add_argument(
        "--weld-tolerance",
        type=float,
        default=0.0,
        metavar="D",
        help="positions within D (model units) are one position (default 0: exact)",
    )
    parser.add_argument("--uv", default="TEXCOORD_0", metavar="ATTR", help="UV attribute for seams (TEXCOORD_0)")


def run(args: argparse.Namespace, ui: Any) -> dict[str, Any]:
    from toonprep.steps import extract_edges as step

    from ..common import load_document, output_path, save_document

    options = step.Options(
        types=step.edge_kinds(args.types),
        crease_angle=args.crease_angle,
        weld_tolerance=args.weld_tolerance,
        uv=args.uv,
    )
    output_path(args)  # refuse a bad -o/--in-place before any work
    doc = load_document(args, ui)
    report = step.apply(doc, options)
    for row in report["meshes"]:
        counts = ", ".join(f"{row[kind]} {kind.replace('_', '-')}" for kind in options.types)
        ui.detail(f"mesh {row['mesh']} {row['name'] or ''}: {counts}".replace("  ", " "))
    totals = ", ".join(f"{count} {kind.replace('_', '-')}" for kind, count in report["totals"].items())
    ui.info(f"edges of {len(report['meshes'])} mesh(es): {totals}")
    report["output"] = str(save_document(doc, args, ui))
    return report
