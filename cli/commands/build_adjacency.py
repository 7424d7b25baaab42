"""toonprep build-adjacency: triangle-adjacency index buffers for geometry-shader silhouettes."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

NAME = "build-adjacency"
SUMMARY = "add a triangles-with-adjacency index buffer (6 indices per triangle) to every triangle primitive"
EXAMPLES = """
toonprep build-adjacency hero.glb                        # writes hero.toon.glb
toonprep build-adjacency hero.glb --border repeat -o hero_adj.glb
toonprep build-adjacency scan.glb --weld-tolerance 1e-5 --ignore-winding
toonprep build-adjacency hero.glb --sidecar build/adjacency --no-embed   # raw .u32 files + manifest only
toonprep build-adjacency hero.glb --sidecar build/adjacency --overwrite   # replace the sidecar files of a last run
toonprep build-adjacency hero.glb --json > adjacency_report.json
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ..common import add_document_io

    add_document_io(parser)
    parser.add_argument(
        "--border",
        choices=("opposite", "repeat"),
        default="opposite",
        help="what an edge without a neighbour holds: the triangle's own opposite vertex (DirectXMesh, default) "
        "or the edge's start vertex (meshoptimizer)",
    )
    parser.add_argument(
        "--weld-tolerance",
        type=float,
        default=0.0,
        metavar="D",
        help="positions within D (model units) are one position when finding neighbours (default 0: exact)",
    )
    parser.add_argument(
        "--ignore-winding",
        action="store_true",
        help="also pair triangles that run a shared edge in the same direction (they are counted either way)",
    )
    parser.add_argument(
        "--sidecar",
        type=Path,
        metavar="DIR",
        help="also write one raw little-endian .u32 file per primitive and a JSON manifest into DIR",
    )
    parser.add_argument(
        "--no-embed",
        action="store_true",
        help="with --sidecar: write only the sidecar files, no glTF output",
    )
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="with --sidecar: replace sidecar files that already exist in DIR (without it that is refused)",
    )


def run(args: argparse.Namespace, ui: Any) -> dict[str, Any]:
    from toonprep.errors import require
    from toonprep.gltf.atomic import Outputs, write_files_atomic
    from toonprep.steps import build_adjacency as step

    from ..common import load_document, output_path, save_document

    require(not args.no_embed or args.sidecar is not None, "--no-embed needs --sidecar DIR")
    require(not args.overwrite or args.sidecar is not None, "--overwrite goes with --sidecar DIR")
    if not args.no_embed:
        output_path(args)  # refuse a bad -o/--in-place before any work
    if args.sidecar is not None:
        require(not args.sidecar.exists() or args.sidecar.is_dir(), f"--sidecar {str(args.sidecar)!r} is not a folder")
        _check_sidecar([args.sidecar / f"{args.input.stem}.adjacency.json"], args.overwrite)  # before any work
    options = step.Options(border=args.border, weld_tolerance=args.weld_tolerance, ignore_winding=args.ignore_winding)
    doc = load_document(args, ui)
    results, report = step.build(doc, options, embed=not args.no_embed)
    for row in report["primitives"]:
        ui.detail(
            f"{row['label']}: {row['triangles']} triangles, {row['border_edges']} border edges, "
            f"{row['non_manifold_edges']} non-manifold edges, {row['inconsistent_windings']} inconsistent windings, "
            f"{row['degenerate_triangles']} degenerate triangles"
        )
    totals = report["totals"]
    ui.info(
        f"adjacency for {len(results)} primitive(s), {totals['triangles']} triangles: "
        f"{totals['border_edges']} border edges, {totals['non_manifold_edges']} non-manifold edges, "
        f"{totals['inconsistent_windings']} inconsistent windings, "
        f"{totals['degenerate_triangles']} degenerate triangles"
    )
    sidecar = Outputs(others="the glTF output")
    if args.sidecar is not None:
        for name, data in step.sidecar_files(results, options, args.input.stem).items():
            sidecar.add(args.sidecar / name, data, "--sidecar")
        _check_sidecar(list(sidecar), args.overwrite)
        report["sidecar"] = [str(path) for path in sidecar]
        ui.info(f"{len(sidecar) - 1} adjacency buffer(s) and {args.input.stem}.adjacency.json in {args.sidecar}")
    if args.no_embed:
        write_files_atomic(sidecar)
    else:  # the sidecar files and the glTF output together: all of them or none
        report["output"] = str(save_document(doc, args, ui, also=sidecar))
    return report


def _check_sidecar(paths: list[Path], overwrite: bool) -> None:
    """Refuse to replace an existing sidecar file unless ``--overwrite``."""
    from toonprep.errors import ToonprepError

    for path in paths:
        if path.is_dir():
            raise ToonprepError(f"cannot write sidecar file {str(path)!r}: it is a folder")
    existing = [path for path in paths if path.exists()]
    if existing and not overwrite:
        more = f" (and {len(existing) - 1} more)" if len(existing) > 1 else ""
        raise ToonprepError(f"sidecar file {str(existing[0])!r}{more} exists: give --overwrite to replace it")
