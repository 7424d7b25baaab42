"""bake-masks on real files: masks written where asked, recorded, a re-bake byte-identical, paint layered over a
bake survives re-baking, data in the set refused without --overwrite and put back by remove, validator clean, real
corpus models (LeePerrySmith head, CesiumMan)."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
import trimesh
import validator
from conftest import MODELS

from toonprep.gltf import load
from toonprep.gltf.build import add_material, add_mesh, new_document
from toonprep.paint import Brush, PaintSession, Stroke
from toonprep.steps.bake_masks import Options, apply, compute_masks, remove
from toonprep_cli.main import main

pytestmark = pytest.mark.skipif(importlib.util.find_spec("open3d") is None, reason="open3d not installed")


def bowl_document(colors: np.ndarray | None = None):
    """A sphere with a box pressed into its side: occlusion where they meet, curvature at the box's corners."""
    sphere = trimesh.creation.icosphere(subdivisions=3)
    box = trimesh.creation.box(extents=(0.8, 0.8, 0.8))
    box.apply_translation((0.0, 0.0, 1.1))
    doc = new_document("masks test")
    material = add_material(doc, "Skin", (0.9, 0.7, 0.6, 1.0))
    for name, mesh in (("Ball", sphere), ("Box", box)):
        attributes = {"POSITION": mesh.vertices, "NORMAL": mesh.vertex_normals}
        if colors is not None and name == "Ball":
            attributes["COLOR_0"] = colors
        add_mesh(doc, name, attributes, mesh.faces.astype(np.uint32), material=material)
    return doc


def merged_document():
    """Ball and box in one glTF mesh (two primitives): the box occludes the ball."""
    doc = bowl_document()
    doc.json["meshes"][0]["primitives"] += doc.json["meshes"][1]["primitives"]
    doc.json["meshes"].pop()
    doc.json["nodes"].pop()
    doc.json["scenes"][0]["nodes"] = [0]
    return doc


def color(prim, channel="COLOR_0") -> np.ndarray:
    return prim.attribute(channel).astype(np.float64)


def test_masks_written_in_the_guilty_gear_channels(tmp_path):
    source = tmp_path / "in.glb"
    merged_document().save(source)
    doc = load(source)
    report = apply(doc, Options(shadow_offset="ao", outline_width="curvature", preset="guilty-gear", rays=128))
    out = tmp_path / "out.glb"
    doc.save(out)
    ball, box = load(out).primitives()
    rgba = color(ball)
    accessor = ball.doc.json["accessors"][ball.attributes["COLOR_0"]]
    assert (accessor["type"], accessor["componentType"], accessor["normalized"]) == ("VEC4", 5121, True)
    assert np.array_equal(rgba[:, 1:3], np.ones((len(rgba), 2)))  # G, B untouched (white)
    near = ball.positions[:, 2] > 0.8  # ball vertices by the box: occluded, so below the neutral 0.5
    far = ball.positions[:, 2] < 0.0
    assert rgba[near, 0].min() < 0.35 and np.all(np.rint(rgba[far, 0] * 255) == 128)  # 0.5 stored as 128/255
    assert np.rint(rgba[:, 0].max() * 255) <= 128
    width = color(box)[:, 3]
    assert width.min() >= 0.2 - 1 / 255 and width.max() <= 1.0 and width.min() < 0.5  # box corners: thin
    assert ball.json["extras"]["toonprep"]["masks"] == {
        "channel": "COLOR_0", "components": "ra", "offset": "r", "width": "a", "accessor": ball.attributes["COLOR_0"],
        "extras_created": True, "order": 0}
    steps = load(out).recorded_steps()
    assert steps[-1]["name"] == "bake-masks" and steps[-1]["options"]["rays"] == 128
    assert report["components"] == {"offset": "r", "width": "a"}
    reports = validator.validate_many([source, out])
    assert validator.new_issues(reports[source], reports[out]) == []


def test_rebake_is_byte_identical_and_remove_restores_the_input(tmp_path):
    source = tmp_path / "in.glb"
    bowl_document().save(source)
    once, twice = tmp_path / "once.glb", tmp_path / "twice.glb"
    for flag in (["--outline-width", "thickness"], ["--outline-width", "ao"]):
        args = ["--shadow-offset", "ao", *flag, "-q"]
        assert main(["bake-masks", str(source), "-o", str(once), *args]) == 0
        assert main(["bake-masks", str(once), "-o", str(twice), *args]) == 0
        assert once.read_bytes() == twice.read_bytes()
    doc = load(twice)
    assert remove(doc)["primitives"] == 2
    doc.save(tmp_path / "removed.glb")
    assert (tmp_path / "removed.glb").read_bytes() == source.read_bytes()


def test_paint_over_a_bake_survives_rebaking(tmp_path):
    source = tmp_path / "in.glb"
    bowl_document().save(source)
    baked = tmp_path / "baked.glb"
    assert main(["bake-masks", str(source), "-o", str(baked), "--shadow-offset", "ao", "-q"]) == 0
    session = PaintSession(load(baked))
    point = (0.0, 0.0, -1.0)  # the ball's open side: baked 0.5
    session.apply(Stroke(Brush("mask", 0.4, 1.0, channel="color.r", value=1.0), (point,)))
    session.write()
    painted = tmp_path / "painted.glb"
    session.doc.save(painted)
    before = color(load(painted).primitives()[0])
    touched = before[:, 0] != color(load(baked).primitives()[0])[:, 0]
    assert touched.sum() > 5
    # a re-bake with other settings: the painted vertices keep the paint, the others get the new bake
    rebaked, again = tmp_path / "rebaked.glb", tmp_path / "again.glb"
    args = ["--shadow-offset", "ao", "--offset-strength", "0.5", "-q"]
    assert main(["bake-masks", str(painted), "-o", str(rebaked), *args]) == 0
    after = color(load(rebaked).primitives()[0])
    assert np.array_equal(after[touched, 0], before[touched, 0])
    fresh = tmp_path / "fresh.glb"
    assert main(["bake-masks", str(source), "-o", str(fresh), *args]) == 0
    expected = color(load(fresh).primitives()[0])
    assert np.array_equal(after[~touched], expected[~touched]) and not np.array_equal(after, expected)
    assert main(["bake-masks", str(rebaked), "-o", str(again), *args]) == 0
    assert again.read_bytes() == rebaked.read_bytes()  # and the paint survives every later re-bake
    assert main(["bake-masks", str(rebaked), "-o", str(again), *args, "--overwrite"]) == 0
    assert np.array_equal(color(load(again).primitives()[0]), expected)  # --overwrite re-bakes painted vertices
    reports = validator.validate_many([source, rebaked])
    assert validator.new_issues(reports[source], reports[rebaked]) == []


def test_data_in_the_set_needs_overwrite_and_comes_back(tmp_path, capsys):
    rng = np.random.default_rng(1)
    colors = rng.uniform(0.1, 0.9, (642, 4))
    source = tmp_path / "in.glb"
    bowl_document(colors).save(source)
    out = tmp_path / "out.glb"
    assert main(["bake-masks", str(source), "-o", str(out), "--shadow-offset", "ao"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("toonprep: error: ")
    assert "COLOR_0.r" in err[0] and "--overwrite" in err[0]
    assert not out.exists()
    # into a free set instead: COLOR_1 of the ball (the box has no COLOR_0 yet, so its COLOR_1 would leave a gap)
    assert main(["bake-masks", str(source), "-o", str(out), "--shadow-offset", "ao",
                 "--offset-channel", "color:1.r"]) == 2
    assert "no COLOR_0" in capsys.readouterr().err
    assert main(["bake-masks", str(source), "-o", str(out), "--shadow-offset", "ao", "--overwrite", "-q"]) == 0
    ball = load(out).primitives()[0]
    kept = ball.json["extras"]["toonprep"]["masks.original.COLOR_0"]
    assert kept == {"attribute": "_TOONPREP_MASKS_ORIGINAL_COLOR_0", "channel": "COLOR_0", "position": 2}
    assert list(ball.attributes)[-1] == kept["attribute"]  # a vertex attribute, after the others
    assert np.allclose(ball.doc.read_accessor(ball.attributes[kept["attribute"]]), colors.astype(np.float32))
    assert validator.new_issues(validator.validate(source), validator.validate(out), unused=True) == []
    assert np.allclose(color(ball)[:, 1:], colors[:, 1:].astype(np.float32))  # only R written
    doc = load(out)
    remove(doc)
    doc.save(tmp_path / "removed.glb")
    assert (tmp_path / "removed.glb").read_bytes() == source.read_bytes()


def test_a_mask_paint_painted_is_kept_unless_asked(tmp_path, capsys):
    source = tmp_path / "in.glb"
    bowl_document().save(source)
    session = PaintSession(load(source))
    session.apply(Stroke(Brush("mask", 0.5, 1.0, channel="color.a", value=0.3), ((0.0, 0.0, -1.0),)))
    session.write()
    painted = tmp_path / "painted.glb"
    session.doc.save(painted)
    out = tmp_path / "out.glb"
    assert main(["bake-masks", str(painted), "-o", str(out), "--outline-width", "curvature"]) == 2
    assert "paint painted" in capsys.readouterr().err
    assert main(["bake-masks", str(painted), "-o", str(out), "--shadow-offset", "ao", "-q"]) == 0  # R is free
    assert np.array_equal(color(load(out).primitives()[0])[:, 3], color(load(painted).primitives()[0])[:, 3])


def test_bad_options_are_one_line(tmp_path, capsys):
    source = tmp_path / "in.glb"
    bowl_document().save(source)
    for args, words in ((["--rays", "0", "--shadow-offset", "ao"], "rays"), ([], "nothing to bake"),
                        (["--shadow-offset", "ao", "--width-range", "0.8:0.2", "--outline-width", "ao"], "range"),
                        (["--shadow-offset", "ao", "--outline-width", "ao", "--width-channel", "color:0.r"],
                         "different components")):
        assert main(["bake-masks", str(source), "-o", str(tmp_path / "x.glb"), *args]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0], err
        assert not (tmp_path / "x.glb").exists()


def test_the_step_runs_in_a_pipeline(tmp_path):
    from toonprep.steps import options_from_dict, step_module

    options = options_from_dict("bake-masks", {"shadow-offset": "ao", "outline-width": "ao", "rays": 16,
                                               "width-range": [0.3, 0.9]})
    assert options.width_range == (0.3, 0.9)
    doc = bowl_document()
    step_module("bake-masks").apply(doc, options)
    width = color(doc.primitives()[0])[:, 3]
    assert width.min() >= 0.3 - 1 / 255 and width.max() <= 0.9 + 1 / 255


@pytest.mark.parametrize("name", ["LeePerrySmith.glb", "CesiumMan.glb"])
def test_corpus_models(tmp_path, name):
    source = MODELS / name
    if not source.exists():
        pytest.skip(f"{source} not found")
    out = tmp_path / "out.glb"
    assert main(["bake-masks", str(source), "-o", str(out), "--shadow-offset", "ao", "--outline-width", "curvature",
                 "-q"]) == 0
    original, baked = load(source), load(out)
    for before, prim in zip(original.primitives(), baked.primitives(), strict=True):
        rgba = color(prim)
        assert 0.0 <= rgba[:, 0].min() < 0.4 and np.rint(rgba[:, 0].max() * 255) <= 128  # occluded somewhere
        assert rgba[:, 3].min() < 0.5 < rgba[:, 3].max()
        assert {k: v for k, v in before.attributes.items()} == {
            k: v for k, v in prim.attributes.items() if k != "COLOR_0"}
    assert original.json.get("skins") == baked.json.get("skins")
    assert original.json.get("animations") == baked.json.get("animations")
    reports = validator.validate_many([source, out])
    assert validator.new_issues(reports[source], reports[out]) == []


def test_masks_agree_across_seams():
    """Every copy of a split position gets one value (a seam would otherwise show in the shadow and outline)."""
    sphere = trimesh.creation.icosphere(subdivisions=3)
    points = sphere.vertices[sphere.faces.reshape(-1)]
    tri = np.arange(len(points)).reshape(-1, 3)
    masks = compute_masks(points, tri, points,  # unit sphere: the normal is the position
                          Options(shadow_offset="ao", outline_width="curvature", rays=16))
    _, first = np.unique(points, axis=0, return_inverse=True)
    for values in masks.values():
        spread = np.bincount(first.ravel(), values) / np.bincount(first.ravel())
        assert np.allclose(values, spread[first.ravel()])


def test_moving_off_a_set_the_bake_made_keeps_the_sets_contiguous(tmp_path, capsys):
    """Found by the data-loss hunt: masks moved from a COLOR_0 they created to COLOR_1 removed COLOR_0 and left
    COLOR_1 alone (MESH_PRIMITIVE_INDEXED_SEMANTIC_CONTINUITY). Now refused, naming the set to use. And undoing a
    bake on a set it created removed the set even where paint had painted another component since (that paint
    was lost): the set now stays with the paint, the bake's components back to white."""
    source, baked, moved = tmp_path / "in.glb", tmp_path / "baked.glb", tmp_path / "moved.glb"
    bowl_document().save(source)
    assert main(["bake-masks", str(source), "-o", str(baked), "--shadow-offset", "ao", "--rays", "8", "-q"]) == 0
    capsys.readouterr()
    assert main(["bake-masks", str(baked), "-o", str(moved), "--outline-width", "curvature", "--rays", "8",
                 "--width-channel", "color:1.a"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no COLOR_0 once the bake moves off it" in err[0] and not moved.exists(), err
    # a set that holds more than the bake (paint since) stays when the bake moves, so the move is fine then
    session = PaintSession(load(baked))
    for point in ((0.0, 0.0, -1.0), (0.0, 0.0, 1.5)):  # the ball and the box
        session.apply(Stroke(Brush("mask", 0.5, 1.0, channel="color.g", value=0.3), (point,)))
    session.write()
    session.doc.save(tmp_path / "painted.glb")
    assert main(["bake-masks", str(tmp_path / "painted.glb"), "-o", str(moved), "--outline-width", "curvature",
                 "--rays", "8", "--width-channel", "color:1.a", "--overwrite", "-q"]) == 0
    for prim, painted in zip(load(moved).primitives(), load(tmp_path / "painted.glb").primitives(), strict=True):
        assert "COLOR_0" in prim.attributes and "COLOR_1" in prim.attributes
        assert np.array_equal(color(prim)[:, 1], color(painted)[:, 1])  # the paint in G stays
        assert np.all(color(prim)[:, 0] == 1.0)  # the offset the bake wrote there is gone (white again)
    reports = validator.validate_many([source, moved])
    assert validator.new_issues(reports[source], reports[moved]) == []
