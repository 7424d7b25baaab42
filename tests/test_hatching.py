"""Tonal art maps (bake-ramp --hatching), threshold maps, and the hatching / dither styles of the previewer.

Oracles: ink coverage counted on the baked masks and on the PNGs decoded by Pillow; nesting checked texel by
texel at every mip; Bayer against its recursive definition built here; blue noise against white noise by its
power spectrum; the rendered styles against the N·L of the same sphere rendered by the plain toon shader (smooth
Lambert, no ambient: the pixel value *is* max(N·L, 0)).
"""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from PIL import Image

from toonprep.errors import ToonprepError
from toonprep.ramp.dither import bayer, blue_noise, threshold_bytes
from toonprep.ramp.hatching import HatchSpec, bake_tam, even_tones, spec_from_listing, tam_atlas
from toonprep_cli.main import main

SPECS = {
    "default": HatchSpec(),
    "single-direction": HatchSpec(tones=even_tones(8, 0.9), cross_hatch=None, angle=30.0, stroke_width=1.0,
                                  min_size=16, size=128),
    "dense-cross": HatchSpec(tones=(0.05, 0.2, 0.35, 0.6, 0.8, 0.95), cross_hatch=0.1, stroke_length=0.15,
                             stroke_width=2.0, seed=7),
}


@pytest.fixture(scope="module", params=list(SPECS))
def tam(request):
    return bake_tam(SPECS[request.param])


def test_tones_increase_and_match_within_two_percent_at_every_mip(tam):
    tones = np.asarray(tam.spec.tones)
    assert len(tam.ink) >= 3  # several mips generated
    for m, ink in enumerate(tam.ink):
        coverage = ink.reshape(len(tones), -1).mean(axis=1)  # counted here, not the baker's number
        assert np.all(np.diff(coverage) > 0), (m, coverage)
        assert np.max(np.abs(coverage - tones)) <= 0.02, (m, coverage, tones)
        np.testing.assert_allclose(coverage, tam.coverage[m])


def test_every_ink_texel_of_a_level_is_ink_in_the_next_at_every_mip(tam):
    for ink in tam.ink:
        assert not np.any(ink[:-1] & ~ink[1:])


def test_mips_halve_and_strokes_stay_crisp(tam):
    sizes = [ink.shape[1] for ink in tam.ink]
    assert sizes[0] == tam.spec.size and sizes[-1] == tam.spec.min_size
    assert all(a == 2 * b for a, b in zip(sizes, sizes[1:], strict=False))
    # strokes keep their texel width: a coarse mip needs fewer strokes than a fine one for the same tone
    assert np.all(tam.counts[-1] < tam.counts[0])


def test_cross_hatching_adds_the_second_direction_only_past_its_tone():
    spec = HatchSpec(angle=0.0, angle_jitter=0.0, cross_angle=90.0, cross_hatch=0.4, tones=(0.2, 0.3, 0.6, 0.8))
    ink = bake_tam(spec).ink[0]

    def vertical_runs(mask):  # texels inked with the texel above and below inked too: vertical strokes
        return np.mean(mask & np.roll(mask, 1, 0) & np.roll(mask, -1, 0) & ~np.roll(mask, 1, 1) & ~np.roll(mask, -1, 1))

    light = [vertical_runs(level) for level in ink[:2]]
    dark = [vertical_runs(level) for level in ink[2:]]
    assert max(light) < 0.002 < min(dark), (light, dark)


def test_bake_is_deterministic_and_the_seed_matters():
    a, b = bake_tam(HatchSpec(size=64, min_size=16)), bake_tam(HatchSpec(size=64, min_size=16))
    assert all(np.array_equal(x, y) for x, y in zip(a.ink, b.ink, strict=True))
    c = bake_tam(HatchSpec(size=64, min_size=16, seed=2))
    assert not np.array_equal(a.ink[0], c.ink[0])


@pytest.mark.parametrize("spec, message", [
    (HatchSpec(tones=(0.5, 0.2)), "increase"),
    (HatchSpec(tones=(0.2, 0.99)), "ink coverages"),
    (HatchSpec(size=100), "power of two"),
    (HatchSpec(stroke_width=20.0), "stroke width"),
])
def test_bad_specs_are_refused(spec, message):
    with pytest.raises(ToonprepError, match=message):
        bake_tam(spec)


# -- threshold maps -------------------------------------------------------------------------------------------


def test_bayer_is_the_recursive_index():
    m = np.array([[0]])
    for _ in range(3):
        m = np.vstack([np.hstack([4 * m, 4 * m + 2]), np.hstack([4 * m + 3, 4 * m + 1])])
    np.testing.assert_array_equal(np.round(bayer(8) * 64 - 0.5), m)
    np.testing.assert_array_equal(np.round(bayer(2) * 4 - 0.5), [[0, 2], [3, 1]])


def _low_frequency_share(pattern: np.ndarray) -> float:
    spectrum = np.abs(np.fft.fft2(pattern - pattern.mean())) ** 2
    f = np.fft.fftfreq(pattern.shape[0])
    radius = np.hypot(f[:, None], f[None, :])
    return float(spectrum[radius < 0.15].sum() / spectrum.sum())


def test_blue_noise_ranks_each_threshold_once_and_pushes_energy_to_high_frequencies():
    noise = blue_noise(64)
    np.testing.assert_array_equal(np.sort(noise.ravel() * 4096 - 0.5).round(), np.arange(4096))
    assert np.array_equal(noise, blue_noise(64))  # deterministic
    white = np.random.default_rng(0).random((64, 64))
    for level in (0.1, 0.3, 0.5, 0.8):
        blue_share = _low_frequency_share((noise < level).astype(float))
        white_share = _low_frequency_share((white < level).astype(float))
        assert blue_share < 0.35 * white_share, (level, blue_share, white_share)


def _lit(texels: np.ndarray, v: float) -> float:
    """The fraction of texels a flat shade v lights in the shader: v > T, T = the 8-bit texel read back (b / 255)."""
    return float(np.mean(v > texels.astype(np.float32) / np.float32(255.0)))


@pytest.mark.parametrize("thresholds", [blue_noise(64), blue_noise(8), bayer(16)],
                         ids=["blue-64", "blue-8", "bayer-16"])
def test_8_bit_thresholds_keep_a_flat_shade_as_bright_as_it_is(thresholds):
    """The texture's thresholds are strictly inside (0, 1): v = 1 lights every texel and v = 0 none, exactly (plain
    rounding put the top 8 of 4096 at 255, read as 1.0: ink under pure white); in between the lit fraction is v
    within one 8-bit step and one rank."""
    texels = threshold_bytes(thresholds)
    assert texels.dtype == np.uint8 and texels.min() >= 1 and texels.max() <= 254
    assert _lit(texels, 1.0) == 1.0 and _lit(texels, 0.0) == 0.0
    shades = np.linspace(0.0, 1.0, 2041)
    error = max(abs(_lit(texels, v) - v) for v in shades)
    assert error <= 1 / 255 + 1 / thresholds.size, error
    inner = (thresholds > 1 / 255) & (thresholds < 254 / 255)  # only the extremes moved off the nearest byte
    np.testing.assert_array_equal(texels[inner], np.floor(thresholds[inner] * 255.0 + 0.5))


def _dithered_plane(renderer, size, light_direction, **style):
    """The previewer's 1-bit dither of a plane that fills the picture, facing the camera (one N·L over it); black
    ink, white paper, no ambient, smooth Lambert. Returns the RGBA picture."""
    from toonprep.preview.camera import orbit_camera
    from toonprep.preview.renderer import DrawItem, RenderOptions

    positions = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float32)
    normals = np.tile(np.array([[0, 0, 1]], np.float32), (4, 1))
    scene = renderer.upload([DrawItem(positions=positions, triangles=np.array([[0, 1, 2], [0, 2, 3]]),
                                      normals=normals)])
    try:
        camera = orbit_camera(scene.center, scene.radius, 0.0, 0.0, 0.8, 1.0, 90.0)
        image = renderer.render(scene, camera, RenderOptions(
            size=size, outlines=(), samples=0, bands=0, ambient=0.0, style="dither", background=(1, 0, 0, 0),
            light_direction=light_direction, ink_color=(0, 0, 0), paper_color=(1, 1, 1), **style))
    finally:
        scene.release()
    assert np.all(image[..., 3] == 255)  # the plane fills the picture
    return image


@pytest.mark.parametrize("shade", [1.0, 0.0])
def test_blue_noise_dither_of_a_flat_white_or_black_shade_is_all_paper_or_all_ink(renderer, shade):
    """A plane facing the camera lit straight on (N·L = 1) is paper on every pixel, lit from behind (0) ink on
    every pixel, through the previewer's 8-bit blue-noise texture."""
    image = _dithered_plane(renderer, (128, 128), (0.0, 0.0, 1.0 if shade else -1.0), dither="blue-noise")
    assert np.all(image[..., 1] == (255 if shade else 0)), int(np.sum(image[..., 1] != (255 if shade else 0)))


# -- the command ----------------------------------------------------------------------------------------------


def test_command_writes_an_atlas_whose_tiles_have_the_listed_tones(tmp_path):
    out = tmp_path / "tam.png"
    assert main(["bake-ramp", "--hatching", "--levels", "4", "--cross-hatch", "none", "-o", str(out)]) == 0
    listing = json.loads((tmp_path / "tam.json").read_text())
    atlas = np.asarray(Image.open(io.BytesIO(out.read_bytes())).convert("L"))
    assert atlas.shape == (listing["height"], listing["width"]) == (256 + 128 + 64 + 32, 4 * 256)
    for level, tone in zip(listing["levels"], even_tones(4), strict=True):
        assert level["tone"] == tone
        for tile in level["tiles"]:
            x, y, size = tile["x"], tile["y"], tile["size"]
            coverage = float(np.mean(atlas[y : y + size, x : x + size] < 128))
            assert abs(coverage - tone) <= 0.02 and coverage == pytest.approx(tile["coverage"], abs=1e-4)
    # the listing's spec bakes the same TAM again (what preview --tam does)
    again = tam_atlas(bake_tam(spec_from_listing(listing)))[0]
    np.testing.assert_array_equal(again < 0.5, atlas < 128)


def test_command_tiles_one_png_per_level_and_mip(tmp_path):
    out = tmp_path / "h.png"
    assert main(["bake-ramp", "--hatching", "--tones", "0.2,0.5", "--hatch-size", "64", "--min-size", "16",
                 "--tiles", "-o", str(out)]) == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted(["h.json"] + [f"h_t{k}_m{m}.png" for k in range(2) for m in range(3)])
    lighter = np.asarray(Image.open(tmp_path / "h_t0_m1.png").convert("L")) < 128
    darker = np.asarray(Image.open(tmp_path / "h_t1_m1.png").convert("L")) < 128
    assert lighter.shape == (32, 32) and not np.any(lighter & ~darker)


@pytest.mark.parametrize("argv, message", [
    (["--hatching", "--tones", "0.5,0.2"], "tones must increase"),
    (["--hatching", "--tones", "0.2", "--levels", "3"], "not both"),
    (["--hatching", "--cross-hatch", "dark"], "--cross-hatch"),
    (["--bands", "3", "--levels", "4"], "--levels goes with --hatching"),
    (["--hatching", "--linear"], "--linear does not apply"),
])
def test_command_refuses_bad_options_with_one_line_and_no_file(tmp_path, capsys, argv, message):
    out = tmp_path / "x.png"
    assert main(["bake-ramp", *argv, "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and err.startswith("toonprep: error: ")
    assert list(tmp_path.iterdir()) == []


# -- the rendered styles --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sphere_scene(renderer):
    from toonprep.geometry.shapes import uv_sphere
    from toonprep.preview.camera import orbit_camera
    from toonprep.preview.renderer import DrawItem

    positions, normals, _, triangles = uv_sphere(1.0, rings=96, segments=128)
    scene = renderer.upload([DrawItem(positions=positions.astype(np.float32), triangles=triangles,
                                      normals=normals.astype(np.float32))])
    camera = orbit_camera(scene.center, scene.radius, 0.0, 0.0, None, 1.0, 35.0)
    yield scene, camera
    scene.release()


def _render(renderer, sphere_scene, **options):
    from toonprep.preview.renderer import RenderOptions

    scene, camera = sphere_scene
    base = dict(size=(512, 512), outlines=(), samples=0, bands=0, ambient=0.0, light_direction=(0.3, 0.5, 1.0),
                background=(1.0, 0.0, 0.0, 0.0), ink_color=(0.0, 0.0, 0.0), paper_color=(1.0, 1.0, 1.0))
    return renderer.render(scene, camera, RenderOptions(**{**base, **options}))


@pytest.fixture(scope="module")
def n_dot_l(renderer, sphere_scene):
    """max(N·L, 0) per pixel of the sphere (NaN off it), from the plain toon shader with smooth Lambert."""
    from toonprep.ramp.colorspace import srgb_to_linear

    image = _render(renderer, sphere_scene, style="toon")
    value = srgb_to_linear(image[..., 1].astype(np.float64) / 255.0)
    return np.where(image[..., 3] == 255, value, np.nan)


def _ink_by_light(image, n_dot_l, bins):
    ink = 1.0 - image[..., 1].astype(np.float64) / 255.0  # green: the background is red, ink black, paper white
    centres, means = [], []
    for lo, hi in zip(bins[:-1], bins[1:], strict=True):
        where = (n_dot_l >= lo) & (n_dot_l < hi)
        assert where.sum() > 400
        centres.append(0.5 * (lo + hi))
        means.append(float(ink[where].mean()))
    return np.array(centres), np.array(means)


@pytest.mark.parametrize("options", [dict(style="hatching"), dict(style="hatching", hatch_tile_pixels=128.0),
                                     dict(style="dither", dither="bayer"), dict(style="dither", dither="blue-noise")],
                         ids=["hatching", "hatching-minified", "dither-bayer", "dither-blue-noise"])
def test_ink_coverage_of_a_rendered_sphere_falls_with_n_dot_l(renderer, sphere_scene, n_dot_l, options):
    image = _render(renderer, sphere_scene, **options)
    lit = np.isfinite(n_dot_l)
    assert set(np.unique(image[lit][:, 1])) <= set(range(256))
    bins = np.linspace(0.05, 0.95, 7)
    light, ink = _ink_by_light(image, n_dot_l, bins)
    assert np.all(np.diff(ink) < 0), ink  # darker where the light is lower
    if options["style"] == "dither":
        # 1-bit: only ink and paper; the fraction of ink pixels is 1 - shade (linear light)
        assert set(np.unique(image[lit][:, 1])) <= {0, 255}
        np.testing.assert_allclose(ink, 1.0 - light, atol=0.05)
    else:
        # the TAM's tones interpolate to 1 - shade (Praun's blend of the two nearest levels)
        np.testing.assert_allclose(ink, 1.0 - light, atol=0.08)


def test_shader_bayer_pattern_is_the_8x8_matrix(renderer):
    """A plane facing the camera has one N·L: the dithered pixels are exactly the Bayer thresholds above it."""
    shade = np.cos(np.radians(60.0))  # light 60° off the normal: N·L = 0.5
    image = _dithered_plane(renderer, (64, 64), (0.0, np.sin(np.radians(60.0)), shade))
    paper = image[..., 1] == 255
    expected = np.tile(bayer(8) < shade, (8, 8))
    assert paper.mean() == pytest.approx(0.5, abs=1 / 64)
    np.testing.assert_array_equal(paper, expected)


def test_preview_command_styles_a_real_model(renderer, models_dir, tmp_path, capsys):
    model = models_dir / "Duck.glb"
    tam_png = tmp_path / "tam.png"
    assert main(["bake-ramp", "--hatching", "--hatch-size", "128", "-o", str(tam_png)]) == 0
    pictures = {}
    for style, extra in (("hatching", ["--tam", str(tmp_path / "tam.json")]), ("dither", ["--dither", "blue-noise"])):
        out = tmp_path / f"{style}.png"
        assert main(["preview", str(model), "--style", style, *extra, "--outline", "none", "--samples", "0",
                     "--bands", "0", "--size", "256x256", "--ink-color", "#000000", "-o", str(out)]) == 0
        pictures[style] = np.asarray(Image.open(out).convert("RGB"))
    on_model = np.any(pictures["dither"] != 255, axis=2)
    colours = {tuple(c) for c in pictures["dither"][on_model]}
    assert colours == {(0, 0, 0)}  # 1-bit: ink where not paper (the white background is paper too)
    assert 0.05 < on_model.mean() < 0.5
    assert np.any(np.all(pictures["hatching"] == 0, axis=2))  # ink strokes are drawn
    assert main(["preview", str(model), "--tam", str(tmp_path / "tam.json"), "-o", str(tmp_path / "x.png")]) == 2
    assert "--tam goes with --style hatching" in capsys.readouterr().err
    (tmp_path / "bad.json").write_text('{"spec": {"tones": [0.9, 0.1]}}')
    assert main(["preview", str(model), "--style", "hatching", "--tam", str(tmp_path / "bad.json"),
                 "-o", str(tmp_path / "y.png")]) == 2
    assert "tones must increase" in capsys.readouterr().err and not (tmp_path / "y.png").exists()


@pytest.mark.parametrize("cross", [0.0, 0.9])
def test_cross_hatch_tone_at_either_end_still_bakes(cross):
    tam = bake_tam(HatchSpec(tones=(0.2, 0.4), cross_hatch=cross, size=64, min_size=16))
    assert np.max(np.abs(tam.coverage - [0.2, 0.4])) <= 0.02
