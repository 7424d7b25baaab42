"""The previewer compiles toon.frag and outline_hull.vert once per set of fixed switches (``#define`` of a uniform
the stage declares inside ``#ifndef``): the pictures must be the ones the plain uniforms give, as an engine would
run the files, on every corpus model and every switch (style, specular, rim, ramp, alpha mask, flat normals,
textures, outline encodings, width space, distance scaling), in the default path and the window's direct path.
Which value each switch takes is what the feature tests check (ramps, flat normals, encodings ...)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from conftest import corpus_params
from toonprep.gltf import load
from toonprep.preview import scene as scene_items
from toonprep.preview.camera import orbit_camera
from toonprep.preview.renderer import DrawItem, Ramp, Renderer, RenderOptions, _shader_dir

SIZE = (160, 120)
RAMP = Ramp(image=np.array([[[40, 20, 60, 255], [120, 90, 160, 255], [230, 220, 250, 255]]], np.uint8))
OPTION_SETS = {
    "default": {},
    "specular-rim": {"specular": True, "rim": True},
    "smooth-specular": {"bands": 0, "specular": True},
    "hatching": {"style": "hatching"},
    "dither-blue-noise": {"style": "dither", "dither": "blue-noise"},
    "ramp": {"ramp": RAMP},
    "world-width-scaled": {"outline_width_space": "world", "outline_width": 0.02,
                           "outline_distance_scaling": (2.0, 0.5, 2.0)},
    "all-outlines": {"outlines": ("hull", "geometry", "screen")},
}


@pytest.fixture(scope="module")
def uniform_renderer(renderer):
    """A second renderer that keeps every switch a uniform (the stage files as an engine compiles them)."""
    return Renderer(fix_switches=False)


def compare(fixed: Renderer, plain: Renderer, items, options: RenderOptions, direct: bool, what: str) -> None:
    scenes = fixed.upload(items), plain.upload(items)
    try:
        camera = orbit_camera(scenes[0].center, scenes[0].radius, 35.0, 15.0, aspect=SIZE[0] / SIZE[1])
        a, b = (r.render(s, camera, options, direct=direct) for r, s in zip((fixed, plain), scenes))
    finally:
        for s in scenes:
            s.release()
    difference = np.abs(a.astype(np.int16) - b.astype(np.int16)).max(axis=2)
    # compiled-in constants may let the compiler fuse one multiply-add differently: a level, on a rare pixel
    assert difference.max() <= 1 and (difference > 0).mean() <= 0.001, (
        f"{what}: {int((difference > 0).sum())} pixels differ, by up to {difference.max()} levels")
    assert (a[..., :3] != a[0, 0, :3]).any(axis=2).mean() > 0.01, f"{what}: nothing drawn"


@pytest.mark.parametrize("path", corpus_params())
def test_fixed_switches_draw_what_the_uniforms_draw_on_the_corpus(renderer, uniform_renderer, path):
    items = scene_items.draw_items(load(path)).items
    if not items:
        pytest.skip("nothing to draw")
    for name, settings in OPTION_SETS.items():
        for samples, direct in ((0, False), (0, True), (4, False))[:3 if name in ("default", "hatching") else 2]:
            options = RenderOptions(size=SIZE, samples=samples, **settings)
            compare(renderer, uniform_renderer, items, options, direct, f"{path.name} {name} samples={samples} "
                                                                        f"direct={direct}")


def test_fixed_switches_on_the_switches_the_corpus_lacks(renderer, uniform_renderer):
    """Flat normals (no NORMAL), alpha mask, a base texture, per-item ramps, mirrored and double-sided items, and
    the colour / octahedral (unorm) / tangent-space outline encodings, side by side in one scene."""
    trimesh = pytest.importorskip("trimesh")
    sphere = trimesh.creation.icosphere(subdivisions=3)
    p = np.asarray(sphere.vertices, np.float32)
    t = np.asarray(sphere.faces, np.uint32)
    n = p / np.linalg.norm(p, axis=1, keepdims=True)
    uv = np.stack([np.arctan2(p[:, 0], p[:, 2]) / (2 * np.pi) + 0.5, p[:, 1] * 0.5 + 0.5], 1).astype(np.float32)
    tangent = np.concatenate([np.cross([0.0, 1.0, 0.0], n) + [1e-3, 0, 0], np.ones((len(p), 1))], 1)
    tangent[:, :3] /= np.linalg.norm(tangent[:, :3], axis=1, keepdims=True)
    checker = (((np.indices((8, 8)).sum(0) % 2) * 200 + 40).astype(np.uint8)[..., None] * [1, 1, 1, 1]).astype(
        np.uint8)
    checker[..., 3] = np.where(np.indices((8, 8))[0] < 2, 60, 255)
    octahedral = n[:, :2] / np.abs(n).sum(1, keepdims=True) * 0.5 + 0.5

    def at(x: float, mirror: bool = False) -> np.ndarray:
        model = np.eye(4)
        model[0, 3] = x
        if mirror:
            model[0, 0] = -1.0
        return model

    items = [
        DrawItem(p, t, None, model=at(-6.0)),  # flat normals
        DrawItem(p, t, n, uvs=uv, base_color_texture=checker, alpha_cutoff=0.5, double_sided=True, model=at(-3.5)),
        DrawItem(p, t, n, colors=np.c_[n * 0.5 + 0.5, np.full(len(p), 0.7)].astype(np.float32),
                 outline=np.c_[n * 0.5 + 0.5, np.full(len(p), 0.8)].astype(np.float32), outline_encoding="color",
                 ramp=RAMP, model=at(-1.0)),
        DrawItem(p, t, n, outline=octahedral.astype(np.float32), outline_encoding="octahedral", outline_unorm=True,
                 model=at(1.5, mirror=True)),
        DrawItem(p, t, n, tangents=tangent.astype(np.float32), outline=np.tile([[0.2, 0.1, 1.0]], (len(p), 1)).astype(
            np.float32), outline_encoding="vector", outline_tangent_space=True, model=at(4.0)),
    ]
    for name, settings in OPTION_SETS.items():
        for direct in (False, True):
            options = RenderOptions(size=(400, 120), samples=0, **{"outline_width": 3.0, **settings})
            compare(renderer, uniform_renderer, items, options, direct, f"{name} direct={direct}")


def test_every_switch_is_a_uniform_without_defines():
    """The stage files compile as they are (engines copy them): each switch the previewer fixes is declared as a
    uniform inside #ifndef of its own name, so the file alone still declares it."""
    shaders = _shader_dir()
    for stage, names in (("toon.frag", ("u_style", "u_specular", "u_rim", "u_has_base_color_texture", "u_use_ramp",
                                        "u_flat_normals", "u_alpha_cutoff")),
                         ("outline_hull.vert", ("u_outline_screen_space", "u_distance_scaling", "u_outline_encoding",
                                                "u_outline_tangent_space", "u_outline_unorm"))):
        text = (shaders / stage).read_text()
        for name in names:
            assert re.search(rf"#ifndef {name}\nuniform \w+ {name};", text), f"{stage}: {name} is not a switch"


def test_a_switch_compiled_in_drops_its_code(renderer, uniform_renderer):
    """The point of fixing switches: with the toon style compiled in, the hatching and dither code (a loop of texel
    fetches on every fragment, on a CPU rasteriser, even when the uniform turns it off) is gone from the program:
    its uniforms are no longer active. The uniform program keeps them."""
    item = DrawItem(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32), np.array([[0, 1, 2]], np.uint32),
                    np.array([[0, 0, 1]] * 3, np.float32))
    for r in (renderer, uniform_renderer):
        scene = r.upload([item])
        r.render(scene, orbit_camera(scene.center, 1.0), RenderOptions(size=(8, 8), samples=0))
        scene.release()

    def active(program, name: str) -> bool:
        return program.get(name, None) is not None

    fixed = [p for (name, switches), p in renderer._specialised.items()
             if name == "toon" and dict(switches).get("u_style") == 0]
    uniform = uniform_renderer._specialised[("toon", ())]
    assert fixed
    for name in ("u_style", "u_tam_levels", "u_dither_blue_noise"):
        assert active(uniform, name) and not any(active(p, name) for p in fixed), name
