"""The three.js module honours bake-masks as the previewer does: on the LeePerrySmith head with an AO shadow
offset and a curvature width baked into COLOR_0 (R, A), the module's picture (toon material + pixel hull, headless
chromium) matches the previewer's with the masks, and differs several times more from the previewer's picture of
the same head without them (the statistical comparison of test_three_preview_compare)."""

from __future__ import annotations

import json
from pathlib import Path

import browser
import numpy as np
import pytest

from toonprep.gltf import load
from toonprep.preview.camera import orbit_camera
from toonprep.preview.renderer import RenderOptions
from toonprep.preview.scene import draw_items
from toonprep.steps.bake_masks import Options, apply

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT.parent / "shared" / "models"
SIZE = (384, 384)


def differing(a: np.ndarray, b: np.ndarray, step: int = 24) -> float:
    return float(np.mean(np.abs(a.astype(int) - b.astype(int)).max(axis=-1) > step))


def previewer_pictures(renderer, paths: dict) -> tuple[dict, dict]:
    """({label: the previewer's picture of paths[label]}, the camera as the page's view) with the head's settings."""
    pictures = {}
    for label, path in paths.items():
        scene = renderer.upload(draw_items(load(path)).items)
        try:
            camera = orbit_camera(scene.center, scene.radius, 30.0, 20.0, None, SIZE[0] / SIZE[1], 35.0)
            options = RenderOptions(size=SIZE, samples=0, bands=3, ambient=0.12, outline_width=4.0,
                                    outline_width_space="screen", outlines=("hull",))
            pictures[label] = renderer.render(scene, camera, options)[..., :3]
        finally:
            scene.release()
    view = {"eye": list(camera.eye), "target": list(camera.target), "fov": camera.fov_y,
            "near": camera.near, "far": camera.far}
    return pictures, view


def three_picture(model, view: dict, shots) -> tuple[np.ndarray, dict]:
    """(the module's picture of ``model``, a file named model.glb, with the same settings; what T.load said)."""
    mounts = {"/three/": browser.THREE_DIR, "/toonprep/": ROOT / "shaders" / "engines" / "three",
              "/m/": model.parent}
    options = {"look": "toon", "toon": {"bands": 3, "ambient": 0.12}, "width": 4, "units": "pixels", "view": view}
    actions = [{"wait": "window.ready === true"},
               {"eval": f"T.load('/m/{model.name}', {json.dumps(options)})", "name": "loaded"},
               {"eval": f"(T.frame({json.dumps(view)}), T.render())"},
               {"screenshot": "three.png", "selector": "#view"}]
    with browser.serve(ROOT / "tests" / "three_pages", mounts=mounts) as base:
        result = browser.run(f"{base}index.html?w={SIZE[0]}&h={SIZE[1]}", actions, out_dir=shots, viewport=SIZE)
    assert result.console_errors == []
    return browser.load_png(result.screenshots["three.png"]), result.results["loaded"]


def masked_head():
    """(the LeePerrySmith head's path, the head with an AO offset and a curvature width baked)."""
    browser.require()
    source = MODELS / "LeePerrySmith.glb"
    if not source.is_file():
        pytest.skip(f"real model corpus not found at {MODELS}")
    doc = load(source)
    apply(doc, Options(shadow_offset="ao", outline_width="curvature", width_range=(0.0, 1.0)))
    return source, doc


def test_three_module_draws_the_masks_like_the_previewer(renderer, tmp_path):
    source, doc = masked_head()
    baked = tmp_path / "files" / "model.glb"
    baked.parent.mkdir()
    doc.save(baked)

    pictures, view = previewer_pictures(renderer, {"masks": baked, "plain": source})
    three, _ = three_picture(baked, view, tmp_path / "shots")
    same = differing(three, pictures["masks"])
    without = differing(three, pictures["plain"])
    masks_effect = differing(pictures["masks"], pictures["plain"])
    from PIL import Image

    Image.fromarray(np.concatenate([pictures["plain"], pictures["masks"], three], axis=1)).save(
        tmp_path / "plain-masks-three.png")
    assert masks_effect > 0.01, masks_effect  # the masks change the picture visibly
    assert same < 0.01, (same, without, masks_effect)
    assert without > 3 * same, (same, without, masks_effect)


def outline_pixels(image: np.ndarray) -> int:
    """Pixels of the outline colour (#120e17)."""
    return int(np.all(np.abs(image.astype(int) - (0x12, 0x0E, 0x17)) <= 3, axis=-1).sum())


def test_three_module_reads_a_set_both_bakes_share_like_the_previewer(renderer, tmp_path):
    """bake-masks (guilty-gear: R offset, A width) then bake-outline-normals --preset liltoon on the head: COLOR_0
    is the outline normal (rgb) and the one width (a). The module's hull reads the width once and its material
    takes no offset from the normal's red, as the previewer does; the previewer's picture of the masks alone
    (offset shading, width from the mask) differs several times more."""
    from toonprep.steps import bake_outline_normals

    source, doc = masked_head()
    masked = tmp_path / "masked.glb"
    doc.save(masked)
    bake_outline_normals.apply(doc, bake_outline_normals.Options(preset="liltoon"))
    shared = tmp_path / "files" / "model.glb"
    shared.parent.mkdir()
    doc.save(shared)

    pictures, view = previewer_pictures(renderer, {"shared": shared, "masked": masked})
    three, loaded = three_picture(shared, view, tmp_path / "shots")
    assert [s["channel"] for s in loaded["sources"]] == ["COLOR_0"]
    same = differing(three, pictures["shared"])
    other = differing(three, pictures["masked"])
    ring = {k: outline_pixels(v) for k, v in (("three", three), *pictures.items())}
    assert abs(ring["three"] / ring["shared"] - 1) < 0.03, ring  # the width once, not squared
    assert same < 0.01, (same, other)
    assert other > 3 * same and other > 0.01, (same, other)
