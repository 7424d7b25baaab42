"""bake-outline-normals: analytic cubes, libigl on welded corpus meshes, decoding every encoding, morph targets,
overwrite protection, reruns, and the whole corpus through the Khronos validator."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import CORPUS, MODELS

from toonprep.errors import ToonprepError
from toonprep.geometry.shapes import split_box
from toonprep.gltf import load
from toonprep.gltf.build import add_mesh, new_document
from toonprep.steps.bake_outline_normals import Options, apply
from toonprep_cli.main import main


def cube_faces() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cube [-1, 1]^3: 6 faces x 4 vertices (positions, face normals) and 2 counter-clockwise triangles per face."""
    positions, normals, _, triangles = split_box((2.0, 2.0, 2.0))
    return positions.astype(np.float32), normals.astype(np.float32), triangles


def uvs_for(positions: np.ndarray) -> np.ndarray:
    return np.stack([positions[:, 0] * 0.3 + positions[:, 1] * 0.2, positions[:, 2] * 0.4 - positions[:, 0] * 0.1], 1)


def diagonal(positions: np.ndarray) -> np.ndarray:
    return np.sign(positions) / np.sqrt(3)


def test_split_cube_gets_corner_diagonals(tmp_path):
    positions, normals, triangles = cube_faces()
    doc = new_document()
    add_mesh(doc, "cube", {"POSITION": positions, "NORMAL": normals}, triangles)
    report = apply(doc, Options())
    path = tmp_path / "cube.glb"
    doc.save(path)
    prim = load(path).primitives()[0]
    np.testing.assert_allclose(prim.attribute("_OUTLINE_NORMAL"), diagonal(positions), atol=1e-6)
    row = report["primitives"][0]
    assert row["weld_groups"] == 8 and row["changed"] == 24
    assert row["max_angle_deg"] == pytest.approx(np.degrees(np.arccos(1 / np.sqrt(3))), abs=1e-3)


def two_primitive_cube():
    positions, normals, triangles = cube_faces()
    doc = new_document()
    add_mesh(doc, "cube", {"POSITION": positions[:12], "NORMAL": normals[:12]}, triangles[:6])
    add_mesh(doc, "other", {"POSITION": positions[12:], "NORMAL": normals[12:]}, triangles[6:] - 12)
    # Make the two halves primitives of one mesh.
    doc.json["meshes"][0]["primitives"].append(doc.json["meshes"][1]["primitives"][0])
    del doc.json["meshes"][1]
    del doc.json["nodes"][1]
    doc.json["scenes"][0]["nodes"] = [0]
    return doc, positions


def test_mesh_scope_welds_across_primitives_and_primitive_scope_does_not():
    doc, positions = two_primitive_cube()
    apply(doc, Options())
    both = np.concatenate([p.attribute("_OUTLINE_NORMAL") for p in doc.primitives()])
    np.testing.assert_allclose(both, diagonal(positions), atol=1e-6)
    doc, positions = two_primitive_cube()
    apply(doc, Options(scope="primitive"))
    first = doc.primitives()[0].attribute("_OUTLINE_NORMAL")
    assert np.abs(first - diagonal(positions[:12])).max() > 0.1  # the seam is open without welding across


def test_scene_scope_welds_in_world_space_through_rotating_and_mirroring_nodes():
    positions, normals, triangles = cube_faces()
    rotation = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # exact in binary: exact weld
    matrix = np.eye(4)
    matrix[:3, :3] = rotation @ np.diag([-1.0, 1.0, 2.0])  # mirrors and stretches
    matrix[:3, 3] = [0.5, -2.0, 3.0]
    inverse = np.linalg.inv(matrix)
    half = slice(12, 24)
    local = positions[half].astype(np.float64) @ inverse[:3, :3].T + inverse[:3, 3]
    local_normals = normals[half].astype(np.float64) @ matrix[:3, :3]  # inverse of the normal matrix
    doc = new_document()
    add_mesh(doc, "a", {"POSITION": positions[:12], "NORMAL": normals[:12]}, triangles[:6])
    # Counter-clockwise in object space; the mirroring node makes them clockwise in world, which glTF then
    # treats as front-facing (3.7.4), so the world surface is the original outward cube.
    add_mesh(doc, "b", {"POSITION": local, "NORMAL": local_normals}, triangles[6:, [0, 2, 1]] - 12)
    doc.json["nodes"][1]["matrix"] = matrix.T.reshape(-1).tolist()
    apply(doc, Options(scope="scene"))
    a, b = (p.attribute("_OUTLINE_NORMAL").astype(np.float64) for p in doc.primitives())
    np.testing.assert_allclose(a, diagonal(positions[:12]), atol=1e-5)
    world_b = b @ np.linalg.inv(matrix[:3, :3])  # object -> world with the normal matrix (row vectors)
    world_b /= np.linalg.norm(world_b, axis=1, keepdims=True)
    np.testing.assert_allclose(world_b, diagonal(positions[half]), atol=1e-5)


def test_weld_tolerance_closes_a_gap_that_the_exact_weld_keeps():
    positions, normals, triangles = cube_faces()
    positions[12:] += 1e-5  # the second half of the faces is shifted a little
    for tolerance, closed in ((0.0, False), (1e-4, True)):
        doc = new_document()
        add_mesh(doc, "cube", {"POSITION": positions, "NORMAL": normals}, triangles)
        apply(doc, Options(weld_tolerance=tolerance))
        n = doc.primitives()[0].attribute("_OUTLINE_NORMAL")
        assert np.allclose(n, diagonal(positions), atol=1e-4) == closed


def test_a_tolerance_that_collapses_the_mesh_says_so():
    """A --weld-tolerance above the mesh's feature size collapses its triangles (two corners within it): they add no
    outline normal, and with none left the lighting normals are baked. That is said, not done silently; a tolerance
    that collapses only slivers (next to no area, what it is meant to close) says nothing."""
    import warnings

    positions, normals, triangles = cube_faces()

    def bake(tolerance: float) -> np.ndarray:
        doc = new_document()
        add_mesh(doc, "cube", {"POSITION": positions, "NORMAL": normals}, triangles)
        apply(doc, Options(weld_tolerance=tolerance))
        return doc.primitives()[0].attribute("_OUTLINE_NORMAL")

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        bake(1e-4)
    with pytest.warns(UserWarning, match="collapses 12 of 12 triangles .*100% of the area.*the lighting normals"):
        collapsed = bake(10.0)
    assert np.array_equal(collapsed, normals)


def corpus_model(name: str) -> Path:
    path = MODELS / name
    if not path.exists():
        pytest.skip(f"{path} is not available")
    return path


def welded_igl_normals(positions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """libigl's angle-weighted normals of the exact-welded mesh (np.unique weld), scattered back."""
    igl = pytest.importorskip("igl")
    unique, first, group = np.unique(positions + np.float32(0), axis=0, return_index=True, return_inverse=True)
    group = group.reshape(-1)
    welded = positions[first].astype(np.float64)
    faces = group[triangles]
    cross = np.cross(welded[faces[:, 1]] - welded[faces[:, 0]], welded[faces[:, 2]] - welded[faces[:, 0]])
    faces = faces[np.linalg.norm(cross, axis=1) > 0]
    return igl.per_vertex_normals(welded, faces, igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_ANGLE)[group]


@pytest.mark.parametrize("name", ["DamagedHelmet.glb", "LeePerrySmith.glb", "Duck.glb", "alien.glb"])
def test_outline_normals_equal_libigl_on_the_welded_mesh(name):
    doc = load(corpus_model(name))
    apply(doc, Options(scope="primitive"))
    for prim in doc.primitives():
        reference = welded_igl_normals(prim.positions, prim.triangles)
        np.testing.assert_allclose(prim.attribute("_OUTLINE_NORMAL"), reference, atol=1e-5)


def shader_frame_decode(local, normals, tangents):
    """outline_direction() of shaders/outline_normal.glsl in numpy: T*x + B*y + N*z."""
    n = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    t = tangents[:, :3] / np.linalg.norm(tangents[:, :3], axis=1, keepdims=True)
    b = np.cross(n, t) * tangents[:, 3:]
    return t * local[:, :1] + b * local[:, 1:2] + n * local[:, 2:3]


def octahedral_decode_numpy(e):
    v = np.concatenate([e, 1 - np.abs(e).sum(1, keepdims=True)], axis=1)
    lower = v[:, 2] < 0
    v[lower, :2] = (1 - np.abs(e[lower][:, ::-1])) * np.where(e[lower] >= 0, 1.0, -1.0)
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def angle_degrees(a, b):
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), (a * b).sum(1)))


@pytest.mark.parametrize(
    "options, channel, bound",
    [
        (Options(preset="liltoon"), "COLOR_0", 0.6),
        (Options(target="color:0", encoding="unorm16"), "COLOR_0", 0.01),
        (Options(target="color:0", encoding="float"), "COLOR_0", 1e-3),
        (Options(preset="unity-uv"), "TEXCOORD_3", 1e-3),
        (Options(target="uv:1", encoding="unorm16"), "TEXCOORD_1", 0.01),
        (Options(target="uv:1", space="object", encoding="unorm16"), "TEXCOORD_1", 0.01),
        (Options(target="color:0", space="object"), "COLOR_0", 0.6),
        (Options(preset="tangent", overwrite=True), "TANGENT", 1e-4),
        (Options(space="tangent"), "_OUTLINE_NORMAL", 1e-4),
    ],
)
def test_every_encoding_decodes_to_the_object_space_result(tmp_path, options, channel, bound):
    source = corpus_model("DamagedHelmet.glb")
    reference = load(source)
    apply(reference, Options())
    expected = reference.primitives()[0].attribute("_OUTLINE_NORMAL").astype(np.float64)
    doc = load(source)
    apply(doc, options)
    doc.save(tmp_path / "out.glb")
    prim = load(tmp_path / "out.glb").primitives()[0]
    stored = prim.attribute(channel).astype(np.float64)
    accessor = prim.doc.json["accessors"][prim.attributes[channel]]
    if channel.startswith("COLOR"):
        local = stored[:, :3] * 2 - 1
        np.testing.assert_array_equal(stored[:, 3], 1.0)
    elif channel.startswith("TEXCOORD"):
        local = octahedral_decode_numpy(stored * 2 - 1 if accessor.get("normalized") else stored)
    else:
        local = stored[:, :3]
    space = options.space or ("object" if channel in ("TANGENT", "_OUTLINE_NORMAL") else "tangent")
    decoded = shader_frame_decode(local, prim.normals, prim.attribute("TANGENT")) if space == "tangent" else local
    assert angle_degrees(decoded, expected).max() < bound


def morph_reference(prim, target: int) -> np.ndarray:
    return welded_igl_normals(prim.positions + prim.target_attribute(target, "POSITION"), prim.triangles)


@pytest.mark.parametrize("name, rotates", [("AnimatedMorphCube.glb", True),
                                           ("MorphPrimitivesTest/MorphPrimitivesTest.gltf", True),
                                           ("SimpleMorph/SimpleMorph.gltf", False)])  # moves in its own plane
def test_morph_deltas_reproduce_the_outline_normals_of_the_morphed_mesh(tmp_path, name, rotates):
    doc = load(corpus_model(name))
    report = apply(doc, Options(scope="primitive"))
    doc.save(tmp_path / "out.gltf")
    out = load(tmp_path / "out.gltf")
    assert (sum(row["morph_target_deltas"] for row in report["primitives"]) > 0) == rotates
    for prim in out.primitives():
        base = prim.attribute("_OUTLINE_NORMAL").astype(np.float64)
        for t in range(prim.target_count):
            if prim.target_attribute(t, "POSITION") is None:
                continue
            delta = prim.target_attribute(t, "_OUTLINE_NORMAL")
            morphed = base + (delta if delta is not None else 0.0)
            np.testing.assert_allclose(morphed, morph_reference(prim, t), atol=1e-5)


@pytest.mark.parametrize("name", ["AnimatedMorphCube.glb", "MorphPrimitivesTest/MorphPrimitivesTest.gltf"])
def test_tangent_space_morph_deltas_follow_the_morphed_frame(name):
    doc = load(corpus_model(name))
    apply(doc, Options(target="uv:1", encoding="octahedral", fill_sets=True))
    for prim in doc.primitives():
        base = prim.attribute("TEXCOORD_1").astype(np.float64)
        tangents = prim.attribute("TANGENT").astype(np.float64)  # AnimatedMorphCube's own, with morph deltas
        for t in range(prim.target_count):
            d_normal, d_tangent = prim.target_attribute(t, "NORMAL"), prim.target_attribute(t, "TANGENT")
            normals = prim.normals + (d_normal if d_normal is not None else 0.0)
            frame = tangents.copy()
            frame[:, :3] += d_tangent if d_tangent is not None else 0.0
            delta = prim.target_attribute(t, "TEXCOORD_1")
            coordinates = base + (delta if delta is not None else 0.0)
            decoded = shader_frame_decode(octahedral_decode_numpy(coordinates), normals, frame)
            # AnimatedMorphCube's TANGENT is parallel to NORMAL on two faces: no frame there (the step says so).
            has_frame = np.linalg.norm(np.cross(normals, frame[:, :3]), axis=1) > 1e-3
            assert has_frame.mean() > 0.6
            assert angle_degrees(decoded, morph_reference(prim, t))[has_frame].max() < 1e-3


def test_channels_with_data_need_overwrite():
    with pytest.raises(ToonprepError, match="COLOR_0 already holds vertex colours"):
        apply(load(corpus_model("BoxVertexColors.glb")), Options(preset="liltoon"))
    with pytest.raises(ToonprepError, match="TEXCOORD_0 already holds texture coordinates used by the material"):
        apply(load(corpus_model("BoxTextured.glb")), Options(target="uv:0", space="object"))
    with pytest.raises(ToonprepError, match="normal texture"):
        apply(load(corpus_model("DamagedHelmet.glb")), Options(preset="tangent"))
    doc = load(corpus_model("BoxVertexColors.glb"))
    apply(doc, Options(preset="liltoon", overwrite=True))
    assert doc.primitives()[0].attribute("COLOR_0").shape[1] == 4


def test_missing_normals_are_computed():
    fox = load(corpus_model("Fox.glb"))  # skinned, no NORMAL, every triangle has its own vertices
    report = apply(fox, Options(preset="liltoon"))
    assert "flat face normals" in report["primitives"][0]["notes"][0]
    prim = fox.primitives()[0]
    p, t = prim.positions.astype(np.float64), prim.triangles
    face = np.cross(p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]])
    face /= np.linalg.norm(face, axis=1, keepdims=True)
    np.testing.assert_allclose(prim.normals[t[:, 0]], face, atol=1e-5)
    import igl
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=2)  # shared vertices: flat would need splits
    doc = new_document()
    add_mesh(doc, "ball", {"POSITION": sphere.vertices}, sphere.faces)
    report = apply(doc, Options())
    assert "angle-weighted vertex normals" in report["primitives"][0]["notes"][0]
    expected = igl.per_vertex_normals(sphere.vertices, sphere.faces, igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_ANGLE)
    np.testing.assert_allclose(doc.primitives()[0].normals, expected, atol=1e-5)


def test_width_is_copied_from_a_channel():
    doc = load(corpus_model("BoxVertexColors.glb"))
    red = doc.primitives()[0].attribute("COLOR_0")[:, 0]
    apply(doc, Options(target="color:1", space="object", encoding="unorm16", width="color.r"))
    stored = doc.primitives()[0].attribute("COLOR_1")
    np.testing.assert_allclose(stored[:, 3], np.clip(red, 0, 1), atol=1 / 65535)


def test_rerun_gives_the_same_file_and_a_new_target_replaces_the_old(tmp_path):
    source = corpus_model("DamagedHelmet.glb")
    first, second, third = tmp_path / "1.glb", tmp_path / "2.glb", tmp_path / "3.glb"
    assert main(["bake-outline-normals", str(source), "--preset", "unity-uv", "-o", str(first), "-q"]) == 0
    assert main(["bake-outline-normals", str(first), "--preset", "unity-uv", "-o", str(second), "-q"]) == 0
    assert first.read_bytes() == second.read_bytes()
    assert main(["bake-outline-normals", str(second), "-o", str(third), "-q"]) == 0
    attributes = load(third).primitives()[0].attributes
    assert sorted(attributes) == sorted([*load(source).primitives()[0].attributes, "_OUTLINE_NORMAL"])
    steps = load(third).recorded_steps()
    assert [s["name"] for s in steps] == ["bake-outline-normals"] and steps[0]["options"]["preset"] is None


def test_json_report(tmp_path, capsys):
    source = corpus_model("Duck.glb")
    assert main(["bake-outline-normals", str(source), "-o", str(tmp_path / "d.glb"), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    row = report["primitives"][0]
    assert {"vertices", "weld_groups", "changed", "max_angle_deg", "channel"} <= set(row)
    assert row["vertices"] == 2399 and 0 < row["weld_groups"] < row["vertices"]
    assert report["decode"] == "n = _OUTLINE_NORMAL.xyz" and report["output"] == str(tmp_path / "d.glb")


def test_bad_options_are_refused_before_reading(tmp_path):
    missing = str(tmp_path / "missing.glb")
    for extra in (["--target", "colour"], ["--target", "tangent", "--space", "tangent"], ["--name", "OUTLINE"],
                  ["--target", "uv", "--encoding", "unorm8"], ["--width", "2"], ["--width", "0.5"],
                  ["--preset", "liltoon", "--width", "nothing.q"]):
        assert main(["bake-outline-normals", missing, *extra, "-q"]) == 2


VARIANTS = {
    "default": Options(),
    "tangent": Options(preset="tangent", overwrite=True),
    "liltoon": Options(preset="liltoon", overwrite=True),
    "unity-uv": Options(preset="unity-uv", overwrite=True),
    "color1-object": Options(target="color:1", space="object", encoding="unorm16", width=0.5, overwrite=True,
                             fill_sets=True),
    "uv0-object": Options(target="uv:0", space="object", encoding="unorm16", overwrite=True, scope="scene"),
}
NOT_APPLICABLE = ("no TANGENT and no TEXCOORD",)


def referenced(doc) -> dict[tuple, tuple[dict, np.ndarray]]:
    """Every accessor the file uses, keyed by where it is used: (JSON less its placement, decoded values)."""
    sites: dict[tuple, int] = {}
    for m, mesh in enumerate(doc.json.get("meshes", [])):
        for p, prim in enumerate(mesh.get("primitives", [])):
            sites.update({(m, p, name): i for name, i in prim.get("attributes", {}).items()})
            if "indices" in prim:
                sites[(m, p, "indices")] = prim["indices"]
            for t, target in enumerate(prim.get("targets", [])):
                sites.update({(m, p, name, t): i for name, i in target.items()})
    for k, skin in enumerate(doc.json.get("skins", [])):
        if "inverseBindMatrices" in skin:
            sites[("skin", k)] = skin["inverseBindMatrices"]
    for a, animation in enumerate(doc.json.get("animations", [])):
        for k, sampler in enumerate(animation.get("samplers", [])):
            sites[("animation", a, k, "input")] = sampler["input"]
            sites[("animation", a, k, "output")] = sampler["output"]
    placement = ("bufferView", "byteOffset")
    return {
        site: ({k: v for k, v in doc.json["accessors"][i].items() if k not in placement}, doc.read_accessor(i))
        for site, i in sites.items()
    }


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_corpus_bakes_validate_and_keep_untouched_accessors(tmp_path, variant):
    validator = pytest.importorskip("validator")
    if not CORPUS:
        pytest.skip("real model corpus not found")
    outputs = {}
    for path in CORPUS:
        doc = load(path)
        before = referenced(doc)
        try:
            report = apply(doc, VARIANTS[variant])
        except ToonprepError as err:
            assert any(reason in str(err) for reason in NOT_APPLICABLE), f"{path.name}: {err}"
            continue
        out = tmp_path / (path.stem + ".glb")
        doc.save(out)
        again = load(out)
        after = referenced(again)
        baked = {(p.mesh_index, p.index): set(p.json["extras"]["toonprep"]["outline_normals"]["channels"])
                 for p in again.primitives() if "outline_normals" in p.json.get("extras", {}).get("toonprep", {})}
        for site, (accessor, values) in before.items():
            if isinstance(site[0], int) and site[2] in baked.get(site[:2], ()):
                continue  # a channel the bake wrote (replaced with --overwrite)
            assert after[site][0] == accessor, f"{path.name}: accessor at {site} changed"
            np.testing.assert_array_equal(after[site][1], values)
        for row in report["primitives"]:
            prim = again.primitives()[0].doc.json["meshes"][row["mesh"]]["primitives"][row["primitive"]]
            assert np.isfinite(again.read_accessor(prim["attributes"][row["channel"]])).all()
        outputs[path] = out
    assert outputs, "no corpus model could take this variant"
    reports = validator.validate_many([*outputs, *outputs.values()])
    for source, out in outputs.items():
        assert validator.new_issues(reports[source], reports[out]) == [], f"{source.name} ({variant})"
