"""How input.glb and the old_*.glb files were made: run once with toonprep at commit 1afaf27 (the last version
that kept a channel a bake replaced as an accessor only its record names, ``{"accessor": i, "channel": ...,
"position": k}``), from the repository root:

    mkdir -p /tmp/old && git archive 1afaf27 toonprep cli | tar -x -C /tmp/old && ln -s cli /tmp/old/toonprep_cli
    PYTHONPATH=/tmp/old python3 tests/references/originals_v1/make.py

input.glb: "Head" (an icosphere with real vertex colours in COLOR_0 and data in TEXCOORD_0 and TEXCOORD_1) and
"Cube" (a box with TANGENT and a morph target that moves POSITION and TANGENT). The old files, each from input.glb:

* old.glb: bake-masks --overwrite (ao offset, curvature width, 8 rays) then bake-outline-normals --preset liltoon
  --overwrite: ``masks.original.COLOR_0`` (Head's colours) and ``outline_normals.original.COLOR_0`` (the masked set);
* old_uv.glb: bake-outline-normals --target uv:1 --overwrite --fill-sets: ``outline_normals.original.TEXCOORD_1``
  (Head);
* old_tangent.glb: bake-outline-normals --preset tangent --overwrite: ``outline_normals.original.TANGENT`` and
  ``...TANGENT.target.0`` (Cube's tangents and their morph deltas).
"""

from pathlib import Path

import numpy as np
import trimesh

import toonprep
from toonprep.gltf.accessors import TARGET_ARRAY_BUFFER
from toonprep.gltf.build import add_mesh, new_document
from toonprep.steps import bake_masks, bake_outline_normals

HERE = Path(__file__).resolve().parent
assert "/tmp/old" in toonprep.__file__, toonprep.__file__  # the old version, not this checkout

rng = np.random.default_rng(7)
head = trimesh.creation.icosphere(2)
p = np.asarray(head.vertices, np.float32)
n = len(p)
doc = new_document("toonprep 1afaf27")
add_mesh(doc, "Head", {"POSITION": p, "NORMAL": p / np.linalg.norm(p, axis=1, keepdims=True),
                       "TEXCOORD_0": rng.uniform(0, 1, (n, 2)), "TEXCOORD_1": rng.uniform(0, 1, (n, 2)),
                       "COLOR_0": rng.uniform(0.1, 0.9, (n, 4))}, np.asarray(head.faces))
box = trimesh.creation.box()
split = box.vertices[box.faces.reshape(-1)].astype(np.float32)  # flat: every corner its own vertex
faces = np.arange(len(split)).reshape(-1, 3)
normals = np.repeat(np.asarray(box.face_normals, np.float32), 3, axis=0)
tangents = np.concatenate([np.cross(normals, [0.3, 0.8, 0.5]), np.ones((len(split), 1))], axis=1)
tangents[:, :3] /= np.linalg.norm(tangents[:, :3], axis=1, keepdims=True)
add_mesh(doc, "Cube", {"POSITION": split, "NORMAL": normals, "TANGENT": tangents}, faces, translation=(3, 0, 0))
cube = doc.json["meshes"][1]
moved = np.where(split[:, 1:2] > 0, np.float32(0.4), np.float32(0.0)) * np.array([[0, 1, 0]], np.float32)
cube["primitives"][0]["targets"] = [{
    "POSITION": doc.add_accessor(moved, target=TARGET_ARRAY_BUFFER, bounds=True),
    "TANGENT": doc.add_accessor(rng.uniform(-0.1, 0.1, (len(split), 3)).astype(np.float32),
                                target=TARGET_ARRAY_BUFFER)}]
cube["weights"] = [0.0]
doc.save(HERE / "input.glb")

doc = toonprep.gltf.load(HERE / "input.glb")
bake_masks.apply(doc, bake_masks.Options(shadow_offset="ao", outline_width="curvature", rays=8, overwrite=True))
bake_outline_normals.apply(doc, bake_outline_normals.Options(preset="liltoon", overwrite=True))
doc.save(HERE / "old.glb")
doc = toonprep.gltf.load(HERE / "input.glb")
bake_outline_normals.apply(doc, bake_outline_normals.Options(target="uv:1", overwrite=True, fill_sets=True))
doc.save(HERE / "old_uv.glb")
doc = toonprep.gltf.load(HERE / "input.glb")
bake_outline_normals.apply(doc, bake_outline_normals.Options(preset="tangent", overwrite=True))
doc.save(HERE / "old_tangent.glb")
