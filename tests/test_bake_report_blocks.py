"""bake-outline-normals' report figures (vertices that changed direction, the largest angle) are taken in blocks of
rows to stay in the cache (issue 13); they must be those of one pass over all rows."""

from __future__ import annotations

import numpy as np

from toonprep.steps.bake_outline_normals import _CHANGED_DEGREES, _angle_degrees, _changed_and_largest


def test_blocks_give_the_figures_of_one_pass():
    rng = np.random.default_rng(3)
    n = 200_003
    normals = rng.normal(size=(n, 3)).astype(np.float32)
    normals[::97] = 0.0  # zero rows: 60 degrees
    outline = normals + rng.normal(scale=2e-4, size=(n, 3)).astype(np.float32)
    outline[::89] = rng.normal(size=(len(outline[::89]), 3))  # far apart
    outline /= np.linalg.norm(outline, axis=1, keepdims=True)
    angle = _angle_degrees(normals, outline)
    expected = (int((angle > _CHANGED_DEGREES).sum()), float(angle.max()))
    assert 0 < expected[0] < n
    for block in (1000, 4096, 65536, n, 2 * n):
        assert _changed_and_largest(normals, outline, block) == expected
    assert _changed_and_largest(normals[:0], outline[:0]) == (0, 0.0)
    normals[5] = np.nan
    assert np.isnan(_changed_and_largest(normals, outline, 4096)[1])  # as max() over one pass would say
