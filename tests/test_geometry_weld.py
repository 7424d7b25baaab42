"""weld_positions against independent oracles: a Python dict on exact rows, brute-force O(n^2) distance graphs, and
the documented tolerance rule (collapsed triangles, then Kruskal by distance and position) vertex by vertex."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from toonprep.errors import ToonprepError
from toonprep.geometry.weld import exact_row_groups, kept_triangles, weld_positions


def first_occurrence(keys) -> np.ndarray:
    """Group ids by first occurrence of each hashable key (the oracle for labelling)."""
    ids: dict = {}
    return np.array([ids.setdefault(k, len(ids)) for k in keys], dtype=np.int64)


def exact_oracle(points: np.ndarray) -> np.ndarray:
    canonical = points + points.dtype.type(0.0)
    return first_occurrence(tuple(row.tobytes()) for row in canonical)


def brute_components(points: np.ndarray, tolerance: float) -> np.ndarray:
    """Connected components of the graph 'distance <= tolerance', by depth-first search over all pairs."""
    p = points.astype(np.float64)
    d = np.sqrt(((p[:, None, :] - p[None, :, :]) ** 2).sum(-1))
    label = np.full(len(p), -1)
    for start in range(len(p)):
        if label[start] >= 0:
            continue
        stack = [start]
        label[start] = start
        while stack:
            v = stack.pop()
            for w in np.flatnonzero((d[v] <= tolerance) & (label < 0)):
                label[w] = start
                stack.append(w)
    return first_occurrence(label)


def brute_constrained(points: np.ndarray, tolerance: float, triangles: np.ndarray) -> np.ndarray:
    """The documented tolerance weld, vertex by vertex over all pairs (no exact groups, no KD-tree).

    1. Bit-identical positions, and every pair of corners of one triangle within the tolerance (the triangle
       collapses), are joined unconditionally. 2. A triangle whose corners are then in three sets is *live*.
    3. Kruskal over all pairs within the tolerance by (squared distance, smaller position, larger position),
    refusing a merge that would put two corners of a live triangle into one set.
    """
    p = points.astype(np.float64)
    n = len(p)
    owner = list(range(n))
    sets = {i: {i} for i in range(n)}

    def join(i, j):
        a, b = owner[i], owner[j]
        if a != b:
            sets[a] |= sets.pop(b)
            for v in sets[a]:
                owner[v] = a

    def d2(i, j):
        return float(((p[i] - p[j]) ** 2).sum())

    canonical = points + points.dtype.type(0.0)
    for i, j in itertools.combinations(range(n), 2):
        if canonical[i].tobytes() == canonical[j].tobytes():
            join(i, j)
    for t in triangles.tolist():
        for k in range(3):
            if d2(t[k], t[(k + 1) % 3]) <= tolerance * tolerance:
                join(t[k], t[(k + 1) % 3])
    live = [set(t) for t in triangles.tolist() if len({owner[v] for v in t}) == 3]
    pairs = sorted(
        (d2(i, j), min(tuple(p[i]), tuple(p[j])), max(tuple(p[i]), tuple(p[j])), i, j)
        for i, j in itertools.combinations(range(n), 2)
        if np.sqrt(d2(i, j)) <= tolerance
    )
    for *_, i, j in pairs:
        a, b = owner[i], owner[j]
        if a != b and not any(t & sets[a] and t & sets[b] for t in live):
            join(i, j)
    return first_occurrence(owner)


def collapsed(points: np.ndarray, tolerance: float, triangles: np.ndarray) -> np.ndarray:
    """Triangles with two corners within the tolerance (by direct distance)."""
    p = points.astype(np.float64)[triangles]
    return (np.sqrt(((p - p[:, [1, 2, 0]]) ** 2).sum(-1)) <= tolerance).any(axis=1)


def test_exact_weld_matches_dict_oracle_and_numbers_by_first_occurrence():
    rng = np.random.default_rng(1)
    base = rng.normal(size=(300, 3)).astype(np.float32)
    points = base[rng.integers(0, 300, size=2000)]
    group, g = weld_positions(points)
    oracle = exact_oracle(points)
    assert group.dtype == np.int64 and g == oracle.max() + 1
    np.testing.assert_array_equal(group, oracle)
    assert np.all(group[np.unique(group, return_index=True)[1]] == np.arange(g))


def test_signed_zero_is_welded_and_neighbouring_floats_are_not():
    one = np.float32(1.0)
    points = np.array(
        [[0.0, 1.0, 2.0], [-0.0, 1.0, 2.0], [0.0, np.nextafter(one, np.float32(2)), 2.0], [0.0, 1.0, -0.0],
         [-0.0, 1.0, 0.0]],
        dtype=np.float32,
    )
    group, g = weld_positions(points)
    np.testing.assert_array_equal(group, [0, 0, 1, 2, 2])
    assert g == 3


def test_float64_rows_are_compared_as_float64():
    a = 1.0 + 2.0**-40  # equal to 1.0 in float32, not in float64
    points = np.array([[1.0, 0.0, 0.0], [a, 0.0, 0.0]])
    assert weld_positions(points)[1] == 2
    assert weld_positions(points.astype(np.float32))[1] == 1


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(*[st.sampled_from([0.0, -0.0, 0.5, -1.25, 3.0, 1e-30])] * 3), min_size=1, max_size=60))
def test_exact_weld_property(rows):
    points = np.array(rows, dtype=np.float64)
    group, g = weld_positions(points)
    np.testing.assert_array_equal(group, exact_oracle(points))


def test_exact_row_groups_on_wide_rows():
    rng = np.random.default_rng(2)
    rows = rng.integers(0, 3, size=(500, 8)).astype(np.float32)
    group, g = exact_row_groups(rows)
    np.testing.assert_array_equal(group, exact_oracle(rows))


@pytest.mark.parametrize("seed", range(4))
def test_tolerance_weld_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    tolerance = 0.05
    points = rng.uniform(0.0, 1.0, size=(250, 3))
    # Clusters straddling multiples of the tolerance (where grid rounding would split them).
    cells = rng.integers(1, 19, size=(40, 3)) * tolerance
    straddle = np.repeat(cells, 2, axis=0)
    straddle[0::2, 0] -= 1e-4
    straddle[1::2, 0] += 1e-4
    points = np.concatenate([points, straddle])
    group, g = weld_positions(points, tolerance)
    np.testing.assert_array_equal(group, brute_components(points, tolerance))
    assert np.all(group[250::2] == group[251::2])


def test_tolerance_weld_chains_transitively():
    points = np.array([[0.0, 0, 0], [0.9, 0, 0], [1.8, 0, 0], [5.0, 0, 0]])
    np.testing.assert_array_equal(weld_positions(points, 1.0)[0], [0, 0, 0, 1])


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("tolerance", [0.08, 0.2])  # 0.2: big components that would swallow whole triangles
def test_tolerance_weld_collapses_close_triangles_and_keeps_the_others(seed, tolerance):
    rng = np.random.default_rng(seed)
    points = rng.uniform(0.0, 1.0, size=(120, 3))
    points[100:] = points[rng.integers(0, 100, 20)]  # some bit-identical copies
    triangles = np.array([rng.choice(120, 3, replace=False) for _ in range(80)])
    group, g = weld_positions(points, tolerance, triangles)
    np.testing.assert_array_equal(group, brute_constrained(points, tolerance, triangles))
    gt = group[triangles]
    joined = (gt[:, 0] == gt[:, 1]) | (gt[:, 1] == gt[:, 2]) | (gt[:, 0] == gt[:, 2])
    close = collapsed(points, tolerance, triangles)
    assert np.all(joined[close]) and close.any() and (~close).any()
    np.testing.assert_array_equal(kept_triangles(triangles, group), triangles[~joined])


@pytest.mark.parametrize("seed", range(3))
def test_tolerance_weld_does_not_depend_on_vertex_or_triangle_order(seed):
    # A 4x4x4 grid at tolerance 1: every neighbour pair is a tie at distance 1 and the chains run everywhere, so
    # the triangles (corners 1.4 to 3 apart: not collapsed) refuse many welds; which ones must not depend on numbering.
    rng = np.random.default_rng(10 + seed)
    points = np.stack(np.meshgrid(*[np.arange(4.0)] * 3, indexing="ij"), -1).reshape(-1, 3)
    far = np.sqrt(((points[:, None] - points[None]) ** 2).sum(-1))
    triangles = []
    while len(triangles) < 20:
        t = rng.choice(64, 3, replace=False)
        if all(1.4 < far[t[k], t[(k + 1) % 3]] < 3 for k in range(3)):
            triangles.append(t)
    triangles = np.array(triangles)
    group = weld_positions(points, 1.0, triangles)[0]
    np.testing.assert_array_equal(group, brute_constrained(points, 1.0, triangles))
    assert 1 < len(set(group)) < 64
    for _ in range(3):
        perm = rng.permutation(64)  # new vertex i is old vertex perm[i]
        inverse = np.argsort(perm)
        shuffled = weld_positions(points[perm], 1.0, inverse[triangles][rng.permutation(20)][:, [1, 2, 0]])[0]
        same = group[:, None] == group[None, :]
        np.testing.assert_array_equal(same, (shuffled[:, None] == shuffled[None, :])[inverse][:, inverse])


def test_a_jittered_split_pole_is_one_position():
    # The corners of 8 pole slivers (fully split, every copy within 2e-6 of the pole): one group at tolerance 1e-5,
    # and the ring vertices stay apart from the pole.
    rng = np.random.default_rng(4)
    ring = np.column_stack([np.cos(np.arange(9) * np.pi / 4), np.full(9, 0.9), np.sin(np.arange(9) * np.pi / 4)])
    pole = np.array([0.0, 1.0, 0.0])
    corners = []
    for s in range(8):
        corners += [pole, ring[s], ring[s + 1], pole, ring[s + 1], pole]  # a proper triangle and a sliver
    points = (np.array(corners) + rng.uniform(-1e-6, 1e-6, (48, 3))).astype(np.float32)
    triangles = np.arange(48).reshape(-1, 3)
    group = weld_positions(points, 1e-5, triangles)[0]
    at_pole = np.linalg.norm(points - pole, axis=1) < 1e-5
    assert len(set(group[at_pole])) == 1 and group[~at_pole].min() != group[at_pole][0]
    assert len(set(group)) == 9  # the pole and the 8 ring positions
    np.testing.assert_array_equal(group, brute_constrained(points, 1e-5, triangles))


def test_without_conflicts_triangles_change_nothing():
    rng = np.random.default_rng(5)
    points = rng.uniform(0.0, 1.0, size=(200, 3))
    points = np.concatenate([points, points + 1e-6])
    triangles = np.arange(399).reshape(-1, 3)[::2]
    constrained = weld_positions(points, 1e-4, triangles)[0]
    np.testing.assert_array_equal(constrained, weld_positions(points, 1e-4)[0])


def test_exact_weld_welds_the_corners_of_a_sliver_triangle():
    # Triangle 0 is a zero-area sliver: two corners on one position, which vertex 3 of triangle 1 shares too.
    # Tolerance 0 is the plain exact weld: triangles never split a position (issue 10: splitting it cut the
    # adjacency of every edge through it).
    points = np.array([[0, 0, 0], [0, 0, 0], [1, 0, 0], [0, 0, 0], [0, 1, 0], [1, 1, 0]], dtype=np.float32)
    triangles = np.array([[0, 1, 2], [3, 4, 5]])
    np.testing.assert_array_equal(weld_positions(points)[0], [0, 0, 1, 0, 2, 3])
    np.testing.assert_array_equal(weld_positions(points, triangles=triangles)[0], [0, 0, 1, 0, 2, 3])


@given(st.integers(0, 2**32 - 1))
@settings(max_examples=40, deadline=None)
def test_exact_weld_ignores_triangles_property(seed):
    rng = np.random.default_rng(seed)
    points = rng.integers(0, 4, size=(30, 3)).astype(np.float32)  # many repeated positions
    triangles = rng.integers(0, 30, size=(20, 3))
    group, g = weld_positions(points, 0.0, triangles)
    np.testing.assert_array_equal(group, exact_oracle(points))
    assert g == len(set(map(bytes, points)))


def test_tolerance_weld_collapses_a_triangle_smaller_than_the_tolerance():
    # Two corners within the tolerance: the triangle collapses, and its position joins the neighbour's copy.
    points = np.array([[0, 0, 0], [1e-4, 0, 0], [0, 1e-4, 0], [1e-4, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=np.float32)
    triangles = np.array([[0, 1, 2], [3, 4, 5]])
    group = weld_positions(points, 1e-3, triangles)[0]
    assert len(set(group[[0, 1, 2, 3]])) == 1 and len(set(group[[3, 4, 5]])) == 3


def test_tolerance_weld_refuses_a_chain_through_a_triangle():
    # Triangle 0's corners 0 and 1 are 1.5e-3 apart (more than the tolerance), vertex 3 lies between them: it joins
    # the nearer one (1) and never both, so triangle 0 keeps three positions.
    points = np.array([[0, 0, 0], [1.5e-3, 0, 0], [0, 1, 0], [0.9e-3, 0, 0], [0, -1, 0], [0, 0, 1]], dtype=np.float32)
    triangles = np.array([[0, 1, 2], [3, 4, 5]])
    group = weld_positions(points, 1e-3, triangles)[0]
    assert group[3] == group[1] and group[0] != group[1]
    np.testing.assert_array_equal(group, brute_constrained(points, 1e-3, triangles))


def test_tolerance_weld_never_splits_a_bit_identical_position():
    # A sliver (0, 1, 2) with corners 0 and 1 on one position: the tolerance weld keeps them one group too.
    points = np.array([[0, 0, 0], [0, 0, 0], [1, 0, 0], [0.5, 0.5, 0]], dtype=np.float32)
    triangles = np.array([[0, 1, 2], [1, 3, 2]])
    group = weld_positions(points, 1e-3, triangles)[0]
    assert group[0] == group[1] and len(set(group[[1, 3, 2]])) == 3


def test_repeated_index_triangles_are_ignored_by_the_constraint():
    points = np.array([[0, 0, 0], [1e-5, 0, 0], [1, 0, 0]], dtype=np.float32)
    np.testing.assert_array_equal(weld_positions(points, 1e-3, triangles=np.array([[0, 0, 2]]))[0], [0, 0, 1])


def test_empty_input():
    group, g = weld_positions(np.zeros((0, 3), np.float32), triangles=np.zeros((0, 3), np.uint32))
    assert group.shape == (0,) and g == 0


@pytest.mark.parametrize(
    "points, kwargs",
    [
        (np.array([[0.0, np.nan, 0.0]]), {}),
        (np.array([[0.0, np.inf, 0.0]]), {}),
        (np.zeros((4, 2)), {}),
        (np.zeros((4, 3)), {"tolerance": -1.0}),
        (np.zeros((4, 3)), {"tolerance": float("nan")}),
        (np.zeros((4, 3)), {"triangles": np.array([[0, 1, 4]])}),
        (np.zeros((4, 3)), {"triangles": np.array([[0.0, 1.0, 2.0]])}),
    ],
)
def test_bad_input_is_refused(points, kwargs):
    with pytest.raises(ToonprepError):
        weld_positions(points, **kwargs)
