"""``toonprep view --web``'s style control: hatching and the two 1-bit dithers of the three.js module, fed by the
server's own style inputs (the default TAM of ``bake-ramp --hatching`` and the blue-noise map), on a lit sphere
in headless chromium; and ``--export`` writes those inputs so the static site has them too."""

from __future__ import annotations

import json

import browser
import numpy as np
from test_view_web import VIEWPORT, Viewer, shot

from toonprep.geometry.shapes import uv_sphere
from toonprep.gltf.build import add_material, add_mesh, new_document
from toonprep.ramp.dither import blue_noise
from toonprep.web.server import style_files

INK = np.array([0x12, 0x0E, 0x17])


def sphere(path):
    positions, normals, uvs, triangles = uv_sphere(1.0, rings=64, segments=96)
    doc = new_document("web styles")
    material = add_material(doc, "White", (1.0, 1.0, 1.0, 1.0))
    add_mesh(doc, "Sphere", {"POSITION": positions, "NORMAL": normals, "TEXCOORD_0": uvs},
             triangles.astype(np.uint32), material=material)
    doc.save(path)
    return path


def ink_share(image: np.ndarray) -> float:
    return float(np.mean(np.all(np.abs(image.astype(int) - INK) <= 2, axis=-1)))


def test_the_style_control_draws_hatching_and_dither(tmp_path):
    browser.require()
    viewer = Viewer(sphere(tmp_path / "sphere.glb"))
    try:
        actions = [{"wait": "window.viewer && window.viewer.ready === true"},
                   {"fill": "#outline-width", "value": 0}, *shot("toon"),
                   *shot("bayer", {"fill": "#style", "value": "dither-bayer"}),
                   {"fill": "#style", "value": "hatching"}, {"wait": "viewer.styleInputs !== undefined"},
                   *shot("hatching"),
                   *shot("blue", {"fill": "#style", "value": "dither-blue-noise"}),
                   {"eval": "viewer.status", "name": "status"},
                   *shot("again", {"fill": "#style", "value": "toon"})]
        result = browser.run(viewer.url, actions, out_dir=tmp_path / "shots", viewport=VIEWPORT)
    finally:
        status = viewer.stop()
    assert status == 0
    assert result.console_errors == [] and "did not load" not in result.results["status"]
    shots = {k.removesuffix(".png"): browser.load_png(v) for k, v in result.screenshots.items()}
    assert np.array_equal(shots["again"], shots["toon"])  # back to the bands
    assert ink_share(shots["toon"]) < 0.001  # no outline, no ink: bands of the white sphere
    for style in ("bayer", "hatching", "blue"):
        assert ink_share(shots[style]) > 0.02, style  # ink strokes / dots on the shaded side
    assert np.mean(np.any(shots["bayer"] != shots["blue"], axis=-1)) > 0.02  # two threshold maps


def test_the_style_inputs_are_the_bake_ramp_tam_and_the_blue_noise_map():
    files = style_files()
    listing = json.loads(files["tam.json"]())
    assert listing["image"] == "tam.png" and len(listing["levels"]) == len(listing["tones"]) > 1
    import io

    from PIL import Image

    atlas = np.asarray(Image.open(io.BytesIO(files["tam.png"]())).convert("L"))
    assert atlas.shape == (listing["height"], listing["width"]) and set(np.unique(atlas)) <= {0, 255}
    for level in listing["levels"]:
        tile = level["tiles"][0]
        ink = float(np.mean(atlas[tile["y"]:tile["y"] + tile["size"], tile["x"]:tile["x"] + tile["size"]] == 0))
        assert abs(ink - level["coverage"]) < 1e-4
    np.testing.assert_allclose(json.loads(files["blue-noise.json"]()), blue_noise(64).ravel(), atol=1e-6)
