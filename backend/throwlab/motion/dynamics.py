"""Inverse dynamics of the throwing arm (seed §5.1, eqs 56–70, corrected per ERRATA).

A two-segment rigid arm: the forearm (with the hand, and optionally a ball at the hand until release) and
the upper arm. All vectors are in the global frame; joint loads are the force and torque that the proximal
body exerts on the distal one at the joint centre: the upper arm on the forearm at the elbow, the trunk on
the upper arm at the shoulder.

Full Newton–Euler about each segment's centre of mass, forearm first (ERRATA, eqs 65–70 corrected):

    F_e = m_f (a_cf − g) [+ m_b (a_b − g)]
    T_e = I_f α_f + ω_f × (I_f ω_f) + r_cf/e × m_f (a_cf − g) [+ r_b/e × m_b (a_b − g)]
    F_s = m_u (a_cu − g) + F_e
    T_s = I_u α_u + ω_u × (I_u ω_u) + T_e + r_cu/s × m_u (a_cu − g) + r_e/s × F_e

with g = [0, 0, −g] the gravity vector, ``I = R I_com Rᵀ`` the inertia about the centre of mass in global axes
and ``r_x/y`` the vector from y to x. Centre-of-mass accelerations come from the IMU accelerations by
rigid-body kinematics (eqs 56–60): ``a_c = a_imu + α × ρ + ω × (ω × ρ)``, ρ from the IMU to the point.

The seed's own form (eqs 66, 68: inertia about the joint, the joint's own acceleration ignored) is kept as
``seed_simplified=True`` for comparison; it is wrong whenever the joint accelerates, which in a throw it does.

Derived series: elbow varus torque ``T_e · unit(Z_fm × X_um)`` (positive = varus, resisting valgus) and
shoulder internal-rotation torque ``T_s · Z_um``. Inputs are right-arm data (see :mod:`handedness`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._rows import cross, row_norm
from .anthropometry import SegmentParams

GRAVITY_MPS2 = 9.80665


@dataclass(frozen=True)
class ArmMotion:
    """What inverse dynamics needs over one throw, global frame, SI units, time-first.

    R_g_um, R_g_fm: (N, 3, 3) segment attitudes; omega_*_g: (N, 3) rad/s; alpha_*_g: (N, 3) rad/s²;
    a_imu_*_g: (N, 3) IMU accelerations (gravity removed), m/s².
    """

    R_g_um: np.ndarray
    R_g_fm: np.ndarray
    omega_um_g: np.ndarray
    omega_fm_g: np.ndarray
    alpha_um_g: np.ndarray
    alpha_fm_g: np.ndarray
    a_imu_um_g: np.ndarray
    a_imu_fm_g: np.ndarray


@dataclass(frozen=True)
class Ball:
    """A point mass held at ``position_fm_m`` (forearm frame, from the elbow) while ``held`` (N,) is True."""

    mass_kg: float
    position_fm_m: np.ndarray
    held: np.ndarray


@dataclass(frozen=True)
class JointLoads:
    """Joint loads (N, 3) in the global frame, N and N·m, and the derived signed components (N,)."""

    elbow_force_g_n: np.ndarray
    elbow_torque_g_nm: np.ndarray
    shoulder_force_g_n: np.ndarray
    shoulder_torque_g_nm: np.ndarray
    elbow_varus_torque_nm: np.ndarray
    shoulder_internal_rotation_torque_nm: np.ndarray


def _rot(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(N, 3) ``R_k v`` of (N, 3, 3) ``R`` and a (3,) vector: the N·3 rows of R times v in one matrix–vector
    product (a third of einsum's time on a throw)."""
    return (R.reshape(-1, 3) @ v).reshape(R.shape[:-1])


def _inertia_term(R: np.ndarray, inertia_com: np.ndarray, omega: np.ndarray, alpha: np.ndarray,
                  extra_about_com: np.ndarray | None = None) -> np.ndarray:
    """I α + ω × (I ω) in global axes, with I = R I_seg Rᵀ, I_seg = diag(inertia) (+ an extra inertia in
    segment axes). Evaluated in segment axes (Euler's equations) and rotated back, the same quantity without
    forming the (N, 3, 3) global inertia."""
    I_seg = np.diag(inertia_com) if extra_about_com is None else np.diag(inertia_com) + extra_about_com
    omega_seg, alpha_seg = np.einsum("nji,nj->ni", R, omega), np.einsum("nji,nj->ni", R, alpha)
    term_seg = alpha_seg @ I_seg.T + cross(omega_seg, omega_seg @ I_seg.T)
    return np.einsum("nij,nj->ni", R, term_seg)


def point_acceleration(a_ref_g: np.ndarray, omega_g: np.ndarray, alpha_g: np.ndarray,
                       rho_g: np.ndarray) -> np.ndarray:
    """(N, 3) acceleration of a point at ``rho_g`` (N, 3) from a reference point of the same rigid body."""
    return a_ref_g + cross(alpha_g, rho_g) + cross(omega_g, cross(omega_g, rho_g))


def joint_loads(motion: ArmMotion, upper_arm: SegmentParams, forearm: SegmentParams, ball: Ball | None = None,
                seed_simplified: bool = False, g_mps2: float = GRAVITY_MPS2) -> JointLoads:
    """Elbow and shoulder loads over a throw (module docstring). Sensor positions come from the segments'
    ``sensor_position_m``."""
    gvec = np.array([0.0, 0.0, -g_mps2])
    Ru, Rf = motion.R_g_um, motion.R_g_fm
    wu, wf, au, af = motion.omega_um_g, motion.omega_fm_g, motion.alpha_um_g, motion.alpha_fm_g
    # forearm: centre of mass from the forearm IMU; vectors from the elbow
    r_cf_e = _rot(Rf, forearm.r_com_seg)
    a_cf = point_acceleration(motion.a_imu_fm_g, wf, af, _rot(Rf, forearm.r_com_seg - forearm.sensor_position_m))
    m_f = forearm.mass_kg
    F_e = m_f * (a_cf - gvec)
    if seed_simplified:
        # eq. 66: inertia about the elbow, gravity only; the elbow's acceleration is ignored
        r = forearm.r_com_seg
        parallel = m_f * (r @ r * np.eye(3) - np.outer(r, r))
        T_e = _inertia_term(Rf, forearm.inertia_com_kgm2, wf, af, parallel) - cross(r_cf_e, m_f * gvec)
    else:
        T_e = _inertia_term(Rf, forearm.inertia_com_kgm2, wf, af) + cross(r_cf_e, F_e)
    if ball is not None and ball.mass_kg > 0:
        r_b_e = _rot(Rf, ball.position_fm_m)
        a_b = point_acceleration(motion.a_imu_fm_g, wf, af, _rot(Rf, ball.position_fm_m - forearm.sensor_position_m))
        F_b = ball.mass_kg * (a_b - gvec) * ball.held[:, None]
        F_e = F_e + F_b
        T_e = T_e + cross(r_b_e, F_b)
    # upper arm: centre of mass from the upper-arm IMU; vectors from the shoulder
    r_cu_s = _rot(Ru, upper_arm.r_com_seg)
    r_e_s = _rot(Ru, upper_arm.r_distal_seg)
    a_cu = point_acceleration(motion.a_imu_um_g, wu, au,
                              _rot(Ru, upper_arm.r_com_seg - upper_arm.sensor_position_m))
    m_u = upper_arm.mass_kg
    F_s = m_u * (a_cu - gvec) + F_e                                     # eq. 67
    if seed_simplified:
        r = upper_arm.r_com_seg
        parallel = m_u * (r @ r * np.eye(3) - np.outer(r, r))
        T_s = (_inertia_term(Ru, upper_arm.inertia_com_kgm2, wu, au, parallel) + T_e + cross(r_e_s, F_e)
               - cross(r_cu_s, m_u * gvec))                             # eq. 68 with eqs 69–70
    else:
        T_s = (_inertia_term(Ru, upper_arm.inertia_com_kgm2, wu, au) + T_e + cross(r_cu_s, m_u * (a_cu - gvec))
               + cross(r_e_s, F_e))
    z_um, x_um, z_fm = Ru[:, :, 2], Ru[:, :, 0], Rf[:, :, 2]
    varus_axis = cross(z_fm, x_um)
    varus_axis /= np.maximum(row_norm(varus_axis), 1e-12)[:, None]
    return JointLoads(
        elbow_force_g_n=F_e, elbow_torque_g_nm=T_e, shoulder_force_g_n=F_s, shoulder_torque_g_nm=T_s,
        elbow_varus_torque_nm=np.einsum("ij,ij->i", T_e, varus_axis),
        shoulder_internal_rotation_torque_nm=np.einsum("ij,ij->i", T_s, z_um),
    )


#: The ball's centre sits this far beyond the wrist along the forearm's long axis (a hand's palm centre).
BALL_BEYOND_WRIST_M = 0.08


def default_ball_position(forearm: SegmentParams) -> np.ndarray:
    """(3,) the ball's position in the forearm frame, from the elbow, m."""
    return np.array([0.0, 0.0, -(forearm.length_m + BALL_BEYOND_WRIST_M)])


KINETIC_SERIES = ("elbow_force_n", "elbow_torque_nm", "shoulder_force_n", "shoulder_torque_nm",
                  "elbow_varus_torque_nm", "shoulder_internal_rotation_torque_nm")


def load_series(loads: JointLoads) -> dict[str, np.ndarray]:
    """The output contract's six kinetic series (N,): four magnitudes, two signed components."""
    return {
        "elbow_force_n": row_norm(loads.elbow_force_g_n),
        "elbow_torque_nm": row_norm(loads.elbow_torque_g_nm),
        "shoulder_force_n": row_norm(loads.shoulder_force_g_n),
        "shoulder_torque_nm": row_norm(loads.shoulder_torque_g_nm),
        "elbow_varus_torque_nm": loads.elbow_varus_torque_nm,
        "shoulder_internal_rotation_torque_nm": loads.shoulder_internal_rotation_torque_nm,
    }


def kinetics_dict(t_s: np.ndarray, loads: JointLoads) -> dict:
    """The contract's ``kinetics`` object (lists) with its ``peaks`` (maximum and its time) for each series."""
    series = load_series(loads)
    out: dict = {k: v.tolist() for k, v in series.items()}
    out["peaks"] = {}
    for k, v in series.items():
        i = int(np.argmax(v))
        out["peaks"][k] = {"value": float(v[i]), "time_s": float(t_s[i])}
    return out
