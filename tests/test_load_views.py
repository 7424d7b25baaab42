"""Loading a .glb copies nothing: its BIN chunk and the owned views lifted out of it are read-only views of the
file's bytes (issue 13: load time and memory on large meshes). Every other test that loads a file checks that
the bytes stay right; these check that they are views, and that what works on bytes works on them."""

from __future__ import annotations

import copy
import resource
import signal

import meshes
import numpy as np
import pytest

from toonprep.errors import ToonprepError
from toonprep.gltf import container, load
from toonprep.gltf.build import add_mesh, new_document


def _foreign_cube(tmp_path):
    """A cube .glb as another tool writes it: one BIN chunk, no view of it toonprep's own."""
    gltf, binary = container.parse_glb(meshes.cube_document().to_glb())
    for view in gltf["bufferViews"]:
        view.pop("name", None)
    gltf["asset"].pop("extras", None)
    path = tmp_path / "cube.glb"
    path.write_bytes(container.build_glb(gltf, binary))
    return path


def test_bin_chunk_and_lifted_views_are_views_of_the_file(tmp_path):
    """A toonprep-written file (all its views are owned) and a file with foreign data before the owned views."""
    positions = np.arange(36, dtype=np.float32).reshape(-1, 3)
    doc = new_document("views")
    add_mesh(doc, "a", {"POSITION": positions}, np.arange(12, dtype=np.uint32).reshape(-1, 3))
    path = tmp_path / "owned.glb"
    doc.save(path)
    loaded = load(path)
    assert loaded._owned, "a toonprep-written file has owned views"
    files = {id(view.obj) for view in loaded._owned.values()}
    assert len(files) == 1 and all(isinstance(v, memoryview) and v.readonly for v in loaded._owned.values())
    assert np.array_equal(loaded.primitives()[0].positions, positions)
    assert not loaded.primitives()[0].positions.flags.writeable  # read-only, as before: no kernel compiles twice

    cube = load(_foreign_cube(tmp_path))
    assert isinstance(cube.buffers[0], memoryview) and cube.buffers[0].readonly
    cube.primitives()[0].set_attribute("TEXCOORD_3", np.zeros((cube.primitives()[0].vertex_count, 2), np.float32))
    mixed = tmp_path / "mixed.glb"
    cube.save(mixed)
    again = load(mixed)
    assert isinstance(again.buffers[0], memoryview) and again._owned
    assert {id(v.obj) for v in again._owned.values()} == {id(again.buffers[0].obj)}  # one read, no copies
    assert again.to_glb() == mixed.read_bytes()


def test_a_loaded_document_deep_copies_and_saves_everywhere(tmp_path):
    """copy.deepcopy shares the immutable buffers and copies the JSON; .glb and .gltf outputs (the buffer views go
    to a .bin, an in-place save leaves it alone) are the same bytes as from the original."""
    source = _foreign_cube(tmp_path)
    doc = load(source)
    clone = copy.deepcopy(doc)
    clone.json["asset"]["generator"] = "changed"
    assert doc.json["asset"].get("generator") != "changed"
    assert clone.to_glb() != doc.to_glb() and copy.deepcopy(doc).to_glb() == doc.to_glb()

    gltf = tmp_path / "out" / "cube.gltf"
    doc.save(gltf)
    bin_file = gltf.parent / "cube.bin"
    assert bin_file.read_bytes() == bytes(doc.buffers[0])
    before = bin_file.stat()
    reread = load(gltf)
    reread.save(gltf)  # in place: the .bin holds these bytes already and is not rewritten
    after = bin_file.stat()
    assert (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns)
    assert load(gltf).to_glb() == doc.to_glb()


def test_a_glb_is_written_from_its_parts_without_joining_them(tmp_path):
    """Saving hands the writer the buffer and owned views' own bytes (no joined copy of the file in memory); the file
    is to_glb()'s bytes, also when the write fails and nothing is left (RLIMIT_FSIZE)."""
    source = _foreign_cube(tmp_path)
    doc = load(source)
    prim = doc.primitives()[0]
    prim.set_attribute("TEXCOORD_3", np.ones((prim.vertex_count, 2), np.float32))
    target = tmp_path / "out.glb"
    parts = doc.output_files(target)[target]
    assert isinstance(parts, list) and any(part is doc.buffers[0] for part in parts)
    assert {id(v) for v in doc._owned.values()} <= {id(part) for part in parts}
    doc.save(target)
    assert target.read_bytes() == doc.to_glb() == b"".join(parts)
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    previous = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (len(doc.to_glb()) - 1, hard))
    try:
        with pytest.raises(ToonprepError, match="File too large"):
            doc.save(tmp_path / "limited.glb")
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
        signal.signal(signal.SIGXFSZ, previous)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cube.glb", "out.glb"]
