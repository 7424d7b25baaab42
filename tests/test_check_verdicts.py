"""check's verdicts on real outputs (audit F4, F5, F8, F10): an extract-edges run that found no edges passes, an
adjacency slot past the vertices fails, per-primitive health lines say what is true of that primitive, and the fit
error's article."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from test_check import _raw_attribute

from toonprep.check import check_document
from toonprep.errors import ToonprepError
from toonprep.geometry.proxies import fit_ellipsoid, fit_sphere
from toonprep.gltf import load
from toonprep.pipeline import apply_steps, pipeline_from_dict

CLI = [sys.executable, "-m", "cli"]


def _bake(models_dir, tmp_path, steps, model, name="baked.glb"):
    doc = load(models_dir / model)
    apply_steps(doc, pipeline_from_dict({"step": steps}))
    path = tmp_path / name
    doc.save(path)
    return path


def _failing(report):
    return [f["line"] for f in report["findings"] if f["fails"]]


def _without_edges(doc):
    """The document as a tool that drops extract-edges' meshes and nodes leaves it."""
    doc.json["meshes"] = [m for m in doc.json["meshes"] if not m.get("name", "").endswith("_toonprep_edges")]
    doc.json["nodes"] = [n for n in doc.json["nodes"] if "_toonprep_edges" not in n.get("name", "")]
    return doc


def test_extract_edges_that_found_none_passes(models_dir, tmp_path):
    """Box.glb is closed: no border or non-manifold edge, so extract-edges adds no edges mesh (as documented) and
    check passes, saying why (was: exit 1, 'the feature-edge lines ... are gone')."""
    path = _bake(models_dir, tmp_path, [{"name": "extract-edges", "types": ["border", "non_manifold"]}], "Box.glb")
    assert not any(m.get("name", "").endswith("_toonprep_edges") for m in load(path).json["meshes"])
    report = check_document(load(path))
    assert report["ok"] and report["checked"] == ["extract-edges"], report["findings"]
    assert "extract-edges: the meshes have no border or non-manifold edges, so it added no edges mesh" in \
        report["notes"]
    done = subprocess.run(CLI + ["check", str(path)], capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout == f"{path.name}: every recorded channel survived (extract-edges)\n"


def test_extract_edges_lines_lost_still_fail(models_dir, tmp_path):
    """The same cube with its 12 crease edges extracted: a tool dropping the edges mesh still fails, and says how
    many edges the meshes have."""
    path = _bake(models_dir, tmp_path, [{"name": "extract-edges", "types": ["crease"], "crease_angle": 60.0}],
                 "Box.glb")
    assert check_document(load(path))["ok"]
    report = check_document(_without_edges(load(path)))
    assert _failing(report) == ["file: the feature-edge lines (extract-edges' *_toonprep_edges meshes) are gone "
                                "(12 crease edges in the meshes)"]


def test_extract_edges_lines_lost_with_a_nan_position_reports_both(models_dir, tmp_path):
    """The same cube, its edges mesh renamed away (a tool that drops names and extras) and one POSITION made NaN:
    check reports both (exit 1), the lost lines without a count, since extract-edges refuses NaN positions (was:
    exit 2, that refusal ending check)."""
    path = _bake(models_dir, tmp_path, [{"name": "extract-edges", "types": ["crease"], "crease_angle": 60.0}],
                 "Box.glb")
    doc = load(path)
    for mesh in doc.json["meshes"]:
        if mesh.get("name", "").endswith("_toonprep_edges"):
            mesh["name"] = "lines"
            mesh.pop("extras", None)
    prim = doc.primitives()[0]
    positions = prim.positions.copy()
    positions[5, 1] = np.nan  # toonprep refuses to write NaN: these bytes come from "another tool"
    _raw_attribute(doc, prim, "POSITION", positions)
    out = tmp_path / "nan.glb"
    doc.save(out)
    lost = "file: the feature-edge lines (extract-edges' *_toonprep_edges meshes) are gone"
    failing = _failing(check_document(load(out)))
    assert failing[0] == lost and len(failing) == 2 and "NaN" in failing[1], failing
    done = subprocess.run(CLI + ["check", str(out), "-q"], capture_output=True, text=True)
    assert done.returncode == 1 and done.stdout.splitlines() == failing, done.stderr


def _replace_adjacency(doc, prim, adjacency):
    """Point the primitive's adjacency record at ``adjacency`` written as raw uint32 bytes (another tool's)."""
    record = prim.json["extras"]["toonprep"]["adjacency"]
    view = doc.add_buffer_view(np.asarray(adjacency, "<u4").tobytes())
    doc.json["accessors"].append({"bufferView": view, "componentType": 5125, "count": adjacency.size,
                                  "type": "SCALAR"})
    record["accessor"] = len(doc.json["accessors"]) - 1


def test_an_adjacency_slot_past_the_vertices_fails(models_dir, tmp_path):
    """A neighbour slot naming vertex 60000 of a 24-vertex cube is a GPU out-of-bounds read: a loss (was: passed,
    since only the corner slots were compared with the index buffer); the largest valid vertex is not."""
    baked = _bake(models_dir, tmp_path, [{"name": "build-adjacency"}], "Box.glb")
    for value, expected in ((60000, 1), (23, 0)):
        doc = load(baked)
        prim = doc.primitives()[0]
        adjacency = doc.read_accessor(prim.json["extras"]["toonprep"]["adjacency"]["accessor"]).reshape(-1, 6)
        adjacency = adjacency.astype(np.uint32)
        adjacency[3, 1] = value
        _replace_adjacency(doc, prim, adjacency)
        out = tmp_path / f"slot{value}.glb"
        doc.save(out)
        checked = load(out)
        index = checked.primitives()[0].json["extras"]["toonprep"]["adjacency"]["accessor"]
        failing = _failing(check_document(checked))
        if expected:
            assert failing == [f"{prim.label}: the adjacency buffer (accessor {index}): 1 neighbour slot(s) name a "
                               "vertex the primitive does not have (up to 60000; it has 24), which a GPU reads out "
                               "of bounds: rerun build-adjacency"]
            done = subprocess.run(CLI + ["check", str(out), "-q"], capture_output=True, text=True)
            assert done.returncode == 1 and done.stdout.splitlines() == failing
        else:
            assert failing == []


ALIEN_BODY, ALIEN_BODY_1, ALIEN_HEAD = ("mesh 2 'Mesh body' primitive 0", "mesh 2 'Mesh body' primitive 1",
                                        "mesh 3 'Mesh head' primitive 0")


def test_against_blames_only_the_primitive_a_tool_damaged(models_dir, tmp_path):
    """alien.glb has 7 slivers of its own (4, 2 and 1 in three primitives). A tool collapses 3 more triangles of
    mesh 2 primitive 0 only: that primitive fails, saying 3 are new; the two others keep their own slivers, at the
    same positions, and only warn (was: all three 'a later tool made them', failing)."""
    baked = _bake(models_dir, tmp_path, [{"name": "bake-outline-normals", "preset": "threejs"}], "alien.glb")
    doc = load(baked)
    prim = next(p for p in doc.primitives() if p.label == ALIEN_BODY)
    triangles = prim.triangles.copy()
    points = prim.positions
    area = np.linalg.norm(np.cross(points[triangles[:, 1]] - points[triangles[:, 0]],
                                   points[triangles[:, 2]] - points[triangles[:, 0]]), axis=1)
    sound = np.flatnonzero(area > 0)[:3]
    triangles[sound, 1] = triangles[sound, 0]
    prim.json["indices"] = doc.add_accessor(triangles.reshape(-1).astype(np.uint16), target=34963)
    damaged = tmp_path / "damaged.glb"
    doc.save(damaged)
    report = check_document(load(damaged), load(baked))
    assert _failing(report) == [f"{ALIEN_BODY}: 7 degenerate triangles (repeated index or zero area) (3 of them "
                                "where the baked file had none: a later tool made them)"]
    warned = {f["where"]: f for f in report["findings"] if not f["fails"]}
    assert set(warned) == {ALIEN_BODY_1, ALIEN_HEAD}
    for where, count in ((ALIEN_BODY_1, 2), (ALIEN_HEAD, 1)):
        assert warned[where]["origin"] == "input"
        assert warned[where]["line"] == (f"{where}: {count} degenerate triangles (repeated index or zero area) "
                                         "(already in the baked file, at the same positions)")
    assert report["health"]["file"]["degenerate_triangles"] == 10
    assert report["health"]["baked"]["degenerate_triangles"] == 7


@pytest.mark.parametrize(("fit", "shape"), [(fit_ellipsoid, "an ellipsoid"), (fit_sphere, "a sphere")])
def test_fit_errors_use_the_right_article(fit, shape):
    with pytest.raises(ToonprepError, match=f"^fitting {shape} needs at least"):
        fit(np.zeros((2, 3)))
