"""Previewer speed (issue 13): the automatic MSAA sample count (4x MSAA unless the scene has more than one triangle
per two pixels, where llvmpipe's per-triangle MSAA cost buys little; an explicit count is always honoured), and the
framing of an item at the origin without a matrix product."""

from __future__ import annotations

import numpy as np
import pytest

from cli.main import main
from toonprep.preview.camera import orbit_camera
from toonprep.preview.renderer import AUTO_MSAA_DENSITY, DrawItem, RenderOptions, auto_samples

SIZE = (96, 96)


def sphere_item(subdivisions: int) -> DrawItem:
    trimesh = pytest.importorskip("trimesh")
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    positions = np.asarray(sphere.vertices, np.float32)
    return DrawItem(positions, np.asarray(sphere.faces, np.uint32), positions.copy())


def draw(renderer, item: DrawItem, samples: int | None) -> tuple[np.ndarray, int]:
    scene = renderer.upload([item])
    try:
        camera = orbit_camera(scene.center, scene.radius, 30.0, 20.0)
        options = RenderOptions(size=SIZE, samples=samples, outlines=("hull",))
        return renderer.render(scene, camera, options), renderer.samples_for(scene, options)
    finally:
        scene.release()


def test_auto_samples_rule():
    pixels = 1024 * 1024
    assert auto_samples(1564, pixels, 8) == 4
    assert auto_samples(int(AUTO_MSAA_DENSITY * pixels), pixels, 8) == 4
    assert auto_samples(int(AUTO_MSAA_DENSITY * pixels) + 1, pixels, 8) == 0
    assert auto_samples(1_310_720, pixels, 8) == 0  # the benchmark sphere
    assert auto_samples(100, pixels, 2) == 2  # never more than the driver offers
    assert auto_samples(100, pixels, 0) == 0


def test_auto_is_4x_msaa_on_a_coarse_scene_and_none_on_a_dense_one(renderer):
    coarse = sphere_item(2)  # 320 triangles on 9,216 pixels
    image, samples = draw(renderer, coarse, None)
    assert samples == min(4, renderer.ctx.max_samples) > 0
    assert np.array_equal(image, draw(renderer, coarse, samples)[0])
    aliased = draw(renderer, coarse, 0)[0]
    assert not np.array_equal(image, aliased)  # antialiasing really happened: the edge pixels differ

    dense = sphere_item(5)  # 20,480 triangles on 9,216 pixels
    image, samples = draw(renderer, dense, None)
    assert samples == 0
    assert np.array_equal(image, draw(renderer, dense, 0)[0])
    forced, samples = draw(renderer, dense, 4)  # an explicit count wins
    assert samples == 4 and not np.array_equal(forced, image)


def test_cli_samples_option(tmp_path, renderer, capsys):
    from toonprep.demo import demo_document

    source = tmp_path / "robot.glb"
    demo_document().save(source)
    assert main(["preview", str(source), "-o", str(tmp_path / "auto.png"), "--size", "64x64", "-q"]) == 0
    assert main(["preview", str(source), "-o", str(tmp_path / "four.png"), "--size", "64x64", "--samples", "4",
                 "-q"]) == 0
    assert (tmp_path / "auto.png").read_bytes() == (tmp_path / "four.png").read_bytes()
    assert main(["preview", str(source), "-o", str(tmp_path / "bad.png"), "--samples", "many"]) == 2
    assert "--samples must be auto or a whole number" in capsys.readouterr().err
    assert not (tmp_path / "bad.png").exists()


def test_identity_model_is_framed_as_the_transformed_points(renderer):
    """An item at the origin skips the (n, 3) @ (3, 3) product: the camera frames the same sphere."""
    from toonprep.preview.camera import bounding_sphere

    rng = np.random.default_rng(3)
    points = rng.normal(size=(3000, 3)).astype(np.float32)
    points[::7, 1] = -0.0
    triangles = np.arange(3000, dtype=np.uint32).reshape(-1, 3)
    scene = renderer.upload([DrawItem(points, triangles, model=np.eye(4))])
    try:
        transformed = points @ np.eye(3).T.astype(np.float32) + np.zeros(3, np.float32)
        center, radius = bounding_sphere(transformed)
        assert np.array_equal(scene.center, center) and scene.radius == radius
    finally:
        scene.release()
