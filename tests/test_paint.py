"""toonprep paint: the session's brushes, undo/redo, stroke files, writing back, the CLI and the offscreen window.

Oracles: the brush formulas computed here independently (scipy's Rotation for the spherical turns, brute-force
Python loops over triangles for the smooth neighbourhoods), node matrices built here from TRS with scipy, the
written file read back through the document layer and checked by the Khronos glTF-Validator, and pixels.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
import validator
from conftest import CORPUS
from meshes import split_cube
from scipy.spatial.transform import Rotation

from toonprep.errors import ToonprepError
from toonprep.gltf import load
from toonprep.gltf.build import add_material, add_mesh, new_document
from toonprep.paint import (
    Brush,
    PaintSession,
    Stroke,
    load_strokes,
    parse_channel,
    save_strokes,
    strokes_from_json,
    strokes_to_json,
)
from toonprep_cli.main import main

DIRECTION = np.array([0.3, 1.0, 0.2]) / np.linalg.norm([0.3, 1.0, 0.2])


def uv_sphere(rings: int = 16, segments: int = 24) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit sphere, poles on +-Y, with a seam column whose vertices are exact copies: (positions, normals, tris)."""
    theta = np.linspace(0.0, np.pi, rings + 1)[1:-1]
    phi = np.linspace(0.0, 2.0 * np.pi, segments + 1)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    ring = np.stack([np.sin(t) * np.sin(p), np.cos(t), np.sin(t) * np.cos(p)], axis=-1)
    ring[:, -1] = ring[:, 0]
    positions = np.concatenate([[[0.0, 1.0, 0.0]], ring.reshape(-1, 3), [[0.0, -1.0, 0.0]]]).astype(np.float32)
    columns = segments + 1

    def v(r, s):
        return 1 + r * columns + s

    tris = []
    for s in range(segments):
        tris.append([0, v(0, s), v(0, s + 1)])
        tris.append([len(positions) - 1, v(rings - 2, s + 1), v(rings - 2, s)])
        for r in range(rings - 2):
            tris += [[v(r, s), v(r + 1, s), v(r + 1, s + 1)], [v(r, s), v(r + 1, s + 1), v(r, s + 1)]]
    tris = np.array(tris, dtype=np.int64)
    corners = positions[tris].astype(np.float64)
    outward = np.einsum("ij,ij->i", np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]),
                        corners.mean(axis=1)) > 0
    tris[~outward] = tris[~outward][:, [0, 2, 1]]
    normals = positions / np.linalg.norm(positions, axis=1, keepdims=True)
    return positions, normals.astype(np.float32), tris


def sphere_document(**node):
    positions, normals, tris = uv_sphere()
    doc = new_document("paint test")
    material = add_material(doc, "Skin", (1.0, 0.8, 0.7, 1.0))
    add_mesh(doc, "Sphere", {"POSITION": positions, "NORMAL": normals}, tris, material=material)
    doc.json["nodes"][0].update(node)
    return doc


def turn(normals: np.ndarray, target: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Independent spherical turn: rotate each normal about normal x target by weight * angle (scipy Rotation)."""
    target = np.broadcast_to(target, normals.shape)
    axis = np.cross(normals, target)
    sine = np.linalg.norm(axis, axis=1)
    angle = np.arctan2(sine, np.einsum("ij,ij->i", normals, target))
    rotvec = np.where(sine[:, None] > 0, axis / np.maximum(sine, 1e-300)[:, None], 0.0) * (weight * angle)[:, None]
    return Rotation.from_rotvec(rotvec).apply(normals)


def weights(positions: np.ndarray, point, radius: float, strength: float) -> np.ndarray:
    d = np.linalg.norm(positions - np.asarray(point), axis=1)
    return np.where(d < radius, strength * (1.0 - (d / radius) ** 2) ** 2, 0.0)


def test_toward_at_the_cap_centre_gives_the_direction_and_leaves_the_rest_bit_identical():
    session = PaintSession(sphere_document())
    before = session.normals.copy()
    pole = session.positions[0]
    radius = 0.6
    changed = session.apply(Stroke(Brush("toward", radius, 1.0, tuple(DIRECTION)), (tuple(pole),)))
    np.testing.assert_allclose(session.normals[0], DIRECTION, atol=1e-12)
    w = weights(session.positions, pole, radius, 1.0)
    inside = w > 0
    assert inside.sum() > 20 and set(changed) == set(np.flatnonzero(inside))
    np.testing.assert_allclose(session.normals[inside], turn(before[inside], DIRECTION, w[inside]), atol=1e-9)
    assert np.array_equal(session.normals[~inside], before[~inside])
    np.testing.assert_allclose(np.linalg.norm(session.normals, axis=1), 1.0, atol=1e-12)


def test_undo_restores_bit_identical_arrays_and_redo_repeats_exactly():
    session = PaintSession(sphere_document())
    start = session.normals.copy()
    session.apply(Stroke(Brush("toward", 0.5, 0.7, (1.0, 0.0, 0.0)), ((0.0, 1.0, 0.0), (0.3, 0.95, 0.0))))
    after_first = session.normals.copy()
    session.apply(Stroke(Brush("smooth", 0.8, 1.0), ((0.0, 1.0, 0.0),)))
    session.apply(Stroke(Brush("mask", 0.5, 1.0, value=0.0), ((0.0, 1.0, 0.0),)))
    after_all, mask_after = session.normals.copy(), session.mask("color.a").copy()
    assert session.undo() is not None and session.undo() is not None
    assert np.array_equal(session.normals, after_first)
    assert np.array_equal(session.mask("color.a"), np.ones(len(start)))
    assert session.undo() is not None and session.undo() is None
    assert np.array_equal(session.normals, start) and session.strokes == []
    for _ in range(3):
        session.redo()
    assert session.redo() is None
    assert np.array_equal(session.normals, after_all) and np.array_equal(session.mask("color.a"), mask_after)
    session.undo()
    session.apply(Stroke(Brush("reset", 1.0, 1.0), ((0.0, 1.0, 0.0),)))
    assert session.redo_count == 0  # a new stroke clears redo


def smooth_oracle(positions, normals, tris, rows):
    """Brute force: welded positions, neighbours by triangle edges, normalised sum of the mean normals."""
    key = [tuple(p) for p in positions]
    groups: dict[tuple, list[int]] = {}
    for i, k in enumerate(key):
        groups.setdefault(k, []).append(i)
    neighbours: dict[tuple, set] = {k: {k} for k in groups}
    for tri in tris:
        for a, b in ((0, 1), (1, 2), (2, 0)):
            neighbours[key[tri[a]]].add(key[tri[b]])
            neighbours[key[tri[b]]].add(key[tri[a]])

    def mean(k):
        m = normals[groups[k]].sum(axis=0)
        return m / np.linalg.norm(m)

    out = []
    for r in rows:
        total = sum(mean(k) for k in neighbours[key[r]])
        out.append(total / np.linalg.norm(total))
    return np.array(out)


def test_smooth_and_flatten_match_brute_force():
    positions, normals, tris = uv_sphere(10, 12)
    rng = np.random.default_rng(3)
    noisy = normals + rng.normal(0, 0.2, normals.shape)
    noisy /= np.linalg.norm(noisy, axis=1, keepdims=True)
    seam = np.flatnonzero(np.isclose(positions[:, 0], 0) & (positions[:, 2] > 0.1))
    noisy[seam] = noisy[seam[0]]  # keep one seam pair identical in normal: a UV seam, not a hard edge
    doc = new_document("smooth test")
    add_mesh(doc, "Sphere", {"POSITION": positions, "NORMAL": noisy.astype(np.float32)}, tris)
    session = PaintSession(doc)
    start = session.normals.copy()
    point, radius = session.positions[seam[0]], 0.7
    w = weights(session.positions, point, radius, 0.8)
    rows = np.flatnonzero(w > 0)
    target = smooth_oracle(session.positions, start, tris, rows)
    session.apply(Stroke(Brush("smooth", radius, 0.8), (tuple(point),)))
    np.testing.assert_allclose(session.normals[rows], turn(start[rows], target, w[rows]), atol=1e-9)
    session.undo()
    flat = (w[rows, None] * start[rows]).sum(axis=0)
    session.apply(Stroke(Brush("flatten", radius, 0.8), (tuple(point),)))
    np.testing.assert_allclose(session.normals[rows], turn(start[rows], flat / np.linalg.norm(flat), w[rows]),
                               atol=1e-9)


def seam_pairs(positions: np.ndarray) -> list[tuple[int, int]]:
    _, first, inverse = np.unique(positions, axis=0, return_index=True, return_inverse=True)
    return [(int(first[g]), i) for i, g in enumerate(inverse.reshape(-1)) if first[g] != i]


@pytest.mark.parametrize("kind", ["toward", "smooth", "flatten", "reset"])
def test_seam_copies_move_together(kind):
    session = PaintSession(sphere_document())
    pairs = seam_pairs(session.positions)
    assert len(pairs) == 15  # one copy per interior ring
    a, _ = pairs[7]
    brush = Brush(kind, 0.9, 0.6, tuple(DIRECTION) if kind == "toward" else None)
    session.apply(Stroke(Brush("toward", 0.9, 0.5, (1.0, 0.0, 0.0)), (tuple(session.positions[a]),)))
    session.apply(Stroke(brush, (tuple(session.positions[a]),)))
    moved = [i for i, j in pairs if not np.array_equal(session.normals[i], session.original_normals[i])]
    assert moved
    for i, j in pairs:
        assert np.array_equal(session.normals[i], session.normals[j])


def cube_session() -> PaintSession:
    positions, normals, tris = split_cube()
    doc = new_document("cube")
    add_mesh(doc, "Cube", {"POSITION": positions, "NORMAL": normals}, tris)
    return PaintSession(doc)


def corner_rows(session: PaintSession, corner=(0.5, 0.5, 0.5)) -> np.ndarray:
    return np.flatnonzero((session.positions == corner).all(axis=1))


def test_hard_edge_copies_converge_without_keep_sharp_and_keep_their_crease_with_it():
    session = cube_session()
    corner = corner_rows(session)
    assert len(corner) == 3
    start = session.normals[corner].copy()
    session.apply(Stroke(Brush("toward", 0.3, 1.0, tuple(DIRECTION)), ((0.5, 0.5, 0.5),)))
    np.testing.assert_allclose(session.normals[corner], np.tile(DIRECTION, (3, 1)), atol=1e-12)
    session.undo()

    for strength in (0.4, 1.0):
        session.apply(Stroke(Brush("toward", 0.3, strength, tuple(DIRECTION), keep_sharp=True), ((0.5, 0.5, 0.5),)))
        now = session.normals[corner]
        np.testing.assert_allclose(now @ now.T, start @ start.T, atol=1e-12)  # every angle between them kept
        mean = start.sum(axis=0) / np.linalg.norm(start.sum(axis=0))
        expected = turn(mean[None], DIRECTION, np.array([strength]))[0]
        np.testing.assert_allclose(now.sum(axis=0) / np.linalg.norm(now.sum(axis=0)), expected, atol=1e-12)
        session.undo()

    session.apply(Stroke(Brush("smooth", 0.3, 1.0, keep_sharp=True), ((0.5, 0.5, 0.5),)))
    np.testing.assert_allclose(session.normals, session.original_normals, atol=1e-12)  # faces are flat already
    session.apply(Stroke(Brush("smooth", 0.3, 1.0), ((0.5, 0.5, 0.5),)))
    diagonal = np.ones(3) / np.sqrt(3)
    assert (session.normals[corner] @ diagonal > start @ diagonal + 0.1).all()


def color_document(with_colors: bool):
    positions, normals, tris = uv_sphere(8, 10)
    doc = new_document("mask test")
    add_mesh(doc, "Sphere", {"POSITION": positions, "NORMAL": normals}, tris)
    rgb = np.random.default_rng(5).integers(0, 256, (len(positions), 3)).astype(np.uint8)
    if with_colors:
        index = doc.add_accessor(rgb / 255.0, component_type=5121, normalized=True, target=34962)
        doc.json["meshes"][0]["primitives"][0]["attributes"]["COLOR_0"] = index
    return doc, rgb


def test_mask_paint_writes_alpha_and_keeps_stored_colours(tmp_path):
    doc, rgb = color_document(with_colors=True)
    path = tmp_path / "in.glb"
    doc.save(path)
    session = PaintSession(load(path))
    point, radius = session.positions[0], 0.8
    session.apply(Stroke(Brush("mask", radius, 1.0, channel="color.a", value=0.25), (tuple(point),)))
    session.apply(Stroke(Brush("mask", radius, 0.5, channel="color.r", value=1.0), (tuple(point),)))
    report = session.write()
    out = tmp_path / "out.glb"
    session.doc.save(out)
    w = weights(session.positions, point, radius, 1.0)
    w_half = weights(session.positions, point, radius, 0.5)
    alpha = (1.0 - w) * 1.0 + w * 0.25
    red = (1.0 - w_half) * (rgb[:, 0] / 255.0) + w_half * 1.0
    prim = load(out).primitives()[0]
    accessor = prim.doc.json["accessors"][prim.attributes["COLOR_0"]]
    assert (accessor["type"], accessor["componentType"], accessor["normalized"]) == ("VEC4", 5121, True)
    codes = np.rint(prim.attribute("COLOR_0") * 255).astype(int)
    assert np.array_equal(codes[:, 1:3], rgb[:, 1:3])
    assert np.array_equal(codes[:, 3], np.rint(alpha * 255).astype(int))
    assert np.array_equal(codes[:, 0], np.rint(red * 255).astype(int))
    assert report["primitives"][0]["channels"] == {"COLOR_0": int((w > 0).sum())}
    assert report["primitives"][0]["normals"] == 0 and "NORMAL" in prim.attributes
    reports = validator.validate_many([path, out])
    assert validator.new_issues(reports[path], reports[out], unused=True) == []


def test_mask_into_new_color_and_custom_attribute(tmp_path):
    doc, _ = color_document(with_colors=False)
    session = PaintSession(doc)
    point = session.positions[0]
    session.apply(Stroke(Brush("mask", 0.5, 1.0, channel="color.g", value=0.0), (tuple(point),)))
    session.apply(Stroke(Brush("mask", 0.5, 1.0, channel="_OUTLINE_WIDTH", value=0.5), (tuple(point),)))
    with pytest.raises(ToonprepError, match="no COLOR_0"):
        session.mask("color_1.r")  # glTF numbers colour sets from 0: COLOR_1 needs a COLOR_0 in the file
    session.write()
    out = tmp_path / "out.glb"
    doc.save(out)
    prim = load(out).primitives()[0]
    w = weights(session.positions, point, 0.5, 1.0)
    colors = prim.attribute("COLOR_0")
    assert colors.dtype == np.float32 and colors.shape == (len(w), 4)
    np.testing.assert_array_equal(colors[:, [0, 2, 3]], 1.0)
    np.testing.assert_allclose(colors[:, 1], 1.0 - w, atol=1e-7)
    np.testing.assert_allclose(prim.attribute("_OUTLINE_WIDTH"), (1.0 - w) + 0.5 * w, atol=1e-7)
    assert validator.new_issues(None, validator.validate(out), unused=True) == []


def trs_node():
    quaternion = Rotation.from_euler("xyz", [30, -50, 70], degrees=True).as_quat()  # x, y, z, w
    return {"rotation": list(quaternion), "scale": [2.0, 0.5, 1.25], "translation": [1.0, -2.0, 3.0]}


def test_saved_normals_are_object_space_under_rotation_and_scale(tmp_path):
    node = trs_node()
    path = tmp_path / "in.glb"
    sphere_document(**node).save(path)
    matrix = np.eye(4)
    matrix[:3, :3] = Rotation.from_quat(node["rotation"]).as_matrix() @ np.diag(node["scale"])
    matrix[:3, 3] = node["translation"]
    source = load(path).primitives()[0]
    positions, stored = source.positions.astype(np.float64), source.normals
    world = positions @ matrix[:3, :3].T + matrix[:3, 3]

    session = PaintSession(load(path))
    np.testing.assert_allclose(session.positions, world, atol=1e-12)
    session.apply(Stroke(Brush("toward", 0.4, 1.0, tuple(DIRECTION)), (tuple(world[0]),)))
    session.write()
    out = tmp_path / "out.glb"
    session.doc.save(out)
    painted = load(out).primitives()[0].normals
    normal_matrix = np.linalg.inv(matrix[:3, :3]).T
    back = painted.astype(np.float64) @ normal_matrix.T
    back /= np.linalg.norm(back, axis=1, keepdims=True)
    np.testing.assert_allclose(back[0], DIRECTION, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(painted, axis=1), 1.0, atol=1e-6)
    far = np.linalg.norm(world - world[0], axis=1) >= 0.4
    assert far.sum() > 100 and np.array_equal(painted[far], stored[far])
    np.testing.assert_allclose(back, session.normals, atol=1e-6)  # every vertex, painted or not
    reports = validator.validate_many([path, out])
    assert validator.new_issues(reports[path], reports[out], unused=True) == []


def test_instanced_mesh_copies_follow_each_other(tmp_path):
    doc = sphere_document(translation=[-3.0, 0.0, 0.0])
    doc.json["nodes"].append({"mesh": 0, **trs_node()})
    doc.json["scenes"][0]["nodes"].append(1)
    session = PaintSession(doc)
    assert len(session.parts) == 2
    first, second = session.parts
    session.apply(Stroke(Brush("toward", 0.5, 1.0, tuple(DIRECTION)), (tuple(session.positions[first.start]),)))
    # Copy 2 shows copy 1's normals carried through object space: n2 = N2 (M1^T n1), normalised.
    m1 = np.eye(3)
    m2 = Rotation.from_quat(trs_node()["rotation"]).as_matrix() @ np.diag(trs_node()["scale"])
    objects = session.normals[first.rows] @ m1
    expected = objects @ np.linalg.inv(m2)
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    np.testing.assert_allclose(session.normals[second.rows], expected, atol=1e-12)
    report = session.write()
    assert len(report["primitives"]) == 1


def test_strokes_round_trip_and_errors(tmp_path):
    strokes = [
        Stroke(Brush("toward", 0.25, 0.5, (0.0, 2.0, 0.0), keep_sharp=True), ((0.1, 0.2, 0.3), (0.4, 0.5, 0.6))),
        Stroke(Brush("mask", 0.5, 1.0, channel="COLOR_0.A", value=0.1), ((1.0, 2.0, 3.0),)),
        Stroke(Brush("smooth", 1.0 / 3.0, 0.9), ((1e-9, -2.5, 7.0),)),
    ]
    path = tmp_path / "s.json"
    save_strokes(path, strokes)
    assert load_strokes(path, Brush()) == strokes
    data = json.loads(path.read_text())
    assert data["strokes"][0]["direction"] == [0.0, 1.0, 0.0] and data["strokes"][1]["channel"] == "color.a"
    defaults = Brush("smooth", radius=0.3, strength=0.2, direction=(1, 0, 0))
    loose = strokes_from_json({"format": "toonprep-strokes", "version": 1, "strokes": [
        {"point": [0, 0, 0]}, {"brush": "toward", "points": [[0, 0, 0]]}]}, defaults)
    assert loose[0].brush == Brush("smooth", 0.3, 0.2) and loose[1].brush.direction == (1.0, 0.0, 0.0)
    good = strokes_to_json(strokes[:1])
    bad_cases = [
        ({**good, "format": "x"}, "format"),
        ({**good, "version": 2}, "version"),
        ({**good, "strokes": [{**good["strokes"][0], "colour": 1}]}, "stroke 1: unknown key"),
        ({**good, "strokes": [{"brush": "toward", "points": [[0, 0, 0]]}]}, "needs a direction"),
        ({**good, "strokes": [{"brush": "smooth", "direction": [0, 1, 0], "points": [[0, 0, 0]]}]}, "toward"),
        ({**good, "strokes": [{"brush": "mask", "value": 2, "points": [[0, 0, 0]]}]}, "value"),
        ({**good, "strokes": [{"brush": "smooth", "radius": 0, "points": [[0, 0, 0]]}]}, "radius"),
        ({**good, "strokes": [{"brush": "blur", "points": [[0, 0, 0]]}]}, "unknown brush"),
        ({**good, "strokes": [{"brush": "smooth", "points": [[0, 0, "x"]]}]}, "3 numbers"),
        ({**good, "strokes": [{"brush": "smooth", "points": []}]}, "non-empty"),
    ]
    for data, message in bad_cases:
        with pytest.raises(ToonprepError, match=message):
            strokes_from_json(data, Brush())
    assert parse_channel("color_1.g") == ("COLOR_1", 1) and parse_channel("_MASK") == ("_MASK", None)
    for text in ("color.x", "normal.r", "_", "color_a.r", "COLOR"):
        with pytest.raises(ToonprepError, match="mask channel"):
            parse_channel(text)


def test_replayed_strokes_give_the_same_file_as_the_session_api(tmp_path):
    path = tmp_path / "in.glb"
    sphere_document(**trs_node()).save(path)
    session = PaintSession(load(path))
    top = tuple(session.positions[0])
    side = tuple(session.positions[40])
    session.apply(Stroke(Brush("toward", 0.7, 0.8, (1.0, 2.0, 3.0)), (top, side)))  # normalised once, then kept
    session.apply(Stroke(Brush("smooth", 0.9, 0.5, keep_sharp=True), (side,)))
    session.apply(Stroke(Brush("mask", 0.6, 1.0, channel="color.a", value=0.3), (top,)))
    session.write()
    api = tmp_path / "api.glb"
    session.doc.save(api)
    strokes = tmp_path / "strokes.json"
    save_strokes(strokes, session.strokes)
    replay = tmp_path / "replay.glb"
    assert main(["paint", str(path), "-o", str(replay), "--strokes", str(strokes), "-q"]) == 0
    assert replay.read_bytes() == api.read_bytes()
    again = tmp_path / "again.glb"
    assert main(["paint", str(replay), "-o", str(again), "--strokes", str(strokes), "-q"]) == 0
    assert load(again).recorded_steps()[-1]["options"]["strokes"] == 6  # a second session adds to the record
    steps = load(replay).recorded_steps()
    assert steps[-1] == {"name": "paint", "options": {"strokes": 3, "dabs": 4, "brushes": ["mask", "smooth", "toward"],
                                                       "channels": ["color.a"]}}


def test_cli_without_display_says_so_in_one_line(tmp_path, capsys, monkeypatch):
    path = tmp_path / "in.glb"
    sphere_document().save(path)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["paint", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("toonprep: error: ") and "display" in err[0] and "--strokes" in err[0]
    assert not (tmp_path / "in.toon.glb").exists()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--strokes", "missing.json"], "cannot read"),
        (["--strokes", "s.json", "--record", "r.json"], "--record"),
        (["--screenshot", "x.jpg"], ".png"),
        (["--size", "10x10", "--screenshot", "x.png"], "--size"),
        (["--strokes", "s.json", "--direction", "1,2"], "--direction"),
        (["--strokes", "s.json", "--strength", "2"], "strength"),
        (["--strokes", "s.json", "--mask-channel", "uv.x"], "mask channel"),
    ],
)
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    sphere_document().save(tmp_path / "in.glb")
    (tmp_path / "s.json").write_text(json.dumps(strokes_to_json([])))
    assert main(["paint", "in.glb", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("toonprep: error: ") and message in err[0]
    assert not (tmp_path / "in.toon.glb").exists()


def test_cli_screenshot_after_replay(tmp_path, renderer):
    path = tmp_path / "in.glb"
    sphere_document().save(path)
    strokes = tmp_path / "s.json"
    save_strokes(strokes, [Stroke(Brush("toward", 0.6, 1.0, (1.0, 0.0, 0.0)), ((0.0, 0.5, 0.86),))])
    png, plain = tmp_path / "view.png", tmp_path / "plain.png"
    assert main(["paint", str(path), "--strokes", str(strokes), "--screenshot", str(png), "--size", "200x150"]) == 0
    assert main(["paint", str(path), "--screenshot", str(plain), "--size", "200x150"]) == 0
    from PIL import Image

    painted, unpainted = (np.asarray(Image.open(p).convert("RGB")).astype(int) for p in (png, plain))
    assert painted.shape == (150, 200, 3) and (tmp_path / "in.toon.glb").exists()
    assert (np.abs(painted - unpainted).sum(axis=2) > 30).sum() > 50  # the stroke shows in the picture


def test_corpus_models_paint_validate_and_keep_everything_else(tmp_path):
    if not CORPUS:
        pytest.skip("real model corpus not found")
    outputs = {}
    for source in CORPUS:
        session = PaintSession(load(source))
        top, bottom = session.positions[np.argmax(session.positions[:, 1])], session.positions[np.argmin(
            session.positions[:, 1])]
        radius = 0.4 * session.bound_radius
        session.apply(Stroke(Brush("toward", radius, 0.8, (0.0, 0.0, 1.0)), (tuple(top),)))
        session.apply(Stroke(Brush("smooth", radius, 1.0, keep_sharp=True), (tuple(bottom),)))
        session.apply(Stroke(Brush("mask", radius, 1.0, value=0.4), (tuple(top),)))
        assert np.isfinite(session.normals).all()
        session.write()
        out = tmp_path / (source.stem + ".glb")
        session.doc.save(out)
        outputs[source] = out
    reports = validator.validate_many([*outputs, *outputs.values()])
    for source, out in outputs.items():
        assert validator.new_issues(reports[source], reports[out]) == [], source.name
        unused = [{i["pointer"] for i in reports[f]["issues"] if i["code"] == "UNUSED_OBJECT"} for f in (source, out)]
        colours = {f"/accessors/{a}" for prim in load(source).primitives(False)  # input accessors keep their number
                   for name, a in prim.attributes.items() if name.startswith("COLOR_")}
        assert unused[1] - unused[0] <= colours, source.name  # no layer start; a mask over real colours leaves those
        before, after = load(source), load(out)
        for key in ("nodes", "skins", "animations", "materials", "textures", "samplers", "scenes"):
            assert before.json.get(key) == after.json.get(key), (source.name, key)
        images = range(len(before.json.get("images", [])))  # a .glb output embeds a .gltf's images: same bytes
        assert [before.image_bytes(i) for i in images] == [after.image_bytes(i) for i in images], source.name
        for old, new in zip(before.primitives(False), after.primitives(False), strict=True):
            for name in old.attributes:
                if name not in ("NORMAL", "COLOR_0"):
                    assert np.array_equal(old.attribute(name), new.attribute(name)), (source.name, name)
            normals = new.normals
            if normals is not None and "NORMAL" in old.attributes:
                assert np.isfinite(normals).all()


def big_quad_document():
    """One 10 x 10 square of two triangles in the XY plane, normals +Z: faces far larger than a brush."""
    doc = new_document("big quad")
    positions = np.array([[-5, -5, 0], [5, -5, 0], [5, 5, 0], [-5, 5, 0]], dtype=np.float32)
    normals = np.tile(np.array([[0.0, 0.0, 1.0]], dtype=np.float32), (4, 1))
    add_mesh(doc, "Quad", {"POSITION": positions, "NORMAL": normals}, np.array([[0, 1, 2], [0, 2, 3]]))
    return doc


def test_a_dab_inside_a_face_larger_than_the_brush_turns_that_face_corners():
    session = PaintSession(big_quad_document())
    point = (1.0, -3.0, 0.0)  # inside triangle 0 (0, 1, 2), no vertex within the radius
    rows = session.apply(Stroke(Brush("toward", 0.5, 1.0, (1.0, 0.0, 0.0)), (point,)))
    assert sorted(rows.tolist()) == [0, 1, 2]
    # Weights = strength x the point's barycentric coordinates in the triangle (oracle: solved here directly).
    a, b, c = session.positions[[0, 1, 2]]
    bary = np.linalg.lstsq(np.column_stack([a - c, b - c]), np.asarray(point) - c, rcond=None)[0]
    weights_here = np.array([bary[0], bary[1], 1.0 - bary.sum()])
    expected = turn(session.original_normals[[0, 1, 2]], np.array([1.0, 0.0, 0.0]), weights_here)
    np.testing.assert_allclose(session.normals[[0, 1, 2]], expected, atol=1e-9)
    assert np.array_equal(session.normals[3], session.original_normals[3])
    # Farther than the radius from every triangle: nothing.
    assert session.apply(Stroke(Brush("toward", 0.5, 1.0, (1.0, 0.0, 0.0)), ((0.0, 0.0, 3.0),))).size == 0


def test_the_default_mask_value_shows_on_a_new_channel():
    session = PaintSession(sphere_document())
    brush = Brush("mask", 0.5, 1.0)
    assert brush.value == 0.0
    session.apply(Stroke(brush, ((0.0, 1.0, 0.0),)))
    assert session.mask("color.a")[0] == 0.0 and session.mask("color.a").max() == 1.0


def test_summary_counts_the_primitives_each_channel_is_in(tmp_path, capsys):
    doc = sphere_document()
    positions, normals, tris = uv_sphere()
    add_mesh(doc, "Far", {"POSITION": positions + np.float32(10), "NORMAL": normals}, tris)
    path = tmp_path / "two.glb"
    doc.save(path)
    strokes = tmp_path / "s.json"
    save_strokes(strokes, [Stroke(Brush("mask", 0.5, 1.0), ((0.0, 1.0, 0.0),)),
                           Stroke(Brush("toward", 0.5, 1.0, (1.0, 0.0, 0.0)), ((10.0, 11.0, 10.0),))])
    assert main(["paint", str(path), "--strokes", str(strokes)]) == 0
    line = [x for x in capsys.readouterr().out.splitlines() if "stroke(s)" in x][0]
    assert "normals of" in line and "in 1 primitive(s); COLOR_0 of" in line and line.endswith("in 1 primitive(s)")
