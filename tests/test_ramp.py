"""Ramp baking: colour spaces, interpolation, bands, hue shift, presets, atlas, PNG, preview.

Oracles are written here independently of toonprep.ramp: the sRGB transfer function from
IEC 61966-2-1, OKLab from Ottosson's published matrices (forward and the published inverse,
plus his XYZ reference table), stop lookup by a plain loop, band values by integer arithmetic,
exact position comparisons with fractions, and PNG decoding by Pillow and by VTK (libpng).
"""

import io
import json
import math
import tempfile
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from toonprep.errors import ToonprepError
from toonprep.ramp import colorspace as cs
from toonprep.ramp.atlas import build_atlas, load_ramps, ramp_spec
from toonprep.ramp.bake import (
    COOL_HUE,
    WARM_HUE,
    BandRamp,
    RampSpec,
    StopRamp,
    bake_ramp,
    parse_stops,
    shift_hues,
    texel_centres,
)
from toonprep.ramp.png import encode_png, quantize, ramp_png
from toonprep.ramp.presets import PRESETS, preset_spec
from toonprep.ramp.swatch import BACKGROUND, LIGHT, render_preview, shade_sphere

# ---------------------------------------------------------------- independent oracles


def srgb_decode(c: float) -> float:
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


def srgb_encode(c: float) -> float:
    return c * 12.92 if c <= 0.0031308 else 1.055 * c ** (1 / 2.4) - 0.055


# Ottosson, "A perceptual color space for image processing" (2020): linear sRGB paths, as published.
M1 = [[0.4122214708, 0.5363325363, 0.0514459929], [0.2119034982, 0.6806995451, 0.1073969566],
      [0.0883024619, 0.2817188376, 0.6299787005]]  # fmt: skip
M2 = [[0.2104542553, 0.7936177850, -0.0040720468], [1.9779984951, -2.4285922050, 0.4505937099],
      [0.0259040371, 0.7827717662, -0.8086757660]]  # fmt: skip
M2_INV = [[1.0, 0.3963377774, 0.2158037573], [1.0, -0.1055613458, -0.0638541728],
          [1.0, -0.0894841775, -1.2914855480]]  # fmt: skip
M1_INV = [[4.0767416621, -3.3077115913, 0.2309699292], [-1.2684380046, 2.6097574011, -0.3413193965],
          [-0.0041960863, -0.7034186147, 1.7076147010]]  # fmt: skip


def matvec(m, v):
    return [sum(m[r][c] * v[c] for c in range(3)) for r in range(3)]


def to_oklab(rgb):
    return matvec(M2, [math.copysign(abs(x) ** (1 / 3), x) for x in matvec(M1, rgb)])


def from_oklab(lab):
    return matvec(M1_INV, [x**3 for x in matvec(M2_INV, lab)])


def hex_linear(code: str):
    return [srgb_decode(int(code[i : i + 2], 16) / 255) for i in (1, 3, 5)]


def oracle_ramp(stops, u, interpolation, space):
    """Brute force, one u at a time: the ramp through [(position, linear rgb)] at u."""
    positions = [p for p, _ in stops]
    k = max([i for i, p in enumerate(positions) if p <= u], default=-1)
    if k < 0:
        return stops[0][1]
    if k == len(stops) - 1 or interpolation == "constant":
        return stops[k][1]
    (p0, c0), (p1, c1) = stops[k], stops[k + 1]
    t = (u - p0) / (p1 - p0)
    if interpolation == "smooth":
        t = 3 * t * t - 2 * t * t * t
    forward, back = {
        "linear": (lambda c: c, lambda c: c),
        "srgb": (lambda c: [srgb_encode(x) for x in c], lambda c: [srgb_decode(x) for x in c]),
        "oklab": (to_oklab, from_oklab),
    }[space]
    a, b = forward(c0), forward(c1)
    return [min(max(x, 0.0), 1.0) for x in back([a[j] + (b[j] - a[j]) * t for j in range(3)])]


def decode_png(data: bytes) -> np.ndarray:
    """Decode with VTK's reader (libpng), which keeps all 16 bits; returns (H, W, 3), row 0 on top."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkIOImage import vtkPNGReader

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "ramp.png"
        path.write_bytes(data)
        reader = vtkPNGReader()
        reader.SetFileName(str(path))
        reader.Update()
    image = reader.GetOutput()
    width, height, _ = image.GetDimensions()
    return vtk_to_numpy(image.GetPointData().GetScalars()).reshape(height, width, -1)[::-1]


# ---------------------------------------------------------------- colour spaces


def test_srgb_transfer_matches_the_standard():
    codes = np.arange(256) / 255
    assert np.allclose(cs.srgb_to_linear(codes), [srgb_decode(c) for c in codes], rtol=0, atol=1e-12)
    assert np.allclose(cs.linear_to_srgb(cs.srgb_to_linear(codes)), codes, atol=1e-12)
    # Published anchor values: code 128 and 188 in linear light.
    assert cs.srgb_to_linear(128 / 255) == pytest.approx(0.2158605, abs=1e-6)
    assert cs.srgb_to_linear(188 / 255) == pytest.approx(0.5028865, abs=1e-6)


def test_oklab_matches_ottossons_reference_table():
    # Ottosson's table gives XYZ (D65) inputs and OKLab outputs to three decimals.
    xyz_to_rgb = np.linalg.inv([[0.4124564, 0.3575761, 0.1804375], [0.2126729, 0.7151522, 0.0721750],
                                [0.0193339, 0.1191920, 0.9503041]])  # fmt: skip
    table = [
        ((0.950, 1.000, 1.089), (1.000, 0.000, 0.000)),
        ((1.000, 0.000, 0.000), (0.450, 1.236, -0.019)),
        ((0.000, 1.000, 0.000), (0.922, -0.671, 0.263)),
        ((0.000, 0.000, 1.000), (0.153, -1.415, -0.449)),
    ]
    for xyz, lab in table:
        assert np.allclose(cs.linear_to_oklab(xyz_to_rgb @ xyz), lab, atol=2.5e-3)
    # sRGB red, as CSS Color 4 lists it: oklab(0.62796 0.22486 0.12585).
    assert np.allclose(cs.linear_to_oklab([1.0, 0.0, 0.0]), [0.62796, 0.22486, 0.12585], atol=2e-5)


def test_oklab_round_trip_and_published_inverse():
    rgb = np.random.default_rng(1).random((200, 3))
    lab = cs.linear_to_oklab(rgb)
    assert np.allclose(lab, [to_oklab(list(c)) for c in rgb], atol=1e-12)
    assert np.allclose(cs.oklab_to_linear(lab), rgb, atol=1e-12)
    assert np.allclose(cs.oklab_to_linear(lab), [from_oklab(list(c)) for c in lab], atol=1e-6)
    lch = cs.oklab_to_oklch(lab)
    assert np.all((lch[:, 2] >= 0) & (lch[:, 2] < 360))
    assert np.allclose(lch[:, 1], np.hypot(lab[:, 1], lab[:, 2]))
    assert np.allclose(cs.oklch_to_oklab(lch), lab, atol=1e-12)


def test_parse_color_forms():
    assert np.allclose(cs.parse_color("#1b1d3a"), hex_linear("#1b1d3a"), atol=1e-15)
    assert np.allclose(cs.parse_color("#fa0"), hex_linear("#ffaa00"), atol=1e-15)
    assert np.allclose(cs.parse_color(" 0.5, 0.25,1 "), [srgb_decode(0.5), srgb_decode(0.25), 1.0], atol=1e-15)


@pytest.mark.parametrize("text", ["#12345", "12ab56", "#ggg", "1,2,3", "0.1,0.2", "0.1,0.2,nan", "red", ""])
def test_parse_color_refuses_bad_colours(text):
    with pytest.raises(ToonprepError, match="bad colour"):
        cs.parse_color(text)


# ---------------------------------------------------------------- stops and interpolation

STOPS_TEXT = "0.1:#1b1d3a,0.5:#f2c6a0,0.5:#204080,1:#ffffff"
STOPS = [(0.1, hex_linear("#1b1d3a")), (0.5, hex_linear("#f2c6a0")), (0.5, hex_linear("#204080")),
         (1.0, hex_linear("#ffffff"))]  # fmt: skip


@pytest.mark.parametrize("interpolation", ["constant", "linear", "smooth"])
@pytest.mark.parametrize("space", ["srgb", "linear", "oklab"])
def test_texels_match_the_brute_force_ramp(interpolation, space):
    width = 64
    spec = RampSpec(StopRamp(*parse_stops(STOPS_TEXT), interpolation, space), "half-lambert")
    texels = bake_ramp(spec, width, 2)
    expected = np.array([oracle_ramp(STOPS, (i + 0.5) / width, interpolation, space) for i in range(width)])
    assert texels.shape == (2, width, 3)
    tolerance = 1e-6 if space == "oklab" else 1e-12  # the published OKLab inverse has ~7 digits
    assert np.allclose(texels[0], expected, rtol=0, atol=tolerance)
    assert np.array_equal(texels[0], texels[1])
    # The 8-bit file holds the nearest sRGB code of each expected value; the 16-bit one the nearest linear code.
    codes8 = np.array(Image.open(io.BytesIO(ramp_png(texels))))[0]
    enc = np.vectorize(srgb_encode)(expected) * 255
    assert np.all(np.abs(codes8 - enc) <= 0.5 + 255 * 13 * tolerance)  # sRGB slope is at most 12.92
    codes16 = decode_png(ramp_png(texels, linear=True))[0]
    assert np.all(np.abs(codes16 - expected * 65535) <= 0.5 + 65535 * tolerance)


def test_interpolation_spaces_differ_and_smooth_is_smoothstep():
    # Between black and white at u = 0.25 of the way: each space gives a known closed form.
    positions, colors = np.array([0.0, 1.0]), np.array([[0.0] * 3, [1.0] * 3])
    u = np.array([0.25])
    value = {s: StopRamp(positions, colors, "linear", s).sample(u)[0, 0] for s in ("linear", "srgb", "oklab")}
    assert value["linear"] == pytest.approx(0.25, abs=1e-12)
    assert value["srgb"] == pytest.approx(srgb_decode(0.25), abs=1e-12)
    assert value["oklab"] == pytest.approx(0.25**3, abs=1e-9)  # OKLab L is the cube root of grey
    smooth = StopRamp(positions, colors, "smooth", "linear").sample(np.array([0.25, 0.5]))[:, 0]
    assert smooth == pytest.approx([0.15625, 0.5], abs=1e-12)


def test_constant_changes_exactly_at_stop_positions():
    # Widths whose texel centres land exactly on some stop positions (e.g. 0.35 = centre of texel 3 of 10).
    text = "0:#000000,0.35:#ff0000,0.625:#00ff00,0.95:#0000ff"
    positions = [Fraction(p.split(":")[0]) for p in text.split(",")]
    codes = [(0, 0, 0), (255, 0, 0), (0, 255, 0), (0, 0, 255)]
    spec = RampSpec(StopRamp(*parse_stops(text), "constant"), "half-lambert")
    for width in (10, 20, 40, 8, 16, 256, 1000, 7):
        got = np.array(Image.open(io.BytesIO(ramp_png(bake_ramp(spec, width)))))[0]
        for i in range(width):
            centre = Fraction(2 * i + 1, 2 * width)
            k = max(j for j, p in enumerate(positions) if p <= centre)
            assert tuple(got[i]) == codes[k], (width, i)


def test_ramp_is_clamped_outside_its_stops_and_single_stop_is_flat():
    ramp = StopRamp(np.array([0.3, 0.7]), np.array([[0.2] * 3, [0.8] * 3]), "linear", "linear")
    assert np.allclose(ramp.sample(np.array([-1.0, 0.0, 0.3, 0.7, 1.0, 2.0]))[:, 0], [0.2, 0.2, 0.2, 0.8, 0.8, 0.8])
    flat = StopRamp(np.array([0.4]), np.array([[0.1, 0.2, 0.3]]))
    assert np.allclose(bake_ramp(RampSpec(flat, "lambert"), 5), [0.1, 0.2, 0.3])


def test_stops_with_float_colours_and_equal_positions():
    positions, colors = parse_stops("0:0.5,0.25,1,0.5:#fff,0.5:0,0,0")
    assert positions.tolist() == [0.0, 0.5, 0.5]
    assert np.allclose(colors[0], [srgb_decode(0.5), srgb_decode(0.25), 1.0])
    ramp = StopRamp(positions, colors, "linear", "linear")
    # A hard edge at 0.5: just below it the ramp reaches white, at and after it black.
    assert np.allclose(ramp.sample(np.array([0.5 - 1e-9, 0.5, 0.75])), [[1, 1, 1], [0, 0, 0], [0, 0, 0]], atol=1e-7)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("0:#000,1.5:#fff", "outside 0..1"),
        ("-0.1:#000,1:#fff", "outside 0..1"),
        ("0:#000,0.8:#fff,0.6:#f00", "not sorted"),
        ("0:#000,1:#ffz", "bad colour"),
        ("0:#000,1:#fff,0.2", "bad colour"),
        ("#000,#fff", "bad stop list"),
        ("x:#000", "bad stop position"),
        ("nan:#000", "outside 0..1"),
        ("", "bad stop list"),
    ],
)
def test_bad_stops_get_one_clear_error(text, message):
    with pytest.raises(ToonprepError, match=message):
        StopRamp(*parse_stops(text))


@pytest.mark.parametrize("width", [0, -3, 16385])
def test_bad_width_is_refused(width):
    with pytest.raises(ToonprepError, match="width"):
        texel_centres(width)


def test_texel_centres():
    assert texel_centres(4).tolist() == [0.125, 0.375, 0.625, 0.875]


# ---------------------------------------------------------------- bands


# (57, 38) and (75, 50) have centres on band edges where a float ceil(u·N) lands one band too high.
@pytest.mark.parametrize(
    ("width", "bands"), [(256, 3), (9, 6), (3, 2), (12, 4), (255, 5), (100, 10), (1, 2), (6, 6), (57, 38), (75, 50)]
)
@pytest.mark.parametrize("floor", [0.12, 0.0, 0.3])
def test_bands_reproduce_the_banded_shader_at_every_texel(width, bands, floor):
    texels = bake_ramp(RampSpec(BandRamp(bands, floor), "lambert"), width)[0]
    # ceil((i + 0.5)/W · N) in integers: ceil((2i + 1)·N / 2W); texel 0 is read by every unlit pixel (I = 0),
    # where the banded shader gives ceil(0) = 0, i.e. the floor.
    expected = np.array([max(-(-(2 * i + 1) * bands // (2 * width)) / bands, floor) for i in range(width)])
    expected[0] = floor
    assert np.array_equal(texels, np.repeat(expected[:, None], 3, axis=1))
    codes16 = decode_png(ramp_png(texels[None], linear=True))[0, :, 0]
    assert np.array_equal(codes16, np.floor(expected * 65535 + 0.5))
    codes8 = np.array(Image.open(io.BytesIO(ramp_png(texels[None]))))[0, :, 0]
    assert np.all(np.abs(codes8 - np.vectorize(srgb_encode)(expected) * 255) <= 0.5 + 1e-9)


def test_band_tint_mixes_shadow_and_light_colours():
    shadow, light = hex_linear("#202040"), hex_linear("#fff0e0")
    ramp = BandRamp(4, 0.1, np.array(shadow), np.array(light))
    got = ramp.sample(np.array([0.0, 0.3, 1.0]))
    for value, colour in zip([0.1, 0.5, 1.0], got, strict=True):
        assert np.allclose(colour, [s + (li - s) * value for s, li in zip(shadow, light, strict=True)], atol=1e-12)


@pytest.mark.parametrize(
    "kwargs", [{"bands": 0}, {"bands": 2.5}, {"bands": 3, "floor": 1.5}, {"bands": 3, "floor": -0.1}]
)
def test_bad_bands_are_refused(kwargs):
    with pytest.raises(ToonprepError):
        BandRamp(**kwargs)


# ---------------------------------------------------------------- hue shift


def lch_of(rgb):
    lab = to_oklab(list(rgb))
    return lab[0], math.hypot(lab[1], lab[2]), math.degrees(math.atan2(lab[2], lab[1])) % 360


def test_hue_shift_turns_shadows_cool_and_lights_warm():
    # Low-chroma colours (rotations stay in gamut): dark, middle and light, all of hue ~150 (green).
    def colour(lightness, hue, chroma=0.03):
        return from_oklab([lightness, chroma * math.cos(math.radians(hue)), chroma * math.sin(math.radians(hue))])

    colors = np.array([colour(0.3, 150), colour(0.6, 150), colour(0.9, 150), colour(0.3, 262)])
    shifted = shift_hues(colors, 20.0, (0.3, 0.9))
    before, after = [lch_of(c) for c in colors], [lch_of(c) for c in shifted]
    for (l0, c0, _), (l1, c1, _) in zip(before, after, strict=True):
        assert (l1, c1) == pytest.approx((l0, c0), abs=1e-9)
    # Darkest: toward 264 by the full 20; middle (weight 0): unchanged; lightest: toward 70, by 20.
    assert after[0][2] == pytest.approx(before[0][2] + 20, abs=1e-5)
    assert after[1][2] == pytest.approx(before[1][2], abs=1e-5)
    assert after[2][2] == pytest.approx(before[2][2] - 20, abs=1e-5)
    # Never past the target: 262 is 2 degrees from the cool hue.
    assert after[3][2] == pytest.approx(COOL_HUE, abs=1e-6)
    assert 0 <= WARM_HUE < COOL_HUE < 360


def test_hue_shift_keeps_greys_and_constant_bands():
    grey = RampSpec(StopRamp(*parse_stops("0:#202020,1:#f0f0f0")), "lambert", hue_shift=30)
    plain = RampSpec(StopRamp(*parse_stops("0:#202020,1:#f0f0f0")), "lambert")
    assert np.allclose(bake_ramp(grey, 32), bake_ramp(plain, 32), atol=1e-9)
    bands = RampSpec(StopRamp(*parse_stops("0:#3a4a80,0.5:#c08060,0.8:#fff0c0"), "constant"), "lambert", hue_shift=25)
    texels = bake_ramp(bands, 64)[0]
    assert len(np.unique(texels.round(12), axis=0)) == 3


# ---------------------------------------------------------------- presets


def test_presets_bake_to_valid_ramps():
    assert set(PRESETS) == {"two-tone", "three-band", "tf2-lightwarp", "soft-skin", "cel-anime"}
    for name, preset in PRESETS.items():
        texels = bake_ramp(preset.spec, 256)
        assert np.all(np.isfinite(texels)) and texels.min() >= 0 and texels.max() <= 1, name
        if name != "cel-anime":  # whose darker line at the terminator is the point
            assert np.all(np.diff(cs.linear_to_oklab(texels[0])[:, 0]) >= -1e-9), f"{name} darkens toward the light"
        assert preset.summary
    for name in ("two-tone", "three-band", "cel-anime"):
        ramp = PRESETS[name].spec.source
        assert len(np.unique(bake_ramp(PRESETS[name].spec, 256)[0], axis=0)) == len(ramp.positions)


def test_tf2_lightwarp_is_neutral_at_half():
    spec = preset_spec("tf2-lightwarp")
    assert (spec.indexing, spec.scale) == ("half-lambert", 2.0)
    assert np.allclose(spec.sample(np.array([1.0])), 0.5, atol=1e-12)  # 2 * 0.5 = full light
    assert np.all(spec.sample(np.linspace(0, 1, 50)) <= 0.5 + 1e-12)
    assert spec.sample(np.array([0.0])).min() > 0  # never black


def test_unknown_preset():
    with pytest.raises(ToonprepError, match="two-tone"):
        preset_spec("toon")


# ---------------------------------------------------------------- tables and atlas

ATLAS_TOML = """
[[ramp]]
name = "red"
stops = "0:#ff0000"

[[ramp]]
name = "skin"
preset = "soft-skin"
hue_shift = 10

[[ramp]]
name = "green-blue"
stops = [[0, "#00ff00"], [0.5, [0.0, 0.0, 1.0]]]
interpolation = "constant"
indexing = "lambert"

[[ramp]]
name = "banded"
bands = 3
floor = 0.2
shadow_color = "#000000"
"""


def test_atlas_rows_and_listing_agree(tmp_path):
    path = tmp_path / "ramps.toml"
    path.write_text(ATLAS_TOML)
    ramps = load_ramps(path)
    pixels, listing = build_atlas(ramps, 32, rows_per_ramp=3)
    listing = json.loads(json.dumps(listing))
    assert pixels.shape == (12, 32, 3) and (listing["width"], listing["height"]) == (32, 12)
    assert [r["name"] for r in listing["ramps"]] == ["red", "skin", "green-blue", "banded"]
    codes = np.array(Image.open(io.BytesIO(ramp_png(pixels))))
    by_name = {r["name"]: r for r in listing["ramps"]}
    for entry in listing["ramps"]:
        assert entry["rows"] == 3
        rows = codes[entry["row"] : entry["row"] + entry["rows"]]
        assert np.all(rows == rows[0])
        assert entry["row"] <= entry["v"] * listing["height"] < entry["row"] + entry["rows"]
        assert entry["v"] == pytest.approx((entry["row"] + 1.5) / 12)
    red = codes[by_name["red"]["row"]]
    assert np.all(red == [255, 0, 0])
    gb = codes[by_name["green-blue"]["row"]]
    assert np.all(gb[:16] == [0, 255, 0]) and np.all(gb[16:] == [0, 0, 255])
    assert by_name["green-blue"]["indexing"] == "lambert" and by_name["red"]["indexing"] == "half-lambert"
    assert by_name["banded"]["indexing"] == "lambert"
    banded = np.array(Image.open(io.BytesIO(ramp_png(pixels, linear=True))))  # Pillow: high bytes only
    assert banded.shape == codes.shape
    assert codes[by_name["banded"]["row"], 1, 0] == round(srgb_encode(1 / 3) * 255)
    assert codes[by_name["banded"]["row"], 0, 0] == round(srgb_encode(0.2) * 255)  # texel 0: the floor


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('[[ramp]]\nname = "a"\nstops = "0:#000"\nbands = 3\n', "exactly one"),
        ('[[ramp]]\nname = "a"\n', "exactly one"),
        ('[[ramp]]\nname = "a"\nbands = 3\ninterpolation = "smooth"\n', "does not apply"),
        ('[[ramp]]\nname = "a"\nstops = "0:#000"\nstopz = 1\n', "unknown key"),
        ('[[ramp]]\nstops = "0:#000"\n', "needs a name"),
        ('[[ramp]]\nname = "a"\nstops = "0:#000"\n[[ramp]]\nname = "a"\nstops = "0:#fff"\n', "two ramps"),
        ('[[ramp]]\nname = "a"\nstops = [[0, "#000"], [2, "#fff"]]\n', "outside 0..1"),
        ('[[ramp]]\nname = "a"\nstops = [[0, "#000"], [1, [1, 2]]]\n', "bad colour"),
        ('[[ramp]]\nname = "a"\nbands = "3"\n', "integer"),
        ('[[ramp]]\nname = "a"\npreset = "two-tone"\nhue_shift = "lots"\n', "number"),
        ('[[ramp]]\nname = "a"\npreset = "two-tone"\nindexing = "blinn"\n', "indexing"),
        ('[[ramp]]\nname = "a"\nstops = "0:#000"\nhue_shift = 200\n', "hue shift"),
        ("ramps = 3\n", "only \\[\\[ramp\\]\\]"),
        ("[[ramp]\n", "not valid TOML"),
    ],
)
def test_bad_ramp_files_get_one_clear_error(tmp_path, text, message):
    path = tmp_path / "ramps.toml"
    path.write_text(text)
    with pytest.raises(ToonprepError, match=message):
        load_ramps(path)


def test_missing_ramp_file(tmp_path):
    with pytest.raises(ToonprepError, match="cannot read"):
        load_ramps(tmp_path / "nope.toml")


def test_ramp_table_overrides_preset_options():
    spec = ramp_spec({"preset": "tf2-lightwarp", "indexing": "lambert", "scale": 1.5})
    assert (spec.indexing, spec.scale) == ("lambert", 1.5)


# ---------------------------------------------------------------- PNG


def test_png_states_its_colour_space_and_reads_back():
    pixels = (np.random.default_rng(2).random((3, 5, 3)) * 255).astype(np.uint8)
    image = Image.open(io.BytesIO(encode_png(pixels)))
    image.load()
    assert image.mode == "RGB" and image.size == (5, 3)
    assert image.info["srgb"] == 0 and image.info["gamma"] == pytest.approx(0.45455)
    assert np.array_equal(np.array(image), pixels)
    assert np.array_equal(decode_png(encode_png(pixels)), pixels)
    wide = (np.random.default_rng(3).random((4, 6, 3)) * 65535).astype(np.uint16)
    data = encode_png(wide, linear=True)
    image16 = Image.open(io.BytesIO(data))
    assert image16.info["gamma"] == pytest.approx(1.0) and "srgb" not in image16.info
    assert np.array_equal(np.array(image16), wide >> 8)  # Pillow keeps the high byte of 16-bit RGB
    assert np.array_equal(decode_png(data), wide)


def test_quantize_codes_and_nan_refused():
    assert quantize(np.array([[0.0, 0.5, 1.0]])).tolist() == [[0, 188, 255]]
    assert quantize(np.array([[0.0, 0.5, 1.0]]), linear=True).tolist() == [[0, 32768, 65535]]
    with pytest.raises(ValueError):
        quantize(np.array([[np.nan, 0, 0]]))


# ---------------------------------------------------------------- preview


def test_preview_sphere_reads_the_ramp_per_pixel():
    # Four hard bands of distinct greys, half-Lambert: each sphere pixel away from band edges shows
    # the band of 0.5·N·L + 0.5 at its centre.
    spec = RampSpec(
        StopRamp(*parse_stops("0:#101010,0.25:#404040,0.5:#808080,0.75:#ffffff"), "constant"), "half-lambert"
    )
    texels = bake_ramp(spec, 64)[0]
    size = 48
    sphere = shade_sphere(texels, spec, size)
    band_values = texels[[0, 16, 32, 48], 0]
    checked = 0
    for row in range(size):
        for col in range(size):
            x, y = (col + 0.5) / size * 2 - 1, 1 - (row + 0.5) / size * 2
            r = math.hypot(x, y)
            if r > 1 - 4 / size:
                if r > 1 + 2 / size:
                    assert np.allclose(sphere[row, col], BACKGROUND)
                continue
            u = 0.5 * (x * LIGHT[0] + y * LIGHT[1] + math.sqrt(1 - r * r) * LIGHT[2]) + 0.5
            band = min(int(u * 4), 3)
            if abs(u * 4 - round(u * 4)) > 0.08:  # away from a band edge, all subsamples agree
                assert sphere[row, col, 0] == pytest.approx(band_values[band], abs=1e-12)
                checked += 1
    assert checked > size * size / 3


def test_preview_layout_shows_swatches():
    specs = [preset_spec("two-tone"), preset_spec("tf2-lightwarp")]
    entries = [(bake_ramp(s, 256)[0], s) for s in specs]
    image = render_preview(entries, size=60)
    assert image.shape == (2 * 66 + 6, 3 * 6 + 120 + 60, 3)
    assert np.all(np.isfinite(image)) and image.min() >= 0 and image.max() <= 1
    swatch_row = image[6 + 30, 6 : 6 + 120]
    assert np.allclose(swatch_row[:60], entries[0][0][0]) and np.allclose(swatch_row[60:], entries[0][0][255])
