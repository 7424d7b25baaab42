"""Every bake preset and the example pipeline on every file of ../shared/models (issue 10, part 4).

Per preset and file, through the command line: the bake succeeds, or (only where the file's channel holds data:
real vertex colours, a file's TANGENT, a normal texture for the ``tangent`` target) it is refused with one line and
succeeds with --overwrite; what was stored decodes, with the shader formula, to the object-space outline normal;
the Khronos validator reports nothing new; and removing the bake gives the input back byte for byte.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest
import validator
from conftest import CORPUS, MODELS

from toonprep.gltf import load
from toonprep.steps.bake_outline_normals import PRESETS, Options, apply, remove
from toonprep_cli.main import main

ROOT = Path(__file__).resolve().parents[1]
#: Worst decoded angle per preset, degrees (the encodings' documented worst case, with margin).
BOUND = {"liltoon": 0.6, "unity-uv": 1e-3, "tangent": 1e-4, "threejs": 1e-4}


def holds_data(path: Path, preset: str) -> bool:
    """Whether the preset's channel holds data toonprep may not replace without --overwrite (from the file)."""
    doc = load(path)
    for prim in doc.primitives():
        if preset == "liltoon" and "COLOR_0" in prim.attributes:
            if not np.all(prim.attribute("COLOR_0") == 1.0):
                return True
        if preset == "tangent" and ("TANGENT" in prim.attributes or "normalTexture" in (prim.material or {})):
            return True
    return False


def decoded_outline(prim, preset: str) -> tuple[np.ndarray, np.ndarray]:
    """(object-space outline normals as an engine decodes the preset's channel, vertices that have a frame)."""
    if preset == "threejs":
        n = prim.attribute("_OUTLINE_NORMAL").astype(np.float64)
        return n, np.ones(len(n), bool)
    tangents = prim.attribute("TANGENT").astype(np.float64)
    if preset == "tangent":
        return tangents[:, :3], np.ones(len(tangents), bool)
    if preset == "liltoon":
        local = prim.attribute("COLOR_0").astype(np.float64)[:, :3] * 2 - 1
    else:
        local = octahedral(prim.attribute("TEXCOORD_3").astype(np.float64))
    normal = prim.normals.astype(np.float64)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    t = tangents[:, :3] / np.linalg.norm(tangents[:, :3], axis=1, keepdims=True)
    framed = np.linalg.norm(np.cross(normal, t), axis=1) > 1e-3
    b = np.cross(normal, t) * np.where(tangents[:, 3:4] < 0, -1.0, 1.0)
    return t * local[:, :1] + b * local[:, 1:2] + normal * local[:, 2:3], framed


def octahedral(e: np.ndarray) -> np.ndarray:
    """The documented decode: v = (e, 1 - |e.x| - |e.y|); below the equator v.xy = (1 - |v.yx|) * sign(v.xy)."""
    v = np.column_stack([e, 1 - np.abs(e).sum(axis=1)])
    below = v[:, 2] < 0
    sign = np.where(v[:, :2] >= 0, 1.0, -1.0)
    v[below, :2] = ((1 - np.abs(v[:, [1, 0]])) * sign)[below]
    return v


def restored_difference(restored: bytes, plain: bytes) -> str | None:
    """How GLB ``restored`` differs from ``plain`` (None: the same bytes, or the same BIN chunk and equal JSON)."""
    if restored == plain:
        return None
    ours, theirs = (json.loads(glb[20:20 + struct.unpack("<I", glb[12:16])[0]]) for glb in (restored, plain))
    if chunk_bin(restored) != chunk_bin(plain):
        return "BIN chunk differs"
    if ours != theirs:
        return "JSON differs: " + ", ".join(k for k in sorted(set(ours) | set(theirs)) if ours.get(k) != theirs.get(k))
    return None


def embeds_images(source: Path) -> bool:
    """A .gltf whose images are files: its first .glb output embeds them (the document layer's doing)."""
    return any("uri" in image for image in load(source).json.get("images", []))


def same_file(a: bytes, b: bytes, renumbered_views: bool) -> bool:
    """The same bytes; or, with ``renumbered_views``, the same BIN chunk and the same JSON once every bufferView
    reference is replaced by the (offset, length) it names (an embedded image's view is numbered after the baked
    views in the first output and before them once lifted: the same bytes in the same place)."""
    if a == b:
        return True
    if not renumbered_views or chunk_bin(a) != chunk_bin(b):
        return False
    return placed(a) == placed(b)


def placed(glb: bytes) -> dict:
    gltf = json.loads(glb[20:20 + struct.unpack("<I", glb[12:16])[0]])
    views = gltf.pop("bufferViews", [])
    for holder in [*gltf.get("accessors", []), *gltf.get("images", [])]:
        if "bufferView" in holder:
            view = views[holder["bufferView"]]
            holder["bufferView"] = (view.get("byteOffset", 0), view["byteLength"], view.get("byteStride"))
    return gltf


def chunk_bin(glb: bytes) -> bytes:
    length = struct.unpack("<I", glb[12:16])[0]
    return glb[20 + length:]


def degrees(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), (a * b).sum(1)))


@pytest.mark.parametrize("preset", list(PRESETS))
def test_every_preset_on_every_corpus_file(tmp_path, capsys, preset):
    if not CORPUS:
        pytest.skip(f"real model corpus not found at {MODELS}")
    failures, outputs, refused = [], {}, []
    for k, source in enumerate(CORPUS):
        name = str(source.relative_to(MODELS))
        out = tmp_path / f"{k}.glb"
        status = main(["bake-outline-normals", str(source), "--preset", preset, "-o", str(out), "-q"])
        err = capsys.readouterr().err.strip().splitlines()
        flags = []
        if holds_data(source, preset):
            refused.append(name)
            if status != 2 or len(err) != 1 or "--overwrite" not in err[0] or out.exists():
                failures.append(f"{name}: expected one refusal line, got {status} {err}")
                continue
            flags = ["--overwrite"]
            status = main(["bake-outline-normals", str(source), "--preset", preset, *flags, "-o", str(out), "-q"])
            err = capsys.readouterr().err.strip().splitlines()
        if status != 0:
            failures.append(f"{name}: exit {status}: {err}")
            continue
        twice = tmp_path / f"{k}.twice.glb"
        main(["bake-outline-normals", str(out), "--preset", preset, *flags, "-o", str(twice), "-q"])
        capsys.readouterr()
        if not twice.exists() or not same_file(twice.read_bytes(), out.read_bytes(), embeds_images(source)):
            failures.append(f"{name}: baking the output again does not give the same file")
        baked = load(out)
        reference = load(source)
        apply(reference, Options())
        for prim, ref in zip(baked.primitives(), reference.primitives(), strict=True):
            decoded, framed = decoded_outline(prim, preset)
            expected = ref.attribute("_OUTLINE_NORMAL").astype(np.float64)
            if framed.mean() < 0.6:
                failures.append(f"{name} {prim.label}: only {framed.mean():.0%} of the vertices have a frame")
            worst = degrees(decoded[framed], expected[framed]).max(initial=0.0)
            if not worst < BOUND[preset]:
                failures.append(f"{name} {prim.label}: decodes {worst:.4f} degrees off")
        remove(baked)
        difference = restored_difference(baked.to_glb(), load(source).to_glb())
        if difference:
            failures.append(f"{name}: removing the bake does not give the input back: {difference}")
        outputs[source] = out
    expected_refusals = {"liltoon": ["BoxVertexColors.glb"],
                         "tangent": ["AnimatedMorphCube.glb", "DamagedHelmet.glb"]}.get(preset, [])
    assert sorted(refused) == expected_refusals  # the corpus as SOURCES.md describes it
    reports = validator.validate_many([*outputs, *outputs.values()])
    for source, out in outputs.items():
        issues = validator.new_issues(reports[source], reports[out])
        if validator.unused_data(reports[out]) > validator.unused_data(reports[source]):  # a kept channel
            issues.append("an accessor or bufferView nothing uses")  # (--overwrite) is a vertex attribute
        if issues:
            failures.append(f"{source.relative_to(MODELS)}: validator: {issues}")
    assert failures == [], "\n".join(failures)
    assert len(outputs) == len(CORPUS)


def test_example_pipeline_on_every_corpus_file(tmp_path, capsys):
    if not CORPUS:
        pytest.skip(f"real model corpus not found at {MODELS}")
    build = tmp_path / "build"
    status = main(["run", str(ROOT / "examples" / "pipeline.toml"), str(MODELS), "-o", str(build), "--json"])
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert status == 0 and summary["failed"] == 0 and summary["written"] == len(CORPUS), captured.err
    outputs = {source: (build / source.relative_to(MODELS)).with_suffix(".glb") for source in CORPUS}
    reports = validator.validate_many([*outputs, *outputs.values()])
    for source, out in outputs.items():
        assert validator.new_issues(reports[source], reports[out]) == [], source.name
        steps = [s["name"] for s in load(out).recorded_steps()]
        assert steps[:3] == ["bake-outline-normals", "build-adjacency", "extract-edges"]
    # Real vertex colours survive the pipeline: the outline normals went to COLOR_1, and the run said so.
    source = MODELS / "BoxVertexColors.glb"
    before, after = load(source).primitives()[0], load(outputs[source]).primitives()[0]
    np.testing.assert_array_equal(after.attribute("COLOR_0"), before.attribute("COLOR_0"))
    assert after.json["extras"]["toonprep"]["outline_normals"]["channels"][-1] == "COLOR_1"
    entry = next(f for f in summary["files"] if f["input"] == str(source))
    assert any("COLOR_1 instead" in note for note in entry["notes"])
    # Assets without UVs got a TANGENT frame from the normal and COLOR_0 outline normals (liltoon).
    box = load(outputs[MODELS / "Box.glb"]).primitives()[0]
    assert box.json["extras"]["toonprep"]["outline_normals"]["channels"] == ["TANGENT", "COLOR_0"]
