"""Camera for the previewer: look-at and perspective matrices, orbit placement and auto-framing.

Conventions (glTF's): right-handed, +Y up, a model faces +Z. Matrices are float64 (4,4) numpy arrays for
column vectors, ``p_clip = projection @ view @ p_world`` (transpose them when a column-major buffer is wanted).
View space looks down -Z; clip depth is OpenGL's [-1, 1].

Orbit angles are in degrees: azimuth 0 puts the camera on the +Z side of the target (it sees the model's front),
positive azimuth turns it toward +X (counter-clockwise seen from above); elevation is the angle above the
horizontal plane through the target, +90 looks straight down.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from toonprep.errors import ToonprepError, require

#: Vertical field of view of the preview camera, degrees.
DEFAULT_FOV_Y = 35.0
#: Auto-framing leaves this fraction of the half-view free around the bounding sphere.
FRAME_MARGIN = 1.08


@dataclass(frozen=True)
class Camera:
    """A perspective camera: ``eye`` looks at ``target`` with ``up`` as screen-up (world space, any length).

    ``fov_y`` is the vertical field of view in degrees; ``near``/``far`` are positive view distances.
    """

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)
    fov_y: float = DEFAULT_FOV_Y
    near: float = 0.01
    far: float = 100.0

    def view_matrix(self) -> np.ndarray:
        """World -> view (4,4) float64: ``look_at(eye, target, up)``."""
        return look_at(self.eye, self.target, self.up)

    def projection_matrix(self, aspect: float) -> np.ndarray:
        """View -> clip (4,4) float64 for ``aspect`` = width / height."""
        return perspective(self.fov_y, aspect, self.near, self.far)


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """World -> view matrix (4,4) float64: ``eye`` goes to the origin, ``target`` onto -Z, ``up`` toward +Y.

    Raises :class:`ToonprepError` when ``eye == target`` or ``up`` is parallel to the viewing direction.
    """
    eye = np.asarray(eye, dtype=np.float64)
    forward = np.asarray(target, dtype=np.float64) - eye
    distance = np.linalg.norm(forward)
    require(distance > 0.0, "camera eye and target coincide")
    forward /= distance
    side = np.cross(forward, np.asarray(up, dtype=np.float64))
    side_length = np.linalg.norm(side)
    require(side_length > 1e-9, "camera up vector is parallel to the viewing direction")
    side /= side_length
    true_up = np.cross(side, forward)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = side, true_up, -forward
    view[:3, 3] = -view[:3, :3] @ eye
    return view


def perspective(fov_y: float, aspect: float, near: float, far: float) -> np.ndarray:
    """View -> clip matrix (4,4) float64 (OpenGL: view depths ``near``..``far`` map to NDC z -1..1).

    ``fov_y`` in degrees (0 < fov_y < 180), ``aspect`` = width / height > 0, ``0 < near < far``.
    """
    require(0.0 < fov_y < 180.0, f"field of view must be between 0 and 180 degrees, got {fov_y}")
    require(aspect > 0.0, f"aspect ratio must be positive, got {aspect}")
    require(0.0 < near < far, f"need 0 < near < far, got near={near}, far={far}")
    f = 1.0 / np.tan(np.radians(fov_y) / 2.0)
    projection = np.zeros((4, 4))
    projection[0, 0] = f / aspect
    projection[1, 1] = f
    projection[2, 2] = (far + near) / (near - far)
    projection[2, 3] = 2.0 * far * near / (near - far)
    projection[3, 2] = -1.0
    return projection


def bounding_sphere(points: np.ndarray) -> tuple[np.ndarray, float]:
    """A sphere holding every point of ``points`` (n,3): centre (3,) float64 = bounding-box centre, radius.

    Not the minimal sphere (at most sqrt(3) times larger), but stable and cheap. Radius 0 for a single point;
    :class:`ToonprepError` for no points or non-finite coordinates.
    """
    points = np.asarray(points)
    require(points.ndim == 2 and points.shape[1] == 3, f"points must have shape (n, 3), got {points.shape}")
    require(points.shape[0] > 0, "nothing to frame: the scene has no vertices")
    columns = [points[:, k] for k in range(3)]  # per-column reductions are much faster than axis=0 ones
    low = np.array([c.min() for c in columns], dtype=np.float64)
    high = np.array([c.max() for c in columns], dtype=np.float64)
    require(bool(np.isfinite(low).all() and np.isfinite(high).all()), "vertex positions are not finite")
    center = (low + high) / 2.0
    squared = sum((c - c.dtype.type(m)) ** 2 for c, m in zip(columns, center, strict=True))
    return center, float(np.sqrt(squared.max())) * (1.0 + 1e-6)


def union_sphere(spheres) -> tuple[np.ndarray, float]:
    """A sphere holding every sphere of ``spheres`` (an iterable of (centre (3,), radius)); as bounding_sphere,
    centred on the box around them, so it is exact for one sphere."""
    spheres = [(np.asarray(c, dtype=np.float64), float(r)) for c, r in spheres]
    require(bool(spheres), "nothing to frame")
    low = np.min([c - r for c, r in spheres], axis=0)
    high = np.max([c + r for c, r in spheres], axis=0)
    center = (low + high) / 2.0
    return center, max(float(np.linalg.norm(c - center)) + r for c, r in spheres)


def framing_distance(radius: float, fov_y: float, aspect: float, margin: float = FRAME_MARGIN) -> float:
    """Distance from which a sphere of ``radius`` fills the narrower field of view, with ``margin`` >= 1 left."""
    half_y = np.radians(fov_y) / 2.0
    half_x = np.arctan(np.tan(half_y) * aspect)
    return float(margin * radius / np.sin(min(half_x, half_y)))


def orbit_camera(
    center,
    radius: float,
    azimuth: float = 30.0,
    elevation: float = 20.0,
    distance: float | None = None,
    aspect: float = 1.0,
    fov_y: float = DEFAULT_FOV_Y,
) -> Camera:
    """Camera on a sphere around ``center`` looking at it, for a scene bounded by a sphere of ``radius``.

    Angles in degrees (module docstring). ``distance`` in world units from ``center``; ``None`` auto-frames the
    bounding sphere (:func:`framing_distance`). Near and far planes enclose the bounding sphere with slack for
    outlines. At elevation +-90 screen-up continues the orbit (it points away from the azimuth direction).
    """
    require(np.isfinite(radius) and radius >= 0.0, f"bounding radius must be finite and >= 0, got {radius}")
    radius = max(float(radius), 1e-6)
    if distance is None:
        distance = framing_distance(radius, fov_y, aspect)
    if not (np.isfinite(distance) and distance > 0.0):
        raise ToonprepError(f"camera distance must be positive, got {distance}")
    az, el = np.radians(azimuth), np.radians(elevation)
    toward_eye = np.array([np.cos(el) * np.sin(az), np.sin(el), np.cos(el) * np.cos(az)])
    center = np.asarray(center, dtype=np.float64)
    eye = center + distance * toward_eye
    up = np.array([0.0, 1.0, 0.0])
    if abs(np.cos(el)) < 1e-6:
        up = -np.sign(np.sin(el)) * np.array([np.sin(az), 0.0, np.cos(az)])
    slack = 2.0 * radius
    near = max(distance - slack, distance * 1e-3)
    far = distance + slack
    return Camera(tuple(eye), tuple(center), tuple(up), fov_y, near, far)
