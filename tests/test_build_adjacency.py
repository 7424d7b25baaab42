"""build-adjacency: the stored accessor, sidecar files, CLI conventions, reruns, the corpus through the validator."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
import validator
from conftest import CORPUS, MODELS
from meshes import cube_document, split_cube

from toonprep.gltf import load
from toonprep.gltf.build import add_mesh, new_document
from toonprep.steps import build_adjacency as step
from toonprep_cli.main import main

UNSIGNED_SHORT, UNSIGNED_INT = 5123, 5125


def stored_adjacency(doc, prim):
    """Decode the accessor referenced from the primitive's extras: ((m,6) array, componentType, entry)."""
    entry = prim.json["extras"]["toonprep"]["adjacency"]
    accessor = doc.json["accessors"][entry["accessor"]]
    values = doc.read_accessor(entry["accessor"])
    return values.reshape(-1, 6), accessor["componentType"], entry


def test_cube_accessor_matches_welded_cube_adjacency(tmp_path):
    doc = cube_document()
    doc.save(tmp_path / "cube.glb")
    report = step.apply(doc, step.Options())
    doc.save(tmp_path / "cube.toon.glb")
    saved = load(tmp_path / "cube.toon.glb")
    prim = saved.primitives()[0]
    adjacency, component, entry = stored_adjacency(saved, prim)
    assert component == UNSIGNED_SHORT and entry["border"] == "opposite" and entry["triangles"] == 12
    assert entry["accessor"] == report["primitives"][0]["accessor"]
    # Independent oracle: trimesh's face adjacency of the welded cube; the slot holds the neighbour's own corner.
    positions, _, triangles = split_cube()
    unique, to_welded = np.unique(positions, axis=0, return_inverse=True)
    welded = trimesh.Trimesh(unique, to_welded[triangles], process=False)
    np.testing.assert_array_equal(adjacency[:, 0::2], triangles)
    for (f0, f1), (u0, u1) in zip(welded.face_adjacency, welded.face_adjacency_unshared, strict=True):
        for face, unshared, other, neighbour in ((f0, u0, u1, f1), (f1, u1, u0, f0)):
            e = (list(welded.faces[face]).index(unshared) + 1) % 3
            v = adjacency[face, 2 * e + 1]
            assert to_welded[v] == other and v in triangles[neighbour]
    assert report["totals"] == dict(
        triangles=12, border_edges=0, non_manifold_edges=0, inconsistent_windings=0, degenerate_triangles=0
    )


def test_large_primitive_uses_uint32_and_matches_kernel():
    rng = np.random.default_rng(1)
    positions = rng.random((66000, 3)).astype(np.float32)
    triangles = np.arange(66000).reshape(-1, 3)
    doc = new_document()
    add_mesh(doc, "soup", {"POSITION": positions}, triangles)
    report = step.apply(doc, step.Options(border="repeat"))
    adjacency, component, _ = stored_adjacency(doc, doc.primitives()[0])
    assert component == UNSIGNED_INT
    # A triangle soup: every edge is a border, and "repeat" puts the edge's start vertex in each slot.
    np.testing.assert_array_equal(adjacency, np.repeat(triangles, 2, axis=1))
    assert report["totals"]["border_edges"] == 66000


def two_primitive_document():
    """Two quads, one primitive each, meeting along x = 1: within a primitive the edge is a border."""
    doc = new_document()
    left = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
    add_mesh(doc, "quads", {"POSITION": left}, np.array([[0, 1, 2], [0, 2, 3]]))
    add_mesh(doc, "other", {"POSITION": left + [1, 0, 0]}, np.array([[0, 1, 2], [0, 2, 3]]))
    mesh = doc.json["meshes"]
    mesh[0]["primitives"].append(mesh.pop()["primitives"][0])
    doc.json["nodes"].pop()
    doc.json["scenes"][0]["nodes"].pop()
    return doc


def test_edges_between_primitives_are_borders():
    doc = two_primitive_document()
    report = step.apply(doc, step.Options())
    assert [row["border_edges"] for row in report["primitives"]] == [4, 4]
    first, _, _ = stored_adjacency(doc, doc.primitives()[0])
    np.testing.assert_array_equal(first, [[0, 2, 1, 0, 2, 3], [0, 1, 2, 0, 3, 2]])


def test_weld_tolerance_finds_neighbours_across_a_crack():
    doc = new_document()
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 0, 1e-6], [0, 1, 1e-6], [1, 1, 0]], np.float32)
    add_mesh(doc, "crack", {"POSITION": positions}, np.array([[0, 1, 2], [4, 3, 5]]))
    exact = step.apply(doc, step.Options())
    assert exact["totals"]["border_edges"] == 6
    welded = step.apply(doc, step.Options(weld_tolerance=1e-4))
    assert welded["totals"]["border_edges"] == 4
    adjacency, _, _ = stored_adjacency(doc, doc.primitives()[0])
    assert adjacency[0, 3] == 5 and adjacency[1, 1] == 0


def test_run_twice_is_run_once_byte_for_byte(tmp_path):
    source = tmp_path / "cube.glb"
    cube_document().save(source)
    once, twice = tmp_path / "once.glb", tmp_path / "twice.glb"
    assert main(["build-adjacency", str(source), "-o", str(once), "-q"]) == 0
    assert main(["build-adjacency", str(once), "-o", str(twice), "-q"]) == 0
    assert once.read_bytes() == twice.read_bytes()
    steps = load(twice).recorded_steps()
    assert [s["name"] for s in steps] == ["build-adjacency"]
    assert steps[0]["options"] == {"border": "opposite", "weld_tolerance": 0.0, "ignore_winding": False}


def test_cli_json_summary_and_sidecar(tmp_path, capsys):
    source = tmp_path / "cube.glb"
    cube_document().save(source)
    out, side = tmp_path / "out.glb", tmp_path / "side"
    code = main(
        ["build-adjacency", str(source), "-o", str(out), "--border", "repeat", "--sidecar", str(side), "--json"]
    )
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["totals"]["triangles"] == 12 and summary["output"] == str(out)
    row = summary["primitives"][0]
    assert {"mesh", "primitive", "border_edges", "non_manifold_edges", "inconsistent_windings", "accessor"} <= set(row)
    manifest = json.loads((side / "cube.adjacency.json").read_text())
    assert manifest["border"] == "repeat" and manifest["index_type"] == "uint32"
    entry = manifest["primitives"][0]
    raw = np.frombuffer((side / entry["file"]).read_bytes(), "<u4")
    assert raw.size == entry["count"] == 72 and entry["vertices"] == 24
    doc = load(out)
    stored, _, stored_entry = stored_adjacency(doc, doc.primitives()[0])
    np.testing.assert_array_equal(raw.reshape(-1, 6), stored)
    assert stored_entry["border"] == "repeat"


def test_no_embed_writes_only_the_sidecar(tmp_path, capsys):
    source = tmp_path / "cube.glb"
    cube_document().save(source)
    side = tmp_path / "side"
    assert main(["build-adjacency", str(source), "--sidecar", str(side), "--no-embed", "-q"]) == 0
    assert sorted(p.name for p in side.iterdir()) == ["cube.adjacency.json", "cube.mesh0.primitive0.u32"]
    assert not (tmp_path / "cube.toon.glb").exists()
    assert main(["build-adjacency", str(source), "--no-embed"]) == 2
    assert capsys.readouterr().err.strip().splitlines() == ["toonprep: error: --no-embed needs --sidecar DIR"]


@pytest.mark.parametrize("argv", [["--border", "mirror"], ["--weld-tolerance", "-1"]])
def test_bad_options_exit_2_with_one_line(tmp_path, capsys, argv):
    source = tmp_path / "cube.glb"
    cube_document().save(source)
    try:
        code = main(["build-adjacency", str(source), *argv])
    except SystemExit as exit:  # argparse rejects a bad choice itself, with the same one-line convention
        code = exit.code
    assert code == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert not (tmp_path / "cube.toon.glb").exists()


def test_corpus_validates_with_no_new_issues_and_accessors_decode(models_dir, tmp_path):
    pairs = []
    for path in CORPUS:
        out = tmp_path / path.relative_to(MODELS).with_suffix(".glb")
        out.parent.mkdir(parents=True, exist_ok=True)
        assert main(["build-adjacency", str(path), "-o", str(out), "-q"]) == 0, path.name
        doc = load(out)
        for prim in doc.primitives():
            if prim.triangles.size:
                stored, _, _ = stored_adjacency(doc, prim)
                np.testing.assert_array_equal(stored[:, 0::2], prim.triangles)
                assert stored.max() < prim.vertex_count
        pairs.append((path, out))
    reports = validator.validate_many([p for pair in pairs for p in pair])
    failures = {src.name: validator.new_issues(reports[src], reports[out]) for src, out in pairs}
    assert {name: issues for name, issues in failures.items() if issues} == {}
