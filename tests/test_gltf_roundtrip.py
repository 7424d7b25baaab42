"""Corpus round trips: no edit is lossless; an added attribute keeps everything else identical and validates."""

from __future__ import annotations

import json
import shutil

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
