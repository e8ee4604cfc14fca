"""Exact rigid-body kinematics of a chain of elementary rotations (used by the simulator).

A segment's attitude is ``R = R_1(a_1) R_2(a_2) … R_n(a_n)`` with ``R_i`` an elementary rotation about a
fixed unit axis ``u_i`` of the preceding frame. With angle rates and accelerations known analytically,
the angular velocity and acceleration of the last frame, in the base frame, are exact:

    ω = Σ_i  w_i ȧ_i,                    w_i = R_1…R_{i-1} u_i
    α = Σ_i (w_i ä_i + ω_{<i} × w_i ȧ_i),  ω_{<i} = Σ_{j<i} w_j ȧ_j
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

AXES = {"x": np.array([1.0, 0.0, 0.0]), "y": np.array([0.0, 1.0, 0.0]), "z": np.array([0.0, 0.0, 1.0])}


@dataclass(frozen=True)
class ChainState:
    """Attitude, angular velocity and acceleration of a chain's last frame, in the base frame.

    R: (N, 3, 3) rotation base←frame; omega_rps: (N, 3) rad/s; alpha_rps2: (N, 3) rad/s².
    """

    R: np.ndarray
    omega_rps: np.ndarray
    alpha_rps2: np.ndarray


def chain_state(axes: str, angle_rad: np.ndarray, rate_rps: np.ndarray, acc_rps2: np.ndarray) -> ChainState:
    """Kinematics of ``R_1(a_1)…R_n(a_n)`` about the elementary ``axes`` (e.g. ``"zzyz"``).

    angle_rad, rate_rps, acc_rps2: (N, n) angle, its first and second time derivative.
    """
    n_samples = angle_rad.shape[0]
    R = np.broadcast_to(np.eye(3), (n_samples, 3, 3)).copy()
    omega = np.zeros((n_samples, 3))
    alpha = np.zeros((n_samples, 3))
    for i, ax in enumerate(axes):
        w = R @ AXES[ax]                      # (N, 3) axis of joint i in the base frame
        alpha += w * acc_rps2[:, i:i + 1] + np.cross(omega, w) * rate_rps[:, i:i + 1]
        omega += w * rate_rps[:, i:i + 1]
        R = R @ Rotation.from_rotvec(AXES[ax] * angle_rad[:, i:i + 1]).as_matrix()
    return ChainState(R, omega, alpha)
