"""Guilty-Gear-style face shading: ellipsoid normals on a head, a ramp in the material, before/after picture.

    python examples/guilty_gear_face.py [MODEL.glb --mesh NAME] [-o OUT_FOLDER]

Without MODEL the demo robot's head is used. The ellipsoid is fitted to the selected mesh; the edit fades out over
10% of the model's size past the selection's border so no hard line appears.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from toonprep.demo import demo_document
from toonprep.errors import ToonprepError
from toonprep.gltf import load, write_atomic
from toonprep.steps import options_from_dict, step_module


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", nargs="?", type=Path)
    parser.add_argument("--mesh", default="Head", help="mesh to give ellipsoid normals (default Head)")
    parser.add_argument("-o", "--output", type=Path, default=Path("guilty_gear"))
    args = parser.parse_args()
    out: Path = args.output
    before = load(args.model) if args.model else demo_document()
    before.save(out / "before.glb")
    doc = load(out / "before.glb")

    size = float(np.ptp(np.concatenate([p.positions for p in doc.primitives()]), axis=0).max())
    transfer = step_module("transfer-normals")
    options = options_from_dict("transfer-normals", {"proxy": "ellipsoid", "mesh": [args.mesh], "falloff": 0.1 * size})
    report = transfer.apply(doc, options)
    print(f"ellipsoid proxy: {report.get('proxy')}")
    material = doc.primitives()[0].material
    ramp = step_module("embed-ramp")
    if material is not None and material.get("name"):
        ramp.apply(doc, ramp.Options(material=material["name"], ramp={"preset": "soft-skin"}))
    doc.save(out / "after.glb")
    print(f"wrote {out / 'after.glb'}")
    try:
        from toonprep.preview.images import encode_png
        from toonprep.preview.renderer import RenderOptions
        from toonprep.preview.views import render_views

        views = render_views(
            [load(out / "before.glb"), load(out / "after.glb")],
            RenderOptions(size=(320, 360), bands=2, light_direction=(-0.7, 0.4, 0.6)),
            25.0,
            5.0,
        )
        write_atomic(out / "before_after.png", encode_png(views["image"]))
        print(f"wrote {out / 'before_after.png'}")
    except ToonprepError as err:
        print(f"no preview: {err}")


if __name__ == "__main__":
    main()
