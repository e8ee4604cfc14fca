"""motion/_rows.py: the row-wise sums, lengths and cross products the pipeline uses in place of numpy's slower
axis reductions are the same numbers."""

from __future__ import annotations

import numpy as np

from throwlab.motion._rows import cross, row_norm, row_sum


def test_row_helpers_equal_numpy():
    rng = np.random.default_rng(5)
    a, b = rng.standard_normal((257, 3)) * 1e3, rng.standard_normal((257, 3))
    np.testing.assert_array_equal(row_sum(a), a[:, 0] + a[:, 1] + a[:, 2])
    np.testing.assert_allclose(row_sum(a), a.sum(axis=1), rtol=1e-13, atol=1e-10)
    np.testing.assert_allclose(row_norm(a), np.linalg.norm(a, axis=1), rtol=1e-14)
    np.testing.assert_allclose(cross(a, b), np.cross(a, b), rtol=1e-13, atol=1e-10)
    np.testing.assert_allclose(cross(a, b[0]), np.cross(a, b[0]), rtol=1e-13, atol=1e-10)
    np.testing.assert_allclose(cross(a[0], b), np.cross(a[0], b), rtol=1e-13, atol=1e-10)
    stacked = rng.standard_normal((10, 2, 3))
    np.testing.assert_allclose(cross(stacked, stacked[::-1]), np.cross(stacked, stacked[::-1]), rtol=1e-13, atol=1e-13)
