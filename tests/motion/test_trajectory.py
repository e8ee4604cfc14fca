"""Layer 4: the trajectory's cumulative Simpson integration, written with per-interval weights computed once
per window, is scipy's ``cumulative_simpson`` number for number."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import cumulative_simpson

from throwlab.motion.trajectory import _cumulative_simpson, _simpson_weights, integrate_zupt


@pytest.mark.parametrize("n", [3, 4, 5, 6, 7, 101, 840, 841])
def test_cumulative_simpson_equals_scipy_bitwise(n):
    rng = np.random.default_rng(n)
    t = 40.0 + np.cumsum(rng.uniform(3e-3, 5e-3, n))   # uneven, session-sized times
    t[n // 2:] += 0.02                                   # and a gap of dropped samples
    y = rng.standard_normal((n, 6)) * 30.0
    np.testing.assert_array_equal(_cumulative_simpson(_simpson_weights(t), y),
                                  cumulative_simpson(y, x=t, axis=0, initial=0.0))


@pytest.mark.parametrize("n", [2, 3, 50])
def test_integrate_zupt_equals_the_scipy_spelling(n):
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.8e-3, 1.2e-3, n))
    a, p0 = rng.standard_normal((n, 6)), rng.standard_normal(6)
    v = cumulative_simpson(a, x=t, axis=0, initial=0.0)
    v = v - ((t - t[0]) / (t[-1] - t[0]))[:, None] * v[-1]
    np.testing.assert_array_equal(integrate_zupt(t, a, p0), p0 + cumulative_simpson(v, x=t, axis=0, initial=0.0))
