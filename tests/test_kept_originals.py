"""A channel a bake replaces (bake-outline-normals --overwrite, its presets, bake-masks over an existing COLOR set)
is kept as a vertex attribute of the primitive (``_TOONPREP_OUTLINE_ORIGINAL_<CHANNEL>``,
``_TOONPREP_MASKS_ORIGINAL_COLOR_N``, morph deltas under the same name in each target), not as an accessor only
``extras.toonprep`` names: the validator reports nothing unused, removing the bake still gives back the input bit
for bit, files of the old form (tests/references/originals_v1, written by the old code) read, rerun, remove and are
migrated, and which bake came first is the records' ``order``, not their JSON key order."""

from __future__ import annotations

import importlib.util
import json
import warnings
from pathlib import Path

import numpy as np
import pytest
import validator
from conftest import CORPUS, MODELS
from test_bake_outline_corpus import restored_difference

from toonprep.check import check_document
from toonprep.gltf import load
from toonprep.steps import bake_masks, bake_outline_normals
from toonprep.steps.channel_safety import drop_originals
from toonprep_cli.main import main

REFERENCES = Path(__file__).resolve().parent / "references" / "originals_v1"
HAS_OPEN3D = importlib.util.find_spec("open3d") is not None
needs_open3d = pytest.mark.skipif(not HAS_OPEN3D, reason="open3d not installed (bake-masks' rays)")
OUTLINE, MASKS = "bake-outline-normals", "bake-masks"
MODULES = {OUTLINE: bake_outline_normals, MASKS: bake_masks}
LILTOON = [OUTLINE, "--preset", "liltoon", "--overwrite"]
MASKS_OVER = [MASKS, "--shadow-offset", "ao", "--outline-width", "curvature", "--rays", "8", "--overwrite"]
WIDTH_ONLY = [MASKS, "--outline-width", "curvature", "--rays", "8"]
THICKNESS = [MASKS, "--outline-width", "thickness", "--rays", "8"]
KEPT = "_TOONPREP_"


def run(argv: list[str], source: Path, out: Path) -> None:
    status = main([argv[0], str(source), "-o", str(out), "-q", *argv[1:]])
    assert status == 0, (argv, source)


def chain(source: Path, steps: list[list[str]], folder: Path) -> list[Path]:
    """Run ``steps`` one after another from ``source``; returns every output."""
    outputs, current = [], source
    for k, argv in enumerate(steps):
        out = folder / f"{k}.glb"
        run(argv, current, out)
        outputs.append(out)
        current = out
    return outputs


def originals(path: Path) -> dict[str, dict]:
    """Every kept-original record of the file, by "mesh/primitive key"."""
    found = {}
    for prim in load(path).primitives(triangles_only=False):
        for key, entry in (prim.json.get("extras", {}).get("toonprep", {}) or {}).items():
            if ".original." in key:
                found[f"{prim.mesh_index}/{prim.index} {key}"] = entry
    return found


def attribute_form(path: Path) -> list[str]:
    """What is wrong with the file's kept originals (empty: every record names an attribute of its primitive or
    morph target that holds an accessor, and nothing else is kept)."""
    wrong = []
    for prim in load(path).primitives(triangles_only=False):
        entries = prim.json.get("extras", {}).get("toonprep", {}) or {}
        named = set()
        for key, entry in entries.items():
            if ".original." not in key:
                continue
            holder = prim.attributes if "target" not in entry else prim.json["targets"][entry["target"]]
            name = entry.get("attribute")
            if "accessor" in entry or not isinstance(name, str) or name not in holder:
                wrong.append(f"{prim.label} {key}: {entry}")
            named.add((entry.get("target"), name))
        holders = [(None, prim.attributes), *enumerate(prim.json.get("targets", []))]
        for target, holder in holders:
            for name in holder:
                if name.startswith(KEPT) and "ORIGINAL" in name and (target, name) not in named:
                    wrong.append(f"{prim.label}: {name} (target {target}) kept by no record")
    return wrong


def remove_all(path: Path, steps: list[list[str]]):
    """The document of ``path`` with the bakes of ``steps`` removed, the last first (Python API: remove)."""
    doc = load(path)
    for name in dict.fromkeys(argv[0] for argv in reversed(steps)):
        MODULES[name].remove(doc)
    return doc


# ------------------------------------------------------------------------------------------------ the corpus
def corpus_cases() -> list[tuple[Path, list[list[str]]]]:
    """(model, the bakes to run) wherever a bake replaces a channel that holds data: TEXCOORD_0 (uv:0 --overwrite),
    COLOR_0 with real colours (liltoon, bake-masks over it, both in either order), TANGENT (tangent preset)."""
    cases = []
    for path in CORPUS:
        prims = load(path).primitives()
        names = {name for prim in prims for name in prim.attributes}
        if "TEXCOORD_0" in names:
            cases.append((path, [[OUTLINE, "--target", "uv:0", "--overwrite"]]))
        coloured = any("COLOR_0" in p.attributes and not np.all(p.attribute("COLOR_0") == 1.0) for p in prims)
        if coloured:
            cases.append((path, [LILTOON]))
            if HAS_OPEN3D:
                cases += [(path, [MASKS_OVER]), (path, [MASKS_OVER, LILTOON]), (path, [LILTOON, WIDTH_ONLY])]
        if "TANGENT" in names:
            cases.append((path, [[OUTLINE, "--preset", "tangent", "--overwrite"]]))
    return cases


def test_overwrite_bakes_on_the_corpus_leave_nothing_unused_and_remove_to_the_input(tmp_path):
    """Every corpus model where a bake replaces data: the outputs name every kept original as an attribute,
    the validator reports nothing new (UNUSED_OBJECT included) and no unused accessor or bufferView, and removing
    the bakes gives back the input (BIN chunk and JSON)."""
    if not CORPUS:
        pytest.skip(f"real model corpus not found at {MODELS}")
    cases = corpus_cases()
    assert {p.name for p, _ in cases} >= {"BoxVertexColors.glb", "AnimatedMorphCube.glb", "LeePerrySmith.glb"}
    failures, outputs = [], []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # superseded-mask notes
        for k, (source, steps) in enumerate(cases):
            folder = tmp_path / str(k)
            folder.mkdir()
            made = chain(source, steps, folder)
            label = f"{source.name} {[s[:4] for s in steps]}"
            kept = originals(made[-1])
            if not kept:
                failures.append(f"{label}: nothing kept (the case tests nothing)")
            failures += [f"{label}: {w}" for out in made for w in attribute_form(out)]
            difference = restored_difference(remove_all(made[-1], steps).to_glb(), load(source).to_glb())
            if difference:
                failures.append(f"{label}: removing the bakes does not give the input back: {difference}")
            outputs += [(source, out, label) for out in made]
    reports = validator.validate_many(sorted({*(s for s, _, _ in outputs), *(o for _, o, _ in outputs)}))
    for source, out, label in outputs:
        issues = validator.new_issues(reports[source], reports[out], unused=True)
        unused = validator.unused_data(reports[out]) - validator.unused_data(reports[source])
        if issues or unused > 0:
            failures.append(f"{label} {out.name}: validator: {issues}, {unused} more unused accessors/views")
    assert failures == [], "\n".join(failures)


# ------------------------------------------------------------------------------------------------ the old form
OLD = {  # old file -> the bakes make.py ran on input.glb (the old code) to make it
    "old.glb": [MASKS_OVER, LILTOON],
    "old_uv.glb": [[OUTLINE, "--target", "uv:1", "--overwrite", "--fill-sets"]],
    "old_tangent.glb": [[OUTLINE, "--preset", "tangent", "--overwrite"]],
}


def reference(name: str) -> Path:
    path = REFERENCES / name
    assert path.is_file(), path
    return path


@pytest.mark.parametrize("name", sorted(OLD))
def test_a_file_of_the_old_form_reads_reruns_removes_and_is_migrated(name, tmp_path):
    """The old file keeps its originals as accessors only extras name (the validator: UNUSED_OBJECT). With this
    code: removing its bakes (either order) gives back input.glb byte for byte; rerunning its last bake gives the
    same bytes as the new code running the whole sequence on input.glb, in the attribute form, nothing unused."""
    if name == "old.glb" and not HAS_OPEN3D:
        pytest.skip("open3d not installed (bake-masks' rays)")
    old, source, steps = reference(name), reference("input.glb"), OLD[name]
    assert any("accessor" in e for e in originals(old).values())  # the old form, as written by the old code
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for order in {tuple(dict.fromkeys(s[0] for s in steps)), tuple(dict.fromkeys(s[0] for s in steps[::-1]))}:
            doc = load(old)
            for step in order:
                MODULES[step].remove(doc)
            assert doc.to_glb() == source.read_bytes(), order
        new = chain(source, steps, tmp_path)[-1]
        rerun = tmp_path / "rerun.glb"
        run(steps[-1], old, rerun)
    assert rerun.read_bytes() == new.read_bytes()
    assert attribute_form(rerun) == [] and originals(rerun)
    reports = validator.validate_many([source, old, rerun])
    assert validator.unused_data(reports[old]) > validator.unused_data(reports[source])  # the old form's problem
    assert validator.new_issues(reports[source], reports[rerun]) == []  # (uv:1 --fill-sets adds TEXCOORD sets no
    assert validator.unused_data(reports[rerun]) == validator.unused_data(reports[source])  # material reads)


@needs_open3d
def test_any_bake_write_migrates_the_whole_file(tmp_path):
    """A bake-masks on old_uv.glb (it does not touch TEXCOORD_1, where the outline bake is) and the removal of one
    bake from old.glb: the originals the other bake kept come out in the attribute form too, nothing is unused."""
    masked, halfway = tmp_path / "masked.glb", tmp_path / "halfway.glb"
    run([*WIDTH_ONLY, "--overwrite"], reference("old_uv.glb"), masked)  # over Head's colours: kept too
    assert set(originals(masked)) == {"0/0 outline_normals.original.TEXCOORD_1", "0/0 masks.original.COLOR_0"}
    assert attribute_form(masked) == []
    doc = load(reference("old.glb"))
    bake_outline_normals.remove(doc)
    doc.save(halfway)
    assert set(originals(halfway)) == {"0/0 masks.original.COLOR_0"} and attribute_form(halfway) == []
    source = reference("input.glb")
    reports = validator.validate_many([source, masked, halfway])
    for out in (masked, halfway):
        assert validator.unused_data(reports[out]) == validator.unused_data(reports[source]), out.name
        assert validator.new_issues(reports[source], reports[out]) == [], out.name
    restored = remove_all(masked, [*OLD["old_uv.glb"], WIDTH_ONLY])
    assert restored.to_glb() == source.read_bytes()


@needs_open3d
def test_a_masks_rebake_on_an_old_file_updates_the_set_the_outline_bake_keeps(tmp_path):
    """old.glb (masks then liltoon; records without "order": which came first is their key order) re-baked with a
    thickness width: the same file as the new code's masks -> liltoon -> thickness, and removing both gives back the
    input."""
    source = reference("input.glb")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        new = chain(source, [*OLD["old.glb"], THICKNESS], tmp_path)[-1]
        rerun = tmp_path / "rerun.glb"
        run(THICKNESS, reference("old.glb"), rerun)
    assert rerun.read_bytes() == new.read_bytes()
    assert remove_all(rerun, OLD["old.glb"]).to_glb() == source.read_bytes()


# ------------------------------------------------------------------------------------------------ bake order
def shuffled(path: Path, out: Path) -> Path:
    """``path`` with each primitive's extras.toonprep keys in reverse order (a tool that does not keep JSON key
    order), saved as ``out``."""
    doc = load(path)
    for prim in doc.primitives(triangles_only=False):
        owned = prim.json.get("extras", {}).get("toonprep")
        if isinstance(owned, dict):
            items = list(owned.items())[::-1]
            owned.clear()
            owned.update(items)
    doc.save(out)
    return out


@needs_open3d
@pytest.mark.parametrize("first", ["masks", "outline"])
def test_which_bake_came_first_is_recorded_not_read_from_key_order(first, tmp_path):
    """masks -> liltoon (the outline bake keeps the masked set) and liltoon -> masks (it keeps the input's colours),
    then a masks re-bake: with extras.toonprep's keys reversed the outcome is the same, attribute by attribute (key
    order would have put the re-bake's masks into the input's colours, or left the kept set stale). Each record says
    its place: "order" 0 and 1."""
    source = reference("input.glb")
    steps = [MASKS_OVER, LILTOON] if first == "masks" else [LILTOON, WIDTH_ONLY]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        baked = chain(source, steps, tmp_path)[-1]
        entries = load(baked).primitives()[0].json["extras"]["toonprep"]
        assert (entries["masks"]["order"], entries["outline_normals"]["order"]) == \
            ((0, 1) if first == "masks" else (1, 0))
        straight, turned = tmp_path / "straight.glb", tmp_path / "turned.glb"
        run(THICKNESS, baked, straight)
        run(THICKNESS, shuffled(baked, tmp_path / "shuffled.glb"), turned)
    for a, b in zip(load(straight).primitives(), load(turned).primitives(), strict=True):
        assert sorted(a.attributes) == sorted(b.attributes)
        for name in a.attributes:
            assert np.array_equal(a.attribute(name), b.attribute(name)), (a.label, name)
    restored = remove_all(turned, steps)
    assert restored_difference(restored.to_glb(), source.read_bytes()) is None


# ------------------------------------------------------------------------------------------------ dropped, shipped
def test_a_dropped_original_is_reported_and_removal_still_runs(tmp_path, capsys):
    """A tool that drops the kept attribute (gltfpack without -kv): check warns (record finding, fails only with
    --strict), removing the bake warns that the original cannot come back and leaves a valid file; drop_originals
    (a file to ship) removes every kept attribute."""
    source = reference("input.glb")
    baked = tmp_path / "baked.glb"
    run([OUTLINE, "--target", "uv:1", "--overwrite", "--fill-sets"], source, baked)
    doc = load(baked)
    assert drop_originals(doc) == 1
    assert not [n for p in doc.primitives() for n in p.attributes if "ORIGINAL" in n]
    report = check_document(doc)
    lines = [f["line"] for f in report["findings"] if f["kind"] == "record"]
    assert lines == ["mesh 0 'Head' primitive 0: 'outline_normals.original.TEXCOORD_1' lost the TEXCOORD_1 the bake "
                     "replaced (_TOONPREP_OUTLINE_ORIGINAL_TEXCOORD_1 is gone, a later tool dropped it): removing "
                     "the bake cannot put it back"]
    assert report["ok"] and not check_document(doc, strict=True)["ok"]
    with pytest.warns(UserWarning, match="kept original of TEXCOORD_1 is gone"):
        bake_outline_normals.remove(doc)
    removed = tmp_path / "removed.glb"
    doc.save(removed)
    prim = load(removed).primitives()[0]
    assert "TEXCOORD_1" not in prim.attributes and "extras" not in prim.json  # nothing to put back, no record left
    assert validator.new_issues(validator.validate(source), validator.validate(removed)) == []


def test_kept_morph_deltas_are_attributes_of_their_target(tmp_path):
    """The tangent preset over the Cube's TANGENT, which a morph target moves: the target keeps its TANGENT deltas
    as _TOONPREP_OUTLINE_ORIGINAL_TANGENT (the base keeps the TANGENT under the same name), after its POSITION."""
    out = tmp_path / "tangent.glb"
    run(OLD["old_tangent.glb"][0], reference("input.glb"), out)
    cube = load(out).primitives()[1]
    before = load(reference("input.glb")).primitives()[1]
    name = "_TOONPREP_OUTLINE_ORIGINAL_TANGENT"
    assert list(cube.json["targets"][0]) == ["POSITION", name]
    assert cube.json["targets"][0][name] == before.json["targets"][0]["TANGENT"]
    assert list(cube.attributes)[-1] == name and cube.attributes[name] == before.attributes["TANGENT"]
    assert json.dumps(cube.json["extras"]["toonprep"]["outline_normals.original.TANGENT.target.0"]) == json.dumps(
        {"attribute": name, "channel": "TANGENT", "position": 1, "target": 0})


@needs_open3d
def test_the_set_as_baked_is_an_attribute_once_paint_changed_the_live_set(tmp_path):
    """bake-masks, a mask painted over it, bake-masks again: the record's accessor (the set as baked, which no
    attribute holds any more) is the attribute _TOONPREP_MASKS_BAKED_COLOR_0, so nothing is unused; a second
    re-bake gives the same values, and removing the masks leaves neither the record nor the attribute."""
    from toonprep.paint import Brush, PaintSession, Stroke

    source, baked, painted = reference("input.glb"), tmp_path / "baked.glb", tmp_path / "painted.glb"
    run([*WIDTH_ONLY, "--overwrite"], source, baked)
    session = PaintSession(load(baked))
    session.apply(Stroke(Brush("mask", 0.5, 1.0, channel="color.a", value=0.3), ((0.0, 0.0, -1.0),)))
    session.write()
    session.doc.save(painted)
    assert load(painted).primitives()[0].attributes.get("_TOONPREP_MASKS_BAKED_COLOR_0") is not None  # paint alone
    reports = validator.validate_many([source, painted])
    assert validator.unused_data(reports[painted]) == validator.unused_data(reports[source])
    again, twice = tmp_path / "again.glb", tmp_path / "twice.glb"
    run(THICKNESS, painted, again)
    run(THICKNESS, again, twice)
    for a, b in zip(load(again).primitives(), load(twice).primitives(), strict=True):  # (renumbered once: as before)
        assert list(a.attributes) == list(b.attributes)
        assert all(np.array_equal(a.attribute(name), b.attribute(name)) for name in a.attributes)
    head = load(again).primitives()[0]
    record = head.json["extras"]["toonprep"]["masks"]
    assert head.attributes["_TOONPREP_MASKS_BAKED_COLOR_0"] == record["accessor"] != head.attributes["COLOR_0"]
    reports = validator.validate_many([source, again])
    assert validator.unused_data(reports[again]) == validator.unused_data(reports[source])
    doc = load(again)
    bake_masks.remove(doc)
    assert not [name for p in doc.primitives() for name in p.attributes if name.startswith(KEPT)]
    assert all("masks" not in p.json.get("extras", {}).get("toonprep", {}) for p in doc.primitives())


@pytest.mark.parametrize("method", ["meshopt", "draco"])
def test_compression_keeps_the_originals_exactly(method, tmp_path):
    """--compress: the kept TANGENT of the Cube and its morph deltas are stored exactly (meshopt would filter a float
    attribute, the exponential filter loses bits), so removing the bake from the compressed file gives the input's
    values back."""
    pytest.importorskip("meshopt" if method == "meshopt" else "DracoPy")
    out = tmp_path / "packed.glb"
    assert main([OUTLINE, str(reference("input.glb")), "--preset", "tangent", "--overwrite", "--compress", method,
                 "-o", str(out), "-q"]) == 0
    before = load(reference("input.glb")).primitives()[1]
    doc = load(out)
    bake_outline_normals.remove(doc)
    cube = doc.primitives()[1]  # a primitive with morph targets keeps its vertex order
    assert np.array_equal(cube.attribute("TANGENT"), before.attribute("TANGENT"))
    assert np.array_equal(cube.target_attribute(0, "TANGENT"), before.target_attribute(0, "TANGENT"))
