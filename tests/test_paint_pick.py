"""toonprep.paint.pick: screen rays, ray picking and arc-length dab spacing, apart from any window.

Oracles: the renderer's own projection (a picked point projects back onto the pixel it was picked at), analytic
sphere intersections, and arc lengths measured along a circle.
"""

from __future__ import annotations

import numpy as np
from test_paint import uv_sphere

from toonprep.paint.pick import Picker, screen_ray, spaced_points
from toonprep.preview.camera import orbit_camera


def test_a_picked_point_projects_back_onto_its_pixel_and_lies_on_the_sphere():
    positions, _, tris = uv_sphere(48, 64)
    camera = orbit_camera((0.0, 0.0, 0.0), 1.0, 30.0, 20.0, aspect=320 / 240)
    picker = Picker(positions, tris)
    clip = camera.projection_matrix(320 / 240) @ camera.view_matrix()
    hits = 0
    for x, y in [(160, 120), (150, 100), (200, 140), (120, 130)]:
        origin, direction = screen_ray(camera, x, y, (320, 240))
        hit = picker.pick(origin, direction)
        assert hit is not None
        point, triangle = hit
        projected = clip @ np.append(point, 1.0)
        ndc = projected[:2] / projected[3]
        np.testing.assert_allclose((ndc + 1.0) / 2.0 * (320, 240) - 0.5, (x, y), atol=1e-6)
        assert abs(np.linalg.norm(point) - 1.0) < 0.01  # on the (tessellated) unit sphere
        assert np.dot(point, np.subtract(camera.eye, camera.target)) > 0  # the near side
        assert 0 <= triangle < len(tris)
        hits += 1
    assert hits == 4
    origin, direction = screen_ray(camera, 2, 2, (320, 240))
    assert picker.pick(origin, direction) is None  # the corner misses


def test_spaced_points_follow_the_surface_at_even_steps():
    radius = 1.0
    angle_end = 2.0  # a quarter-plus arc in one movement: a fast stroke

    def on_circle(a):
        return np.array([np.cos(a), np.sin(a), 0.0]) * radius

    start, end = on_circle(0.0), on_circle(angle_end)
    step = 0.1
    points = spaced_points(start, end, step, lambda f: on_circle(f * angle_end))
    chord = np.linalg.norm(end - start)
    assert int(chord / step) == 16 and len(points) in (19, 20)  # arc length (2.0) / step, not the chord's 16
    chain = np.array([start, *points])
    gaps = np.linalg.norm(np.diff(chain, axis=0), axis=1)
    assert gaps.max() <= step * 1.001 and gaps.min() > step * 0.95
    np.testing.assert_allclose(np.linalg.norm(points, axis=1), radius, atol=0.01)  # near the surface, not the chord
    assert spaced_points(start, start, step, lambda f: start) == []
    assert len(spaced_points(start, on_circle(0.05), step, lambda f: on_circle(f * 0.05))) == 0  # waits for more
