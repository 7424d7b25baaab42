"""How input.glb and old.glb were made: run once with toonprep at commit 0815693 (the last version that named a
normal layer's start accessor in extras only, ``{"accessor": i, "layer": n}``), from the repository root:

    git archive 0815693 toonprep cli | tar -x -C /tmp/old && ln -s cli /tmp/old/toonprep_cli
    PYTHONPATH=/tmp/old python3 tests/references/layers_v1/make.py

input.glb: "Head" (an icosphere with tilted normals) and "Bare" (a smaller one without NORMAL). old.glb: the input
after transfer-normals (sphere proxy, both meshes), edit-normals --as up (Head) and one paint stroke (Head).
"""

from pathlib import Path

import numpy as np
import trimesh

import toonprep
from toonprep.gltf.build import add_mesh, new_document
from toonprep.paint import Brush, PaintSession, Stroke
from toonprep.steps import edit_normals, transfer_normals

HERE = Path(__file__).resolve().parent
assert "/tmp/old" in toonprep.__file__, toonprep.__file__  # the old version, not this checkout

head = trimesh.creation.icosphere(2)
bare = trimesh.creation.icosphere(1)
p = np.asarray(head.vertices, np.float32)
tilted = p + np.float32(0.3) * np.roll(p, 1, axis=1)
doc = new_document("toonprep 0815693")
add_mesh(doc, "Head", {"POSITION": p, "NORMAL": tilted / np.linalg.norm(tilted, axis=1, keepdims=True)},
         np.asarray(head.faces))
add_mesh(doc, "Bare", {"POSITION": np.asarray(bare.vertices, np.float32) * 0.5}, np.asarray(bare.faces),
         translation=(2.0, 0.0, 0.0))
doc.save(HERE / "input.glb")
doc = toonprep.gltf.load(HERE / "input.glb")
transfer_normals.apply(doc, transfer_normals.Options(proxy="sphere", center=(0, 0, 0), radius=1, factor=0.6))
edit_normals.apply(doc, edit_normals.Options(operation="align", axis=(0, 1, 0), factor=0.4, mesh=("Head",), id="up"))
session = PaintSession(doc)
session.apply(Stroke(Brush("toward", 0.6, 1.0, (1.0, 0.0, 0.0)), ((0.0, 1.0, 0.0),)))
session.write()
doc.save(HERE / "old.glb")
