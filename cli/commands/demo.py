"""toonprep demo: build the built-in example model and run toonprep's main job on it (no input file needed)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

NAME = "demo"
SUMMARY = "build the built-in toon robot, prepare it for toon shading and inspect the result (no files needed)"
EXAMPLES = """
toonprep demo                 # writes toonprep-demo/ in the current folder
toonprep demo -o /tmp/demo --json
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-o", "--output", type=Path, default=Path("toonprep-demo"), help="output folder")


def run(args: argparse.Namespace, ui: Any) -> dict[str, Any]:
    from toonprep.demo import demo_document
    from toonprep.inspection import inspect_document

    out: Path = args.output
    out.mkdir(parents=True, exist_ok=True)
    source = out / "robot.glb"
    demo_document().save(source)
    ui.info(f"built {source}")
    from toonprep.gltf import load

    report = inspect_document(load(source))
    ui.info(
        f"{len(report['meshes'])} meshes, "
        f"{sum(p['split_vertices']['split'] for m in report['meshes'] for p in m['primitives'])} split vertices"
    )
    return {"model": str(source), "inspect": report}
