"""Arm trajectory (seed §4.1.1, eqs 27–38, with the ERRATA's corrections).

1. Gravity removed in the global frame (eqs 27–28): ``a_g = R_g_imu f_imu − [0, 0, g]``, with g the specific
   force magnitude measured in the still window before the throw (absorbs the local gravity and the
   accelerometer's scale error).
2. Double integration (eqs 29–30) by cumulative Simpson's rule, with zero velocity in the still windows at
   both ends: the velocity's drift is removed linearly so that it is zero at the window's end.
3. Both IMUs start on one rigid chain (ERRATA §4.1.1): the shoulder at the origin, the upper-arm IMU at
   ``R_g_um r_ium``, the elbow at ``R_g_um [0,0,−L_um]``, the forearm IMU at ``elbow + R_g_fm r_ifm``.
4. Joint centres from each IMU (eqs 34–36), the elbow constraint of eq. 38 (weight w on the upper arm's
   estimate), and the shoulder and wrist placed rigidly from the corrected elbow (the wrist is a joint
   centre, not the forearm IMU: ERRATA eq. 37).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import cumulative_simpson

from ._rows import row_norm

G_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class ArmPath:
    """Joint centres and IMU positions (N, 3) in metres, global axes, origin = shoulder at t_s[0].

    elbow_mismatch_m: (N,) distance between the two elbow estimates before eq. 38's correction.
    """

    p_shoulder_g: np.ndarray
    p_elbow_g: np.ndarray
    p_wrist_g: np.ndarray
    p_imu_um_g: np.ndarray
    p_imu_fm_g: np.ndarray
    elbow_mismatch_m: np.ndarray


def free_acceleration(R_g_imu: np.ndarray, acc_imu_mps2: np.ndarray, g_mps2: float) -> np.ndarray:
    """(N, 3) IMU acceleration in the global frame, gravity removed (eqs 27–28)."""
    return np.einsum("nij,nj->ni", R_g_imu, acc_imu_mps2) - g_mps2 * G_UP


def _rot(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(N, 3) ``R_k v`` of (N, 3, 3) ``R`` and a (3,) vector: the N·3 rows of R times v in one matrix–vector
    product (a third of einsum's time, a fifth of ``R @ v``'s on a throw)."""
    return (R.reshape(-1, 3) @ v).reshape(R.shape[:-1])


@dataclass(frozen=True)
class _SimpsonWeights:
    """scipy's ``cumulative_simpson(y, x=t_s)`` for unequal intervals, reduced to per-interval weights that
    depend on the time stamps only, so that they are computed once for all the columns and both integrations
    of a window. Interval k (t_k → t_k+1) is integrated over the parabola through samples k, k+1 and
    ``third[k]`` (k+2 on even intervals; k−1 on odd ones and on the last: scipy's h1/h2 choice), as
    ``scale[k] · ((first[k] y_k + second[k] y_k+1) + last[k] y_third[k])``: the same operations in the same
    order as scipy's eq. (8) of Cartwright (bitwise equal results; tested). Arrays (N−1, 1), third (N−1,)."""

    scale: np.ndarray
    first: np.ndarray
    second: np.ndarray
    last: np.ndarray
    third: np.ndarray


def _simpson_weights(t_s: np.ndarray) -> _SimpsonWeights:
    """Weights of :class:`_SimpsonWeights` for strictly increasing (N,) ``t_s``, N ≥ 3."""
    dt = np.diff(t_s)
    m = dt.shape[0]
    k = np.arange(m)
    forward = (k % 2 == 0) & (k < m - 1)          # h1: the parabola reaches forward to k+2
    x21 = dt
    x32 = np.where(forward, dt[np.minimum(k + 1, m - 1)], dt[np.maximum(k - 1, 0)])
    x21_x31 = x21 / (x21 + x32)
    x21x21_x31x32 = x21_x31 * (x21 / x32)
    coeff1 = 3 - x21_x31
    coeff2 = 3 + x21x21_x31x32 + x21_x31
    col = lambda a: a[:, None]  # noqa: E731
    return _SimpsonWeights(scale=col(x21 / 6), first=col(np.where(forward, coeff1, coeff2)),
                           second=col(np.where(forward, coeff2, coeff1)), last=col(-x21x21_x31x32),
                           third=np.where(forward, k + 2, k - 1))


def _cumulative_simpson(w: _SimpsonWeights, y: np.ndarray) -> np.ndarray:
    """(N, m) ``cumulative_simpson(y, x=t_s, axis=0, initial=0.0)`` of (N, m) ``y`` with ``w`` from t_s."""
    sub = w.scale * ((w.first * y[:-1] + w.second * y[1:]) + w.last * y[w.third])
    return np.concatenate([np.zeros((1, y.shape[1])), np.cumsum(sub, axis=0)])


def integrate_zupt(t_s: np.ndarray, a_g: np.ndarray, p0_g: np.ndarray) -> np.ndarray:
    """(N, 3) position from acceleration (N, 3), at rest at both ends of the window, starting at p0_g (3,).
    Columns are independent: (N, 3k) and (3k,) integrate k points at once. Both integrations are scipy's
    cumulative Simpson rule on the true (uneven) time stamps."""
    if t_s.shape[0] < 3:  # scipy falls back to the trapezoidal rule
        integrate = lambda y: cumulative_simpson(y, x=t_s, axis=0, initial=0.0)  # noqa: E731
    else:
        weights = _simpson_weights(t_s)
        integrate = lambda y: _cumulative_simpson(weights, y)  # noqa: E731
    v = integrate(a_g)
    frac = ((t_s - t_s[0]) / (t_s[-1] - t_s[0]))[:, None]
    v = v - frac * v[-1]
    return p0_g + integrate(v)


def arm_path(t_s: np.ndarray, R_g_um: np.ndarray, R_g_fm: np.ndarray, a_imu_um_g: np.ndarray,
             a_imu_fm_g: np.ndarray, r_imu_um: np.ndarray, r_imu_fm: np.ndarray, upper_arm_length_m: float,
             forearm_length_m: float, elbow_weight: float = 0.5) -> ArmPath:
    """Reconstruct the arm's path over one throw window.

    t_s: (N,); R_g_um, R_g_fm: (N, 3, 3) segment attitudes; a_imu_*_g: (N, 3) free accelerations (m/s²);
    r_imu_um, r_imu_fm: (3,) IMU positions in their segment frames from the proximal joint (m).
    elbow_weight: w of eq. 38 (0.5: both IMUs trusted equally).
    """
    l_um = np.array([0.0, 0.0, -upper_arm_length_m])
    l_fm = np.array([0.0, 0.0, -forearm_length_m])
    p0_ium = R_g_um[0] @ r_imu_um
    p0_ifm = R_g_um[0] @ l_um + R_g_fm[0] @ r_imu_fm
    # both IMUs in one integration (one clock; each column on its own)
    p = integrate_zupt(t_s, np.concatenate([a_imu_um_g, a_imu_fm_g], axis=1), np.concatenate([p0_ium, p0_ifm]))
    p_ium, p_ifm = p[:, :3], p[:, 3:]
    l_um_g = _rot(R_g_um, l_um)
    elbow_um = p_ium - _rot(R_g_um, r_imu_um) + l_um_g            # eqs 34–35
    elbow_fm = p_ifm - _rot(R_g_fm, r_imu_fm)                     # eq. 36
    elbow = elbow_weight * elbow_um + (1.0 - elbow_weight) * elbow_fm  # eq. 38
    return ArmPath(
        p_shoulder_g=elbow - l_um_g,
        p_elbow_g=elbow,
        p_wrist_g=elbow + _rot(R_g_fm, l_fm),
        p_imu_um_g=p_ium,
        p_imu_fm_g=p_ifm,
        elbow_mismatch_m=row_norm(elbow_um - elbow_fm),
    )
