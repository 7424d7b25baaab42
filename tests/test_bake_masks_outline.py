"""bake-masks and bake-outline-normals' COLOR target share a COLOR set: its alpha is the outline width in both
conventions, so each bake keeps the other's width there, in either order, without --overwrite; rgb is the outline
normal once bake-outline-normals writes the set (a bake-masks offset there is superseded, kept in the file, back on
remove; bake-masks does not write into it without --overwrite). Data toonprep did not write is still refused.
On the LeePerrySmith head from the corpus, validated; the previewer counts the shared width once."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest
import trimesh
import validator
from conftest import MODELS

from toonprep.gltf import load
from toonprep.gltf.build import add_material, add_mesh, new_document
from toonprep.preview.scene import draw_items
from toonprep.steps import bake_masks, bake_outline_normals
from toonprep_cli.main import main

pytestmark = pytest.mark.skipif(importlib.util.find_spec("open3d") is None, reason="open3d not installed")

HEAD = MODELS / "LeePerrySmith.glb"
MASKS = ["bake-masks", "--preset", "guilty-gear", "--rays", "16", "-q"]
OFFSET_AND_WIDTH = ["--shadow-offset", "ao", "--outline-width", "curvature"]
LILTOON = ["bake-outline-normals", "--preset", "liltoon", "-q"]


def run(args: list[str], source, out) -> int:
    return main([args[0], str(source), "-o", str(out), *args[1:]])


def codes(path) -> np.ndarray:
    """COLOR_0 of the first primitive as its unorm8 codes."""
    return np.rint(load(path).primitives()[0].attribute("COLOR_0").astype(np.float64) * 255).astype(int)


@pytest.fixture()
def head(tmp_path):
    if not HEAD.exists():
        pytest.skip(f"{HEAD} not found")
    return HEAD


def test_masks_then_liltoon_keeps_the_width_without_overwrite(head, tmp_path, capsys):
    masked, both, outlined = tmp_path / "masked.glb", tmp_path / "both.glb", tmp_path / "outlined.glb"
    assert run(MASKS + OFFSET_AND_WIDTH, head, masked) == 0
    assert run(LILTOON, head, outlined) == 0
    capsys.readouterr()
    assert main(["bake-outline-normals", str(masked), "-o", str(both), "--preset", "liltoon", "--json"]) == 0
    captured = capsys.readouterr()
    report = json.loads(captured.out)
    notes = [n for row in report["primitives"] for n in row["notes"]]
    assert any("bake-masks' offset mask" in n and "kept in the file" in n for n in notes), notes
    # the lost offset is a warning on stderr, naming it and the two ways to keep it
    warned = [line for line in captured.err.splitlines() if line.startswith("toonprep: warning: ")]
    assert len(warned) == 1 and "offset mask" in warned[0], captured.err
    assert "--offset-channel color:1.r" in warned[0] and "--outline-width only" in warned[0], warned
    width = codes(masked)[:, 3]
    assert width.min() < 128 < width.max()  # a real width mask, not a constant
    assert np.array_equal(codes(both)[:, 3], width)  # bake-masks' width kept in alpha
    assert np.array_equal(codes(both)[:, :3], codes(outlined)[:, :3])  # rgb: the same outline normals as alone
    prim = load(both).primitives()[0]
    assert prim.json["extras"]["toonprep"]["outline_normals"]["channels"][-1] == "COLOR_0"
    # the previewer: the outline reads its width from the shared alpha, once; no offset from the normal's x
    item = draw_items(load(both)).items[0]
    assert item.masks is None and item.colors is None and item.outline is not None
    assert np.allclose(item.outline[:, 3], width / 255.0, atol=1e-6)
    # removing the outline bake gives back the masked file bit for bit
    doc = load(both)
    bake_outline_normals.remove(doc)
    doc.save(tmp_path / "unoutlined.glb")
    assert (tmp_path / "unoutlined.glb").read_bytes() == masked.read_bytes()
    # a re-bake of the outline normals is byte-identical and keeps the width
    assert run(LILTOON, both, tmp_path / "again.glb") == 0
    assert (tmp_path / "again.glb").read_bytes() == both.read_bytes()
    reports = validator.validate_many([head, both])
    assert validator.new_issues(reports[head], reports[both]) == []


def test_liltoon_then_masks_shares_only_the_alpha(head, tmp_path, capsys):
    outlined, both = tmp_path / "outlined.glb", tmp_path / "both.glb"
    assert run(LILTOON, head, outlined) == 0
    capsys.readouterr()
    # the offset would go into the outline normal's red: refused, one line, no output
    assert run(MASKS + OFFSET_AND_WIDTH, outlined, both) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("toonprep: error: ") and "outline normal" in err[0], err
    assert "--overwrite" in err[0] and not both.exists()
    # the width alone shares the set: rgb stays the outline normal, alpha becomes the width mask
    assert run(MASKS + ["--outline-width", "curvature"], outlined, both) == 0
    width_only = tmp_path / "width.glb"
    assert run(MASKS + ["--outline-width", "curvature"], head, width_only) == 0
    assert np.array_equal(codes(both)[:, :3], codes(outlined)[:, :3])
    assert np.array_equal(codes(both)[:, 3], codes(width_only)[:, 3])
    # either order ends with the same set: the outline normals in rgb, bake-masks' width in alpha
    other = tmp_path / "other.glb"
    assert run(LILTOON, width_only, other) == 0
    assert np.array_equal(codes(other), codes(both))
    # each bake's later re-bake keeps the other's work, byte for byte
    assert run(MASKS + ["--outline-width", "curvature"], both, tmp_path / "m2.glb") == 0
    assert (tmp_path / "m2.glb").read_bytes() == both.read_bytes()
    assert run(LILTOON, both, tmp_path / "o2.glb") == 0
    assert np.array_equal(codes(tmp_path / "o2.glb"), codes(both))
    # removing the masks gives back the outlined file bit for bit
    doc = load(both)
    bake_masks.remove(doc)
    doc.save(tmp_path / "unmasked.glb")
    assert (tmp_path / "unmasked.glb").read_bytes() == outlined.read_bytes()
    # removing the outline bake leaves the masks' width, in a white set (as bake-masks alone would have made it)
    doc = load(both)
    bake_outline_normals.remove(doc)
    doc.save(tmp_path / "unoutlined.glb")
    assert np.array_equal(codes(tmp_path / "unoutlined.glb"), codes(width_only))
    assert np.array_equal(draw_items(load(tmp_path / "unoutlined.glb")).items[0].masks[:, 1],
                          draw_items(load(width_only)).items[0].masks[:, 1])
    item = draw_items(load(both)).items[0]
    assert item.masks is None and np.allclose(item.outline[:, 3], codes(both)[:, 3] / 255.0, atol=1e-6)
    reports = validator.validate_many([head, both])
    assert validator.new_issues(reports[head], reports[both]) == []


def coloured_ball(colors: np.ndarray):
    sphere = trimesh.creation.icosphere(subdivisions=2)
    doc = new_document("shared set")
    material = add_material(doc, "Skin", (0.9, 0.7, 0.6, 1.0))
    add_mesh(doc, "Ball", {"POSITION": sphere.vertices, "NORMAL": sphere.vertex_normals, "COLOR_0": colors},
             sphere.faces.astype(np.uint32), material=material)
    return doc


def test_real_colours_beside_the_masks_still_need_overwrite(tmp_path, capsys):
    rng = np.random.default_rng(3)
    colors = np.column_stack([rng.uniform(0.1, 0.9, (162, 3)), np.ones(162)])
    source, masked, out = tmp_path / "in.glb", tmp_path / "masked.glb", tmp_path / "out.glb"
    coloured_ball(colors).save(source)
    # the width goes into the (white) alpha of real colours: free for bake-masks
    assert run(MASKS + ["--outline-width", "curvature"], source, masked) == 0
    capsys.readouterr()
    # but the outline normal would replace the colours in rgb, which no toonprep step wrote
    assert run(LILTOON, masked, out) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "vertex colours" in err[0] and "--overwrite" in err[0] and not out.exists()
    # on white colours the same file is free
    coloured_ball(np.ones((162, 4))).save(source)
    assert run(MASKS + ["--outline-width", "curvature"], source, masked) == 0
    assert run(LILTOON, masked, out) == 0
    assert np.array_equal(codes(out)[:, 3], codes(masked)[:, 3])


def test_an_explicit_width_replaces_the_masks_width_and_says_so(tmp_path, capsys):
    source, masked, out = tmp_path / "in.glb", tmp_path / "masked.glb", tmp_path / "out.glb"
    coloured_ball(np.ones((162, 4))).save(source)
    assert run(MASKS + ["--outline-width", "curvature"], source, masked) == 0
    capsys.readouterr()
    assert main(["bake-outline-normals", str(masked), "-o", str(out), "--preset", "liltoon", "--width", "0.5",
                 "--json"]) == 0
    notes = [n for row in json.loads(capsys.readouterr().out)["primitives"] for n in row["notes"]]
    assert any("bake-masks' width mask" in n for n in notes), notes
    assert np.all(codes(out)[:, 3] == 128)


@pytest.mark.parametrize("first", ["masks", "outline"])
def test_removing_both_in_either_order_gives_back_the_input(head, tmp_path, first):
    """Each remove takes back only its own work: removing bake-masks under a later outline bake hands the outline
    bake the set as it was before the masks, so removing the outline bake then gives back the input bit for bit."""
    one, both = tmp_path / "one.glb", tmp_path / "both.glb"
    masks = MASKS + (OFFSET_AND_WIDTH if first == "masks" else ["--outline-width", "curvature"])
    steps = [masks, LILTOON] if first == "masks" else [LILTOON, masks]
    assert run(steps[0], head, one) == 0 and run(steps[1], one, both) == 0
    for order in ((bake_masks, bake_outline_normals), (bake_outline_normals, bake_masks)):
        doc = load(both)
        report = order[0].remove(doc)
        assert report.get("kept_painted", 0) == 0  # the other bake's channel is not taken for paint
        order[1].remove(doc)
        doc.save(tmp_path / "removed.glb")
        assert (tmp_path / "removed.glb").read_bytes() == head.read_bytes(), order


# ------------------------------------------------------------------ re-baking the masks under the outline bake
SEQUENCE_MODELS = ["LeePerrySmith.glb", "Fox.glb"]
CURVATURE = ["bake-masks", "--outline-width", "curvature", "--rays", "8", "-q"]
THICKNESS = ["bake-masks", "--outline-width", "thickness", "--rays", "8", "-q"]


def alpha_codes(path, channel: str = "COLOR_0") -> np.ndarray:
    """The alpha of ``channel`` of every primitive, as unorm8 codes, one array."""
    prims = load(path).primitives()
    return np.concatenate([np.rint(p.attribute(channel).reshape(p.vertex_count, -1)[:, 3].astype(np.float64) * 255)
                           for p in prims]).astype(int)


@pytest.fixture(params=SEQUENCE_MODELS)
def model(request):
    path = MODELS / request.param
    if not path.exists():
        pytest.skip(f"{path} not found")
    return path


@pytest.mark.parametrize("then", ["retarget", "remove-masks-first", "remove-outline-first"])
def test_a_masks_rebake_under_the_outline_bake_is_the_one_that_stays(model, tmp_path, capsys, then):
    """masks (curvature) -> liltoon -> masks (thickness) -> threejs / removals: the outline bake keeps the set from
    before it to put back, and the re-bake updates that set, so retargeting or removing the outline bake brings
    back the thickness mask (the latest), never the curvature one; removing both in either order gives back the
    input bit for bit. Then a re-bake with the same options keeps every painted-vertex count at 0."""
    a1, a2, a3, a4, alone = (tmp_path / f"{n}.glb" for n in ("a1", "a2", "a3", "a4", "alone"))
    assert run(CURVATURE, model, a1) == 0 and run(LILTOON, a1, a2) == 0 and run(THICKNESS, a2, a3) == 0
    assert run(THICKNESS, model, alone) == 0
    latest, first = alpha_codes(alone), alpha_codes(a1)
    assert not np.array_equal(latest, first)  # the two masks differ: the test can tell them apart
    assert np.array_equal(alpha_codes(a3), latest)  # the live set's alpha: the re-bake's width
    doc = load(a3)
    records = [(p, p.json["extras"]["toonprep"]["outline_normals.original.COLOR_0"]) for p in doc.primitives()]
    assert all(entry["attribute"] == "_TOONPREP_OUTLINE_ORIGINAL_COLOR_0" for _, entry in records)  # kept by name
    kept = [p.attributes[entry["attribute"]] for p, entry in records]
    assert np.array_equal(np.concatenate([np.rint(doc.read_accessor(k)[:, 3] * 255) for k in kept]), latest)
    outputs = [a1, a2, a3]
    if then == "retarget":
        assert run(["bake-outline-normals", "--preset", "threejs", "-q"], a3, a4) == 0
        assert np.array_equal(alpha_codes(a4), latest)  # the thickness mask came back, not the curvature one
        prim = load(a4).primitives()[0]
        record = prim.json["extras"]["toonprep"]["masks"]
        assert record["accessor"] == prim.attributes["COLOR_0"]  # the record names the set in use
        capsys.readouterr()
        assert main(["bake-masks", str(a4), "-o", str(tmp_path / "a5.glb"), "--outline-width", "thickness",
                     "--rays", "8", "--json"]) == 0
        assert json.loads(capsys.readouterr().out)["totals"]["kept_painted"] == 0  # nothing taken for paint
        assert np.array_equal(alpha_codes(tmp_path / "a5.glb"), latest)
        outputs += [a4, tmp_path / "a5.glb"]
        source = a4
    else:
        source = a3
    steps = (bake_masks, bake_outline_normals) if then != "remove-outline-first" else \
        (bake_outline_normals, bake_masks)
    orders = [steps] if then != "retarget" else [(bake_masks, bake_outline_normals),
                                                 (bake_outline_normals, bake_masks)]
    for order in orders:
        doc = load(source)
        order[0].remove(doc)
        if order[0] is bake_outline_normals and then != "retarget":
            doc.save(tmp_path / "half.glb")
            assert np.array_equal(alpha_codes(tmp_path / "half.glb"), latest)  # the latest mask, on its own
            outputs.append(tmp_path / "half.glb")
        order[1].remove(doc)
        doc.save(tmp_path / "removed.glb")
        assert (tmp_path / "removed.glb").read_bytes() == model.read_bytes(), [o.__name__ for o in order]
    reports = validator.validate_many([model, *outputs])
    for path in outputs:
        assert validator.new_issues(reports[model], reports[path]) == [], path.name


def rebake_sessions() -> dict[str, list[dict]]:
    """The reviewer's sequences as data-loss-hunt actions: masks, the liltoon outline, a masks re-bake with another
    width, then the outline moved (threejs) or removed, and the masks removed, in both orders."""
    curvature = {"outline_width": "curvature", "rays": 8}
    thickness = {"outline_width": "thickness", "rays": 8}
    start = [{"step": "bake-masks", "options": curvature},
             {"step": "bake-outline-normals", "options": {"preset": "liltoon"}},
             {"step": "bake-masks", "options": thickness}]
    return {
        "retarget": start + [{"step": "bake-outline-normals", "options": {"preset": "threejs"}},
                             {"step": "bake-masks", "options": thickness},
                             {"step": "remove-bake"}, {"step": "remove-masks"}],
        "outline-first": start + [{"step": "remove-bake"}, {"step": "remove-masks"}],
        "masks-first": start + [{"step": "remove-masks"}, {"step": "remove-bake"}],
    }


@pytest.mark.parametrize("sequence", sorted(rebake_sessions()))
def test_the_data_loss_hunt_checks_a_masks_rebake_under_the_outline(model, tmp_path, sequence):
    """The hunt's model (tests/hunt_sequence.py) expects the set the outline bake puts back to hold the latest
    masks, and every removal to give back the input: these sequences run clean (on the code before the fix the
    hunt reports the curvature mask coming back and the set bake-masks added staying)."""
    from hunt_sequence import run_actions

    session = run_actions(model, tmp_path / "hunt", rebake_sessions()[sequence], replay=False)
    assert session.outcomes == ["ok"] * len(session.outcomes), session.outcomes
    assert session.problems == [], "\n".join(session.problems)
    final = load(session.snapshots[-1])
    assert final.primitives()[0].attributes.keys() == load(model).primitives()[0].attributes.keys()
