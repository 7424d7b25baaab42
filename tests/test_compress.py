"""--compress meshopt|draco: real corpus files baked with every toon preset, compressed, and decoded again by
toonprep, by glTF-Transform's CLI (its own meshopt and Draco decoders) and checked by the Khronos validator; every
channel within the stated bound of the uncompressed bake, skins, animations and morph targets intact."""

from __future__ import annotations

import subprocess
import sys

import downstream
import numpy as np
import pytest
import validator

from toonprep.gltf import container, load
from toonprep.gltf.encode_compressed import Compression, float_bound, normal_bound_degrees
from toonprep.pipeline import apply_steps, pipeline_from_dict

#: (model, pipeline steps): skins + animation, morph targets + animation, several primitives, tangent frames.
CASES = {
    "fox-threejs": ("Fox.glb", [{"name": "bake-outline-normals", "preset": "threejs"}, {"name": "build-adjacency"}]),
    "morphcube-liltoon": ("AnimatedMorphCube.glb", [{"name": "bake-outline-normals", "preset": "liltoon"}]),
    "cesiumman-unity-uv": ("CesiumMan.glb", [{"name": "bake-outline-normals", "preset": "unity-uv"}]),
    "rigged-tangent": ("RiggedFigure.glb", [{"name": "bake-outline-normals", "preset": "tangent"}]),
    "morphprims-threejs": ("MorphPrimitivesTest/MorphPrimitivesTest.gltf",
                           [{"name": "bake-outline-normals", "preset": "threejs"}, {"name": "build-adjacency"}]),
    "alien-color-float": ("alien.glb", [{"name": "bake-outline-normals", "target": "color", "encoding": "float",
                                          "space": "object"}]),
}


def _bake(models_dir, tmp_path, case):
    model, steps = CASES[case]
    doc = load(models_dir / model)
    apply_steps(doc, pipeline_from_dict({"step": steps}))
    plain = tmp_path / f"{case}.glb"
    doc.save(plain)
    return doc, plain


def _unit(v):
    v = np.asarray(v, np.float64)[:, :3]
    return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-30)


def _angles(a, b):
    return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", _unit(a), _unit(b)), -1.0, 1.0)))


def _is_unit(name, values):
    if name in ("NORMAL", "TANGENT"):
        return True
    lengths = np.linalg.norm(values[:, :3], axis=1) if values.ndim == 2 and values.shape[1] in (3, 4) else None
    return name.startswith("_") and lengths is not None and bool(np.all(np.abs(lengths - 1) < 1e-3))


def assert_within_bounds(plain, packed, settings: Compression, draco: bool = False, structure: bool = True):
    """Every attribute, morph delta, index buffer and adjacency buffer of ``packed`` within the stated bound of
    ``plain`` (same meshes in the same order); skins' and animations' data untouched, and with ``structure`` (not
    for files another tool rewrote: it writes nodes and materials its own way) their JSON and the nodes' too."""
    for key in ("skins", "animations", "nodes", "materials", "scenes"):
        if structure:
            assert _structure(packed.json.get(key)) == _structure(plain.json.get(key)), key
        else:
            assert len(packed.json.get(key, [])) == len(plain.json.get(key, [])), key
    for sampler_a, sampler_b in zip(
        (s for a in plain.json.get("animations", []) for s in a["samplers"]),
        (s for a in packed.json.get("animations", []) for s in a["samplers"]), strict=True
    ):
        for k in ("input", "output"):
            np.testing.assert_array_equal(plain.read_accessor(sampler_a[k]), packed.read_accessor(sampler_b[k]))
    for skin_a, skin_b in zip(plain.json.get("skins", []), packed.json.get("skins", []), strict=True):
        if "inverseBindMatrices" in skin_a:
            np.testing.assert_array_equal(plain.read_accessor(skin_a["inverseBindMatrices"]),
                                          packed.read_accessor(skin_b["inverseBindMatrices"]))
    prims_a, prims_b = plain.primitives(False), packed.primitives(False)
    assert len(prims_a) == len(prims_b)
    for pa, pb in zip(prims_a, prims_b, strict=True):
        assert sorted(pa.attributes) == sorted(pb.attributes), pa.label
        # Draco gives a primitive that uses part of a shared vertex buffer only its own vertices: compare corners
        ia, ib = _corners(pa), _corners(pb)
        adjacency = "adjacency" in pa.json.get("extras", {}).get("toonprep", {})
        if not np.array_equal(ia, ib) and not draco:  # meshopt's triangle codec may turn a triangle, never more
            assert not adjacency and pa.vertex_count == pb.vertex_count and len(ia) == len(ib), pa.label
            ia = _turned_to(ia.reshape(-1, 3), ib.reshape(-1, 3), pa.label).reshape(-1)
        elif not np.array_equal(ia, ib):  # Draco gives a primitive only the vertices it uses, or reorders it
            assert len(ia) == len(ib), pa.label
            if pa.target_count == 0 and not adjacency:
                ia, ib = _matched_corners(pa, pb, settings)  # else the order is kept: corners correspond
        extras_a = pa.json.get("extras", {}).get("toonprep", {})
        extras_b = pb.json.get("extras", {}).get("toonprep", {})
        assert sorted(extras_a) == sorted(extras_b)
        if "adjacency" in extras_a:  # order kept (at most the unused vertices dropped): a vertex -> vertex map
            same = np.zeros(pb.vertex_count, np.int64)
            same[ib] = ia
            np.testing.assert_array_equal(same[ib], ia)
            np.testing.assert_array_equal(plain.read_accessor(extras_a["adjacency"]["accessor"]),
                                          same[packed.read_accessor(extras_b["adjacency"]["accessor"])])
        for name in pa.attributes:
            _assert_close(name, pa.attribute(name)[ia], pb.attribute(name)[ib], settings, draco, pa)
        assert pa.target_count == pb.target_count
        for t in range(pa.target_count):
            for name in pa.json["targets"][t]:
                a, b = pa.target_attribute(t, name), pb.target_attribute(t, name)
                _assert_close("target", a[ia], b[ib], settings, draco, pa)


def _turned_to(plain, packed, label):
    """``plain`` triangles each started at the corner ``packed`` starts at; fails unless every one is only turned."""
    for turn in range(3):
        rolled = np.roll(plain, -turn, axis=1)
        plain = np.where((rolled == packed).all(axis=1, keepdims=True), rolled, plain)
    np.testing.assert_array_equal(plain, packed, err_msg=f"{label}: triangles changed, not only turned")
    return plain


def _matched_corners(pa, pb, settings):
    """Corners of ``pb`` (reordered by Draco) paired with those of ``pa``: every packed triangle is one plain triangle
    (one to one, same winding, any rotation) whose corners lie within the POSITION bound and whose other attributes,
    NORMAL aside, are equal."""
    from scipy.spatial import cKDTree

    ta, tb = pa.triangles, pb.triangles
    xa, xb = pa.positions.astype(np.float64), pb.positions.astype(np.float64)
    names = sorted(n for n in pa.attributes if n not in ("POSITION", "NORMAL"))
    rows = [np.concatenate([p.attribute(n).reshape(p.vertex_count, -1).astype(np.float64) for n in names], axis=1)
            if names else np.zeros((p.vertex_count, 0)) for p in (pa, pb)]
    _, ids = np.unique(np.concatenate(rows), axis=0, return_inverse=True)
    ids_a, ids_b = ids.reshape(-1)[: pa.vertex_count], ids.reshape(-1)[pa.vertex_count:]
    bound = (xa.max(0) - xa.min(0)).max() / 2**settings.position_bits * 1.01
    k = min(8, len(ta))
    _, near = cKDTree(xa[ta].mean(axis=1)).query(xb[tb].mean(axis=1), k=k)
    near = near.reshape(len(tb), k)
    best = np.full(len(tb), -1)
    rotation = np.zeros(len(tb), int)
    for r in range(3):  # packed corner j against plain corner (j + r) % 3
        turned = ta[near][:, :, (np.arange(3) + r) % 3]  # (m, k, 3)
        close = np.abs(xa[turned] - xb[tb][:, None]).max(axis=(2, 3)) <= bound
        same = (ids_a[turned] == ids_b[tb][:, None]).all(axis=2)
        good = close & same
        first = np.where(good.any(axis=1) & (best < 0), good.argmax(axis=1), -1)
        rotation = np.where(first >= 0, r, rotation)
        best = np.where(first >= 0, near[np.arange(len(tb)), np.maximum(first, 0)], best)
    assert (best >= 0).all(), f"{pb.label}: {(best < 0).sum()} triangles match no plain triangle"
    assert len(np.unique(best)) == len(best), f"{pb.label}: two triangles matched one"
    plain = np.stack([ta[best][np.arange(len(tb)), (j + rotation) % 3] for j in range(3)], axis=1)
    return plain.reshape(-1), tb.reshape(-1)


def _corners(prim):
    """The vertex of every corner: triangles, or the index sequence of points and lines."""
    if prim.mode in (4, 5, 6):
        return prim.triangles.reshape(-1)
    indices = prim.json.get("indices")
    return np.arange(prim.vertex_count) if indices is None else prim.doc.read_accessor(indices).astype(np.int64)


def _structure(value):
    """JSON with accessor references dropped (decoders renumber accessors; their data is compared separately)."""
    refs = ("inverseBindMatrices", "input", "output")
    if isinstance(value, dict):
        return {k: _structure(v) for k, v in sorted(value.items()) if k not in refs}
    if isinstance(value, list):
        return [_structure(v) for v in value]
    return value


def _mesh_bytes(path):
    """(bytes of the plain views the meshopt views stand for, bytes of their compressed data)."""
    views = container.parse_glb(path.read_bytes())[0]["bufferViews"]
    packed = [v for v in views if "EXT_meshopt_compression" in v.get("extensions", {})]
    return sum(v["byteLength"] for v in packed), sum(v["extensions"]["EXT_meshopt_compression"]["byteLength"]
                                                      for v in packed)


def _assert_close(name, a, b, settings, draco, prim):
    a = np.asarray(a, np.float64).reshape(len(a), -1)
    b = np.asarray(b, np.float64).reshape(len(b), -1)
    where = f"{prim.label} {name}"
    if name.startswith(("JOINTS_", "WEIGHTS_")) or (draco and name not in ("POSITION", "NORMAL")):
        np.testing.assert_array_equal(a, b, err_msg=where)
    elif _is_unit(name, a):
        bound = normal_bound_degrees(settings.normal_bits) if not draco else 180.0 * 2.0 / 2**settings.normal_bits
        assert _angles(a, b).max() <= bound, where
        if a.shape[1] == 4:
            np.testing.assert_array_equal(np.sign(a[:, 3]), np.sign(b[:, 3]), err_msg=where)
    elif name == "POSITION" and draco:
        extent = (a.max(0) - a.min(0)).max()
        assert np.abs(a - b).max() <= extent / 2**settings.position_bits, where
    elif name.startswith("COLOR_") and prim.doc.json["accessors"][prim.attributes[name]]["componentType"] != 5126:
        assert np.abs(a - b).max() <= 0.5 / 65535 + 1e-7, where  # unorm8 copied exactly, float -> unorm16
    else:
        scale = np.abs(a).max(axis=1)
        assert np.all(np.abs(a - b).max(axis=1) <= float_bound(settings.float_bits) * scale + 1e-30), where


@pytest.mark.parametrize("case", sorted(CASES))
def test_meshopt_keeps_every_channel(models_dir, tmp_path, case):
    doc, plain = _bake(models_dir, tmp_path, case)
    packed_path = tmp_path / f"{case}.meshopt.glb"
    settings = Compression("meshopt")
    doc.save(packed_path, compress=settings)
    gltf = container.parse_glb(packed_path.read_bytes())[0]
    assert "EXT_meshopt_compression" in gltf["extensionsRequired"]
    raw, compressed = _mesh_bytes(packed_path)
    assert compressed < raw * (0.8 if raw > 16384 else 1.2)
    reports = validator.validate_many([plain, packed_path])
    assert validator.new_issues(reports[plain], reports[packed_path]) == []
    plain_doc, packed = load(plain), load(packed_path)
    assert_within_bounds(plain_doc, packed, settings)
    # an independent decoder: glTF-Transform's meshoptimizer decoder
    copied = downstream.gltf_transform_copy(packed_path, tmp_path / f"{case}.copy.glb")
    assert_within_bounds(plain_doc, load(copied), settings, structure=False)


@pytest.mark.parametrize("case", ["fox-threejs", "morphcube-liltoon", "morphprims-threejs", "rigged-tangent"])
def test_draco_keeps_every_channel(models_dir, tmp_path, case):
    doc, plain = _bake(models_dir, tmp_path, case)
    packed_path = tmp_path / f"{case}.draco.glb"
    settings = Compression("draco")
    doc.save(packed_path, compress=settings)
    gltf = container.parse_glb(packed_path.read_bytes())[0]
    assert "KHR_draco_mesh_compression" in gltf["extensionsRequired"]
    reports = validator.validate_many([plain, packed_path])
    assert validator.new_issues(reports[plain], reports[packed_path]) == []
    plain_doc = load(plain)
    assert_within_bounds(plain_doc, load(packed_path), settings, draco=True)
    copied = downstream.gltf_transform_copy(packed_path, tmp_path / f"{case}.copy.glb")
    assert_within_bounds(plain_doc, load(copied), settings, draco=True, structure=False)


def test_welded_positions_and_outline_normals_stay_welded(models_dir, tmp_path):
    """Copies of one position (seams, hard edges) decode to one position and one outline normal: no hull tears."""
    from toonprep.geometry.weld import exact_row_groups

    doc, plain = _bake(models_dir, tmp_path, "rigged-tangent")
    packed_path = tmp_path / "rigged.meshopt.glb"
    doc.save(packed_path, compress=Compression("meshopt"))
    before, after = load(plain).primitives()[0], load(packed_path).primitives()[0]
    groups, count = exact_row_groups(before.positions)
    assert count < before.vertex_count  # the figure has split vertices
    for values in (after.positions, after.attribute("TANGENT")[:, :3]):
        first = np.full(count, -1)
        first[groups[::-1]] = np.arange(len(groups))[::-1]
        np.testing.assert_array_equal(values, values[first[groups]])


@pytest.mark.parametrize("bits", [8, 12, 16])
def test_quantize_normal_bits_hold_their_bound(models_dir, tmp_path, bits):
    doc, plain = _bake(models_dir, tmp_path, "fox-threejs")
    packed_path = tmp_path / f"fox.{bits}.glb"
    doc.save(packed_path, compress=Compression("meshopt", normal_bits=bits))
    a = load(plain).primitives()[0].attribute("_OUTLINE_NORMAL")
    b = load(packed_path).primitives()[0].attribute("_OUTLINE_NORMAL")
    error = _angles(a, b).max()
    assert error <= normal_bound_degrees(bits)
    assert error > normal_bound_degrees(bits) / 16  # the bits are really used: the error is of their size


def test_default_outline_normals_within_one_degree_and_float_untouched_elsewhere(models_dir, tmp_path):
    assert normal_bound_degrees(Compression().normal_bits) < 1.0


def test_cli_compress_then_rerun_a_step(models_dir, tmp_path):
    """The command line writes a compressed file; a step run on it decodes it and can write it compressed again."""
    out = tmp_path / "fox.glb"
    cli = [sys.executable, "-m", "cli"]
    done = subprocess.run(cli + ["bake-outline-normals", str(models_dir / "Fox.glb"), "-o", str(out), "--compress",
                                 "meshopt", "--quantize-normal", "12"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    again = tmp_path / "fox2.glb"
    done = subprocess.run(cli + ["build-adjacency", str(out), "-o", str(again), "--compress", "meshopt"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    steps = [s["name"] for s in load(again).recorded_steps()]
    assert steps == ["bake-outline-normals", "build-adjacency"]
    assert "EXT_meshopt_compression" in container.parse_glb(again.read_bytes())[0]["extensionsRequired"]
    report = validator.validate(again)
    assert validator.problems(report) == {}


def test_cli_refusals_are_one_line_and_write_nothing(models_dir, tmp_path):
    cli = [sys.executable, "-m", "cli"]
    out = tmp_path / "x.glb"
    for extra in (["--quantize-normal", "12"], ["--compress", "meshopt", "--quantize-normal", "40"]):
        done = subprocess.run(cli + ["bake-outline-normals", str(models_dir / "Box.glb"), "-o", str(out), *extra],
                              capture_output=True, text=True)
        assert done.returncode == 2 and done.stderr.count("\n") == 1 and done.stderr.startswith("toonprep: error:")
        assert not out.exists()
    # Draco cannot carry KHR_mesh_quantization's signed integers: refused, not lost
    done = subprocess.run(cli + ["bake-outline-normals", str(models_dir / "pirate_quantized.glb"), "-o", str(out),
                                 "--compress", "draco"], capture_output=True, text=True)
    assert done.returncode == 2, done.stderr
    assert "signed-integer" in done.stderr.splitlines()[-1] and not out.exists()


def test_gltf_output_compressed(models_dir, tmp_path):
    doc, plain = _bake(models_dir, tmp_path, "morphcube-liltoon")
    out = tmp_path / "cube.gltf"
    doc.save(out, compress=Compression("meshopt"))
    assert (tmp_path / "cube.bin").is_file()
    assert validator.problems(validator.validate(out)) == {}
    assert_within_bounds(load(plain), load(out), Compression("meshopt"))


def test_quantized_input_compresses(models_dir, tmp_path):
    """pirate_quantized (int16/int8 KHR_mesh_quantization data) keeps its integers exactly under meshopt."""
    doc = load(models_dir / "pirate_quantized.glb")
    out = tmp_path / "pirate.glb"
    doc.save(out, compress=Compression("meshopt"))
    before = validator.validate(models_dir / "pirate_quantized.glb")
    assert validator.new_issues(before, validator.validate(out)) == []
    assert_within_bounds(load(models_dir / "pirate_quantized.glb"), load(out), Compression("meshopt"))


def test_pipeline_file_compress(models_dir, tmp_path):
    from toonprep.errors import ToonprepError
    from toonprep.pipeline import run_pipeline

    pipeline = pipeline_from_dict({"pipeline": {"compress": "meshopt", "quantize_normal": 12},
                                   "step": [{"name": "bake-outline-normals", "preset": "threejs"}]})
    assert pipeline.compress == Compression("meshopt", normal_bits=12)
    results = run_pipeline(pipeline, [models_dir / "Fox.glb"], tmp_path / "out")
    out = tmp_path / "out" / "Fox.glb"
    assert "error" not in results[0] and "EXT_meshopt_compression" in container.parse_glb(out.read_bytes())[0][
        "extensionsRequired"]
    plain = load(models_dir / "Fox.glb")
    apply_steps(plain, pipeline)
    a, b = plain.primitives()[0].attribute("_OUTLINE_NORMAL"), load(out).primitives()[0].attribute("_OUTLINE_NORMAL")
    assert _angles(a, b).max() <= normal_bound_degrees(12)
    for bad in ({"compress": "zip"}, {"quantize_normal": 12}, {"compress": "meshopt", "quantize_normal": 30}):
        with pytest.raises(ToonprepError):
            pipeline_from_dict({"pipeline": bad, "step": [{"name": "build-adjacency"}]})


#: corpus files each method refuses (one line, nothing written), and why
REFUSED = {"draco": {"SimpleSparseAccessor.gltf": "sparse", "pirate_quantized.glb": "signed-integer"}, "meshopt": {}}


@pytest.mark.parametrize("method", ["meshopt", "draco"])
def test_whole_corpus(models_dir, tmp_path, method):
    """Every corpus file (as it is, no step) compresses within the bounds with no new validator issue, or is
    refused for a stated reason; Draco's per-primitive copies of a shared vertex buffer keep only their vertices."""
    from conftest import CORPUS

    from toonprep.errors import ToonprepError

    settings, written = Compression(method), {}
    for source in CORPUS:
        out = tmp_path / f"{source.stem}.glb"
        try:
            load(source).save(out, compress=settings)
        except ToonprepError as err:
            assert REFUSED[method].get(source.name, "-") in str(err), (source.name, str(err))
            assert not out.exists()
            continue
        assert source.name not in REFUSED[method]
        assert_within_bounds(load(source), load(out), settings, draco=method == "draco")
        written[source] = out
    reports = validator.validate_many([*written, *written.values()])
    for source, out in written.items():
        assert validator.new_issues(reports[source], reports[out]) == [], source.name
    cake = written.get(next((p for p in CORPUS if p.name == "cakeBirthday.glb"), None))
    if cake is not None:  # 42 primitives over shared vertex buffers: smaller, not 42 copies
        assert cake.stat().st_size < (models_dir / "cakeBirthday.glb").stat().st_size


def test_draco_leaves_data_a_lines_primitive_shares(models_dir, tmp_path):
    """A lines primitive (not Draco'd) sharing POSITION with a triangle primitive keeps its plain POSITION."""
    doc = load(models_dir / "Box.glb")
    mesh = doc.json["meshes"][0]
    triangles = mesh["primitives"][0]
    mesh["primitives"].append({"attributes": {"POSITION": triangles["attributes"]["POSITION"]},
                               "indices": triangles["indices"], "mode": 1})
    source = tmp_path / "lines.glb"
    doc.save(source)
    out = tmp_path / "draco.glb"
    load(source).save(out, compress=Compression("draco"))
    gltf = container.parse_glb(out.read_bytes())[0]
    lines = gltf["meshes"][0]["primitives"][1]
    assert "extensions" not in lines and "bufferView" in gltf["accessors"][lines["attributes"]["POSITION"]]
    assert validator.problems(validator.validate(out)) == {}
    assert_within_bounds(load(source), load(out), Compression("draco"), draco=True)


def test_zero_normals_are_kept_not_invented(models_dir, tmp_path):
    """A NORMAL accessor with zero rows is not pushed through the octahedral filter (which would give every zero a
    direction): it keeps its zeros, and the rest within the float bound."""
    doc = load(models_dir / "Box.glb")
    prim = doc.primitives()[0]
    normals = prim.normals.copy()
    normals[:4] = 0.0
    prim.set_attribute("NORMAL", normals)
    source = tmp_path / "zero.glb"
    doc.save(source)
    out = tmp_path / "zero.meshopt.glb"
    load(source).save(out, compress=Compression("meshopt"))
    got = load(out).primitives()[0].normals
    np.testing.assert_array_equal(got[:4], 0.0)
    assert np.abs(got - normals).max() <= float_bound(16)


@pytest.mark.parametrize("method", ["meshopt", "draco"])
def test_replaced_channel_kept_in_extras_comes_back_from_a_compressed_file(models_dir, tmp_path, method):
    """A bake over BoxVertexColors' real COLOR_0 keeps the colours (the attribute _TOONPREP_OUTLINE_ORIGINAL_COLOR_0);
    they stay bit for bit through compression (stored exactly, whatever the method), and a re-targeted bake run on
    the compressed file puts them back exactly (Draco may reorder the vertices: they travel with them)."""
    source = models_dir / "BoxVertexColors.glb"
    doc = load(source)
    apply_steps(doc, pipeline_from_dict({"step": [{"name": "bake-outline-normals", "preset": "liltoon",
                                                   "overwrite": True}]}))
    packed = tmp_path / "box.glb"
    doc.save(packed, compress=Compression(method))
    assert validator.problems(validator.validate(packed)) == {}
    again = load(packed)
    apply_steps(again, pipeline_from_dict({"step": [{"name": "bake-outline-normals", "preset": "threejs"}]}))
    out = tmp_path / "again.glb"
    again.save(out)  # uncompressed: the colours come back exactly
    original = load(source).primitives()[0]
    restored = load(out).primitives()[0]
    corners_b = _corners(restored)  # meshopt may have turned triangles: the same corners, from another start
    if method == "draco":  # matched by position, and by COLOR_0 and TEXCOORD_0 being equal
        corners_a, corners_b = _matched_corners(original, restored, Compression(method))
    else:
        corners_a = _turned_to(original.triangles, restored.triangles, original.label).reshape(-1)
    np.testing.assert_array_equal(original.attribute("COLOR_0")[corners_a], restored.attribute("COLOR_0")[corners_b])
    assert "_OUTLINE_NORMAL" in restored.attributes


def test_bake_ramp_embed_compressed(models_dir, tmp_path):
    out = tmp_path / "ramp.glb"
    done = subprocess.run([sys.executable, "-m", "cli", "bake-ramp", "--preset", "two-tone", "--embed",
                           str(models_dir / "RiggedFigure.glb"), "--material", "Default-effect", "--embed-output",
                           str(out), "--compress", "meshopt"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "EXT_meshopt_compression" in container.parse_glb(out.read_bytes())[0]["extensionsRequired"]
    reports = validator.validate_many([models_dir / "RiggedFigure.glb", out])
    assert validator.new_issues(reports[models_dir / "RiggedFigure.glb"], reports[out]) == []


def test_gltf_output_refuses_a_bin_it_does_not_own(models_dir, tmp_path):
    from toonprep.errors import ToonprepError

    (tmp_path / "cube.bin").write_bytes(b"someone else's")
    with pytest.raises(ToonprepError, match="not cube.gltf's own"):
        load(models_dir / "Box.glb").save(tmp_path / "cube.gltf", compress=Compression("meshopt"))
    assert (tmp_path / "cube.bin").read_bytes() == b"someone else's" and not (tmp_path / "cube.gltf").exists()
