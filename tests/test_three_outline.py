"""shaders/engines/three/toonprep-three.js in real headless chromium (three r181, SwiftShader WebGL2).

The page (tests/three_pages) draws the surface unlit white and the hull black on pure green without antialiasing;
a *tear pixel* is a background pixel touching the surface (4-neighbourhood): a closed outline has none. The baked
channel must give (about) none where the lighting normals give many, at the bind pose, at an animation frame and at
morph weight 1; shader compile errors and any console error fail.
"""

from __future__ import annotations

import json
from pathlib import Path

import browser
import numpy as np
import pytest

from toonprep.geometry.shapes import closed_cylinder, split_box, split_flat
from toonprep.gltf import load
from toonprep.gltf.build import add_material, add_mesh, new_document
from toonprep.steps import options_from_dict, step_module

ROOT = Path(__file__).resolve().parents[1]
PAGES = ROOT / "tests" / "three_pages"
MODULE_DIR = ROOT / "shaders" / "engines" / "three"
MODELS = ROOT.parent / "shared" / "models"
GREEN, WHITE, BLACK = (0, 255, 0), (255, 255, 255), (0, 0, 0)


def tear_pixels(image: np.ndarray) -> int:
    """Background pixels with a surface pixel among their 4 neighbours (a 1-pixel staircase line is closed)."""
    background = np.all(image == GREEN, axis=-1)
    surface = np.all(image == WHITE, axis=-1)
    near = surface.copy()
    near[1:] |= surface[:-1]
    near[:-1] |= surface[1:]
    near[:, 1:] |= surface[:, :-1]
    near[:, :-1] |= surface[:, 1:]
    return int((background & near).sum())


def bake(source: Path, out: Path, **options) -> Path:
    doc = load(source)
    step_module("bake-outline-normals").apply(doc, options_from_dict("bake-outline-normals", options))
    doc.save(out)
    return out


def hard_shapes(path: Path) -> Path:
    """A split box, a flat-shaded cylinder and a flat-shaded, scaled box (world-unit widths honour node scale)."""
    doc = new_document("three tests")
    white = add_material(doc, "White")
    p, n, _, t = split_box((0.75, 0.75, 0.75))
    add_mesh(doc, "Box", {"POSITION": p, "NORMAL": n}, t, material=white, translation=(-1.3, 0, 0))
    positions, triangles = closed_cylinder(0.45, 0.9, segments=7)
    p, n, _, t = split_flat(positions, triangles)
    add_mesh(doc, "Prism", {"POSITION": p, "NORMAL": n}, t, material=white, translation=(0.0, -0.45, 0))
    p, n, _, t = split_box((0.25, 0.25, 0.25))
    add_mesh(doc, "Scaled", {"POSITION": p, "NORMAL": n}, t, material=white, translation=(1.3, 0, 0))
    doc.json["nodes"][-1]["scale"] = [3.0, 3.0, 3.0]
    doc.save(path)
    return path


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The test page served with three, the module and a folder of test files (yields (base URL, folder))."""
    browser.require()
    files = tmp_path_factory.mktemp("three-files")
    mounts = {"/three/": browser.THREE_DIR, "/toonprep/": MODULE_DIR, "/engines/": MODULE_DIR.parent, "/m/": files}
    with browser.serve(PAGES, mounts=mounts) as base:
        yield base, files


def corpus(name: str) -> Path:
    path = MODELS / name
    if not path.is_file():
        pytest.skip(f"real model corpus not found at {MODELS}")
    return path


def measure(site, tmp_path, name: str, states: list[dict], load: dict | None = None, size=(512, 512)):
    """Load /m/NAME once per source, render each state; returns ({source: [tears per state]}, result)."""
    base, _ = site
    actions: list[dict] = [{"wait": "window.ready === true"}]
    for source in ("auto", "normal"):
        options = {"source": source, **(load or {})}
        actions.append({"eval": f"T.load('/m/{name}', {json.dumps(options)})", "name": f"info-{source}"})
        for i, state in enumerate(states):
            actions.append({"eval": f"(T.pose({json.dumps(state)}), T.render())", "name": f"render-{source}-{i}"})
            actions.append({"screenshot": f"{source}-{i}.png", "selector": "#view"})
    url = f"{base}index.html?w={size[0]}&h={size[1]}"
    result = browser.run(url, actions, out_dir=tmp_path, viewport=size)
    assert result.console_errors == [], result.console_errors
    assert not result.blocked and not result.failed, (result.blocked, result.failed)
    tears = {s: [tear_pixels(browser.load_png(tmp_path / f"{s}-{i}.png")) for i in range(len(states))]
             for s in ("auto", "normal")}
    for i in range(len(states)):
        image = browser.load_png(tmp_path / f"auto-{i}.png")
        assert np.all(image == WHITE, axis=-1).sum() > 500, "the model is not in the picture"
        assert np.all(image == BLACK, axis=-1).sum() > 200, "no outline drawn"
    return tears, result


def test_hard_edged_shapes_baked_closed_lighting_torn(site, tmp_path):
    _, files = site
    hard_shapes(files / "shapes.glb")
    bake(files / "shapes.glb", files / "shapes.toon.glb")
    tears, result = measure(site, tmp_path, "shapes.toon.glb", [{}], size=(640, 360))
    assert result.results["info-auto"]["hulls"] == 3
    assert {s["channel"] for s in result.results["info-auto"]["sources"]} == {"_OUTLINE_NORMAL"}
    assert tears["auto"][0] <= 2, tears
    assert tears["normal"][0] > 50, tears


@pytest.mark.parametrize("name, animation, time", [
    ("Fox.glb", "Run", 0.4), ("RiggedFigure.glb", 0, 0.6), ("CesiumMan.glb", 0, 1.0)])
def test_skinned_hull_follows_the_animation(site, tmp_path, name, animation, time):
    _, files = site
    baked = bake(corpus(name), files / f"{name}.toon.glb")
    tears, result = measure(site, tmp_path, baked.name, [{}, {"animation": animation, "time": time}])
    assert any(m["skinned"] for m in result.results["info-auto"]["meshes"])
    assert tears["auto"] == [0, 0] or max(tears["auto"]) <= 3, tears
    # The posed frame differs from the bind pose (else the test would not show that the hull follows the skin).
    bind, posed = (browser.load_png(tmp_path / f"auto-{i}.png") for i in (0, 1))
    assert np.mean(np.any(bind != posed, axis=-1)) > 0.002
    if name != "CesiumMan.glb":  # CesiumMan's lighting normals are already continuous (only UV seams split)
        assert min(tears["normal"]) > 20, tears


def test_hull_without_skinning_would_tear(site, tmp_path):
    """The metric catches a hull left in the bind pose (the old snippet's bug): the same hulls drawn as plain
    meshes, which ignore the skeleton, tear on the posed body, so the zero above means the hull is skinned."""
    base, files = site
    bake(corpus("Fox.glb"), files / "fox-static.toon.glb")
    actions = [{"wait": "window.ready === true"}, {"eval": "T.load('/m/fox-static.toon.glb')"},
               {"eval": "T.unskinHulls()", "name": "replaced"},
               {"eval": "(T.pose({animation: 'Run', time: 0.4}), T.render())"},
               {"screenshot": "static.png", "selector": "#view"}]
    result = browser.run(base + "index.html", actions, out_dir=tmp_path)
    assert result.console_errors == []
    assert result.results["replaced"] == 1
    assert tear_pixels(browser.load_png(tmp_path / "static.png")) > 50


def test_shipped_snippet_draws_the_module_hull(site, tmp_path):
    """shaders/engines/threejs_outline.vert in a hand-made ShaderMaterial on the posed Fox: closed, and the same
    pixels as addOutlineHull."""
    base, files = site
    bake(corpus("Fox.glb"), files / "fox-snippet.toon.glb")
    pose = json.dumps({"animation": "Run", "time": 0.4})
    actions = [{"wait": "window.ready === true"}, {"eval": "T.load('/m/fox-snippet.toon.glb')"},
               {"eval": f"(T.pose({pose}), T.render())"}, {"screenshot": "module.png", "selector": "#view"},
               {"eval": "T.snippetHulls('/engines/threejs_outline.vert')", "name": "hulls"},
               {"eval": f"(T.pose({pose}), T.render())"}, {"screenshot": "snippet.png", "selector": "#view"}]
    result = browser.run(base + "index.html", actions, out_dir=tmp_path)
    assert result.console_errors == []
    assert result.results["hulls"] == 1
    module, snippet = (browser.load_png(tmp_path / f"{k}.png") for k in ("module", "snippet"))
    assert tear_pixels(snippet) == 0
    assert np.all(snippet == BLACK, axis=-1).sum() > 500
    assert np.mean(np.any(module != snippet, axis=-1)) < 0.001


@pytest.mark.parametrize("preset", ["threejs", "liltoon", "unity-uv", "tangent"])
def test_morphing_cube_keeps_its_outline_closed(site, tmp_path, preset):
    _, files = site
    extra = {"overwrite": True} if preset == "tangent" else {}  # the cube has its own TANGENT
    baked = bake(morph_cube(files / "amc.glb"), files / f"amc-{preset}.glb", preset=preset, **extra)
    states = [{"morph": [0, 0]}, {"morph": [1, 0]}, {"morph": [0, 1]}, {"morph": [0.5, 0.5]}]
    tears, result = measure(site, tmp_path, baked.name, states, load={"view": {"az": 35, "el": 25}, "width": 6})
    info = result.results["info-auto"]
    channel = {"threejs": "_outline_normal", "liltoon": "color", "unity-uv": "uv3", "tangent": "tangent"}[preset]
    assert channel in info["meshes"][0]["morphChannels"] or preset == "liltoon"
    assert info["sources"][0]["attribute"] == channel
    assert info["sources"][0]["tangentSpace"] is (preset in ("liltoon", "unity-uv"))
    assert max(tears["auto"]) <= 3, tears
    assert min(tears["normal"][:3]) > 10, tears
    # The morph really moves the shape.
    rest, morphed = (browser.load_png(tmp_path / f"auto-{i}.png") for i in (0, 1))
    assert np.mean(np.any(rest != morphed, axis=-1)) > 0.01


def morph_cube(out: Path) -> Path:
    """AnimatedMorphCube with a usable tangent frame. Its own TANGENT lies along NORMAL on two faces (no frame:
    the bake notes that shaders cannot decode there), so every TANGENT becomes a unit vector orthogonal to the
    normal (w = 1) and its morph deltas are dropped (three.js does not morph tangents)."""
    doc = load(corpus("AnimatedMorphCube.glb"))
    for prim in doc.primitives():
        normals = prim.attribute("NORMAL").astype(np.float64)
        axis = np.where(np.abs(normals[:, 1:2]) > 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        tangent = np.cross(axis, normals)
        tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
        prim.set_attribute("TANGENT", np.c_[tangent, np.ones(len(tangent))].astype(np.float32))
        for target in prim.json.get("targets", []):
            target.pop("TANGENT", None)
    doc.save(out)
    return out


def morph_applied(source: Path, out: Path, target: int) -> Path:
    """``source`` with morph target ``target`` applied at weight 1 and all targets removed (a static mesh)."""
    doc = load(source)
    for prim in doc.primitives():
        for name in ("POSITION", "NORMAL"):
            delta = prim.target_attribute(target, name)
            if delta is not None:
                prim.set_attribute(name, prim.attribute(name) + delta)
        prim.json.pop("targets", None)
    for mesh in doc.json["meshes"]:
        mesh.pop("weights", None)
        mesh.pop("extras", None)
    doc.json.pop("animations", None)
    doc.save(out)
    return out


@pytest.mark.parametrize("preset", ["threejs", "unity-uv"])
def test_morph_deltas_loaded_by_the_plugin(site, tmp_path, preset):
    """At weight 1 the hull of the morphing cube is the hull of the morphed shape baked on its own; without the
    plugin (GLTFLoader alone drops the channel's deltas) it is not."""
    base, files = site
    cube = morph_cube(files / "amc-fixed.glb")
    bake(cube, files / f"amc-plugin-{preset}.glb", preset=preset)
    bake(morph_applied(cube, files / "amc-static.glb", 1), files / f"amc-static-{preset}.glb", preset=preset)
    view = {"eye": [3.0, 2.1, 3.6], "target": [0, 0, 0], "fov": 35, "near": 0.1, "far": 50}
    actions = [{"wait": "window.ready === true"}]
    for label, name, plugin, morph in (("with", f"amc-plugin-{preset}.glb", True, [0, 1]),
                                       ("without", f"amc-plugin-{preset}.glb", False, [0, 1]),
                                       ("reference", f"amc-static-{preset}.glb", True, None)):
        options = {"view": view, "plugin": plugin, "width": 6}
        actions += [{"eval": f"T.load('/m/{name}', {json.dumps(options)})", "name": label},
                    {"eval": f"(T.pose({json.dumps({'morph': morph})}), T.render())"},
                    {"screenshot": f"{label}.png", "selector": "#view"}]
    result = browser.run(base + "index.html", actions, out_dir=tmp_path)
    assert result.console_errors == []
    channel = {"threejs": "_outline_normal", "unity-uv": "uv3"}[preset]
    assert channel in result.results["with"]["meshes"][0]["morphChannels"]
    assert channel not in result.results["without"]["meshes"][0]["morphChannels"]
    images = {k: browser.load_png(tmp_path / f"{k}.png") for k in ("with", "without", "reference")}
    outline = np.all(images["reference"] == BLACK, axis=-1).sum()
    assert outline > 1000
    differ = {k: int(np.any(images[k] != images["reference"], axis=-1).sum()) for k in ("with", "without")}
    assert differ["with"] <= 0.005 * outline, (differ, outline)
    assert differ["without"] >= 0.03 * outline, (differ, outline)


def test_unbaked_mesh_falls_back_with_one_warning(site, tmp_path):
    base, files = site
    hard_shapes(files / "plain.glb")
    actions = [{"wait": "window.ready === true"}, {"eval": "T.load('/m/plain.glb')", "name": "info"},
               {"eval": "T.render()"}, {"screenshot": "plain.png", "selector": "#view"}]
    result = browser.run(base + "index.html", actions, out_dir=tmp_path)
    warnings = [w for w in result.console_warnings if w.startswith("toonprep:")]
    assert len(warnings) == 1 and "Box, Prism, Scaled" in warnings[0], warnings
    assert result.results["info"]["hulls"] == 3
    assert {s["encoding"] for s in result.results["info"]["sources"]} == {"normal"}
    assert tear_pixels(browser.load_png(tmp_path / "plain.png")) > 50


def outline_rows(image: np.ndarray) -> list[int]:
    """Per object, left to right: the rows of outline above and below it in the middle fifth of its columns."""
    white_columns = np.all(image == WHITE, axis=-1).any(axis=0)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], white_columns.astype(int), [0]])))
    rows = []
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        middle = slice(start + 2 * (stop - start) // 5, start + 3 * (stop - start) // 5 + 1)
        rows.append(int(np.all(image[:, middle] == BLACK, axis=-1).all(axis=1).sum()))
    return rows


def test_widths_world_units_honour_node_scale_and_pixels(site, tmp_path):
    """Box (1 unit wide) and Scaled (a 0.25 box scaled by 3): the same world width gives the same outline on both
    (a push in object space would make Scaled's three times thicker); world widths thin with distance, pixel
    widths do not."""
    base, files = site
    bake(hard_shapes(files / "w.glb"), files / "w.toon.glb")
    view = {"eye": [0, 0, 6], "target": [0, 0, 0], "fov": 35, "near": 0.1, "far": 50}
    far_view = {**view, "eye": [0, 0, 12]}
    actions = [{"wait": "window.ready === true"}]
    for units, width in (("world", 0.08), ("pixels", 6)):
        options = {"units": units, "width": width, "view": view}
        actions.append({"eval": f"T.load('/m/w.toon.glb', {json.dumps(options)})"})
        for label, v in (("near", view), ("far", far_view)):
            actions += [{"eval": f"(T.frame({json.dumps(v)}), T.render())"},
                        {"screenshot": f"{units}-{label}.png", "selector": "#view"}]
    result = browser.run(f"{base}index.html?w=800&h=400", actions, out_dir=tmp_path, viewport=(800, 400))
    assert result.console_errors == []
    rows = {k.removesuffix(".png"): outline_rows(browser.load_png(v)) for k, v in result.screenshots.items()}
    box, prism, scaled = rows["world-near"]
    assert box >= 4 and abs(box - scaled) <= 2, rows
    assert rows["world-far"][0] < box - 2, rows
    assert abs(rows["pixels-near"][0] - rows["pixels-far"][0]) <= 1, rows
    assert abs(rows["pixels-near"][0] - rows["pixels-near"][2]) <= 1, rows


def test_shader_compile_errors_reach_the_console(site, tmp_path):
    base, _ = site
    result = browser.run(base + "index.html", [{"wait": "window.ready === true"}, {"eval": "T.broken()"}],
                         out_dir=tmp_path)
    assert any("Shader Error" in e or "shader" in e.lower() for e in result.console_errors), result.console


def test_instanced_meshes_are_left_alone(site, tmp_path):
    base, _ = site
    result = browser.run(base + "index.html", [{"wait": "window.ready === true"},
                                               {"eval": "T.instancedCheck()", "name": "counts"}], out_dir=tmp_path)
    assert result.results["counts"] == {"hulls": 1, "toonMaterials": 1, "instancedMaterial": "MeshStandardMaterial"}


def test_plugin_keeps_morph_weights_and_target_names(site, tmp_path):
    """The plugin adds morph attributes without resetting what GLTFLoader set up from the file."""
    base, files = site
    doc = load(morph_cube(files / "amc-named.glb"))
    step_module("bake-outline-normals").apply(doc, options_from_dict("bake-outline-normals", {}))
    doc.json["meshes"][0]["extras"] = {"targetNames": ["thin", "angle"]}
    doc.json["meshes"][0]["weights"] = [0.25, 0.5]
    doc.save(files / "amc-named.toon.glb")
    result = browser.run(base + "index.html", [{"wait": "window.ready === true"},
                                               {"eval": "T.load('/m/amc-named.toon.glb')", "name": "info"}],
                         out_dir=tmp_path)
    mesh = result.results["info"]["meshes"][0]
    assert mesh["morphNames"] == ["thin", "angle"]
    assert mesh["morphWeights"] == [0.25, 0.5]
    assert "_outline_normal" in mesh["morphChannels"]


def test_plugin_keeps_the_normal_layer_starts_off_the_gpu(site, tmp_path):
    """A normal edit keeps where it starts as a vertex attribute (_TOONPREP_NORMAL_START_k, 12 bytes a vertex):
    GLTFLoader alone gives it to the geometry (and so to the GPU); the plugin deletes it, the normals stay."""
    base, files = site
    doc = load(hard_shapes(files / "layered-source.glb"))
    step_module("edit-normals").apply(doc, options_from_dict("edit-normals", {"operation": "radial", "id": "round"}))
    doc.save(files / "layered.glb")
    actions = [{"wait": "window.ready === true"}]
    for label, plugin in (("with", True), ("without", False)):
        actions.append({"eval": f"T.load('/m/layered.glb', {json.dumps({'plugin': plugin})})", "name": label})
    result = browser.run(base + "index.html", actions, out_dir=tmp_path)
    assert result.console_errors == []
    starts = {label: [[a for a in m["attributes"] if a.startswith("_toonprep_normal_start_")]
                      for m in result.results[label]["meshes"]] for label in ("with", "without")}
    assert starts["without"] == [["_toonprep_normal_start_0"]] * 3
    assert starts["with"] == [[]] * 3
    assert all("normal" in m["attributes"] for m in result.results["with"]["meshes"])


def test_plugin_keeps_the_channels_a_bake_replaced_off_the_gpu(site, tmp_path):
    """The tangent preset over a TANGENT a morph target moves keeps the replaced TANGENT and its deltas as
    _TOONPREP_OUTLINE_ORIGINAL_TANGENT (what removing the bake puts back): GLTFLoader alone gives it to the
    geometry (and the plugin of before loaded its deltas as a morph channel); the plugin deletes it and loads no
    morph channel of it; the baked TANGENT stays."""
    base, files = site
    doc = load(ROOT / "tests" / "references" / "originals_v1" / "input.glb")
    step_module("bake-outline-normals").apply(doc, options_from_dict("bake-outline-normals",
                                                                     {"preset": "tangent", "overwrite": True}))
    doc.save(files / "kept.glb")
    assert "_TOONPREP_OUTLINE_ORIGINAL_TANGENT" in doc.json["meshes"][1]["primitives"][0]["targets"][0]
    actions = [{"wait": "window.ready === true"}]
    for label, plugin in (("with", True), ("without", False)):
        actions.append({"eval": f"T.load('/m/kept.glb', {json.dumps({'plugin': plugin})})", "name": label})
    result = browser.run(base + "index.html", actions, out_dir=tmp_path)
    assert result.console_errors == []
    kept = "_toonprep_outline_original_tangent"
    meshes = {label: result.results[label]["meshes"] for label in ("with", "without")}
    assert [kept in m["attributes"] for m in meshes["without"]] == [False, True]  # the Cube had a TANGENT
    assert [kept in m["attributes"] or kept in m["morphChannels"] for m in meshes["with"]] == [False, False]
    assert all("tangent" in m["attributes"] for m in meshes["with"])
