"""toonprep check on real outputs: fresh bakes pass; the outputs of gltfpack and glTF-Transform's CLI (run here) are
judged as they are; stale frames, re-indexed adjacency, zero normals and altered values are caught; exit status and
--json as documented."""

from __future__ import annotations

import json
import subprocess
import sys

import downstream
import numpy as np
import pytest

from toonprep.check import check_document
from toonprep.gltf import load
from toonprep.pipeline import apply_steps, pipeline_from_dict

CLI = [sys.executable, "-m", "cli"]


def _bake(models_dir, tmp_path, steps, model="RiggedFigure.glb", name="baked.glb"):
    doc = load(models_dir / model)
    apply_steps(doc, pipeline_from_dict({"step": steps}))
    path = tmp_path / name
    doc.save(path)
    return path


def _check(*args):
    return subprocess.run(CLI + ["check", *map(str, args)], capture_output=True, text=True)


THREEJS = [{"name": "bake-outline-normals", "preset": "threejs"}, {"name": "build-adjacency"}]


def test_fresh_bakes_pass(models_dir, tmp_path):
    for i, model in enumerate(["RiggedFigure.glb", "Fox.glb", "AnimatedMorphCube.glb", "CesiumMan.glb"]):
        for preset in ("threejs", "liltoon", "tangent"):
            bake = {"name": "bake-outline-normals", "preset": preset, "overwrite": preset == "tangent"}
            path = _bake(models_dir, tmp_path, [bake,
                                                {"name": "build-adjacency"}], model, f"{i}{preset}.glb")
            report = check_document(load(path), load(path))
            assert report["ok"], (model, preset, report["findings"])
            assert report["checked"] == ["bake-outline-normals", "build-adjacency"]
            assert report["compared"][0]["max_angle_deg"] == 0.0


def test_gltfpack_dropping_outline_normal_is_one_line_exit_1(models_dir, tmp_path):
    baked = _bake(models_dir, tmp_path, THREEJS)
    packed = tmp_path / "packed.glb"
    printed = downstream.gltfpack(baked, packed)
    assert "ignoring custom attribute _OUTLINE_NORMAL" in printed
    done = _check(packed, "--against", baked)
    assert done.returncode == 1, done.stderr
    lines = done.stdout.splitlines()
    assert "mesh 0 primitive 0: _OUTLINE_NORMAL (bake-outline-normals' outline normals) is gone" in lines
    assert "mesh 0 primitive 0: the adjacency buffer (extras.toonprep.adjacency) is gone" in lines
    assert len(lines) == 2
    done = _check(packed, "--against", baked, "--json")
    report = json.loads(done.stdout)
    assert done.returncode == 1 and not report["ok"] and len(report["findings"]) == 2
    assert {f["kind"] for f in report["findings"]} == {"loss"}


def test_gltf_transform_meshopt_keeps_it_and_values_match(models_dir, tmp_path):
    baked = _bake(models_dir, tmp_path, [THREEJS[0]])
    out = tmp_path / "gt.glb"
    downstream.run("gltf-transform", "meshopt", baked, out)
    done = _check(out, "--against", baked, "--json")
    report = json.loads(done.stdout)
    assert done.returncode == 0, done.stdout + done.stderr
    compared = report["compared"][0]
    assert compared["vertices"] == load(baked).primitives()[0].vertex_count and compared["unmatched"] == 0
    assert compared["differing"] == 0 and compared["max_angle_deg"] < 2.0


def test_weld_reindexing_makes_adjacency_stale(models_dir, tmp_path):
    baked = _bake(models_dir, tmp_path, THREEJS)
    out = tmp_path / "welded.glb"
    downstream.run("gltf-transform", "weld", baked, out)
    report = check_document(load(out), load(baked))
    lines = [f["line"] for f in report["findings"]]
    assert len(lines) == 1 and "no longer matches the index buffer" in lines[0], lines


def test_gltfpack_keeps_object_space_color_the_recommended_preset(models_dir, tmp_path):
    baked = _bake(models_dir, tmp_path, [{"name": "bake-outline-normals", "target": "color", "space": "object"}])
    packed = tmp_path / "packed.glb"
    downstream.gltfpack(baked, packed, "-cc")
    report = check_document(load(packed), load(baked))
    assert report["ok"], report["findings"]
    assert report["compared"][0]["unmatched"] == 0


def test_liltoon_through_gltfpack_loses_its_frame(models_dir, tmp_path):
    baked = _bake(models_dir, tmp_path, [{"name": "bake-outline-normals", "preset": "liltoon"}])
    packed = tmp_path / "packed.glb"
    downstream.gltfpack(baked, packed)
    lines = [f["line"] for f in check_document(load(packed), load(baked))["findings"]]
    assert lines == ["mesh 0 primitive 0: TANGENT is gone: the tangent-space outline normals in COLOR_0 cannot be "
                     "decoded"]


def test_stale_tangent_frame_after_a_normal_edit(models_dir, tmp_path):
    path = _bake(models_dir, tmp_path, [{"name": "bake-outline-normals", "preset": "liltoon"},
                                        {"name": "edit-normals", "operation": "flatten", "axis": [0.0, 1.0, 0.0]}])
    lines = [f["line"] for f in check_document(load(path))["findings"]]
    assert any("stale frame" in line and "edit-normals" in line for line in lines), lines
    # an object-space bake is not stale after the same edit
    flatten = {"name": "edit-normals", "operation": "flatten", "axis": [0.0, 1.0, 0.0]}
    path = _bake(models_dir, tmp_path, [{"name": "bake-outline-normals", "preset": "threejs"}, flatten], name="b.glb")
    assert check_document(load(path))["ok"]


def test_altered_values_zero_normals_and_degenerate_triangles(models_dir, tmp_path):
    baked = _bake(models_dir, tmp_path, [THREEJS[0]])
    doc = load(baked)
    prim = doc.primitives()[0]
    outline = prim.attribute("_OUTLINE_NORMAL").copy()
    outline[:10] = -outline[:10]  # flipped: still unit vectors, but not what was baked
    prim.set_attribute("_OUTLINE_NORMAL", outline)
    normals = prim.normals.copy()
    normals[:3] = 0.0
    prim.set_attribute("NORMAL", normals)
    positions = prim.positions.copy()
    low, high = positions.min(axis=0).tolist(), positions.max(axis=0).tolist()
    positions[5] = np.nan  # toonprep refuses to write NaN: these bytes come from "another tool"
    view = doc.add_buffer_view(positions.astype("<f4").tobytes(), target=34962)
    doc.json["accessors"].append({"bufferView": view, "componentType": 5126, "count": len(positions), "type": "VEC3",
                                  "min": low, "max": high})
    prim.attributes["POSITION"] = len(doc.json["accessors"]) - 1
    triangles = prim.triangles.copy()
    triangles[0, 1] = triangles[0, 0]
    prim.json["indices"] = doc.add_accessor(triangles.reshape(-1).astype(np.uint16), target=34963)
    broken = tmp_path / "broken.glb"
    doc.save(broken)
    report = check_document(load(broken), load(baked))
    lines = [f["line"] for f in report["findings"]]
    made = " (the baked file had 0 in all: a later tool made them)"
    assert f"{prim.label}: 3 NORMAL rows are zero (3 position(s) where the baked file had no zero NORMAL: a later " \
           "tool made them)" in lines
    assert f"{prim.label}: 1 POSITION rows are NaN or infinite{made}" in lines
    assert f"{prim.label}: 1 degenerate triangles (repeated index or zero area) (1 of them where the baked file had " \
           "none: a later tool made them)" in lines
    assert any("differ from the baked outline normal" in line for line in lines)
    assert report["compared"][0]["differing"] >= 1
    health = [f for f in report["findings"] if f["kind"] == "health"]
    assert len(health) == 3 and all(f["origin"] == "downstream" and f["fails"] for f in health)
    none = {"zero_normals": 0, "nan_normals": 0, "bad_positions": 0, "degenerate_triangles": 0}
    assert report["health"]["file"] == none | {"zero_normals": 3, "bad_positions": 1, "degenerate_triangles": 1}
    assert report["health"]["baked"] == none
    # without the baked file the health problems' origin is unknown: the zero normals and the sliver only warn,
    # but a NaN position is never intended and fails anyway; --strict fails on all of them
    alone = check_document(load(broken))
    assert not alone["ok"] and {f["origin"] for f in alone["findings"]} == {"unknown"}
    assert [f["problem"] for f in alone["findings"] if f["fails"]] == ["bad_positions"]
    assert all(f["fails"] for f in check_document(load(broken), strict=True)["findings"])


def test_not_unit_and_dropped_records(models_dir, tmp_path):
    baked = _bake(models_dir, tmp_path, [THREEJS[0]])
    doc = load(baked)
    prim = doc.primitives()[0]
    prim.set_attribute("_OUTLINE_NORMAL", prim.attribute("_OUTLINE_NORMAL") * 0.5)
    del doc.json["asset"]["extras"]
    halved = tmp_path / "halved.glb"
    doc.save(halved)
    alone = check_document(load(halved))
    assert [f["line"] for f in alone["findings"]][0].startswith("file: no toonprep steps recorded")
    report = check_document(load(halved), load(baked))
    assert any("do not decode to unit vectors" in f["line"] for f in report["findings"])


@pytest.mark.parametrize("args", [["missing.glb"], ["{baked}", "--tolerance", "0"], ["{baked}", "--against", "x.glb"]])
def test_bad_input_is_exit_2(models_dir, tmp_path, args):
    baked = _bake(models_dir, tmp_path, [THREEJS[0]])
    done = _check(*[a.format(baked=baked) for a in args])
    assert done.returncode == 2 and done.stderr.startswith("toonprep: error:") and done.stderr.count("\n") == 1


def test_changed_tangent_frame_is_caught_against_the_bake(models_dir, tmp_path):
    """Tangent-space values are compared as a shader decodes them: a regenerated TANGENT (here: turned 90° about
    NORMAL) leaves COLOR_0 as it was but moves every outline normal that is not along NORMAL."""
    baked = _bake(models_dir, tmp_path, [{"name": "bake-outline-normals", "preset": "liltoon"}])
    doc = load(baked)
    prim = doc.primitives()[0]
    tangents = prim.attribute("TANGENT").astype(np.float64)
    normals = prim.normals.astype(np.float64)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    turned = np.cross(normals, tangents[:, :3])
    prim.set_attribute("TANGENT", np.concatenate([turned, tangents[:, 3:]], axis=1).astype(np.float32))
    changed = tmp_path / "turned.glb"
    doc.save(changed)
    assert check_document(load(changed))["ok"]  # alone, nothing looks wrong
    report = check_document(load(changed), load(baked))
    assert not report["ok"] and report["compared"][0]["differing"] > 0


def test_edges_and_ramp_checked(models_dir, tmp_path):
    path = _bake(models_dir, tmp_path, [{"name": "extract-edges"},
                                        {"name": "embed-ramp", "material": "Default-effect"}])
    report = check_document(load(path))
    assert report["ok"] and report["checked"] == ["extract-edges", "embed-ramp"], report["findings"]
    doc = load(path)
    del doc.json["materials"][0]["extras"]
    doc.json["meshes"] = [m for m in doc.json["meshes"] if not m.get("name", "").endswith("_toonprep_edges")]
    doc.json["nodes"] = [n for n in doc.json["nodes"] if "_toonprep_edges" not in n.get("name", "")]
    lines = [f["line"] for f in check_document(doc)["findings"]]
    assert lines == ["file: the feature-edge lines (extract-edges' *_toonprep_edges meshes) are gone (155 crease, "
                     "border or material edges in the meshes)",
                     "material 'Default-effect': the ramp texture (embed-ramp, extras.toonprep.ramp) is gone"]


def test_a_next_free_bake_is_checked_where_it_went(models_dir, tmp_path):
    """next_free moved the outline normals from COLOR_0 (real colours) to COLOR_1: check reads COLOR_1, also
    through the example pipeline; and the bake's report names COLOR_1."""
    bake = {"name": "bake-outline-normals", "target": "color:0", "next_free": True}
    path = _bake(models_dir, tmp_path, [bake], "BoxVertexColors.glb")
    assert list(load(path).json["meshes"][0]["primitives"][0]["extras"]["toonprep"]["outline_normals"]["channels"])[
        -1] == "COLOR_1"
    report = check_document(load(path), load(path))
    assert report["ok"], report["findings"]
    assert report["compared"][0]["vertices"] > 0 and report["compared"][0]["max_angle_deg"] == 0.0
    result = subprocess.run(CLI + ["bake-outline-normals", str(models_dir / "BoxVertexColors.glb"), "--target",
                                   "color:0", "--next-free", "--json", "-o", str(tmp_path / "cli.glb")],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["channel"] == "COLOR_1"
    assert _check(tmp_path / "cli.glb").returncode == 0


def test_against_a_file_without_a_bake_says_nothing_was_compared(models_dir, tmp_path):
    baked = _bake(models_dir, tmp_path, THREEJS)
    adjacency_only = _bake(models_dir, tmp_path, [{"name": "build-adjacency"}], name="adjacency.glb")
    result = _check(baked, "--against", adjacency_only)
    assert result.returncode == 0
    assert "adjacency.glb records no bake-outline-normals: no outline normals were compared" in result.stderr


ALIEN_DEGENERATE = ["mesh 2 'Mesh body' primitive 0: 4 degenerate triangles (repeated index or zero area)",
                    "mesh 2 'Mesh body' primitive 1: 2 degenerate triangles (repeated index or zero area)",
                    "mesh 3 'Mesh head' primitive 0: 1 degenerate triangles (repeated index or zero area)"]


def test_an_artists_slivers_are_reported_not_failed(models_dir, tmp_path):
    """alien.glb (Kenney) has 7 degenerate triangles of its own. A fresh bake of it passes (exit 0, the slivers as
    warnings on stderr); --strict fails on them, one line each on stdout; --json says kind, origin and fails."""
    baked = _bake(models_dir, tmp_path, [THREEJS[0]], "alien.glb")
    done = _check(baked)
    assert done.returncode == 0, done.stdout + done.stderr
    assert done.stdout.splitlines() == [f"{baked.name}: every recorded channel survived (bake-outline-normals); "
                                        "3 mesh health warning(s)"]
    assert done.stderr.splitlines() == [f"toonprep: warning: {line} [mesh health, not a toon channel: --strict fails "
                                        "on it]" for line in ALIEN_DEGENERATE]
    assert _check(baked, "-q").stdout == "" and _check(baked, "-q").stderr == ""
    strict = _check(baked, "--strict")
    assert strict.returncode == 1 and strict.stdout.splitlines() == ALIEN_DEGENERATE
    report = json.loads(_check(baked, "--json").stdout)
    assert report["ok"] and report["exit_status"] == 0 and report["health"]["file"]["degenerate_triangles"] == 7
    assert [(f["kind"], f["problem"], f["origin"], f["fails"]) for f in report["findings"]] == [
        ("health", "degenerate_triangles", "unknown", False)] * 3
    against = json.loads(_check(baked, "--against", baked, "--json").stdout)
    assert against["ok"] and {f["origin"] for f in against["findings"]} == {"input"}
    assert all(f["line"].endswith("(already in the baked file, at the same positions)") for f in against["findings"])


def test_a_dropped_channel_fails_while_the_slivers_only_warn(models_dir, tmp_path):
    """alien.glb baked, then gltfpack (which merges its primitives and drops _OUTLINE_NORMAL): exit 1 with one
    stdout line per lost channel and none for the slivers, which are the artist's (the baked file had all 7)."""
    baked = _bake(models_dir, tmp_path, [THREEJS[0]], "alien.glb")
    packed = tmp_path / "packed.glb"
    downstream.gltfpack(baked, packed)
    done = _check(packed, "--against", baked)
    assert done.returncode == 1
    lines = done.stdout.splitlines()
    assert lines and all(line.endswith("_OUTLINE_NORMAL (bake-outline-normals' outline normals) is gone")
                         for line in lines), lines
    warned = [line for line in done.stderr.splitlines() if "degenerate triangles" in line]
    assert warned and all("already in the baked file" in line for line in warned), done.stderr
    report = check_document(load(packed), load(baked))
    assert report["health"]["file"]["degenerate_triangles"] == report["health"]["baked"]["degenerate_triangles"] == 7
    assert {(f["kind"], f["fails"]) for f in report["findings"]} == {("loss", True), ("health", False)}
    # the same file, with slivers a tool added after the bake: those fail too
    doc = load(packed)
    prim = doc.primitives()[0]
    triangles = prim.triangles.copy()
    triangles[:5, 1] = triangles[:5, 0]
    prim.json["indices"] = doc.add_accessor(triangles.reshape(-1).astype(np.uint32), target=34963)
    worse = tmp_path / "worse.glb"
    doc.save(worse)
    report = check_document(load(worse), load(baked))
    made = [f for f in report["findings"] if f["kind"] == "health" and f["fails"]]
    assert made and all(f["origin"] == "downstream" for f in made)


def _raw_attribute(doc, prim, name, values):
    """Point ``name`` at float32 ``values`` written as raw bytes (toonprep refuses to write NaN: these bytes stand
    for another tool's output)."""
    values = np.asarray(values, np.float32)
    view = doc.add_buffer_view(values.tobytes(), target=34962)
    accessor = {"bufferView": view, "componentType": 5126, "count": len(values), "type": f"VEC{values.shape[1]}"}
    if name == "POSITION":
        finite = values[np.isfinite(values).all(axis=1)]
        accessor |= {"min": finite.min(axis=0).tolist(), "max": finite.max(axis=0).tolist()}
    doc.json["accessors"].append(accessor)
    prim.attributes[name] = len(doc.json["accessors"]) - 1


COMPENSATE = [{"name": "bake-outline-normals", "compensate": True}]


def test_a_compensated_bake_passes_and_normalising_it_fails_against_the_bake(models_dir, tmp_path):
    """--compensate stores width factors in [1, 4] as the vector's length: a fresh bake passes (alone and against
    itself, lengths compared); a renormalising tool destroys them: against the bake that fails; a length out of
    [1, 4] fails alone."""
    baked = _bake(models_dir, tmp_path, COMPENSATE, "Duck.glb")
    lengths = np.linalg.norm(load(baked).primitives()[0].attribute("_OUTLINE_NORMAL"), axis=1)
    assert (lengths > 1.05).sum() > 100  # the bake really stored widths (Duck's hard edges)
    assert _check(baked).returncode == 0
    report = check_document(load(baked), load(baked))
    assert report["ok"], report["findings"]
    assert report["compared"][0]["lengths_lost"] == report["compared"][0]["lengths_differing"] == 0
    doc = load(baked)
    prim = doc.primitives()[0]
    outline = prim.attribute("_OUTLINE_NORMAL").astype(np.float64)
    prim.set_attribute("_OUTLINE_NORMAL", (outline / np.linalg.norm(outline, axis=1, keepdims=True)).astype(np.float32))
    normalised = tmp_path / "normalised.glb"
    doc.save(normalised)
    done = _check(normalised, "--against", baked)
    assert done.returncode == 1
    assert done.stdout.splitlines() == [f"file: _OUTLINE_NORMAL: {n} of {(lengths > 1 + 0.02).sum()} baked vertices "
                                        "with a compensated width above 1 now decode to length 1 (a later tool "
                                        "normalised the channel): the --compensate widths are lost"
                                        for n in [json.loads(_check(normalised, "--against", baked, "--json").stdout)[
                                            "compared"][0]["lengths_lost"]]]
    assert json.loads(_check(normalised, "--against", baked, "--json").stdout)["compared"][0]["lengths_lost"] > 100
    prim.set_attribute("_OUTLINE_NORMAL", (outline * 5.0).astype(np.float32))
    doc.save(tmp_path / "long.glb")
    lines = [f["line"] for f in check_document(load(tmp_path / "long.glb"))["findings"]]
    assert len(lines) == 1 and "rows are outside the compensated widths [1, 4]" in lines[0], lines


def test_nan_positions_and_nan_outline_normals_fail_without_against(models_dir, tmp_path):
    """A NaN position is never intent: it fails with no --against; zero normals only warn (their origin is
    unknown); a NaN outline normal is a loss."""
    baked = _bake(models_dir, tmp_path, [THREEJS[0]], "Duck.glb")
    doc = load(baked)
    prim = doc.primitives()[0]
    positions = prim.positions.copy()
    positions[7] = np.nan
    _raw_attribute(doc, prim, "POSITION", positions)
    normals = prim.normals.copy()
    normals[:5] = 0.0
    prim.set_attribute("NORMAL", normals)
    nan_position = tmp_path / "nanP.glb"
    doc.save(nan_position)
    done = _check(nan_position)
    assert done.returncode == 1
    assert done.stdout.splitlines() == [f"{prim.label}: 1 POSITION rows are NaN or infinite"]
    assert f"{prim.label}: 5 NORMAL rows are zero [mesh health" in done.stderr
    doc = load(baked)
    prim = doc.primitives()[0]
    outline = prim.attribute("_OUTLINE_NORMAL").copy()
    outline[3] = np.nan
    _raw_attribute(doc, prim, "_OUTLINE_NORMAL", outline)
    lines = [f["line"] for f in check_document(doc)["findings"]]
    assert lines == [f"{prim.label}: _OUTLINE_NORMAL: 1 of {len(outline)} rows do not decode to unit vectors "
                     "(1 NaN or infinite)"]  # not "length off by up to 0.000" (audit F10)


def _unweld(doc):
    """De-index every primitive, as a tool that unwelds does: one row per triangle corner."""
    for prim in doc.primitives():
        corners = prim.triangles.reshape(-1)
        rows = {name: prim.attribute(name)[corners] for name in prim.attributes}
        for name, values in rows.items():
            prim.attributes[name] = doc.add_accessor(values, target=34962, bounds=name == "POSITION")
        del prim.json["indices"]


def test_an_unweld_does_not_make_the_inputs_zero_normal_downstream(models_dir, tmp_path):
    """Duck with one zero NORMAL of its own, baked, then de-indexed by a later tool: the zero row is copied into
    each corner, but it is the same position, so it stays the input's (a warning); a zero NORMAL at a new position
    is downstream and fails."""
    doc = load(models_dir / "Duck.glb")
    prim = doc.primitives()[0]
    normals = prim.normals.copy()
    normals[100] = 0.0
    prim.set_attribute("NORMAL", normals)
    apply_steps(doc, pipeline_from_dict({"step": [THREEJS[0]]}))
    baked = tmp_path / "zbaked.glb"
    doc.save(baked)
    doc = load(baked)
    _unweld(doc)
    unwelded = tmp_path / "zdown.glb"
    doc.save(unwelded)
    report = check_document(load(unwelded), load(baked))
    assert report["ok"], report["findings"]
    assert report["health"]["file"]["zero_normals"] > report["health"]["baked"]["zero_normals"] == 1
    assert [(f["problem"], f["origin"]) for f in report["findings"]] == [("zero_normals", "input")]
    prim = doc.primitives()[0]
    normals = prim.normals.copy()
    far = int(np.argmax(np.linalg.norm(prim.positions - load(baked).primitives()[0].positions[100], axis=1)))
    normals[far] = 0.0
    prim.set_attribute("NORMAL", normals)
    doc.save(unwelded)
    done = _check(unwelded, "--against", baked)
    assert done.returncode == 1
    assert done.stdout.endswith("(1 position(s) where the baked file had no zero NORMAL: a later tool made them)\n")


def test_dropped_normal_layer_starts_warn_and_fail_with_strict(models_dir, tmp_path):
    """gltfpack drops the _TOONPREP_NORMAL_START_k attributes and keeps the layer records: check warns (a rerun
    from the current NORMAL recovers it), --strict fails."""
    flatten = {"name": "edit-normals", "operation": "flatten", "axis": [0.0, 1.0, 0.0]}
    path = _bake(models_dir, tmp_path, [flatten], "Duck.glb")
    assert _check(path, "--strict").returncode == 0
    doc = load(path)
    prim = doc.primitives()[0]
    assert prim.json["extras"]["toonprep"]["edit-normals"]["attribute"] == "_TOONPREP_NORMAL_START_0"
    del prim.attributes["_TOONPREP_NORMAL_START_0"]
    dropped = tmp_path / "dropped.glb"
    doc.save(dropped)
    line = (f"{prim.label}: normal layer 'edit-normals' lost its start (_TOONPREP_NORMAL_START_0 is gone, a later "
            "tool dropped it): recoverable only by rerunning it from the current NORMAL, which then stacks on the "
            "edits above it instead of replacing its own")
    done = _check(dropped)
    assert done.returncode == 0 and done.stdout.endswith("; 1 lost normal-layer start(s)\n")
    assert done.stderr == f"toonprep: warning: {line} [recoverable, not a toon channel: --strict fails on it]\n"
    strict = _check(dropped, "--strict")
    assert strict.returncode == 1 and strict.stdout.splitlines() == [line]


def test_bake_masks_record_channel_and_values_are_checked(models_dir, tmp_path):
    """bake-masks' COLOR set and record: a fresh bake passes; altered alpha, a dropped set and a dropped record
    fail."""
    path = _bake(models_dir, tmp_path, [{"name": "bake-masks", "outline_width": "curvature"}], "Duck.glb")
    report = check_document(load(path), load(path))
    assert report["ok"] and report["checked"] == ["bake-masks"], report["findings"]
    # an outline bake into the same set afterwards replaces the offset mask in r (the width in a stays): not a loss
    both = _bake(models_dir, tmp_path, [{"name": "bake-masks", "outline_width": "curvature", "shadow_offset": "ao",
                                         "rays": 8}, {"name": "bake-outline-normals", "target": "color"}],
                 "Duck.glb", "both.glb")
    report = check_document(load(both))
    assert report["ok"] and report["checked"] == ["bake-masks", "bake-outline-normals"], report["findings"]
    doc = load(path)
    prim = doc.primitives()[0]
    colors = prim.attribute("COLOR_0").astype(np.float32)
    colors[:20, 3] = np.clip(colors[:20, 3] + 0.5, 0, 1) - np.where(colors[:20, 3] > 0.5, 0.5, 0.0)
    colors[:20, 0] = 0.25  # not a mask component: free to change
    prim.set_attribute("COLOR_0", colors)
    lines = [f["line"] for f in check_document(doc)["findings"]]
    assert len(lines) == 1 and lines[0].startswith(f"{prim.label}: COLOR_0: bake-masks' masks (a) differ from what "
                                                   "was baked") and "at 20 of" in lines[0], lines
    del prim.attributes["COLOR_0"]
    assert [f["line"] for f in check_document(doc)["findings"]] == [
        f"{prim.label}: COLOR_0 (bake-masks' masks) is gone"]
    doc = load(path)
    del doc.primitives()[0].json["extras"]
    assert [f["line"] for f in check_document(doc)["findings"]] == [
        f"{prim.label}: bake-masks' record (extras.toonprep.masks) is gone"]
