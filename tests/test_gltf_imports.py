"""OBJ, PLY, STL and OFF come in through trimesh and become a document; the output is valid glTF."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
import validator

from toonprep.gltf import load
from toonprep_cli.main import main


@pytest.mark.parametrize("suffix", [".obj", ".ply", ".stl", ".off"])
def test_mesh_formats_become_documents(suffix, tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=2)
    source = tmp_path / f"ball{suffix}"
    sphere.export(source)
    reference = trimesh.load(source, process=False, force="mesh")  # what the file holds, read independently
    doc = load(source)
    prim = doc.primitives()[0]
    np.testing.assert_allclose(prim.positions, reference.vertices, atol=1e-6)
    np.testing.assert_array_equal(prim.triangles, reference.faces)
    assert main(["bake-outline-normals", str(source), "-q"]) == 0
    out = tmp_path / "ball.toon.glb"
    assert validator.problems(validator.validate(out)) == {}
    assert "_OUTLINE_NORMAL" in load(out).primitives()[0].attributes


def test_obj_uvs_are_flipped_to_gltf(tmp_path):
    source = tmp_path / "quad.obj"
    source.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 1 0.25\nvn 0 0 1\nf 1/1/1 2/2/1 3/3/1\n")
    prim = load(source).primitives()[0]
    np.testing.assert_allclose(prim.attribute("TEXCOORD_0")[:, 1], [1.0, 1.0, 0.75])  # glTF: v from the top
    np.testing.assert_allclose(prim.normals, [[0, 0, 1]] * 3)


def test_unreadable_mesh_file_is_one_error_line(tmp_path, capsys):
    source = tmp_path / "broken.ply"
    source.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 99999999\nend_header\n\x00")
    assert main(["inspect", str(source)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_input_is_never_modified_without_in_place(tmp_path):
    from toonprep.demo import demo_document

    source = tmp_path / "robot.glb"
    demo_document().save(source)
    original = source.read_bytes()
    assert main(["bake-outline-normals", str(source), "-q"]) == 0
    assert source.read_bytes() == original and (tmp_path / "robot.toon.glb").is_file()
    assert main(["bake-outline-normals", str(source), "--in-place", "-q"]) == 0
    assert source.read_bytes() == (tmp_path / "robot.toon.glb").read_bytes()


def test_points_and_lines_are_passed_over_with_a_note(tmp_path, capsys):
    from toonprep.demo import demo_document

    doc = demo_document()
    positions = doc.json["meshes"][0]["primitives"][0]["attributes"]["POSITION"]
    doc.json["meshes"].append({"name": "Dots", "primitives": [{"attributes": {"POSITION": positions}, "mode": 0}]})
    doc.json["nodes"].append({"mesh": len(doc.json["meshes"]) - 1})
    doc.json["scenes"][0]["nodes"].append(len(doc.json["nodes"]) - 1)
    doc.save(tmp_path / "dots.glb")
    assert main(["bake-outline-normals", str(tmp_path / "dots.glb"), "-o", str(tmp_path / "out.glb")]) == 0
    assert "1 points/lines primitive(s) (mesh 3 primitive 0)" in capsys.readouterr().err
    again = load(tmp_path / "out.glb")
    assert again.json["meshes"][3]["primitives"][0] == doc.json["meshes"][3]["primitives"][0]
    assert main(["extract-edges", str(tmp_path / "out.glb"), "-o", str(tmp_path / "edges.glb"), "-q"]) == 0
    assert len(load(tmp_path / "edges.glb").notes) == 1  # toonprep's own edge lines are not reported
