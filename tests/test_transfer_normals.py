"""transfer-normals: proxies on documents against analytic normals, selection, masks, reruns, spaces, the CLI, the
corpus through the validator, and the rendered face (shadow islands) before and after an ellipsoid transfer."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
import validator
from conftest import MODELS
from meshes import split_cube
from scipy import ndimage

from toonprep.errors import ToonprepError
from toonprep.gltf import load
from toonprep.gltf.build import add_material, add_mesh, new_document
from toonprep.steps import edit_normals, transfer_normals
from toonprep.steps.transfer_normals import Options
from toonprep_cli.main import main

RNG = np.random.default_rng(3)


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def sphere_mesh(subdivisions=3, offset=(0.0, 0.0, 0.0), noise=0.03):
    mesh = trimesh.creation.icosphere(subdivisions)
    positions = np.asarray(mesh.vertices) * (1 + RNG.normal(scale=noise, size=(len(mesh.vertices), 1))) + offset
    return positions.astype(np.float32), np.asarray(mesh.faces)


def document(*meshes, colors=None):
    """A document with one node per (name, positions, triangles[, material]); NORMAL random, COLOR_0 optional."""
    doc = new_document("test")
    for i, (name, positions, triangles, *material) in enumerate(meshes):
        attributes = {"POSITION": positions, "NORMAL": unit(RNG.normal(size=positions.shape)).astype(np.float32)}
        if colors is not None:
            attributes["COLOR_0"] = colors[i]
        add_mesh(doc, name, attributes, triangles, material=add_material(doc, material[0]) if material else None)
    return doc


def normals_of(doc, mesh=0):
    return doc.read_accessor(doc.json["meshes"][mesh]["primitives"][0]["attributes"]["NORMAL"])


def test_sphere_proxy_gives_radial_normals():
    positions, triangles = sphere_mesh(offset=(0.3, -0.2, 0.1))
    doc = document(("Ball", positions, triangles))
    report = transfer_normals.apply(doc, Options(proxy="sphere", center=(0.2, -0.1, 0.0), radius=0.8))
    np.testing.assert_allclose(normals_of(doc), unit(positions - [0.2, -0.1, 0.0]), atol=1e-6)
    assert report["totals"]["changed"] == len(positions) and report["proxy"]["fitted"] is False


def test_ellipsoid_normals_are_the_gradient_at_the_closest_point():
    positions, triangles = sphere_mesh(subdivisions=2)
    positions = positions * np.float32([1.4, 0.8, 1.1])
    doc = document(("Head", positions, triangles))
    center, radii = np.array([0.05, 0.0, -0.1]), np.array([1.2, 0.9, 0.7])
    transfer_normals.apply(doc, Options(proxy="ellipsoid", center=tuple(center), radii=tuple(radii),
                                        rotation=(0.0, 0.0, 30.0)))
    normals = normals_of(doc).astype(np.float64)
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    rotation = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])

    def level(points):
        return np.square(((points - center) @ rotation) / radii).sum(axis=-1) - 1.0

    # Walk from each vertex along its new normal to the nearest crossing of the surface (sampled, then bisection)
    # and check that the surface's gradient there is that normal: the closest point lies on the normal line.
    p = positions.astype(np.float64)
    steps = np.linspace(-3.0, 3.0, 6001)
    values = np.sign(level(p[:, None] - steps[None, :, None] * normals[:, None]))
    change = values[:, 1:] != values[:, :-1]
    nearest = np.argmin(np.where(change, np.abs(steps[:-1] + 5e-4), np.inf), axis=1)
    assert change[np.arange(len(p)), nearest].all()
    lo, hi = steps[nearest], steps[nearest + 1]
    sign_lo = np.sign(level(p - lo[:, None] * normals))
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        same = np.sign(level(p - mid[:, None] * normals)) == sign_lo
        lo, hi = np.where(same, mid, lo), np.where(same, hi, mid)
    q = p - lo[:, None] * normals
    gradient = unit(((q - center) @ rotation / radii**2) @ rotation.T)
    np.testing.assert_allclose(gradient, normals, atol=2e-6)


def test_mask_zero_is_bit_identical_and_threshold_invert():
    positions, triangles = sphere_mesh()
    colors = np.ones((len(positions), 4), np.float32)
    colors[:, 0] = (positions[:, 1] > 0).astype(np.float32) * RNG.uniform(0.2, 1.0, len(positions))
    doc = document(("Ball", positions, triangles), colors=[colors])
    before = normals_of(doc).copy()
    transfer_normals.apply(doc, Options(proxy="sphere", center=(0, 0, 0), radius=1.0, mask="color.r"))
    after = normals_of(doc)
    zero = colors[:, 0] == 0
    assert after[zero].tobytes() == before[zero].tobytes()
    assert (after[~zero] != before[~zero]).any(axis=1).all()
    doc = document(("Ball", positions, triangles), colors=[colors])
    before = normals_of(doc).copy()
    transfer_normals.apply(doc, Options(proxy="sphere", center=(0, 0, 0), radius=1.0, mask="color.r",
                                        mask_invert=True, mask_threshold=0.9))
    untouched = (1 - colors[:, 0]) < 0.9
    assert normals_of(doc)[untouched].tobytes() == before[untouched].tobytes()
    np.testing.assert_allclose(normals_of(doc)[~untouched], unit(positions[~untouched]), atol=1e-6)


def test_primitive_filters_and_unknown_names():
    ball, ball_triangles = sphere_mesh(subdivisions=1)
    doc = document(("Head", ball, ball_triangles, "Skin"), ("Body", ball + 3, ball_triangles, "Cloth"))
    body_before = normals_of(doc, 1).copy()
    transfer_normals.apply(doc, Options(proxy="sphere", center=(0, 0, 0), radius=1, mesh=("Head",)))
    assert normals_of(doc, 1).tobytes() == body_before.tobytes()
    np.testing.assert_allclose(normals_of(doc, 0), unit(ball), atol=1e-6)
    doc = document(("Head", ball, ball_triangles, "Skin"), ("Body", ball + 3, ball_triangles, "Cloth"))
    transfer_normals.apply(doc, Options(proxy="sphere", center=(3, 3, 3), radius=1, material=("Cloth",)))
    np.testing.assert_allclose(normals_of(doc, 1), unit(ball), atol=1e-6)
    for bad in (Options(mesh=("Nope",)), Options(material=("Nope",)), Options(primitive=(5,)),
                Options(proxy="cone"), Options(proxy="smoothed:x"), Options(mix="multiply"),
                Options(factor=2.0), Options(mask="color.q"), Options(mask="joint:Nope"), Options(mask="_NOPE"),
                Options(proxy="sphere", mapping="nearest-vertex"), Options(proxy="mesh:/no/such/file.glb")):
        with pytest.raises(ToonprepError):
            transfer_normals.apply(document(("Head", ball, ball_triangles, "Skin")), bad)


def test_rerun_replaces_and_restores(tmp_path):
    ball, triangles = sphere_mesh(subdivisions=2)
    doc = document(("Head", ball, triangles), ("Body", ball + 3, triangles))
    original = tmp_path / "original.glb"
    doc.save(original)
    options = Options(proxy="sphere", center=(0, 0, 0), radius=1, mix="blend", factor=0.5)
    once, twice = tmp_path / "once.glb", tmp_path / "twice.glb"
    for source, target in ((original, once), (once, twice)):
        doc = load(source)
        transfer_normals.apply(doc, options)
        doc.save(target)
    assert once.read_bytes() == twice.read_bytes()  # a rerun starts from the same base: no stacking
    # Now select only the body: the head gets its original NORMAL back, with no trace of the run.
    doc = load(twice)
    report = transfer_normals.apply(doc, Options(proxy="sphere", center=(3, 3, 3), radius=1, mesh=("Body",)))
    assert report["primitives"][0].get("restored") is True
    head = doc.json["meshes"][0]["primitives"][0]
    assert "extras" not in head
    assert normals_of(doc).tobytes() == normals_of(load(original)).tobytes()


def test_a_rerun_keeps_the_later_normal_steps_on_top(tmp_path):
    ball, triangles = sphere_mesh(subdivisions=1)
    source = tmp_path / "ball.glb"
    document(("Head", ball, triangles)).save(source)
    doc = load(source)
    transfer = Options(proxy="sphere", center=(0, 0, 0), radius=1, factor=0.5)
    edit = edit_normals.Options(operation="align", axis=(0, 1, 0), factor=0.5)
    transfer_normals.apply(doc, transfer)
    edit_normals.apply(doc, edit)
    pipeline_once = normals_of(doc).copy()
    entries = doc.json["meshes"][0]["primitives"][0]["extras"]["toonprep"]
    assert entries["transfer-normals"]["layer"] < entries["edit-normals"]["layer"]
    transfer_normals.apply(doc, transfer)  # same result below: the edit above is kept bit for bit
    assert set(entries) == {"transfer-normals", "edit-normals"}
    assert normals_of(doc).tobytes() == pipeline_once.tobytes()
    edit_normals.apply(doc, edit)  # and an edit rerun does not stack either
    assert normals_of(doc).tobytes() == pipeline_once.tobytes()
    # A weaker transfer underneath: the edit stays on top, its change carried onto the new normals.
    transfer_normals.apply(doc, Options(proxy="sphere", center=(0, 0, 0), radius=1, factor=0.25))
    assert set(entries) == {"transfer-normals", "edit-normals"}
    edit_normals.apply(doc, edit)  # recomputing the edit on the new base gives the same as a fresh pipeline
    fresh = load(source)
    transfer_normals.apply(fresh, Options(proxy="sphere", center=(0, 0, 0), radius=1, factor=0.25))
    edit_normals.apply(fresh, edit)
    assert normals_of(doc).tobytes() == normals_of(fresh).tobytes()


def test_fitted_ellipsoid_and_reported_parameters():
    radii = np.array([0.9, 0.6, 0.4])
    positions, triangles = sphere_mesh(subdivisions=3, noise=0.0)
    positions = (positions * radii + [0.1, 0.2, 0.3]).astype(np.float32)
    doc = document(("Head", positions, triangles))
    report = transfer_normals.apply(doc, Options(proxy="ellipsoid"))
    assert report["proxy"]["fitted"] is True
    np.testing.assert_allclose(sorted(report["proxy"]["radii"]), sorted(radii), rtol=1e-3)
    np.testing.assert_allclose(report["proxy"]["center"], [0.1, 0.2, 0.3], atol=1e-3)
    gradient = unit((positions - [0.1, 0.2, 0.3]) / radii**2)  # the vertices lie on the ellipsoid
    np.testing.assert_allclose(normals_of(doc), gradient, atol=2e-3)


def rotated_ellipsoid_document():
    """Points on an ellipsoid turned by a known rotation (not axis-aligned), and that rotation's matrix."""
    from scipy.spatial.transform import Rotation

    radii, center = np.array([0.9, 0.6, 0.4]), np.array([0.1, 0.2, 0.3])
    matrix = Rotation.from_euler("xyz", [25.0, -40.0, 70.0], degrees=True).as_matrix()
    positions, triangles = sphere_mesh(subdivisions=3, noise=0.0)
    positions = ((positions * radii) @ matrix.T + center).astype(np.float32)
    return document(("Head", positions, triangles)), matrix


def test_the_reported_fit_given_back_as_options_is_the_same_proxy(tmp_path):
    from scipy.spatial.transform import Rotation

    doc, matrix = rotated_ellipsoid_document()
    path = tmp_path / "in.glb"
    doc.save(path)
    fitted = load(path)
    proxy = transfer_normals.apply(fitted, Options(proxy="ellipsoid"))["proxy"]
    assert proxy["fitted"] is True and len(proxy["rotation"]) == 3
    # The angles are --rotation's: XYZ Euler degrees (scipy "xyz", fixed axes), the matrix the same orientation.
    np.testing.assert_allclose(Rotation.from_euler("xyz", proxy["rotation"], degrees=True).as_matrix(),
                               proxy["rotation_matrix"], atol=1e-12)
    axes = np.abs(np.asarray(proxy["rotation_matrix"]).T @ matrix)  # the fitted axes are the true ones, any order
    np.testing.assert_allclose(np.sort(axes, axis=1)[:, -1], 1.0, atol=1e-4)
    pinned = load(path)
    again = transfer_normals.apply(pinned, Options(proxy="ellipsoid", center=tuple(proxy["center"]),
                                                   radii=tuple(proxy["radii"]), rotation=tuple(proxy["rotation"])))
    assert again["proxy"]["fitted"] is False
    assert normals_of(pinned).tobytes() == normals_of(fitted).tobytes()
    box = transfer_normals.apply(load(path), Options(proxy="box"))["proxy"]
    box_doc = load(path)
    transfer_normals.apply(box_doc, Options(proxy="box", center=tuple(box["center"]), radii=tuple(box["radii"]),
                                            rotation=tuple(box["rotation"])))
    fitted_box = load(path)
    transfer_normals.apply(fitted_box, Options(proxy="box"))
    assert normals_of(box_doc).tobytes() == normals_of(fitted_box).tobytes()


def test_fit_given_values_override_it_and_fit_brings_the_orientation():
    doc, _ = rotated_ellipsoid_document()
    pure = transfer_normals.apply(doc, Options(proxy="ellipsoid"))["proxy"]
    doc, _ = rotated_ellipsoid_document()
    radii = transfer_normals.apply(doc, Options(proxy="ellipsoid", radii=(1.0, 2.0, 3.0)))["proxy"]
    assert radii["radii"] == [1.0, 2.0, 3.0] and radii["fitted"] is True
    np.testing.assert_array_equal(radii["center"], pure["center"])
    np.testing.assert_array_equal(radii["rotation"], pure["rotation"])
    given = {"center": (0.1, 0.2, 0.3), "radii": (0.9, 0.6, 0.4)}
    doc, _ = rotated_ellipsoid_document()
    unfitted = transfer_normals.apply(doc, Options(proxy="ellipsoid", **given))["proxy"]
    assert unfitted["fitted"] is False and unfitted["rotation"] == [0.0, 0.0, 0.0]  # axis-aligned without --fit
    doc, _ = rotated_ellipsoid_document()
    refit = transfer_normals.apply(doc, Options(proxy="ellipsoid", fit=True, **given))["proxy"]
    assert refit["fitted"] is True and refit["radii"] == [0.9, 0.6, 0.4] and refit["center"] == [0.1, 0.2, 0.3]
    np.testing.assert_array_equal(refit["rotation"], pure["rotation"])  # --fit: the orientation is the fit's
    doc, _ = rotated_ellipsoid_document()
    pinned = transfer_normals.apply(doc, Options(proxy="ellipsoid", fit=True, rotation=(1.0, 2.0, 3.0), **given))
    assert pinned["proxy"]["fitted"] is False and pinned["proxy"]["rotation"] == [1.0, 2.0, 3.0]  # nothing of it used


def test_cli_prints_the_fit_as_options_that_pin_it(tmp_path, capsys):
    source = MODELS / "LeePerrySmith.glb"
    if not source.is_file():
        pytest.skip("LeePerrySmith.glb not found")
    fitted, pinned, exact = tmp_path / "fitted.glb", tmp_path / "pinned.glb", tmp_path / "exact.glb"
    assert main(["transfer-normals", str(source), "-o", str(fitted), "--proxy", "ellipsoid", "--fit"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("fitted ellipsoid: "))
    printed = line.removeprefix("fitted ellipsoid: ").split()
    assert [arg.partition("=")[0] for arg in printed] == ["--center", "--radii", "--rotation"]
    assert main(["transfer-normals", str(source), "-o", str(pinned), "--proxy", "ellipsoid", *printed, "-q"]) == 0
    np.testing.assert_allclose(normals_of(load(pinned)), normals_of(load(fitted)), atol=1e-6)
    assert main(["transfer-normals", str(source), "-o", str(tmp_path / "j.glb"), "--fit", "--json"]) == 0
    proxy = json.loads(capsys.readouterr().out)["proxy"]
    exact_args = [f"--{k}={','.join(repr(v) for v in proxy[k])}" for k in ("center", "radii", "rotation")]
    assert main(["transfer-normals", str(source), "-o", str(exact), *exact_args, "-q"]) == 0
    assert normals_of(load(exact)).tobytes() == normals_of(load(fitted)).tobytes()


def write_proxy(path, translation=None):
    mesh = trimesh.creation.icosphere(6)
    doc = new_document("proxy")
    positions = np.asarray(mesh.vertices, np.float32)
    add_mesh(doc, "Proxy", {"POSITION": positions, "NORMAL": positions}, np.asarray(mesh.faces),
             translation=translation)
    doc.save(path)


def test_mesh_proxy_agrees_with_the_analytic_sphere(tmp_path):
    proxy = tmp_path / "proxy.glb"
    write_proxy(proxy)
    positions, triangles = sphere_mesh(subdivisions=3, noise=0.1)
    doc = document(("Head", positions, triangles))
    report = transfer_normals.apply(doc, Options(proxy=f"mesh:{proxy}#Proxy"))
    angle = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", normals_of(doc), unit(positions)), -1, 1)))
    assert angle.max() < 0.5 and report["proxy"]["type"] == "mesh"
    with pytest.raises(ToonprepError):
        transfer_normals.apply(document(("Head", positions, triangles)), Options(proxy=f"mesh:{proxy}#Missing"))


def test_world_space_proxy(tmp_path):
    """A target placed at (5, 0, 0) and a proxy file whose node is also at (5, 0, 0): in world space they meet."""
    proxy = tmp_path / "proxy.glb"
    write_proxy(proxy, translation=(5.0, 0.0, 0.0))
    positions, triangles = sphere_mesh(subdivisions=2)
    doc = document(("Head", positions, triangles))
    doc.json["nodes"][0]["translation"] = [5.0, 0.0, 0.0]
    doc.json["nodes"][0]["rotation"] = [0.0, 0.0, np.sin(np.pi / 8), np.cos(np.pi / 8)]  # 45 degrees about z
    transfer_normals.apply(doc, Options(proxy=f"mesh:{proxy}", proxy_transform="world"))
    angle = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", normals_of(doc), unit(positions)), -1, 1)))
    assert angle.max() < 0.5  # radial in world = radial in object space for a rotation about the centre
    doc = document(("Head", positions, triangles))
    doc.json["nodes"][0]["translation"] = [5.0, 0.0, 0.0]
    transfer_normals.apply(doc, Options(proxy="sphere", center=(5, 0, 0), radius=1.0, proxy_transform="world"))
    np.testing.assert_allclose(normals_of(doc), unit(positions), atol=1e-6)


def test_smoothed_proxy_removes_bumps():
    positions, triangles = sphere_mesh(subdivisions=3, noise=0.04)
    doc = document(("Head", positions, triangles))
    doc.json["meshes"][0]["primitives"][0]["attributes"].pop("NORMAL")  # starts from the computed normals
    report = transfer_normals.apply(doc, Options(proxy="smoothed:30"))
    from toonprep.geometry.normals import vertex_normals

    def error(normals):
        return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", normals, unit(positions)), -1, 1))).mean()

    assert error(normals_of(doc)) < 0.5 * error(vertex_normals(positions, triangles))
    assert report["proxy"] == {"type": "smoothed", "iterations": 30}
    entry = doc.json["meshes"][0]["primitives"][0]["extras"]["toonprep"]["transfer-normals"]
    assert entry == {"accessor": None, "layer": 0}


def test_keep_sharp_and_projected_mapping():
    positions, normals, triangles = split_cube()
    doc = new_document("cube")
    add_mesh(doc, "Cube", {"POSITION": positions, "NORMAL": normals}, triangles)
    report = transfer_normals.apply(doc, Options(proxy="sphere", center=(0, 0, 0), radius=1, keep_sharp=True))
    assert report["totals"]["changed"] == 0 and report["totals"]["sharp_kept"] == len(positions)
    transfer_normals.apply(doc, Options(proxy="sphere", center=(0, 0, 0), radius=1, mapping="projected"))
    # Each corner casts along its face normal; the hit on the sphere of radius 1 is where the normal points from.
    hit = positions + normals * (np.sqrt(1 - np.square(positions).sum(1) + np.square(
        np.einsum("ij,ij->i", positions, normals))) - np.einsum("ij,ij->i", positions, normals))[:, None]
    np.testing.assert_allclose(normals_of(doc), unit(hit), atol=1e-6)


def test_falloff_fades_with_distance():
    xs, zs = np.meshgrid(np.linspace(-1, 1, 41), np.linspace(-0.2, 0.2, 5))
    positions = np.column_stack([xs.ravel(), np.zeros(xs.size), zs.ravel()]).astype(np.float32)
    quads = [(j * 41 + i, j * 41 + i + 1, (j + 1) * 41 + i + 1, (j + 1) * 41 + i) for j in range(4) for i in range(40)]
    triangles = np.array([t for a, b, c, d in quads for t in ((a, c, b), (a, d, c))])
    colors = np.ones((len(positions), 4), np.float32)
    colors[:, 0] = positions[:, 0] < 0
    doc = new_document("grid")
    add_mesh(doc, "Grid", {"POSITION": positions, "NORMAL": np.tile([0, 1, 0], (len(positions), 1)),
                           "COLOR_0": colors}, triangles)
    transfer_normals.apply(doc, Options(proxy="plane", center=(0, 0, 0), axis=(1, 0, 0), mask="color.r",
                                        falloff=0.5))
    angle = np.degrees(np.arccos(np.clip(normals_of(doc) @ [0, 1, 0], -1, 1)))
    row = np.abs(positions[:, 2]) < 1e-6
    x, a = positions[row, 0], angle[row]
    assert np.allclose(a[x < 0], 90.0, atol=1e-4)            # selected: fully turned to the plane's normal
    assert (np.diff(a[np.argsort(x)][x[np.argsort(x)] >= 0]) <= 1e-9).all()  # fading monotonically outside
    # The border vertex is at x = -0.05; the weight reaches 0 at distance 0.5 from it.
    assert np.allclose(a[x > 0.45 + 1e-6], 0.0) and a[(x > -0.01) & (x < 0.4)].min() > 0.0


def test_joint_mask(models_dir):
    doc = load(models_dir / "RiggedFigure.glb")
    prim = doc.primitives()[0]
    before = prim.normals.copy()
    joint_names = [doc.json["nodes"][j]["name"] for j in doc.json["skins"][0]["joints"]]
    name = joint_names[len(joint_names) // 2]
    transfer_normals.apply(doc, Options(proxy="sphere", center=(0, 0, 0), radius=1, mask=f"joint:{name}"))
    slot = joint_names.index(name)
    weight = np.where(prim.attribute("JOINTS_0") == slot, prim.attribute("WEIGHTS_0"), 0).sum(axis=1)
    after = doc.primitives()[0].normals
    assert (weight > 0).any() and (weight == 0).any()
    assert after[weight == 0].tobytes() == before[weight == 0].tobytes()
    assert (after[weight > 0.01] != before[weight > 0.01]).any(axis=1).all()


def test_cli_and_json(tmp_path, capsys):
    ball, triangles = sphere_mesh(subdivisions=2)
    source = tmp_path / "ball.glb"
    document(("Ball", ball, triangles)).save(source)
    out = tmp_path / "out.glb"
    assert main(["transfer-normals", str(source), "-o", str(out), "--proxy", "sphere", "--center", "0,0,0",
                 "--radius", "1", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["totals"]["changed"] == len(ball) and report["output"] == str(out)
    np.testing.assert_allclose(normals_of(load(out)), unit(ball), atol=1e-6)
    assert main(["transfer-normals", str(source), "-o", str(out), "--center", "0,0"]) == 2
    assert "--center must be 3" in capsys.readouterr().err
    assert main(["transfer-normals", str(source), "-o", str(out), "--proxy", "mesh:nope.glb"]) == 2


CORPUS_MODELS = {"LeePerrySmith.glb": "ellipsoid", "Fox.glb": "capsule", "DamagedHelmet.glb": "sphere",
                 "BoxVertexColors.glb": "box", "CesiumMan.glb": "sphere", "SuzanneDraco.glb": "ellipsoid",
                 "pirate_quantized.glb": "sphere", "AnimatedMorphCube.glb": "sphere"}


def test_corpus_validates_with_no_new_issues(models_dir, tmp_path):
    pairs = []
    for name, proxy in CORPUS_MODELS.items():
        source = models_dir / name
        out = tmp_path / f"{source.stem}.glb"
        assert main(["transfer-normals", str(source), "-o", str(out), "-q", "--proxy", proxy]) == 0, name
        edited = tmp_path / f"{source.stem}.edited.glb"
        assert main(["edit-normals", str(out), "smooth", "3", "-o", str(edited), "-q", "--factor", "0.5"]) == 0
        pairs += [(source, out), (source, edited)]
    reports = validator.validate_many(sorted({p for pair in pairs for p in pair}))
    failures = {out.name: validator.new_issues(reports[src], reports[out], unused=True) for src, out in pairs}
    assert {name: issues for name, issues in failures.items() if issues} == {}


def shadow_islands(image, face):
    """Connected regions (8-neighbour) of the darkest shade inside the ``face`` pixel mask."""
    gray = image[..., :3].astype(np.int32).sum(axis=2)
    shades = np.unique(gray[face])
    dark = face & (gray <= shades.min() + 6)
    labels, count = ndimage.label(dark, structure=np.ones((3, 3)))
    sizes = np.bincount(labels.ravel())[1:]
    return int((sizes >= 4).sum())  # ignore specks of a pixel or two at the silhouette


def test_ellipsoid_transfer_gives_the_face_fewer_shadow_islands(models_dir, tmp_path, renderer):
    from toonprep.preview.camera import orbit_camera
    from toonprep.preview.renderer import RenderOptions
    from toonprep.preview.scene import draw_items

    doc = load(models_dir / "LeePerrySmith.glb")
    prim = doc.primitives()[0]
    head = np.clip(prim.positions[:, 1] / 0.6, 0.0, 1.0)  # the head is above y = 0, the shoulders below
    prim.set_attribute("_MASK", head.astype(np.float32))
    source = tmp_path / "head.glb"
    doc.save(source)
    out = tmp_path / "head.toon.glb"
    assert main(["transfer-normals", str(source), "-o", str(out), "-q", "--proxy", "ellipsoid", "--mask", "_MASK",
                 "--mask-threshold", "0.5", "--falloff", "0.8"]) == 0
    options = RenderOptions(size=(384, 384), samples=0, outlines=(), background=(0, 1, 0, 1),
                            light_direction=(-0.6, 0.5, 0.6))
    images = []
    for path in (source, out):
        scene = renderer.upload(draw_items(load(path), outline="none").items)
        try:
            images.append(renderer.render(scene, orbit_camera(scene.center, scene.radius, 20, 5), options))
        finally:
            scene.release()
    background = (images[0][..., 0] == 0) & (images[0][..., 1] == 255) & (images[0][..., 2] == 0)
    rows = np.flatnonzero((~background).any(axis=1))
    face = ~background
    face[rows[0] + int(0.55 * (rows[-1] - rows[0])):] = False  # the head: upper part of the picture
    before, after = shadow_islands(images[0], face), shadow_islands(images[1], face)
    assert after < before and after <= 2, (before, after)


def test_warns_when_tangent_space_outline_normals_lose_their_frame(models_dir):
    from toonprep.steps import bake_outline_normals, transfer_normals

    doc = load(models_dir / "CesiumMan.glb")
    bake_outline_normals.apply(doc, bake_outline_normals.Options(preset="liltoon"))
    with pytest.warns(UserWarning, match=r"outline normals \(COLOR_0\) are stored in the tangent frame"):
        transfer_normals.apply(doc, transfer_normals.Options(proxy="sphere"))
    object_space = load(models_dir / "CesiumMan.glb")
    bake_outline_normals.apply(object_space, bake_outline_normals.Options())
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        transfer_normals.apply(object_space, transfer_normals.Options(proxy="sphere"))
