"""extract-edges: LINES in edge nodes, kinds, skinned and morphed meshes, reruns, the corpus through the validator."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest
import validator
from conftest import CORPUS, MODELS
from meshes import cube_document, split_cube

from toonprep.errors import ToonprepError
from toonprep.gltf import load
from toonprep.gltf.build import add_material, add_mesh, new_document
from toonprep.steps import extract_edges as step
from toonprep_cli.main import main

LINES = 1


def edge_lines(doc, node_index):
    """{kind: set of frozensets of endpoint positions} drawn by the edges node made for ``node_index``."""
    nodes = doc.json["nodes"]
    ours = [
        n for n in nodes if n.get("extras", {}).get("toonprep", {}).get("edges", {}).get("source_node") == node_index
    ]
    assert len(ours) == 1
    result: dict[str, set] = {}
    for prim in doc.json["meshes"][ours[0]["mesh"]]["primitives"]:
        assert prim["mode"] == LINES and "material" not in prim
        positions = doc.read_accessor(prim["attributes"]["POSITION"])
        pairs = doc.read_accessor(prim["indices"]).reshape(-1, 2)
        kind = prim["extras"]["toonprep"]["edge_kind"]
        result.setdefault(kind, set()).update(frozenset(map(tuple, positions[pair].tolist())) for pair in pairs)
    return result


def cube_edges():
    """The 12 edges of the unit cube centred at 0, as frozensets of corner tuples."""
    corners = {tuple(p) for p in split_cube()[0].tolist()}
    return {frozenset((a, b)) for a in corners for b in corners if sum(x != y for x, y in zip(a, b, strict=True)) == 1}


def test_cube_creases_as_lines_in_a_child_node():
    doc = cube_document()
    report = step.apply(doc, step.Options())
    lines = edge_lines(doc, 0)
    assert lines == {"crease": cube_edges()}
    assert report["totals"] == {"crease": 12, "border": 0, "material": 0}
    node = doc.json["nodes"][report["meshes"][0]["nodes"][0]]
    assert node["name"] == "Cube_toonprep_edges" and doc.json["nodes"][0]["children"] == [1]
    assert "translation" not in node and "skin" not in node
    edges_mesh = doc.json["meshes"][report["meshes"][0]["edges_mesh"]]
    assert edges_mesh["name"] == "Cube_toonprep_edges"
    source = doc.json["meshes"][0]["primitives"][0]
    assert edges_mesh["primitives"][0]["attributes"] == {"POSITION": source["attributes"]["POSITION"]}


def test_crease_angle_and_types():
    doc = cube_document()
    assert step.apply(doc, step.Options(crease_angle=100))["totals"]["crease"] == 0
    assert "edges_mesh" not in step.apply(doc, step.Options(crease_angle=100))["meshes"][0]
    assert not any(n.get("extras") for n in doc.json["nodes"])  # the previous run's node was removed
    report = step.apply(doc, step.Options(types=("non-manifold", "border")))
    assert report["totals"] == {"non_manifold": 0, "border": 0}
    with pytest.raises(ToonprepError, match="unknown edge type 'ridge'"):
        step.apply(doc, step.Options(types=("ridge",)))


def two_material_quads(same_material=False):
    """Two quads in two primitives of one mesh, meeting along x = 1, each with its own vertices and UVs."""
    doc = new_document()
    red = add_material(doc, "Red")
    blue = red if same_material else add_material(doc, "Blue")
    quad = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
    uv = quad[:, :2].copy()
    add_mesh(doc, "quads", {"POSITION": quad, "TEXCOORD_0": uv}, np.array([[0, 1, 2], [0, 2, 3]]), material=red)
    add_mesh(doc, "b", {"POSITION": quad + [1, 0, 0], "TEXCOORD_0": uv + [1, 0]}, [[0, 1, 2], [0, 2, 3]], material=blue)
    meshes = doc.json["meshes"]
    meshes[0]["primitives"].append(meshes.pop()["primitives"][0])
    doc.json["nodes"].pop()
    doc.json["scenes"][0]["nodes"].pop()
    return doc


def test_material_edges_and_seams_across_primitives():
    doc = two_material_quads()
    report = step.apply(doc, step.Options(types=("material", "border", "seam")))
    shared = frozenset({(1.0, 0.0, 0.0), (1.0, 1.0, 0.0)})
    lines = edge_lines(doc, 0)
    assert lines["material"] == {shared}
    assert len(lines["border"]) == 6 and shared not in lines["border"]
    assert "seam" not in lines  # the UVs continue across x = 1 (u = 1 on both sides)
    assert report["totals"] == {"material": 1, "border": 6, "seam": 0}
    same = two_material_quads(same_material=True)
    assert step.apply(same, step.Options(types=("material",)))["totals"]["material"] == 0


def test_uv_seam():
    doc = two_material_quads(same_material=True)
    uv = doc.json["meshes"][0]["primitives"][1]["attributes"]
    uv["TEXCOORD_0"] = doc.add_accessor(np.zeros((4, 2), np.float32), target=34962)  # an island of its own
    step.apply(doc, step.Options(types=("seam",)))
    assert edge_lines(doc, 0) == {"seam": {frozenset({(1.0, 0.0, 0.0), (1.0, 1.0, 0.0)})}}


def test_run_twice_is_run_once_byte_for_byte(tmp_path):
    source = tmp_path / "quads.glb"
    two_material_quads().save(source)
    once, twice = tmp_path / "once.glb", tmp_path / "twice.glb"
    assert main(["extract-edges", str(source), "-o", str(once), "--types", "crease,border,material,seam", "-q"]) == 0
    assert main(["extract-edges", str(once), "-o", str(twice), "--types", "crease,border,material,seam", "-q"]) == 0
    assert once.read_bytes() == twice.read_bytes()
    assert len(load(twice).json["nodes"]) == 2


def test_rerun_removes_old_nodes_and_renumbers_later_ones():
    doc = cube_document()
    step.apply(doc, step.Options())
    doc.json["nodes"].append({"name": "added later"})
    doc.json["scenes"][0]["nodes"].append(2)
    step.apply(doc, step.Options())
    names = [n.get("name") for n in doc.json["nodes"]]
    assert names == ["Cube", "added later", "Cube_toonprep_edges"]
    assert doc.json["scenes"][0]["nodes"] == [0, 1] and doc.json["nodes"][0]["children"] == [2]
    assert len(doc.json["meshes"]) == 2


def corpus_model(name):
    path = next((p for p in CORPUS if p.name == name), None)
    if path is None:
        pytest.skip(f"{name} is not in the corpus")
    return path


def test_skinned_mesh_gets_a_root_node_with_the_same_skin(models_dir):
    doc = load(corpus_model("RiggedFigure.glb"))
    skinned = next(i for i, n in enumerate(doc.json["nodes"]) if "skin" in n and "mesh" in n)
    report = step.apply(doc, step.Options())
    (edges_node,) = report["meshes"][0]["nodes"]
    node = doc.json["nodes"][edges_node]
    assert node["skin"] == doc.json["nodes"][skinned]["skin"]
    assert edges_node in doc.json["scenes"][doc.json.get("scene", 0)]["nodes"]
    attributes = doc.json["meshes"][node["mesh"]]["primitives"][0]["attributes"]
    assert {"POSITION", "JOINTS_0", "WEIGHTS_0"} <= set(attributes)


def test_morphed_mesh_keeps_targets_weights_and_animation(models_dir):
    doc = load(corpus_model("AnimatedMorphCube.glb"))
    report = step.apply(doc, step.Options())
    source_node = next(i for i, n in enumerate(doc.json["nodes"]) if n.get("mesh") == 0)
    (edges_node,) = report["meshes"][0]["nodes"]
    edges_mesh = doc.json["meshes"][doc.json["nodes"][edges_node]["mesh"]]
    source = doc.json["meshes"][0]
    assert len(edges_mesh["primitives"][0]["targets"]) == len(source["primitives"][0]["targets"])
    assert edges_mesh.get("weights") == source.get("weights")
    channels = [c for a in doc.json["animations"] for c in a["channels"]]
    driven = {c["target"]["node"]: c["sampler"] for c in channels if c["target"]["path"] == "weights"}
    assert driven[edges_node] == driven[source_node]


def test_cli_json_counts_and_bad_types(tmp_path, capsys):
    source = tmp_path / "cube.glb"
    cube_document().save(source)
    out = tmp_path / "out.glb"
    assert main(["extract-edges", str(source), "-o", str(out), "--types", "crease,non-manifold", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["totals"] == {"crease": 12, "non_manifold": 0} and summary["output"] == str(out)
    assert main(["extract-edges", str(source), "--types", "crease,ridge"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("toonprep: error: unknown edge type 'ridge'")
    assert not (tmp_path / "cube.toon.glb").exists()


def test_corpus_validates_with_no_new_issues(models_dir, tmp_path):
    pairs = []
    for path in CORPUS:
        out = tmp_path / path.relative_to(MODELS).with_suffix(".glb")
        out.parent.mkdir(parents=True, exist_ok=True)
        argv = ["extract-edges", str(path), "-o", str(out), "--types", "crease,border,material,seam,non-manifold"]
        assert main([*argv, "-q"]) == 0, path.name
        again = out.with_suffix(".again.glb")
        assert main(["extract-edges", str(out), "-o", str(again), *argv[4:], "-q"]) == 0
        assert _glb_json(out) == _glb_json(again), path.name  # a rerun replaces, never stacks
        pairs.append((path, out))
    reports = validator.validate_many([p for pair in pairs for p in pair])
    failures = {src.name: validator.new_issues(reports[src], reports[out]) for src, out in pairs}
    assert {name: issues for name, issues in failures.items() if issues} == {}


def _glb_json(path):
    data = path.read_bytes()
    (length,) = struct.unpack_from("<I", data, 12)
    return json.loads(data[20 : 20 + length]), data[20 + length :]
