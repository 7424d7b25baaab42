"""toonprep demo: build the built-in example model and run toonprep's main job on it (no input file needed)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

NAME = "demo"
SUMMARY = "build the built-in toon robot, bake outline normals and adjacency, render before/after previews"
EXAMPLES = """
toonprep demo                 # writes toonprep-demo/ in the current folder
toonprep demo -o /tmp/demo --json
toonprep demo --no-preview    # without OpenGL: model, bake and inspect only
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-o", "--output", type=Path, default=Path("toonprep-demo"), help="output folder")
    parser.add_argument("--no-preview", action="store_true", help="skip the rendered pictures")


def run(args: argparse.Namespace, ui: Any) -> dict[str, Any]:
    from toonprep.demo import DEMO_PIPELINE, demo_document
    from toonprep.errors import ToonprepError
    from toonprep.gltf import load, write_atomic
    from toonprep.inspection import inspect_document
    from toonprep.pipeline import apply_steps, pipeline_from_dict

    out: Path = args.output
    raw, baked = out / "robot.glb", out / "robot.toon.glb"
    demo_document().save(raw)
    ui.info(f"built {raw}: a toon robot with hard edges (split normals) and a UV seam")
    doc = load(raw)
    reports = apply_steps(doc, pipeline_from_dict(DEMO_PIPELINE, "demo pipeline"))
    doc.save(baked)
    outline = reports[0]["report"]["totals"]
    ui.info(
        f"baked {baked}: outline normals for {outline['vertices']} vertices "
        f"({outline['changed']} moved off their lighting normal) + triangle adjacency"
    )
    summary: dict[str, Any] = {"model": str(raw), "baked": str(baked), "steps": reports, "pictures": {}}
    if not args.no_preview:
        try:
            summary["pictures"] = _pictures(raw, baked, out, write_atomic)
            for path in summary["pictures"].values():
                ui.info(f"rendered {path}")
        except ToonprepError as err:  # no OpenGL here: the rest of the demo still stands
            ui.warn(f"previews skipped: {err}")
    summary["inspect"] = inspect_document(load(baked))
    return summary


def _pictures(raw: Path, baked: Path, out: Path, write_atomic: Any) -> dict[str, str]:
    """before_after.png (hull outline from the raw normals vs the baked outline normals) and turntable.gif."""
    from toonprep.gltf import load
    from toonprep.preview.images import encode_gif, encode_png
    from toonprep.preview.renderer import RenderOptions
    from toonprep.preview.views import render_views

    options = RenderOptions(size=(360, 400), outline_width=6.0, bands=3, specular=True, rim=True)
    pair = render_views([load(raw), load(baked)], options, azimuth=40.0, elevation=28.0,
                        names=[raw.name, baked.name])  # each panel says its file and outline source
    turn = render_views([load(baked)], RenderOptions(size=(240, 270), outline_width=4.0, bands=3), frames=24)
    pictures = {"before_after": out / "before_after.png", "turntable": out / "turntable.gif"}
    write_atomic(pictures["before_after"], encode_png(pair["image"]))
    write_atomic(pictures["turntable"], encode_gif(turn["frames"]))
    return {name: str(path) for name, path in pictures.items()}
