"""edit-normals: each operation on documents against analytic results or libigl, world space, keep-sharp, the CLI."""

from __future__ import annotations

import json

import igl
import numpy as np
import pytest
import trimesh
from meshes import split_cube

from toonprep.errors import ToonprepError
from toonprep.gltf import load
from toonprep.gltf.build import add_mesh, new_document
from toonprep.steps import edit_normals
from toonprep.steps.edit_normals import Options
from toonprep_cli.main import main

RNG = np.random.default_rng(8)


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def ball_document(offset=(0.0, 0.0, 0.0)):
    mesh = trimesh.creation.icosphere(2)
    positions = (np.asarray(mesh.vertices) * RNG.uniform(0.9, 1.1, size=(len(mesh.vertices), 1)) + offset)
    positions = positions.astype(np.float32)
    doc = new_document("test")
    add_mesh(doc, "Ball", {"POSITION": positions, "NORMAL": unit(RNG.normal(size=positions.shape))},
             np.asarray(mesh.faces))
    return doc, positions, np.asarray(mesh.faces)


def normals_of(doc):
    return doc.read_accessor(doc.json["meshes"][0]["primitives"][0]["attributes"]["NORMAL"]).astype(np.float64)


def test_radial_default_center_is_the_selection_box_centre():
    doc, positions, _ = ball_document(offset=(1.0, 2.0, 3.0))
    edit_normals.apply(doc, Options(operation="radial"))
    center = 0.5 * (positions.min(axis=0) + positions.max(axis=0))
    np.testing.assert_allclose(normals_of(doc), unit(positions - center), atol=1e-6)


def test_radial_with_radii_is_the_level_set_gradient():
    doc, positions, _ = ball_document()
    radii = np.array([1.0, 2.0, 0.5])
    edit_normals.apply(doc, Options(operation="radial", center=(0.1, 0, 0), radii=tuple(radii)))
    np.testing.assert_allclose(normals_of(doc), unit((positions - [0.1, 0, 0]) / radii**2), atol=1e-6)


def test_directional_align_flatten():
    doc, positions, _ = ball_document()
    edit_normals.apply(doc, Options(operation="directional", target=(0, 5, 0)))
    np.testing.assert_allclose(normals_of(doc), unit([0, 5, 0] - positions), atol=1e-6)
    doc, positions, _ = ball_document()
    edit_normals.apply(doc, Options(operation="directional", target=(0, 5, 0), parallel=True))
    np.testing.assert_allclose(normals_of(doc), np.tile(unit([0, 5, 0] - positions.mean(axis=0)), (len(positions), 1)),
                               atol=1e-6)
    doc, positions, _ = ball_document()
    edit_normals.apply(doc, Options(operation="align", axis=(0, 0, 3)))
    np.testing.assert_allclose(normals_of(doc), np.tile([0, 0, 1.0], (len(positions), 1)), atol=1e-7)
    doc, _, _ = ball_document()
    before = normals_of(doc)
    edit_normals.apply(doc, Options(operation="flatten", axis=(0, 1, 0)))
    after = normals_of(doc)
    np.testing.assert_allclose(after[:, 1], 0.0, atol=1e-7)
    np.testing.assert_allclose(after, unit(before * [1, 0, 1]), atol=1e-6)


def test_reset_is_libigls_area_weighted_normal():
    doc, positions, faces = ball_document()
    edit_normals.apply(doc, Options(operation="reset"))
    expected = igl.per_vertex_normals(positions.astype(np.float64), faces, igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_AREA)
    np.testing.assert_allclose(normals_of(doc), expected, atol=1e-5)


def test_smooth_moves_toward_the_surface_normal_and_keep_sharp_holds_hard_edges():
    doc, positions, faces = ball_document()
    true = unit(positions.astype(np.float64))
    noisy = unit(true + RNG.normal(scale=0.4, size=true.shape)).astype(np.float32)
    doc.primitives()[0].set_attribute("NORMAL", noisy)

    def error(normals):
        return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", normals, true), -1, 1))).mean()

    edit_normals.apply(doc, Options(operation="smooth", iterations=3))
    assert error(normals_of(doc)) < 0.5 * error(noisy)
    positions, normals, triangles = split_cube()
    cube = new_document("cube")
    add_mesh(cube, "Cube", {"POSITION": positions, "NORMAL": normals}, triangles)
    report = edit_normals.apply(cube, Options(operation="smooth", iterations=3, keep_sharp=True))
    np.testing.assert_array_equal(normals_of(cube), normals)
    assert report["totals"]["changed"] == 0
    edit_normals.apply(cube, Options(operation="smooth", iterations=3))  # without: every corner averages
    np.testing.assert_allclose(np.abs(normals_of(cube)), np.full((24, 3), 1 / np.sqrt(3)), atol=1e-6)


def test_world_space_radial():
    doc, positions, _ = ball_document()
    angle = np.pi / 3
    doc.json["nodes"][0]["rotation"] = [np.sin(angle / 2), 0.0, 0.0, np.cos(angle / 2)]  # about x
    doc.json["nodes"][0]["translation"] = [0.0, 0.0, 2.0]
    edit_normals.apply(doc, Options(operation="radial", center=(0, 1, 2), space="world"))
    c, s = np.cos(angle), np.sin(angle)
    rotation = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    world = positions @ rotation.T + [0, 0, 2]
    expected = unit(world - [0, 1, 2]) @ rotation  # back to object space
    np.testing.assert_allclose(normals_of(doc), expected, atol=1e-6)


def test_factor_blends_and_rerun_does_not_stack():
    doc, positions, _ = ball_document()
    before = normals_of(doc)
    options = Options(operation="align", axis=(0, 1, 0), factor=0.25)
    edit_normals.apply(doc, options)
    once = normals_of(doc)
    total = np.arccos(np.clip(before @ [0, 1, 0], -1, 1))
    moved = np.arccos(np.clip(np.einsum("ij,ij->i", before, once), -1, 1))
    np.testing.assert_allclose(moved, 0.25 * total, atol=1e-5)
    edit_normals.apply(doc, options)
    np.testing.assert_array_equal(normals_of(doc), once)


@pytest.mark.parametrize("bad", [
    Options(operation="twist"), Options(operation="directional"), Options(operation="align"),
    Options(operation="smooth", iterations=-1), Options(operation="reset", weighting="heavy"),
    Options(operation="radial", space="camera"),
])
def test_bad_options_are_refused(bad):
    doc, _, _ = ball_document()
    with pytest.raises(ToonprepError):
        edit_normals.apply(doc, bad)


def test_cli(tmp_path, capsys):
    doc, positions, _ = ball_document()
    source, out = tmp_path / "ball.glb", tmp_path / "out.glb"
    doc.save(source)
    assert main(["edit-normals", str(source), "align", "0,1,0", "-o", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["operation"] == "align" and report["totals"]["changed"] == len(positions)
    np.testing.assert_allclose(normals_of(load(out)), np.tile([0, 1.0, 0], (len(positions), 1)), atol=1e-7)
    assert main(["edit-normals", str(source), "smooth", "4", "-o", str(out), "-q"]) == 0
    assert main(["edit-normals", str(source), "align", "-o", str(out)]) == 2
    assert "needs an axis" in capsys.readouterr().err
    assert main(["edit-normals", str(source), "smooth", "lots", "-o", str(out)]) == 2
    assert main(["edit-normals", str(source), "radial", "--mesh", "Nope", "-o", str(out)]) == 2
