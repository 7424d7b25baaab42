"""Analytic proxy shapes for normal transfer: sphere, ellipsoid, capsule, cylinder, plane and (rounded) box.

A proxy is a small frozen dataclass in world (model) units. Every proxy answers two queries on ``(n, 3)`` arrays:

* ``closest_point_normals(points) -> (closest (n,3), normals (n,3))``: the exact closest point of the proxy's surface
  to each point, inside or outside, and the outward unit normal of the surface there. Where the surface has no
  tangent plane (the rim of a capped cylinder, the edges and corners of a sharp box) the normal is the direction from
  the closest point to the query point, which lies in the cone of normals there. Where the closest point is not unique
  (the centre of a sphere, a point on a capsule's axis) one of them is chosen deterministically, as each class states.
* ``ray_normals(origins, directions, max_distance=inf) -> (hit (n,) bool, normals (n,3))``: the intersection of the
  line ``origin + t * direction`` with the surface at the smallest ``|t|`` (both signs of ``t`` count), ``t`` in units
  of the normalised direction; a hit needs ``|t| <= max_distance``. ``normals`` holds the outward unit normal at the
  hit, and zeros where ``hit`` is False.

All outputs are float64 and contain no NaN for finite input. Every proxy but the plane is convex, which the ray query
relies on: a line meets a convex solid in one interval ``[t_in, t_out]``, and a union of convex pieces that is itself
convex (a capsule, a rounded box) meets it in the union of the pieces' intervals.

The ``fit_*`` functions fit a proxy to points by least squares; each states its method.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import prange

from toonprep.errors import ToonprepError, require
from toonprep.geometry.lazy_jit import njit


def as_vectors(name: str, array: np.ndarray) -> np.ndarray:
    """Return ``array`` as a finite float64 ``(n, 3)`` array, or raise :class:`ToonprepError` naming ``name``."""
    values = np.asarray(array)
    require(values.ndim == 2 and values.shape[1] == 3, f"{name} must have shape (n, 3), got {values.shape}")
    require(np.issubdtype(values.dtype, np.number) and not np.iscomplexobj(values), f"{name} must be real numbers")
    values = values.astype(np.float64, copy=False)
    require(bool(np.isfinite(values).all()), f"{name} contain NaN or infinite values")
    return values


def as_vector(name: str, value, length: int = 3) -> np.ndarray:
    """``value`` as a read-only finite float64 vector of ``length`` numbers, or raise :class:`ToonprepError`."""
    array = np.asarray(value, dtype=np.float64).reshape(-1)
    require(array.shape == (length,) and bool(np.isfinite(array).all()), f"{name} must be {length} finite numbers")
    array.setflags(write=False)
    return array


def as_unit(name: str, value) -> np.ndarray:
    """``value`` (3 finite numbers, not all zero) normalised, read-only float64; else :class:`ToonprepError`."""
    array = as_vector(name, value)
    length = float(np.linalg.norm(array))
    require(length > 0.0, f"{name} must not be the zero vector")
    array = array / length
    array.setflags(write=False)
    return array


def _rotation(value) -> np.ndarray:
    matrix = np.asarray(value, dtype=np.float64)
    require(matrix.shape == (3, 3) and bool(np.isfinite(matrix).all()), "rotation must be a finite 3x3 matrix")
    require(
        np.allclose(matrix.T @ matrix, np.eye(3), atol=1e-6) and np.linalg.det(matrix) > 0.0,
        "rotation must be a proper rotation matrix (orthonormal columns, determinant +1)",
    )
    matrix = matrix.copy()
    matrix.setflags(write=False)
    return matrix


def _positive(name: str, value: float, allow_inf: bool = False) -> float:
    number = float(value)
    require(number > 0.0 and (allow_inf or math.isfinite(number)) and not math.isnan(number),
            f"{name} must be a positive number, got {value}")
    return number


def _normalised(vectors: np.ndarray) -> np.ndarray:
    """Rows divided by their length; the caller guarantees non-zero rows."""
    return vectors / np.linalg.norm(vectors, axis=1, keepdims=True)


def _perpendicular(axis: np.ndarray) -> np.ndarray:
    """A fixed unit vector perpendicular to the unit ``axis``: its cross product with the least aligned basis axis."""
    basis = np.zeros(3)
    basis[int(np.argmin(np.abs(axis)))] = 1.0
    side = np.cross(axis, basis)
    return side / np.linalg.norm(side)


def _radial_units(vectors: np.ndarray, fallback: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(unit rows, lengths)``; zero rows get ``fallback`` (a unit vector)."""
    lengths = np.linalg.norm(vectors, axis=1)
    units = np.empty_like(vectors)
    nonzero = lengths > 0.0
    units[nonzero] = vectors[nonzero] / lengths[nonzero, None]
    units[~nonzero] = fallback
    return units, lengths


def _sign(values: np.ndarray) -> np.ndarray:
    """+1 for values >= 0 (zero counts as positive), -1 otherwise."""
    return np.where(values >= 0.0, 1.0, -1.0)


# --- line intervals: (t_in, t_out) with t_in > t_out meaning "no intersection" -------------------------------------

_EMPTY = (math.inf, -math.inf)


def _quadratic_interval(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Interval where ``a t^2 + 2 b t + c <= 0`` for ``a > 0`` (empty where there is no real root)."""
    disc = b * b - a * c
    ok = disc >= 0.0
    root = np.sqrt(np.where(ok, disc, 0.0))
    q = -(b + np.where(b >= 0.0, root, -root))  # the root formula without cancellation
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = q / a
        t2 = np.where(q != 0.0, c / q, t1)
    t_in = np.where(ok, np.minimum(t1, t2), _EMPTY[0])
    t_out = np.where(ok, np.maximum(t1, t2), _EMPTY[1])
    return t_in, t_out


def _slab_interval(offset: np.ndarray, rate: np.ndarray, half_width) -> tuple[np.ndarray, np.ndarray]:
    """Interval where ``|offset + t * rate| <= half_width`` (per element; ``half_width`` may be inf)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-half_width - offset) / rate
        t2 = (half_width - offset) / rate
    moving = rate != 0.0
    inside = np.abs(offset) <= half_width
    t_in = np.where(moving, np.minimum(t1, t2), np.where(inside, -math.inf, _EMPTY[0]))
    t_out = np.where(moving, np.maximum(t1, t2), np.where(inside, math.inf, _EMPTY[1]))
    return t_in, t_out


def _sphere_interval(origins, directions, centre, radius):
    offset = origins - centre
    return _quadratic_interval(
        np.einsum("ij,ij->i", directions, directions), np.einsum("ij,ij->i", offset, directions),
        np.einsum("ij,ij->i", offset, offset) - radius * radius,
    )


def _cylinder_interval(origins, directions, centre, axis, half_length, radius):
    """Solid finite cylinder (flat caps at ``centre +- half_length * axis``); ``half_length`` may be inf."""
    offset = origins - centre
    h0 = offset @ axis
    dh = directions @ axis
    w = offset - h0[:, None] * axis
    d = directions - dh[:, None] * axis
    a = np.einsum("ij,ij->i", d, d)
    c = np.einsum("ij,ij->i", w, w) - radius * radius
    parallel = a == 0.0
    side_in, side_out = _quadratic_interval(np.where(parallel, 1.0, a), np.einsum("ij,ij->i", w, d), c)
    side_in = np.where(parallel, np.where(c <= 0.0, -math.inf, _EMPTY[0]), side_in)
    side_out = np.where(parallel, np.where(c <= 0.0, math.inf, _EMPTY[1]), side_out)
    cap_in, cap_out = _slab_interval(h0, dh, half_length)
    return np.maximum(side_in, cap_in), np.minimum(side_out, cap_out)


def _box_interval(origins, directions, half_extents):
    """Solid axis-aligned box ``|x_k| <= half_extents[k]`` in the box's own frame."""
    t_in, t_out = np.full(len(origins), -math.inf), np.full(len(origins), math.inf)
    for k in range(3):
        lo, hi = _slab_interval(origins[:, k], directions[:, k], half_extents[k])
        t_in, t_out = np.maximum(t_in, lo), np.minimum(t_out, hi)
    return t_in, t_out


def _union(intervals) -> tuple[np.ndarray, np.ndarray]:
    """Union of line intervals of convex pieces whose union is convex: min of entries, max of exits (of the pieces
    the line meets)."""
    entries = np.array([interval[0] for interval in intervals])
    exits = np.array([interval[1] for interval in intervals])
    meets = entries <= exits
    return np.where(meets, entries, _EMPTY[0]).min(axis=0), np.where(meets, exits, _EMPTY[1]).max(axis=0)


class _Proxy:
    """Shared ray query: subclasses give ``closest_point_normals`` and ``_line_interval`` (unit directions)."""

    def closest_point_normals(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def _line_interval(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def ray_normals(
        self, origins: np.ndarray, directions: np.ndarray, max_distance: float = math.inf
    ) -> tuple[np.ndarray, np.ndarray]:
        """Nearest surface hit along ``+-direction`` from each origin; see the module docstring.

        ``origins`` and ``directions`` are ``(n, 3)``; a zero direction never hits. ``max_distance`` >= 0 limits
        ``|t|`` (distance along the normalised direction). Returns ``(hit (n,) bool, normals (n, 3) float64)``.
        """
        origins = as_vectors("ray origins", origins)
        directions = as_vectors("ray directions", directions)
        require(origins.shape == directions.shape, "ray origins and directions must have the same shape")
        max_distance = float(max_distance)
        require(max_distance >= 0.0, f"max_distance must be >= 0, got {max_distance}")
        lengths = np.linalg.norm(directions, axis=1)
        valid = lengths > 0.0
        units = directions / np.where(valid, lengths, 1.0)[:, None]
        t_in, t_out = self._line_interval(origins, units)
        t = np.where(np.abs(t_in) <= np.abs(t_out), t_in, t_out)
        hit = valid & (t_in <= t_out) & np.isfinite(t) & (np.abs(t) <= max_distance)
        normals = np.zeros_like(origins)
        if hit.any():
            points = origins[hit] + t[hit, None] * units[hit]
            normals[hit] = self.closest_point_normals(points)[1]
        return hit, normals


@dataclass(frozen=True, eq=False)
class Sphere(_Proxy):
    """Sphere of ``radius`` around ``centre``; for the centre itself the closest point is ``centre + (0,0,radius)``."""

    centre: np.ndarray
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", as_vector("sphere centre", self.centre))
        object.__setattr__(self, "radius", _positive("sphere radius", self.radius))

    def closest_point_normals(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Closest points ``c + r * unit(p - c)`` and normals ``unit(p - c)``, both ``(n, 3)`` float64."""
        normals, _ = _radial_units(as_vectors("points", points) - self.centre, np.array([0.0, 0.0, 1.0]))
        return self.centre + self.radius * normals, normals

    def _line_interval(self, origins, directions):
        return _sphere_interval(origins, directions, self.centre, self.radius)


@dataclass(frozen=True, eq=False)
class Ellipsoid(_Proxy):
    """Ellipsoid ``sum(x_k^2 / radii_k^2) = 1`` in local coordinates ``x = rotation.T @ (p - centre)``.

    ``rotation``'s columns are the ellipsoid's axes in world space. The closest point is found by solving the
    Lagrange condition ``x_k = radii_k^2 y_k / (radii_k^2 + t)`` for ``t`` (see :func:`_ellipsoid_closest_local`).
    """

    centre: np.ndarray
    radii: np.ndarray
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))

    def __post_init__(self) -> None:
        radii = as_vector("ellipsoid radii", self.radii)
        require(bool((radii > 0.0).all()), f"ellipsoid radii must be positive, got {radii.tolist()}")
        object.__setattr__(self, "centre", as_vector("ellipsoid centre", self.centre))
        object.__setattr__(self, "radii", radii)
        object.__setattr__(self, "rotation", _rotation(self.rotation))

    def closest_point_normals(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exact closest points and outward normals (``rotation @ (x / radii^2)``, normalised), ``(n, 3)`` float64.

        Points on a symmetry plane inside the ellipsoid, whose closest point is one of a mirror pair, get the one on
        the positive side of the shortest axis.
        """
        local = (as_vectors("points", points) - self.centre) @ self.rotation
        closest = _ellipsoid_closest_local(np.ascontiguousarray(local), self.radii)
        normals = _normalised((closest / self.radii**2) @ self.rotation.T)
        return closest @ self.rotation.T + self.centre, normals

    def _line_interval(self, origins, directions):
        o = ((origins - self.centre) @ self.rotation) / self.radii
        d = (directions @ self.rotation) / self.radii
        return _quadratic_interval(
            np.einsum("ij,ij->i", d, d), np.einsum("ij,ij->i", o, d), np.einsum("ij,ij->i", o, o) - 1.0
        )


@njit(cache=True, parallel=True)
def _ellipsoid_closest_local(points, radii):
    """Closest points on the axis-aligned ellipsoid ``sum(x_k^2/radii_k^2) = 1`` to ``points`` (n,3) float64.

    Stationary points of ``|x - y|^2`` on the surface satisfy ``x_k = a_k^2 y_k / (a_k^2 + t)``; the closest one is
    the largest root ``t > -a_min^2`` of ``F(t) = sum (a_k y_k / (a_k^2 + t))^2 - 1``, which is convex and decreasing
    there. With ``s = t + a_min^2`` (no cancellation near the pole), the root lies in ``[lo, hi]`` with
    ``lo = max(0, max_k (a_k |y_k| - a_k^2 + a_min^2))`` (there one term alone is >= 1) and ``hi = a_max |y|``
    (there every term is small enough). Newton's method runs on ``phi(s) = (F + 1)^(-1/2) - 1``, which is increasing
    and concave (a power mean of the affine ``a_k^2 + t``), hence nearly linear, and converges monotonically from
    ``lo`` in a few steps; it is kept inside the bracket (bisection if a rounded step would leave it). When ``y`` has
    no component along the shortest axes and ``F(-a_min^2) <= 0``, the root does not exist and the closest point lies
    on the shortest axes' circle of ``t = -a_min^2`` (the degenerate case of Eberly's "Distance from a point to an
    ellipse, an ellipsoid, or a hyperellipsoid").
    """
    n = points.shape[0]
    out = np.empty((n, 3))
    a_min = radii.min()
    a_max = radii.max()
    a2 = radii * radii
    shift = a2 - a_min * a_min  # d_k(s) = shift_k + s
    for i in prange(n):
        y = points[i]
        on_short_axes = True
        f0 = -1.0
        for k in range(3):
            if shift[k] == 0.0:
                if y[k] != 0.0:
                    on_short_axes = False
            else:
                term = radii[k] * y[k] / shift[k]
                f0 += term * term
        if on_short_axes and f0 <= 0.0:
            rest = 1.0
            for k in range(3):
                if shift[k] != 0.0:
                    out[i, k] = a2[k] * y[k] / shift[k]
                    rest -= (out[i, k] / radii[k]) ** 2
            first = True
            for k in range(3):
                if shift[k] == 0.0:
                    out[i, k] = a_min * np.sqrt(max(rest, 0.0)) if first else 0.0
                    first = False
            continue
        lo = 0.0
        norm2 = 0.0
        for k in range(3):
            lo = max(lo, radii[k] * abs(y[k]) - shift[k])
            norm2 += y[k] * y[k]
        hi = max(lo, a_max * np.sqrt(norm2))
        s = lo
        for _ in range(100):
            total = 0.0  # S(s) = F(s) + 1
            slope = 0.0  # S'(s)
            for k in range(3):
                if y[k] != 0.0:
                    d = shift[k] + s
                    term = radii[k] * y[k] / d
                    total += term * term
                    slope -= 2.0 * term * term / d
            if total > 1.0:
                lo = s
            elif total < 1.0:
                hi = s
            else:
                break
            step = s + 2.0 * (total - total * np.sqrt(total)) / slope if slope < 0.0 else 0.5 * (lo + hi)
            if not (lo < step < hi):
                step = 0.5 * (lo + hi)
            if abs(step - s) <= 1e-16 * max(s, 1e-300) or hi - lo <= 2e-16 * hi:
                s = step
                break
            s = step
        for k in range(3):
            out[i, k] = a2[k] * y[k] / (shift[k] + s) if y[k] != 0.0 else 0.0
    return out


@dataclass(frozen=True, eq=False)
class Capsule(_Proxy):
    """Points within ``radius`` of the segment ``centre +- half_length * axis`` (``axis`` is normalised).

    For a point on the segment itself the closest point is taken in a fixed direction perpendicular to the axis.
    """

    centre: np.ndarray
    axis: np.ndarray
    half_length: float
    radius: float

    def __post_init__(self) -> None:
        half_length = float(self.half_length)
        require(math.isfinite(half_length) and half_length >= 0.0, "capsule half_length must be a finite number >= 0")
        object.__setattr__(self, "centre", as_vector("capsule centre", self.centre))
        object.__setattr__(self, "axis", as_unit("capsule axis", self.axis))
        object.__setattr__(self, "half_length", half_length)
        object.__setattr__(self, "radius", _positive("capsule radius", self.radius))

    def closest_point_normals(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Closest points ``s + r * unit(p - s)`` with ``s`` the nearest segment point; normals ``unit(p - s)``."""
        offset = as_vectors("points", points) - self.centre
        h = np.clip(offset @ self.axis, -self.half_length, self.half_length)
        spine = self.centre + h[:, None] * self.axis
        normals, _ = _radial_units(offset + self.centre - spine, _perpendicular(self.axis))
        return spine + self.radius * normals, normals

    def _line_interval(self, origins, directions):
        ends = [self.centre + sign * self.half_length * self.axis for sign in (-1.0, 1.0)]
        return _union([
            _cylinder_interval(origins, directions, self.centre, self.axis, self.half_length, self.radius),
            *(_sphere_interval(origins, directions, end, self.radius) for end in ends),
        ])


@dataclass(frozen=True, eq=False)
class Cylinder(_Proxy):
    """Closed cylinder of ``radius`` around ``centre +- half_length * axis`` with flat caps.

    ``half_length = math.inf`` gives an infinite cylinder (no caps). On the axis the radial direction is a fixed
    perpendicular of the axis.
    """

    centre: np.ndarray
    axis: np.ndarray
    half_length: float
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", as_vector("cylinder centre", self.centre))
        object.__setattr__(self, "axis", as_unit("cylinder axis", self.axis))
        object.__setattr__(self, "half_length", _positive("cylinder half_length", self.half_length, allow_inf=True))
        object.__setattr__(self, "radius", _positive("cylinder radius", self.radius))

    def closest_point_normals(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Closest points on the side, a cap or a rim circle, with the normal there (``(n, 3)`` float64).

        Inside, the nearer of side and cap wins (side on a tie); outside beyond a rim, the normal is the direction
        from the rim point to the query point.
        """
        offset = as_vectors("points", points) - self.centre
        h = offset @ self.axis
        radial, r = _radial_units(offset - h[:, None] * self.axis, _perpendicular(self.axis))
        cap_sign = _sign(h)
        within_axial = np.abs(h) <= self.half_length
        within_radial = r <= self.radius
        side = within_axial & (~within_radial | (self.radius - r <= self.half_length - np.abs(h)))
        cap = within_radial & ~side
        rim = ~within_axial & ~within_radial
        height = np.where(side, h, cap_sign * self.half_length)  # axial coordinate of the closest point
        across = np.where(cap, r, self.radius)
        closest = height[:, None] * self.axis + across[:, None] * radial
        normals = np.where(side[:, None], radial, cap_sign[:, None] * self.axis)
        if rim.any():
            normals[rim] = _normalised(offset[rim] - closest[rim])
        return closest + self.centre, normals

    def _line_interval(self, origins, directions):
        return _cylinder_interval(origins, directions, self.centre, self.axis, self.half_length, self.radius)


@dataclass(frozen=True, eq=False)
class Plane(_Proxy):
    """Infinite plane through ``centre`` with unit ``normal`` (normalised); every point's normal is ``normal``."""

    centre: np.ndarray
    normal: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", as_vector("plane centre", self.centre))
        object.__setattr__(self, "normal", as_unit("plane normal", self.normal))

    def closest_point_normals(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Orthogonal projections onto the plane and the constant normal, ``(n, 3)`` float64."""
        points = as_vectors("points", points)
        closest = points - ((points - self.centre) @ self.normal)[:, None] * self.normal
        return closest, np.broadcast_to(self.normal, points.shape).copy()

    def _line_interval(self, origins, directions):
        rate = directions @ self.normal
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -((origins - self.centre) @ self.normal) / rate
        t = np.where(rate != 0.0, t, math.inf)
        return t, np.where(rate != 0.0, t, -math.inf)


@dataclass(frozen=True, eq=False)
class Box(_Proxy):
    """Box with outer ``half_extents`` along ``rotation``'s columns, edges rounded by ``radius`` (0 = sharp).

    The rounded box is the set of points within ``radius`` of the core box with half extents
    ``half_extents - radius`` (so ``radius <= min(half_extents)``). Inside the core the nearest face wins (the first
    axis on a tie, the positive side at zero).
    """

    centre: np.ndarray
    half_extents: np.ndarray
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    radius: float = 0.0

    def __post_init__(self) -> None:
        half = as_vector("box half_extents", self.half_extents)
        radius = float(self.radius)
        require(bool((half > 0.0).all()), f"box half_extents must be positive, got {half.tolist()}")
        require(0.0 <= radius <= half.min(), f"box radius must lie in [0, min(half_extents)], got {self.radius}")
        object.__setattr__(self, "centre", as_vector("box centre", self.centre))
        object.__setattr__(self, "half_extents", half)
        object.__setattr__(self, "rotation", _rotation(self.rotation))
        object.__setattr__(self, "radius", radius)

    @property
    def _core(self) -> np.ndarray:
        return self.half_extents - self.radius

    def closest_point_normals(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Closest points and normals (``(n, 3)`` float64): outside the core, ``q + radius * unit(y - q)`` with ``q``
        the nearest core point; inside it, the projection onto the nearest face."""
        local = (as_vectors("points", points) - self.centre) @ self.rotation
        core = self._core
        nearest = np.clip(local, -core, core)
        outward = local - nearest
        length = np.linalg.norm(outward, axis=1)
        outside = length > 0.0
        normals = np.zeros_like(local)
        normals[outside] = outward[outside] / length[outside, None]
        closest = nearest + self.radius * normals
        inside = np.flatnonzero(~outside)
        if inside.size:
            face = np.argmin(core - np.abs(local[inside]), axis=1)
            sign = _sign(local[inside, face])
            normals[inside, face] = sign
            closest[inside] = local[inside]
            closest[inside, face] = sign * self.half_extents[face]
        return closest @ self.rotation.T + self.centre, normals @ self.rotation.T

    def _line_interval(self, origins, directions):
        o = (origins - self.centre) @ self.rotation
        d = directions @ self.rotation
        core, r = self._core, self.radius
        if r == 0.0:
            return _box_interval(o, d, core)
        pieces = [_box_interval(o, d, core + r * np.eye(3)[k]) for k in range(3)]
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
        pieces += [_sphere_interval(o, d, corner * core, r) for corner in corners]
        for k in range(3):
            for corner in corners[corners[:, k] > 0]:
                centre = corner * core
                centre[k] = 0.0
                pieces.append(_cylinder_interval(o, d, centre, np.eye(3)[k], core[k], r))
        return _union(pieces)


# --- fits --------------------------------------------------------------------------------------------------------


def _fit_points(points: np.ndarray, minimum: int, shape: str) -> np.ndarray:
    points = as_vectors("points", points)
    article = "an" if shape[0] in "aeiou" else "a"
    require(len(points) >= minimum, f"fitting {article} {shape} needs at least {minimum} points, got {len(points)}")
    return points


def _principal_frame(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(mean, rotation, variances)``: rotation columns are the principal axes by decreasing variance, det +1."""
    mean = points.mean(axis=0)
    variances, vectors = np.linalg.eigh(np.cov((points - mean).T, bias=True))
    order = np.argsort(variances)[::-1]
    rotation = vectors[:, order]
    if np.linalg.det(rotation) < 0.0:
        rotation[:, 2] = -rotation[:, 2]
    return mean, rotation, variances[order]


def _article(word: str) -> str:
    """The indefinite article before ``word`` in a message (an ellipsoid, a sphere)."""
    return "an" if word[:1].lower() in "aeiou" else "a"


def _solve(design: np.ndarray, rhs: np.ndarray, shape: str) -> np.ndarray:
    """Least-squares solution of ``design @ x = rhs``; refuses rank-deficient systems (degenerate point sets)."""
    solution, _, rank, _ = np.linalg.lstsq(design, rhs, rcond=None)
    require(rank == design.shape[1], f"the points are too degenerate for {_article(shape)} {shape} fit")
    return solution


def fit_sphere(points: np.ndarray) -> Sphere:
    """Algebraic (Kasa) least-squares sphere through ``points`` (n >= 4, not coplanar).

    Solves ``|p|^2 = 2 c.p + k`` linearly for ``(c, k)`` (points centred and scaled first for conditioning), so
    ``radius = sqrt(k + |c|^2)``. Exact for points on a sphere, and usable for a cap of one.
    """
    points = _fit_points(points, 4, "sphere")
    mean = points.mean(axis=0)
    scale = float(np.sqrt(np.square(points - mean).sum(axis=1).mean())) or 1.0
    local = (points - mean) / scale
    solution = _solve(np.column_stack([2.0 * local, np.ones(len(local))]), np.square(local).sum(axis=1), "sphere")
    centre, k = solution[:3], solution[3]
    return Sphere(mean + scale * centre, scale * math.sqrt(max(k + centre @ centre, 0.0)) or scale)


def fit_ellipsoid(points: np.ndarray) -> Ellipsoid:
    """Least-squares ellipsoid with axes along the principal axes (PCA) of ``points`` (n >= 6).

    In the PCA frame (points centred and scaled), solves ``A x^2 + B y^2 + C z^2 + D x + E y + F z = 1`` linearly
    (algebraic distance), then completes the squares: centre ``-D/2A, ...``, radii ``sqrt(G/A), ...`` with
    ``G = 1 + D^2/4A + E^2/4B + F^2/4C``. Exact for points on an ellipsoid whose axes are the principal axes (any
    ellipsoid sampled evenly enough). Raises :class:`ToonprepError` when the best quadric is not an ellipsoid.
    """
    points = _fit_points(points, 6, "ellipsoid")
    mean, rotation, _ = _principal_frame(points)
    local = (points - mean) @ rotation
    scale = float(np.abs(local).max()) or 1.0
    local = local / scale
    solution = _solve(np.column_stack([local**2, local]), np.ones(len(local)), "ellipsoid")
    quadratic, linear = solution[:3], solution[3:]
    require(bool((quadratic > 0.0).all()), "the points do not outline an ellipsoid (the fitted quadric is not closed)")
    offset = -linear / (2.0 * quadratic)
    level = 1.0 + float(np.sum(linear**2 / (4.0 * quadratic)))
    return Ellipsoid(mean + scale * (rotation @ offset), scale * np.sqrt(level / quadratic), rotation)


def _fit_axis_circle(points: np.ndarray, shape: str) -> tuple[np.ndarray, np.ndarray, float, float]:
    """``(centre, axis, half_length, radius)``: PCA main axis, then a Kasa circle fit across it."""
    mean, rotation, _ = _principal_frame(points)
    axis = rotation[:, 0]
    local = (points - mean) @ rotation
    across = local[:, 1:]
    scale = float(np.abs(across).max()) or 1.0
    solution = _solve(np.column_stack([2.0 * across / scale, np.ones(len(across))]),
                      np.square(across / scale).sum(axis=1), shape)
    circle, k = solution[:2], solution[2]
    radius = scale * math.sqrt(max(k + circle @ circle, 0.0))
    require(radius > 0.0, f"the points are too degenerate for {_article(shape)} {shape} fit")
    low, high = float(local[:, 0].min()), float(local[:, 0].max())
    centre = mean + rotation @ np.array([0.5 * (low + high), scale * circle[0], scale * circle[1]])
    return centre, axis, 0.5 * (high - low), radius


def fit_cylinder(points: np.ndarray) -> Cylinder:
    """Cylinder around the principal axis of largest variance of ``points`` (n >= 3; meant for elongated shapes).

    The radius and axis position come from an algebraic (Kasa) circle fit of the points projected across the axis,
    which is exact for points on a cylinder and works for a partial arc; the caps sit at the extreme projections
    on the axis.
    """
    centre, axis, half_length, radius = _fit_axis_circle(_fit_points(points, 3, "cylinder"), "cylinder")
    require(half_length > 0.0, "the points are too degenerate to fit a cylinder")
    return Cylinder(centre, axis, half_length, radius)


def fit_capsule(points: np.ndarray) -> Capsule:
    """Capsule fitted like :func:`fit_cylinder`, with the spine shortened by the radius at each end (clamped at 0)."""
    centre, axis, half_length, radius = _fit_axis_circle(_fit_points(points, 3, "capsule"), "capsule")
    return Capsule(centre, axis, max(half_length - radius, 0.0), radius)


def fit_plane(points: np.ndarray) -> Plane:
    """Total least-squares plane: through the mean, normal = the principal axis of least variance (n >= 3).

    The sign of the normal is that of the eigenvector and carries no meaning; flip it as needed.
    """
    mean, rotation, variances = _principal_frame(_fit_points(points, 3, "plane"))
    require(variances[1] > 0.0, "the points are too degenerate to fit a plane")
    return Plane(mean, rotation[:, 2])


def fit_box(points: np.ndarray, radius: float = 0.0) -> Box:
    """Bounding box of ``points`` in their principal (PCA) frame, with edges rounded by ``radius`` (n >= 4)."""
    points = _fit_points(points, 4, "box")
    mean, rotation, _ = _principal_frame(points)
    local = (points - mean) @ rotation
    low, high = local.min(axis=0), local.max(axis=0)
    half = 0.5 * (high - low)
    if not (half > 0.0).all():
        raise ToonprepError("the points are too degenerate to fit a box (flat in some direction)")
    return Box(mean + rotation @ (0.5 * (low + high)), half, rotation, radius)
