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
    def basis(p: np.ndarray, s: np.ndarray) -> np.ndarray:
        t1 = _unit(p)
        t2 = _unit(cross(t1, s))  # np.cross costs ~15 µs on (3,) vectors; this is the same arithmetic
        return np.stack([t1, t2, cross(t1, t2)], axis=1)

    return basis(primary_g, secondary_g) @ basis(primary_imu, secondary_imu).T


def strapdown_increments(t_s: np.ndarray, gyr_rps: np.ndarray) -> Rotation:
    """Rotation increments ``R_k←k+1`` (N−1) between consecutive samples from body rates.

    t_s: (N,) s, strictly increasing (non-uniform allowed); gyr_rps: (N, 3) bias-corrected rates, IMU frame,
    or (N, k, 3) for k IMUs on the same clock (one spline for all of them); the increments are then (N−1, k).
    """
    h = np.diff(t_s).reshape((-1,) + (1,) * (gyr_rps.ndim - 1))
    spline = CubicSpline(t_s, gyr_rps, axis=0, bc_type="not-a-knot")
    t0 = t_s[:-1].reshape(h.shape)
    w1, w2 = spline((t0 + h * (0.5 - _GAUSS)).ravel()), spline((t0 + h * (0.5 + _GAUSS)).ravel())
    theta = 0.5 * h * (w1 + w2) + (np.sqrt(3.0) / 12.0) * h**2 * cross(w1, w2)
    return Rotation.from_rotvec(theta)


def quat_multiply_xyzw(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a ⊗ b`` of (…, 4) scalar-last quaternions (scipy's order), i.e. the rotation
    ``A · B``. Equal to ``(Rotation.from_quat(a) * Rotation.from_quat(b)).as_quat()`` up to sign (tested);
    written out because the prefix scan calls it log₂N times on whole arrays, ~30× faster than scipy's."""
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def _prefix_product(q_xyzw: np.ndarray) -> np.ndarray:
    """(M, …, 4) prefix products ``q_1 ⊗ … ⊗ q_k`` along the first axis, Hillis–Steele: log₂M vectorised
    passes (not normalised). Stored component by component (each of x, y, z, w contiguous), so the product's
    arithmetic runs on contiguous arrays (a third faster than on interleaved quaternions)."""
    q = np.moveaxis(np.moveaxis(np.asarray(q_xyzw, dtype=float), -1, 0).copy(), 0, -1)
    d = 1
    while d < q.shape[0]:
        q[d:] = quat_multiply_xyzw(q[:-d], q[d:])  # the right-hand side is complete before it is stored
        d *= 2
    return q


def cumulative_product(increments: Rotation) -> Rotation:
    """Prefix product ``P_k = Δ_1 Δ_2 … Δ_k`` (k = 1…M) by a Hillis–Steele scan: log₂M vectorised passes.
    Renormalised once at the end (eq. 26); rounding grows only with log₂M."""
    return Rotation.from_quat(_prefix_product(increments.as_quat()))  # normalises (eq. 26)


def strapdown(t_s: np.ndarray, gyr_rps: np.ndarray, R0_g_imu: np.ndarray) -> np.ndarray:
    """Attitude R_g_imu (N, 3, 3) at every sample, from R0_g_imu (3, 3) at ``t_s[0]`` and bias-corrected
    body rates ``gyr_rps`` (N, 3) in rad/s.

    Several IMUs on one clock in one call: ``gyr_rps`` (N, k, 3) and ``R0_g_imu`` (k, 3, 3) give
    (N, k, 3, 3), each IMU exactly as on its own."""
    if t_s.shape[0] < 2:
        return R0_g_imu[None].copy()
    q0 = Rotation.from_matrix(R0_g_imu).as_quat()
    q = _prefix_product(np.concatenate([q0[None], strapdown_increments(t_s, gyr_rps).as_quat()]))
    return np.concatenate([R0_g_imu[None], Rotation.from_quat(q[1:]).as_matrix()])  # normalises (eq. 26)
