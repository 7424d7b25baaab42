"""Stale toonprep records: a later tool that prunes or renumbers accessors leaves ``extras.toonprep`` records naming an
accessor that is gone or is another one now. ``check`` reports each (a warning of kind ``record``, a failure with
--strict), by the same rule (toonprep.gltf.checks.stale_records) the commands that change a file refuse it by."""

from __future__ import annotations

import subprocess
import sys
import warnings

import downstream
import pytest
import validator
from test_kept_originals import (
    HAS_OPEN3D,
    LILTOON,
    OUTLINE,
    REFERENCES,
    WIDTH_ONLY,
    attribute_form,
    chain,
    originals,
    run,
)

from toonprep.check import check_document
from toonprep.gltf import load
from toonprep.gltf.checks import stale_records
from toonprep.pipeline import apply_steps, pipeline_from_dict
from toonprep.steps import bake_outline_normals
from toonprep_cli.main import main

CLI = [sys.executable, "-m", "toonprep_cli"]
MASKS = {"name": "bake-masks", "outline_width": "curvature"}


def _bake(models_dir, path, steps):
    if not (models_dir / "Duck.glb").exists():
        pytest.skip("Duck.glb not in the models folder")
    doc = load(models_dir / "Duck.glb")
    apply_steps(doc, pipeline_from_dict({"step": steps}))
    doc.save(path)
    return path


def _check(*args):
    return subprocess.run(CLI + ["check", *map(str, args)], capture_output=True, text=True)


def _records(report):
    return [f for f in report["findings"] if f["kind"] == "record"]


def test_gltf_transform_weld_leaves_the_masks_record_naming_another_accessor(models_dir, tmp_path, capsys):
    """Duck with masks and adjacency, through ``gltf-transform weld``: it writes the adjacency accessor (which only
    a record names) first and every other one a place later, so the masks record now names TEXCOORD_0. check warns
    (fails with --strict); a command that changes the file refuses it with the same words, writing nothing."""
    baked = _bake(models_dir, tmp_path / "baked.glb", [MASKS, {"name": "build-adjacency"}])
    assert _records(check_document(load(baked))) == []
    welded = tmp_path / "welded.glb"
    downstream.run("gltf-transform", "weld", baked, welded)
    doc = load(welded)
    prim = doc.primitives()[0]
    index = prim.json["extras"]["toonprep"]["masks"]["accessor"]
    named = doc.json["accessors"][index]
    assert index != prim.attributes["COLOR_0"] and named["type"] == "VEC2"  # what the tool did, measured
    records = _records(check_document(doc, load(baked)))
    assert len(records) == 1 and not records[0]["fails"], records  # the adjacency record is judged as a loss
    message = (f"toonprep record 'masks' names accessor {index} (VEC2, {named['count']} rows), not what it kept "
               f"(VEC3 or VEC4, {prim.vertex_count} rows): a later tool renumbered the accessors")
    assert records[0]["message"].startswith(message + " (the commands that change this file refuse it")
    assert any("adjacency" in f["message"] and f["kind"] == "loss" for f in check_document(doc)["findings"])
    assert records[0]["fails"] is False and _records(check_document(doc, strict=True))[0]["fails"] is True

    out = tmp_path / "out.glb"
    assert main(["bake-masks", str(welded), "-o", str(out), "--outline-width", "curvature"]) == 2
    captured = capsys.readouterr()
    assert captured.err.splitlines() == [f"toonprep: error: mesh 0 primitive 0: {message}"] and not out.exists()


def test_a_stale_record_warns_and_fails_with_strict_on_the_command_line(models_dir, tmp_path):
    """A masks record naming the index accessor (SCALAR, another count), as a pruning tool leaves it: exit 0 with
    the warning and the count in the success line; --strict: exit 1 with the line on stdout."""
    path = _bake(models_dir, tmp_path / "baked.glb", [MASKS])
    assert _check(path, "--strict").returncode == 0
    doc = load(path)
    prim = doc.primitives()[0]
    prim.json["extras"]["toonprep"]["masks"]["accessor"] = prim.json["indices"]
    stale = tmp_path / "stale.glb"
    doc.save(stale)
    line = (f"{prim.label}: toonprep record 'masks' names accessor {prim.json['indices']} (SCALAR, "
            f"{len(prim.triangles) * 3} rows), not what it kept (VEC3 or VEC4, {prim.vertex_count} rows): a later "
            "tool renumbered the accessors (the commands that change this file refuse it; rerun toonprep's steps "
            "before that tool)")
    done = _check(stale)
    assert done.returncode == 0 and done.stdout.endswith("; 1 stale toonprep record(s)\n"), done
    assert done.stderr == f"toonprep: warning: {line} [a stale record, not a toon channel: --strict fails on it]\n"
    strict = _check(stale, "--strict")
    assert strict.returncode == 1 and strict.stdout.splitlines() == [line]


def test_the_rule_per_record():
    """What each record kept: the adjacency 6 SCALAR indices per triangle; a kept original one row per vertex of
    its channel's types (in a morph target the delta types glTF allows: VEC3 for POSITION, NORMAL and TANGENT, VEC2
    for TEXCOORD_n, VEC3 or VEC4 for COLOR_n); a layer's start and the generated NORMAL VEC3 rows; a custom channel
    any type. A missing accessor is ``missing``; a matching one is no problem."""
    accessors = [{"type": "SCALAR", "count": 36}, {"type": "VEC3", "count": 24}, {"type": "VEC4", "count": 24},
                 {"type": "SCALAR", "count": 72}, {"type": "VEC2", "count": 24}]
    prim = {"attributes": {"POSITION": 1}, "indices": 0, "extras": {"toonprep": {
        "adjacency": {"accessor": 3},
        "outline_normals.original.TANGENT": {"accessor": 2, "channel": "TANGENT", "position": 1},
        "outline_normals.original.COLOR_0": {"accessor": 4, "channel": "COLOR_0", "position": 2},
        "outline_normals.original.NORMAL": {"accessor": 2, "channel": "NORMAL", "position": 0, "target": 0},
        "outline_normals.original._OUTLINE_NORMAL": {"accessor": 4, "channel": "_OUTLINE_NORMAL", "position": 3},
        "outline_normals.generated.NORMAL": {"accessor": 1},
        "transfer-normals": {"accessor": 0, "layer": 0},
        "edit-normals": {"accessor": None, "layer": 1},
        "masks.original.COLOR_1": {"accessor": 7, "channel": "COLOR_1", "position": 4},
        "outline_normals.original.TEXCOORD_0.target.0": {"accessor": 4, "channel": "TEXCOORD_0", "target": 0},
        "outline_normals.original.TEXCOORD_1.target.0": {"accessor": 1, "channel": "TEXCOORD_1", "target": 0},
        "outline_normals.original.COLOR_0.target.0": {"accessor": 2, "channel": "COLOR_0", "target": 0},
        "masks.original.COLOR_2.target.0": {"accessor": 1, "channel": "COLOR_2", "target": 0},
        "masks.original.COLOR_3.target.0": {"accessor": 4, "channel": "COLOR_3", "target": 0},
        "outline_normals.original.TANGENT.target.0": {"accessor": 2, "channel": "TANGENT", "target": 0},
        "outline_normals.original._OUTLINE_NORMAL.target.0": {"accessor": 2, "channel": "_OUTLINE_NORMAL",
                                                              "target": 0},
    }}}
    problems = {p.key: p for p in stale_records(prim, accessors)}
    assert sorted(problems) == ["masks.original.COLOR_1", "masks.original.COLOR_3.target.0",
                                "outline_normals.original.COLOR_0", "outline_normals.original.NORMAL",
                                "outline_normals.original.TANGENT.target.0",
                                "outline_normals.original.TEXCOORD_1.target.0", "transfer-normals"]
    assert "not what it kept (VEC2, 24 rows)" in problems["outline_normals.original.TEXCOORD_1.target.0"].message
    assert "not what it kept (VEC3 or VEC4, 24 rows)" in problems["masks.original.COLOR_3.target.0"].message
    assert problems["masks.original.COLOR_1"].missing
    assert not problems["transfer-normals"].missing and "(SCALAR, 36 rows), not what it kept (VEC3, 24 rows)" in (
        problems["transfer-normals"].message)
    prim["indices"] = 3  # now 24 triangles: the adjacency of 72 indices is a third of what it kept
    assert "not what it kept (SCALAR, 144 rows)" in {p.key: p for p in stale_records(prim, accessors)}[
        "adjacency"].message


# ------------------------------------------------------------------------------------------------ old morph records
MORPH_REFERENCES = REFERENCES.parent / "morph_originals_v1"
OLD_MORPH = {  # old file (written by toonprep 1afaf27, see its make.py) -> the bake that made it from input.glb
    "old_uv.glb": [OUTLINE, "--target", "uv:0", "--overwrite"],
    "old_color.glb": LILTOON,
}


@pytest.mark.parametrize("name", sorted(OLD_MORPH))
def test_old_kept_morph_deltas_of_vec2_and_vec4_channels_are_not_stale(name, tmp_path, capsys):
    """1afaf27 kept the TEXCOORD_0 (VEC2) and COLOR_0 (VEC4) morph deltas a bake replaced as accessors only their
    records name (``...target.T``); they are what glTF allows for those semantics, not stale: ``check`` finds no
    record problem and exits 0, the writing commands read the file, rerunning the bake gives the new code's bytes
    for the same bake on input.glb (the attribute form), removing it gives back input.glb bit for bit, and a
    bake-masks write migrates the originals to attributes."""
    old, source, step = MORPH_REFERENCES / name, MORPH_REFERENCES / "input.glb", OLD_MORPH[name]
    kept = originals(old)
    assert any(".target." in key and "accessor" in entry for key, entry in kept.items())  # the old form
    doc = load(old)
    assert _records(check_document(doc)) == []
    assert main(["check", str(old)]) == 0
    assert capsys.readouterr().out == f"{name}: every recorded channel survived (bake-outline-normals)\n"
    adjacency = tmp_path / "adjacency.glb"
    assert main(["build-adjacency", str(old), "-o", str(adjacency), "-q"]) == 0
    bake_outline_normals.remove(doc)
    assert doc.to_glb() == source.read_bytes()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        new = chain(source, [step], tmp_path / "new")[-1]
        rerun = tmp_path / "rerun.glb"
        run(step, old, rerun)
        assert rerun.read_bytes() == new.read_bytes()
        masked = tmp_path / "masked.glb"
        if HAS_OPEN3D:
            run([*WIDTH_ONLY, "--overwrite"], old, masked)
    assert attribute_form(rerun) == [] and set(originals(rerun)) == set(kept)
    reports = validator.validate_many([source, old, rerun])
    assert validator.unused_data(reports[old]) > validator.unused_data(reports[source])  # the old form's problem
    assert validator.new_issues(reports[source], reports[rerun]) == []
    assert validator.unused_data(reports[rerun]) == validator.unused_data(reports[source])
    if HAS_OPEN3D:
        assert attribute_form(masked) == [] and set(originals(masked)) >= set(kept)
