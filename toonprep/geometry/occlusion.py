"""Per-vertex ray-cast terms: ambient occlusion and local thickness (open3d's Embree ``RaycastingScene``).

``ambient_occlusion(positions, triangles, normals, rays=64, max_distance=inf, seed=0) -> (n,) float64 in [0, 1]``
    The cosine-weighted fraction of the hemisphere around each vertex normal that the mesh blocks within
    ``max_distance``: 0 open, 1 fully enclosed. Directions are ``rays`` stratified samples of the unit disk lifted
    to the hemisphere (Malley's method: a uniform point ``(x, y)`` of the disk gives ``(x, y, sqrt(1 - x^2 - y^2))``,
    cosine-distributed), the same pattern for every vertex turned about its normal by an angle drawn from a
    ``seed``-ed generator, so the result is deterministic. Rays start ``1e-5 * bounding diagonal`` off the surface
    along the normal; a hit on one of the vertex's own faces (see below) blocks the ray only when the ray goes
    through the face from its front to its back (``d . m < 0``, ``m`` the face's normal by its winding: the ray
    enters the shape behind it). So at a hard concave edge (floor and wall), where the start of a floor copy lies on
    the wall, the rays into the room are open and those into the wall blocked, as seen from the vertex itself; the
    lone cube's corners are open. A vertex with a zero normal gets 0.

``thickness(positions, triangles, normals, rays=16, cone_degrees=30, seed=0) -> (n,) float64``
    The local thickness of the shape behind each vertex (the shape-diameter function of Shapira et al. 2008): the
    median distance to the first hit of ``rays`` rays cast inward, in a cone of half-angle ``cone_degrees`` about
    ``-normal``, starting ``1e-5 * bounding diagonal`` inside. The vertex's own faces are not the opposite side: a
    ray goes on through one it enters (from its front), and a ray whose first other hit is one it leaves the shape
    through (a ray tilted out of a convex corner: no opposite side) is left out, as are rays that hit nothing; a
    vertex none of whose rays is left gets ``inf``. Model units. So a unit cube gives 1 (up to ``1 / cos(cone)``)
    at its corners too, where the inward start lies on the side faces.

The vertex's own faces: those with a corner at its position (exactly equal: its weld group,
:func:`toonprep.geometry.weld.weld_positions`) and, for a T-junction, a face hit within the offset whose plane
passes through the position (within 1e-7 of the diagonal: float32 rounding). The start lies on those of them whose
closed triangle is within 1e-7 of the diagonal of it (found from the geometry, whichever Embree lists, and any it
lists within the offset). Where the start lies on one face, the ray goes into the shape there iff it goes behind it
(``d . m < 0``); on several (an edge or corner): behind all of them, in; in front of all, out; behind ``a`` but in
front of ``b``, in where that crease is concave (``b`` in front of ``a``'s plane: the shape is the union of both
sides), out where it is convex, and in with several such pairs only when all are concave. An own face hit further
along (a grazing ray) counts by its own side. The normals, the weld group and the corners decide, not the hit
distance, so a real face 1e-5 of the diagonal away still counts. A start can meet an own face only where it lies on
or behind the plane of one: where a face at the position leans more than ``acos(RISK) = 84`` degrees from the
vertex normal (for thickness ``acos(sin(cone) + RISK)``, 53 degrees at 30: then a ray of the cone can leave through
it), or the start lies within ``RISK`` (``sin(cone) + RISK``) of the offset from any face: hard edges and corners,
folds, T-junctions. Only those vertices' rays are cast again, listing every face along them (Embree's
``list_intersections``), and the rules applied to each hit; every other vertex keeps the first hit
(``test_occlusions`` / ``cast_rays``), where the rules change nothing. Hits are reduced in a fixed order (ties by
face index), so the result does not depend on the order Embree lists them in. On closed, consistently wound
meshes this gives what rays started along themselves (never on a face) give, a back-face first hit meaning the ray
went into the shape (tests/test_bake_masks_geometry.py: an L-prism, alien.glb's body parts).

Both need open3d (the ``open3d`` extra and Debian's ``libusb-1.0-0``); a missing one is a ``ToonprepError``.
Rays are cast in chunks of about 4M, so memory stays around 100 MB whatever the mesh size.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from toonprep.errors import require
from toonprep.geometry.lazy_jit import njit
from toonprep.geometry.normals import face_normals
from toonprep.geometry.proxies import as_vectors
from toonprep.geometry.tangents import basis_tangents
from toonprep.geometry.transfer import _open3d
from toonprep.geometry.weld import _as_triangles, weld_positions

_CHUNK_RAYS = 1 << 22
_OFFSET = 1e-5  # ray start above the surface, as a fraction of the bounding-box diagonal
_LIST_RAYS = 1 << 18  # rays per list_intersections call (it holds every hit along them)
#: Margin of the risk test, as a cosine (5.7 degrees) and a fraction of the offset: covers float32 rounding of the
#: start and the corners (the offset is 1e-5 of the diagonal, float32 rounding about 6e-8 of a coordinate).
_RISK = 0.1
_ON = 0.01  # a plane within this fraction of the offset of a vertex passes through it (1e-7 of the diagonal)


def ambient_occlusion(
    positions: np.ndarray, triangles: np.ndarray, normals: np.ndarray, rays: int = 64,
    max_distance: float = math.inf, seed: int = 0,
) -> np.ndarray:
    """Cosine-weighted occluded fraction of each vertex's hemisphere (see the module docstring)."""
    points, tri, unit = _inputs(positions, triangles, normals)
    require(int(rays) >= 1, f"the number of rays must be >= 1, got {rays}")
    require(float(max_distance) > 0.0, f"the maximum distance must be > 0, got {max_distance}")
    pattern = _disk_pattern(int(rays))
    lifted = np.column_stack([pattern, np.sqrt(np.maximum(0.0, 1.0 - (pattern ** 2).sum(axis=1)))])
    blocked = _cast(points, tri, unit, lifted, seed, occlusion=True, limit=float(max_distance))
    live = np.einsum("ij,ij->i", unit, unit) > 0.0
    return np.where(live, blocked.mean(axis=1), 0.0)


def thickness(
    positions: np.ndarray, triangles: np.ndarray, normals: np.ndarray, rays: int = 16, cone_degrees: float = 30.0,
    seed: int = 0,
) -> np.ndarray:
    """Median inward hit distance of each vertex (see the module docstring)."""
    points, tri, unit = _inputs(positions, triangles, normals)
    require(int(rays) >= 1, f"the number of rays must be >= 1, got {rays}")
    require(0.0 <= float(cone_degrees) < 90.0, f"the cone half-angle must lie in [0, 90) degrees, got {cone_degrees}")
    pattern = _disk_pattern(int(rays)) * math.sin(math.radians(float(cone_degrees)))  # uniform over the cone's disk
    lifted = np.column_stack([pattern, -np.sqrt(1.0 - (pattern ** 2).sum(axis=1))])  # about -normal
    distance = _cast(points, tri, unit, lifted, seed, occlusion=False, limit=math.inf, outward=-1.0)
    distance = np.where(np.isfinite(distance), distance, np.nan)
    hit_any = np.isfinite(distance).any(axis=1)
    out = np.full(len(points), np.inf)
    if hit_any.any():
        out[hit_any] = np.nanmedian(distance[hit_any], axis=1)
    return out


def _inputs(positions, triangles, normals):
    points = as_vectors("positions", positions).astype(np.float64)
    unit = as_vectors("normals", normals).astype(np.float64)
    require(unit.shape == points.shape, "positions and normals must have the same shape")
    tri = _as_triangles(triangles, len(points))
    length = np.linalg.norm(unit, axis=1, keepdims=True)
    unit = np.divide(unit, length, out=np.zeros_like(unit), where=length > 0.0)
    return points, tri, unit


def _disk_pattern(count: int) -> np.ndarray:
    """``count`` points spread evenly over the unit disk (a Fibonacci spiral: equal area per point)."""
    k = np.arange(count) + 0.5
    radius = np.sqrt(k / count)
    angle = k * math.pi * (3.0 - math.sqrt(5.0))
    return np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])


def _cast(points, tri, unit, lifted, seed, *, occlusion, limit, outward=1.0):
    """Cast the frame-local directions ``lifted`` (m, 3) from every vertex; (n, m) bool blocked (``occlusion``) or
    float hit distances (inf: no hit, nan: left out), with the self-hit rules of the module docstring."""
    o3d = _open3d()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(points.astype(np.float32)), o3d.core.Tensor(tri.astype(np.uint32)))
    n, m = len(points), len(lifted)
    out = np.zeros((n, m), bool) if occlusion else np.full((n, m), np.inf, np.float32)
    if n == 0 or len(tri) == 0:
        return out
    diagonal = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0))) or 1.0
    start = points + unit * (outward * _OFFSET * diagonal)
    tangent = basis_tangents(np.where(np.abs(unit).sum(axis=1, keepdims=True) > 0, unit, [0.0, 0.0, 1.0]))[:, :3]
    bitangent = np.cross(unit, tangent)
    turn = np.random.default_rng(seed).uniform(0.0, 2.0 * math.pi, n)
    step = max(1, _CHUNK_RAYS // m)
    buffer = np.empty((min(n, step) * m, 6), np.float32)
    frames = np.stack([tangent, bitangent, unit], axis=1)  # (n, 3, 3): rows T, B, N
    pattern = np.ascontiguousarray(lifted, dtype=np.float64)
    for lo in range(0, n, step):
        hi = min(n, lo + step)
        rays = buffer[: (hi - lo) * m]
        _fill_rays(start[lo:hi], frames[lo:hi], turn[lo:hi], pattern, rays)
        tensor = o3d.core.Tensor.from_numpy(rays)
        if occlusion:
            out[lo:hi] = scene.test_occlusions(tensor, tfar=limit).numpy().reshape(hi - lo, m)
        else:
            out[lo:hi] = scene.cast_rays(tensor)["t_hit"].numpy().reshape(hi - lo, m)
    _recast_self_hits(scene, points, tri, unit, start, frames, turn, pattern, out, occlusion=occlusion, limit=limit,
                      offset=_OFFSET * diagonal)
    return out


def _recast_self_hits(scene, points, tri, unit, start, frames, turn, pattern, out, *, occlusion, limit, offset):
    """Cast again the rays of the vertices whose start may lie on or behind one of their own faces, listing every
    hit, and write their results into ``out`` by the rules of the module docstring."""
    o3d = _open3d()
    n, m = out.shape
    groups, _ = weld_positions(points, 0.0)
    facing = face_normals(points, tri).astype(np.float64)  # (0, 0, 0) for a degenerate triangle
    # the sine of the widest tilt of a ray off -normal (thickness): a face leaning less than that can be left by one
    lean = 0.0 if occlusion else float(np.sqrt(np.max(pattern[:, 0] ** 2 + pattern[:, 1] ** 2)))
    near = scene.compute_distance(o3d.core.Tensor(start.astype(np.float32))).numpy() < (lean + _RISK) * offset
    lit = np.einsum("ij,ij->i", unit, unit) > 0.0
    fan_vertex, fan_face = _fan(groups, tri, facing)
    leaning = np.einsum("ij,ij->i", unit[fan_vertex], facing[fan_face]) < lean + _RISK
    flagged = np.zeros(n, bool)
    flagged[fan_vertex[leaning]] = True
    flagged &= lit
    flagged |= lit & near
    risky = np.flatnonzero(flagged)
    # the faces each start lies on (its closed triangle within _ON of the offset), whichever Embree lists
    pair = np.flatnonzero(flagged[fan_vertex])
    pair = pair[_touches(start[fan_vertex[pair]], points, tri[fan_face[pair]], facing[fan_face[pair]], _ON * offset)]
    on_vertex, on_face = fan_vertex[pair], fan_face[pair]
    step = max(1, _LIST_RAYS // m)
    for lo in range(0, len(risky), step):
        chosen = risky[lo:lo + step]
        rays = np.empty((len(chosen) * m, 6), np.float32)
        _fill_rays(start[chosen], frames[chosen], turn[chosen], pattern, rays)
        hits = {k: v.numpy() for k, v in scene.list_intersections(o3d.core.Tensor.from_numpy(rays)).items()}
        ray = hits["ray_ids"].astype(np.int64)
        face = hits["primitive_ids"].astype(np.int64)
        t = hits["t_hit"]
        # every ray also starts on its vertex's start faces: add them as hits at t = 0
        local = np.searchsorted(chosen, on_vertex)
        mine = (local < len(chosen)) & (chosen[np.minimum(local, len(chosen) - 1)] == on_vertex)
        extra = (local[mine][:, None] * m + np.arange(m)[None, :]).reshape(-1)
        ray = np.concatenate([ray, extra])
        face = np.concatenate([face, np.repeat(on_face[mine], m)])
        t = np.concatenate([t, np.zeros(len(extra), t.dtype)])
        vertex = chosen[ray // m]
        # a face through the vertex: one at its position, or (a T-junction) one hit within the offset whose plane
        # passes through the vertex's position to float32 precision
        through = np.abs(np.einsum("ij,ij->i", points[vertex] - points[tri[face, 0]], facing[face])) <= _ON * offset
        own = (groups[tri[face]] == groups[vertex][:, None]).any(axis=1) | ((t <= offset) & through)
        along = np.einsum("ij,ij->i", rays[ray, 3:].astype(np.float64), facing[face])  # d . m
        on = own & (t <= offset) & (np.abs(facing[face]).sum(axis=1) > 0.0)  # faces the start lies on
        inside = _start_inside(ray, face, along, on, points, tri, facing, len(rays), default=not occlusion)
        later = own & ~on  # own faces further along (a grazing ray): the face's side decides
        if occlusion:
            out[chosen] = _blocked(ray, t, on | (later & (along >= 0.0)), limit, inside).reshape(-1, m)
        else:
            out[chosen] = _first_distance(ray, face, t, on | (later & (along <= 0.0)), later & (along > 0.0),
                                          inside).reshape(-1, m)


def _start_inside(ray, face, along, on, points, tri, facing, count, default):
    """(count,) bool: whether each ray goes into the shape where it starts (on the ``on`` faces: its own faces hit
    within the offset). Behind every such face (``d . m < 0``): inside; in front of every one: outside. A ray between
    two of them (behind ``a``, in front of ``b``) crosses a crease: inside where it is concave (``b`` lies in front of
    ``a``'s plane: the shape is the union of the two sides), outside where it is convex (the intersection); with
    several, inside only when every such pair is concave. A ray that starts on no face: ``default``."""
    inside = np.full(count, bool(default))
    behind, front = on & (along < 0.0), on & (along >= 0.0)
    has_behind = np.bincount(ray[behind], minlength=count) > 0
    has_front = np.bincount(ray[front], minlength=count) > 0
    inside[has_behind & ~has_front] = True
    inside[has_front & ~has_behind] = False
    mixed = has_behind & has_front
    a_ray, a_face = ray[behind & mixed[ray]], face[behind & mixed[ray]]
    b_ray, b_face = ray[front & mixed[ray]], face[front & mixed[ray]]
    order = np.argsort(b_ray, kind="stable")
    b_ray, b_face = b_ray[order], b_face[order]
    per_ray = np.bincount(b_ray, minlength=count)
    first = np.concatenate([[0], np.cumsum(per_ray)[:-1]])
    pairs = per_ray[a_ray]
    pair_a = np.repeat(np.arange(len(a_ray)), pairs)
    slot = np.arange(len(pair_a)) - np.repeat(np.cumsum(pairs) - pairs, pairs)
    pair_b = b_face[first[a_ray[pair_a]] + slot]
    centre = points[tri[pair_b]].mean(axis=1)
    concave = np.einsum("ij,ij->i", centre - points[tri[a_face[pair_a], 0]], facing[a_face[pair_a]]) > 0.0
    convex_ray = np.zeros(count, bool)
    convex_ray[a_ray[pair_a[~concave]]] = True
    inside[mixed] = ~convex_ray[mixed]
    return inside


def _fan(groups, tri, facing):
    """(vertex, face) int64 pairs: every vertex with every non-degenerate face that has a corner at its position
    (a face twice where two of its corners share it), vectorised."""
    n = len(groups)
    live = np.flatnonzero(np.einsum("ij,ij->i", facing, facing) > 0.0)
    corner_group = groups[tri[live]].reshape(-1)
    order = np.argsort(corner_group, kind="stable")
    count = np.bincount(corner_group, minlength=n) if len(corner_group) else np.zeros(n, np.int64)
    first = np.concatenate([[0], np.cumsum(count)[:-1]])
    per_vertex = count[groups]
    vertex = np.repeat(np.arange(n), per_vertex)
    slot = np.arange(len(vertex)) - np.repeat(np.cumsum(per_vertex) - per_vertex, per_vertex)
    return vertex, live[order[first[groups[vertex]] + slot] // 3]


def _touches(point, points, corners, facing, tolerance):
    """(k,) bool: ``point`` (k, 3) lies within ``tolerance`` of the closed triangle ``corners`` (k, 3) (unit normal
    ``facing``): of its plane, and of its inside of each edge line."""
    a, b, c = (points[corners[:, k]] for k in range(3))
    on = np.abs(np.einsum("ij,ij->i", point - a, facing)) <= tolerance
    for p, q in ((a, b), (b, c), (c, a)):
        inward = np.cross(facing, q - p)
        length = np.linalg.norm(inward, axis=1)
        on &= np.einsum("ij,ij->i", point - p, inward) >= -tolerance * length
    return on


def _blocked(ray, t, ignored, limit, inside):
    """(rays,) bool: a ray is blocked where it goes ``inside`` at its start, or by any hit within ``limit`` that is
    not ``ignored``."""
    blocked = inside.copy()
    blocked[ray[~ignored & (t <= limit)]] = True
    return blocked


def _first_distance(ray, face, t, ignored, leaves, inside):
    """(rays,) float32: the distance of each ray's first hit that is not ``ignored``; nan where that hit is one the
    ray ``leaves`` the shape through at its own vertex, or where the ray is not ``inside`` at its start (no opposite
    side); inf where there is none. Ties by face index, so the result does not depend on the order Embree lists the
    hits in."""
    keep = ~ignored
    ray, face, t, leaves = ray[keep], face[keep], t[keep], leaves[keep]
    order = np.lexsort((face, t, ray))
    ray, t, leaves = ray[order], t[order], leaves[order]
    head = np.flatnonzero(np.r_[True, ray[1:] != ray[:-1]]) if len(ray) else np.zeros(0, np.int64)
    out = np.full(len(inside), np.inf, np.float32)
    out[ray[head]] = np.where(leaves[head], np.nan, t[head])
    out[~inside] = np.nan
    return out


@njit(cache=True, parallel=True)
def _fill_rays(start, frames, turn, pattern, rays):  # pragma: no cover - compiled
    """rays[i * m + k] = (start_i, the pattern's direction k turned by turn_i about N, in frame i)."""
    m = pattern.shape[0]
    for i in prange(start.shape[0]):
        c, s = math.cos(turn[i]), math.sin(turn[i])
        for k in range(m):
            x = c * pattern[k, 0] - s * pattern[k, 1]
            y = s * pattern[k, 0] + c * pattern[k, 1]
            z = pattern[k, 2]
            row = i * m + k
            for a in range(3):
                rays[row, a] = start[i, a]
                rays[row, 3 + a] = x * frames[i, 0, a] + y * frames[i, 1, a] + z * frames[i, 2, a]
