"""Primitives that share vertex accessors get one new accessor per distinct content, not one copy each.

Real exports (cakeBirthday.glb: 6 meshes x 7 primitives on one vertex buffer per mesh) and the shared layouts built
here (40 primitives slicing one interleaved vertex buffer and one index buffer; primitives sharing POSITION but
not NORMAL; two meshes instancing the same accessors) go through every command that writes vertex data. Each
command runs twice: as toonprep writes now, and with the merge switched off (``Document._share_added_accessors``
a no-op: one new accessor per primitive, as before), so the shared output can be checked against the copies:
every primitive decodes to the same values, toonprep's records name the same data, nothing else differs.
"""

from __future__ import annotations

import copy
import hashlib
import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import validator
from conftest import MODELS

from toonprep.geometry.shapes import uv_sphere
from toonprep.gltf import load
from toonprep.gltf.accessors import TARGET_ARRAY_BUFFER
from toonprep.gltf.document import Document
from toonprep.gltf.encode_compressed import Compression
from toonprep.steps import bake_masks, bake_outline_normals
from toonprep_cli.main import main

FLOAT, UNSIGNED_SHORT = 5126, 5123
ARRAY, ELEMENTS = 34962, 34963


# ------------------------------------------------------------------------------------------- the shared files
def _sphere() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    positions, normals, uvs, triangles = uv_sphere(1.0, 16, 24)
    return positions.astype("<f4"), normals.astype("<f4"), uvs.astype("<f4"), triangles


class _Builder:
    """One buffer of 4-byte aligned views and the accessors on them (a file laid out by hand, as exporters do)."""

    def __init__(self) -> None:
        self.data, self.views, self.accessors = bytearray(), [], []

    def view(self, data: bytes, target: int, stride: int | None = None) -> int:
        self.data += b"\0" * (-len(self.data) % 4)
        view = {"buffer": 0, "byteOffset": len(self.data), "byteLength": len(data), "target": target}
        if stride:
            view["byteStride"] = stride
        self.views.append(view)
        self.data += data
        return len(self.views) - 1

    def accessor(self, view: int, ctype: int, count: int, kind: str, offset: int = 0, values=None) -> int:
        accessor = {"bufferView": view, "componentType": ctype, "count": count, "type": kind}
        if offset:
            accessor["byteOffset"] = offset
        if values is not None:
            accessor["min"], accessor["max"] = values.min(0).tolist(), values.max(0).tolist()
        self.accessors.append(accessor)
        return len(self.accessors) - 1

    def write(self, path: Path, meshes: list[dict], nodes: list[dict], **extra) -> Path:
        gltf = {"asset": {"version": "2.0", "generator": "test_shared_vertex_buffers"}, "scene": 0,
                "scenes": [{"nodes": list(range(len(nodes)))}], "nodes": nodes, "meshes": meshes, **extra,
                "accessors": self.accessors, "bufferViews": self.views, "buffers": [{"byteLength": len(self.data)}]}
        path.write_bytes(Document(gltf, [bytes(self.data)], path.parent).to_glb())
        return path


def sliced_file(path: Path, parts: int = 40) -> Path:
    """One mesh of ``parts`` primitives on one interleaved vertex buffer (POSITION, NORMAL, TEXCOORD_0, stride 32),
    each a range of one uint16 index buffer, two materials alternating."""
    positions, normals, uvs, triangles = _sphere()
    b = _Builder()
    vertices = b.view(np.concatenate([positions, normals, uvs], axis=1).tobytes(), ARRAY, stride=32)
    n = len(positions)
    attributes = {"POSITION": b.accessor(vertices, FLOAT, n, "VEC3", values=positions),
                  "NORMAL": b.accessor(vertices, FLOAT, n, "VEC3", 12),
                  "TEXCOORD_0": b.accessor(vertices, FLOAT, n, "VEC2", 24)}
    indices = b.view(triangles.reshape(-1).astype("<u2").tobytes(), ELEMENTS)
    bounds = np.linspace(0, len(triangles), parts + 1).astype(int)
    primitives = [{"attributes": dict(attributes), "material": k % 2,
                   "indices": b.accessor(indices, UNSIGNED_SHORT, int(end - start) * 3, "SCALAR", int(start) * 6)}
                  for k, (start, end) in enumerate(zip(bounds[:-1], bounds[1:], strict=True))]
    return b.write(path, [{"name": "Sliced", "primitives": primitives}], [{"mesh": 0}],
                   materials=[{"name": "A"}, {"name": "B"}])


def partial_file(path: Path) -> Path:
    """Four primitives (quarters of a sphere) sharing POSITION and TEXCOORD_0; primitives 0 and 1 share a NORMAL,
    2 and 3 each have their own NORMAL accessor holding the same bytes (the input's duplicates: never merged)."""
    positions, normals, uvs, triangles = _sphere()
    b, n = _Builder(), len(positions)
    position = b.accessor(b.view(positions.tobytes(), ARRAY), FLOAT, n, "VEC3", values=positions)
    uv = b.accessor(b.view(uvs.tobytes(), ARRAY), FLOAT, n, "VEC2")
    own = [b.accessor(b.view(normals.tobytes(), ARRAY), FLOAT, n, "VEC3") for _ in range(3)]
    primitives = [{"attributes": {"POSITION": position, "NORMAL": normal, "TEXCOORD_0": uv},
                   "indices": b.accessor(b.view(part.reshape(-1).astype("<u2").tobytes(), ELEMENTS), UNSIGNED_SHORT,
                                         part.size, "SCALAR")}
                  for normal, part in zip([own[0], own[0], own[1], own[2]], np.array_split(triangles, 4), strict=True)]
    return b.write(path, [{"primitives": primitives}], [{"mesh": 0}])


def instanced_file(path: Path) -> Path:
    """Two meshes whose one primitive names the same POSITION, NORMAL and indices accessors, two nodes."""
    positions, normals, _, triangles = _sphere()
    b, n = _Builder(), len(positions)
    primitive = {"attributes": {"POSITION": b.accessor(b.view(positions.tobytes(), ARRAY), FLOAT, n, "VEC3",
                                                       values=positions),
                                "NORMAL": b.accessor(b.view(normals.tobytes(), ARRAY), FLOAT, n, "VEC3")},
                 "indices": b.accessor(b.view(triangles.reshape(-1).astype("<u2").tobytes(), ELEMENTS),
                                       UNSIGNED_SHORT, triangles.size, "SCALAR")}
    meshes = [{"name": "Left", "primitives": [copy.deepcopy(primitive)]},
              {"name": "Right", "primitives": [copy.deepcopy(primitive)]}]
    return b.write(path, meshes, [{"mesh": 0}, {"mesh": 1, "translation": [3.0, 0.0, 0.0]}])


GENERATED = {"sliced": sliced_file, "partial": partial_file, "instanced": instanced_file}
CAKE = MODELS / "cakeBirthday.glb"  # real: 6 meshes, each 7 primitives on one vertex buffer
FILES = [*GENERATED, *(["cakeBirthday"] if CAKE.is_file() else [])]
STROKES = {"format": "toonprep-strokes", "version": 1, "space": "world", "strokes": [
    {"brush": "toward", "radius": 0.6, "strength": 0.8, "direction": [0, 0, 1],
     "points": [[0, 0.2, 1], [0.3, 0, 0.95]]},
    {"brush": "mask", "channel": "color.a", "value": 0.2, "radius": 0.6, "point": [0, 0, 1]}]}
COMMANDS = {
    "bake-outline-normals": ["bake-outline-normals"],
    "bake-outline-normals-color": ["bake-outline-normals", "--target", "color"],
    "bake-outline-normals-uv-fill": ["bake-outline-normals", "--preset", "unity-uv", "--fill-sets"],
    "bake-masks": ["bake-masks", "--outline-width", "curvature"],
    "transfer-normals": ["transfer-normals", "--proxy", "ellipsoid", "--fit"],
    "edit-normals-radial": ["edit-normals", "--center", "0,-0.5,0", "INPUT", "radial"],
    "edit-normals-smooth": ["edit-normals", "INPUT", "smooth", "2"],
    "paint": ["paint", "--strokes", "STROKES"],
    "build-adjacency": ["build-adjacency"],
    "extract-edges": ["extract-edges"],
    "bake-masks+outline-color": [["bake-masks", "--outline-width", "curvature"], ["bake-outline-normals", "--target",
                                                                                "color"]],
}
CASES = [pytest.param(f, c, id=f"{f}-{c}") for f in FILES for c in COMMANDS]


def _run(argv: list, source: Path, out: Path, strokes: Path) -> None:
    """Run one command (a list of arguments) or several one after another (a list of those) on ``source``."""
    if isinstance(argv[0], list):
        middle = out.with_suffix(".first.glb")
        _run(argv[0], source, middle, strokes)
        _run(argv[1], middle, out, strokes)
        return
    argv = [str(source) if a == "INPUT" else str(strokes) if a == "STROKES" else a for a in argv]
    if str(source) not in argv:
        argv.insert(1, str(source))
    assert main([*argv, "-o", str(out), "-q"]) == 0, argv


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[tuple[str, str], tuple[Path, Path, Path]]:
    """(file, command) -> (input, output with one accessor per primitive as before, output as now)."""
    folder = tmp_path_factory.mktemp("shared")
    strokes = folder / "strokes.json"
    strokes.write_text(json.dumps(STROKES))
    inputs = {name: make(folder / f"{name}.glb") for name, make in GENERATED.items()}
    if "cakeBirthday" in FILES:
        inputs["cakeBirthday"] = CAKE
    found = {}
    for name, source in inputs.items():
        for command, argv in COMMANDS.items():
            copies, shared = folder / f"{name}.{command}.copies.glb", folder / f"{name}.{command}.glb"
            with pytest.MonkeyPatch.context() as patch:
                patch.setattr(Document, "_share_added_accessors", lambda self: None)
                _run(argv, source, copies, strokes)
            _run(argv, source, shared, strokes)
            found[name, command] = (source, copies, shared)
    return found


# ------------------------------------------------------------------------------------------- decoding
def _content(doc: Document, index: int) -> tuple[str, bytes]:
    """What an accessor holds: its JSON but for where it lives, and its decoded values' bytes."""
    accessor = {k: v for k, v in doc.json["accessors"][index].items() if k not in ("bufferView", "byteOffset")}
    return json.dumps(accessor, sort_keys=True), doc.read_accessor(index).tobytes()


def _digest(doc: Document, index: int) -> str:
    text, data = _content(doc, index)
    return hashlib.sha256(text.encode() + data).hexdigest()


def resolved(doc: Document) -> dict:
    """The JSON but accessors, views and buffers, every accessor index in meshes (attributes, indices, morph
    targets, the ``accessor`` of toonprep's records) replaced by a digest of what it holds."""
    gltf = {k: copy.deepcopy(v) for k, v in doc.json.items() if k not in ("accessors", "bufferViews", "buffers")}
    for mesh in gltf.get("meshes", []):
        for prim in mesh["primitives"]:
            holders = [prim["attributes"], *prim.get("targets", [])]
            for holder in holders:
                for name in holder:
                    holder[name] = _digest(doc, holder[name])
            if "indices" in prim:
                prim["indices"] = _digest(doc, prim["indices"])
            for entry in prim.get("extras", {}).get("toonprep", {}).values():
                if isinstance(entry, dict) and isinstance(entry.get("accessor"), int):
                    entry["accessor"] = _digest(doc, entry["accessor"])
    return gltf


def new_accessors(source: Path, output: Path) -> tuple[Document, list[int]]:
    """The output and the indices of the accessors it added (after the input's, which it keeps as they are)."""
    before, after = load(source), load(output)
    kept = len(before.json.get("accessors", []))
    assert after.json["accessors"][:kept] == before.json.get("accessors", [])
    assert after.json["bufferViews"][: len(before.json["bufferViews"])] == before.json["bufferViews"]
    return after, list(range(kept, len(after.json["accessors"])))


# ------------------------------------------------------------------------------------------- the tests
@pytest.mark.parametrize(("name", "command"), CASES)
def test_one_new_accessor_per_distinct_content(runs, name, command):
    """Distinct content in the same role: equal data a primitive uses as two attributes stays two accessors."""
    source, copies, shared = runs[name, command]
    doc, added = new_accessors(source, shared)
    roles = _roles(doc)
    contents = Counter((_content(doc, i), roles[i]) for i in added)
    assert all(n == 1 for n in contents.values()), "two new accessors hold the same data in the same role"
    copied, copied_added = new_accessors(source, copies)
    copied_roles = _roles(copied)
    assert len(added) == len({(_content(copied, i), copied_roles[i]) for i in copied_added})
    assert shared.stat().st_size <= copies.stat().st_size


def _roles(doc: Document) -> dict[int, frozenset[str]]:
    """Accessor -> how the primitives name it (attribute, morph target attribute, indices, toonprep record)."""
    found: dict[int, set[str]] = {}
    for mesh in doc.json["meshes"]:
        for prim in mesh["primitives"]:
            uses = [(i, n) for n, i in prim["attributes"].items()] + [(prim.get("indices"), "indices")]
            uses += [(i, f"target {n}") for target in prim.get("targets", []) for n, i in target.items()]
            uses += [(e.get("accessor"), f"record {n}") for n, e in prim.get("extras", {}).get("toonprep", {}).items()
                     if isinstance(e, dict)]
            for index, role in uses:
                found.setdefault(index, set()).add(role)
    return {i: frozenset(found.get(i, ())) for i in range(len(doc.json["accessors"]))}


@pytest.mark.parametrize(("name", "command"), CASES)
def test_every_primitive_decodes_as_with_one_copy_each(runs, name, command):
    """Attributes, morph targets, indices, toonprep's records and everything else: what the copies held."""
    _, copies, shared = runs[name, command]
    assert resolved(load(shared)) == resolved(load(copies))


def test_outputs_validate_with_no_new_issues(runs):
    paths = sorted({p for source, _, shared in runs.values() for p in (source, shared)})
    reports = validator.validate_many(paths)
    problems = {f"{shared.name}: {issues}" for source, _, shared in runs.values()
                if (issues := validator.new_issues(reports[source], reports[shared]))}
    assert not problems


def test_shared_vertex_buffers_get_one_new_accessor(runs):
    """Measured sizes (before: one copy per primitive): a channel the bake computes over the whole mesh is written
    once for the 40 slices of one buffer."""
    for command in ("bake-outline-normals", "bake-masks", "transfer-normals", "paint"):
        source, copies, shared = runs["sliced", command]
        doc, added = new_accessors(source, shared)
        _, copied = new_accessors(source, copies)
        assert len(added) == (2 if command == "paint" else 1)  # paint: NORMAL and COLOR_0
        assert len(copied) == 40 * len(added)
        data = sum(doc.json["bufferViews"][doc.json["accessors"][i]["bufferView"]]["byteLength"] for i in added)
        assert copies.stat().st_size - shared.stat().st_size >= 39 * data


@pytest.mark.parametrize("name", FILES)
@pytest.mark.parametrize(("command", "removals"), [
    ("bake-outline-normals", [bake_outline_normals]), ("bake-outline-normals-color", [bake_outline_normals]),
    ("bake-masks", [bake_masks]), ("bake-masks+outline-color", [bake_masks, bake_outline_normals]),
    ("bake-masks+outline-color", [bake_outline_normals, bake_masks])])
def test_removing_the_bake_gives_back_the_input(runs, tmp_path, name, command, removals):
    """Bit for bit, each step removed after a save (two steps: in either order): the input file (cakeBirthday:
    what saving it unedited writes; its JSON spells 7.219114E-16, which the document writes as 7.219114e-16 even
    with no edit)."""
    source, _, path = runs[name, command]
    for k, step in enumerate(removals):
        doc = load(path)
        step.remove(doc)
        path = doc.save(tmp_path / f"removed{k}.glb")
    assert path.read_bytes() == (load(source).to_glb() if name == "cakeBirthday" else source.read_bytes())


@pytest.mark.parametrize("name", FILES)
@pytest.mark.parametrize("command", ["bake-outline-normals", "bake-masks", "transfer-normals", "build-adjacency",
                                     "edit-normals-radial"])
def test_a_rerun_on_the_shared_output_gives_the_same_file(runs, tmp_path, name, command):
    _, _, shared = runs[name, command]
    again = tmp_path / "again.glb"
    strokes = tmp_path / "unused.json"
    _run(COMMANDS[command], shared, again, strokes)
    assert again.read_bytes() == shared.read_bytes()


def test_a_layer_removed_from_some_primitives_keeps_the_accessor_the_others_share(runs, tmp_path):
    """edit-normals run on all 40 slices writes one NORMAL; a rerun selecting only slice 3 takes the layer off
    the others, and slice 3 still has the edited normals (the shared accessor is not dropped with the others')."""
    source, _, shared = runs["sliced", "edit-normals-radial"]
    edited = load(shared)
    normals = {p.attributes["NORMAL"] for p in edited.primitives()}
    assert len(normals) == 1
    values = edited.read_accessor(normals.pop())
    narrowed = tmp_path / "narrowed.glb"
    argv = ["edit-normals", str(shared), "--center", "0,-0.5,0", "--primitive", "3", "radial", "-o", str(narrowed)]
    assert main([*argv, "-q"]) == 0
    original, doc = load(source), load(narrowed)
    for prim, before in zip(doc.primitives(), original.primitives(), strict=True):
        expected = values if prim.index == 3 else before.normals
        assert np.array_equal(prim.normals, expected), prim.label
        if prim.index != 3:
            assert prim.attributes == before.attributes
    assert sum(len(m["primitives"]) for m in doc.json["meshes"]) == 40
    reports = validator.validate_many([source, narrowed])
    assert validator.new_issues(reports[source], reports[narrowed]) == []


@pytest.mark.parametrize("method", ["draco", "meshopt"])
def test_equal_sets_of_one_primitive_stay_two_accessors(runs, tmp_path, method):
    """``--fill-sets`` fills TEXCOORD_0..2 below the outline's TEXCOORD_3 with zeros: equal bytes, but one accessor
    each (an accessor in two roles is valid glTF, but Draco cannot carry it); the two instanced meshes share them.
    The shared file compresses, and the sets decode to zeros."""
    source, _, shared = runs["instanced", "bake-outline-normals-uv-fill"]
    doc = load(shared)
    sets = [[p.attributes[f"TEXCOORD_{k}"] for k in range(4)] for p in doc.primitives()]
    assert sets[0] == sets[1] and len(set(sets[0])) == 4
    packed = tmp_path / f"packed.{method}.glb"
    doc.save(packed, compress=Compression(method))
    for prim in load(packed).primitives():
        assert all(not prim.attribute(f"TEXCOORD_{k}").any() for k in range(3))
    reports = validator.validate_many([source, packed])
    assert validator.new_issues(reports[source], reports[packed]) == []


def test_the_inputs_own_equal_accessors_are_never_merged(runs):
    """partial.glb has two NORMAL accessors of equal bytes; a step that does not write NORMAL keeps both, and a
    load and save with no edit gives back the file."""
    source, _, shared = runs["partial", "build-adjacency"]
    before, after = load(source), load(shared)
    assert [p.attributes for p in after.primitives()] == [p.attributes for p in before.primitives()]
    assert len({p.attributes["NORMAL"] for p in after.primitives()}) == 3
    assert before.to_glb() == source.read_bytes()


def test_only_equal_encodings_share(tmp_path):
    """The document layer alone: equal values written with another component type, normalization, bounds or
    target are separate accessors; equal ones are one, also in a deep copy of the document."""
    source = sliced_file(tmp_path / "sliced.glb", parts=4)
    doc = load(source)
    prims = doc.primitives()
    values = np.linspace(0, 1, prims[0].vertex_count * 4, dtype=np.float32).reshape(-1, 4)
    ways = [{}, {"component_type": 5121, "normalized": True}, {"component_type": 5123, "normalized": True}]
    for prim, way in zip(prims, [*ways, {}], strict=True):
        prim.set_attribute("COLOR_0", values, **way)
    bounds = doc.add_accessor(values, target=TARGET_ARRAY_BUFFER, bounds=True)
    untargeted = doc.add_accessor(values)
    codes = doc.read_accessor(prims[1].attributes["COLOR_0"])  # the normalized bytes, written as plain integers
    plain = doc.add_accessor(np.round(codes * 255).astype(np.uint8), target=TARGET_ARRAY_BUFFER)
    assert bytes(doc.view_bytes(doc.json["accessors"][plain]["bufferView"])) == bytes(
        doc.view_bytes(doc.json["accessors"][prims[1].attributes["COLOR_0"]]["bufferView"]))
    prims[0].toonprep_extras()["a"] = {"accessor": bounds}
    prims[1].toonprep_extras()["b"] = {"accessor": untargeted}
    prims[2].toonprep_extras()["c"] = {"accessor": plain}
    clone = copy.deepcopy(doc)
    for document in (doc, clone):
        out = tmp_path / "out.glb"
        document.save(out)
        saved = load(out)
        colors = [p.attributes["COLOR_0"] for p in saved.primitives()]
        assert colors[0] == colors[3] and len(set(colors)) == 3
        records = [p.json["extras"]["toonprep"] for p in saved.primitives()[:3]]
        named = [records[0]["a"]["accessor"], records[1]["b"]["accessor"], records[2]["c"]["accessor"]]
        assert len(set(named)) == 3 and not set(named) & set(colors)
        assert len(saved.json["accessors"]) == len(load(source).json["accessors"]) + 6
        for i in named[:2]:
            assert np.array_equal(saved.read_accessor(i), values)
        assert saved.read_accessor(named[2]).dtype == np.uint8
