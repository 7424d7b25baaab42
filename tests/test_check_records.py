"""Stale toonprep records: a later tool that prunes or renumbers accessors leaves ``extras.toonprep`` records naming an
accessor that is gone or is another one now. ``check`` reports each (a warning of kind ``record``, a failure with
--strict), by the same rule (toonprep.gltf.checks.stale_records) the commands that change a file refuse it by."""

from __future__ import annotations

import subprocess
import sys

import downstream
import pytest

from toonprep.check import check_document
from toonprep.gltf import load
from toonprep.gltf.checks import stale_records
from toonprep.pipeline import apply_steps, pipeline_from_dict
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
    its channel's types (VEC3 in a morph target); a layer's start and the generated NORMAL VEC3 rows; a custom
    channel any type. A missing accessor is ``missing``; a matching one is no problem."""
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
    }}}
    problems = {p.key: p for p in stale_records(prim, accessors)}
    assert sorted(problems) == ["masks.original.COLOR_1", "outline_normals.original.COLOR_0",
                                "outline_normals.original.NORMAL", "transfer-normals"]
    assert problems["masks.original.COLOR_1"].missing
    assert not problems["transfer-normals"].missing and "(SCALAR, 36 rows), not what it kept (VEC3, 24 rows)" in (
        problems["transfer-normals"].message)
    prim["indices"] = 3  # now 24 triangles: the adjacency of 72 indices is a third of what it kept
    assert "not what it kept (SCALAR, 144 rows)" in {p.key: p for p in stale_records(prim, accessors)}[
        "adjacency"].message
