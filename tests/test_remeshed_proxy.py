"""transfer-normals --proxy remeshed[:FACES]: a closed, smooth stand-in built from the selected part of the mesh.

Oracles: a sphere with a cap cut off (the proxy must be closed, near the sphere, with radial normals), border
edges and pieces counted here, the Khronos validator on --save-proxy's file, and the rendered LeePerrySmith face,
measured by the shadow-island and form metrics defined below (the numbers in docs/commands/transfer-normals.md).
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
import trimesh
import validator
from scipy import ndimage

from toonprep.errors import ToonprepError
from toonprep.geometry.remesh_proxy import border_edges, piece_sizes, remeshed_proxy, weld_part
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


def face_mask(positions):
    """_MASK of the LeePerrySmith head: >= 0.5 from under the chin (y = -0.7) up, so the whole face is selected;
    the neck below is the falloff ring."""
    return np.clip((positions[:, 1] + 1.3) / 1.2, 0.0, 1.0).astype(np.float32)


@pytest.fixture(scope="module")
def head(models_dir, tmp_path_factory):
    """LeePerrySmith.glb with :func:`face_mask` as _MASK."""
    doc = load(models_dir / "LeePerrySmith.glb")
    prim = doc.primitives()[0]
    prim.set_attribute("_MASK", face_mask(prim.positions))
    path = tmp_path_factory.mktemp("head") / "head.glb"
    doc.save(path)
    return path


def _transfer(head, out, proxy, *extra):
    return main(["transfer-normals", str(head), "-o", str(out), "-q", "--proxy", proxy, "--mask", "_MASK",
                 "--mask-threshold", "0.5", "--falloff", "0.5", *extra])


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


@pytest.mark.parametrize("proxy, builder", [("remeshed:300", "remeshed_proxy"), ("smoothed:20", "smoothed_proxy")])
def test_save_proxy_builds_the_proxy_once_and_changes_no_output_byte(proxy, builder, head, tmp_path, monkeypatch):
    """--save-proxy saves the proxy the transfer built (it used to build it a second time, as long again): the
    proxy's builder runs once, and the output is byte for byte the output without --save-proxy."""
    import toonprep.steps.transfer_normals as step

    plain, saving, saved = tmp_path / "plain.glb", tmp_path / "saving.glb", tmp_path / "proxy.glb"
    assert _transfer(head, plain, proxy) == 0
    real, calls = getattr(step, builder), []
    monkeypatch.setattr(step, builder, lambda *a, **k: calls.append(1) or real(*a, **k))  # counts, then builds
    assert _transfer(head, saving, proxy, "--save-proxy", str(saved)) == 0
    assert len(calls) == 1
    assert saving.read_bytes() == plain.read_bytes() and len(load(saved).primitives()) == 1


def test_save_proxy_and_output_are_written_together_and_never_one_file(head, tmp_path, capsys):
    """-o and --save-proxy naming one file: one line naming both, nothing written (the proxy used to replace the
    output after it was written)."""
    out = tmp_path / "out.glb"
    assert _transfer(head, out, "smoothed:5", "--save-proxy", str(out)) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"toonprep: error: --save-proxy and the glTF output name the same file {str(out)!r}: give each output its "
        "own path"]
    assert list(tmp_path.iterdir()) == []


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


def test_proxy_covers_the_falloff_ring(models_dir, tmp_path):
    """A mask that ends at the mouth (y = 0.3) with a falloff of 0.8: the proxy is made from the falloff ring too,
    so the ring's vertices, which the transfer moves too, are near the proxy surface (a proxy of the selection
    alone closed its cut under the lips, up to 0.65 away from the chin it then shaded)."""
    from toonprep.geometry.transfer import MeshProxy
    from toonprep.steps import selection, transfer_normals

    doc = load(models_dir / "LeePerrySmith.glb")
    prim = doc.primitives()[0]
    prim.set_attribute("_MASK", np.clip(prim.positions[:, 1] / 0.6, 0.0, 1.0).astype(np.float32))
    head = tmp_path / "head.glb"
    doc.save(head)
    options = transfer_normals.Options(proxy="remeshed", mask="_MASK", mask_threshold=0.5, falloff=0.8)
    target = selection.prepare(load(head), transfer_normals.NAME, options, "object")[0]
    ring = target.points[(target.weight > 0.0) & ~target.selected]
    assert ring[:, 1].min() < 0.3 - 0.5  # the ring reaches well below the selection
    out, saved = tmp_path / "out.glb", tmp_path / "proxy.glb"
    assert main(["transfer-normals", str(head), "-o", str(out), "-q", "--proxy", "remeshed", "--mask", "_MASK",
                 "--mask-threshold", "0.5", "--falloff", "0.8", "--save-proxy", str(saved)]) == 0
    proxy = load(saved).primitives()[0]
    mesh = MeshProxy.build(proxy.positions, proxy.triangles, proxy.normals)
    _, _, distance = mesh.closest(ring)  # 0.65 at most from a proxy of the selection alone, 0.45 for a tenth
    assert np.percentile(distance, 90) < 0.15 and distance.max() < 0.2, np.percentile(distance, [50, 90, 100])


def test_proxy_is_reproducible_and_one_piece(models_dir):
    """Two runs give the same proxy (MeshLab's clustering, which the 17,684-triangle head goes through, orders its
    output differently each run), and slivers pinched off by the collapse are dropped (Loop subdivision refuses
    or crashes on them)."""
    prim = load(models_dir / "LeePerrySmith.glb").primitives()[0]
    positions, triangles = prim.positions.astype(np.float64), prim.triangles.astype(np.int64)
    assert len(triangles) > 32 * 500  # the clustering path
    first = remeshed_proxy(positions, triangles)
    for _ in range(2):
        again = remeshed_proxy(positions, triangles)
        np.testing.assert_array_equal(first[0], again[0])
        np.testing.assert_array_equal(first[1], again[1])
    assert border_edges(first[1]) == 0 and len(piece_sizes(first[1])) == 1


def test_small_pieces_are_dropped():
    big = trimesh.creation.icosphere(subdivisions=4, radius=2.0)
    small = trimesh.creation.icosphere(subdivisions=1, radius=0.05)  # 80 triangles, far from the big one
    positions = np.concatenate([big.vertices, small.vertices + (5.0, 0.0, 0.0)])
    triangles = np.concatenate([big.faces, small.faces + len(big.vertices)])
    assert sorted(piece_sizes(triangles)) == [80, 5120]
    points, tris = remeshed_proxy(positions, triangles, faces=400)
    assert len(piece_sizes(tris)) == 1 and border_edges(tris) == 0
    assert np.linalg.norm(points, axis=1).max() < 2.1  # the small sphere is gone


# --- the shadow-island and form metrics on the rendered face ----------------------------------------------------
#
# Renders: the previewer's toon shader (3 bands, ambient 0.12), no outline, no antialiasing, 768x768, camera at
# azimuth 20, elevation 5, auto-framed on the whole bust; five lights. Regions are sets of LeePerrySmith vertices,
# turned into pixel masks by rendering the model with NORMAL = the light direction on the region and its opposite
# elsewhere (the region is what comes out in the top band).
#
# * shadow island: a connected (8-neighbour) region of one shade, anywhere on the model, of at least 8 pixels and
#   less than 1% of the face region's pixels, counted in the region that holds its centroid. The bands' big
#   shapes are larger than that; what is smaller is a spot, a sliver or a wrinkle's line.
# * form error: the mean absolute difference, over the region, of the grey images blurred with a Gaussian of
#   6 pixels, against the render with the mesh's own normals: how far the big-scale shading (the nose's shadow
#   side, the brow, the cheekbones) moved. 0 for the original normals; an egg gets a large one.

LIGHTS = ((-0.6, 0.5, 0.6), (0.6, 0.5, 0.6), (0.0, 0.3, 1.0), (-0.9, 0.2, 0.3), (0.5, 0.9, 0.2))
SIZE = 768
NOSE_X = -0.088  # LeePerrySmith's nose tip is at (-0.088, 1.10, 2.59)
REGIONS = {
    "face": lambda p: (p[:, 1] >= -0.7) & (p[:, 2] >= 0.5),
    "nose": lambda p: (np.abs(p[:, 0] - NOSE_X) < 0.45) & (p[:, 1] > 0.75) & (p[:, 1] < 2.0) & (p[:, 2] >= 1.6),
    "cheeks": lambda p: ((np.abs(p[:, 0] - NOSE_X) > 0.55) & (np.abs(p[:, 0] - NOSE_X) < 1.5) & (p[:, 1] > 0.5)
                         & (p[:, 1] < 1.6) & (p[:, 2] >= 0.8)),
}


def render(renderer, doc, light):
    from toonprep.preview.camera import orbit_camera
    from toonprep.preview.renderer import RenderOptions
    from toonprep.preview.scene import draw_items

    options = RenderOptions(size=(SIZE, SIZE), samples=0, outlines=(), background=(0, 1, 0, 1),
                            light_direction=light)
    scene = renderer.upload(draw_items(doc, outline="none").items)
    try:
        return renderer.render(scene, orbit_camera(scene.center, scene.radius, 20, 5), options)
    finally:
        scene.release()


def model_pixels(image):
    return ~((image[..., 0] == 0) & (image[..., 1] == 255) & (image[..., 2] == 0))


def region_pixels(renderer, path, inside):
    doc = load(path)
    prim = doc.primitives()[0]
    toward = np.array([0.0, 0.0, 1.0], dtype=np.float32)
    prim.set_attribute("NORMAL", np.where(inside(prim.positions)[:, None], toward, -toward).astype(np.float32))
    image = render(renderer, doc, (0.0, 0.0, 1.0))
    grey = image[..., :3].astype(np.int32).sum(axis=2)
    model = model_pixels(image)
    return model & (grey == grey[model].max())


def islands(image, regions, limit):
    """{region: shadow islands whose centroid lies in it} for one image (metric above)."""
    grey = image[..., :3].astype(np.int32).sum(axis=2)
    model = model_pixels(image)
    counts = dict.fromkeys(regions, 0)
    for shade in np.unique(grey[model]):
        labels, _ = ndimage.label(model & (grey == shade), structure=np.ones((3, 3)))
        sizes = np.bincount(labels.ravel())
        small = np.flatnonzero((sizes >= 8) & (sizes < limit))
        small = small[small > 0]
        if small.size == 0:
            continue
        rows, cols = np.indices(grey.shape)
        centre = (np.rint(ndimage.mean(rows, labels, small)).astype(int),
                  np.rint(ndimage.mean(cols, labels, small)).astype(int))
        for name, pixels in regions.items():
            counts[name] += int(pixels[centre].sum())
    return counts


def blurred(image):
    return ndimage.gaussian_filter(image[..., :3].astype(np.float64).mean(axis=2), 6.0)


def face_metrics(renderer, paths):
    """{proxy: {"islands": {region: n}, "form": {region: error}}} summed (islands) or averaged (form) over LIGHTS."""
    regions = {name: region_pixels(renderer, paths["original"], inside) for name, inside in REGIONS.items()}
    limit = 0.01 * regions["face"].sum()
    images = {name: [render(renderer, load(path), light) for light in LIGHTS] for name, path in paths.items()}
    reference = [blurred(image) for image in images["original"]]
    metrics = {}
    for name, shots in images.items():
        per_light = [islands(image, regions, limit) for image in shots]
        form = {region: float(np.mean([np.abs(blurred(image) - ref)[pixels].mean()
                                       for image, ref in zip(shots, reference, strict=True)]))
                for region, pixels in regions.items()}
        metrics[name] = {"islands": {region: sum(c[region] for c in per_light) for region in regions}, "form": form}
    return metrics


def test_remeshed_proxy_is_the_clean_one_that_keeps_the_forms(head, tmp_path, renderer):
    """The claim of docs/commands/transfer-normals.md, measured on LeePerrySmith's face: the remeshed proxy has
    the fewest islands on the cheeks (as few as the ellipsoid) and about half the islands of the original and
    `smoothed` over the face, while its nose and cheeks keep their big-scale shading (form error at most 60% and
    40% of the ellipsoid's). The ellipsoid keeps the fewest islands over the whole face: it has no forms."""
    paths = {"original": head}
    for proxy in ("smoothed", "ellipsoid", "remeshed"):
        paths[proxy] = tmp_path / f"{proxy}.glb"
        assert _transfer(head, paths[proxy], proxy) == 0
    metrics = face_metrics(renderer, paths)
    isl = {name: m["islands"] for name, m in metrics.items()}
    form = {name: m["form"] for name, m in metrics.items()}
    assert isl["remeshed"]["cheeks"] == min(i["cheeks"] for i in isl.values()), isl
    assert isl["remeshed"]["cheeks"] < min(isl["original"]["cheeks"], isl["smoothed"]["cheeks"]), isl
    assert isl["remeshed"]["face"] <= 0.6 * min(isl["original"]["face"], isl["smoothed"]["face"]), isl
    assert isl["ellipsoid"]["face"] < isl["remeshed"]["face"], isl
    assert form["remeshed"]["nose"] <= 0.6 * form["ellipsoid"]["nose"], form
    assert form["remeshed"]["cheeks"] <= 0.4 * form["ellipsoid"]["cheeks"], form
    assert form["smoothed"]["face"] < form["remeshed"]["face"] < form["ellipsoid"]["face"], form


def test_one_proxy_per_mesh_from_all_its_primitives(models_dir, tmp_path, capsys):
    """alien.glb: 6 meshes of 3 material pieces each, some of 2 triangles (per primitive, the remeshed proxy
    refused the whole file). One closed proxy per mesh, made from all its pieces, so each piece's vertices lie on
    it and every piece is shaded from it; the output and the proxy file pass the Khronos validator."""
    import json

    from toonprep.geometry.transfer import MeshProxy

    source, out, saved = models_dir / "alien.glb", tmp_path / "out.glb", tmp_path / "proxy.glb"
    assert main(["transfer-normals", str(source), "-o", str(out), "--proxy", "remeshed", "--save-proxy",
                 str(saved), "--json"]) == 0
    captured = capsys.readouterr()
    assert "warning" not in captured.err
    rows = json.loads(captured.out)["primitives"]
    assert len(rows) == 18 and all(row["changed"] > 0 and "skipped" not in row for row in rows)
    before, proxies = load(source), load(saved).primitives()
    assert len(proxies) == len(before.json["meshes"]) == 6
    for proxy, mesh_index in zip(proxies, range(6), strict=True):
        assert border_edges(proxy.triangles) == 0
        mesh = MeshProxy.build(proxy.positions, proxy.triangles, proxy.normals)
        pieces = [p for p in before.primitives() if p.mesh_index == mesh_index]
        assert len(pieces) == 3
        size = np.ptp(np.concatenate([p.positions for p in pieces]), axis=0).max()
        for piece in pieces:  # Loop subdivision rounds the boxes off: up to 0.22 of the mesh's size inside a
            # corner; a proxy of the biggest piece alone is up to 0.53 away from the other pieces
            _, _, distance = mesh.closest(piece.positions.astype(np.float64))
            assert distance.max() < 0.25 * size, (piece.label, distance.max() / size)
    reports = validator.validate_many([saved, out, source])
    assert validator.problems(reports[saved]) == {}
    assert validator.new_issues(reports[source], reports[out]) == []


def test_a_mesh_too_small_for_a_proxy_keeps_its_normals_with_a_warning(models_dir, tmp_path, capsys):
    """Only the 2-triangle piece of alien's head selected: no proxy can be made of it. The file is still written,
    that piece keeps its normals (bit for bit), its report row says why, and one warning names it."""
    import json

    source, out = models_dir / "alien.glb", tmp_path / "out.glb"
    assert main(["transfer-normals", str(source), "-o", str(out), "--proxy", "remeshed", "--mesh", "Mesh head",
                 "--primitive", "1", "--json"]) == 0
    captured = capsys.readouterr()
    warning = [line for line in captured.err.splitlines() if line.startswith("toonprep: warning: ")]
    assert len(warning) == 1 and "mesh 3 'Mesh head' primitive 1 (2 selected triangles in the mesh)" in warning[0]
    (row,) = json.loads(captured.out)["primitives"]
    assert row["changed"] == 0 and row["beyond_max_distance"] == 0 and row["skipped"].startswith("2 selected")
    piece = next(p for p in load(out).primitives() if p.label == "mesh 3 'Mesh head' primitive 1")
    original = next(p for p in load(source).primitives() if p.label == piece.label)
    assert piece.normals.tobytes() == original.normals.tobytes()
    reports = validator.validate_many([out, source])
    assert validator.new_issues(reports[source], reports[out]) == []


def test_skipped_meshes_with_save_proxy(models_dir, tmp_path, capsys):
    """``--primitive 1`` on alien: primitive 1 of each of the 6 meshes; the head's has 2 triangles. The 5 others get
    a proxy each and are saved, the warning comes once (not again for --save-proxy); with only the head's piece
    selected there is no proxy to save: one error line, nothing written."""
    source, out, saved = models_dir / "alien.glb", tmp_path / "out.glb", tmp_path / "proxy.glb"
    assert main(["transfer-normals", str(source), "-o", str(out), "--proxy", "remeshed", "--primitive", "1",
                 "--save-proxy", str(saved)]) == 0
    err = capsys.readouterr().err
    assert err.count("toonprep: warning: ") == 1 and "mesh 3 'Mesh head' primitive 1 (2 selected" in err, err
    proxies = load(saved).primitives()
    assert len(proxies) == 5 and all(border_edges(p.triangles) == 0 for p in proxies)
    assert sorted(load(saved).json["meshes"][p.mesh_index]["name"] for p in proxies) == sorted(
        f"proxy mesh {i} {name!r}" for i, name in enumerate(["Mesh armLeft", "Mesh armRight", "Mesh body",
                                                               "Mesh head", "Mesh legLeft", "Mesh legRight"])
        if i != 3)
    reports = validator.validate_many([saved, out, source])
    assert validator.problems(reports[saved]) == {}
    assert validator.new_issues(reports[source], reports[out]) == []
    nothing = tmp_path / "none"
    nothing.mkdir()
    assert main(["transfer-normals", str(source), "-o", str(nothing / "out.glb"), "--proxy", "remeshed", "--mesh",
                 "Mesh head", "--primitive", "1", "--save-proxy", str(nothing / "proxy.glb")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("toonprep: error: no selected mesh has enough triangles") and err.count("\n") == 1
    assert list(nothing.iterdir()) == []
