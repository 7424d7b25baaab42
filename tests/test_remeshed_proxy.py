"""transfer-normals --proxy remeshed[:FACES]: a closed, smooth stand-in built from the selected part of the mesh.

Oracles: a sphere with a cap cut off (the proxy must be closed, near the sphere, with radial normals), border
edges counted here, the Khronos validator on --save-proxy's file, and the rendered LeePerrySmith face: shadow
islands counted as tests/test_transfer_normals.py does for the ellipsoid, against the original and `smoothed`.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
import trimesh
import validator
from test_transfer_normals import shadow_islands

from toonprep.errors import ToonprepError
from toonprep.geometry.remesh_proxy import border_edges, remeshed_proxy, weld_part
from toonprep.gltf import load
from toonprep_cli.main import main

pymeshlab = pytest.importorskip("pymeshlab", reason="the remeshed proxy needs the meshlab extra")


def cut_sphere(radius=2.0):
    """An icosphere (5120 triangles) without its top cap (y > 0.7 r): one big hole."""
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=radius)
    keep = sphere.vertices[sphere.faces].mean(axis=1)[:, 1] < 0.7 * radius
    return np.asarray(sphere.vertices), np.asarray(sphere.faces)[keep]


def test_proxy_of_an_open_sphere_is_closed_smooth_and_on_the_sphere():
    positions, triangles = cut_sphere()
    assert border_edges(triangles) > 0
    points, tris = remeshed_proxy(positions, triangles, faces=300)
    assert border_edges(tris) == 0
    assert 300 * 16 * 0.9 <= len(tris) <= 300 * 16  # decimated to FACES, then Loop-subdivided twice
    radius = np.linalg.norm(points, axis=1)
    below = points[:, 1] < 0.5 * 2.0  # away from the filled cap, the proxy hugs the sphere
    error = np.abs(radius[below] - 2.0) / 2.0  # Taubin smoothing does not shrink it
    assert np.median(error) < 0.02 and np.percentile(error, 98) < 0.08, np.percentile(error, [50, 98, 100])
    from toonprep.geometry.normals import vertex_normals

    normals = vertex_normals(points, tris).astype(np.float64)
    radial = points / radius[:, None]
    angle = np.degrees(np.arccos(np.clip(np.sum(normals * radial, axis=1), -1, 1)))
    assert np.median(angle[below]) < 5.0 and np.percentile(angle[below], 90) < 12.0


def test_weld_part_joins_split_vertices_and_drops_repeats():
    positions, triangles = cut_sphere()
    split = positions[triangles.reshape(-1)]  # every corner its own vertex
    tris = np.arange(len(split)).reshape(-1, 3)
    tris = np.concatenate([tris, tris[:5, [1, 2, 0]], [[0, 0, 1]]])  # repeats (rotated) and a degenerate one
    points, welded = weld_part(split, tris)
    assert len(welded) == len(triangles) and len(points) == len(np.unique(triangles))
    assert border_edges(welded) == border_edges(triangles)


def test_bad_face_counts_and_missing_pymeshlab(monkeypatch):
    positions, triangles = cut_sphere()
    with pytest.raises(ToonprepError, match="at least 20 faces"):
        remeshed_proxy(positions, triangles, faces=5)
    monkeypatch.setitem(sys.modules, "pymeshlab", None)  # what an environment without the extra gives
    with pytest.raises(ToonprepError, match=r"pip install 'toonprep\[meshlab\]'"):
        remeshed_proxy(positions, triangles)


@pytest.fixture(scope="module")
def head(models_dir, tmp_path_factory):
    """LeePerrySmith.glb with the test_transfer_normals head mask (_MASK: y / 0.6 clipped)."""
    doc = load(models_dir / "LeePerrySmith.glb")
    prim = doc.primitives()[0]
    prim.set_attribute("_MASK", np.clip(prim.positions[:, 1] / 0.6, 0.0, 1.0).astype(np.float32))
    path = tmp_path_factory.mktemp("head") / "head.glb"
    doc.save(path)
    return path


def _transfer(head, out, proxy, *extra):
    return main(["transfer-normals", str(head), "-o", str(out), "-q", "--proxy", proxy, "--mask", "_MASK",
                 "--mask-threshold", "0.5", "--falloff", "0.8", *extra])


def test_save_proxy_writes_a_closed_valid_mesh(head, tmp_path, capsys):
    out, proxy = tmp_path / "out.glb", tmp_path / "proxy.glb"
    assert _transfer(head, out, "remeshed:600", "--save-proxy", str(proxy), "--json") == 0
    saved = load(proxy).primitives()
    assert len(saved) == 1 and border_edges(saved[0].triangles) == 0
    assert 600 * 16 * 0.9 <= len(saved[0].triangles) <= 600 * 16
    reports = validator.validate_many([proxy, out, head])
    assert validator.problems(reports[proxy]) == {}
    assert validator.new_issues(reports[head], reports[out]) == []
    # the saved proxy is the one the transfer used: a mesh: transfer from it gives the same normals (up to the
    # file's float32 positions and normals)
    again = tmp_path / "again.glb"
    assert _transfer(head, again, f"mesh:{proxy}") == 0
    np.testing.assert_allclose(load(again).primitives()[0].normals, load(out).primitives()[0].normals, atol=5e-4)


@pytest.mark.parametrize("argv, message", [
    (["--proxy", "remeshed:abc"], "remeshed or remeshed:FACES"),
    (["--proxy", "remeshed:5"], "at least 20 faces"),
    (["--proxy", "remeshed", "--save-proxy", "p.obj"], "--save-proxy must end in .glb or .gltf"),
    (["--proxy", "ellipsoid", "--save-proxy", "p.glb"], "--save-proxy needs a mesh, smoothed or remeshed proxy"),
])
def test_bad_options_one_line_no_output(head, tmp_path, capsys, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    assert main(["transfer-normals", str(head), "-o", str(tmp_path / "out.glb"), *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and err.startswith("toonprep: error: ")
    assert list(tmp_path.iterdir()) == []


def test_remeshed_proxy_gives_the_face_fewer_shadow_islands_than_smoothed(head, tmp_path, renderer):
    from toonprep.preview.camera import orbit_camera
    from toonprep.preview.renderer import RenderOptions
    from toonprep.preview.scene import draw_items

    paths = {"original": head}
    for proxy in ("smoothed", "remeshed"):
        paths[proxy] = tmp_path / f"{proxy}.glb"
        assert _transfer(head, paths[proxy], proxy) == 0
    counts = {name: [] for name in paths}
    for light in ((-0.6, 0.5, 0.6), (0.6, 0.5, 0.6), (-0.9, 0.2, 0.3), (0.5, 0.9, 0.2)):
        options = RenderOptions(size=(384, 384), samples=0, outlines=(), background=(0, 1, 0, 1),
                                light_direction=light)
        for name, path in paths.items():
            scene = renderer.upload(draw_items(load(path), outline="none").items)
            try:
                image = renderer.render(scene, orbit_camera(scene.center, scene.radius, 20, 5), options)
            finally:
                scene.release()
            background = (image[..., 0] == 0) & (image[..., 1] == 255) & (image[..., 2] == 0)
            rows = np.flatnonzero((~background).any(axis=1))
            face = ~background
            face[rows[0] + int(0.55 * (rows[-1] - rows[0])):] = False
            counts[name].append(shadow_islands(image, face))
    total = {name: sum(values) for name, values in counts.items()}
    assert total["remeshed"] * 1.5 <= min(total["original"], total["smoothed"]), counts
