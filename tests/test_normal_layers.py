"""Normal edits as layers (toonprep.steps.normal_layers): paint survives a rerun of the edit under it, named
edit-normals instances stack and rerun one at a time, an unnamed rerun says what it replaced, pipelines use ids.

Oracles: NORMAL bytes of the files written by the real commands (paint replays a stroke file through the CLI), a
fresh run of the same edit on the original file, scipy's Rotation for the carried-over paint, and the Khronos
glTF-Validator on every output.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import validator
from conftest import MODELS
from scipy.spatial.transform import Rotation

from toonprep.gltf import load
from toonprep.gltf.build import add_mesh, new_document
from toonprep.paint import Brush, PaintSession, Stroke, save_strokes
from toonprep.steps import edit_normals, transfer_normals
from toonprep.steps.normal_layers import layers, reapply
from toonprep_cli.main import main


def model(name):
    path = MODELS / name
    if not path.is_file():
        pytest.skip(f"real model {name} not found")
    return path


def normals(path, mesh=0):
    return _normals(load(path), mesh)


def _normals(doc, mesh=0):
    prim = doc.json["meshes"][mesh]["primitives"][0]
    return np.ascontiguousarray(doc.read_accessor(prim["attributes"]["NORMAL"]), dtype=np.float32)


def run(*argv):
    assert main([str(a) for a in argv] + ["-q"]) == 0, argv


def turned_like(old_start, old_result, new_start):
    """Independent oracle for a carried-over edit: scipy's rotation from rotvec (axis old x result, their angle)."""
    a = old_start / np.linalg.norm(old_start, axis=1, keepdims=True)
    b = old_result / np.linalg.norm(old_result, axis=1, keepdims=True)
    axis = np.cross(a, b)
    angle = np.arctan2(np.linalg.norm(axis, axis=1), np.einsum("ij,ij->i", a, b))
    rotvec = axis / np.linalg.norm(axis, axis=1, keepdims=True) * angle[:, None]
    return Rotation.from_rotvec(rotvec).apply(new_start / np.linalg.norm(new_start, axis=1, keepdims=True))


def stroke_file(path, source, strokes):
    """A stroke file as the paint window records it, with points picked from the session's world positions."""
    session = PaintSession(load(source))
    save_strokes(path, strokes(session))
    return path


def check_valid(*pairs):
    reports = validator.validate_many([p for pair in pairs for p in pair])
    for before, after in pairs:
        assert validator.new_issues(reports[before], reports[after], unused=True) == [], after.name


# ----------------------------------------------------------------------------------------------------- the kernel
def test_reapply_keeps_bytes_where_it_must_and_turns_the_rest():
    rng = np.random.default_rng(5)
    n = 400
    old_start = rng.normal(size=(n, 3)).astype(np.float32)
    old_result = old_start.copy()
    edited = np.arange(n) % 2 == 0
    old_result[edited] = rng.normal(size=(edited.sum(), 3))
    new_start = old_start.copy()
    moved = np.arange(n) % 3 == 0
    new_start[moved] = rng.normal(size=(moved.sum(), 3))
    out = reapply(old_start, old_result, new_start)
    assert out[~edited].tobytes() == new_start[~edited].tobytes()  # the layer did not touch these
    assert out[edited & ~moved].tobytes() == old_result[edited & ~moved].tobytes()  # same start: same result
    both = edited & moved
    np.testing.assert_allclose(out[both], turned_like(old_start[both], old_result[both], new_start[both]), atol=2e-6)
    # Opposite normals: a half turn, so the old start itself goes to its opposite, a perpendicular one stays.
    a = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]], np.float32)
    turned = reapply(a, -a, np.array([[0.0, 0.0, 2.0], [0.0, 1.0, 0.0]], np.float32))
    np.testing.assert_allclose(turned[0], [0, 0, -1], atol=1e-7)
    assert abs(turned[1, 2]) < 1e-7 and abs(np.linalg.norm(turned[1]) - 1) < 1e-6
    # Only the length changed: no turn (the new start, unit). A zero row: the layer's result.
    same = reapply(a[:1] * 2, a[:1] * 3, np.array([[3.0, 4.0, 0.0]], np.float32))
    np.testing.assert_allclose(same, [[0.6, 0.8, 0.0]], atol=1e-7)
    zero = np.zeros((1, 3), np.float32)
    assert reapply(zero, a[:1], np.ones((1, 3), np.float32)).tobytes() == a[:1].tobytes()


# ---------------------------------------------------------------------------------------- paint over an edit
def test_transfer_rerun_after_paint_keeps_the_paint_on_lee_perry_smith(tmp_path):
    source = model("LeePerrySmith.glb")
    doc = load(source)
    prim = doc.primitives()[0]
    head = (prim.positions[:, 1] > 0.6).astype(np.float32)  # the head mask (y up, the head is above y = 0.6)
    prim.set_attribute("_MASK", head)
    start = tmp_path / "start.glb"
    doc.save(start)
    transfer = ["--proxy", "ellipsoid", "--mask", "_MASK", "--mask-threshold", "0.5"]
    first, painted, rerun, fresh = (tmp_path / f"{n}.glb" for n in ("first", "painted", "rerun", "fresh"))
    run("transfer-normals", start, "-o", first, *transfer)

    def strokes(session):
        p = session.positions
        face = tuple(p[np.argmax(p[:, 2] + p[:, 1])])  # on the head, inside the mask
        chest = tuple(p[np.argmin(np.abs(p[:, 1] + 2.0) + np.abs(p[:, 0]) - p[:, 2])])  # far below it
        radius = 0.15 * session.bound_radius
        return [Stroke(Brush("toward", radius, 0.8, (0.0, 1.0, 0.0)), (face, chest)),
                Stroke(Brush("smooth", radius, 0.7), (chest,))]

    record = stroke_file(tmp_path / "strokes.json", first, strokes)
    run("paint", first, "-o", painted, "--strokes", record)
    run("transfer-normals", painted, "-o", rerun, *transfer, "--factor", "0.5")
    run("transfer-normals", start, "-o", fresh, *transfer, "--factor", "0.5")

    original, a, b, c, f = (normals(p) for p in (start, first, painted, rerun, fresh))
    inside = head > 0.0
    paint = (b != a).any(axis=1)
    assert paint[inside].sum() > 50 and paint[~inside].sum() > 50  # the strokes reach both sides of the mask
    # Outside the mask: painted vertices keep their painted bytes, the rest their original bytes.
    assert c[paint & ~inside].tobytes() == b[paint & ~inside].tobytes()
    assert c[~paint & ~inside].tobytes() == original[~paint & ~inside].tobytes()
    # Inside, unpainted: exactly the weaker transfer; painted: the paint's turn carried onto it.
    assert c[~paint & inside].tobytes() == f[~paint & inside].tobytes()
    carried = paint & inside & (f != a).any(axis=1)
    np.testing.assert_allclose(c[carried], turned_like(a[carried], b[carried], f[carried]), atol=2e-6)
    stack = load(rerun).primitives()[0]
    assert [layer.key for layer in layers(stack)] == ["transfer-normals", "paint"]
    assert [s["name"] for s in load(rerun).recorded_steps()] == ["paint", "transfer-normals"]
    check_valid((source, first), (source, painted), (source, rerun))


def test_edit_rerun_on_a_skinned_model_keeps_paint_outside_its_mask(tmp_path):
    source = model("CesiumMan.glb")
    edit = ["radial", "--mask", "joint:Skeleton_neck_joint_1,Skeleton_neck_joint_2", "--mask-threshold", "0.5"]
    first, painted, rerun = (tmp_path / f"{n}.glb" for n in ("first", "painted", "rerun"))
    run("edit-normals", source, "-o", first, *edit)

    def strokes(session):
        p = session.positions
        low = tuple(p[np.argmin(p[:, 1])])  # a foot: far from the neck joints (CesiumMan stands along +y)
        return [Stroke(Brush("toward", 0.3 * session.bound_radius, 1.0, (1.0, 0.0, 0.0)), (low,))]

    run("paint", first, "-o", painted, "--strokes", stroke_file(tmp_path / "s.json", first, strokes))
    run("edit-normals", painted, "-o", rerun, *edit, "--center", "0,0,1.4")
    a, b, c = normals(first), normals(painted), normals(rerun)
    paint = (b != a).any(axis=1)
    edited = (c != b).any(axis=1)
    assert paint.sum() > 20 and edited.sum() > 20 and not (paint & edited).any()
    assert c[paint].tobytes() == b[paint].tobytes()
    before, after = load(source), load(rerun)
    for key in ("nodes", "skins", "animations", "materials", "images"):
        assert before.json.get(key) == after.json.get(key), key
    old, new = before.primitives()[0], after.primitives()[0]
    for name in old.attributes:
        if name != "NORMAL":
            assert old.attribute(name).tobytes() == new.attribute(name).tobytes(), name
    check_valid((source, rerun))


def test_paint_first_then_an_edit_and_its_rerun_keep_the_paint_under_it(tmp_path):
    source = model("Duck.glb")
    painted, edited, rerun = (tmp_path / f"{n}.glb" for n in ("painted", "edited", "rerun"))

    def strokes(session):
        p = session.positions
        tail = tuple(p[np.argmin(p[:, 0])])
        return [Stroke(Brush("toward", 0.2 * session.bound_radius, 0.9, (0.0, 0.0, 1.0)), (tail,))]

    run("paint", source, "-o", painted, "--strokes", stroke_file(tmp_path / "s.json", source, strokes))
    x = load(source).primitives()[0].positions[:, 0]
    doc = load(painted)
    doc.primitives()[0].set_attribute("_RIGHT", (x > 40.0).astype(np.float32))  # the other end of the duck
    doc.save(painted)
    run("edit-normals", painted, "-o", edited, "smooth", "5", "--mask", "_RIGHT")
    run("edit-normals", edited, "-o", rerun, "smooth", "2", "--mask", "_RIGHT")
    original, b, c = normals(source), normals(painted), normals(rerun)
    paint = (b != original).any(axis=1)
    assert paint.sum() > 20 and c[paint].tobytes() == b[paint].tobytes()
    assert [layer.key for layer in layers(load(rerun).primitives()[0])] == ["paint", "edit-normals"]
    check_valid((source, rerun))


def test_a_second_paint_session_extends_the_top_paint_layer_and_after_an_edit_starts_a_new_one(tmp_path):
    doc = new_document("test")
    positions, faces = _ball()
    add_mesh(doc, "Ball", {"POSITION": positions, "NORMAL": positions}, faces)
    session = PaintSession(doc)
    session.apply(Stroke(Brush("toward", 0.5, 1.0, (0.0, 1.0, 0.0)), ((0.0, 1.0, 0.0),)))
    session.write()
    session = PaintSession(doc)
    session.apply(Stroke(Brush("toward", 0.5, 1.0, (1.0, 0.0, 0.0)), ((1.0, 0.0, 0.0),)))
    session.write()
    prim = doc.primitives()[0]
    assert [(layer.key, layer.start) for layer in layers(prim)] == [("paint", 1)]  # starts from the original NORMAL
    edit_normals.apply(doc, edit_normals.Options(operation="align", axis=(0, 0, 1), factor=0.3))
    session = PaintSession(doc)
    session.apply(Stroke(Brush("toward", 0.5, 1.0, (0.0, -1.0, 0.0)), ((0.0, -1.0, 0.0),)))
    session.write()
    assert [layer.key for layer in layers(prim)] == ["paint", "edit-normals", "paint:2"]


def _ball():
    import trimesh

    mesh = trimesh.creation.icosphere(2)
    return np.asarray(mesh.vertices, np.float32), np.asarray(mesh.faces)


# ------------------------------------------------------------------------------------------- named instances
def test_named_edits_stack_and_rerun_one_at_a_time(tmp_path, capsys):
    source = model("LeePerrySmith.glb")
    up, side, again, fresh_up = (tmp_path / f"{n}.glb" for n in ("up", "side", "again", "fresh"))
    run("edit-normals", source, "-o", up, "align", "0,1,0", "--factor", "0.4", "--as", "up")
    run("edit-normals", up, "-o", side, "flatten", "1,0,0", "--factor", "0.5", "--as", "side")
    run("edit-normals", side, "-o", again, "align", "0,1,0", "--factor", "0.2", "--as", "up")
    run("edit-normals", source, "-o", fresh_up, "align", "0,1,0", "--factor", "0.2", "--as", "up")
    doc = load(again)
    entries = [(s["name"], s.get("id"), s["options"]["factor"]) for s in doc.recorded_steps()]
    assert entries == [("edit-normals", "side", 0.5), ("edit-normals", "up", 0.2)]
    assert [layer.key for layer in layers(doc.primitives()[0])] == ["edit-normals:up", "edit-normals:side"]
    # The rerun replaced only "up": rerunning "side" on top of the new "up" is the pipeline run fresh.
    final, fresh = tmp_path / "final.glb", tmp_path / "fresh_final.glb"
    run("edit-normals", again, "-o", final, "flatten", "1,0,0", "--factor", "0.5", "--as", "side")
    run("edit-normals", fresh_up, "-o", fresh, "flatten", "1,0,0", "--factor", "0.5", "--as", "side")
    assert normals(final).tobytes() == normals(fresh).tobytes()
    # Unnamed: a second edit with other options replaces the first and says what it replaced.
    one, two = tmp_path / "one.glb", tmp_path / "two.glb"
    run("edit-normals", source, "-o", one, "radial")
    capsys.readouterr()
    assert main(["edit-normals", str(one), "-o", str(two), "smooth", "3"]) == 0
    err = capsys.readouterr().err
    assert "replaced the earlier unnamed edit-normals" in err and 'operation "radial"' in err and "--as" in err
    assert main(["edit-normals", str(two), "--in-place", "smooth", "3"]) == 0  # the same edit again: no warning
    assert "replaced" not in capsys.readouterr().err
    assert main(["edit-normals", str(one), "-o", str(two), "smooth", "--as", "a b"]) == 2
    check_valid((source, again), (source, final))


def test_pipeline_ids_stack_like_the_command_line(tmp_path):
    source = model("Duck.glb")
    pipeline = tmp_path / "p.toml"
    pipeline.write_text('[[step]]\nname = "edit-normals"\nid = "up"\noperation = "align"\naxis = [0, 1, 0]\n'
                        'factor = 0.4\n\n[[step]]\nname = "transfer-normals"\nproxy = "sphere"\nfactor = 0.5\n\n'
                        '[[step]]\nname = "edit-normals"\nid = "side"\noperation = "flatten"\naxis = [1, 0, 0]\n')
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "duck.glb").write_bytes(source.read_bytes())
    run("run", pipeline, tmp_path / "in", "-o", tmp_path / "out")
    by_hand = [tmp_path / f"{n}.glb" for n in range(3)]
    run("edit-normals", source, "-o", by_hand[0], "align", "0,1,0", "--factor", "0.4", "--as", "up")
    run("transfer-normals", by_hand[0], "-o", by_hand[1], "--proxy", "sphere", "--factor", "0.5")
    run("edit-normals", by_hand[1], "-o", by_hand[2], "flatten", "1,0,0", "--as", "side")
    out = tmp_path / "out" / "duck.glb"
    assert normals(out).tobytes() == normals(by_hand[2]).tobytes()
    assert [(s["name"], s.get("id")) for s in load(out).recorded_steps()] == [
        ("edit-normals", "up"), ("transfer-normals", None), ("edit-normals", "side")]
    again = tmp_path / "again"
    run("run", pipeline, tmp_path / "out", "-o", again)  # the pipeline over its own output: the same NORMAL
    assert normals(again / "duck.glb").tobytes() == normals(out).tobytes()
    pipeline.write_text('[[step]]\nname = "edit-normals"\noperation = "radial"\n\n'
                        '[[step]]\nname = "edit-normals"\noperation = "smooth"\n')
    assert main(["run", str(pipeline), str(tmp_path / "in"), "-o", str(tmp_path / "bad"), "-q"]) == 2
    check_valid((source, out))


def test_removing_a_layer_reapplies_the_ones_above_and_restores_the_original_bytes(tmp_path):
    positions, faces = _ball()
    rng = np.random.default_rng(2)
    doc = new_document("test")
    for name, offset in (("Head", 0.0), ("Body", 3.0)):
        stored = rng.normal(size=positions.shape).astype(np.float32)
        add_mesh(doc, name, {"POSITION": positions + offset, "NORMAL": stored / np.linalg.norm(stored, axis=1,
                                                                                                keepdims=True)}, faces)
    path = tmp_path / "two.glb"
    doc.save(path)
    doc = load(path)
    original = [_normals(doc, 0).copy(), _normals(doc, 1).copy()]
    transfer_normals.apply(doc, transfer_normals.Options(proxy="sphere", center=(0, 0, 0), radius=1, id="t"))
    edit_normals.apply(doc, edit_normals.Options(operation="align", axis=(0, 1, 0), factor=0.3, mesh=("Body",)))
    transferred = _normals(doc, 0).copy()
    session = PaintSession(doc)
    session.apply(Stroke(Brush("toward", 0.6, 1.0, (1.0, 0.0, 0.0)), ((0.0, 1.0, 0.0),)))  # the head's top only
    session.write()
    painted = _normals(doc, 0).copy()
    paint = (painted != transferred).any(axis=1)
    report = transfer_normals.apply(doc, transfer_normals.Options(proxy="sphere", center=(3, 3, 3), radius=1,
                                                                  mesh=("Body",), id="t"))
    assert report["primitives"][0]["restored"] is True
    head = doc.primitives()[0]
    assert [layer.key for layer in layers(head)] == ["paint"]
    assert 0 < paint.sum() < len(paint)
    assert _normals(doc, 0)[~paint].tobytes() == original[0][~paint].tobytes()  # unpainted: the original bytes
    np.testing.assert_allclose(_normals(doc, 0)[paint], turned_like(transferred[paint], painted[paint],
                                                                    original[0][paint]), atol=2e-6)
    # And with the paint gone too the head is its old self: its NORMAL accessor, no toonprep extras.
    doc2 = load(path)
    transfer_normals.apply(doc2, transfer_normals.Options(proxy="sphere", center=(0, 0, 0), radius=1))
    with pytest.warns(UserWarning, match="replaced the earlier unnamed transfer-normals"):
        transfer_normals.apply(doc2, transfer_normals.Options(proxy="sphere", center=(3, 3, 3), radius=1,
                                                              mesh=("Body",)))
    assert "extras" not in doc2.json["meshes"][0]["primitives"][0]
    assert _normals(doc2, 0).tobytes() == original[0].tobytes()


def test_entries_written_before_layers_had_places_still_stack(tmp_path):
    positions, faces = _ball()
    doc = new_document("test")
    add_mesh(doc, "Ball", {"POSITION": positions, "NORMAL": positions}, faces)
    transfer_normals.apply(doc, transfer_normals.Options(proxy="sphere", center=(0, 0, 0), radius=2, factor=0.5))
    edit_normals.apply(doc, edit_normals.Options(operation="align", axis=(0, 1, 0), factor=0.5))
    prim = doc.json["meshes"][0]["primitives"][0]
    entries = prim["extras"]["toonprep"]
    for key, entry in entries.items():  # the oldest format: {"accessor": i}, ordered by the recorded steps
        entries[key] = {"accessor": prim["attributes"].pop(entry["attribute"])}
    before = _normals(doc).copy()
    assert [layer.key for layer in layers(doc.primitives()[0])] == ["transfer-normals", "edit-normals"]
    transfer_normals.apply(doc, transfer_normals.Options(proxy="sphere", center=(0, 0, 0), radius=2, factor=0.5))
    assert _normals(doc).tobytes() == before.tobytes()
    assert entries == {"transfer-normals": {"attribute": "_TOONPREP_NORMAL_START_0", "layer": 0},
                       "edit-normals": {"attribute": "_TOONPREP_NORMAL_START_1", "layer": 1}}  # migrated
    assert prim["attributes"]["_TOONPREP_NORMAL_START_0"] == 1  # the original NORMAL


@pytest.mark.parametrize("entry", [{"layer": 0}, {"accessor": "x"}, {"accessor": 999}, {"accessor": True}, "edit",
                                   {"attribute": 5}, {"attribute": "_OTHER"}, {"attribute": "NORMAL"}])
def test_a_malformed_layer_is_one_error_line(tmp_path, capsys, entry):
    positions, faces = _ball()
    doc = new_document("test")
    add_mesh(doc, "Ball", {"POSITION": positions, "NORMAL": positions}, faces)
    doc.json["meshes"][0]["primitives"][0]["extras"] = {"toonprep": {"edit-normals": entry}}
    path, out = tmp_path / "bad.glb", tmp_path / "out.glb"
    doc.save(path)
    capsys.readouterr()
    assert main(["edit-normals", str(path), "-o", str(out), "smooth"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("toonprep: error: "), err
    assert not out.exists()


def test_an_edit_that_changes_nothing_still_starts_its_rerun_below_later_paint(tmp_path):
    """Box.glb: every vertex is on a hard edge, so radial --keep-sharp changes nothing; a stroke then joins a
    corner's normals, and the same edit again must not move them (it starts where it started, below the paint)."""
    source = model("Box.glb")
    edited, painted, rerun = (tmp_path / f"{n}.glb" for n in ("edited", "painted", "rerun"))
    run("edit-normals", source, "-o", edited, "radial", "--keep-sharp")
    assert normals(edited).tobytes() == normals(source).tobytes()
    assert [layer.key for layer in layers(load(edited).primitives()[0])] == ["edit-normals"]

    def strokes(session):
        corner = tuple(session.positions[np.argmax(session.positions.sum(axis=1))])
        return [Stroke(Brush("toward", 0.3, 1.0, (0.0, 1.0, 0.0)), (corner,))]

    run("paint", edited, "-o", painted, "--strokes", stroke_file(tmp_path / "s.json", edited, strokes))
    run("edit-normals", painted, "-o", rerun, "radial", "--keep-sharp")
    assert (normals(painted) != normals(source)).any()
    assert normals(rerun).tobytes() == normals(painted).tobytes()
    check_valid((source, rerun))


def test_named_transfers_stack_on_the_command_line(tmp_path):
    source = model("LeePerrySmith.glb")
    doc = load(source)
    prim = doc.primitives()[0]
    head = (prim.positions[:, 1] > 0.6).astype(np.float32)
    prim.set_attribute("_MASK", head)
    start = tmp_path / "start.glb"
    doc.save(start)
    face, body, again = (tmp_path / f"{n}.glb" for n in ("face", "body", "again"))
    mask = ["--mask", "_MASK", "--mask-threshold", "0.5"]
    run("transfer-normals", start, "-o", face, "--proxy", "ellipsoid", *mask, "--as", "face")
    run("transfer-normals", face, "-o", body, "--proxy", "smoothed:20", *mask, "--mask-invert", "--as", "body")
    run("transfer-normals", body, "-o", again, "--proxy", "sphere", *mask, "--as", "face")
    b, c = normals(body), normals(again)
    inside = head > 0.0
    assert c[~inside].tobytes() == b[~inside].tobytes()  # "body" is outside the face mask: kept bit for bit
    assert (c[inside] != b[inside]).any(axis=1).mean() > 0.9  # "face" is the sphere now
    steps = [(s["name"], s.get("id"), s["options"]["proxy"]) for s in load(again).recorded_steps()]
    assert steps == [("transfer-normals", "body", "smoothed:20"), ("transfer-normals", "face", "sphere")]
    check_valid((source, again))


# ------------------------------------------------------------------------------------------- where starts live
START = "_TOONPREP_NORMAL_START_"
REFERENCES = Path(__file__).resolve().parent / "references" / "layers_v1"


def starts_of(path):
    """{mesh name: {attribute: accessor}} of the start attributes, and every layer entry's record."""
    doc = load(path)
    meshes = {m.get("name", str(i)): m["primitives"][0] for i, m in enumerate(doc.json["meshes"])}
    attributes = {name: {k: v for k, v in p["attributes"].items() if k.startswith(START)} for name, p in meshes.items()}
    entries = {name: p.get("extras", {}).get("toonprep", {}) for name, p in meshes.items()}
    return attributes, entries


def test_layer_starts_are_vertex_attributes_shared_where_equal_and_gone_with_the_last_layer(tmp_path):
    """Box.glb: a no-op edit (its start is NORMAL itself), then paint: both starts name the input's NORMAL accessor
    (nothing stored twice), the validator reports nothing unused; taking both layers out gives the input's bytes."""
    source = model("Box.glb")
    edited, painted = tmp_path / "edited.glb", tmp_path / "painted.glb"
    run("edit-normals", source, "-o", edited, "radial", "--keep-sharp")
    original = load(source).json["meshes"][0]["primitives"][0]["attributes"]
    attributes, entries = starts_of(edited)
    assert attributes == {"Mesh": {f"{START}0": original["NORMAL"]}}
    assert load(edited).json["meshes"][0]["primitives"][0]["attributes"]["NORMAL"] == original["NORMAL"]  # shared
    assert entries["Mesh"] == {"edit-normals": {"attribute": f"{START}0", "layer": 0}}

    def strokes(session):
        corner = tuple(session.positions[np.argmax(session.positions.sum(axis=1))])
        return [Stroke(Brush("toward", 0.3, 1.0, (0.0, 1.0, 0.0)), (corner,))]

    run("paint", edited, "-o", painted, "--strokes", stroke_file(tmp_path / "s.json", edited, strokes))
    attributes, entries = starts_of(painted)
    assert attributes == {"Mesh": {f"{START}0": original["NORMAL"], f"{START}1": original["NORMAL"]}}
    assert len(load(painted).json["accessors"]) == len(load(source).json["accessors"]) + 1  # the painted NORMAL
    assert entries["Mesh"]["paint"] == {"attribute": f"{START}1", "layer": 1}
    check_valid((source, edited), (source, painted))
    # Every layer out again (the paint goes when its layer is removed): the input, byte for byte.
    doc = load(painted)
    for key in ("paint", "edit-normals"):
        from toonprep.steps.normal_layers import write_layer

        write_layer(doc.primitives()[0], key, None)
    for step in ("paint", "edit-normals"):
        doc.unrecord_step(step)
    out = tmp_path / "back.glb"
    doc.save(out)
    assert out.read_bytes() == source.read_bytes()


def test_a_file_written_by_the_previous_format_reruns_and_is_migrated(tmp_path):
    """tests/references/layers_v1/old.glb was written by toonprep 0815693 (starts named by accessor in extras, the
    validator says UNUSED_OBJECT x3): a rerun of its bottom layer gives what the same file in the attribute form
    (converted here by hand) gives, and the output names its starts as attributes, with nothing unused; a mask-only
    paint session migrates it too."""
    old, source = REFERENCES / "old.glb", REFERENCES / "input.glb"
    reports = validator.validate_many([source, old])
    assert sum(i["code"] == "UNUSED_OBJECT" for i in reports[old]["issues"]) == 3  # the old format's starts
    doc = load(old)
    for mesh in doc.json["meshes"]:
        prim = mesh["primitives"][0]
        ordered = sorted(prim["extras"]["toonprep"].items(), key=lambda item: item[1]["layer"])
        for place, (key, entry) in enumerate(ordered):
            if entry["accessor"] is not None:
                prim["attributes"][f"{START}{place}"] = entry["accessor"]
                prim["extras"]["toonprep"][key] = {"attribute": f"{START}{place}", "layer": place}
    converted = tmp_path / "converted.glb"
    doc.save(converted)
    assert validator.new_issues(reports[source], validator.validate(converted), unused=True) == []
    transfer = ["--proxy", "sphere", "--center", "0,0,0", "--radius", "1", "--factor", "0.3"]
    rerun, converted_rerun = tmp_path / "rerun.glb", tmp_path / "converted_rerun.glb"
    run("transfer-normals", old, "-o", rerun, *transfer)
    run("transfer-normals", converted, "-o", converted_rerun, *transfer)
    for mesh in (0, 1):
        assert normals(rerun, mesh).tobytes() == normals(converted_rerun, mesh).tobytes()
        assert (normals(rerun, mesh) != normals(old, mesh)).any()
    assert starts_of(rerun) == starts_of(converted_rerun)
    attributes, entries = starts_of(rerun)
    assert list(attributes["Head"]) == [f"{START}0", f"{START}1", f"{START}2"] and attributes["Bare"] == {}
    assert entries["Bare"] == {"transfer-normals": {"accessor": None, "layer": 0}}  # it had no NORMAL
    # A paint session that paints only a mask changes no normal and migrates the file all the same.
    masked = tmp_path / "masked.glb"
    strokes = stroke_file(tmp_path / "mask.json", old, lambda s: [
        Stroke(Brush("mask", 0.5, 1.0, channel="_WIDTH", value=0.5), ((0.0, 1.0, 0.0),))])
    run("paint", old, "-o", masked, "--strokes", strokes)
    for mesh in (0, 1):
        assert normals(masked, mesh).tobytes() == normals(old, mesh).tobytes()
    assert starts_of(masked)[0]["Head"].keys() == attributes["Head"].keys()
    reports = validator.validate_many([source, rerun, masked])
    for out in (rerun, masked):
        assert validator.new_issues(reports[source], reports[out], unused=True) == [], out.name


def test_a_tool_that_drops_the_start_attributes_leaves_a_rerun_working_with_one_warning(tmp_path, capsys):
    """gltfpack (1.3, also with -kv) drops custom attributes; with -ke it keeps the layer entries. A rerun of the
    bottom layer then starts from the current NORMAL (one warning line): the NORMAL of the same edit run fresh on
    the packed file without toonprep's records, and the output has its start attributes again."""
    import downstream

    source = model("Duck.glb")
    edited, painted, packed = tmp_path / "edited.glb", tmp_path / "painted.glb", tmp_path / "packed.glb"
    run("edit-normals", source, "-o", edited, "align", "0,1,0", "--factor", "0.3", "--as", "up")

    def strokes(session):
        tail = tuple(session.positions[np.argmin(session.positions[:, 0])])
        return [Stroke(Brush("toward", 0.2 * session.bound_radius, 0.9, (0.0, 0.0, 1.0)), (tail,))]

    run("paint", edited, "-o", painted, "--strokes", stroke_file(tmp_path / "s.json", edited, strokes))
    printed = downstream.gltfpack(painted, packed, "-ke", "-noq")
    assert f"ignoring custom attribute {START}0" in printed
    attributes, entries = starts_of(packed)
    assert all(not a for a in attributes.values()) and any(entries.values())  # entries kept, attributes gone
    rerun = tmp_path / "rerun.glb"
    capsys.readouterr()
    assert main(["edit-normals", str(packed), "-o", str(rerun), "align", "0,1,0", "--factor", "0.6", "--as", "up"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    lost = [line for line in err if "lost the normals they start from" in line]
    assert len(lost) == 1 and lost[0].startswith("toonprep: warning: 2 normal layer(s)"), err
    bare = load(packed)
    for mesh in bare.json["meshes"]:
        for prim in mesh["primitives"]:
            prim.pop("extras", None)
    bare.unrecord_step("edit-normals")
    bare.unrecord_step("paint")
    stripped, fresh = tmp_path / "stripped.glb", tmp_path / "fresh.glb"
    bare.save(stripped)
    run("edit-normals", stripped, "-o", fresh, "align", "0,1,0", "--factor", "0.6", "--as", "up")
    assert normals(rerun).tobytes() == normals(fresh).tobytes()
    again, _ = starts_of(rerun)
    assert [list(a) for a in again.values() if a] == [[f"{START}0", f"{START}1"]]
    reports = validator.validate_many([packed, rerun])
    assert validator.new_issues(reports[packed], reports[rerun], unused=True) == []


def test_start_attributes_survive_a_gltf_transform_copy(tmp_path):
    """glTF-Transform keeps custom attributes and extras (it renumbers accessors, which broke the old format's
    accessor numbers in extras): a rerun on its copy gives the rerun's NORMAL on the original, with no warning."""
    import downstream

    source = model("LeePerrySmith.glb")
    edited, painted, copied = tmp_path / "edited.glb", tmp_path / "painted.glb", tmp_path / "copied.glb"
    run("edit-normals", source, "-o", edited, "smooth", "3", "--as", "soft")

    def strokes(session):
        top = tuple(session.positions[np.argmax(session.positions[:, 1])])
        return [Stroke(Brush("toward", 0.2 * session.bound_radius, 0.9, (1.0, 0.0, 0.0)), (top,))]

    run("paint", edited, "-o", painted, "--strokes", stroke_file(tmp_path / "s.json", edited, strokes))
    downstream.gltf_transform_copy(painted, copied)
    a, b = tmp_path / "a.glb", tmp_path / "b.glb"
    run("edit-normals", painted, "-o", a, "smooth", "1", "--as", "soft")
    assert main(["edit-normals", str(copied), "-o", str(b), "smooth", "1", "--as", "soft", "-q"]) == 0
    assert normals(a).tobytes() == normals(b).tobytes() and (normals(a) != normals(painted)).any()


def test_drop_starts_leaves_a_file_to_ship_whose_rerun_still_works(tmp_path, capsys):
    """drop_starts: no start attribute left, NORMAL as it was; the input's own NORMAL (the bottom start) stays in
    the file, unused (input bytes are never rewritten), a painted layer's start (toonprep's) is gone from the file;
    a rerun on the shipped file starts from the current NORMAL with the one warning."""
    from toonprep.steps.normal_layers import drop_starts

    source = model("Duck.glb")
    edited, painted, shipped, rerun = (tmp_path / f"{n}.glb" for n in ("edited", "painted", "shipped", "rerun"))
    run("edit-normals", source, "-o", edited, "smooth", "3")

    def strokes(session):
        tail = tuple(session.positions[np.argmin(session.positions[:, 0])])
        return [Stroke(Brush("toward", 0.2 * session.bound_radius, 0.9, (0.0, 0.0, 1.0)), (tail,))]

    run("paint", edited, "-o", painted, "--strokes", stroke_file(tmp_path / "s.json", edited, strokes))
    doc = load(painted)
    assert drop_starts(doc) == 2
    doc.save(shipped)
    attributes, entries = starts_of(shipped)
    assert attributes == {"LOD3spShape": {}} and list(entries["LOD3spShape"]) == ["edit-normals", "paint"]
    assert normals(shipped).tobytes() == normals(painted).tobytes()
    count = load(source).primitives()[0].vertex_count
    assert painted.stat().st_size - shipped.stat().st_size >= 12 * count  # the edit's result, paint's start
    reports = validator.validate_many([source, shipped])
    assert validator.new_issues(reports[source], reports[shipped]) == []
    unused = [i["pointer"] for i in reports[shipped]["issues"] if i["code"] == "UNUSED_OBJECT"]
    assert unused == [f"/accessors/{load(source).json['meshes'][0]['primitives'][0]['attributes']['NORMAL']}"]
    capsys.readouterr()
    assert main(["edit-normals", str(shipped), "-o", str(rerun), "smooth", "1"]) == 0
    assert "lost the normals they start from" in capsys.readouterr().err
    assert starts_of(rerun)[0]["LOD3spShape"]  # the starts are back


def test_a_rerun_under_a_layer_that_changes_nothing_stores_its_result_once(tmp_path):
    """Duck: edit "a", then "b" with factor 0 (a layer that changes nothing), then "a" again: b's new start and the
    new NORMAL are the same normals, so they name one accessor."""
    source = model("Duck.glb")
    a, b, again = (tmp_path / f"{n}.glb" for n in ("a", "b", "again"))
    run("edit-normals", source, "-o", a, "smooth", "3", "--as", "a")
    run("edit-normals", a, "-o", b, "align", "0,1,0", "--factor", "0", "--as", "b")
    run("edit-normals", b, "-o", again, "smooth", "1", "--as", "a")
    doc = load(again)
    attributes = doc.json["meshes"][0]["primitives"][0]["attributes"]
    assert attributes["NORMAL"] == attributes[f"{START}1"] != attributes[f"{START}0"]
    assert len(doc.json["accessors"]) == len(load(b).json["accessors"])
    assert (normals(again) != normals(b)).any()
    check_valid((source, again))
