"""The three.js module's hatching and 1-bit dither styles draw what the previewer's do (shaders/hatching.glsl,
shaders/dither.glsl): a lit sphere, the TAM atlas and listing of a real ``toonprep bake-ramp --hatching`` run (read
by the module's loadTam), Bayer and blue-noise thresholds, the same camera and light, rendered by the previewer and
by the module in headless chromium.

Oracles: the ink coverage of the module's picture falls with N·L, N·L measured per pixel on the previewer's plain
render of the same sphere (smooth Lambert, no ambient: the pixel value is max(N·L, 0)), and matches 1 − N·L within
the previewer's own tolerances; and the pictures agree pixel for pixel but for a small share (two rasterisers),
many times smaller than between two styles or two threshold maps.
"""

from __future__ import annotations

import json
from pathlib import Path

import browser
import numpy as np
import pytest

from toonprep.geometry.shapes import uv_sphere
from toonprep.gltf import load
from toonprep.gltf.build import add_material, add_mesh, new_document
from toonprep.preview.camera import orbit_camera
from toonprep.preview.renderer import RenderOptions
from toonprep.preview.scene import draw_items
from toonprep.ramp.colorspace import srgb_to_linear
from toonprep.ramp.dither import blue_noise, threshold_bytes
from toonprep.ramp.hatching import bake_tam, spec_from_listing
from toonprep_cli.main import main

ROOT = Path(__file__).resolve().parents[1]
SIZE = (384, 384)
LIGHT = [0.3, 0.5, 1.0]
VARIANTS = {
    "hatching": {"style": "hatching"},
    "hatching-minified": {"style": "hatching", "hatchTilePixels": 128},
    "hatching-uv": {"style": "hatching", "hatchUvScale": 6},
    "dither-bayer": {"style": "dither", "dither": "bayer"},
    "dither-blue-noise": {"style": "dither", "dither": "blue-noise"},
}


def differing(a: np.ndarray, b: np.ndarray, step: int = 24) -> float:
    return float(np.mean(np.abs(a.astype(int) - b.astype(int)).max(axis=-1) > step))


def preview_options(variant: dict, tam) -> dict:
    style = {"style": variant["style"], "dither": variant.get("dither", "bayer"),
             "hatch_tile_pixels": float(variant.get("hatchTilePixels", 256)),
             "hatch_uv_scale": variant.get("hatchUvScale")}
    if variant["style"] == "hatching":
        style["hatching"] = tam
    return style


@pytest.fixture(scope="module")
def pictures(renderer, tmp_path_factory):
    """{label: (previewer RGB, module RGB)} for the plain toon look and each style, and N·L per pixel."""
    browser.require()
    files = tmp_path_factory.mktemp("styles")
    positions, normals, uvs, triangles = uv_sphere(1.0, rings=96, segments=128)
    doc = new_document("styles sphere")
    material = add_material(doc, "White", (1.0, 1.0, 1.0, 1.0))
    add_mesh(doc, "Sphere", {"POSITION": positions, "NORMAL": normals, "TEXCOORD_0": uvs}, triangles.astype(np.uint32),
             material=material)
    doc.save(files / "sphere.glb")
    assert main(["bake-ramp", "--hatching", "-o", str(files / "tam.png"), "-q"]) == 0
    listing = json.loads((files / "tam.json").read_text())
    tam = bake_tam(spec_from_listing(listing))  # the same texels as the atlas (bake-ramp's contract)

    scene = renderer.upload(draw_items(load(files / "sphere.glb")).items)
    reference = {}
    try:
        camera = orbit_camera(scene.center, scene.radius, 0.0, 0.0, None, SIZE[0] / SIZE[1], 35.0)
        base = dict(size=SIZE, outlines=(), samples=0, bands=0, ambient=0.0, light_direction=tuple(LIGHT),
                    background=(1.0, 0.0, 0.0, 0.0), ink_color=(0.0, 0.0, 0.0), paper_color=(1.0, 1.0, 1.0))
        for label, variant in {"toon": {"style": "toon"}, **VARIANTS}.items():
            image = renderer.render(scene, camera, RenderOptions(**base, **preview_options(variant, tam)))
            reference[label] = image[..., :3]
            if label == "toon":
                lit = image[..., 3] == 255
                n_dot_l = np.where(lit, srgb_to_linear(image[..., 1].astype(np.float64) / 255.0), np.nan)
    finally:
        scene.release()

    view = {"eye": list(camera.eye), "target": list(camera.target), "fov": camera.fov_y,
            "near": camera.near, "far": camera.far}
    noise = [round(float(v), 6) for v in blue_noise(64).ravel()]
    load_options = {"look": "toon", "outline": False, "background": "#ff0000", "view": view,
                    "toon": {"bands": 0, "ambient": 0, "lightDirection": LIGHT, "embeddedRamps": False}}
    actions = [{"wait": "window.ready === true"},
               {"eval": f"T.load('/m/sphere.glb', {json.dumps(load_options)})"},
               {"eval": "import('toonprep-three').then(async (m) => { window.TAM = await m.loadTam('/m/tam.json'); "
                        f"window.NOISE = m.thresholdTexture({json.dumps(noise)}, 64, 64); return true; }})"},
               {"eval": "Array.from(window.NOISE.image.data)", "name": "noise-texels"}]
    for label, variant in {"toon": {"style": "toon"}, **VARIANTS}.items():
        settings = {"inkColor": "#000000", "paperColor": "#ffffff", "hatchTilePixels": 256, "dither": "bayer",
                    **variant}
        actions += [{"eval": f"(T.toon({{...{json.dumps(settings)}, tam: window.TAM, blueNoise: window.NOISE}}), "
                             f"T.frame({json.dumps(view)}), T.render())"},
                    {"screenshot": f"{label}.png", "selector": "#view"}]
    refusals = ["{style: 'hatching', tam: null}", "{style: 'dither', dither: 'blue-noise', blueNoise: null}",
                "{style: 'sketch'}"]
    for k, change in enumerate(refusals):  # one message each, and a refused change changes nothing
        attempt = f"(() => {{ try {{ T.toon({change}); return 'no error'; }} catch (e) {{ return e.message; }} }})()"
        actions.append({"eval": attempt, "name": f"refused{k}"})
    actions += [{"eval": "T.render()"}, {"screenshot": "after-refusals.png", "selector": "#view"}]
    mounts = {"/three/": browser.THREE_DIR, "/toonprep/": ROOT / "shaders" / "engines" / "three", "/m/": files}
    with browser.serve(ROOT / "tests" / "three_pages", mounts=mounts) as base_url:
        result = browser.run(f"{base_url}index.html?w={SIZE[0]}&h={SIZE[1]}", actions, out_dir=files / "shots",
                             viewport=SIZE)
    assert result.console_errors == []
    messages = [result.results[f"refused{k}"] for k in range(len(refusals))]
    assert all(m.startswith("toonprep: ") for m in messages), messages
    assert "loadTam" in messages[0] and "thresholdTexture" in messages[1] and "sketch" in messages[2], messages
    # the module stores the blue-noise map byte for byte as the previewer does (every threshold inside 1..254)
    assert result.results["noise-texels"] == threshold_bytes(blue_noise(64)).ravel().tolist()
    shots = {k.removesuffix(".png"): browser.load_png(v) for k, v in result.screenshots.items()}
    assert np.array_equal(shots.pop("after-refusals"), shots[list(VARIANTS)[-1]])
    from PIL import Image

    Image.fromarray(np.concatenate([np.concatenate([reference[k], shots[k]], axis=0) for k in shots], axis=1)).save(
        files / "previewer-over-three.png")
    return {k: (reference[k], shots[k]) for k in shots}, n_dot_l


def test_the_plain_look_agrees_so_the_lighting_term_is_the_same(pictures):
    both, _ = pictures
    assert differing(*both["toon"], step=4) < 0.01


@pytest.mark.parametrize("label", list(VARIANTS))
def test_ink_coverage_of_the_three_sphere_falls_with_n_dot_l(pictures, label):
    both, n_dot_l = pictures
    three = both[label][1]
    ink = 1.0 - srgb_to_linear(three[..., 1].astype(np.float64) / 255.0)  # red background, black ink
    centres, means = [], []
    for lo, hi in zip(np.linspace(0.05, 0.95, 7)[:-1], np.linspace(0.05, 0.95, 7)[1:], strict=True):
        where = (n_dot_l >= lo) & (n_dot_l < hi)
        assert where.sum() > 300
        centres.append(0.5 * (lo + hi))
        means.append(float(ink[where].mean()))
    centres, means = np.array(centres), np.array(means)
    assert np.all(np.diff(means) < 0), means
    if label.startswith("dither"):
        lit = np.isfinite(n_dot_l)
        assert set(np.unique(three[lit][:, 1])) <= {0, 255}  # 1-bit
        np.testing.assert_allclose(means, 1.0 - centres, atol=0.05)
    else:
        np.testing.assert_allclose(means, 1.0 - centres, atol=0.08)


@pytest.mark.parametrize("label, other", [("hatching", "dither-bayer"), ("hatching-minified", "hatching"),
                                          ("hatching-uv", "hatching"),
                                          ("dither-bayer", "dither-blue-noise"),
                                          ("dither-blue-noise", "dither-bayer")])
def test_three_styles_match_the_previewer_pixel_for_pixel(pictures, label, other):
    both, _ = pictures
    reference, three = both[label]
    same = differing(three, reference)
    wrong = differing(three, both[other][0])  # the previewer's picture of another style or threshold map
    assert same < 0.01, (label, same, wrong)
    assert wrong > 10 * same and wrong > 0.05, (label, same, wrong)
