"""bake-outline-normals never loses data (issue 10): replaced channels come back byte for byte, exporter-default
white and toonprep's own paint are recognised, sets beyond the next free one are refused, a generated NORMAL gets
morph deltas, and tangent space works without UVs (a frame from the normal alone) as the engine snippets decode it."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import validator
from conftest import MODELS

from toonprep.errors import ToonprepError
from toonprep.geometry.shapes import split_box
from toonprep.geometry.tangents import basis_tangents
from toonprep.gltf import load
from toonprep.gltf.build import add_mesh, new_document
from toonprep.paint import Brush, PaintSession, Stroke
from toonprep.steps.bake_outline_normals import Options, apply, remove
from toonprep_cli.main import main

ROOT = Path(__file__).resolve().parents[1]


def model(name: str) -> Path:
    path = MODELS / name
    if not path.exists():
        pytest.skip(f"{path} is not available")
    return path


def saved(doc, path: Path) -> bytes:
    doc.save(path)
    return path.read_bytes()


def plain_copy(source: Path, tmp_path: Path) -> bytes:
    """The input as toonprep writes it with no edit (the reference for 'restored byte for byte')."""
    return saved(load(source), tmp_path / "plain.glb")


def accessor_and_bytes(doc, index: int) -> tuple[dict, bytes]:
    """An accessor's JSON less its placement, and the bytes it covers."""
    accessor = dict(doc.json["accessors"][index])
    view = doc.json["bufferViews"][accessor.pop("bufferView")]
    stride = view.get("byteStride", 0)
    data = bytes(doc.view_bytes(doc.json["accessors"][index]["bufferView"]))
    return {**accessor, "byteStride": stride}, data


def object_space_reference(source) -> np.ndarray:
    doc = load(source) if isinstance(source, Path) else source
    apply(doc, Options())
    return doc.primitives()[0].attribute("_OUTLINE_NORMAL").astype(np.float64)


def shader_decode(local: np.ndarray, normals: np.ndarray, tangents: np.ndarray) -> np.ndarray:
    """n = T x + B y + N z with T = normalize(TANGENT.xyz), B = cross(N, T) w, N = normalize(NORMAL)."""
    n = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    t = tangents[:, :3] / np.linalg.norm(tangents[:, :3], axis=1, keepdims=True)
    b = np.cross(n, t) * tangents[:, 3:4]
    out = t * local[:, :1] + b * local[:, 1:2] + n * local[:, 2:3]
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def degrees(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), (a * b).sum(1)))


# ---------------------------------------------------------------------------------- tangent space without UVs
def test_no_uvs_gives_a_tangent_frame_from_the_normal_that_decodes_to_the_outline(tmp_path):
    source = model("Box.glb")  # NORMAL, no TEXCOORD, no TANGENT
    expected = object_space_reference(source)
    doc = load(source)
    report = apply(doc, Options(preset="liltoon"))
    row = report["primitives"][0]
    assert row["tangent_frame"] == "NORMAL"
    assert any("TANGENT generated from NORMAL alone" in note for note in row["notes"])
    assert row["notes"][0].startswith("TANGENT generated") and "Duff" in row["notes"][0]
    prim = load(Path(doc.save(tmp_path / "box.glb"))).primitives()[0]
    assert prim.json["extras"]["toonprep"]["outline_normals"]["channels"] == ["TANGENT", "COLOR_0"]
    np.testing.assert_array_equal(prim.attribute("TANGENT"), basis_tangents(prim.normals))
    color = prim.attribute("COLOR_0").astype(np.float64)
    decoded = shader_decode(color[:, :3] * 2 - 1, prim.normals.astype(np.float64), prim.attribute("TANGENT"))
    assert degrees(decoded, expected).max() < 0.6  # unorm8


def test_welded_copies_with_one_normal_get_one_tangent():
    """Every corpus primitive baked in tangent space without TEXCOORD: bit-identical (position, normal) -> the same
    TANGENT bits; and where a TEXCOORD exists the MikkTSpace path is still used."""
    checked = 0
    for name in ("Box.glb", "RiggedFigure.glb", "pirate_quantized.glb", "SimpleSkin.gltf", "Fox.glb"):
        doc = load(model(name))
        report = apply(doc, Options(target="color:0", overwrite=True))
        for row, prim in zip(report["primitives"], doc.primitives(), strict=True):
            uv = "TEXCOORD_0" in prim.attributes
            assert row["tangent_frame"] == ("TEXCOORD_0" if uv else "NORMAL")
            if uv:
                continue
            key = np.concatenate([prim.positions, prim.normals], axis=1).astype(np.float32)
            _, first, group = np.unique(key.view(np.uint32), axis=0, return_index=True, return_inverse=True)
            tangents = prim.attribute("TANGENT")
            np.testing.assert_array_equal(tangents, tangents[first][group.reshape(-1)])
            checked += 1
    assert checked >= 3


def glsl_from_hlsl(path: Path) -> str:
    """The snippet's HLSL functions as GLSL 330, translating type names and saturate only (no formula edited)."""
    text = "\n".join(line for line in path.read_text().splitlines() if not line.lstrip().startswith("//"))
    text = re.sub(r"//.*", "", text)
    for hlsl, glsl in (("float4", "vec4"), ("float3", "vec3"), ("float2", "vec2")):
        text = re.sub(rf"\b{hlsl}\b", glsl, text)
    return "float saturate(float x) { return clamp(x, 0.0, 1.0); }\n" + text


def run_snippet(renderer, snippet: str, call: str, inputs: dict[str, np.ndarray]) -> np.ndarray:
    """Evaluate ``call`` over per-vertex ``inputs`` on the OpenGL driver (transform feedback); (n, 3) float32."""
    import moderngl

    ctx = renderer.ctx
    declarations = "\n".join(f"in {'vec' + str(v.shape[1])} {name};" for name, v in inputs.items())
    source = f"#version 330\n{declarations}\nout vec3 direction;\n{snippet}\nvoid main() {{ direction = {call}; }}\n"
    count = len(next(iter(inputs.values())))
    with ctx:
        framebuffer = ctx.simple_framebuffer((1, 1))  # a draw call needs a complete framebuffer bound
        framebuffer.use()
        program = ctx.program(vertex_shader=source, varyings=["direction"])
        buffers = {name: ctx.buffer(np.ascontiguousarray(v, dtype=np.float32).tobytes()) for name, v in inputs.items()}
        out = ctx.buffer(reserve=count * 12)
        vao = ctx.vertex_array(program, [(buffers[name], f"{v.shape[1]}f", name) for name, v in inputs.items()
                                         if name in program])
        vao.transform(out, mode=moderngl.POINTS, vertices=count)
        result = np.frombuffer(out.read(), np.float32).reshape(count, 3).copy()
        for thing in (vao, out, *buffers.values(), program, framebuffer):
            thing.release()
    return result


@pytest.mark.parametrize("name", ["Box.glb", "DamagedHelmet.glb", "AnimatedMorphCube.glb"])
def test_engine_snippets_decode_the_baked_channels_unchanged(renderer, name):
    """The HLSL snippets in shaders/engines, compiled as GLSL by the driver, applied to what each preset stored:
    the frame from the normal alone (Box), MikkTSpace tangents (DamagedHelmet) and a file's TANGENT. Bounds: the
    encoding's worst case (unorm8 0.39 degrees), float32 shader arithmetic for the rest."""
    source = model(name)
    expected = object_space_reference(source)
    engines = ROOT / "shaders" / "engines"
    cases = [
        ("liltoon", "liltoon_outline.hlsl", "OutlineDirectionLilToon(normalOS, tangentOS, color)", "COLOR_0", 0.6),
        ("unity-uv", "unity_uv_outline.hlsl", "OutlineDirectionUV3(normalOS, tangentOS, uv3)", "TEXCOORD_3", 0.01),
        ("tangent", "tangent_outline.hlsl", "OutlineDirectionTangent(tangentOS)", None, 1e-4),
    ]
    for preset, file, call, channel, bound in cases:
        doc = load(source)
        apply(doc, Options(preset=preset, overwrite=True))
        prim = doc.primitives()[0]
        inputs = {"normalOS": prim.normals, "tangentOS": prim.attribute("TANGENT")}
        if channel is not None:
            inputs[{"COLOR_0": "color", "TEXCOORD_3": "uv3"}[channel]] = prim.attribute(channel)
        decoded = run_snippet(renderer, glsl_from_hlsl(engines / file), call, inputs)
        # AnimatedMorphCube's own TANGENT is parallel to NORMAL on two faces: no frame there (the report says so).
        framed = np.linalg.norm(np.cross(prim.normals, inputs["tangentOS"][:, :3]), axis=1) > 1e-3
        assert framed.mean() > 0.6
        keep = framed if channel is not None else slice(None)
        worst = degrees(decoded.astype(np.float64)[keep], expected[keep]).max()
        assert worst < bound, f"{name} {preset}: {worst} degrees"


# ---------------------------------------------------------------------------------- --overwrite keeps the original
def test_overwritten_vertex_colours_come_back_byte_for_byte(tmp_path):
    source = model("BoxVertexColors.glb")
    original = load(source)
    colour = accessor_and_bytes(original, original.primitives()[0].attributes["COLOR_0"])
    doc = load(source)
    report = apply(doc, Options(preset="liltoon", overwrite=True))
    assert any("kept in the file" in note for note in report["primitives"][0]["notes"])
    baked = load(Path(doc.save(tmp_path / "baked.glb")))
    prim = baked.primitives()[0]
    assert accessor_and_bytes(baked, prim.attributes["COLOR_0"]) != colour
    assert not np.allclose(prim.attribute("COLOR_0"), original.primitives()[0].attribute("COLOR_0"))
    # Re-bake to the same target without --overwrite: the channel is bake's own, the original stays kept.
    apply(baked, Options(preset="liltoon"))
    baked = load(Path(baked.save(tmp_path / "rebaked.glb")))
    assert baked.json["meshes"] == load(tmp_path / "baked.glb").json["meshes"]
    again = load(tmp_path / "baked.glb")
    apply(again, Options(preset="liltoon", overwrite=True))  # the same bake twice: the same file
    assert saved(again, tmp_path / "twice.glb") == (tmp_path / "baked.glb").read_bytes()
    # A later bake to another target gives the colours back: the same accessor JSON and bytes, at the same place.
    report = apply(baked, Options(preset="threejs"))
    assert "COLOR_0 put back as it was before the previous bake replaced it" in report["primitives"][0]["notes"]
    moved = load(Path(baked.save(tmp_path / "moved.glb")))
    prim = moved.primitives()[0]
    assert accessor_and_bytes(moved, prim.attributes["COLOR_0"]) == colour
    assert list(prim.attributes) == [*original.primitives()[0].attributes, "_OUTLINE_NORMAL"]
    # Removing the bake gives the input back, byte for byte.
    result = remove(moved)
    assert result == {"primitives": 1, "restored": []}
    assert saved(moved, tmp_path / "removed.glb") == plain_copy(source, tmp_path)


def test_overwritten_tangents_with_morph_deltas_come_back_and_remove_undoes_everything(tmp_path):
    source = model("AnimatedMorphCube.glb")  # TANGENT with morph-target deltas
    doc = load(source)
    apply(doc, Options(preset="tangent", overwrite=True))
    prim = doc.primitives()[0]
    assert all("TANGENT" in target for target in prim.json["targets"])
    baked = load(Path(doc.save(tmp_path / "baked.glb")))
    result = remove(baked)
    assert result == {"primitives": 1, "restored": ["TANGENT"]}
    assert saved(baked, tmp_path / "removed.glb") == plain_copy(source, tmp_path)


def test_a_rebake_that_needs_the_replaced_tangents_as_its_frame_gets_them_back(tmp_path):
    source = model("AnimatedMorphCube.glb")
    original = load(source)
    before = original.primitives()[0]
    doc = load(source)
    apply(doc, Options(preset="tangent", overwrite=True))
    baked = load(Path(doc.save(tmp_path / "tangent.glb")))
    report = apply(baked, Options(preset="liltoon"))  # tangent space: the file's own TANGENT is the frame again
    assert report["primitives"][0]["tangent_frame"] == "TANGENT"
    prim = load(Path(baked.save(tmp_path / "liltoon.glb"))).primitives()[0]
    assert accessor_and_bytes(prim.doc, prim.attributes["TANGENT"]) == accessor_and_bytes(
        original, before.attributes["TANGENT"])
    for t, target in enumerate(before.json["targets"]):
        assert accessor_and_bytes(prim.doc, prim.json["targets"][t]["TANGENT"]) == accessor_and_bytes(
            original, target["TANGENT"])
    assert prim.json["extras"]["toonprep"]["outline_normals"]["channels"] == ["COLOR_0"]


def test_remove_undoes_generated_normals_tangents_and_added_sets(tmp_path):
    for name, options in (("SimpleMorph/SimpleMorph.gltf", Options(preset="unity-uv")),
                          ("Box.glb", Options(preset="liltoon")),
                          ("Fox.glb", Options(target="color:1", fill_sets=True, width=0.5))):
        source = model(name)
        doc = load(source)
        apply(doc, options)
        baked = load(Path(doc.save(tmp_path / "baked.glb")))
        remove(baked)
        assert saved(baked, tmp_path / "removed.glb") == plain_copy(source, tmp_path), name


def white_colour_cube(alpha: bool, encoding: str) -> tuple:
    positions, normals, _, triangles = split_box((2.0, 2.0, 2.0))
    doc = new_document()
    add_mesh(doc, "cube", {"POSITION": positions, "NORMAL": normals}, triangles)
    white = np.ones((len(positions), 4 if alpha else 3))
    index = (doc.add_accessor(white, component_type=5121, normalized=True, target=34962) if encoding == "unorm8"
             else doc.add_accessor(white.astype(np.float32), target=34962))
    doc.json["meshes"][0]["primitives"][0]["attributes"]["COLOR_0"] = index
    return doc


@pytest.mark.parametrize("alpha, encoding", [(True, "unorm8"), (False, "float")])
def test_exporter_default_white_colour_is_replaced_without_overwrite_and_kept(tmp_path, alpha, encoding):
    white_colour_cube(alpha, encoding).save(tmp_path / "white.glb")
    doc = load(tmp_path / "white.glb")
    apply(doc, Options(preset="liltoon"))
    prim = doc.primitives()[0]
    np.testing.assert_array_equal(prim.attribute("COLOR_0")[:, 3], 1.0)
    baked = load(Path(doc.save(tmp_path / "baked.glb")))
    remove(baked)
    assert saved(baked, tmp_path / "removed.glb") == plain_copy(tmp_path / "white.glb", tmp_path)
    # One component off white is a real colour.
    doc = white_colour_cube(alpha, encoding)
    accessor = doc.json["meshes"][0]["primitives"][0]["attributes"]["COLOR_0"]
    values = doc.read_accessor(accessor).copy()
    values[5, 1] = 0.5
    doc.json["meshes"][0]["primitives"][0]["attributes"]["COLOR_0"] = doc.add_accessor(
        values.astype(np.float32), target=34962)
    with pytest.raises(ToonprepError, match="COLOR_0 already holds vertex colours"):
        apply(doc, Options(preset="liltoon"))


def test_next_free_keeps_real_colours_and_says_where_the_outline_went(tmp_path):
    source = model("BoxVertexColors.glb")
    doc = load(source)
    report = apply(doc, Options(preset="liltoon", next_free=True))
    row = report["primitives"][0]
    assert row["channel"] == "COLOR_1"
    assert "COLOR_0 holds vertex colours" in row["notes"][0] and "COLOR_1 instead" in row["notes"][0]
    out = tmp_path / "free.glb"
    doc.save(out)
    before, after = load(source), load(out)
    assert accessor_and_bytes(after, after.primitives()[0].attributes["COLOR_0"]) == accessor_and_bytes(
        before, before.primitives()[0].attributes["COLOR_0"])
    reports = validator.validate_many([source, out])
    assert validator.new_issues(reports[source], reports[out]) == []


# ---------------------------------------------------------------------------------- alpha = width it knows
def painted_width(tmp_path: Path, source: Path, channel: str = "color.a") -> tuple[Path, np.ndarray]:
    """Paint a width mask (0.25 at the top) with toonprep paint; returns the file and the painted COLOR_0."""
    session = PaintSession(load(source))
    top = session.positions[np.argmax(session.positions[:, 1])]
    session.apply(Stroke(Brush("mask", 0.6 * session.bound_radius, 1.0, channel=channel, value=0.25),
                         (tuple(top),)))
    session.write()
    path = tmp_path / "painted.glb"
    session.doc.save(path)
    return path, load(path).primitives()[0].attribute("COLOR_0")


def test_liltoon_keeps_a_painted_width_and_recognises_its_own_paint(tmp_path):
    path, painted = painted_width(tmp_path, model("Duck.glb"))  # paint creates COLOR_0 (white) with that alpha
    masks = load(path).primitives()[0].json["extras"]["toonprep"]["paint_masks"]
    assert masks == {"COLOR_0": {"components": "a", "created": True}}
    assert (painted[:, 3] < 1).any() and (painted[:, 3] == 1).any()
    doc = load(path)
    apply(doc, Options(preset="liltoon"))  # no --overwrite: COLOR_0 is toonprep's own width mask
    width = np.floor(painted[:, 3].astype(np.float64) * 255 + 0.5) / 255  # as unorm8 stores it
    np.testing.assert_allclose(doc.primitives()[0].attribute("COLOR_0")[:, 3], width, atol=1e-7)
    doc.save(tmp_path / "baked.glb")
    again = load(tmp_path / "baked.glb")
    apply(again, Options(preset="liltoon"))  # the earlier bake's width is kept too
    np.testing.assert_allclose(again.primitives()[0].attribute("COLOR_0")[:, 3], width, atol=1e-7)
    apply(again, Options(preset="liltoon", width=1.0))  # an explicit width wins
    np.testing.assert_array_equal(again.primitives()[0].attribute("COLOR_0")[:, 3], 1.0)
    # A re-target gives the painted mask back.
    doc = load(tmp_path / "baked.glb")
    apply(doc, Options(preset="threejs"))
    np.testing.assert_array_equal(doc.primitives()[0].attribute("COLOR_0"), painted)


def test_an_earlier_baked_width_is_kept_and_real_colour_alpha_is_not_a_width(tmp_path):
    doc = load(model("Duck.glb"))
    apply(doc, Options(target="color:0", width=0.4))
    apply(doc, Options(preset="liltoon"))
    assert np.allclose(doc.primitives()[0].attribute("COLOR_0")[:, 3], round(0.4 * 255) / 255)
    real = load(model("BoxVertexColors.glb"))  # float RGBA colours whose alpha is no width
    apply(real, Options(preset="liltoon", overwrite=True))
    np.testing.assert_array_equal(real.primitives()[0].attribute("COLOR_0")[:, 3], 1.0)


def test_a_width_painted_into_real_colours_is_kept_but_the_colours_still_need_overwrite(tmp_path):
    path, painted = painted_width(tmp_path, model("BoxVertexColors.glb"))
    assert load(path).primitives()[0].json["extras"]["toonprep"]["paint_masks"] == {
        "COLOR_0": {"components": "a", "created": False}}
    with pytest.raises(ToonprepError, match="COLOR_0 already holds vertex colours"):
        apply(load(path), Options(preset="liltoon"))
    doc = load(path)
    apply(doc, Options(preset="liltoon", overwrite=True))
    width = np.floor(painted[:, 3].astype(np.float64) * 255 + 0.5) / 255
    assert (painted[:, 3] < 1).any()
    np.testing.assert_allclose(doc.primitives()[0].attribute("COLOR_0")[:, 3], width, atol=1e-7)


def test_paint_in_rgb_of_a_created_colour_set_is_data(tmp_path):
    path, _ = painted_width(tmp_path, model("Duck.glb"), channel="color.r")
    with pytest.raises(ToonprepError, match=r"COLOR_0 already holds masks toonprep paint painted \(r\)"):
        apply(load(path), Options(preset="liltoon"))


# ---------------------------------------------------------------------------------- sets without gaps
def test_a_set_beyond_the_next_free_one_is_refused_with_one_line(tmp_path, capsys):
    source = model("Box.glb")  # no COLOR, no TEXCOORD
    out = tmp_path / "out.glb"
    for target, free in (("uv:2", "uv:0"), ("color:1", "color:0")):
        assert main(["bake-outline-normals", str(source), "--target", target, "-o", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("toonprep: error: ") and f"use --target {free}" in err[0]
        assert "--fill-sets" in err[0] and not out.exists()
    assert main(["bake-outline-normals", str(source), "--target", "uv:2", "--fill-sets", "-o", str(out), "-q"]) == 0
    prim = load(out).primitives()[0]
    assert [k for k in prim.attributes if k.startswith("TEXCOORD")] == ["TEXCOORD_0", "TEXCOORD_1", "TEXCOORD_2"]
    duck = tmp_path / "duck.glb"  # TEXCOORD_0 in use: uv:1 is the next free set and needs no filling
    assert main(["bake-outline-normals", str(model("Duck.glb")), "--target", "uv:1", "-o", str(duck), "-q"]) == 0
    assert main(["bake-outline-normals", str(model("Duck.glb")), "--preset", "unity-uv", "-o", str(duck), "-q"]) == 0
    assert main(["bake-outline-normals", str(model("Duck.glb")), "--target", "uv:3", "-o", str(duck), "-q"]) == 2


# ---------------------------------------------------------------------------------- NORMAL morph deltas
@pytest.mark.parametrize("name", ["SimpleMorph/SimpleMorph.gltf", "box_sparse.glb"])
def test_a_generated_normal_gets_morph_deltas_of_the_morphed_shape(tmp_path, name):
    source = model(name)  # morph targets move POSITION; no NORMAL
    doc = load(source)
    report = apply(doc, Options())
    row = report["primitives"][0]
    out = tmp_path / "out.glb"
    doc.save(out)
    prim = load(out).primitives()[0]
    moving = [t for t in range(prim.target_count) if np.abs(prim.target_attribute(t, "POSITION")).max() > 0]
    assert row["normal_morph_deltas"] == sum(prim.target_attribute(t, "NORMAL") is not None for t in moving)
    assert row["normal_morph_deltas"] > 0 or name.startswith("SimpleMorph")  # its triangle moves in its plane
    p, tri = prim.positions.astype(np.float64), prim.triangles
    for t in moving:
        morphed = p + prim.target_attribute(t, "POSITION")
        delta = prim.target_attribute(t, "NORMAL")
        normals = prim.normals + (0.0 if delta is None else delta)
        # Independent reference: each corner's face normal from a cross product (these meshes are flat-shaded:
        # every vertex lies on faces of one direction) or, where not, the angle-weighted igl normals.
        if "flat face normals" in row["notes"][0]:
            face = np.cross(morphed[tri[:, 1]] - morphed[tri[:, 0]], morphed[tri[:, 2]] - morphed[tri[:, 0]])
            face /= np.linalg.norm(face, axis=1, keepdims=True)
            for k in range(3):
                np.testing.assert_allclose(normals[tri[:, k]], face, atol=1e-5)
        else:
            igl = pytest.importorskip("igl")
            expected = igl.per_vertex_normals(morphed, tri, igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_ANGLE)
            np.testing.assert_allclose(normals, expected, atol=1e-5)
    reports = validator.validate_many([source, out])
    assert validator.new_issues(reports[source], reports[out]) == []


# ---------------------------------------------------------------------------------- work other steps did since
def test_a_normal_edited_after_the_bake_generated_it_is_kept_by_a_rebake_and_by_remove(tmp_path):
    doc = load(model("SimpleSkin.gltf"))  # no NORMAL: the bake generates one
    apply(doc, Options())
    prim = doc.primitives()[0]
    edited = prim.normals * np.float32(-1.0)  # stands for edit-normals / paint replacing NORMAL
    prim.set_attribute("NORMAL", edited)
    baked = load(Path(doc.save(tmp_path / "edited.glb")))
    report = apply(baked, Options())
    assert not any("no NORMAL" in note for note in report["primitives"][0]["notes"])
    np.testing.assert_array_equal(baked.primitives()[0].normals, edited)
    assert "NORMAL" not in baked.primitives()[0].json["extras"]["toonprep"]["outline_normals"]["channels"]
    remove(baked)
    np.testing.assert_array_equal(baked.primitives()[0].normals, edited)


def test_a_colour_set_added_after_the_bake_keeps_the_sets_contiguous_when_the_bake_moves(tmp_path):
    doc = load(model("Box.glb"))
    apply(doc, Options(target="color:0", space="object"))  # COLOR_0 created by the bake
    prim = doc.primitives()[0]
    mask = np.random.default_rng(2).random((prim.vertex_count, 4)).astype(np.float32)
    prim.set_attribute("COLOR_1", mask)  # another step adds COLOR_1 after it
    out = tmp_path / "moved.glb"
    report = apply(doc, Options())  # the bake moves to _OUTLINE_NORMAL
    assert any("COLOR_0 kept as a neutral set" in note for note in report["primitives"][0]["notes"])
    doc.save(out)
    prim = load(out).primitives()[0]
    np.testing.assert_array_equal(prim.attribute("COLOR_0"), 1.0)
    np.testing.assert_array_equal(prim.attribute("COLOR_1"), mask)
    assert prim.json["extras"]["toonprep"]["outline_normals"]["channels"] == ["COLOR_0", "_OUTLINE_NORMAL"]
    source = model("Box.glb")
    reports = validator.validate_many([source, out])
    assert validator.new_issues(reports[source], reports[out]) == []
    again = load(out)
    remove(again)
    assert list(again.primitives()[0].attributes)[-2:] == ["COLOR_1", "COLOR_0"]


def test_tangents_are_built_from_the_uvs_a_bake_replaced_not_from_its_own_codes(tmp_path):
    source = model("Duck.glb")  # TEXCOORD_0 used by the texture, no TANGENT
    reference = load(source)
    apply(reference, Options(preset="liltoon"))
    doc = load(source)
    apply(doc, Options(target="uv:0", space="object", overwrite=True))  # octahedral codes over TEXCOORD_0
    apply(doc, Options(preset="liltoon"))  # TEXCOORD_0 comes back; its UVs (not the codes) give the frame
    ours, expected = doc.primitives()[0], reference.primitives()[0]
    for name in ("TANGENT", "COLOR_0"):
        np.testing.assert_array_equal(ours.attribute(name), expected.attribute(name))
