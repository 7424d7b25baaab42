"""Compressed toonprep outputs read by three.js's GLTFLoader with its own meshopt and Draco decoders, in headless
chromium (tests/browser.py): every attribute the loader exposes (toon channels included, by three's names) within the
stated bound of the uncompressed bake, skins, animations and morph targets there."""

from __future__ import annotations

import json

import browser
import numpy as np
import pytest
from test_compress import _assert_close, _bake, _turned_to

from toonprep.gltf import load
from toonprep.gltf.encode_compressed import Compression

PAGE = """<!doctype html><html><body>
<script type="importmap">{"imports": {"three": "./three/build/three.module.js",
                                      "three/addons/": "./three/examples/jsm/"}}</script>
<script type="module">
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { DRACOLoader } from 'three/addons/loaders/DRACOLoader.js';
import { MeshoptDecoder } from 'three/addons/libs/meshopt_decoder.module.js';

function values(attribute) {  // denormalized, interleaved or not: three's own accessors
  const out = [], getters = ['getX', 'getY', 'getZ', 'getW'].slice(0, attribute.itemSize);
  for (let i = 0; i < attribute.count; i++) for (const g of getters) out.push(attribute[g](i));
  return out;
}

window.load = async (file) => {
  const loader = new GLTFLoader();
  loader.setMeshoptDecoder(MeshoptDecoder);
  const draco = new DRACOLoader();
  draco.setDecoderPath('./three/examples/jsm/libs/draco/');
  loader.setDRACOLoader(draco);
  const gltf = await loader.loadAsync(file);
  const primitives = {};
  let skinned = 0;
  gltf.scene.traverse((object) => {
    if (!object.isMesh) return;
    if (object.isSkinnedMesh) skinned += 1;
    const where = gltf.parser.associations.get(object);
    const key = `${where.meshes}/${where.primitives}`;
    if (key in primitives) return;
    const geometry = object.geometry, attributes = {}, morphs = {};
    for (const [name, attribute] of Object.entries(geometry.attributes)) attributes[name] = values(attribute);
    for (const [name, list] of Object.entries(geometry.morphAttributes)) morphs[name] = list.map(values);
    primitives[key] = {attributes, morphs, index: geometry.index ? Array.from(geometry.index.array) : null,
                       relative: geometry.morphTargetsRelative};
  });
  draco.dispose();
  return JSON.stringify({primitives, skinned, animations: gltf.animations.map((a) => a.tracks.length)});
};
window.ready = true;
</script></body></html>"""

#: glTF attribute name -> three.js's (GLTFLoader.js ATTRIBUTES; others lower-cased)
THREE_NAMES = {"POSITION": "position", "NORMAL": "normal", "TANGENT": "tangent", "TEXCOORD_0": "uv",
               "TEXCOORD_1": "uv1", "TEXCOORD_2": "uv2", "TEXCOORD_3": "uv3", "COLOR_0": "color",
               "WEIGHTS_0": "skinWeight", "JOINTS_0": "skinIndex"}


@pytest.mark.parametrize(("case", "method"), [
    ("fox-threejs", "meshopt"), ("morphcube-liltoon", "meshopt"), ("cesiumman-unity-uv", "meshopt"),
    ("rigged-tangent", "meshopt"), ("fox-threejs", "draco"), ("morphcube-liltoon", "draco"),
])
def test_three_gltfloader_decodes_every_channel(models_dir, tmp_path, case, method):
    browser.require()
    doc, plain = _bake(models_dir, tmp_path, case)
    site = tmp_path / "site"
    site.mkdir()
    settings = Compression(method)
    doc.save(site / "model.glb", compress=settings)
    (site / "index.html").write_text(PAGE)
    with browser.serve(site, mounts={"/three/": browser.THREE_DIR}) as base:
        result = browser.run(base + "index.html", [{"wait": "window.ready === true"},
                                                   {"eval": "window.load('model.glb')", "name": "model",
                                                    "timeout_ms": 60000}], out_dir=tmp_path / "out")
    assert not result.console_errors, result.console_errors
    got = json.loads(result.results["model"])
    # meshopt keeps the vertex order: three's values against the plain bake, within the bounds. Draco may reorder
    # a primitive (test_compress matches it to the plain bake): three's Draco decoder against DracoPy's, same file.
    reference = load(plain) if method == "meshopt" else load(site / "model.glb")
    prims = reference.primitives()
    assert sorted(got["primitives"]) == sorted(f"{p.mesh_index}/{p.index}" for p in prims)
    assert got["skinned"] == sum(1 for n in reference.json.get("nodes", []) if "skin" in n and "mesh" in n)
    assert len(got["animations"]) == len(reference.json.get("animations", []))
    for prim in prims:
        three = got["primitives"][f"{prim.mesh_index}/{prim.index}"]
        assert sorted(three["attributes"]) == sorted(THREE_NAMES.get(n, n.lower()) for n in prim.attributes)
        for name in prim.attributes:
            values = np.asarray(three["attributes"][THREE_NAMES.get(name, name.lower())], np.float64)
            expected = prim.attribute(name)
            values = values.reshape(len(expected), -1)
            if name.startswith("WEIGHTS_") or method == "draco":
                # the same data, seen through float32 in three (which also renormalizes skin weights)
                np.testing.assert_allclose(values, expected, atol=1e-5, rtol=0, err_msg=f"{prim.label} {name}")
                continue
            _assert_close(name, expected, values, settings, method == "draco", prim)
        index = np.arange(prim.vertex_count) if three["index"] is None else np.asarray(three["index"])
        _turned_to(prim.triangles, index.reshape(-1, 3), prim.label)  # the same triangles, perhaps turned
        for t in range(prim.target_count):
            for name, three_name in (("POSITION", "position"), ("NORMAL", "normal")):
                delta = prim.target_attribute(t, name)
                if delta is None:
                    continue
                value = np.asarray(three["morphs"][three_name][t], np.float64).reshape(len(delta), -1)
                if not three["relative"]:
                    value = value - np.asarray(three["attributes"][three_name]).reshape(len(delta), -1)
                np.testing.assert_allclose(value, delta, atol=1e-5, rtol=0) if method == "draco" else _assert_close(
                    "target", delta, value, settings, False, prim)
