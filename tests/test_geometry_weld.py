"""weld_positions against independent oracles: a Python dict on exact rows, brute-force O(n^2) distance graphs."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from toonprep.errors import ToonprepError
from toonprep.geometry.weld import exact_row_groups, weld_positions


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
    """Kruskal over all pairs within tolerance by (distance, i, j), refusing merges that join two triangle corners."""
    p = points.astype(np.float64)
    n = len(p)
    pairs = sorted(
        (float(((p[i] - p[j]) ** 2).sum()), i, j)
        for i, j in itertools.combinations(range(n), 2)
        if np.sqrt(((p[i] - p[j]) ** 2).sum()) <= tolerance
    )
    sets = {i: {i} for i in range(n)}
    owner = list(range(n))
    tri_sets = [set(map(int, t)) for t in triangles]
    for _, i, j in pairs:
        a, b = owner[i], owner[j]
        if a == b:
            continue
        if any(t & sets[a] and t & sets[b] for t in tri_sets):
            continue
        sets[a] |= sets.pop(b)
        for v in sets[a]:
            owner[v] = a
    return first_occurrence(owner)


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
def test_tolerance_weld_never_joins_two_corners_of_a_triangle(seed):
    rng = np.random.default_rng(seed)
    points = rng.uniform(0.0, 1.0, size=(120, 3))
    triangles = np.array([rng.choice(120, 3, replace=False) for _ in range(80)])
    tolerance = 0.2  # large: big components that would swallow whole triangles
    group, g = weld_positions(points, tolerance, triangles)
    gt = group[triangles]
    assert np.all(gt[:, 0] != gt[:, 1]) and np.all(gt[:, 1] != gt[:, 2]) and np.all(gt[:, 0] != gt[:, 2])
    np.testing.assert_array_equal(group, brute_constrained(points, tolerance, triangles))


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


def test_tolerance_weld_keeps_corners_of_a_small_triangle_apart():
    # Above tolerance 0 the one-triangle rule holds: a triangle smaller than the tolerance is not collapsed.
    points = np.array([[0, 0, 0], [1e-4, 0, 0], [0, 1e-4, 0], [1e-4, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=np.float32)
    triangles = np.array([[0, 1, 2], [3, 4, 5]])
    group = weld_positions(points, 1e-3, triangles)[0]
    assert len(set(group[[0, 1, 2]])) == 3
    assert group[1] == group[3]


def test_tolerance_weld_never_splits_a_bit_identical_position():
    # A sliver (0, 1, 2) with corners 0 and 1 on one position: the tolerance weld keeps them one group too.
    points = np.array([[0, 0, 0], [0, 0, 0], [1, 0, 0], [1e-4, 0, 0]], dtype=np.float32)
    triangles = np.array([[0, 1, 2], [1, 3, 2]])
    group = weld_positions(points, 1e-3, triangles)[0]
    assert group[0] == group[1] and group[2] != group[0]
    assert group[3] != group[1]  # 3 is within the tolerance of 1, but they are two corners of triangle 1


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
