"""Fuzzing the reader: mutated real files must only ever raise ToonprepError (never another exception).

Three mutators: random bytes anywhere in a GLB, structural edits of the JSON of real files (values swapped for
other types, numbers, out-of-range indices; keys deleted), and random JSON trees under a valid asset header.
"""

from __future__ import annotations

import json
import random

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from toonprep.errors import ToonprepError
from toonprep.gltf import Document, container, mesh_instances
from toonprep.inspection import inspect_document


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


@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, len(PARTS) - 1), rng_seed=st.integers(0, 2**32 - 1), edits=st.integers(1, 4))
def test_fuzz_structural_json_edits_only_raise_toonprep_errors(seed, rng_seed, edits, tmp_path_factory):
    rng = random.Random(rng_seed)
    gltf, binary = PARTS[seed]
    gltf = json.loads(json.dumps(gltf))
    for _ in range(edits):
        path = rng.choice(list(_paths(gltf))[1:])
        parent = gltf
        for key in path[:-1]:
            parent = parent[key]
        if isinstance(parent, dict) and rng.random() < 0.15:
            del parent[path[-1]]
        else:
            parent[path[-1]] = rng.choice(REPLACEMENTS)
    target = tmp_path_factory.mktemp("fuzzedit") / "f.glb"
    target.write_bytes(container.build_glb(gltf, binary))
    try:
        _exercise(Document.load(target))
    except ToonprepError:
        pass
