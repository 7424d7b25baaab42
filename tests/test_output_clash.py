"""Two outputs of one run that are one file: the one error line names both outputs as the user named them
(toonprep.gltf.atomic.merge_outputs with Outputs roles), nothing is written."""

from __future__ import annotations

import json

import pytest

from toonprep.errors import ToonprepError
from toonprep.gltf import load
from toonprep.gltf.atomic import Outputs, merge_outputs, write_files_atomic
from toonprep_cli.main import main


def test_both_roles_are_named(tmp_path):
    report, output = Outputs(), Outputs()
    report.add(tmp_path / "out.glb", b"report", "--report")
    output.add(tmp_path / "sub" / ".." / "out.glb", b"model", "--output")
    with pytest.raises(ToonprepError) as err:
        merge_outputs(report, output)
    assert str(err.value) == (f"--report and --output name the same file {str(tmp_path / 'sub' / '..' / 'out.glb')!r}"
                              ": give each output its own path")
    with pytest.raises(ToonprepError, match=r"^--report and --preview name the same file '.*out\.glb'"):
        report.add(tmp_path / "out.glb", b"picture", "--preview")  # one group: the second would replace the first


def test_files_without_a_role_are_named_by_others_or_their_path(tmp_path):
    extra = Outputs(others="the glTF output")
    extra.add(tmp_path / "a.bin", b"strokes", "--record")
    with pytest.raises(ToonprepError, match=r"^--record and the glTF output name the same file '.*a\.bin'"):
        merge_outputs(extra, {tmp_path / "a.bin": b"buffer", tmp_path / "a.gltf": b"{}"})
    with pytest.raises(ToonprepError, match=r"^'.*a\.bin' and '.*x/\.\./a\.bin' are the same file"):
        write_files_atomic({tmp_path / "a.bin": b"1", tmp_path / "x" / ".." / "a.bin": b"2"})
    assert list(tmp_path.iterdir()) == []


def _gltf_with_a_png_file(models_dir, folder):
    """BoxTextured as a .gltf whose image is a file of its own (``tex.png``), as exporters write it."""
    source = models_dir / "BoxTextured.glb"
    if not source.exists():
        pytest.skip("BoxTextured.glb not in the models folder")
    load(source).save(folder / "box.gltf")
    gltf = json.loads((folder / "box.gltf").read_text())
    image = gltf["images"][0]
    view = gltf["bufferViews"][image.pop("bufferView")]
    data = (folder / gltf["buffers"][view["buffer"]]["uri"]).read_bytes()
    png = data[view.get("byteOffset", 0):view.get("byteOffset", 0) + view["byteLength"]]
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    (folder / "tex.png").write_bytes(png)
    image["uri"] = "tex.png"
    (folder / "box.gltf").write_text(json.dumps(gltf))
    return folder / "box.gltf"


def test_a_ramp_png_that_is_the_embed_outputs_image_file_names_both(models_dir, tmp_path, capsys):
    """bake-ramp -o out/box_img0.png --embed box.gltf --embed-output out/box.gltf: the glTF output writes its image
    as box_img0.png, the file -o names; found only when the files are merged, after the work."""
    source = _gltf_with_a_png_file(models_dir, tmp_path)
    out = tmp_path / "out"
    status = main(["bake-ramp", "--preset", "soft-skin", "-o", str(out / "box_img0.png"), "--embed", str(source),
                   "--material", "Texture", "--embed-output", str(out / "box.gltf")])
    captured = capsys.readouterr()
    assert status == 2 and captured.out == "", captured
    assert captured.err.splitlines() == [
        f"toonprep: error: -o and --embed-output name the same file {str(out / 'box_img0.png')!r}: give each output "
        "its own path"]
    assert not out.exists()
    # with its own path each is written
    assert main(["bake-ramp", "--preset", "soft-skin", "-o", str(out / "ramp.png"), "--embed", str(source),
                 "--material", "Texture", "--embed-output", str(out / "box.gltf"), "-q"]) == 0
    assert {"ramp.png", "box.gltf", "box_img0.png"} <= {p.name for p in out.iterdir()}


def test_of_several_clashes_the_typed_path_is_named(tmp_path):
    """A .gltf output and another .gltf output of the same name clash on every file they write; the line names the
    one the user typed (a.gltf), not the first file the two share (a.bin, saved beside it)."""
    proxy = Outputs(others="the glTF output")
    proxy.add(tmp_path / "a.bin", b"proxy buffer", "--save-proxy", typed=False)
    proxy.add(tmp_path / "a.gltf", b"{}", "--save-proxy")
    assert proxy.typed == {tmp_path / "a.gltf"}
    with pytest.raises(ToonprepError) as err:
        merge_outputs(proxy, {tmp_path / "a.bin": b"buffer", tmp_path / "a.gltf": b"{}"})
    assert str(err.value) == (f"--save-proxy and the glTF output name the same file {str(tmp_path / 'a.gltf')!r}: "
                              "give each output its own path")
    # typed in the first group, spelled otherwise in the second: the typed spelling is named
    typed, beside = Outputs(), Outputs()
    typed.add(tmp_path / "a.gltf", b"{}", "-o")
    beside.add(tmp_path / "x" / ".." / "a.gltf", b"report", "--report", typed=False)
    with pytest.raises(ToonprepError) as err:
        merge_outputs(typed, beside)
    assert str(err.value).startswith(f"-o and --report name the same file {str(tmp_path / 'a.gltf')!r}:")
    # no typed path among the clashes: the first clash, as before
    untyped = Outputs(others="the glTF output")
    untyped.add(tmp_path / "a.bin", b"1", "--save-proxy", typed=False)
    with pytest.raises(ToonprepError, match=r"same file '.*a\.bin'"):
        merge_outputs(untyped, {tmp_path / "a.bin": b"2"})
    assert list(tmp_path.iterdir()) == []


def test_transfer_normals_save_proxy_and_output_on_one_gltf_names_it(models_dir, tmp_path, capsys):
    """transfer-normals Duck.glb --save-proxy a.gltf -o a.gltf: the line names a.gltf (both were typed so), not
    a.toonprep.bin or a.bin (files both would save beside it); nothing is written."""
    source = models_dir / "Duck.glb"
    if not source.exists():
        pytest.skip("Duck.glb not in the models folder")
    target = tmp_path / "a.gltf"
    status = main(["transfer-normals", str(source), "--proxy", "smoothed", "--save-proxy", str(target),
                   "-o", str(target)])
    captured = capsys.readouterr()
    assert status == 2 and captured.out == "", captured
    assert captured.err.splitlines() == [
        f"toonprep: error: --save-proxy and the glTF output name the same file {str(target)!r}: give each output its "
        "own path"]
    assert list(tmp_path.iterdir()) == []
