"""Layers 1, 3 and 4: strapdown against an exact coning motion, TRIAD exactness, the prefix product
against a sequential product and scipy."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from throwlab.motion.attitude import cumulative_product, strapdown, triad
from throwlab.motion.kinematic_chain import chain_state


def _exact_motion(t):
    """A fast, non-commuting three-axis motion with analytic body rates (zyx chain)."""
    a = np.stack([3.0 * np.sin(7 * t), 1.2 * np.sin(11 * t + 0.3), 2.0 * np.sin(5 * t + 1.0)], axis=1)
    ad = np.stack([21.0 * np.cos(7 * t), 13.2 * np.cos(11 * t + 0.3), 10.0 * np.cos(5 * t + 1.0)], axis=1)
    s = chain_state("zyx", a, ad, np.zeros_like(a))
    w_body = np.einsum("nji,nj->ni", s.R, s.omega_rps)
    return s.R, w_body


@pytest.mark.parametrize("fs, tol_deg", [(1000.0, 0.01), (250.0, 0.5)])
def test_strapdown_follows_an_exact_motion(fs, tol_deg):
    t = np.arange(0, 2.0, 1 / fs)
    R_true, w_body = _exact_motion(t)
    assert np.abs(w_body).max() > 20  # rad/s: a throw's rates
    R = strapdown(t, w_body, R_true[0])
    err = (Rotation.from_matrix(R).inv() * Rotation.from_matrix(R_true)).magnitude()
    assert np.degrees(err.max()) < tol_deg


def test_strapdown_handles_uneven_sampling():
    t = np.sort(np.concatenate([np.arange(0, 1, 1e-3), [0.3005, 0.7002]]))
    t = np.delete(t, [100, 101, 102, 500])  # dropped samples
    R_true, w_body = _exact_motion(t)
    R = strapdown(t, w_body, R_true[0])
    err = (Rotation.from_matrix(R).inv() * Rotation.from_matrix(R_true)).magnitude()
    assert np.degrees(err.max()) < 0.05


@settings(max_examples=30, deadline=None)
@given(st.integers(min_value=1, max_value=70), st.integers(min_value=0, max_value=10_000))
def test_prefix_product_equals_sequential_product(m, seed):
    inc = Rotation.random(m, random_state=seed)
    P = cumulative_product(inc)
    acc = Rotation.identity()
    for k in range(m):
        acc = acc * inc[k]
        assert (P[k].inv() * acc).magnitude() < 1e-9


@settings(max_examples=50, deadline=None)
@given(st.integers(min_value=0, max_value=100_000))
def test_triad_recovers_a_rotation_exactly(seed):
    R = Rotation.random(random_state=seed).as_matrix()
    up_g, m_g = np.array([0, 0, 1.0]), np.array([0.2, 0.5, -0.8])
    est = triad(R.T @ (9.81 * up_g), R.T @ (47 * m_g), up_g, m_g)
    np.testing.assert_allclose(est, R, atol=1e-12)
    np.testing.assert_allclose(est @ est.T, np.eye(3), atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(st.integers(min_value=0, max_value=10_000))
def test_quaternion_product_equals_scipy_composition(seed):
    from throwlab.motion.attitude import quat_multiply_xyzw

    a, b = Rotation.random(7, random_state=seed), Rotation.random(7, random_state=seed + 1)
    ours = Rotation.from_quat(quat_multiply_xyzw(a.as_quat(), b.as_quat()))
    assert ((a * b).inv() * ours).magnitude().max() < 1e-12


def test_strapdown_of_two_imus_in_one_call_is_each_on_its_own():
    """The pipeline integrates both IMUs in one call (one spline, one scan): each equals its own call."""
    rng = np.random.default_rng(8)
    t = np.cumsum(rng.uniform(0.8e-3, 1.2e-3, 700))
    w = rng.standard_normal((700, 2, 3)) * [[3.0], [20.0]]
    R0 = Rotation.random(2, random_state=3).as_matrix()
    both = strapdown(t, w, R0)
    assert both.shape == (700, 2, 3, 3)
    for k in range(2):
        np.testing.assert_allclose(both[:, k], strapdown(t, w[:, k], R0[k]), rtol=0, atol=1e-13)
