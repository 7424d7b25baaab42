"""Corpus round trips: no edit is lossless; an added attribute keeps everything else identical and validates."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import validator
from conftest import corpus_params

from toonprep.gltf import Document, container, load


def _accessor_values(doc: Document) -> list[np.ndarray]:
    return [doc.read_accessor(i) for i in range(len(doc.json.get("accessors", [])))]


def _images(doc: Document) -> list[bytes]:
    return [doc.image_bytes(i)[0] for i in range(len(doc.json.get("images", [])))]


def _without_file_uris(gltf: dict) -> dict:
    gltf = json.loads(json.dumps(gltf))
    for item in gltf.get("buffers", []) + gltf.get("images", []):
        if not item.get("uri", "data:").startswith("data:"):
            item["uri"] = "FILE"
    return gltf


@pytest.mark.parametrize("path", corpus_params())
def test_round_trip_without_edit_is_lossless(path, tmp_path):
    doc = load(path)
    out = tmp_path / path.name
    doc.save(out)
    again = load(out)
    if doc.notes:  # compressed input is decoded: the data must survive, the JSON differs by design
        assert "KHR_draco_mesh_compression" not in out.read_bytes().decode("latin-1")
    else:
        if path.suffix == ".glb":
            original_json, original_bin = container.parse_glb(path.read_bytes())
            written_json, written_bin = container.parse_glb(out.read_bytes())
            assert written_json == original_json
            assert written_bin == original_bin
        else:  # the same JSON but for the URIs of external files, which are the output's own copies, byte-exact
            written, original = json.loads(out.read_text()), json.loads(path.read_text())
            assert _without_file_uris(written) == _without_file_uris(original)
            for key in ("buffers", "images"):
                for new, old in zip(written.get(key, []), original.get(key, []), strict=True):
                    if not old.get("uri", "data:").startswith("data:"):
                        assert new["uri"].startswith(out.stem)
                        assert (out.parent / new["uri"]).read_bytes() == (path.parent / old["uri"]).read_bytes()
    for a, b in zip(_accessor_values(doc), _accessor_values(again), strict=True):
        assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True)
    assert _images(doc) == _images(again)


@pytest.mark.parametrize("path", corpus_params())
def test_added_attribute_keeps_everything_else(path, tmp_path):
    original = load(path)
    before = _accessor_values(original)
    doc = load(path)
    for prim in doc.primitives():
        prim.set_attribute("_TEST_CHANNEL", np.linspace(0, 1, prim.vertex_count * 3, dtype=np.float32).reshape(-1, 3))
    out = tmp_path / (path.stem + ".glb")
    doc.save(out)
    again = load(out)
    after = _accessor_values(again)
    for a, b in zip(before, after[: len(before)], strict=False):
        assert np.array_equal(a, b, equal_nan=True)
    assert _images(original) == _images(again)
    for prim in again.primitives():
        np.testing.assert_array_equal(
            prim.attribute("_TEST_CHANNEL").reshape(-1), np.linspace(0, 1, prim.vertex_count * 3, dtype=np.float32)
        )

    # everything but the new accessors/views and buffer sizes is the same JSON
    def strip(gltf):
        gltf = json.loads(json.dumps(gltf))
        for mesh in gltf.get("meshes", []):
            for prim in mesh["primitives"]:
                prim["attributes"].pop("_TEST_CHANNEL", None)
        for key in ("accessors", "bufferViews", "buffers"):
            gltf.pop(key, None)
        for image in gltf.get("images", []):  # a .glb output embeds images (their bytes are compared above)
            image.pop("uri", None)
            image.pop("bufferView", None)
        return gltf

    assert strip(again.json) == strip(original.json)
    if path.suffix == ".glb" and not original.notes:
        original_bin = container.parse_glb(path.read_bytes())[1]
        written_bin = container.parse_glb(out.read_bytes())[1]
        assert written_bin[: len(original_bin)] == original_bin  # untouched bytes are never rewritten


def test_corpus_outputs_validate_with_no_new_issues(models_dir, tmp_path):
    from conftest import CORPUS

    pairs = []
    for path in CORPUS:
        doc = load(path)
        for prim in doc.primitives():
            prim.set_attribute("_TEST_CHANNEL", np.zeros((prim.vertex_count, 3), np.float32))
        out = tmp_path / path.parent.name / (path.stem + ".glb")
        doc.save(out)
        pairs.append((path, out))
    reports = validator.validate_many([p for pair in pairs for p in pair])
    failures = {
        str(src.name): validator.new_issues(reports[src], reports[out])
        for src, out in pairs
        if validator.new_issues(reports[src], reports[out])
    }
    assert failures == {}


def test_gltf_output_copies_external_files(models_dir, tmp_path):
    source = models_dir / "MorphPrimitivesTest" / "MorphPrimitivesTest.gltf"
    doc = load(source)
    doc.primitives()[0].set_attribute("_X", np.ones((doc.primitives()[0].vertex_count, 3), np.float32))
    out = tmp_path / "copy" / "morph.gltf"
    doc.save(out)
    again = load(out)
    assert _images(again) == _images(load(source))
    assert (out.parent / "morph.toonprep.bin").is_file()
    report = validator.validate(out)
    assert validator.new_issues(validator.validate(source), report) == []


def test_run_twice_gives_same_file(tmp_path):
    import meshes

    doc = meshes.cube_document()
    first = tmp_path / "first.glb"
    second = tmp_path / "second.glb"
    for source, target in ((None, first), (first, second)):
        d = doc if source is None else load(source)
        for prim in d.primitives():
            prim.set_attribute("_OUT", np.tile(np.float32([0, 1, 0]), (prim.vertex_count, 1)))
        d.record_step("test", {"value": 1})
        d.save(target)
    assert first.read_bytes() == second.read_bytes()
    shutil.copy(second, tmp_path / "third.glb")


def test_remove_nodes_and_meshes_renumbers_references():
    from toonprep.demo import demo_document
    from toonprep.errors import ToonprepError

    doc = demo_document()  # meshes/nodes 0 Body, 1 Head, 2 Hat; scene 0 = [0, 1, 2]
    doc.json["nodes"][0]["children"] = [2]
    doc.json["scenes"][0]["nodes"] = [0, 1]
    doc.json["skins"] = [{"joints": [1]}]
    doc.json["animations"] = [{"channels": [{"sampler": 0, "target": {"node": 2, "path": "scale"}}], "samplers": []}]
    with pytest.raises(ToonprepError, match="a skin uses a node that the test added"):
        doc.remove_nodes_and_meshes({1}, {1}, "the test")
    assert len(doc.json["meshes"]) == 3 and len(doc.json["nodes"]) == 3  # refused before any change
    del doc.json["skins"]
    with pytest.raises(ToonprepError, match="a node draws a mesh"):
        doc.remove_nodes_and_meshes(set(), {1}, "the test")
    doc.remove_nodes_and_meshes({1}, {1}, "the test")
    assert [m["name"] for m in doc.json["meshes"]] == ["Body", "Hat"]
    assert [n["mesh"] for n in doc.json["nodes"]] == [0, 1]
    assert doc.json["nodes"][0]["children"] == [1] and doc.json["scenes"][0]["nodes"] == [0]
    assert doc.json["animations"][0]["channels"][0]["target"]["node"] == 1


@pytest.mark.parametrize(("first", "second"), [(".glb", ".gltf"), (".gltf", ".glb"), (".gltf", ".gltf")])
def test_toonprep_output_saved_again_in_the_other_container(first, second, tmp_path):
    """A file toonprep wrote (owned views in it) can be loaded, edited and saved as .glb or .gltf, and read back."""
    import meshes

    doc = meshes.cube_document()
    prim = doc.primitives()[0]
    prim.set_attribute("_A", np.ones((prim.vertex_count, 3), np.float32))
    doc.save(tmp_path / f"one{first}")
    again = load(tmp_path / f"one{first}")
    again.primitives()[0].set_attribute("_B", np.full((prim.vertex_count, 2), 0.5, np.float32))
    out = tmp_path / "two" / f"two{second}"
    again.save(out)
    final = load(out)
    np.testing.assert_array_equal(final.primitives()[0].attribute("_A"), np.ones((prim.vertex_count, 3)))
    np.testing.assert_array_equal(final.primitives()[0].positions, meshes.split_cube()[0])
    assert validator.problems(validator.validate(out)) == {}


# ------------------------------------------------------------------------------------ external files (issue 10)
GLTF_CORPUS = (
    "10_custom_normals/10_custom_normals.gltf",
    "MorphPrimitivesTest/MorphPrimitivesTest.gltf",
    "SimpleMorph/SimpleMorph.gltf",
)


def _external_uris(path) -> list[str]:
    gltf = json.loads(path.read_text())
    return [
        item["uri"]
        for item in gltf.get("buffers", []) + gltf.get("images", [])
        if not item.get("uri", "data:").startswith("data:")
    ]


def _with_marker(doc: Document, value: float) -> Document:
    for prim in doc.primitives():
        prim.set_attribute("_MARK", np.full((prim.vertex_count, 3), value, np.float32))
    return doc


def _writable_copy(source, target):
    """A copy of a corpus folder we may write into (the corpus itself is read-only)."""
    shutil.copytree(source, target, copy_function=shutil.copyfile)
    for path in [target, *target.rglob("*")]:
        path.chmod(0o755 if path.is_dir() else 0o644)


def _same_name_copies(models_dir, tmp_path):
    """Two real .gltf assets in two folders, both named asset.gltf with a buffer asset.bin (a common export)."""
    sources = []
    for folder, name in (("a", "10_custom_normals"), ("b", "MorphPrimitivesTest")):
        target = tmp_path / folder
        _writable_copy(models_dir / name, target)
        gltf = json.loads((target / f"{name}.gltf").read_text())
        gltf["buffers"][0]["uri"] = "asset.bin"
        (target / f"{name}.bin").rename(target / "asset.bin")
        (target / f"{name}.gltf").unlink()
        (target / "asset.gltf").write_text(json.dumps(gltf))
        sources.append(target / "asset.gltf")
    return sources


def test_two_gltf_outputs_in_one_folder_share_no_file(models_dir, tmp_path):
    first_source, second_source = _same_name_copies(models_dir, tmp_path)
    out = tmp_path / "out"
    first, second = out / "first.gltf", out / "second.gltf"
    _with_marker(load(first_source), 1.0).save(first)
    _with_marker(load(second_source), 2.0).save(second)
    first_files, second_files = set(_external_uris(first)), set(_external_uris(second))
    assert first_files and second_files and not first_files & second_files
    assert all(uri.startswith("first") for uri in first_files) and all(u.startswith("second") for u in second_files)
    assert sorted(p.name for p in out.iterdir()) == sorted(first_files | second_files | {first.name, second.name})
    for source, output, value in ((first_source, first, 1.0), (second_source, second, 2.0)):
        original, again = load(source), load(output)
        for a, b in zip(_accessor_values(original), _accessor_values(again), strict=False):
            assert np.array_equal(a, b)
        assert _images(again) == _images(original)
        assert all(np.all(p.attribute("_MARK") == value) for p in again.primitives())
    reports = validator.validate_many([first_source, second_source, first, second])
    assert validator.new_issues(reports[first_source], reports[first]) == []
    assert validator.new_issues(reports[second_source], reports[second]) == []


def test_gltf_output_never_replaces_a_file_it_does_not_own(models_dir, tmp_path, capsys):
    from toonprep.errors import ToonprepError
    from toonprep_cli.main import main

    source = models_dir / "MorphPrimitivesTest" / "MorphPrimitivesTest.gltf"
    out = tmp_path / "out"
    out.mkdir()
    (out / "hero_img0.jpg").write_bytes(b"someone else's picture")
    with pytest.raises(ToonprepError, match="hero_img0.jpg.*exists and is not hero.gltf's own"):
        load(source).save(out / "hero.gltf")
    assert sorted(p.name for p in out.iterdir()) == ["hero_img0.jpg"]
    assert (out / "hero_img0.jpg").read_bytes() == b"someone else's picture"
    assert main(["build-adjacency", str(source), "-o", str(out / "hero.gltf")]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and len(captured.err.strip().splitlines()) == 1 and "hero_img0.jpg" in captured.err
    # its own files (those the previous hero.gltf references) it replaces; identical ones it leaves alone
    (out / "hero_img0.jpg").unlink()
    _with_marker(load(source), 1.0).save(out / "hero.gltf")
    bin_stat = (out / "hero.bin").stat()
    _with_marker(load(source), 2.0).save(out / "hero.gltf")
    assert (out / "hero.bin").stat().st_ino == bin_stat.st_ino  # the same bytes: the same file, not rewritten
    assert all(np.all(p.attribute("_MARK") == 2.0) for p in load(out / "hero.gltf").primitives())


def test_in_place_gltf_rewrites_only_what_toonprep_changed(models_dir, tmp_path):
    from toonprep_cli.main import main

    folder = tmp_path / "asset"
    _writable_copy(models_dir / "MorphPrimitivesTest", folder)
    asset = folder / "MorphPrimitivesTest.gltf"
    originals = {name: (folder / name).read_bytes() for name in ("MorphPrimitivesTest.bin", "uv_texture.jpg")}
    inodes = {name: (folder / name).stat().st_ino for name in originals}
    assert main(["bake-outline-normals", str(asset), "--in-place", "-q"]) == 0
    assert main(["build-adjacency", str(asset), "--in-place", "-q"]) == 0
    for name, data in originals.items():  # untouched external files: the same files, bit for bit
        assert (folder / name).read_bytes() == data and (folder / name).stat().st_ino == inodes[name]
    assert set(_external_uris(asset)) == {
        "MorphPrimitivesTest.bin",
        "uv_texture.jpg",
        "MorphPrimitivesTest.toonprep.bin",
    }
    snapshot = {p.name: p.read_bytes() for p in folder.iterdir()}
    assert main(["build-adjacency", str(asset), "--in-place", "-q"]) == 0  # a rerun changes nothing
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == snapshot
    report = validator.validate(asset)
    assert validator.new_issues(validator.validate(models_dir / "MorphPrimitivesTest" / asset.name), report) == []
    # a stranger's file under toonprep's name is not replaced, even in place
    other = tmp_path / "other"
    _writable_copy(models_dir / "MorphPrimitivesTest", other)
    (other / "MorphPrimitivesTest.toonprep.bin").write_bytes(b"not toonprep's")
    assert main(["build-adjacency", str(other / asset.name), "--in-place", "-q"]) == 2
    assert (other / "MorphPrimitivesTest.toonprep.bin").read_bytes() == b"not toonprep's"
    assert (other / asset.name).read_bytes() == (models_dir / "MorphPrimitivesTest" / asset.name).read_bytes()


@pytest.mark.parametrize("name", GLTF_CORPUS)
def test_glb_from_gltf_embeds_buffers_and_images(name, models_dir, tmp_path):
    source = models_dir / name
    out_glb, out_gltf = tmp_path / "glb" / "asset.glb", tmp_path / "gltf" / "asset.gltf"
    _with_marker(load(source), 0.5).save(out_glb)
    _with_marker(load(source), 0.5).save(out_gltf)
    assert sorted(p.name for p in out_glb.parent.iterdir()) == ["asset.glb"]  # self-contained
    gltf, _ = container.parse_glb(out_glb.read_bytes())
    assert all("uri" not in item for item in gltf.get("buffers", []) + gltf.get("images", []))
    assert all("bufferView" in image and image["mimeType"] for image in gltf.get("images", []))
    source_gltf = json.loads(source.read_text())
    external_images = [i for i in source_gltf.get("images", []) if not i.get("uri", "data:").startswith("data:")]
    assert len([u for u in _external_uris(out_gltf) if "_img" in u]) == len(external_images)  # .gltf: still external
    original = load(source)
    for output in (out_glb, out_gltf):
        again = load(output)
        assert _images(again) == _images(original)
        for a, b in zip(_accessor_values(original), _accessor_values(again), strict=False):
            assert np.array_equal(a, b)
    reports = validator.validate_many([source, out_glb, out_gltf])
    assert validator.new_issues(reports[source], reports[out_glb]) == []
    assert validator.new_issues(reports[source], reports[out_gltf]) == []
    again = load(out_glb)  # a .glb saved again as .glb: the same bytes (the embedded images are plain views now)
    again.save(tmp_path / "again.glb")
    assert (tmp_path / "again.glb").read_bytes() == out_glb.read_bytes()


def test_in_place_never_writes_over_a_file_it_keeps(models_dir, tmp_path, monkeypatch):
    """An asset whose own buffer happens to be called <stem>.toonprep.bin: toonprep's data gets another name."""
    monkeypatch.chdir(tmp_path)
    folder = Path("asset")  # relative paths, as on a command line
    _writable_copy(models_dir / "10_custom_normals", folder)
    gltf = json.loads((folder / "10_custom_normals.gltf").read_text())
    gltf["buffers"][0]["uri"] = "10_custom_normals.toonprep.bin"
    (folder / "10_custom_normals.bin").rename(folder / "10_custom_normals.toonprep.bin")
    (folder / "10_custom_normals.gltf").write_text(json.dumps(gltf))
    original = (folder / "10_custom_normals.toonprep.bin").read_bytes()
    doc = _with_marker(load(folder / "10_custom_normals.gltf"), 3.0)
    doc.save(folder / "10_custom_normals.gltf")
    assert (folder / "10_custom_normals.toonprep.bin").read_bytes() == original
    assert set(_external_uris(folder / "10_custom_normals.gltf")) == {
        "10_custom_normals.toonprep.bin",
        "10_custom_normals.toonprep_2.bin",
    }
    assert all(np.all(p.attribute("_MARK") == 3.0) for p in load(folder / "10_custom_normals.gltf").primitives())


@pytest.mark.parametrize("path", corpus_params())
def test_lifting_toonprep_data_gives_back_the_input_json(tmp_path, path):
    """A toonprep output loaded again, its own data dropped, is the input's JSON exactly: a buffer's declared
    byteLength that is not a multiple of 4 (Duck.glb: 118342, padded to 118344 before toonprep's views) and an input's
    own empty ``asset.extras`` (box_sparse.glb) included."""
    original = load(path)
    doc = _with_marker(load(path), 2.0)
    doc.record_step("marker", {})
    out = tmp_path / "out.glb"
    doc.save(out)
    again = load(out)
    for prim in again.primitives(triangles_only=False):
        prim.json["attributes"].pop("_MARK", None)
    again.unrecord_step("marker")
    again.collect_garbage()
    reference = load(path)
    reference.save(tmp_path / "reference.glb")
    again.save(tmp_path / "lifted.glb")
    assert (tmp_path / "lifted.glb").read_bytes() == (tmp_path / "reference.glb").read_bytes()
    assert again.json.get("asset") == original.json.get("asset")
