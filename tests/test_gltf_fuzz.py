"""Fuzzing the reader: mutated real files must only ever raise ToonprepError (never another exception).

Three mutators: random bytes anywhere in a GLB, structural edits of the JSON of real files (values swapped for
other types, numbers, out-of-range indices; keys deleted), and random JSON trees under a valid asset header.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import os
import random

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from toonprep.errors import ToonprepError
from toonprep.gltf import Document, container, mesh_instances
from toonprep.inspection import inspect_document
from toonprep_cli.main import main


def _exercise(doc: Document) -> None:
    """Everything a step or inspect reads."""
    for prim in doc.primitives():
        _ = prim.triangles
        for name in prim.attributes:
            prim.attribute(name)
        for t in range(prim.target_count):
            for name in prim.json["targets"][t]:
                prim.target_attribute(t, name)
    mesh_instances(doc)
    inspect_document(doc)
    doc.to_glb()


def _seed_files():
    import meshes
    from conftest import CORPUS

    seeds = [meshes.cube_document().to_glb()]
    seeds += [p.read_bytes() for p in CORPUS if p.suffix == ".glb" and p.stat().st_size < 200_000]
    return seeds


SEEDS = _seed_files()


@settings(max_examples=600, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, len(SEEDS) - 1),
    edits=st.lists(st.tuples(st.floats(0, 1), st.integers(0, 255)), min_size=1, max_size=8),
    cut=st.one_of(st.none(), st.floats(0, 1)),
)
def test_fuzz_glb_reader_only_raises_toonprep_errors(seed, edits, cut, tmp_path_factory):
    """Mutated real files: every failure must be a ToonprepError, never another exception."""
    data = bytearray(SEEDS[seed])
    for where, value in edits:
        data[min(int(where * len(data)), len(data) - 1)] = value
    if cut is not None:
        data = data[: int(cut * len(data))]
    path = tmp_path_factory.mktemp("fuzz") / "f.glb"
    path.write_bytes(bytes(data))
    try:
        _exercise(Document.load(path))
    except ToonprepError:
        pass


@settings(max_examples=300, deadline=None)
@given(
    tree=st.recursive(
        st.none() | st.booleans() | st.integers(-5, 10**13) | st.text(max_size=5),
        lambda children: (
            st.lists(children, max_size=4)
            | st.dictionaries(
                st.sampled_from(
                    [
                        "buffer",
                        "bufferView",
                        "byteLength",
                        "byteOffset",
                        "count",
                        "componentType",
                        "type",
                        "uri",
                        "accessors",
                        "bufferViews",
                        "buffers",
                        "meshes",
                        "primitives",
                        "attributes",
                        "POSITION",
                        "indices",
                        "sparse",
                        "nodes",
                        "children",
                        "mode",
                    ]
                ),
                children,
                max_size=5,
            )
        ),
        max_leaves=30,
    )
)
def test_fuzz_json_structure_only_raises_toonprep_errors(tree, tmp_path_factory):
    """Structurally random JSON under a valid asset header: only ToonprepError may escape."""
    gltf = tree if isinstance(tree, dict) else {"meshes": tree}
    gltf = dict(gltf, asset={"version": "2.0"})
    path = tmp_path_factory.mktemp("fuzzjson") / "f.gltf"
    path.write_text(json.dumps(gltf))
    try:
        _exercise(Document.load(path))
    except ToonprepError:
        pass


PARTS = [container.parse_glb(data) for data in SEEDS]
REPLACEMENTS = [-1, 0, 1, 2, 3, 4, 7, 65535, 2**31, 2**40, None, "x", [], {}, 1.5, True, "SCALAR", "MAT4", 5121, 5126]


def _paths(value, path=()):
    yield path
    children = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for key, child in children:
        yield from _paths(child, path + (key,))


def _edit(root: dict, path: tuple, rng: random.Random, values: list = REPLACEMENTS) -> None:
    """One edit at ``path`` under ``root``: the entry deleted (a dict's, 15%) or replaced by a fresh copy of one of
    ``values`` (a copy: an edit inside it later cannot make a cycle)."""
    parent = root
    for key in path[:-1]:
        parent = parent[key]
    if isinstance(parent, dict) and rng.random() < 0.15:
        del parent[path[-1]]
    else:
        parent[path[-1]] = copy.deepcopy(rng.choice(values))


@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, len(PARTS) - 1), rng_seed=st.integers(0, 2**32 - 1), edits=st.integers(1, 4))
def test_fuzz_structural_json_edits_only_raise_toonprep_errors(seed, rng_seed, edits, tmp_path_factory):
    rng = random.Random(rng_seed)
    gltf, binary = PARTS[seed]
    gltf = json.loads(json.dumps(gltf))
    for _ in range(edits):
        _edit(gltf, rng.choice(list(_paths(gltf))[1:]), rng)
    target = tmp_path_factory.mktemp("fuzzedit") / "f.glb"
    target.write_bytes(container.build_glb(gltf, binary))
    try:
        _exercise(Document.load(target))
    except ToonprepError:
        pass


# ------------------------------------------------------------------------------------------------ the commands
#: Commands run on fuzzed files, with {IN} and {OUT}: as a user runs them. Only ``check`` may exit 1 (findings).
COMMAND_LINES = [
    ["inspect", "{IN}"],
    ["check", "{IN}"],
    ["bake-outline-normals", "{IN}", "-o", "{OUT}/a.glb"],
    ["bake-outline-normals", "{IN}", "--preset", "liltoon", "--overwrite", "-o", "{OUT}/a.gltf"],
    ["build-adjacency", "{IN}", "-o", "{OUT}/a.glb", "--sidecar", "{OUT}/side"],
    ["extract-edges", "{IN}", "-o", "{OUT}/a.glb"],
    ["edit-normals", "{IN}", "smooth", "1", "-o", "{OUT}/a.glb"],
    ["transfer-normals", "{IN}", "--proxy", "sphere", "-o", "{OUT}/a.glb"],
    ["bake-masks", "{IN}", "--outline-width", "curvature", "-o", "{OUT}/a.glb"],
    ["paint", "{IN}", "--strokes", "{STROKES}", "-o", "{OUT}/a.glb"],
    ["bake-ramp", "--bands", "2", "-o", "{OUT}/r.png", "--embed", "{IN}", "--material", "0", "--embed-output",
     "{OUT}/e.glb"],
    # the renderer's readers (without OpenGL these stop in one line too)
    ["preview", "{IN}", "-o", "{OUT}/p.png", "--size", "48x32", "--turntable", "2", "--gif", "{OUT}/t.gif"],
    ["paint", "{IN}", "--screenshot", "{OUT}/s.png", "--size", "48x32"],
    ["view", "{IN}", "--web", "--export", "{OUT}/web"],
]
EMPTY_STROKES = '{"format": "toonprep-strokes", "version": 1, "space": "world", "strokes": []}'
COMMAND_EXAMPLES = int(os.environ.get("TOONPREP_FUZZ_COMMAND_EXAMPLES", "150"))


def _mutate(gltf: dict, rng: random.Random, edits: int) -> dict:
    """``edits`` random edits of the JSON, mostly deep ones (a count, an offset, an index: what a buggy exporter
    gets wrong), so that more of them get past the reader's checks into the steps."""
    gltf = json.loads(json.dumps(gltf))
    for _ in range(edits):
        paths = list(_paths(gltf))[1:]
        deep = [p for p in paths if len(p) >= 3]
        _edit(gltf, rng.choice(deep if deep and rng.random() < 0.8 else paths), rng)
    return gltf


@settings(max_examples=COMMAND_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, len(PARTS) - 1), rng_seed=st.integers(0, 2**32 - 1), edits=st.integers(1, 3),
       command=st.integers(0, len(COMMAND_LINES) - 1), flip=st.one_of(st.none(), st.floats(0, 1)))
def test_fuzzed_files_through_every_command_fail_in_one_line(seed, rng_seed, edits, command, flip,
                                                             tmp_path_factory):
    """A mutated real file (JSON edits, and optionally one byte of the binary chunk flipped) through a command: it
    succeeds, or fails with exit 2, exactly one ``toonprep: error:`` line, no traceback and no output file; never
    an internal error."""
    rng = random.Random(rng_seed)
    gltf, binary = PARTS[seed]
    gltf = _mutate(gltf, rng, edits)
    binary = bytearray(binary)
    if flip is not None and binary:
        binary[min(int(flip * len(binary)), len(binary) - 1)] ^= 0xFF
    folder = tmp_path_factory.mktemp("fuzzcli")
    source = folder / "f.glb"
    source.write_bytes(container.build_glb(gltf, bytes(binary)))
    (folder / "strokes.json").write_text(EMPTY_STROKES)
    out = folder / "out"
    argv = [part.format(IN=source, OUT=out, STROKES=folder / "strokes.json") for part in COMMAND_LINES[command]]
    _run_one_line(argv, out)


def _run_one_line(argv: list[str], out) -> None:
    """``argv`` succeeds, or fails with exit 2, one ``toonprep: error:`` line, no traceback and no output file."""
    err, text = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(text):
        status = main(argv)
    lines = [line for line in err.getvalue().splitlines() if not line.startswith(("toonprep: warning: ",
                                                                                    "toonprep: compiling"))]
    assert "internal error" not in err.getvalue() and "Traceback" not in err.getvalue(), (argv[0], err.getvalue())
    if status == 2:
        assert len(lines) == 1 and lines[0].startswith("toonprep: error: "), (argv[0], err.getvalue())
        assert not out.exists() or not [p for p in out.rglob("*") if p.is_file()], argv[0]
    else:
        assert status == 0 or (status == 1 and argv[0] == "check"), (argv[0], status, err.getvalue())


_RECORDED: list[tuple[dict, bytes]] = []


def _recorded_parts(tmp_path_factory) -> tuple[dict, bytes]:
    """The cube after the steps that keep records (outline normals with a kept original, masks, two normal layers,
    adjacency): every kind of ``extras.toonprep`` entry that names accessors. Made once."""
    import meshes

    if not _RECORDED:
        folder = tmp_path_factory.mktemp("recorded")
        path = folder / "r.glb"
        meshes.cube_document().save(path)
        for argv in (["bake-outline-normals", "{P}", "--preset", "liltoon"],
                     ["bake-masks", "{P}", "--outline-width", "curvature"],
                     ["transfer-normals", "{P}", "--proxy", "sphere", "--factor", "0.5"],
                     ["edit-normals", "{P}", "smooth", "1"], ["build-adjacency", "{P}"]):
            assert main([part.format(P=path) for part in argv] + ["--in-place", "-q"]) == 0, argv
        _RECORDED.append(container.parse_glb(path.read_bytes()))
    return _RECORDED[0]


#: What a hand edit or another tool leaves in a toonprep record: indices out of range, negative, of the wrong type.
RECORD_VALUES = [-1, 999, 2**40, True, False, None, "x", "COLOR_0", "_TOONPREP_NORMAL_START_9", 1.5, [], {}, [0], 0, 1]


@settings(max_examples=COMMAND_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(rng_seed=st.integers(0, 2**32 - 1), edits=st.integers(1, 3), command=st.integers(0, len(COMMAND_LINES) - 1))
def test_mutated_toonprep_records_through_every_command_fail_in_one_line(rng_seed, edits, command, tmp_path_factory):
    """A file whose toonprep records (``primitive.extras.toonprep``, and the start attributes its layers name) were
    edited: every command succeeds or stops in one line, exit 2, no output; never an internal error."""
    rng = random.Random(rng_seed)
    gltf, binary = _recorded_parts(tmp_path_factory)
    gltf = json.loads(json.dumps(gltf))
    prim = gltf["meshes"][0]["primitives"][0]
    for _ in range(edits):
        sites = [("extras",) + p for p in _paths(prim["extras"]["toonprep"], ("toonprep",))][1:]
        sites += [("attributes", name) for name in prim["attributes"] if name.startswith("_TOONPREP_")]
        _edit(prim, rng.choice(sites), rng, RECORD_VALUES)
    folder = tmp_path_factory.mktemp("fuzzrecord")
    source = folder / "f.glb"
    source.write_bytes(container.build_glb(gltf, binary))
    (folder / "strokes.json").write_text(EMPTY_STROKES)
    out = folder / "out"
    _run_one_line([part.format(IN=source, OUT=out, STROKES=folder / "strokes.json")
                   for part in COMMAND_LINES[command]], out)


def test_a_name_that_is_not_a_string_found_by_the_fuzzer(tmp_path):
    """Found by the test above: extract-edges named its meshes and nodes ``name + "_toonprep_edges"`` and stopped
    with an internal error on a file whose node name was a number. Names are now taken as text."""
    import meshes

    gltf, binary = container.parse_glb(meshes.cube_document().to_glb())
    gltf["nodes"][0]["name"] = 1
    gltf["meshes"][0]["name"] = ["odd"]
    source = tmp_path / "named.glb"
    source.write_bytes(container.build_glb(gltf, binary))
    assert main(["extract-edges", str(source), "-o", str(tmp_path / "out.glb"), "-q"]) == 0
    names = [item.get("name") for key in ("nodes", "meshes") for item in Document.load(tmp_path / "out.glb").json[key]]
    assert "1_toonprep_edges" in names and "['odd']_toonprep_edges" in names


@pytest.mark.parametrize("factor", ["x", 1, [1, "x", 0, 1], [1, 1, 1]])
def test_a_malformed_material_is_one_line_in_the_renderer(factor, tmp_path, capsys, renderer):
    """Found by the fuzzer: preview and paint --screenshot stopped with an internal error (TypeError, ValueError) on a
    baseColorFactor that is not 4 numbers."""
    import meshes

    gltf, binary = container.parse_glb(meshes.cube_document().to_glb())
    gltf.setdefault("materials", [{}])[0].setdefault("pbrMetallicRoughness", {})["baseColorFactor"] = factor
    for prim in gltf["meshes"][0]["primitives"]:
        prim["material"] = 0
    source = tmp_path / "odd.glb"
    source.write_bytes(container.build_glb(gltf, binary))
    for argv in (["preview", str(source), "-o", str(tmp_path / "p.png"), "--size", "32x32"],
                 ["paint", str(source), "--screenshot", str(tmp_path / "s.png"), "--size", "32x32"]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "its material is malformed" in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["odd.glb"]


def test_a_texture_without_its_image_and_odd_morph_weights_in_the_renderer(models_dir, tmp_path, capsys, renderer):
    """Found by the fuzzer: a texture naming an image that does not exist (IndexError), morph weights that are not
    a list (TypeError), a morph target POSITION that is not VEC3 or has fewer rows than the vertices (broadcast
    errors in the bake) stopped with an internal error. Each is now one error line."""
    gltf, binary = container.parse_glb((models_dir / "BoxTextured.glb").read_bytes())
    gltf["textures"][0]["source"] = 4
    source = tmp_path / "no_image.glb"
    source.write_bytes(container.build_glb(gltf, binary))
    assert main(["preview", str(source), "-o", str(tmp_path / "p.png"), "--size", "32x32"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["toonprep: error: texture 0 names image 4, which does not exist"], err
    gltf, binary = container.parse_glb((models_dir / "AnimatedMorphCube.glb").read_bytes())
    prim = gltf["meshes"][0]["primitives"][0]
    prim["targets"][0]["POSITION"] = prim["attributes"]["TANGENT"]
    source = tmp_path / "target.glb"
    source.write_bytes(container.build_glb(gltf, binary))
    assert main(["bake-outline-normals", str(source), "-o", str(tmp_path / "b.glb")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "morph target 0 POSITION must be VEC3" in err[0], err
    gltf, binary = container.parse_glb((models_dir / "AnimatedMorphCube.glb").read_bytes())
    target = gltf["meshes"][0]["primitives"][0]["targets"][0]["POSITION"]
    gltf["accessors"][target]["count"] = 7  # fewer deltas than vertices (a broadcast error in the bake)
    source.write_bytes(container.build_glb(gltf, binary))
    assert main(["bake-outline-normals", str(source), "-o", str(tmp_path / "b.glb")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "morph target 0 POSITION has 7 values for 24 vertices" in err[0], err
    gltf, binary = container.parse_glb((models_dir / "AnimatedMorphCube.glb").read_bytes())
    gltf["meshes"][0]["weights"] = 4
    source = tmp_path / "weights.glb"
    source.write_bytes(container.build_glb(gltf, binary))
    assert main(["preview", str(source), "-o", str(tmp_path / "q.png"), "--size", "32x32"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "morph weights must be a list of numbers" in err[0], err
    assert not (tmp_path / "q.png").exists() and not (tmp_path / "b.glb").exists()
