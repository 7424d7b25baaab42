"""bake-outline-normals --compensate, measured in the previewer: the hull of a cube and of a hexagonal prism against
the solid whose every face is moved out by the width (the constant-width outline, rendered as a plain surface with
the same camera). Thickness is counted in pixels along scanlines through the centre, on both sides, in a face-on,
an edge-on and a corner-on view. Then the push itself: the mitre at three-face corners, smooth surfaces untouched,
the clamp at spikes, real models (every face gets the width, no push longer than along the smoothed normal), morph
targets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from toonprep.geometry.hull_width import compensation_factors, mitre_outline
from toonprep.geometry.normals import face_normals, outline_normals
from toonprep.geometry.shapes import closed_cylinder, split_box, split_flat, uv_sphere
from toonprep.geometry.weld import weld_positions
from toonprep.gltf import load
from toonprep.gltf.build import add_material, add_mesh, new_document
from toonprep.preview.camera import orbit_camera
from toonprep.preview.renderer import DrawItem, RenderOptions
from toonprep.preview.scene import draw_items
from toonprep.steps.bake_outline_normals import Options, apply
from toonprep_cli.main import main

WIDTH = 0.08  # world units
SIZE = (1024, 1024)
VIEWS = {"face": (0.0, 0.0), "edge": (45.0, 0.0), "corner": (45.0, math.degrees(math.atan(1 / math.sqrt(2))))}


def cube(size=1.0):
    p, n, _, t = split_box((size, size, size))
    return p, n, t


def hex_prism(apothem=0.45, height=0.9):
    positions, triangles = closed_cylinder(apothem / math.cos(math.pi / 6), height, segments=6)
    p, n, _, t = split_flat(positions, triangles)
    return p - [0.0, height / 2, 0.0], n, t


def baked_item(tmp_path, shape, compensate):
    p, n, t = shape
    doc = new_document("compensate")
    add_mesh(doc, "Shape", {"POSITION": p, "NORMAL": n}, t, material=add_material(doc, "White"))
    apply(doc, Options(compensate=compensate))
    path = tmp_path / f"shape_{compensate}.glb"
    doc.save(path)
    return draw_items(load(path)).items[0]


def masks(renderer, items, camera, hull):
    scene = renderer.upload(items)
    try:
        options = RenderOptions(size=SIZE, samples=0, background=(0.0, 1.0, 0.0, 1.0), outlines=("hull",) if hull
                                else (), outline_width=WIDTH, outline_width_space="world")
        image = renderer.render(scene, camera, options)[..., :3]
    finally:
        scene.release()
    return ~(image == (0, 255, 0)).all(axis=-1)


def thicknesses(inner: np.ndarray, outer: np.ndarray) -> list[int]:
    """Pixels of ``outer`` beyond ``inner`` along the centre row and column, on each side (left, right, up, down)."""
    rows, cols = np.nonzero(inner)
    r, c = (rows.min() + rows.max()) // 2, (cols.min() + cols.max()) // 2
    out = []
    for line_inner, line_outer in ((inner[r], outer[r]), (inner[:, c], outer[:, c])):
        a, b = np.flatnonzero(line_inner)[[0, -1]]
        o = np.flatnonzero(line_outer)
        out += [int(a - o[0]), int(o[-1] - b)]
    return out


def measured(renderer, tmp_path, shape, offset_solid, compensate):
    item = baked_item(tmp_path, shape, compensate)
    oracle = DrawItem(*offset_solid)
    ratios = {}
    for name, (azimuth, elevation) in VIEWS.items():
        probe = renderer.upload([item])
        camera = orbit_camera(probe.center, probe.radius * 1.4, azimuth, elevation)
        probe.release()
        surface = masks(renderer, [DrawItem(item.positions, item.triangles, item.normals)], camera, hull=False)
        hull = masks(renderer, [item], camera, hull=True)
        solid = masks(renderer, [oracle], camera, hull=False)
        got, want = thicknesses(surface, hull), thicknesses(surface, solid)
        assert min(want) >= 30, want  # enough pixels to measure 5% (one pixel: 2.6% of 39)
        ratios[name] = [g / w for g, w in zip(got, want, strict=True)]
    return ratios


def cube_solid():
    grown = split_box((1 + 2 * WIDTH,) * 3)
    return grown[0].astype(np.float32), grown[3].astype(np.uint32), grown[1].astype(np.float32)


def prism_solid(apothem=0.45, height=0.9):
    grown_p, grown_t = closed_cylinder((apothem + WIDTH) / math.cos(math.pi / 6), height + 2 * WIDTH, segments=6)
    gp, gn, _, gt = split_flat(grown_p - [0.0, height / 2 + WIDTH, 0.0], grown_t)
    return gp.astype(np.float32), gt.astype(np.uint32), gn.astype(np.float32)


@pytest.mark.parametrize("name", ["cube", "prism"])
def test_hull_keeps_its_width_at_faces_edges_and_corners(renderer, tmp_path, name):
    """The face-on view measures faces, the edge-on view edges, the corner-on view corners (on the silhouette).
    Measured: 1.00 everywhere with compensation, at ~40 pixels a 2.5% step (the mitre moves every face of a corner
    exactly the width; the prism's corners join faces leaning by 52 and 47 degrees from the smoothed normal, where
    one factor along that normal gave the sides 1.10-1.14). Without: cube 0.56-0.58 (1 / sqrt(3) at corners), prism
    0.61-0.70."""
    shape, solid = (cube(), cube_solid()) if name == "cube" else (hex_prism(), prism_solid())
    with_it = measured(renderer, tmp_path, shape, solid, True)
    without = measured(renderer, tmp_path, shape, solid, False)
    for view in VIEWS:
        assert all(abs(r - 1) <= 0.05 for r in with_it[view]), (view, with_it[view])
        assert all(r < 0.75 for r in without[view]), (view, without[view])


def face_offsets(p, t, vectors):
    """(m, 3): how far each corner's push moves its face off its plane, in widths."""
    faces = face_normals(p, t).astype(np.float64)
    return np.einsum("mk,mck->mc", faces, vectors[t])


def mitred(p, t):
    groups, _ = weld_positions(p, 0.0)
    smoothed = outline_normals(p, t, groups)
    direction, factor = mitre_outline(p, t, groups, smoothed)
    return smoothed, direction, factor, groups


def test_the_push_is_the_mitre_where_three_faces_meet():
    p, n, t = cube()
    smoothed, direction, factor, groups = mitred(p, t)
    assert factor == pytest.approx(np.full(len(p), math.sqrt(3)))  # 1 / cos 54.7 deg, along the smoothed normal
    assert np.abs(direction - smoothed).max() < 1e-6
    assert compensation_factors(p, t, groups, smoothed) == pytest.approx(factor, rel=1e-6)
    p, n, t = hex_prism()
    smoothed, direction, factor, groups = mitred(p, t)
    rim = np.linalg.norm(p[:, [0, 2]], axis=1) > 0.1
    for i in np.flatnonzero(rim):  # the three faces of the corner: two sides and a cap, their offset planes' point
        planes = np.unique(np.round(n[groups == groups[i]], 9), axis=0)
        assert len(planes) == 3
        exact = np.linalg.solve(planes, np.ones(3))
        assert direction[i] * factor[i] == pytest.approx(exact, abs=3e-3)  # the search stops within 0.1%
    offsets = face_offsets(p, t, direction * factor[:, None])
    assert offsets.min() >= 1 - 1e-9 and offsets.max() <= 1 + 3e-3  # every face moves the width
    along_smoothed = compensation_factors(p, t, groups, smoothed)
    lean = math.atan2(2 * (math.pi / 2) * math.cos(math.pi / 6), 2 * math.pi / 3)  # angle-weighted n from the cap
    assert along_smoothed[rim] == pytest.approx(1 / math.cos(lean), rel=1e-5)  # 1.64: what one factor needed
    assert factor[rim].max() < 1.54


def test_smooth_surfaces_keep_their_normal_and_spikes_their_clamp():
    positions, _, _, triangles = uv_sphere(1.0, 24, 32)
    smoothed, direction, factor, groups = mitred(positions, triangles)
    assert np.array_equal(direction, smoothed.astype(np.float64))  # faces within 11 degrees: nothing turns
    assert np.array_equal(factor, compensation_factors(positions, triangles, groups, smoothed))
    # a needle: four faces 2.9 degrees off its axis; the shortest push (1 / cos 87.1 = 20) is clamped
    tip, base = np.array([[0.0, 1.0, 0.0]]), np.array([[0.05, 0, 0.05], [0.05, 0, -0.05], [-0.05, 0, -0.05],
                                                         [-0.05, 0, 0.05]])
    p, n, _, t = split_flat(np.vstack([tip, base]), np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1],
                                                               [1, 3, 2], [1, 4, 3]]))
    smoothed, direction, factor, groups = mitred(p, t)
    apex = p[:, 1] == 1.0
    assert factor[apex] == pytest.approx(4.0) and direction[apex] == pytest.approx(np.tile([0, 1, 0], (4, 1)), abs=1e-6)
    assert face_offsets(p, t, direction * factor[:, None]).min() > 0.19  # 4 * cos 87.1: thinner only where clamped


@pytest.mark.parametrize("model", ["DamagedHelmet.glb", "LeePerrySmith.glb", "alien.glb", "Fox.glb"])
def test_real_models_every_face_gets_the_width_and_no_push_grows(models_dir, model):
    """Measured (largest 1 / cos along the smoothed normal -> the mitre's length, 99th percentile): DamagedHelmet
    4.00 -> 2.58, LeePerrySmith 2.06 -> 1.54, alien 4.00 -> 4.00 (max; 90th 3.91 -> 1.73), Fox 4.00 -> 2.63."""
    for prim in load(models_dir / model).primitives():
        p, t = prim.positions, prim.triangles
        smoothed, direction, factor, groups = mitred(p, t)
        before = compensation_factors(p, t, groups, smoothed)
        assert np.all(factor <= before) and np.all(factor >= 1.0)
        assert np.allclose(np.linalg.norm(direction, axis=1), 1.0)
        first = np.zeros(groups.max() + 1, dtype=np.int64)
        first[groups[::-1]] = np.arange(len(groups))[::-1]  # each position's first copy
        same = first[groups]  # every copy is pushed as that one: the hull stays closed
        assert np.array_equal(direction, direction[same]) and np.array_equal(factor, factor[same])
        offsets = face_offsets(p, t, direction * factor[:, None])
        live = np.abs(face_normals(p, t)).sum(axis=1) > 0
        short = offsets[live] < 1 - 1e-9
        assert np.all(factor[t[live]][short] == 4.0)  # a face gets less than the width only at the clamp


def test_morph_targets_get_the_push_of_their_own_shape(tmp_path):
    p, n, t = cube()
    delta = np.zeros_like(p)
    top = p[:, 1] > 0
    delta[top, 0] = -0.25 * p[top, 0]  # taper: the top corners no longer meet at right angles
    doc = new_document("compensate")
    add_mesh(doc, "Taper", {"POSITION": p, "NORMAL": n}, t, material=add_material(doc, "White"))
    prim = doc.primitives()[0]
    prim.json["targets"] = [{}]
    prim.set_target_attribute(0, "POSITION", delta.astype(np.float32))
    apply(doc, Options(compensate=True))
    doc.save(tmp_path / "taper.glb")
    prim = load(tmp_path / "taper.glb").primitives()[0]
    base, moved = prim.attribute("_OUTLINE_NORMAL"), prim.attribute("_OUTLINE_NORMAL") + prim.target_attribute(
        0, "_OUTLINE_NORMAL")
    for points, stored in ((p, base), (p + delta, moved)):
        _, direction, factor, _ = mitred(points.astype(np.float32), t)
        assert stored == pytest.approx(direction * factor[:, None], abs=1e-5)
        assert face_offsets(points, t, stored.astype(np.float64)).min() > 1 - 1e-5
    assert np.abs(moved - base)[top].max() > 0.1  # the morph really turns the corners


def test_compensated_bake_stores_the_length_and_refuses_unit_targets(tmp_path, capsys):
    p, n, t = cube()
    doc = new_document("compensate")
    add_mesh(doc, "Cube", {"POSITION": p, "NORMAL": n}, t, material=add_material(doc, "White"))
    source = tmp_path / "cube.glb"
    doc.save(source)
    out = tmp_path / "out.glb"
    assert main(["bake-outline-normals", str(source), "-o", str(out), "--compensate", "-q"]) == 0
    stored = load(out).primitives()[0].attribute("_OUTLINE_NORMAL")
    assert np.linalg.norm(stored, axis=1) == pytest.approx(np.full(24, math.sqrt(3)), rel=1e-6)
    again = tmp_path / "again.glb"
    assert main(["bake-outline-normals", str(out), "-o", str(again), "--compensate", "-q"]) == 0
    assert again.read_bytes() == out.read_bytes()
    for preset in ("liltoon", "unity-uv", "tangent"):
        assert main(["bake-outline-normals", str(source), "-o", str(tmp_path / "x.glb"), "--preset", preset,
                     "--compensate"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "compensate" in err[0] and not (tmp_path / "x.glb").exists()
    import validator

    reports = validator.validate_many([source, out])
    assert validator.new_issues(reports[source], reports[out]) == []
