"""How input.glb and the old_*.glb files were made: run once with toonprep at commit 1afaf27 (the last version
that kept a channel a bake replaced as an accessor only its record names, ``{"accessor": i, "channel": ...,
"position": k}``, morph deltas with ``"target": t``), from the repository root:

    mkdir -p /tmp/old && git archive 1afaf27 toonprep cli | tar -x -C /tmp/old && ln -s cli /tmp/old/toonprep_cli
    PYTHONPATH=/tmp/old python3 tests/references/morph_originals_v1/make.py

input.glb: "Cube" (a flat box, 36 vertices: one per triangle corner) with data in TEXCOORD_0 (VEC2) and real colours
in COLOR_0 (VEC4), and two morph targets that move POSITION, TEXCOORD_0 (VEC2 deltas) and COLOR_0 (VEC4 deltas): the
delta types glTF allows for those semantics that are not VEC3. The old files, each from input.glb:

* old_uv.glb: bake-outline-normals --target uv:0 --overwrite: ``outline_normals.original.TEXCOORD_0`` and
  ``...TEXCOORD_0.target.0`` / ``.1`` (VEC2 accessors);
* old_color.glb: bake-outline-normals --preset liltoon --overwrite: ``outline_normals.original.COLOR_0`` and
  ``...COLOR_0.target.0`` / ``.1`` (VEC4 accessors).
"""

from pathlib import Path

import numpy as np
import trimesh

import toonprep
from toonprep.gltf.accessors import TARGET_ARRAY_BUFFER
from toonprep.gltf.build import add_mesh, new_document
from toonprep.steps import bake_outline_normals

HERE = Path(__file__).resolve().parent
assert "/tmp/old" in toonprep.__file__, toonprep.__file__  # the old version, not this checkout

rng = np.random.default_rng(11)
box = trimesh.creation.box()
split = box.vertices[box.faces.reshape(-1)].astype(np.float32)  # flat: every corner its own vertex
n = len(split)
faces = np.arange(n).reshape(-1, 3)
normals = np.repeat(np.asarray(box.face_normals, np.float32), 3, axis=0)
doc = new_document("toonprep 1afaf27")
add_mesh(doc, "Cube", {"POSITION": split, "NORMAL": normals, "TEXCOORD_0": rng.uniform(0, 1, (n, 2)),
                       "COLOR_0": rng.uniform(0.1, 0.9, (n, 4))}, faces)
cube = doc.json["meshes"][0]
up = np.where(split[:, 1:2] > 0, np.float32(0.4), np.float32(0.0)) * np.array([[0, 1, 0]], np.float32)
cube["primitives"][0]["targets"] = [{
    "POSITION": doc.add_accessor((up * (k + 1)).astype(np.float32), target=TARGET_ARRAY_BUFFER, bounds=True),
    "TEXCOORD_0": doc.add_accessor(rng.uniform(-0.05, 0.05, (n, 2)).astype(np.float32), target=TARGET_ARRAY_BUFFER),
    "COLOR_0": doc.add_accessor(rng.uniform(-0.05, 0.05, (n, 4)).astype(np.float32), target=TARGET_ARRAY_BUFFER),
} for k in range(2)]
cube["weights"] = [0.0, 0.0]
doc.save(HERE / "input.glb")

doc = toonprep.gltf.load(HERE / "input.glb")
bake_outline_normals.apply(doc, bake_outline_normals.Options(target="uv:0", overwrite=True))
doc.save(HERE / "old_uv.glb")
doc = toonprep.gltf.load(HERE / "input.glb")
bake_outline_normals.apply(doc, bake_outline_normals.Options(preset="liltoon", overwrite=True))
doc.save(HERE / "old_color.glb")
