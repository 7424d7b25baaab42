"""The previewer honours bake-masks: toon.frag shifts N.L by 2 * offset - 1, outline_hull.vert scales the hull
width by the width mask, and a baked file's record routes its COLOR set to the masks (not the base colour)."""

from __future__ import annotations

import numpy as np
import trimesh

from toonprep.gltf import load
from toonprep.gltf.build import add_material, add_mesh, new_document
from toonprep.preview.camera import orbit_camera
from toonprep.preview.renderer import DrawItem, RenderOptions
from toonprep.preview.scene import draw_items
from toonprep.steps.bake_masks import Options, apply

GREEN, RED = (0.0, 1.0, 0.0, 1.0), (1.0, 0.0, 0.0, 1.0)


def sphere_item(masks=None, colors=None) -> DrawItem:
    mesh = trimesh.creation.icosphere(subdivisions=4)
    positions = np.asarray(mesh.vertices, np.float32)
    return DrawItem(positions, np.asarray(mesh.faces, np.uint32), positions.copy(), masks=masks, colors=colors,
                    base_color_factor=(0.8, 0.8, 0.8, 1.0))


def render(renderer, items, **changes) -> np.ndarray:
    scene = renderer.upload(items)
    try:
        camera = orbit_camera(scene.center, scene.radius, 0.0, 0.0)
        base = dict(size=(192, 192), samples=0, background=GREEN, outline_color=RED, outlines=(), bands=3,
                    light_direction=(0.0, 0.0, 1.0))
        base.update(changes)
        return renderer.render(scene, camera, RenderOptions(**base))
    finally:
        scene.release()


def red(image) -> np.ndarray:
    return (image[..., :3] == (255, 0, 0)).all(axis=-1)


def test_shadow_offset_shifts_the_lighting_term(renderer):
    count = 2562
    plain = render(renderer, [sphere_item()])
    neutral = render(renderer, [sphere_item(np.tile([0.5, 1.0], (count, 1)))])
    assert np.array_equal(plain, neutral)  # 0.5 is no shift
    dark = render(renderer, [sphere_item(np.tile([0.0, 1.0], (count, 1)))])  # N.L - 1 <= 0: the ambient floor
    body = ~(dark[..., :3] == (0, 255, 0)).all(axis=-1)
    assert len(np.unique(dark[body][:, :3], axis=0)) == 1  # one flat shade: all in shadow
    assert dark[body][:, :3].astype(int).sum() < plain[body][:, :3].astype(int).sum() * 0.6
    # offset 0.25: N.L - 0.5, so the lit band of the facing pole shrinks, no pixel gets lighter
    quarter = render(renderer, [sphere_item(np.tile([0.25, 1.0], (count, 1)))])
    assert np.all(quarter[body][:, :3] <= plain[body][:, :3]) and not np.array_equal(quarter, plain)


def test_width_mask_scales_the_hull(renderer):
    count = 2562
    thick = render(renderer, [sphere_item()], outlines=("hull",), outline_width=8.0)
    half = render(renderer, [sphere_item(np.tile([0.5, 0.5], (count, 1)))], outlines=("hull",), outline_width=8.0)
    gone = render(renderer, [sphere_item(np.tile([0.5, 0.0], (count, 1)))], outlines=("hull",), outline_width=8.0)
    assert red(gone).sum() == 0
    ring = red(thick).sum()
    assert 0.4 < red(half).sum() / ring < 0.6  # a ring of half the width has about half the area
    # masks on one side only: the outline there is gone, elsewhere it stays
    mesh = sphere_item()
    side = np.where(mesh.positions[:, 0:1] > 0, [0.5, 0.0], [0.5, 1.0]).astype(np.float32)
    partial = red(render(renderer, [sphere_item(side)], outlines=("hull",), outline_width=8.0))
    columns = np.flatnonzero(partial.any(axis=0))
    assert columns.max() < 192 * 0.55 and partial.sum() > ring * 0.3


def test_a_baked_file_draws_its_masks_not_a_tint(renderer, tmp_path):
    mesh = trimesh.creation.icosphere(subdivisions=3)
    box = trimesh.creation.box(extents=(0.8, 0.8, 0.8))
    box.apply_translation((0.0, 0.0, 1.1))
    both = trimesh.util.concatenate([mesh, box])
    doc = new_document("masks preview")
    material = add_material(doc, "Grey", (0.8, 0.8, 0.8, 1.0))
    add_mesh(doc, "Both", {"POSITION": both.vertices, "NORMAL": both.vertex_normals}, both.faces.astype(np.uint32),
             material=material)
    apply(doc, Options(shadow_offset="ao", outline_width="ao", rays=32))
    doc.save(tmp_path / "baked.glb")
    item = draw_items(load(tmp_path / "baked.glb")).items[0]
    stored = load(tmp_path / "baked.glb").primitives()[0].attribute("COLOR_0")
    assert item.colors is None  # COLOR_0 holds masks: it does not multiply the base colour
    assert np.array_equal(item.masks, stored[:, [0, 3]])
    assert item.masks[:, 0].min() < 0.3 and item.masks[:, 1].min() < 0.6
