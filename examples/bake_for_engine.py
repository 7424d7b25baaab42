"""Bake outline normals the way lilToon-style shaders read them, add adjacency, and check the result.

    python examples/bake_for_engine.py [MODEL.glb] [-o OUT.glb]

Without MODEL the built-in demo robot is used.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from toonprep.demo import demo_document
from toonprep.geometry.tangents import from_tangent_space
from toonprep.gltf import load
from toonprep.steps import options_from_dict, step_module


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", nargs="?", type=Path)
    parser.add_argument("-o", "--output", type=Path, default=Path("baked.glb"))
    args = parser.parse_args()
    doc = load(args.model) if args.model else demo_document()

    bake = step_module("bake-outline-normals")
    report = bake.apply(doc, options_from_dict("bake-outline-normals", {"preset": "liltoon", "overwrite": True}))
    print(f"decode in the shader: {report['decode']}")
    adjacency = step_module("build-adjacency")
    adjacency.apply(doc, adjacency.Options())

    # Decode what was stored, as the engine will, and compare with the object-space outline normal.
    for prim in doc.primitives():
        color = prim.attribute("COLOR_0")
        tangent_space = color[:, :3] * 2.0 - 1.0
        outline = from_tangent_space(tangent_space, prim.normals, prim.attribute("TANGENT"))
        outline /= np.linalg.norm(outline, axis=1, keepdims=True)
        worst = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", outline, prim.normals), -1, 1))).max()
        print(f"{prim.label}: {prim.vertex_count} vertices, widest outline/lighting angle {worst:.1f} degrees")
    doc.save(args.output)
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
