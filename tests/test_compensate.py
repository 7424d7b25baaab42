"""bake-outline-normals --compensate, measured in the previewer: the hull of a cube and of a hexagonal prism against
the solid whose every face is moved out by the width (the constant-width outline, rendered as a plain surface with
the same camera). Thickness is counted in pixels along scanlines through the centre, on both sides, in a face-on,
an edge-on and a corner-on view."""

from __future__ import annotations

import math

import numpy as np
import pytest

from toonprep.geometry.hull_width import compensation_factors
from toonprep.geometry.normals import outline_normals
from toonprep.geometry.shapes import closed_cylinder, split_box, split_flat
from toonprep.geometry.weld import weld_positions
from toonprep.gltf import load
from toonprep.gltf.build import add_material, add_mesh, new_document
from toonprep.preview.camera import orbit_camera
from toonprep.preview.renderer import DrawItem, RenderOptions
from toonprep.preview.scene import draw_items
from toonprep.steps.bake_outline_normals import Options, apply
from toonprep_cli.main import main

WIDTH = 0.08  # world units
SIZE = (512, 512)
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
        assert min(want) >= 8, want  # enough pixels to measure 10%
        ratios[name] = [g / w for g, w in zip(got, want, strict=True)]
    return ratios


def test_cube_hull_keeps_its_width_with_compensation(renderer, tmp_path):
    p, n, t = cube()
    grown = split_box((1 + 2 * WIDTH,) * 3)
    solid = (grown[0].astype(np.float32), grown[3].astype(np.uint32), grown[1].astype(np.float32))
    with_it = measured(renderer, tmp_path, (p, n, t), solid, True)
    without = measured(renderer, tmp_path, (p, n, t), solid, False)
    for view in VIEWS:  # faces, edges and corners on the silhouette
        assert all(abs(r - 1) <= 0.10 for r in with_it[view]), (view, with_it[view])
        assert all(r < 0.8 for r in without[view]), (view, without[view])  # 1 / sqrt(3) = 0.58 of it


def test_hexagonal_prism(renderer, tmp_path):
    """Corners of three faces that lean differently: the largest 1/cos gives the cap exactly the width and the
    sides ~12% more (1.64 * 0.686 = 1.125: the factor is one number for faces leaning by 52 and 47 degrees);
    without compensation every face gets 0.61..0.69 of it."""
    apothem, height = 0.45, 0.9
    shape = hex_prism(apothem, height)
    grown_p, grown_t = closed_cylinder((apothem + WIDTH) / math.cos(math.pi / 6), height + 2 * WIDTH, segments=6)
    gp, gn, _, gt = split_flat(grown_p - [0.0, height / 2 + WIDTH, 0.0], grown_t)
    solid = (gp.astype(np.float32), gt.astype(np.uint32), gn.astype(np.float32))
    with_it = measured(renderer, tmp_path, shape, solid, True)
    without = measured(renderer, tmp_path, shape, solid, False)
    for view in VIEWS:  # measured: caps (up, down) 1.03-1.04, sides (left, right) 1.09-1.13
        sides, caps = with_it[view][:2], with_it[view][2:]
        assert all(abs(r - 1) <= 0.10 for r in caps), (view, with_it[view])
        assert all(1.0 <= r <= 1.16 for r in sides), (view, with_it[view])
        assert all(r < 0.75 for r in without[view]), (view, without[view])


def test_factors_of_a_cube_and_a_prism_are_the_analytic_values():
    p, n, t = cube()
    groups, _ = weld_positions(p, 0.0)
    factors = compensation_factors(p, t, groups, outline_normals(p, t, groups))
    assert factors == pytest.approx(np.full(len(p), math.sqrt(3)))  # 1 / cos 54.7 deg
    p, n, t = hex_prism()
    groups, _ = weld_positions(p, 0.0)
    o = outline_normals(p, t, groups)
    factors = compensation_factors(p, t, groups, o)
    rim = np.abs(np.abs(p[:, 1]) - 0.45) < 1e-6
    rim &= np.linalg.norm(p[:, [0, 2]], axis=1) > 0.1
    lean = math.atan2(2 * (math.pi / 2) * math.cos(math.pi / 6), 2 * math.pi / 3)  # angle-weighted n from the cap
    assert factors[rim] == pytest.approx(1 / math.cos(lean), rel=1e-5)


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
