"""Bad input: one clear error line, exit status 2, no traceback, and no output file."""

from __future__ import annotations

import json
import struct
import subprocess
import sys
from pathlib import Path

import meshes
import numpy as np
import pytest

from toonprep.gltf import container
from toonprep_cli.main import main

STROKES = '{"format": "toonprep-strokes", "version": 1, "space": "world", "strokes": []}'
PIPELINE = '[[step]]\nname = "bake-outline-normals"\n'

#: Every command that reads a glTF file, as argv with {IN} (the bad file), {OUT} (a folder for outputs), {GOOD} (a
#: sound file, for commands that read two) and {STROKES} / {PIPELINE}: each bad input must fail the same way in all.
COMMANDS = {
    "inspect": ["inspect", "{IN}"],
    "check": ["check", "{IN}"],
    "check-against": ["check", "{GOOD}", "--against", "{IN}"],
    "bake-outline-normals": ["bake-outline-normals", "{IN}", "-o", "{OUT}/a.glb"],
    "bake-masks": ["bake-masks", "{IN}", "--outline-width", "curvature", "-o", "{OUT}/a.glb"],
    "build-adjacency": ["build-adjacency", "{IN}", "-o", "{OUT}/a.glb", "--sidecar", "{OUT}/side"],
    "extract-edges": ["extract-edges", "{IN}", "-o", "{OUT}/a.gltf"],
    "transfer-normals": ["transfer-normals", "{IN}", "--proxy", "sphere", "-o", "{OUT}/a.glb"],
    "transfer-normals-proxy": ["transfer-normals", "{GOOD}", "--proxy", "mesh:{IN}", "-o", "{OUT}/a.glb"],
    "edit-normals": ["edit-normals", "{IN}", "smooth", "2", "-o", "{OUT}/a.glb"],
    "bake-ramp-embed": ["bake-ramp", "--bands", "3", "-o", "{OUT}/r.png", "--embed", "{IN}", "--material", "0",
                        "--embed-output", "{OUT}/e.glb"],
    "preview": ["preview", "{IN}", "-o", "{OUT}/p.png", "--size", "64x48"],
    "preview-compare": ["preview", "{GOOD}", "--compare", "{IN}", "-o", "{OUT}/p.png", "--turntable", "2", "--gif",
                        "{OUT}/t.gif", "--size", "64x48"],
    "paint": ["paint", "{IN}", "--strokes", "{STROKES}", "-o", "{OUT}/a.glb"],
    "paint-screenshot": ["paint", "{IN}", "--screenshot", "{OUT}/s.png", "--size", "64x48"],
    "view-export": ["view", "{IN}", "--web", "--export", "{OUT}/web"],
    "run": ["run", "{PIPELINE}", "{IN}", "-o", "{OUT}/build"],
}
#: Inputs a command does not read, so it cannot see they are bad: embed-ramp adds a texture to a material and
#: keeps every accessor as it is (lossless), and view --export copies the model for three.js, so neither decodes
#: index or position values; inspect and check report NaN positions (tested in test_check.py and below); run takes
#: a folder as a folder of inputs.
NOT_READ = {("index_out_of_range", "bake-ramp-embed"), ("nan_positions", "bake-ramp-embed"),
            ("index_out_of_range", "view-export"), ("nan_positions", "view-export"),
            ("nan_positions", "inspect"), ("nan_positions", "check"), ("nan_positions", "check-against"),
            ("a_folder", "run")}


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


# Spec-invalid layouts that would be read as garbage (audit F9): refused on load by every command, not carried on.
def case_index_float(tmp_path):  # FLOAT indices: their bits read as vertex numbers
    gltf, binary = _cube_parts()
    indices = gltf["accessors"][gltf["meshes"][0]["primitives"][0]["indices"]]
    indices["componentType"], indices["count"] = 5126, indices["count"] // 2
    return _glb(tmp_path, gltf, binary), "has componentType 5126; glTF indices are unsigned integers"


def case_index_signed(tmp_path):  # SHORT indices: glTF allows only the unsigned types
    gltf, binary = _cube_parts()
    gltf["accessors"][gltf["meshes"][0]["primitives"][0]["indices"]]["componentType"] = 5122
    return _glb(tmp_path, gltf, binary), "has componentType 5122; glTF indices are unsigned integers"


def case_stride_smaller_than_element(tmp_path):  # 12-byte positions 4 bytes apart: each overlaps the next
    gltf, binary = _cube_parts()
    gltf["bufferViews"][gltf["accessors"][0]["bufferView"]]["byteStride"] = 4
    return _glb(tmp_path, gltf, binary), "accessor 0 has 12-byte elements (VEC3) but bufferView 0 has byteStride 4"


def case_sparse_not_increasing(tmp_path):  # sparse indices 5, 3, 3: glTF requires them strictly increasing
    gltf, binary = _cube_parts()
    indices, values = np.array([5, 3, 3], "<u2").tobytes() + b"\0\0", np.ones((3, 3), "<f4").tobytes()
    views = gltf["bufferViews"]
    for data, offset in ((indices, len(binary)), (values, len(binary) + len(indices))):
        views.append({"buffer": 0, "byteOffset": offset, "byteLength": len(data)})
    binary += indices + values
    gltf["buffers"][0]["byteLength"] = len(binary)
    gltf["accessors"][0]["sparse"] = {"count": 3, "indices": {"bufferView": len(views) - 2, "componentType": 5123},
                                      "values": {"bufferView": len(views) - 1}}
    return _glb(tmp_path, gltf, binary), "accessor 0 sparse indices do not strictly increase (index 1 is 3 after 5)"


def case_view_past_declared_buffer_length(tmp_path):  # the bytes are there, but the buffer's byteLength says less
    gltf, binary = _cube_parts()
    gltf["buffers"][0]["byteLength"] = len(binary) - 8
    return (_write_gltf(tmp_path, gltf, binary),
            f"bufferView 2 reads past the end of buffer 0 (its byteLength is {len(binary) - 8}, though "
            f"{len(binary)} bytes are there)")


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


def case_json_wrong_type_count(tmp_path):
    gltf, binary = _cube_parts()
    gltf["accessors"][0]["count"] = "eight"
    return _glb(tmp_path, gltf, binary), "accessor 0 has an invalid count"


def case_json_wrong_type_primitives(tmp_path):
    gltf, binary = _cube_parts()
    gltf["meshes"][0]["primitives"] = {"0": gltf["meshes"][0]["primitives"][0]}
    return _glb(tmp_path, gltf, binary), "mesh 0 must have a primitives array of objects"


def case_json_wrong_type_accessors(tmp_path):
    gltf, binary = _cube_parts()
    gltf["accessors"] = {"0": gltf["accessors"][0]}
    return _glb(tmp_path, gltf, binary), "'accessors' must be an array"


def case_json_wrong_type_node_mesh(tmp_path):
    gltf, binary = _cube_parts()
    gltf["nodes"] = [{"mesh": "0"}]
    return _glb(tmp_path, gltf, binary), "node 0 names mesh '0', which does not exist"


def case_json_not_an_object(tmp_path):
    (tmp_path / "x.gltf").write_text("[1, 2, 3]")
    return tmp_path / "x.gltf", "not a glTF file"


def case_json_not_utf8(tmp_path):
    (tmp_path / "x.gltf").write_bytes(b'{"asset": {"version": "2.0\xff"}}')
    return tmp_path / "x.gltf", "not valid UTF-8"


def case_accessor_index_out_of_range(tmp_path):
    gltf, binary = _cube_parts()
    gltf["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = 99
    return _glb(tmp_path, gltf, binary), "names accessor 99, which does not exist"


def case_nan_positions(tmp_path):
    gltf, binary = _cube_parts()
    data = bytearray(binary)
    offset = gltf["bufferViews"][gltf["accessors"][0]["bufferView"]].get("byteOffset", 0)
    struct.pack_into("<f", data, offset, float("nan"))
    return _glb(tmp_path, gltf, bytes(data)), "1 NaN or infinite positions"


def case_zero_length_buffer(tmp_path):
    gltf, _ = _cube_parts()
    gltf["buffers"][0]["byteLength"] = 0
    return _glb(tmp_path, gltf, b""), "reads past the end of buffer 0"


def case_gltf_without_its_bin(tmp_path):
    gltf, _ = _cube_parts()
    gltf["buffers"][0]["uri"] = "x.bin"
    (tmp_path / "x.gltf").write_text(json.dumps(gltf))
    return tmp_path / "x.gltf", "cannot read 'x.bin': No such file or directory"


def case_a_folder(tmp_path):
    (tmp_path / "x.glb").mkdir()
    return tmp_path / "x.glb", "Is a directory"


def case_missing(tmp_path):
    return tmp_path / "missing.glb", "No such file or directory"


def case_glTF_1(tmp_path):
    (tmp_path / "x.gltf").write_text('{"asset": {"version": "1.0"}}')
    return tmp_path / "x.gltf", "unsupported glTF version '1.0'"


# toonprep's own records (primitive.extras.toonprep) are read like any other reference: an accessor an entry names
# that is missing, negative or not an index is refused on load, before any step (was KeyError: internal error).
def _with_record(tmp_path, key, entry):
    gltf, binary = _cube_parts()
    gltf["meshes"][0]["primitives"][0]["extras"] = {"toonprep": {key: entry}}
    return _glb(tmp_path, gltf, binary)


def case_record_masks_accessor_missing(tmp_path):
    entry = {"channel": "COLOR_0", "components": "r", "offset": "r", "accessor": 999}
    return _with_record(tmp_path, "masks", entry), "toonprep record 'masks' names accessor 999, which does not exist"


def case_record_masks_accessor_negative(tmp_path):
    entry = {"channel": "COLOR_0", "components": "r", "offset": "r", "accessor": -1}
    return _with_record(tmp_path, "masks", entry), "toonprep record 'masks' names accessor -1, which does not exist"


def case_record_masks_accessor_bool(tmp_path):
    entry = {"channel": "COLOR_0", "components": "r", "offset": "r", "accessor": True}
    return _with_record(tmp_path, "masks", entry), "toonprep record 'masks': accessor must be an index, not True"


def case_record_masks_original_missing(tmp_path):
    entry = {"accessor": 999, "channel": "COLOR_0", "position": 2}
    return (_with_record(tmp_path, "masks.original.COLOR_0", entry),
            "toonprep record 'masks.original.COLOR_0' names accessor 999")


def case_record_outline_original_string(tmp_path):
    entry = {"accessor": "x", "channel": "COLOR_0", "position": 2}
    return (_with_record(tmp_path, "outline_normals.original.COLOR_0", entry),
            "toonprep record 'outline_normals.original.COLOR_0': accessor must be an index, not 'x'")


def case_record_adjacency_missing(tmp_path):
    return (_with_record(tmp_path, "adjacency", {"accessor": 50}),
            "toonprep record 'adjacency' names accessor 50, which does not exist")


def case_record_outline_channels_not_names(tmp_path):  # found by test_gltf_fuzz: was a TypeError in a warning
    entry = {"channels": ["TANGENT", 999], "space": "tangent", "encoding": "unorm8", "scope": "mesh"}
    return (_with_record(tmp_path, "outline_normals", entry),
            "toonprep record 'outline_normals': channels must be a list of attribute names")


def case_record_old_form_layer_missing(tmp_path):  # a normal layer as older versions wrote it: its start accessor
    return (_with_record(tmp_path, "transfer-normals", {"accessor": 999, "layer": 0}),
            "toonprep record 'transfer-normals' names accessor 999, which does not exist")


def case_record_layer_start_not_vec3(tmp_path):  # the start attribute of a normal layer naming the SCALAR indices
    gltf, binary = _cube_parts()
    prim = gltf["meshes"][0]["primitives"][0]
    prim["attributes"]["_TOONPREP_NORMAL_START_0"] = prim["indices"]
    prim["extras"] = {"toonprep": {"edit-normals": {"attribute": "_TOONPREP_NORMAL_START_0", "layer": 0}}}
    return _glb(tmp_path, gltf, binary), f"_TOONPREP_NORMAL_START_0 must be VEC3, accessor {prim['indices']} is not"


CASES = [value for name, value in sorted(globals().items()) if name.startswith("case_")]


def _snapshot(folder):
    return {str(p.relative_to(folder)): p.read_bytes() if p.is_file() else None for p in sorted(folder.rglob("*"))}


@pytest.fixture(scope="module")
def helpers(tmp_path_factory):
    folder = tmp_path_factory.mktemp("helpers")
    meshes.cube_document().save(folder / "good.glb")
    (folder / "strokes.json").write_text(STROKES)
    (folder / "pipeline.toml").write_text(PIPELINE)
    return {"GOOD": folder / "good.glb", "STROKES": folder / "strokes.json", "PIPELINE": folder / "pipeline.toml"}


def _one_error_line(command: str, status: int, captured) -> str:
    """Exit 2, one ``toonprep: error:`` line, no traceback, nothing on stdout; returns the error line. (run first
    names each failed file in a warning and prints its batch summary on stdout.)"""
    lines = captured.err.strip().splitlines()
    if command == "run":
        lines = [line for line in lines if not line.startswith("toonprep: warning: ")]
    assert status == 2, captured.err
    assert len(lines) == 1 and lines[0].startswith("toonprep: error: "), captured.err
    assert "Traceback" not in captured.err + captured.out
    assert captured.out == "" or command == "run", captured.out
    return lines[0]


#: A stale toonprep record is what a tool that prunes accessors leaves (gltfpack, glTF-Transform): the commands that
#: only report or render read such a file (check says what was lost, test_check_downstream.py; preview and a proxy
#: mesh need no record, preview's outlines stop in one line where they need the adjacency), as do the commands that
#: pass the records through untouched (bake-ramp --embed adds a texture, view --export copies the model) and run (its
#: step rewrites the record; a stale accessor record still stops its save); every other command refuses it on load.
REPORTERS = ("inspect", "check", "check-against", "preview", "preview-compare", "transfer-normals-proxy", "run",
             "bake-ramp-embed", "view-export")
STALE_RECORDS = [case for case in CASES if case.__name__.startswith("case_record_") and "not_vec3" not in case.__name__]
PAIRS = [(case, command) for case in CASES for command in COMMANDS if (case.__name__[5:], command) not in NOT_READ
         and not (case in STALE_RECORDS and command in REPORTERS)]


@pytest.mark.parametrize(("case", "command"), PAIRS, ids=[f"{c.__name__[5:]}-{m}" for c, m in PAIRS])
def test_bad_input_is_one_line_exit_2_no_output(case, command, tmp_path, capsys, helpers):
    path, expected = case(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    values = {"IN": str(path), "OUT": str(out), **{k: str(v) for k, v in helpers.items()}}
    before = _snapshot(tmp_path)
    status = main([part.format(**values) for part in COMMANDS[command]])
    captured = capsys.readouterr()
    line = _one_error_line(command, status, captured)
    # the reason, or (for a second file named on the command line, and run's per-file warning) the file
    told = captured.err if command == "run" else line
    assert expected in told or (command in ("run", "transfer-normals-proxy") and str(path) in told), told
    after = _snapshot(tmp_path)
    if command == "run":  # the batch's cache folder (its bookkeeping) may be made; no output file
        after = {k: v for k, v in after.items() if ".toonprep-cache" not in k and k != "out/build"}
    assert after == before  # no output, no temporary file, the input as it was


#: Every output a command writes to a path it is given: argv with {IN} (a sound input), {STROKES} and {O} (the
#: output under test), and the suffix that output takes.
WRITERS = {
    "bake-outline-normals": (["bake-outline-normals", "{IN}", "-o", "{O}"], ".glb"),
    "bake-masks": (["bake-masks", "{IN}", "--outline-width", "curvature", "-o", "{O}"], ".glb"),
    "build-adjacency": (["build-adjacency", "{IN}", "-o", "{O}"], ".glb"),
    "extract-edges": (["extract-edges", "{IN}", "-o", "{O}"], ".gltf"),
    "transfer-normals": (["transfer-normals", "{IN}", "--proxy", "sphere", "-o", "{O}"], ".glb"),
    "edit-normals": (["edit-normals", "{IN}", "smooth", "2", "-o", "{O}"], ".glb"),
    "paint": (["paint", "{IN}", "--strokes", "{STROKES}", "-o", "{O}"], ".glb"),
    "bake-ramp": (["bake-ramp", "--bands", "3", "-o", "{O}"], ".png"),
    "bake-ramp-embed": (["bake-ramp", "--bands", "3", "--embed", "{IN}", "--material", "0", "--embed-output", "{O}"],
                        ".glb"),
    "preview": (["preview", "{IN}", "-o", "{O}", "--size", "64x48"], ".png"),
    "preview-gif": (["preview", "{IN}", "--turntable", "2", "--gif", "{O}", "--size", "64x48"], ".gif"),
    "paint-screenshot": (["paint", "{IN}", "--screenshot", "{O}", "--size", "64x48"], ".png"),
}


def _bad_output(where: str, folder: Path, source: Path, suffix: str) -> Path:
    """The output path of each kind of mistake (making what stands in its way)."""
    if where == "the-input":  # without --in-place
        return source
    if where == "a-folder":
        (folder / f"taken{suffix}").mkdir()
        return folder / f"taken{suffix}"
    if where == "under-a-file":
        (folder / "file").write_text("a file, not a folder")
        return folder / "file" / f"x{suffix}"
    return folder / "x.obj"  # wrong-suffix


@pytest.mark.parametrize("where", ["the-input", "a-folder", "under-a-file", "wrong-suffix"])
@pytest.mark.parametrize("command", WRITERS)
def test_a_bad_output_path_is_one_line_exit_2_nothing_written(command, where, tmp_path, capsys, helpers):
    source = tmp_path / "in.glb"
    meshes.cube_document().save(source)
    template, suffix = WRITERS[command]
    target = _bad_output(where, tmp_path, source, suffix)
    before = _snapshot(tmp_path)
    status = main([part.format(IN=source, STROKES=helpers["STROKES"], O=target) for part in template])
    line = _one_error_line(command, status, capsys.readouterr())
    assert target.name in line or str(target.parent) in line or "the input" in line, line  # it says which path
    assert _snapshot(tmp_path) == before  # nothing written, the input as it was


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


@pytest.mark.parametrize("case", STALE_RECORDS, ids=[c.__name__[5:] for c in STALE_RECORDS])
@pytest.mark.parametrize("command", REPORTERS)
def test_a_stale_record_is_read_by_the_reporting_commands(case, command, tmp_path, capsys, helpers):
    path, _ = case(tmp_path)
    values = {"IN": str(path), "OUT": str(tmp_path), **{k: str(v) for k, v in helpers.items()}}
    status = main([part.format(**values) for part in COMMANDS[command]])
    captured = capsys.readouterr()
    if command in ("inspect", "check", "check-against"):  # a report (check: 1 where it finds a loss), not a refusal
        assert status in (0, 1) and "error" not in captured.err, captured.err
    elif status != 0:
        _one_error_line(command, status, captured)
    assert "internal error" not in captured.err and "Traceback" not in captured.err, captured.err
