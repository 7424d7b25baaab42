"""Bad input: one clear error line, exit status 2, no traceback, and no output file."""

from __future__ import annotations

import json
import struct
import subprocess
import sys

import meshes
import numpy as np
import pytest

from toonprep.gltf import container
from toonprep_cli.main import main

#: Commands that read a file; each bad input must fail the same way in all of them.
READERS = ["inspect"]


def _cube_parts():
    return container.parse_glb(meshes.cube_document().to_glb())


def _write_gltf(tmp_path, gltf, binary, name="bad.gltf"):
    gltf = json.loads(json.dumps(gltf))
    gltf["buffers"][0]["uri"] = container.encode_data_uri(binary)
    path = tmp_path / name
    path.write_text(json.dumps(gltf))
    return path


def _glb(tmp_path, gltf, binary, name="bad.glb"):
    path = tmp_path / name
    path.write_bytes(container.build_glb(gltf, binary))
    return path


def case_not_gltf(tmp_path):
    (tmp_path / "x.glb").write_bytes(b"hello world, not a model")
    return tmp_path / "x.glb", "not a glTF file"


def case_empty(tmp_path):
    (tmp_path / "x.glb").write_bytes(b"")
    return tmp_path / "x.glb", "empty"


def case_wrong_magic(tmp_path):
    data = bytearray(meshes.cube_document().to_glb())
    data[:4] = b"glTX"
    (tmp_path / "x.glb").write_bytes(bytes(data))
    return tmp_path / "x.glb", "not a glTF file"


def case_truncated(tmp_path):
    data = meshes.cube_document().to_glb()
    (tmp_path / "x.glb").write_bytes(data[: len(data) // 2])
    return tmp_path / "x.glb", "truncated GLB"


def case_chunk_lies(tmp_path):
    data = bytearray(meshes.cube_document().to_glb())
    struct.pack_into("<I", data, 12, 10_000_000)
    (tmp_path / "x.glb").write_bytes(bytes(data))
    return tmp_path / "x.glb", "claims 10000000 bytes"


def case_json_syntax(tmp_path):
    (tmp_path / "x.gltf").write_text('{"asset": {"version": "2.0"}, "meshes": [}')
    return tmp_path / "x.gltf", "JSON syntax error"


def case_accessor_past_view(tmp_path):
    gltf, binary = _cube_parts()
    gltf["accessors"][0]["count"] += 5
    return _glb(tmp_path, gltf, binary), "accessor 0 reads past the end of bufferView 0"


def case_view_past_buffer(tmp_path):
    gltf, binary = _cube_parts()
    gltf["bufferViews"][1]["byteLength"] += 4096
    return _glb(tmp_path, gltf, binary), "bufferView 1 reads past the end of buffer 0"


def case_index_out_of_range(tmp_path):
    gltf, binary = _cube_parts()
    view = gltf["bufferViews"][gltf["accessors"][gltf["meshes"][0]["primitives"][0]["indices"]]["bufferView"]]
    data = bytearray(binary)
    struct.pack_into("<H", data, view.get("byteOffset", 0), 999)
    return _glb(tmp_path, gltf, bytes(data)), "index 999 is out of range"


def case_uri_parent(tmp_path):
    gltf, binary = _cube_parts()
    (tmp_path / "secret.bin").write_bytes(binary)
    (tmp_path / "asset").mkdir()
    gltf["buffers"][0]["uri"] = "../secret.bin"
    path = tmp_path / "asset" / "x.gltf"
    path.write_text(json.dumps(gltf))
    return path, "leaves the asset's folder"


def case_uri_absolute(tmp_path):
    gltf, binary = _cube_parts()
    (tmp_path / "abs.bin").write_bytes(binary)
    gltf["buffers"][0]["uri"] = str(tmp_path / "abs.bin")
    path = tmp_path / "x.gltf"
    path.write_text(json.dumps(gltf))
    return path, "refusing absolute URI"


def case_uri_remote(tmp_path):
    gltf, _ = _cube_parts()
    gltf["buffers"][0]["uri"] = "https://example.com/cube.bin"
    path = tmp_path / "x.gltf"
    path.write_text(json.dumps(gltf))
    return path, "refusing remote"


def case_huge_count(tmp_path):
    gltf, binary = _cube_parts()
    gltf["accessors"].append({"componentType": 5126, "type": "VEC3", "count": 10**12})
    gltf["meshes"][0]["primitives"][0]["attributes"]["_HUGE"] = len(gltf["accessors"]) - 1
    return _glb(tmp_path, gltf, binary), "far more than the file can hold"


def case_huge_byte_length(tmp_path):
    gltf, binary = _cube_parts()
    gltf["buffers"][0]["byteLength"] = 10**12
    return _glb(tmp_path, gltf, binary), "declares 1000000000000 bytes"


def case_required_extension(tmp_path):
    gltf, binary = _cube_parts()
    gltf["extensionsUsed"] = gltf["extensionsRequired"] = ["EXT_made_up_geometry"]
    return _glb(tmp_path, gltf, binary), "EXT_made_up_geometry"


CASES = [value for name, value in sorted(globals().items()) if name.startswith("case_")]


@pytest.mark.parametrize("command", READERS)
@pytest.mark.parametrize("case", CASES, ids=lambda c: c.__name__[5:])
def test_bad_input_is_one_line_exit_2_no_output(case, command, tmp_path, capsys):
    path, expected = case(tmp_path)
    before = sorted(p.name for p in path.parent.iterdir())
    status = main([command, str(path)])
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert status == 2
    assert len(lines) == 1 and lines[0].startswith("toonprep: error: "), captured.err
    assert expected in lines[0]
    assert "Traceback" not in captured.err + captured.out
    assert sorted(p.name for p in path.parent.iterdir()) == before  # no output, no temp file left


def test_nan_positions_are_reported_not_crashing(tmp_path, capsys):
    gltf, binary = _cube_parts()
    data = bytearray(binary)
    offset = gltf["bufferViews"][gltf["accessors"][0]["bufferView"]].get("byteOffset", 0)
    struct.pack_into("<f", data, offset, float("nan"))
    path = _glb(tmp_path, gltf, bytes(data))
    assert main(["inspect", str(path), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["meshes"][0]["primitives"][0]["non_finite_positions"] == 1
    from toonprep.gltf import load

    with pytest.raises(Exception, match="1 NaN or infinite positions"):
        _ = load(path).primitives()[0].positions


def test_real_process_exit_status_and_no_traceback(tmp_path):
    path, _ = case_truncated(tmp_path)
    result = subprocess.run([sys.executable, "-m", "toonprep", "inspect", str(path)], capture_output=True, text=True)
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
    debug = subprocess.run(
        [sys.executable, "-m", "toonprep", "inspect", str(path), "--debug"], capture_output=True, text=True
    )
    assert "Traceback" in debug.stderr


def test_write_is_atomic_when_interrupted(tmp_path, monkeypatch):
    from toonprep.gltf import document

    target = tmp_path / "out.glb"
    target.write_bytes(b"previous")

    def fail(*args):
        raise OSError("disk full")

    monkeypatch.setattr(document.os, "replace", fail)
    with pytest.raises(document.ToonprepError, match="cannot write .*out.glb.*: disk full"):  # one line, exit 2
        meshes.cube_document().save(target)
    assert target.read_bytes() == b"previous"
    assert [p.name for p in tmp_path.iterdir()] == ["out.glb"]
    assert np.all(np.isfinite(meshes.split_cube()[0]))
