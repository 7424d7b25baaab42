"""Named regression tests for what the data-loss hunt (tests/test_data_loss_hunt.py) found, and for the issue-10
review items it guards.

Each test replays a short, fixed action sequence through :func:`hunt_sequence.run_actions` (the hunt's own session,
so the same independent oracle, validator and replay checks) and asserts that no invariant broke. A test marked
``xfail(strict=True)`` is a failure being fixed: when the fix lands it passes, the strict marker turns that into a
failure, and the marker comes off (and the matching entry of ``test_data_loss_hunt.KNOWN_OPEN``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import MODELS
from hunt_sequence import edit_instance_field, run_actions
from meshes import split_cube

from toonprep.gltf.build import add_material, add_mesh, new_document

BAKE = {"step": "bake-outline-normals", "options": {}}
RADIAL = {"step": "edit-normals", "options": {"operation": "radial"}}
ALIGN = {"step": "edit-normals", "options": {"operation": "align", "axis": [0.0, 1.0, 0.0], "factor": 0.5}}
REMOVE_BAKE = {"step": "remove-bake"}


def model(name: str) -> Path:
    path = MODELS / name
    if not path.is_file():
        pytest.skip(f"real model {name} not found in {MODELS}")
    return path


def cube_without_normals(folder: Path) -> Path:
    """A smooth-cornered cube (8 shared corners, so radial edits show) with no NORMAL, saved as a .glb."""
    positions, _, triangles = split_cube()
    corners, inverse = np.unique(positions, axis=0, return_inverse=True)
    doc = new_document("hunt regression")
    add_mesh(doc, "Cube", {"POSITION": corners.astype(np.float32)}, inverse.reshape(-1)[triangles],
             material=add_material(doc, "Grey"))
    path = folder / "cube_no_normal.glb"
    doc.save(path)
    return path


def check(source: Path, tmp_path: Path, actions: list[dict]) -> None:
    session = run_actions(source, tmp_path / "session", actions)
    assert not session.problems, "\n".join([f"outcomes: {session.outcomes}", *session.problems])


# ------------------------------------------------------------------------------------------- found by the hunt
def test_bake_rerun_keeps_a_normal_edit_on_a_primitive_that_had_no_normal(tmp_path):
    """bake (generates NORMAL) -> edit-normals align -> bake again: the second bake must not throw the edit away.
    Found on Fox.glb and box_sparse.glb (no NORMAL): bake_outline_normals._prepare recomputed NORMAL whenever the
    record listed it, whoever wrote it since (fixed in 157e90c)."""
    check(cube_without_normals(tmp_path), tmp_path, [BAKE, ALIGN, BAKE])


def test_bake_rerun_keeps_painted_normals_on_fox(tmp_path):
    """The same on a real skinned asset without NORMAL, with a replayed paint stroke as the edit."""
    paint = {"step": "paint", "strokes": [{"brush": "toward", "at": [0.5], "radius": 20.0, "strength": 1.0,
                                           "direction": [0.0, 1.0, 0.0]}]}
    check(model("Fox.glb"), tmp_path, [BAKE, paint, BAKE])


def test_removing_the_bake_keeps_a_normal_edit_made_after_it(tmp_path):
    """bake (generates NORMAL) -> edit-normals -> bake_outline_normals.remove: the edited NORMAL is the user's
    work now; removing the bake must not delete it (found on SimpleSkin.gltf, fixed in 157e90c)."""
    check(cube_without_normals(tmp_path), tmp_path, [BAKE, ALIGN, REMOVE_BAKE])


@pytest.mark.parametrize("away", [BAKE, REMOVE_BAKE], ids=["redirected", "removed"])
def test_bake_moved_away_keeps_colour_sets_contiguous(tmp_path, away):
    """bake to color:0 (COLOR_0 created) -> paint a mask into color_1.g (COLOR_1 created after it) -> bake to the
    attribute target, or remove the bake: COLOR_0 goes and COLOR_1 is left alone, which the validator rejects
    (MESH_PRIMITIVE_INDEXED_SEMANTIC_CONTINUITY). Found on box_sparse.glb, fixed in 157e90c."""
    paint = {"step": "paint", "strokes": [{"brush": "mask", "at": [0.5], "radius": 20.0, "strength": 1.0,
                                           "channel": "color_1.g", "value": 0.25}]}
    check(model("Box.glb"), tmp_path, [{"step": "bake-outline-normals", "options": {"target": "color:0"}}, paint, away])


def test_rerun_of_a_no_op_keep_sharp_edit_after_paint_keeps_the_paint(tmp_path):
    """edit-normals radial --keep-sharp on Box.glb (every vertex is on a hard edge: nothing changes, no layer is
    written) -> a toward stroke joins one corner's three normals -> the same edit again: it moved that corner
    (a rerun must start where the first run started, below the paint). Found by the hunt, fixed in 5c3b05c."""
    edit = {"step": "edit-normals", "options": {"operation": "radial", "keep_sharp": True}}
    paint = {"step": "paint", "strokes": [{"brush": "toward", "at": [0.13], "radius": 4.0, "strength": 1.0,
                                           "direction": [0.0, 1.0, 0.0]}]}
    check(model("Box.glb"), tmp_path, [edit, paint, edit])


@pytest.mark.parametrize("named", [True, False], ids=["named", "unnamed"])
def test_no_op_edit_rerun_keeps_the_normal_a_tangent_space_bake_uses(tmp_path, named):
    """On a primitive without NORMAL: edit-normals align (factor 0.5) -> bake to color:0 in tangent space (TANGENT
    generated from that NORMAL) -> the same edit with factor 0 (changes nothing): NORMAL is removed but TANGENT
    stays, which the validator rejects (MESH_PRIMITIVE_TANGENT_WITHOUT_NORMAL), and the tangent-space outline
    normals lose the frame they were encoded in. Found on Fox.glb (edit smooth --as b, then flatten --keep-sharp
    --as b through the command line). Fixed: normal_layers.write_layer keeps the computed start as NORMAL where
    TANGENT or NORMAL morph deltas stand on it."""
    name = {"id": "b"} if named else {}
    edit = {"operation": "align", "axis": [0.0, 1.0, 0.0], **name}
    check(cube_without_normals(tmp_path), tmp_path, [
        {"step": "edit-normals", "options": {**edit, "factor": 0.5}},
        {"step": "bake-outline-normals", "options": {"target": "color:0", "space": "tangent"}},
        {"step": "edit-normals", "options": {**edit, "factor": 0.0}},
    ])


# ------------------------------------------------------------------------------------------- issue 10 review items
def test_item1_edit_rerun_after_paint_keeps_the_paint(tmp_path):
    """Item 1: edit-normals, a paint stroke, the same edit again: NORMAL as it was after the paint."""
    paint = {"step": "paint", "strokes": [{"brush": "toward", "at": [0.13], "radius": 4.0, "strength": 1.0,
                                           "direction": [0.6, 0.0, 0.8]}]}
    check(model("Duck.glb"), tmp_path, [RADIAL, paint, RADIAL])


def test_item2_liltoon_keeps_a_painted_alpha(tmp_path):
    """Item 2: a width painted into COLOR_0.a survives --preset liltoon."""
    paint = {"step": "paint", "strokes": [{"brush": "mask", "at": [0.5], "radius": 20.0, "strength": 1.0,
                                           "channel": "color.a", "value": 0.25}]}
    check(model("Box.glb"), tmp_path, [paint, {"step": "bake-outline-normals", "options": {"preset": "liltoon"}}])


def test_item3_two_gltf_outputs_in_one_folder_keep_their_own_files(tmp_path):
    """Item 3: a.gltf then b.gltf (after another edit) in one folder: a.gltf still reads what it was saved with."""
    check(model("BoxTextured.glb"), tmp_path, [
        BAKE, {"step": "save", "name": "a.gltf", "reload": False},
        {"step": "build-adjacency", "options": {}}, {"step": "save", "name": "b.gltf", "reload": False},
    ])


def test_item4_overwrite_comes_back_when_the_bake_is_redirected_or_removed(tmp_path):
    """Item 4: liltoon over real vertex colours with overwrite, then a bake elsewhere, then remove: COLOR_0 is the
    input's again (checked against the input by the oracle after each step)."""
    liltoon = {"step": "bake-outline-normals", "options": {"preset": "liltoon", "overwrite": True}}
    check(model("BoxVertexColors.glb"), tmp_path, [liltoon, BAKE, liltoon, REMOVE_BAKE])


@pytest.mark.skipif(edit_instance_field() is None, reason="edit-normals has no named instances yet")
def test_item5_named_edits_stack_and_rerun_alone(tmp_path):
    """Item 5: edit 'a', edit 'b', 'a' again with its options: NORMAL unchanged (b stays on top)."""
    name = edit_instance_field()
    first = {"step": "edit-normals", "options": {"operation": "radial", name: "a"}}
    second = {"step": "edit-normals", "options": {"operation": "align", "axis": [0.0, 1.0, 0.0], "factor": 0.5,
                                                  name: "b"}}
    check(model("LeePerrySmith.glb"), tmp_path, [first, second, first])


def test_item7_a_set_past_the_next_free_one_is_refused_and_changes_nothing(tmp_path):
    """Item 7: --target uv:99 is refused (a refusal the hunt accepts) and the document is unchanged."""
    session = run_actions(model("Duck.glb"), tmp_path / "s", [
        {"step": "bake-outline-normals", "options": {"target": "uv:99"}}])
    assert session.outcomes[0].startswith("refused:") and not session.problems, session.problems


def test_item9_glb_from_gltf_embeds_everything(tmp_path):
    """Item 9: a .glb saved from a .gltf with an external image needs no file beside it."""
    check(model("MorphPrimitivesTest/MorphPrimitivesTest.gltf"), tmp_path, [
        BAKE, {"step": "save", "name": "a.glb", "reload": True}, {"step": "save", "name": "b.gltf", "reload": True}])


def test_item10_generated_normal_gets_morph_deltas(tmp_path):
    """Item 10: a morphing primitive without NORMAL (box_sparse.glb: one target moving its corners) gets NORMAL
    morph deltas with the generated NORMAL, and nothing else changes."""
    session = run_actions(model("box_sparse.glb"), tmp_path / "s", [BAKE])
    assert not session.problems, session.problems
    import hunt_oracle

    baked = hunt_oracle.read_asset(session.snapshots[-1])
    prim = baked.json["meshes"][0]["primitives"][0]
    assert "NORMAL" in prim["attributes"] and all("NORMAL" in target for target in prim["targets"])


def test_item4_tangent_presets_on_assets_without_uvs(tmp_path):
    """Issue 10 part 4: the tangent-space presets run on an asset with neither UVs nor TANGENT."""
    check(model("RiggedFigure.glb"), tmp_path, [
        {"step": "bake-outline-normals", "options": {"preset": "liltoon"}},
        {"step": "bake-outline-normals", "options": {"preset": "unity-uv"}}])
