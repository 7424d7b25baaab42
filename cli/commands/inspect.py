"""toonprep inspect: what a file holds and what toonprep did to it."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

NAME = "inspect"
SUMMARY = "list scenes, meshes, primitives, attributes, skins, animations, materials and toonprep's recorded steps"
EXAMPLES = """
toonprep inspect hero.glb
toonprep inspect hero.toon.glb --json > report.json
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", metavar="FILE", type=Path, help="glTF (.glb/.gltf) or OBJ/PLY/STL/OFF file")
    parser.add_argument("--no-split", action="store_true", help="skip counting split vertices (faster on huge files)")
    parser.add_argument("--allow-external", action="store_true", help="allow URIs outside the asset's folder")


def run(args: argparse.Namespace, ui: Any) -> dict[str, Any]:
    from toonprep.inspection import inspect_document

    from ..common import load_document

    report = inspect_document(load_document(args, ui), split=not args.no_split)
    if not args.json:
        ui.info(format_report(args.input.name, report))
    return report


def format_report(name: str, report: dict[str, Any]) -> str:
    """The human-readable form of :func:`toonprep.inspection.inspect_document`'s dict."""
    lines = [
        f"{name}: glTF {report['asset'].get('version')} by {report['asset'].get('generator', 'unknown')}",
        f"  {report['scenes']} scene(s), {report['nodes']} node(s), {report['mesh_instances']} mesh instance(s)",
    ]
    for mesh in report["meshes"]:
        lines.append(f"  mesh {mesh['index']} {mesh['name'] or ''}".rstrip())
        for p in mesh["primitives"]:
            tris = f", {p['triangles']} triangles" if "triangles" in p else ""
            lines.append(
                f"    primitive {p['index']}: {p['mode']}, {p['vertices']} vertices{tris}, material {p['material']}"
            )
            lines.append("      " + ", ".join(f"{k} ({v})" for k, v in p["attributes"].items()))
            if p["morph_targets"]:
                lines.append(f"      {p['morph_targets']} morph target(s)")
            if "split_vertices" in p:
                s = p["split_vertices"]
                lines.append(
                    f"      split vertices: {s['split']} (normal-split {s['normal_split']}, UV-only {s['uv_only']})"
                )
            if p.get("non_finite_positions"):
                lines.append(f"      WARNING: {p['non_finite_positions']} NaN/Inf positions")
            if p.get("toonprep"):
                lines.append(f"      toonprep: {', '.join(p['toonprep'])}")
    for key in ("skins", "animations"):
        for item in report[key]:
            lines.append(f"  {key[:-1]} {item['index']} {item['name'] or ''}".rstrip())
    lines.append(f"  materials: {', '.join(str(m) for m in report['materials']) or 'none'}")
    lines.append(f"  textures: {report['textures']}, images: {report['images']}")
    if report["extensions_used"]:
        lines.append(f"  extensions: {', '.join(report['extensions_used'])}")
    for step in report["toonprep_steps"]:
        lines.append(f"  toonprep step: {step['name']} {step.get('options', {})}")
    return "\n".join(lines)
