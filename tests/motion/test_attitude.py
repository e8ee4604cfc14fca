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


# --- the strapdown's fast paths against the straightforward scipy versions (layer 4) -------------------------
@pytest.mark.parametrize("n", [2, 3, 4, 5, 60, 841])
def test_gauss_point_rates_equal_scipy_cubic_spline(n):
    """The written-out not-a-knot spline equals CubicSpline at the two Gauss points of every interval
    (uneven sampling, session-sized times; the only difference is the rounding of the local time)."""
    from scipy.interpolate import CubicSpline

    from throwlab.motion.attitude import _GAUSS, _gauss_rates

    rng = np.random.default_rng(n)
    t = 50.0 + np.cumsum(rng.uniform(3e-3, 5e-3, n))
    w = rng.standard_normal((n, 2, 3)) * 20.0
    h, w1, w2 = _gauss_rates(t, w)
    spline, dt = CubicSpline(t, w, axis=0, bc_type="not-a-knot"), np.diff(t)
    assert h.shape == (n - 1, 1, 1) and w1.shape == w2.shape == (n - 1, 2, 3)
    np.testing.assert_allclose(h[:, 0, 0], dt, rtol=0, atol=0)
    for got, c in ((w1, 0.5 - _GAUSS), (w2, 0.5 + _GAUSS)):
        np.testing.assert_allclose(got, spline(t[:-1] + dt * c), rtol=0, atol=1e-10 * np.abs(w).max())


def test_rotation_vector_quaternions_equal_scipy():
    """Including zero and the small angles where scipy switches to its series."""
    from throwlab.motion.attitude import _rotvec_quats

    rng = np.random.default_rng(2)
    theta = rng.standard_normal((400, 2, 3)) * np.logspace(-9, 0.6, 400)[:, None, None]
    theta[0] = 0.0
    q = _rotvec_quats(theta)
    assert q.shape == (4, 400, 2)
    np.testing.assert_allclose(np.moveaxis(q, 0, -1), Rotation.from_rotvec(theta).as_quat(), rtol=0, atol=1e-15)


@settings(max_examples=30, deadline=None)
@given(st.integers(min_value=0, max_value=10_000))
def test_bilinear_quaternion_product_and_matrix_equal_the_plain_ones(seed):
    """The one-matmul Hamilton product equals quat_multiply_xyzw; the matrices of unnormalised quaternions
    equal scipy's (which normalises) and are orthonormal."""
    from throwlab.motion.attitude import _HAMILTON, _bilinear_apply, _quat_matrices, quat_multiply_xyzw

    rng = np.random.default_rng(seed)
    a, b = rng.standard_normal((4, 9)), rng.standard_normal((4, 9)) * 3.0
    np.testing.assert_allclose(_bilinear_apply(_HAMILTON, a, b).T, quat_multiply_xyzw(a.T, b.T), rtol=0,
                               atol=1e-14)
    R = _quat_matrices(a.reshape(4, 3, 3))
    assert R.shape == (3, 3, 3, 3)
    np.testing.assert_allclose(R, Rotation.from_quat(np.moveaxis(a, 0, -1)).as_matrix().reshape(3, 3, 3, 3),
                               rtol=0, atol=1e-14)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-14)


def test_strapdown_equals_scipy_spline_and_rotations():
    """The whole strapdown against the same algorithm spelled with scipy's CubicSpline and Rotation."""
    from scipy.interpolate import CubicSpline

    from throwlab.motion.attitude import _GAUSS

    rng = np.random.default_rng(4)
    t = 12.0 + np.cumsum(rng.uniform(3.5e-3, 4.5e-3, 840))
    w = rng.standard_normal((840, 2, 3)) * [[4.0], [25.0]]
    R0 = Rotation.random(2, random_state=5)
    dt = np.diff(t)[:, None, None]
    spline = CubicSpline(t, w, axis=0, bc_type="not-a-knot")
    w1, w2 = spline(t[:-1] + dt[:, 0, 0] * (0.5 - _GAUSS)), spline(t[:-1] + dt[:, 0, 0] * (0.5 + _GAUSS))
    inc = Rotation.from_rotvec((0.5 * dt * (w1 + w2) + np.sqrt(3) / 12 * dt**2 * np.cross(w1, w2)).reshape(-1, 3))
    inc = inc.as_quat().reshape(839, 2, 4)
    expected = np.empty((840, 2, 3, 3))
    for k in range(2):
        acc = R0[k]
        expected[0, k] = acc.as_matrix()
        for i in range(839):
            acc = acc * Rotation.from_quat(inc[i, k])
            expected[i + 1, k] = acc.as_matrix()
    np.testing.assert_allclose(strapdown(t, w, R0.as_matrix()), expected, rtol=0, atol=1e-11)
