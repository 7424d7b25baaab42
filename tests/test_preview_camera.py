"""Camera matrices and framing against their definitions (no OpenGL needed)."""

from __future__ import annotations

import numpy as np
import pytest

from toonprep.errors import ToonprepError
from toonprep.preview.camera import bounding_sphere, look_at, orbit_camera, perspective, union_sphere


def project(camera, points, aspect):
    clip = np.c_[points, np.ones(len(points))] @ (camera.projection_matrix(aspect) @ camera.view_matrix()).T
    return clip[:, :3] / clip[:, 3:]


def test_look_at_puts_eye_at_origin_and_target_on_minus_z():
    eye, target = np.array([3.0, 2.0, -1.0]), np.array([0.5, -1.0, 2.0])
    view = look_at(eye, target, (0.0, 1.0, 0.0))
    assert np.allclose(view @ np.append(eye, 1.0), [0, 0, 0, 1])
    t = view @ np.append(target, 1.0)
    assert np.allclose(t[:2], 0.0) and t[2] == pytest.approx(-np.linalg.norm(target - eye))
    assert np.allclose(view[:3, :3] @ view[:3, :3].T, np.eye(3))  # a rotation
    assert np.linalg.det(view[:3, :3]) == pytest.approx(1.0)
    assert (view[:3, :3] @ np.array([0.0, 1.0, 0.0]))[1] > 0.0  # world up stays screen up


def test_perspective_maps_near_and_far_planes():
    projection = perspective(60.0, 2.0, 0.5, 20.0)
    for depth, ndc in [(0.5, -1.0), (20.0, 1.0)]:
        clip = projection @ np.array([0.0, 0.0, -depth, 1.0])
        assert clip[2] / clip[3] == pytest.approx(ndc)
    # The top of the view cone at distance d is d * tan(30 deg); the right edge is twice as far out.
    d = 4.0
    top = projection @ np.array([0.0, d * np.tan(np.radians(30.0)), -d, 1.0])
    right = projection @ np.array([2.0 * d * np.tan(np.radians(30.0)), 0.0, -d, 1.0])
    assert top[1] / top[3] == pytest.approx(1.0) and right[0] / right[3] == pytest.approx(1.0)


@pytest.mark.parametrize("aspect", [0.5, 1.0, 1.8])
def test_orbit_camera_frames_the_whole_sphere(aspect):
    rng = np.random.default_rng(2)
    center, radius = np.array([1.0, -2.0, 0.5]), 3.0
    directions = rng.normal(size=(4000, 3))
    surface = center + radius * directions / np.linalg.norm(directions, axis=1, keepdims=True)
    for azimuth, elevation in [(0, 0), (30, 20), (200, -60), (10, 90)]:
        camera = orbit_camera(center, radius, azimuth, elevation, aspect=aspect)
        ndc = project(camera, surface, aspect)
        assert np.abs(ndc).max() <= 1.0
        # Tight: the sphere spans at least 85% of the narrower half-extent.
        assert max(np.abs(ndc[:, 0]).max(), np.abs(ndc[:, 1]).max()) > 0.85


def test_orbit_angles_follow_the_gltf_convention():
    front = orbit_camera((0, 0, 0), 1.0, azimuth=0.0, elevation=0.0, distance=5.0)
    assert np.allclose(front.eye, (0, 0, 5))  # the model faces +Z: azimuth 0 sees its front
    right = orbit_camera((0, 0, 0), 1.0, azimuth=90.0, elevation=0.0, distance=5.0)
    assert np.allclose(right.eye, (5, 0, 0))
    above = orbit_camera((0, 0, 0), 1.0, azimuth=0.0, elevation=45.0, distance=2.0)
    assert above.eye[1] == pytest.approx(np.sqrt(2.0)) and above.eye[2] == pytest.approx(np.sqrt(2.0))


def test_straight_down_continues_the_orbit():
    # Just below 90 degrees, screen-up points along -Z for azimuth 0; at 90 it must not flip or fail.
    near_top = orbit_camera((0, 0, 0), 1.0, 0.0, 89.0, distance=3.0).view_matrix()
    top = orbit_camera((0, 0, 0), 1.0, 0.0, 90.0, distance=3.0).view_matrix()
    assert np.dot(near_top[1, :3], top[1, :3]) > 0.99


def test_bounding_sphere_holds_every_point():
    points = np.random.default_rng(3).uniform(-2, 5, size=(1000, 3)).astype(np.float32)
    center, radius = bounding_sphere(points)
    assert np.linalg.norm(points - center, axis=1).max() <= radius + 1e-9
    assert np.allclose(center, (points.min(0) + points.max(0)) / 2)


def test_union_sphere_holds_both_and_keeps_one():
    a, b = (np.array([0.0, 0.0, 0.0]), 1.0), (np.array([3.0, 0.0, 0.0]), 0.5)
    center, radius = union_sphere([a, b])
    for c, r in (a, b):
        assert np.linalg.norm(c - center) + r <= radius + 1e-12
    assert radius == pytest.approx(2.25)  # they span x in [-1, 3.5]
    center, radius = union_sphere([b])
    assert np.allclose(center, b[0]) and radius == pytest.approx(0.5)


def test_bad_camera_input_is_refused():
    with pytest.raises(ToonprepError):
        look_at((1, 2, 3), (1, 2, 3))
    with pytest.raises(ToonprepError):
        perspective(35.0, 1.0, 1.0, 0.5)
    with pytest.raises(ToonprepError):
        bounding_sphere(np.zeros((0, 3)))
    with pytest.raises(ToonprepError):
        bounding_sphere(np.array([[0.0, np.nan, 0.0]]))
    with pytest.raises(ToonprepError):
        orbit_camera((0, 0, 0), 1.0, distance=-1.0)
