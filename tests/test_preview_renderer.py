"""Image tests of the offscreen renderer (shaders/ through moderngl on EGL), measured with numbers.

Oracles are analytic (band shades from the formula, sRGB from its definition), geometric (dilated silhouettes,
connected components with scipy.ndimage) or a second path to the same picture (object-space vs tangent-space
outline encodings, flat vs split face normals). Antialiasing is off wherever colours are counted.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from toonprep.errors import ToonprepError
from toonprep.geometry.shapes import split_box
from toonprep.preview.camera import orbit_camera
from toonprep.preview.renderer import DrawItem, Ramp, Renderer, RenderOptions, get_renderer

GREEN = (0.0, 1.0, 0.0, 1.0)   # background
RED = (1.0, 0.0, 0.0, 1.0)     # outlines
SIZE = (256, 256)


def options(**changes) -> RenderOptions:
    base = dict(size=SIZE, samples=0, background=GREEN, outline_color=RED, outlines=())
    base.update(changes)
    return RenderOptions(**base)


def is_color(image: np.ndarray, rgba: tuple[float, ...]) -> np.ndarray:
    return (image[..., :3] == np.rint(np.asarray(rgba[:3]) * 255).astype(np.uint8)).all(axis=-1)


def srgb8(linear) -> np.ndarray:
    linear = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    srgb = np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * linear ** (1 / 2.4) - 0.055)
    return np.rint(srgb * 255.0)


def disk(radius: int) -> np.ndarray:
    y, x = np.mgrid[-radius : radius + 1, -radius : radius + 1]
    return x * x + y * y <= radius * radius


def render(renderer, items, azimuth=30.0, elevation=25.0, **changes) -> np.ndarray:
    scene = renderer.upload(items)
    try:
        camera = orbit_camera(scene.center, scene.radius, azimuth, elevation)
        return renderer.render(scene, camera, options(**changes))
    finally:
        scene.release()


def split_cube():
    """Unit cube, 24 vertices (4 per face, face normals), per-face tangent frames with random handedness."""
    positions, normals, _, triangles = split_box()
    axes = np.repeat(np.roll(np.eye(3), 1, axis=1).repeat(2, axis=0), 4, axis=0)  # face k's u axis: (k//2 + 1) % 3
    handedness = np.repeat(np.random.default_rng(5).choice([-1.0, 1.0], size=6), 4)
    tangents = np.column_stack([axes, handedness])
    return (positions.astype(np.float32), triangles.astype(np.uint32), normals.astype(np.float32),
            tangents.astype(np.float32))


def corner_diagonals(positions: np.ndarray) -> np.ndarray:
    """Smoothed outline normals of the cube: every copy of a corner gets the unit corner diagonal."""
    d = np.sign(positions)
    return (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)


def sphere(subdivisions: int = 4):
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=subdivisions)
    positions = np.asarray(mesh.vertices, np.float32)
    return positions, np.asarray(mesh.faces, np.uint32), positions / np.linalg.norm(positions, axis=1)[:, None]


def brute_force_adjacency(triangles: np.ndarray) -> np.ndarray:
    """(m,6) triangles-with-adjacency: 0,2,4 the triangle, 1,3,5 the far vertex across edges 01, 12, 20."""
    far = {}
    for a, b, c in triangles.tolist():
        far[(a, b)], far[(b, c)], far[(c, a)] = c, a, b
    rows = []
    for a, b, c in triangles.tolist():
        rows.append([a, far.get((b, a), a), b, far.get((c, b), b), c, far.get((a, c), c)])
    return np.array(rows, np.uint32)


def gap_pixels(renderer, item: DrawItem, azimuth: float, elevation: float, width: int = 6) -> int:
    """Background pixels inside the surface silhouette dilated by half the hull width."""
    surface = render(renderer, [item], azimuth, elevation)
    hull = render(renderer, [item], azimuth, elevation, outlines=("hull",), outline_width=width)
    silhouette = ~is_color(surface, GREEN)
    assert silhouette.sum() > 1000
    near = ndimage.binary_dilation(silhouette, structure=disk(width // 2))
    return int((near & is_color(hull, GREEN)).sum())


# -- toon shading -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("bands", [2, 3, 5])
def test_band_count_is_bands_plus_ambient(renderer, bands):
    positions, triangles, normals = sphere(5)
    base = np.array([0.8, 0.5, 0.3])
    # Light from the side: the visible hemisphere spans N.L in [-1, 1], so every band and the floor show.
    image = render(renderer, [DrawItem(positions, triangles, normals, base_color_factor=(*base, 1.0))],
                   azimuth=0.0, elevation=0.0, bands=bands, light_direction=(1.0, 0.0, 0.0))
    lit = image[~is_color(image, GREEN)][:, :3].astype(np.int64)
    colors = np.unique(lit, axis=0)
    shades = [0.12] + [k / bands for k in range(1, bands + 1)]
    expected = srgb8(base[None, :] * np.array(shades)[:, None])
    assert len(colors) == bands + 1
    distance = np.abs(colors[:, None, :] - expected[None, :, :]).max(axis=2)
    assert (distance.min(axis=1) <= 1).all()
    assert len(set(distance.argmin(axis=1).tolist())) == bands + 1


def test_texture_and_vertex_colors_multiply_in_linear(renderer):
    quad = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float32)
    triangles = np.array([[0, 1, 2], [0, 2, 3]], np.uint32)
    normals = np.tile(np.array([0, 0, 1], np.float32), (4, 1))
    texel = np.array([200, 120, 40], np.uint8)
    texture = np.tile(texel, (4, 4, 1))
    colors = np.tile(np.array([0.5, 1.0, 0.25, 1.0], np.float32), (4, 1))
    item = DrawItem(quad, triangles, normals, uvs=np.zeros((4, 2), np.float32), colors=colors,
                    base_color_texture=texture, base_color_factor=(1.0, 0.5, 1.0, 1.0))
    image = render(renderer, [item], azimuth=0.0, elevation=0.0, light_direction=(0.0, 0.0, 1.0))
    texel_linear = np.where(texel / 255 <= 0.04045, texel / 255 / 12.92, ((texel / 255 + 0.055) / 1.055) ** 2.4)
    expected = srgb8(texel_linear * np.array([0.5, 0.5, 0.25]))
    center = image[SIZE[1] // 2, SIZE[0] // 2, :3].astype(int)
    assert np.abs(center - expected).max() <= 1


def test_ramp_replaces_bands(renderer):
    positions, triangles, normals = sphere(4)
    ramp = np.zeros((1, 256, 3), np.uint8)
    ramp[:, :128] = (40, 60, 160)
    ramp[:, 128:] = (250, 220, 180)
    for ramp_of in ("options", "item"):
        item = DrawItem(positions, triangles, normals, ramp=Ramp(ramp) if ramp_of == "item" else None)
        image = render(renderer, [item], azimuth=0.0, elevation=0.0, light_direction=(1.0, 0.0, 0.0),
                       ramp=Ramp(ramp) if ramp_of == "options" else None)
        row = image[SIZE[1] // 2]
        lit = row[~is_color(row, GREEN)][:, :3].astype(int)
        # Half-Lambert: the dark ramp half covers the unlit left, the light half the lit right; nearest filter:
        # nothing in between.
        assert np.abs(lit[5] - [40, 60, 160]).max() <= 1
        assert np.abs(lit[-5] - [250, 220, 180]).max() <= 1
        assert len(np.unique(lit, axis=0)) == 2


def test_linear_ramp_with_scale_and_lambert_indexing(renderer):
    positions, triangles, normals = sphere(4)
    ramp = Ramp(np.full((1, 8, 3), 0.25, np.float32), half_lambert=False, scale=2.0)
    image = render(renderer, [DrawItem(positions, triangles, normals, ramp=ramp)], azimuth=0.0, elevation=0.0,
                   light_direction=(0.0, 0.0, 1.0))
    assert np.abs(image[SIZE[1] // 2, SIZE[0] // 2, :3].astype(int) - srgb8(0.5)).max() <= 1


def test_specular_is_a_hard_highlight(renderer):
    positions, triangles, normals = sphere(5)
    item = DrawItem(positions, triangles, normals, base_color_factor=(0.2, 0.2, 0.6, 1.0))
    plain = render(renderer, [item], azimuth=0.0, elevation=0.0, light_direction=(0.0, 0.0, 1.0))
    shiny = render(renderer, [item], azimuth=0.0, elevation=0.0, light_direction=(0.0, 0.0, 1.0), specular=True)
    highlight = (shiny != plain).any(axis=2)
    assert highlight.sum() > 20
    # step(): every changed pixel is the same colour, base + white, clipped to white.
    assert (shiny[highlight][:, :3] == 255).all()
    assert highlight[SIZE[1] // 2, SIZE[0] // 2]


def test_flat_shading_matches_split_face_normals(renderer):
    positions, triangles, normals, _ = split_cube()
    flat = render(renderer, [DrawItem(positions, triangles)])
    split = render(renderer, [DrawItem(positions, triangles, normals)])
    assert (np.abs(flat.astype(int) - split.astype(int)).max(axis=2) > 1).mean() < 0.002


def test_mirrored_model_keeps_its_faces(renderer):
    positions, triangles, normals, _ = split_cube()
    mirror = np.diag([-1.0, 1.0, 1.0, 1.0])
    light = dict(light_direction=(0.0, 1.0, 0.5))  # symmetric under x -> -x
    plain = render(renderer, [DrawItem(positions, triangles, normals)], azimuth=30.0, **light)
    mirrored = render(renderer, [DrawItem(positions, triangles, normals, model=mirror)], azimuth=-30.0, **light)
    # The mirrored cube seen from the mirrored side is the mirror image (culling kept the outer faces).
    differ = (np.abs(plain[:, ::-1].astype(int) - mirrored.astype(int)).max(axis=2) > 1).mean()
    assert differ < 0.005


def test_msaa_blends_only_the_edges(renderer):
    positions, triangles, normals, _ = split_cube()
    item = DrawItem(positions, triangles, normals, base_color_factor=(1.0, 0.0, 0.0, 1.0))
    sharp = render(renderer, [item])
    smooth = render(renderer, [item], samples=4)
    # Away from any colour change (5x5 neighbourhood of one colour) the images are identical.
    flat = np.all([ndimage.maximum_filter(sharp[..., c], 5) == ndimage.minimum_filter(sharp[..., c], 5)
                   for c in range(3)], axis=0)
    assert flat.mean() > 0.8 and np.array_equal(smooth[flat], sharp[flat])
    # Silhouette pixels mix red and green; a linear 50/50 mix is sRGB 188, not 128.
    silhouette = ~is_color(sharp, GREEN)
    mixed = smooth[silhouette ^ ndimage.binary_dilation(silhouette)]
    blends = mixed[(mixed[:, 0] > 20) & (mixed[:, 1] > 20)]
    assert len(blends) > 50
    half = blends[np.abs(blends[:, 0].astype(int) - blends[:, 1]) <= 8]
    assert len(half) and np.abs(half[:, :2].astype(int) - 188).max() <= 12


def test_all_passes_together_with_msaa(renderer):
    positions, triangles, normals = sphere(3)
    item = DrawItem(positions, triangles, normals, adjacency=brute_force_adjacency(triangles))
    image = render(renderer, [item], samples=4, outlines=("hull", "geometry", "screen"), specular=True, rim=True,
                   normals="normal", size=(200, 120))
    assert image.shape == (120, 200, 4) and is_color(image, RED).sum() > 100


# -- outlines -----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("view", [(30.0, 25.0), (10.0, 10.0)])
def test_hull_gaps_raw_normals_but_not_baked(renderer, view):
    positions, triangles, normals, _ = split_cube()
    raw = DrawItem(positions, triangles, normals)
    baked = DrawItem(positions, triangles, normals, outline=corner_diagonals(positions))
    assert gap_pixels(renderer, raw, *view) > 0
    assert gap_pixels(renderer, baked, *view) == 0


def tangent_space(directions, normals, tangents) -> np.ndarray:
    bitangents = np.cross(normals, tangents[:, :3]) * tangents[:, 3:]
    return np.stack([(directions * t).sum(1) for t in (tangents[:, :3], bitangents, normals)], axis=1)


def octahedral_encode(v: np.ndarray) -> np.ndarray:
    p = v[:, :2] / np.abs(v).sum(axis=1, keepdims=True)
    sign = np.where(p >= 0.0, 1.0, -1.0)
    folded = (1.0 - np.abs(p[:, ::-1])) * sign
    return np.where(v[:, 2:] < 0.0, folded, p).astype(np.float32)


def test_outline_encodings_decode_to_the_same_hull(renderer):
    positions, triangles, normals, tangents = split_cube()
    diagonals = corner_diagonals(positions)
    tangent_dirs = tangent_space(diagonals, normals, tangents)
    octahedral = octahedral_encode(tangent_dirs)
    color = np.concatenate([tangent_dirs * 0.5 + 0.5, np.ones((len(positions), 1))], axis=1).astype(np.float32)
    common = dict(outlines=("hull",), outline_width=6)
    reference = render(renderer, [DrawItem(positions, triangles, normals, outline=diagonals)], **common)
    object_color = np.concatenate([diagonals * 0.5 + 0.5, np.ones((len(positions), 1))], axis=1)
    tangent = dict(outline_tangent_space=True, tangents=tangents)
    variants = [
        dict(outline=np.concatenate([diagonals, tangents[:, 3:]], axis=1)),  # TANGENT.xyz channel
        dict(outline=tangent_dirs, **tangent),
        dict(outline=object_color.astype(np.float32), outline_encoding="color"),
        dict(outline=color, outline_encoding="color", **tangent),
        dict(outline=octahedral_encode(diagonals), outline_encoding="octahedral"),
        dict(outline=octahedral, outline_encoding="octahedral", **tangent),
        dict(outline=octahedral * 0.5 + 0.5, outline_encoding="octahedral", outline_unorm=True, **tangent),
    ]
    for variant in variants:
        image = render(renderer, [DrawItem(positions, triangles, normals, **variant)], **common)
        assert (image != reference).any(axis=2).mean() < 0.001, variant


def test_width_mask_zero_removes_the_hull(renderer):
    positions, triangles, normals, tangents = split_cube()
    tangent_dirs = tangent_space(corner_diagonals(positions), normals, tangents)
    color = np.concatenate([tangent_dirs * 0.5 + 0.5, np.zeros((len(positions), 1))], axis=1).astype(np.float32)
    masked = DrawItem(positions, triangles, normals, tangents=tangents, outline=color, outline_encoding="color",
                      outline_tangent_space=True)
    assert not is_color(render(renderer, [masked], outlines=("hull",), outline_width=6), RED).any()
    vertex_alpha = np.tile(np.array([1, 1, 1, 0], np.float32), (len(positions), 1))
    masked = DrawItem(positions, triangles, normals, colors=vertex_alpha, outline=corner_diagonals(positions))
    assert not is_color(render(renderer, [masked], outlines=("hull",), outline_width=6), RED).any()


def test_world_width_hull_grows_with_width(renderer):
    positions, triangles, normals, _ = split_cube()
    item = DrawItem(positions, triangles, normals, outline=corner_diagonals(positions))
    counts = [is_color(render(renderer, [item], outlines=("hull",), outline_width_space="world",
                              outline_width=w), RED).sum() for w in (0.02, 0.05)]
    assert 0 < counts[0] < counts[1]


def test_distance_scaling_multiplies_the_width(renderer):
    positions, triangles, normals, _ = split_cube()
    item = DrawItem(positions, triangles, normals, outline=corner_diagonals(positions))
    hull = dict(outlines=("hull",), outline_width_space="world")
    doubled = render(renderer, [item], **hull, outline_width=0.03, outline_distance_scaling=(1.0, 2.0, 2.0))
    wide = render(renderer, [item], **hull, outline_width=0.06)
    assert is_color(wide, RED).sum() > 500
    assert (doubled != wide).any(axis=2).mean() < 0.001


def test_geometry_silhouette_of_a_sphere_is_one_closed_ring(renderer):
    positions, triangles, normals = sphere(3)
    item = DrawItem(positions, triangles, normals, adjacency=brute_force_adjacency(triangles))
    surface = render(renderer, [item])
    image = render(renderer, [item], outlines=("geometry",), silhouette_width=3)
    ring = is_color(image, RED)
    assert ndimage.label(ring, structure=np.ones((3, 3)))[1] == 1
    outside_or_inside, count = ndimage.label(~ring)
    assert count == 2
    assert outside_or_inside[SIZE[1] // 2, SIZE[0] // 2] != outside_or_inside[0, 0]
    silhouette = ~is_color(surface, GREEN)
    interior = ndimage.binary_erosion(silhouette, structure=disk(4))
    band = ndimage.binary_dilation(silhouette, structure=disk(5)) & ~interior
    assert not (ring & ~band).any()


@pytest.mark.parametrize("operator", ["sobel", "roberts"])
def test_screen_space_edges_find_the_cube_silhouette(renderer, operator):
    positions, triangles, normals, _ = split_cube()
    face_colors = np.repeat(np.random.default_rng(1).uniform(0.2, 0.9, (6, 4)), 4, axis=0).astype(np.float32)
    item = DrawItem(positions, triangles, normals, colors=face_colors)  # one colour per face
    surface = render(renderer, [item])
    image = render(renderer, [item], outlines=("screen",), edge_operator=operator)
    edges = is_color(image, RED)
    silhouette = ~is_color(surface, GREEN)
    boundary = silhouette & ~ndimage.binary_erosion(silhouette)
    near_edge = ndimage.binary_dilation(edges, structure=np.ones((3, 3)))
    assert (near_edge & boundary).sum() >= 0.97 * boundary.sum()
    # Inside each face (one colour, away from its borders) there is no edge.
    for shade in np.unique(surface[silhouette][:, :3], axis=0):
        face = (surface[..., :3] == shade).all(axis=2)
        assert not (edges & ndimage.binary_erosion(face, structure=disk(3))).any()


def test_normal_lines_stick_out_of_the_model(renderer):
    positions, triangles, normals, _ = split_cube()
    item = DrawItem(positions, triangles, normals, outline=corner_diagonals(positions))
    surface = render(renderer, [item])
    blue = (0.0, 0.0, 1.0, 1.0)
    for which in ("normal", "outline"):
        lines = is_color(render(renderer, [item], normals=which, normals_length=0.3, normals_color=blue), blue)
        assert (lines & is_color(surface, GREEN)).sum() > 20


# -- errors -------------------------------------------------------------------------------------------------


def test_no_context_is_a_clear_error(monkeypatch):
    import moderngl

    def refuse(*args, **kwargs):
        raise Exception("eglInitialize failed")

    monkeypatch.setattr(moderngl, "create_context", refuse)
    with pytest.raises(ToonprepError, match="no OpenGL 3.3 context .*EGL.*eglInitialize failed"):
        Renderer()


def test_bad_items_are_refused(renderer):
    positions, triangles, normals, _ = split_cube()
    with pytest.raises(ToonprepError, match="draw item 0: triangles index out of range"):
        renderer.upload([DrawItem(positions, triangles + 100, normals)])
    with pytest.raises(ToonprepError, match="needs NORMAL and TANGENT"):
        renderer.upload([DrawItem(positions, triangles, normals, outline=positions[:, :2],
                                  outline_encoding="octahedral", outline_tangent_space=True)])
    with pytest.raises(ToonprepError, match="NaN"):
        renderer.upload([DrawItem(np.full_like(positions, np.nan), triangles, normals)])
    with pytest.raises(ToonprepError, match="unknown outline mode"):
        render(renderer, [DrawItem(positions, triangles, normals)], outlines=("sketch",))


def test_renderer_survives_vtk_closing_its_offscreen_window():
    """pyvista/VTK terminates the process's EGL display when its window closes; the shared renderer recovers."""
    import pyvista

    positions, triangles, normals, _ = split_cube()
    item = DrawItem(positions=positions, triangles=triangles, normals=normals)
    before = render(get_renderer(), [item])
    plotter = pyvista.Plotter(off_screen=True)
    plotter.add_mesh(pyvista.Sphere())
    plotter.screenshot()
    plotter.close()
    after = render(get_renderer(), [item])
    assert get_renderer().alive()
    assert np.array_equal(before, after) and not is_color(before, GREEN).all()
