"""IMU attitude: the initial rotation at a still posture (seed §3.4.1) and strapdown integration of the
gyroscope through the motion (seed §3.4.2, eqs 24–26).

Deviations from the seed, on purpose:
- Initial attitude by TRIAD from two vector pairs (gravity + a heading reference) instead of Euler angles
  through eqs 17–20 (eq. 19 is garbled, eq. 20 has sign errors; ERRATA). The heading reference is either the
  magnetic field read in the alignment posture (where the IMU's global attitude is known, ERRATA §3.4.1) or a
  gyro-propagated forward direction when there is no magnetometer.
- Strapdown by a 4th-order Magnus (two Gauss points on a cubic spline through the gyro samples), not the
  first-order update of eq. 24: at 250 Hz a pitch's 0.5 rad per sample makes the first-order update drift.
  The per-interval increments are composed with a parallel prefix product (log₂N vectorised passes),
  so there is no per-sample Python loop. Quaternions stay unit by construction (eq. 26's normalisation).
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.linalg import solve_banded
from scipy.spatial.transform import Rotation

from ._rows import cross

_GAUSS = np.sqrt(3.0) / 6.0


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def triad(primary_imu: np.ndarray, secondary_imu: np.ndarray, primary_g: np.ndarray,
          secondary_g: np.ndarray) -> np.ndarray:
    """R_g_imu (3, 3) that maps ``primary_imu`` exactly onto the direction ``primary_g`` and puts
    ``secondary_imu`` in the plane of (``primary_g``, ``secondary_g``) on its side.

    Inputs are (3,) vectors in the IMU and global frames (any length; only directions matter).
    """
    p = np.stack([primary_g, primary_imu])              # both bases in one pass: (2, 3), global first
    t1 = _unit(p)
    t2 = _unit(cross(t1, np.stack([secondary_g, secondary_imu])))  # np.cross costs ~15 µs on (3,) vectors
    basis = np.stack([t1, t2, cross(t1, t2)], axis=-1)  # (2, 3, 3): columns t1, t2, t3
    return basis[0] @ basis[1].T


def _spline_slopes(dt: np.ndarray, slope: np.ndarray) -> np.ndarray:
    """(N, m) first derivatives at the knots of the not-a-knot cubic spline through N ≥ 4 samples.

    dt: (N−1,) knot intervals (s); slope: (N−1, m) divided differences of the samples. The tridiagonal system
    and its end rows are scipy's ``CubicSpline(bc_type="not-a-knot")``, solved by the same LAPACK banded
    solver; written out because CubicSpline's validation and PPoly set-up cost more than the solve for a
    throw's few hundred samples (tested against CubicSpline)."""
    n = dt.shape[0] + 1
    dtc = dt[:, None]
    A = np.zeros((3, n))                     # banded: upper diagonal, diagonal, lower diagonal
    A[1, 1:-1] = 2.0 * (dt[:-1] + dt[1:])
    A[0, 2:] = dt[:-1]
    A[2, :-2] = dt[1:]
    b = np.empty((n, slope.shape[1]))
    b[1:-1] = 3.0 * (dtc[1:] * slope[:-1] + dtc[:-1] * slope[1:])
    d0, d1 = dt[0] + dt[1], dt[-1] + dt[-2]  # x[2] − x[0] and x[−1] − x[−3]
    A[1, 0], A[0, 1] = dt[1], d0
    b[0] = ((dt[0] + 2.0 * d0) * dt[1] * slope[0] + dt[0] ** 2 * slope[1]) / d0
    A[1, -1], A[2, -2] = dt[-2], d1
    b[-1] = (dt[-1] ** 2 * slope[-2] + (2.0 * d1 + dt[-1]) * dt[-2] * slope[-1]) / d1
    return solve_banded((1, 1), A, b, overwrite_ab=True, overwrite_b=True, check_finite=False)


def _gauss_rates(t_s: np.ndarray, gyr_rps: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cubic (not-a-knot) spline through the gyro samples, evaluated at the two Gauss–Legendre points
    of every interval: ``(h, w1, w2)``, h (N−1, 1, …) s, w1 and w2 shaped like ``gyr_rps[1:]`` (rad/s).

    Each interval's cubic is evaluated in its own local time τ = h·(½ ∓ √3/6) (Hermite form, the
    coefficients of scipy's CubicHermiteSpline), so no interval search is needed."""
    h = np.diff(t_s)
    shape = (-1,) + (1,) * (gyr_rps.ndim - 1)
    y = gyr_rps.reshape(gyr_rps.shape[0], -1)                                # (N, m)
    if t_s.shape[0] < 4:  # scipy's special cases (a line, a parabola) for two or three samples
        spline = CubicSpline(t_s, y, axis=0, bc_type="not-a-knot")
        t0 = t_s[:-1]
        w1, w2 = spline(t0 + h * (0.5 - _GAUSS)), spline(t0 + h * (0.5 + _GAUSS))
    else:
        hc = h[:, None]
        slope = np.diff(y, axis=0) / hc
        s = _spline_slopes(h, slope)
        curv = (s[:-1] + s[1:] - 2.0 * slope) / hc
        k1, k2, k3 = s[:-1], (slope - s[:-1]) / hc - curv, curv / hc   # y(τ) = y₀ + k1 τ + k2 τ² + k3 τ³
        tau1, tau2 = hc * (0.5 - _GAUSS), hc * (0.5 + _GAUSS)
        w1 = y[:-1] + tau1 * (k1 + tau1 * (k2 + tau1 * k3))
        w2 = y[:-1] + tau2 * (k1 + tau2 * (k2 + tau2 * k3))
    out = (t_s.shape[0] - 1,) + gyr_rps.shape[1:]
    return h.reshape(shape), w1.reshape(out), w2.reshape(out)


def _rotvec_quats(theta: np.ndarray) -> np.ndarray:
    """(4, …) unit quaternions, scalar last (x, y, z, w) along the FIRST axis, of (…, 3) rotation vectors
    (rad): ``Rotation.from_rotvec(theta).as_quat()`` moved to components-first, with scipy's series for
    angles ≤ 1e-3 rad (tested)."""
    angle = np.sqrt(theta[..., 0] ** 2 + theta[..., 1] ** 2 + theta[..., 2] ** 2)
    small = angle <= 1e-3
    a2 = angle * angle
    scale = np.where(small, 0.5 - a2 / 48.0 + a2 * a2 / 3840.0,
                     np.sin(0.5 * angle) / np.where(small, 1.0, angle))
    return np.stack([theta[..., 0] * scale, theta[..., 1] * scale, theta[..., 2] * scale, np.cos(0.5 * angle)])


def strapdown_increments(t_s: np.ndarray, gyr_rps: np.ndarray) -> Rotation:
    """Rotation increments ``R_k←k+1`` (N−1) between consecutive samples from body rates.

    t_s: (N,) s, strictly increasing (non-uniform allowed); gyr_rps: (N, 3) bias-corrected rates, IMU frame,
    or (N, k, 3) for k IMUs on the same clock (one spline for all of them); the increments are then (N−1, k).
    """
    return Rotation.from_quat(np.moveaxis(_increment_quats(t_s, gyr_rps), 0, -1))


def _increment_quats(t_s: np.ndarray, gyr_rps: np.ndarray) -> np.ndarray:
    """(4, N−1, …) the increments of :func:`strapdown_increments` as unit quaternions, components first:
    4th-order Magnus ``θ = h/2 (ω1 + ω2) + √3/12 h² ω1 × ω2`` at the Gauss points of the spline."""
    h, w1, w2 = _gauss_rates(t_s, gyr_rps)
    theta = 0.5 * h * (w1 + w2) + (np.sqrt(3.0) / 12.0) * h**2 * cross(w1, w2)
    return _rotvec_quats(theta)


def quat_multiply_xyzw(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a ⊗ b`` of (…, 4) scalar-last quaternions (scipy's order), i.e. the rotation
    ``A · B``. Equal to ``(Rotation.from_quat(a) * Rotation.from_quat(b)).as_quat()`` up to sign (tested)."""
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def _bilinear(pairs: list[tuple[int, int, int, float]], n_out: int) -> np.ndarray:
    """(n_out, 16) matrix C with ``out_k = Σ_ij C[k, 4i + j] a_i b_j`` from (k, i, j, sign) entries."""
    C = np.zeros((n_out, 16))
    for k, i, j, s in pairs:
        C[k, 4 * i + j] += s
    return C


_X, _Y, _Z, _W = range(4)
#: The Hamilton product (x, y, z, w) as a bilinear form of the 16 products a_i b_j (quat_multiply_xyzw).
_HAMILTON = _bilinear([
    (_X, _W, _X, 1), (_X, _X, _W, 1), (_X, _Y, _Z, 1), (_X, _Z, _Y, -1),
    (_Y, _W, _Y, 1), (_Y, _X, _Z, -1), (_Y, _Y, _W, 1), (_Y, _Z, _X, 1),
    (_Z, _W, _Z, 1), (_Z, _X, _Y, 1), (_Z, _Y, _X, -1), (_Z, _Z, _W, 1),
    (_W, _W, _W, 1), (_W, _X, _X, -1), (_W, _Y, _Y, -1), (_W, _Z, _Z, -1)], 4)
#: Row-major R (9 entries) of a quaternion times its squared norm, and the squared norm (10th row):
#: R = [[w²+x²−y²−z², 2(xy−zw), 2(xz+yw)], [2(xy+zw), w²−x²+y²−z², 2(yz−xw)], [2(xz−yw), 2(yz+xw), w²−x²−y²+z²]].
_MATRIX = _bilinear([
    (0, _W, _W, 1), (0, _X, _X, 1), (0, _Y, _Y, -1), (0, _Z, _Z, -1),
    (1, _X, _Y, 2), (1, _Z, _W, -2), (2, _X, _Z, 2), (2, _Y, _W, 2),
    (3, _X, _Y, 2), (3, _Z, _W, 2),
    (4, _W, _W, 1), (4, _X, _X, -1), (4, _Y, _Y, 1), (4, _Z, _Z, -1),
    (5, _Y, _Z, 2), (5, _X, _W, -2), (6, _X, _Z, 2), (6, _Y, _W, -2), (7, _Y, _Z, 2), (7, _X, _W, 2),
    (8, _W, _W, 1), (8, _X, _X, -1), (8, _Y, _Y, -1), (8, _Z, _Z, 1),
    (9, _W, _W, 1), (9, _X, _X, 1), (9, _Y, _Y, 1), (9, _Z, _Z, 1)], 10)


def _bilinear_apply(C: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(rows of C, n) ``C · (a_i b_j)`` for components-first (4, n) quaternions: one outer product and one
    matrix product instead of a few dozen elementwise operations (each numpy call costs about as much as
    its arithmetic on a throw's few thousand quaternions)."""
    return C @ (a[:, None] * b[None, :]).reshape(16, -1)


def _prefix_product_c(q: np.ndarray) -> np.ndarray:
    """(4, M, …) prefix products ``q_1 ⊗ … ⊗ q_k`` along axis 1 of components-first quaternions, in place;
    Hillis–Steele: log₂M vectorised passes (not normalised)."""
    d, m = 1, q.shape[1]
    while d < m:
        q[:, d:] = _bilinear_apply(_HAMILTON, q[:, :-d], q[:, d:]).reshape(q[:, d:].shape)
        d *= 2  # the right-hand side is complete before it is stored
    return q


def _prefix_product(q_xyzw: np.ndarray) -> np.ndarray:
    """(M, …, 4) prefix products ``q_1 ⊗ … ⊗ q_k`` along the first axis (not normalised)."""
    q = np.moveaxis(np.asarray(q_xyzw, dtype=float), -1, 0).copy()
    return np.moveaxis(_prefix_product_c(q), 0, -1)


def _quat_matrices(q: np.ndarray) -> np.ndarray:
    """(…, 3, 3) rotation matrices of components-first (4, …) quaternions of any non-zero length (each is
    normalised: the homogeneous form divided by the squared norm, eq. 26); equal to
    ``Rotation.from_quat(q).as_matrix()`` to rounding (tested)."""
    out = _bilinear_apply(_MATRIX, q, q)
    return (out[:9] / out[9]).T.reshape(q.shape[1:] + (3, 3))


def cumulative_product(increments: Rotation) -> Rotation:
    """Prefix product ``P_k = Δ_1 Δ_2 … Δ_k`` (k = 1…M) by a Hillis–Steele scan: log₂M vectorised passes.
    Renormalised once at the end (eq. 26); rounding grows only with log₂M."""
    return Rotation.from_quat(_prefix_product(increments.as_quat()))  # normalises (eq. 26)


def strapdown_final(t_s: np.ndarray, gyr_rps: np.ndarray, R0_g_imu: np.ndarray) -> np.ndarray:
    """The attitude at ``t_s[-1]`` only: ``strapdown(...)[-1]`` (same increments, same order of products) by a
    pairwise tree reduction — log₂N passes of N/2, N/4, … products instead of a prefix scan over all N and
    a matrix per sample. Shapes as :func:`strapdown`; returns (3, 3) or (k, 3, 3)."""
    if t_s.shape[0] < 2:
        return R0_g_imu.copy()
    return final_from_increments(_increment_quats(t_s, gyr_rps), R0_g_imu)


def final_from_increments(q_inc: np.ndarray, R0_g_imu: np.ndarray) -> np.ndarray:
    """:func:`strapdown_final` from its increments ``q_inc`` (4, N−1, …) (components-first quaternions, as
    ``_increment_quats`` makes them: computed once, shared by several consumers). Returns (3, 3) or (k, 3, 3)."""
    q0 = np.moveaxis(Rotation.from_matrix(R0_g_imu).as_quat(), -1, 0)          # (4, …)
    q = np.concatenate([q0[:, None], q_inc], axis=1)
    while q.shape[1] > 1:
        if q.shape[1] % 2:   # the odd last one waits a pass, multiplied by the identity
            q = np.concatenate([q, np.zeros_like(q[:, :1]) + np.reshape([0.0, 0.0, 0.0, 1.0],
                                                                      (4, 1) + (1,) * (q.ndim - 2))], axis=1)
        a, b = q[:, 0::2], q[:, 1::2]
        q = _bilinear_apply(_HAMILTON, a, b).reshape(a.shape)
        q = q / np.sqrt((q * q).sum(axis=0, keepdims=True))    # keep unit length across the passes
    return _quat_matrices(q[:, 0])


def strapdown(t_s: np.ndarray, gyr_rps: np.ndarray, R0_g_imu: np.ndarray) -> np.ndarray:
    """Attitude R_g_imu (N, 3, 3) at every sample, from R0_g_imu (3, 3) at ``t_s[0]`` and bias-corrected
    body rates ``gyr_rps`` (N, 3) in rad/s.

    Several IMUs on one clock in one call: ``gyr_rps`` (N, k, 3) and ``R0_g_imu`` (k, 3, 3) give
    (N, k, 3, 3), each IMU exactly as on its own."""
    if t_s.shape[0] < 2:
        return R0_g_imu[None].copy()
    q0 = np.moveaxis(Rotation.from_matrix(R0_g_imu).as_quat(), -1, 0)          # (4, …)
    q = _prefix_product_c(np.concatenate([q0[:, None], _increment_quats(t_s, gyr_rps)], axis=1))
    return np.concatenate([R0_g_imu[None], _quat_matrices(q[:, 1:])])          # normalised (eq. 26)
