"""Accessor decoding/encoding against layouts packed independently with struct, and the GLB fuzz run."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from toonprep.errors import ToonprepError
from toonprep.gltf import Document, container

FORMATS = {5120: "b", 5121: "B", 5122: "h", 5123: "H", 5125: "I", 5126: "f"}


def _load(gltf, data):
    import tempfile
    from pathlib import Path

    path = Path(tempfile.mkdtemp()) / "a.glb"
    path.write_bytes(container.build_glb(gltf, data))
    return Document.load(path)


@pytest.mark.parametrize("ctype", sorted(FORMATS))
@pytest.mark.parametrize("kind,width", [("SCALAR", 1), ("VEC2", 2), ("VEC3", 3), ("VEC4", 4)])
def test_interleaved_strided_decode(ctype, kind, width):
    size = struct.calcsize(FORMATS[ctype])
    stride = 4 * ((width * size + 3) // 4) + 4  # extra padding between elements: a real interleaved layout
    rng = np.random.default_rng(ctype * 10 + width)
    count = 7
    if ctype == 5126:
        values = rng.normal(size=(count, width)).astype(np.float32)
    else:
        info = np.iinfo({5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32}[ctype])
        values = rng.integers(info.min, info.max, size=(count, width), endpoint=True)
    data = bytearray(b"\xee" * (4 + stride * count))
    for i, row in enumerate(values):
        struct.pack_into("<" + FORMATS[ctype] * width, data, 4 + i * stride, *row.tolist())
    view = {"buffer": 0, "byteOffset": 0, "byteLength": len(data), "byteStride": stride}
    accessor = {"bufferView": 0, "byteOffset": 4, "componentType": ctype, "count": count, "type": kind}
    decoded = _load(
        {
            "asset": {"version": "2.0"},
            "buffers": [{"byteLength": len(data)}],
            "bufferViews": [view],
            "accessors": [accessor],
        },
        bytes(data),
    ).read_accessor(0)
    np.testing.assert_array_equal(decoded.reshape(count, width), values)
    if ctype != 5126:
        accessor["normalized"] = True
        gltf = {
            "asset": {"version": "2.0"},
            "buffers": [{"byteLength": len(data)}],
            "bufferViews": [view],
            "accessors": [accessor],
        }
        normalized = _load(gltf, bytes(data)).read_accessor(0).reshape(count, width)
        signed = ctype in (5120, 5122)
        denominator = float(2 ** (8 * size - 1) - 1) if signed else float(2 ** (8 * size) - 1)
        expected = np.maximum(values / denominator, -1.0)
        np.testing.assert_allclose(normalized, expected, rtol=1e-6)


def test_matrix_columns_are_padded():
    # MAT3 of int8: each 3-byte column starts on a 4-byte boundary (12 bytes per element)
    data = bytearray(24)
    expected = np.arange(18, dtype=np.int8).reshape(2, 3, 3)  # [element, column, row]
    for e in range(2):
        for c in range(3):
            struct.pack_into("<3b", data, e * 12 + c * 4, *expected[e, c].tolist())
    gltf = {
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": 24}],
        "bufferViews": [{"buffer": 0, "byteLength": 24}],
        "accessors": [{"bufferView": 0, "componentType": 5120, "count": 2, "type": "MAT3"}],
    }
    decoded = _load(gltf, bytes(data)).read_accessor(0)
    np.testing.assert_array_equal(decoded, expected.transpose(0, 2, 1))  # a[i, row, col]


@pytest.mark.parametrize("with_base", [True, False])
def test_sparse_with_and_without_base_view(with_base):
    base = np.arange(12, dtype=np.float32).reshape(4, 3)
    indices = np.array([1, 3], np.uint16)
    replacement = np.array([[9, 9, 9], [7, 7, 7]], np.float32)
    data = (base.tobytes() if with_base else b"") + indices.tobytes() + replacement.tobytes()
    offset = 48 if with_base else 0
    views = ([{"buffer": 0, "byteLength": 48}] if with_base else []) + [
        {"buffer": 0, "byteOffset": offset, "byteLength": 4},
        {"buffer": 0, "byteOffset": offset + 4, "byteLength": 24},
    ]
    first = 1 if with_base else 0
    accessor = {
        "componentType": 5126,
        "count": 4,
        "type": "VEC3",
        "sparse": {
            "count": 2,
            "indices": {"bufferView": first, "componentType": 5123},
            "values": {"bufferView": first + 1},
        },
    }
    if with_base:
        accessor["bufferView"] = 0
    gltf = {
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": len(data)}],
        "bufferViews": views,
        "accessors": [accessor],
    }
    expected = base.copy() if with_base else np.zeros((4, 3), np.float32)
    expected[indices] = replacement
    np.testing.assert_array_equal(_load(gltf, data).read_accessor(0), expected)


def test_encode_pads_vertex_elements_and_round_trips(tmp_path):
    from toonprep.gltf.build import new_document

    doc = new_document()
    colours = np.random.default_rng(0).random((5, 3))
    index = doc.add_accessor(colours, component_type=5121, normalized=True, target=34962)
    assert doc.json["bufferViews"][-1]["byteStride"] == 4
    positions = doc.add_accessor(np.zeros((5, 3), np.float32), target=34962, bounds=True)
    doc.json["meshes"] = [{"primitives": [{"attributes": {"POSITION": positions, "COLOR_0": index}, "mode": 0}]}]
    doc.save(tmp_path / "c.glb")
    again = Document.load(tmp_path / "c.glb")
    np.testing.assert_array_equal(again.read_accessor(index), np.rint(colours * 255).astype(np.uint8) / np.float32(255))


def test_refuses_to_write_nan():
    from toonprep.gltf.build import new_document

    with pytest.raises(ToonprepError, match="NaN"):
        new_document().add_accessor(np.array([[np.nan, 0, 0]], np.float32))
