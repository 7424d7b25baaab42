"""toonprep bake-ramp end to end: files written, exit status 2 on bad input, the embed step in real GLBs.

Oracles: PNG decoding by Pillow and VTK (libpng), band values by integer arithmetic, the GLB container parsed
here by hand (JSON chunk + BIN chunk, bufferView slices), and the Khronos glTF-Validator.
"""

import io
import json
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import validator
from conftest import CORPUS, MODELS
from PIL import Image
from test_ramp import decode_png, srgb_encode

from toonprep.errors import ToonprepError
from toonprep.gltf import load
from toonprep.gltf.build import add_material, add_mesh, new_document
from toonprep.steps import embed_ramp
from toonprep_cli.main import main


def run_cli(*argv: str) -> int:
    return main(["bake-ramp", *argv])


def read_glb(path: Path) -> tuple[dict, bytes]:
    data = path.read_bytes()
    assert data[:4] == b"glTF"
    length = struct.unpack_from("<I", data, 12)[0]
    gltf = json.loads(data[20 : 20 + length])
    binary = b""
    if 20 + length < len(data):
        bin_length = struct.unpack_from("<I", data, 20 + length)[0]
        binary = data[28 + length : 28 + length + bin_length]
    return gltf, binary


def glb_image(gltf: dict, binary: bytes, image: int) -> bytes:
    view = gltf["bufferViews"][gltf["images"][image]["bufferView"]]
    start = view.get("byteOffset", 0)
    return binary[start : start + view["byteLength"]]


@pytest.fixture
def tiny_glb(tmp_path: Path) -> Path:
    doc = new_document("test")
    material = add_material(doc, "Skin", (1.0, 0.8, 0.7, 1.0))
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=np.float32)
    normals = np.array([[0, 0, 1]] * 3, dtype=np.float32)
    add_mesh(doc, "tri", {"POSITION": positions, "NORMAL": normals}, np.array([[0, 1, 2]]), material=material)
    path = tmp_path / "tiny.glb"
    doc.save(path)
    return path


def test_stops_write_an_srgb_png(tmp_path):
    out = tmp_path / "ramp.png"
    assert (
        run_cli("--stops", "0:#000000,0.5:#ff0000", "--interpolation", "constant", "--width", "8", "-o", str(out)) == 0
    )
    image = Image.open(out)
    assert image.info["srgb"] == 0 and image.size == (8, 1)
    assert np.array(image)[0].tolist() == [[0, 0, 0]] * 4 + [[255, 0, 0]] * 4


def test_bands_3_linear_reproduces_the_banded_shader(tmp_path):
    out = tmp_path / "bands.png"
    assert run_cli("--bands", "3", "--floor", "0.12", "--linear", "--width", "256", "-o", str(out)) == 0
    codes = decode_png(out.read_bytes())[0, :, 0]
    expected = [max(-(-(2 * i + 1) * 3 // 512) / 3, 0.12) for i in range(256)]
    expected[0] = 0.12  # texel 0: what every unlit pixel (N·L <= 0) reads; the banded shader gives the floor
    assert codes.tolist() == [int(np.floor(v * 65535 + 0.5)) for v in expected]
    assert Image.open(out).info["gamma"] == pytest.approx(1.0)


def test_from_file_writes_atlas_listing_and_preview(tmp_path):
    toml = tmp_path / "ramps.toml"
    toml.write_text(
        '[[ramp]]\nname = "warm"\nstops = "0:#ff8000"\n\n'
        '[[ramp]]\nname = "bands"\nbands = 4\nfloor = 0.3\n\n'
        '[[ramp]]\nname = "lightwarp"\npreset = "tf2-lightwarp"\n'
    )
    out, preview = tmp_path / "atlas.png", tmp_path / "preview.png"
    assert (
        run_cli("--from", str(toml), "--height", "2", "--width", "64", "-o", str(out), "--preview", str(preview)) == 0
    )
    listing = json.loads(out.with_suffix(".json").read_text())
    assert listing["image"] == "atlas.png" and (listing["width"], listing["height"]) == (64, 6)
    codes = np.array(Image.open(out))
    assert codes.shape == (6, 64, 3)
    rows = {entry["name"]: entry for entry in listing["ramps"]}
    assert [entry["row"] for entry in listing["ramps"]] == [0, 2, 4]
    assert np.all(codes[rows["warm"]["row"] : rows["warm"]["row"] + 2] == [255, 128, 0])
    bands = codes[rows["bands"]["row"], :, 0]
    expected = [max(-(-(2 * i + 1) * 4 // 128) / 4, 0.3) for i in range(64)]
    assert np.all(np.abs(bands - np.array([srgb_encode(v) * 255 for v in expected])) <= 0.5 + 1e-9)
    assert rows["lightwarp"]["scale"] == 2.0 and rows["lightwarp"]["indexing"] == "half-lambert"
    picture = Image.open(preview)
    assert picture.info["srgb"] == 0 and picture.size[1] > picture.size[0] > 0


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--stops", "0:#000,1.5:#fff"], "outside 0..1"),
        (["--stops", "0:#000,0.8:#fff,0.6:#f00"], "not sorted"),
        (["--stops", "0:#000,1:#12"], "bad colour"),
        (["--stops", "0:#000,1:#fff", "--width", "0"], "width"),
        (["--bands", "3", "--height", "0"], "height"),
        (["--bands", "3", "--interpolation", "smooth"], "does not apply"),
        (["--preset", "nope"], "unknown preset"),
        (["--bands", "3", "--hue-shift", "500"], "hue shift"),
        (["--bands", "3", "--shadow-color", "blue"], "bad colour"),
        (["--bands", "3", "--material", "Skin"], "goes with --embed"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, argv, message):
    out = tmp_path / "ramp.png"
    assert run_cli(*argv, "-o", str(out)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("toonprep: error: ") and message in err[0]
    assert not out.exists()


def test_from_file_refuses_command_line_ramp_options(tmp_path, capsys):
    toml = tmp_path / "ramps.toml"
    toml.write_text('[[ramp]]\nname = "a"\nstops = "0:#000"\n')
    assert run_cli("--from", str(toml), "--interpolation", "smooth", "-o", str(tmp_path / "a.png")) == 2
    assert "per ramp" in capsys.readouterr().err


def test_no_output_given(capsys):
    assert run_cli("--bands", "3") == 2
    assert "-o" in capsys.readouterr().err


def test_embed_is_lossless_valid_and_holds_the_png(tmp_path, tiny_glb):
    out_glb, out_png = tmp_path / "out.glb", tmp_path / "ramp.png"
    argv = ["--preset", "cel-anime", "--hue-shift", "10", "--embed", str(tiny_glb), "--material", "Skin"]
    assert run_cli(*argv, "--embed-output", str(out_glb), "-o", str(out_png)) == 0
    before, before_bin = read_glb(tiny_glb)
    after, after_bin = read_glb(out_glb)
    # The image bytes in the GLB are the PNG's.
    ramp = after["materials"][0]["extras"]["toonprep"]["ramp"]
    texture = after["textures"][ramp["texture"]]
    assert glb_image(after, after_bin, texture["source"]) == out_png.read_bytes()
    assert after["images"][texture["source"]]["mimeType"] == "image/png"
    assert after["samplers"][texture["sampler"]] == {
        "magFilter": 9728,
        "minFilter": 9728,
        "wrapS": 33071,
        "wrapT": 33071,
    }
    assert ramp == {"texture": ramp["texture"], "indexing": "half-lambert", "scale": 1.0, "v": 0.5}
    # Lossless: the original BIN bytes are untouched and the rest of the JSON is as it was.
    assert after_bin[: len(before_bin)] == before_bin
    assert after["bufferViews"][: len(before["bufferViews"])] == before["bufferViews"]
    for key in ("accessors", "meshes", "nodes", "scenes"):
        assert after[key] == before[key]
    material = dict(after["materials"][0])
    del material["extras"]
    assert material == before["materials"][0]
    steps = after["asset"]["extras"]["toonprep"]["steps"]
    assert [s["name"] for s in steps] == ["embed-ramp"] and steps[0]["options"]["ramp"]["preset"] == "cel-anime"
    reports = validator.validate_many([tiny_glb, out_glb])
    assert validator.new_issues(reports[tiny_glb], reports[out_glb]) == []


def test_embed_twice_replaces_and_is_idempotent(tmp_path, tiny_glb):
    first, second, third = tmp_path / "a.glb", tmp_path / "b.glb", tmp_path / "c.glb"
    assert run_cli("--bands", "3", "--embed", str(tiny_glb), "--material", "Skin", "--embed-output", str(first)) == 0
    assert (
        run_cli("--preset", "two-tone", "--embed", str(first), "--material", "Skin", "--embed-output", str(second)) == 0
    )
    assert run_cli("--bands", "3", "--embed", str(second), "--material", "Skin", "--embed-output", str(third)) == 0
    assert first.read_bytes() == third.read_bytes()
    gltf, binary = read_glb(second)
    assert len(gltf["images"]) == len(gltf["textures"]) == len(gltf["samplers"]) == 1
    assert gltf["materials"][0]["extras"]["toonprep"]["ramp"]["indexing"] == "half-lambert"
    expected = embed_ramp.ramp_png_bytes(embed_ramp.Options(material="Skin", ramp={"preset": "two-tone"}))[0]
    assert glb_image(gltf, binary, 0) == expected


def test_embed_errors(tmp_path, tiny_glb, capsys):
    out = tmp_path / "out.glb"
    assert run_cli("--bands", "3", "--embed", str(tiny_glb), "--material", "Hair", "--embed-output", str(out)) == 2
    assert "no material 'Hair'" in capsys.readouterr().err and not out.exists()
    assert run_cli("--bands", "3", "--embed", str(tiny_glb)) == 2
    assert "--material" in capsys.readouterr().err
    assert run_cli("--bands", "3", "--embed", str(tmp_path / "missing.glb"), "--material", "Skin") == 2
    assert "cannot read" in capsys.readouterr().err


@pytest.mark.skipif(not CORPUS, reason=f"real model corpus not found at {MODELS}")
def test_embed_into_every_corpus_model_adds_no_validator_issue(tmp_path):
    pairs = []
    for i, model in enumerate(CORPUS):
        materials = load(model).json.get("materials")
        if not materials:
            continue
        name = materials[0].get("name")
        if name is None or sum(m.get("name") == name for m in materials) > 1:
            name = "0"  # the first material by index
        out = tmp_path / f"{i}_{model.stem}.glb"
        argv = ["--preset", "soft-skin", "--embed", str(model), "--material", name, "--embed-output", str(out), "-q"]
        assert run_cli(*argv, "--linear") == 0, model
        gltf, binary = read_glb(out)
        ramp = gltf["materials"][0]["extras"]["toonprep"]["ramp"]
        image = gltf["textures"][ramp["texture"]]["source"]
        assert Image.open(io.BytesIO(glb_image(gltf, binary, image))).info["gamma"] == pytest.approx(1.0)
        pairs.append((model, out))
    assert pairs
    reports = validator.validate_many([p for pair in pairs for p in pair])
    for model, out in pairs:
        assert validator.new_issues(reports[model], reports[out]) == [], model


def test_the_installed_entry_point_exits_2(tmp_path):
    out = tmp_path / "ramp.png"
    argv = [sys.executable, "-m", "toonprep_cli", "bake-ramp", "--stops", "0:#000,1.5:#fff", "-o", str(out)]
    result = subprocess.run(argv, capture_output=True, text=True, timeout=60, check=False)
    assert result.returncode == 2
    assert result.stderr.strip() == "toonprep: error: stop position 1.5 is outside 0..1"
    assert not out.exists()


def test_step_keeps_other_extras_and_refuses_odd_ones(tiny_glb):
    doc = load(tiny_glb)
    doc.json["materials"][0]["extras"] = {"artist": "kim", "toonprep": {"note": 1}}
    report = embed_ramp.apply(doc, embed_ramp.Options(material="0", ramp={"bands": 4}))
    extras = doc.json["materials"][0]["extras"]
    assert extras["artist"] == "kim" and extras["toonprep"]["note"] == 1
    assert extras["toonprep"]["ramp"] == {"texture": report["texture"], "indexing": "lambert", "scale": 1.0, "v": 0.5}
    doc.json["materials"][0]["extras"] = "a string"
    with pytest.raises(ToonprepError, match="not an object"):
        embed_ramp.apply(doc, embed_ramp.Options(material="Skin"))
    doc.json["materials"].append({"name": "Skin"})
    with pytest.raises(ToonprepError, match="2 materials are called 'Skin'"):
        embed_ramp.apply(doc, embed_ramp.Options(material="Skin"))
    with pytest.raises(ToonprepError, match="outside 0..1"):
        embed_ramp.apply(doc, embed_ramp.Options(material="1", ramp={"stops": "2:#fff"}))
    assert "extras" not in doc.json["materials"][1]


def test_preview_sphere_is_drawn_by_the_toon_shader_with_the_ramp(tmp_path, renderer):
    """With OpenGL the --preview sphere comes from shaders/toon.frag: its inside shows exactly the ramp's colours."""
    from scipy import ndimage

    out, preview = tmp_path / "bands.png", tmp_path / "preview.png"
    assert run_cli("--bands", "3", "--floor", "0.12", "--width", "96", "-o", str(out), "--preview", str(preview)) == 0
    ramp = np.array(Image.open(out))[0]
    picture = np.array(Image.open(preview).convert("RGB"))
    size = 160
    margin = size // 10
    sphere = picture[margin : margin + size, 3 * margin + 2 * size - margin : 2 * margin + 3 * size]
    background = picture[0, 0]
    inside = ndimage.binary_erosion((sphere != background).any(axis=-1), iterations=2)  # off the MSAA rim
    colours, counts = np.unique(sphere[inside], axis=0, return_counts=True)
    in_ramp = (colours[:, None, :] == ramp[None, :, :]).all(axis=-1).any(axis=1)
    # MSAA may blend a pixel where a band edge meets a triangle edge; everything else is a ramp texel exactly
    assert counts[~in_ramp].sum() <= 0.001 * counts.sum()
    assert in_ramp.sum() == 4 and counts[in_ramp].min() > 1000  # the floor and the three bands on a lit sphere
