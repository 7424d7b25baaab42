"""`toonprep preview` end to end: documents in, pictures out, measured with numbers.

The hull-gap measure: background pixels that touch the surface's silhouette (its 8-neighbour dilation), in an
image drawn without antialiasing with an 8-pixel hull. A torn hull (split normals) leaves wedges of background that
reach the silhouette at its corners; a hull along welded outline normals is closed, so it covers every pixel
around the silhouette. The "baked" normals come both from an
independent bake (exact-position weld, summed face normals) and from the bake-outline-normals step.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest_preview import reference  # noqa: F401  (fixture)
from meshes import cube_document
from PIL import Image, ImageSequence
from scipy import ndimage

from toonprep.gltf import load
from toonprep.gltf.build import add_material, add_mesh, new_document
from toonprep.preview.images import decode_image
from toonprep_cli.main import main

GREEN, RED = "#00ff00", "#ff0000"
EXACT = ["--samples", "0", "--background", GREEN, "--outline-color", RED, "--size", "256x256"]


pytestmark = pytest.mark.usefixtures("renderer")  # every test here renders (conftest: skip or fail without GL)


def preview(tmp_path: Path, model: Path, *options: str) -> np.ndarray:
    out = tmp_path / "out.png"
    assert main(["preview", str(model), "-o", str(out), "-q", *options]) == 0
    return decode_image(out.read_bytes())


def is_color(image: np.ndarray, hex_color: str) -> np.ndarray:
    rgb = [int(hex_color[i : i + 2], 16) for i in (1, 3, 5)]
    return (image[..., :3] == rgb).all(axis=-1)


def disk(radius: int) -> np.ndarray:
    y, x = np.mgrid[-radius : radius + 1, -radius : radius + 1]
    return x * x + y * y <= radius * radius


def sphere_document(subdivisions: int = 4):
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=subdivisions)
    positions = np.asarray(mesh.vertices, np.float32)
    doc = new_document("test sphere")
    material = add_material(doc, "Orange", (0.8, 0.5, 0.3, 1.0))
    add_mesh(doc, "Sphere", {"POSITION": positions, "NORMAL": positions}, np.asarray(mesh.faces), material=material)
    return doc


def bake_independently(doc) -> None:
    """_OUTLINE_NORMAL = normalised sum of the face normals around each position, welded over each mesh."""
    for mesh_index in range(len(doc.json["meshes"])):
        prims = [p for p in doc.primitives() if p.mesh_index == mesh_index]
        positions = [p.positions for p in prims]
        _, ids = np.unique(np.concatenate(positions), axis=0, return_inverse=True)
        ids = ids.reshape(-1)
        sums = np.zeros((ids.max() + 1, 3))
        start = 0
        for prim, p in zip(prims, positions, strict=True):
            t = prim.triangles
            face = np.cross(p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]]).astype(np.float64)
            for k in range(3):
                np.add.at(sums, ids[start + t[:, k]], face)
            start += len(p)
        sums /= np.maximum(np.linalg.norm(sums, axis=1, keepdims=True), 1e-30)
        start = 0
        for prim, p in zip(prims, positions, strict=True):
            prim.set_attribute("_OUTLINE_NORMAL", sums[ids[start : start + len(p)]].astype(np.float32))
            start += len(p)


def hull_gaps(tmp_path: Path, model: Path, source: str, camera: str, width: int = 8) -> int:
    view = [*EXACT, "--size", "384x384", "--camera", camera]
    surface = preview(tmp_path, model, *view, "--outline", "none")
    hull = preview(tmp_path, model, *view, "--outline", "hull", "--outline-width", str(width),
                   "--outline-source", source)
    silhouette = ~is_color(surface, GREEN)
    assert silhouette.mean() > 0.02
    touching = ndimage.binary_dilation(silhouette, structure=np.ones((3, 3)))
    return int((touching & is_color(hull, GREEN)).sum())


# -- proofs the issue asks for ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["Box.glb", "SuzanneDraco.glb", "ShapeCollection.glb"])
def test_corpus_hull_gaps_raw_but_none_when_baked(tmp_path, models_dir, name):
    doc = load(models_dir / name)
    bake_independently(doc)
    baked = tmp_path / "baked.glb"
    doc.save(baked)
    for camera in ("30,20", "120,10", "200,-15"):
        assert hull_gaps(tmp_path, models_dir / name, "normal", camera) > 0, camera
        assert hull_gaps(tmp_path, baked, "auto", camera) == 0, camera


@pytest.mark.parametrize("name", ["Box.glb", "SuzanneDraco.glb", "ShapeCollection.glb"])
def test_hull_gaps_with_the_bake_step(tmp_path, models_dir, name):
    from toonprep.steps import bake_outline_normals as step

    doc = load(models_dir / name)
    step.apply(doc, step.Options())
    doc.save(tmp_path / "baked.glb")
    for camera in ("30,20", "120,10", "200,-15"):
        assert hull_gaps(tmp_path, tmp_path / "baked.glb", "auto", camera) == 0, camera


def test_bands_3_show_three_lit_shades_and_the_floor(tmp_path):
    sphere_document(5).save(tmp_path / "sphere.glb")
    image = preview(tmp_path, tmp_path / "sphere.glb", *EXACT, "--bands", "3", "--outline", "none",
                    "--camera", "0,0", "--light", "1,0,0")
    lit = image[~is_color(image, GREEN)][:, :3]
    colors = np.unique(lit, axis=0)
    assert len(colors) == 4
    # Same hue, four brightness levels: the floor (0.12) and the bands 1/3, 2/3, 1 of the base colour.
    base = np.array([0.8, 0.5, 0.3])
    shades = np.array([0.12, 1 / 3, 2 / 3, 1.0])[:, None] * base
    expected = np.rint(255 * np.where(shades <= 0.0031308, 12.92 * shades, 1.055 * shades ** (1 / 2.4) - 0.055))
    assert np.abs(np.sort(colors, axis=0).astype(int) - np.sort(expected, axis=0)).max() <= 1


def test_geometry_silhouettes_from_build_adjacency_close_a_ring(tmp_path):
    from toonprep.steps import build_adjacency

    doc = sphere_document(3)
    build_adjacency.apply(doc, build_adjacency.Options())
    doc.save(tmp_path / "sphere.glb")
    image = preview(tmp_path, tmp_path / "sphere.glb", *EXACT, "--outline", "geometry", "--outline-width", "3")
    ring = is_color(image, RED)
    assert ndimage.label(ring, structure=np.ones((3, 3)))[1] == 1
    regions, count = ndimage.label(~ring)
    assert count == 2 and regions[128, 128] != regions[0, 0]


# -- options ------------------------------------------------------------------------------------------------


def textured_cube_document():
    """The split cube with one UV square per face (so tangents can be generated)."""
    from meshes import split_cube

    positions, normals, triangles = split_cube()
    uvs = np.tile(np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32), (6, 1))
    doc = new_document("textured cube")
    material = add_material(doc, "Grey", (0.7, 0.7, 0.7, 1.0))
    add_mesh(doc, "Cube", {"POSITION": positions, "NORMAL": normals, "TEXCOORD_0": uvs}, triangles,
             material=material)
    return doc


@pytest.mark.parametrize(
    "bake, expected",
    [
        (dict(preset="tangent"), "TANGENT (vector, object space)"),
        (dict(preset="liltoon"), "COLOR_0 (color, tangent space)"),
        (dict(target="color:0", space="object", encoding="unorm16"), "COLOR_0 (color, object space)"),
        (dict(preset="unity-uv"), "TEXCOORD_3 (octahedral, tangent space)"),
        (dict(target="uv:1", encoding="unorm16"), "TEXCOORD_1 (octahedral, tangent space)"),
        (dict(target="uv:1", space="object"), "TEXCOORD_1 (octahedral, object space)"),
    ],
)
def test_every_bake_target_decodes_to_the_same_hull(tmp_path, capsys, bake, expected):
    """The bake step's channels and encodings, read back by `--outline-source auto`, give the same hull as the
    plain object-space _OUTLINE_NORMAL (up to the quantisation of 8-bit colours: a few pixels)."""
    from toonprep.steps import bake_outline_normals as step

    pictures = []
    for options in (dict(), bake):
        doc = textured_cube_document()
        step.apply(doc, step.Options(**options))
        doc.save(tmp_path / "cube.glb")
        pictures.append(preview(tmp_path, tmp_path / "cube.glb", *EXACT, "--outline-width", "6", "--json"))
        assert json.loads(capsys.readouterr().out)["primitives"][0]["outline_normal"] == (
            "_OUTLINE_NORMAL (vector, object space)" if not options else expected)
    reference_hull, hull = (is_color(p, RED) for p in pictures)
    assert reference_hull.sum() > 1000
    assert (reference_hull != hull).sum() <= 0.01 * reference_hull.sum()


def test_outline_source_names_a_channel_or_the_normals(tmp_path, capsys):
    doc = cube_document()
    bake_independently(doc)
    doc.save(tmp_path / "cube.glb")
    for source, expected in [("auto", "_OUTLINE_NORMAL (vector, object space)"), ("normal", "NORMAL"),
                             ("_OUTLINE_NORMAL:tangent", "NORMAL")]:  # no TANGENT: falls back, with a warning
        argv = ["preview", str(tmp_path / "cube.glb"), "-o", str(tmp_path / "c.png"), "--json",
                "--size", "64x64", "--outline-source", source]
        assert main(argv) == 0
        captured = capsys.readouterr()
        assert json.loads(captured.out)["primitives"][0]["outline_normal"] == expected
        assert ("warning" in captured.err) == (source.endswith(":tangent"))


def test_compare_puts_both_side_by_side_with_one_camera(tmp_path):
    cube_document().save(tmp_path / "a.glb")
    cube_document().save(tmp_path / "b.glb")
    image = preview(tmp_path, tmp_path / "a.glb", *EXACT, "--compare", str(tmp_path / "b.glb"))
    assert image.shape == (256, 512, 4)
    assert np.array_equal(image[:, :256], image[:, 256:])


def test_turntable_gif_has_n_frames_around_the_model(tmp_path):
    cube_document().save(tmp_path / "cube.glb")
    gif = tmp_path / "turn.gif"
    assert main(["preview", str(tmp_path / "cube.glb"), "--turntable", "6", "--gif", str(gif), "--size", "64x48",
                 "-q"]) == 0
    with Image.open(gif) as animation:
        frames = [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(animation)]
    assert len(frames) == 6 and frames[0].shape == (48, 64, 3)
    assert not np.array_equal(frames[0], frames[1])  # the cube turns (60 degrees: not symmetric)
    assert not (tmp_path / "cube.preview.png").exists()


def test_embedded_ramp_replaces_the_bands(tmp_path):
    from toonprep.steps import embed_ramp

    doc = sphere_document(4)
    stops = {"stops": "0:#203060,0.5:#203060,0.5:#f0e0c0,1:#f0e0c0", "interpolation": "constant"}
    embed_ramp.apply(doc, embed_ramp.Options(material="Orange", ramp=stops))
    doc.save(tmp_path / "ramped.glb")
    image = preview(tmp_path, tmp_path / "ramped.glb", *EXACT, "--ramp", "embedded", "--outline", "none")
    assert len(np.unique(image[~is_color(image, GREEN)][:, :3], axis=0)) == 2


@pytest.mark.parametrize("linear", [False, True])
def test_a_bands_ramp_file_reproduces_the_banded_shader(tmp_path, linear):
    """bake-ramp --bands 3 read with --ramp FILE (lambert indexing) gives the --bands 3 picture on the lit side
    (N.L > 0: the right half here), except where a lighting value falls inside a texel that holds a band edge (and 1
    level of rounding: 8-bit reads). The unlit side reads texel 0, whose centre value is the first band, not the
    floor that ceil(0) gives: that is bake-ramp's texel-centre rule."""
    sphere_document(5).save(tmp_path / "sphere.glb")
    ramp = tmp_path / "bands.png"
    assert main(["bake-ramp", "--bands", "3", "-o", str(ramp), "-q", *(["--linear"] if linear else [])]) == 0
    view = [*EXACT, "--outline", "none", "--camera", "0,0", "--light", "1,0,0"]
    banded = preview(tmp_path, tmp_path / "sphere.glb", *view, "--bands", "3")
    ramped = preview(tmp_path, tmp_path / "sphere.glb", *view, "--ramp", str(ramp), "--ramp-indexing", "lambert")
    lit = ~is_color(banded, GREEN)
    lit[:, : banded.shape[1] // 2 + 1] = False
    off = np.abs(banded.astype(int) - ramped.astype(int)).max(axis=2) > 1
    assert lit.sum() > 5000 and (off & lit).sum() < 0.005 * lit.sum()


def test_normals_are_drawn_as_lines(tmp_path):
    cube_document().save(tmp_path / "cube.glb")
    plain = preview(tmp_path, tmp_path / "cube.glb", *EXACT, "--outline", "none")
    lines = preview(tmp_path, tmp_path / "cube.glb", *EXACT, "--outline", "none", "--normals", "normal",
                    "--normals-length", "0.3")
    drawn = (plain != lines).any(axis=2)
    assert drawn.sum() > 50 and (drawn & is_color(plain, GREEN)).sum() > 20


def two_cubes(b_translation: float, b_scale: float):
    """Cube A at the origin and cube B (scaled by ``b_scale``) at x = ``b_translation``; B is mesh 1, node 1."""
    from meshes import split_cube

    doc = cube_document()
    positions, normals, triangles = split_cube()
    add_mesh(doc, "B", {"POSITION": positions * b_scale, "NORMAL": normals}, triangles,
             translation=(b_translation, 0.0, 0.0))
    return doc


def animated_cubes(skinned: bool):
    """:func:`two_cubes` (2, 1) with an animation "Slide": B's node (skinned: B's joint) goes from x = 2 to 4 over
    1 s, and B's morph target (it grows B by half) goes from weight 0 to 1."""
    doc = two_cubes(2.0, 1.0)
    prim = doc.primitives()[1]
    prim.json["targets"] = [{}]
    prim.set_target_attribute(0, "POSITION", 0.5 * prim.positions)
    doc.json["meshes"][1]["weights"] = [0.0]
    times = doc.add_accessor(np.array([0.0, 1.0], np.float32), bounds=True)
    moves = doc.add_accessor(np.array([[2, 0, 0], [4, 0, 0]], np.float32))
    weights = doc.add_accessor(np.array([0.0, 1.0], np.float32))
    moved = 1
    if skinned:
        prim.set_attribute("JOINTS_0", np.zeros((prim.vertex_count, 4), np.uint8))
        prim.set_attribute("WEIGHTS_0", np.tile(np.array([1, 0, 0, 0], np.float32), (prim.vertex_count, 1)))
        doc.json["nodes"].append({"name": "joint", "translation": [2.0, 0.0, 0.0]})
        moved = len(doc.json["nodes"]) - 1
        doc.json["scenes"][0]["nodes"].append(moved)
        doc.json["skins"] = [{"joints": [moved]}]
        doc.json["nodes"][1].update(skin=0, translation=[0.0, 5.0, 0.0])  # ignored: a skinned mesh follows joints
    doc.json["animations"] = [{
        "name": "Slide",
        "samplers": [{"input": times, "output": moves}, {"input": times, "output": weights}],
        "channels": [{"sampler": 0, "target": {"node": moved, "path": "translation"}},
                     {"sampler": 1, "target": {"node": 1, "path": "weights"}}],
    }]
    return doc


@pytest.mark.parametrize("skinned", [False, True])
def test_pose_samples_the_animation(tmp_path, skinned):
    """At t = 0.5 the animated scene looks like the still one with B at x = 3, grown by a quarter; without --pose
    (bind pose, default weights) like B at x = 2, unchanged."""
    animated_cubes(skinned).save(tmp_path / "animated.glb")
    two_cubes(3.0, 1.25).save(tmp_path / "posed.glb")
    two_cubes(2.0, 1.0).save(tmp_path / "rest.glb")
    images = {name: preview(tmp_path, tmp_path / f"{name}.glb", *EXACT) for name in ("posed", "rest")}
    posed = preview(tmp_path, tmp_path / "animated.glb", *EXACT, "--pose", "Slide:0.5")
    rest = preview(tmp_path, tmp_path / "animated.glb", *EXACT)
    assert (posed != images["posed"]).any(axis=2).mean() < 0.002
    assert (rest != images["rest"]).any(axis=2).mean() < 0.002
    assert (images["posed"] != images["rest"]).any(axis=2).mean() > 0.05


@pytest.mark.parametrize(
    "options, message",
    [
        (["--size", "12"], "--size must be WxH"),
        (["--background", "#12"], "--background must be"),
        (["--turntable", "4"], "--turntable N and --gif"),
        (["--outline", "hull,sketch"], "--outline takes"),
        (["--outline", "none,hull"], "cannot be combined"),
        (["--outline-source", "NOPE!"], "--outline-source must be"),
        (["--camera", "30"], "--camera"),
        (["--pose", "Walk:soon"], "--pose must be ANIM:SECONDS"),
        (["--pose", "Walk:1"], "no animation 'Walk'"),
        (["--ramp", "missing.png"], "ramp file missing.png not found"),
    ],
)
def test_bad_options_are_one_line_errors(tmp_path, capsys, options, message):
    cube_document().save(tmp_path / "cube.glb")
    assert main(["preview", str(tmp_path / "cube.glb"), "-o", str(tmp_path / "x.png"), *options]) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("toonprep: error:") and message in error and "\n" not in error
    assert not (tmp_path / "x.png").exists()


# -- reference pictures (see conftest_preview.py for the tolerance) -----------------------------------------


@pytest.mark.parametrize(
    "name, options",
    [
        ("robot_hull", []),
        ("robot_spec_rim_screen", ["--spec", "--rim", "--outline", "screen,hull", "--bands", "4"]),
        ("robot_raw_hull", ["--outline-source", "normal", "--outline-width", "4", "--camera=-35,25"]),
    ],
)
def test_reference_pictures(tmp_path, reference, name, options):  # noqa: F811
    from toonprep.demo import demo_document

    demo_document().save(tmp_path / "robot.glb")
    reference(name, preview(tmp_path, tmp_path / "robot.glb", "--size", "320x320", *options))
