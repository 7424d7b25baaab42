"""Compressed input is decoded on load and written back uncompressed, extension removed, with a note."""

from __future__ import annotations

import meshes
import numpy as np
import pytest
import validator

from toonprep.gltf import container, load


def _meshopt_cube(tmp_path):
    """The test cube with POSITION and NORMAL stored meshopt-compressed (encoded with the meshopt package)."""
    import meshopt

    gltf, binary = container.parse_glb(meshes.cube_document().to_glb())
    accessors = gltf["accessors"]
    compressed = bytearray()
    for name in ("POSITION", "NORMAL"):
        index = gltf["meshes"][0]["primitives"][0]["attributes"][name]
        view = gltf["bufferViews"][accessors[index]["bufferView"]]
        start = view.get("byteOffset", 0)
        rows = np.frombuffer(binary[start : start + view["byteLength"]], np.uint8).reshape(-1, 12)
        data = meshopt.encode_gltf_buffer(rows, "ATTRIBUTES")
        compressed += b"\0" * (-len(compressed) % 4)
        view["extensions"] = {
            "EXT_meshopt_compression": {
                "buffer": 1,
                "byteOffset": len(compressed),
                "byteLength": len(data),
                "byteStride": 12,
                "count": rows.shape[0],
                "mode": "ATTRIBUTES",
            }
        }
        view["byteStride"] = 12
        compressed += data
    # buffer 0 keeps the plain data (views not compressed), buffer 1 the compressed bytes, buffer 2 is the fallback
    fallback = {"byteLength": len(binary), "extensions": {"EXT_meshopt_compression": {"fallback": True}}}
    for index in (0, 1):
        view = gltf["bufferViews"][
            accessors[gltf["meshes"][0]["primitives"][0]["attributes"][["POSITION", "NORMAL"][index]]]["bufferView"]
        ]
        view["buffer"] = 2
    gltf["buffers"] = [gltf["buffers"][0], {"byteLength": len(compressed), "uri": "compressed.bin"}, fallback]
    gltf["extensionsUsed"] = gltf["extensionsRequired"] = ["EXT_meshopt_compression"]
    (tmp_path / "compressed.bin").write_bytes(bytes(compressed))
    path = tmp_path / "meshopt.glb"
    path.write_bytes(container.build_glb(gltf, binary))
    return path


def test_meshopt_is_decoded(tmp_path):
    path = _meshopt_cube(tmp_path)
    doc = load(path)
    assert any("EXT_meshopt_compression" in note for note in doc.notes)
    positions, normals, _ = meshes.split_cube()
    prim = doc.primitives()[0]
    np.testing.assert_array_equal(prim.positions, positions)
    np.testing.assert_array_equal(prim.normals, normals)
    out = tmp_path / "out.glb"
    doc.save(out)
    assert b"EXT_meshopt_compression" not in out.read_bytes()
    assert validator.problems(validator.validate(out)) == {}
    np.testing.assert_array_equal(load(out).primitives()[0].positions, positions)


def test_draco_is_decoded(models_dir, tmp_path):
    path = models_dir / "SuzanneDraco.glb"
    doc = load(path)
    assert any("KHR_draco_mesh_compression" in note for note in doc.notes)
    prim = doc.primitives()[0]
    positions, normals, triangles = prim.positions, prim.normals, prim.triangles
    declared = container.parse_glb(path.read_bytes())[0]["accessors"][prim.attributes["POSITION"]]
    # Draco quantizes: decoded bounds agree with the encoder's declared bounds to the quantization step
    np.testing.assert_allclose(positions.min(0), declared["min"], atol=1e-3)
    np.testing.assert_allclose(positions.max(0), declared["max"], atol=1e-3)
    assert triangles.shape == (3936, 3) and triangles.max() < len(positions)
    # the decoded normals point the way the decoded faces do (independent check of attribute/face order)
    a, b, c = (positions[triangles[:, k]] for k in range(3))
    face = np.cross(b - a, c - a)
    corner = normals[triangles[:, 0]]
    assert np.mean(np.einsum("ij,ij->i", face, corner) > 0) > 0.97
    out = tmp_path / "suzanne.glb"
    doc.save(out)
    data = out.read_bytes()
    assert b"KHR_draco_mesh_compression" not in data
    assert validator.new_issues(validator.validate(path), validator.validate(out)) == []


def test_missing_fallback_data_is_a_clear_error(tmp_path):
    path = _meshopt_cube(tmp_path)
    (tmp_path / "compressed.bin").write_bytes(b"\0" * 8)
    from toonprep.errors import ToonprepError

    with pytest.raises(ToonprepError):
        load(path)
