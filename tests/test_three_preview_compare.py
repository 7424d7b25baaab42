"""The three.js module and the offscreen previewer (toonprep.preview) draw the same picture: same model, camera and
settings (bands, ambient floor, hard specular, Fresnel rim, pixel-width hull), no antialiasing on either side.

Two rasterisers (Mesa through EGL, SwiftShader in chromium) never agree on every edge pixel, so the check is
statistical: few pixels differ by more than a small step, and a real change of one setting (bands 3 -> 5, or
the hull off) differs many times more.
"""

from __future__ import annotations

import json
from pathlib import Path

import browser
import numpy as np
import pytest

from toonprep.gltf import load
from toonprep.preview.camera import orbit_camera
from toonprep.preview.renderer import RenderOptions
from toonprep.preview.scene import Pose, draw_items
from toonprep.steps import options_from_dict, step_module

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT.parent / "shared" / "models"
SIZE = (384, 384)
SETTINGS = {"bands": 3, "ambient": 0.12, "specular": True, "rim": True}


def differing(a: np.ndarray, b: np.ndarray, step: int = 24) -> float:
    """Fraction of pixels whose largest channel difference exceeds ``step``."""
    return float(np.mean(np.abs(a.astype(int) - b.astype(int)).max(axis=-1) > step))


@pytest.mark.parametrize("name, time, ramp", [
    ("Duck.glb", None, None), ("RiggedFigure.glb", 0.6, None), ("CesiumMan.glb", 1.0, None),
    ("Duck.glb", None, "tf2-lightwarp"), ("RiggedFigure.glb", None, "cel-anime")])
def test_three_module_matches_the_previewer(renderer, tmp_path, name, time, ramp):
    """Bind pose for the Duck; the skinned models at a frame of their first animation (skinning on the CPU in
    the previewer, on the GPU through three's chunks in the module); a ramp embedded with embed-ramp in the first
    material (the plugin loads it; tf2-lightwarp is read half-Lambert with scale 2), compared with bands instead."""
    browser.require()
    source = MODELS / name
    if not source.is_file():
        pytest.skip(f"real model corpus not found at {MODELS}")
    doc = load(source)
    step_module("bake-outline-normals").apply(doc, options_from_dict("bake-outline-normals", {}))
    if ramp:
        material = doc.json["materials"][0].get("name") or "0"
        step_module("embed-ramp").apply(doc, options_from_dict("embed-ramp", {"material": material,
                                                                               "ramp": {"preset": ramp}}))
    baked = tmp_path / "files" / "model.glb"
    baked.parent.mkdir()
    doc.save(baked)

    pose = Pose(0, time) if time is not None else None
    scene = renderer.upload(draw_items(load(baked), embedded_ramps=bool(ramp), pose=pose).items)
    try:
        camera = orbit_camera(scene.center, scene.radius, 30.0, 20.0, None, SIZE[0] / SIZE[1], 35.0)
        options = RenderOptions(size=SIZE, samples=0, bands=3, ambient=0.12, specular=True, rim=True,
                                outline_width=3.0, outline_width_space="screen")
        reference = renderer.render(scene, camera, options)[..., :3]
    finally:
        scene.release()

    view = {"eye": list(camera.eye), "target": list(camera.target), "fov": camera.fov_y,
            "near": camera.near, "far": camera.far}
    pages = ROOT / "tests" / "three_pages"
    mounts = {"/three/": browser.THREE_DIR, "/toonprep/": ROOT / "shaders" / "engines" / "three",
              "/m/": baked.parent}
    other = {**SETTINGS, "embeddedRamps": False} if ramp else {**SETTINGS, "bands": 5}
    variants = {"same": {**SETTINGS, "embeddedRamps": bool(ramp)}, "bands5": other}
    actions = [{"wait": "window.ready === true"}]
    for label, toon in variants.items():
        options = {"look": "toon", "toon": toon, "width": 3, "units": "pixels", "view": view}
        state = {"animation": 0, "time": time} if time is not None else {}
        actions += [{"eval": f"T.load('/m/model.glb', {json.dumps(options)})"},
                    {"eval": f"(T.pose({json.dumps(state)}), T.frame({json.dumps(view)}), T.render())"},
                    {"screenshot": f"{label}.png", "selector": "#view"}]
    actions += [{"eval": "(T.outline({width: 0}), T.render())"}, {"screenshot": "nohull.png", "selector": "#view"}]
    with browser.serve(pages, mounts=mounts) as base:
        result = browser.run(f"{base}index.html?w={SIZE[0]}&h={SIZE[1]}", actions, out_dir=tmp_path / "shots",
                             viewport=SIZE)
    assert result.console_errors == []
    shots = {k.removesuffix(".png"): browser.load_png(v) for k, v in result.screenshots.items()}
    same = differing(shots["same"], reference)
    bands = differing(shots["bands5"], reference)
    hull = differing(shots["nohull"], shots["same"])
    from PIL import Image

    Image.fromarray(np.concatenate([reference, shots["same"]], axis=1)).save(tmp_path / "previewer-vs-three.png")
    assert same < 0.01, (same, bands, hull)
    assert bands > 2 * same and bands > 0.01, (same, bands, hull)
    assert hull > 3 * same, (same, bands, hull)
