"""Anatomical rotation rates of the throwing arm (seed §4.2.1, eqs 41–53; eqs 46–49 restored per ERRATA).

All three come from the segments' angular velocities in the global frame, ``ω_um`` and ``ω_fm`` (gyro rates
rotated by ``R_g_imu``), and the segment attitudes from the frames graph:

- upper-arm internal(+)/external rotation: ``ω_um · Z_um`` (eqs 41–42, rigid body). The seed's factor
  ``k = l_um / l_ium/sd`` (eq. 43) scales it as a soft-tissue correction and is only an option.
- elbow extension(+)/flexion: the rate of the included angle θ between ``e_um = Z_um`` and ``e_fm = −Z_fm``
  (θ = 180° straight). Exactly ``θ̇ = (ω_fm − ω_um) · n`` with ``n = e_um × e_fm / ‖·‖`` — d/dt of
  ``acos(e_um · e_fm)`` without differentiating noisy angles (eqs 44–49).
- forearm pronation(+)/supination: the forearm's rate about its own long axis relative to the upper arm,
  ``(ω_fm − ω_um) · Z_fm`` (eqs 50–53; the hinge term of eq. 51 is perpendicular to Z_fm and drops out).

Inputs are right-arm data (a left arm is mirrored before the core; see :mod:`handedness`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._rows import cross as _cross, row_norm

DEG = np.pi / 180.0


@dataclass(frozen=True)
class RotationRates:
    """(N,) anatomical rotation rates in °/s: internal rotation, extension and pronation positive."""

    upper_arm_in_ex_dps: np.ndarray
    elbow_fx_es_dps: np.ndarray
    forearm_pn_sn_dps: np.ndarray
    elbow_angle_deg: np.ndarray   # included angle, 180° = straight


def rotation_rates(R_g_um: np.ndarray, R_g_fm: np.ndarray, omega_um_g: np.ndarray, omega_fm_g: np.ndarray,
                   k_factor: float = 1.0) -> RotationRates:
    """Rates from segment attitudes (N, 3, 3) and angular velocities (N, 3) rad/s in the global frame.

    k_factor: the seed's eq. 43 scale on the upper-arm long-axis rate (1 = rigid, the default).
    """
    z_um, z_fm = R_g_um[:, :, 2], R_g_fm[:, :, 2]
    e_um, e_fm = z_um, -z_fm
    cross = _cross(e_um, e_fm)
    sin_t = row_norm(cross)
    n = cross / np.maximum(sin_t, 1e-12)[:, None]
    w_rel = omega_fm_g - omega_um_g
    return RotationRates(
        upper_arm_in_ex_dps=k_factor * np.einsum("ij,ij->i", omega_um_g, z_um) / DEG,
        elbow_fx_es_dps=np.einsum("ij,ij->i", w_rel, n) / DEG,
        forearm_pn_sn_dps=np.einsum("ij,ij->i", w_rel, z_fm) / DEG,
        elbow_angle_deg=np.degrees(np.arctan2(sin_t, np.einsum("ij,ij->i", e_um, e_fm))),
    )
