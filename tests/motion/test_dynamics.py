"""Inverse dynamics checked by physics that does not use the Newton–Euler code: statics, and the work–energy
theorem for each segment over a simulated throw; and the seed's simplified form shown to be wrong."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from throwlab.motion.anthropometry import FOREARM_DEFAULTS, UPPER_ARM_DEFAULTS, segment_params
from throwlab.motion.dynamics import ArmMotion, Ball, joint_loads
from throwlab.motion.simulate import (GRAVITY_MPS2, arm_kinematics, build_script, point_kinematics,
                                      random_athlete)

G = np.array([0.0, 0.0, -GRAVITY_MPS2])


def _static(R_um, R_fm, n=3):
    z = np.zeros((n, 3))
    return ArmMotion(np.broadcast_to(R_um, (n, 3, 3)), np.broadcast_to(R_fm, (n, 3, 3)), z, z, z, z, z, z)


def test_arm_held_horizontal_forward_carries_its_weight():
    """Straight arm held forward (rotated 90° about X): shoulder force = total weight up, shoulder torque =
    the weights' moment about the shoulder, about −X... computed by hand."""
    ua = segment_params(80, UPPER_ARM_DEFAULTS, length_m=0.3)
    fa = segment_params(80, FOREARM_DEFAULTS, length_m=0.26)
    Rx90 = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]])  # maps −Z (arm down) to +Y (forward)
    loads = joint_loads(_static(Rx90, Rx90), ua, fa, g_mps2=GRAVITY_MPS2)
    m_u, m_f = ua.mass_kg, fa.mass_kg
    np.testing.assert_allclose(loads.elbow_force_g_n[0], [0, 0, m_f * GRAVITY_MPS2], atol=1e-9)
    np.testing.assert_allclose(loads.shoulder_force_g_n[0], [0, 0, (m_u + m_f) * GRAVITY_MPS2], atol=1e-9)
    # moments of the weights at their horizontal distances in front of the shoulder, resisted by a torque
    # about +X (lifting the arm = flexion)
    lever = m_u * ua.com_from_proximal_m + m_f * (ua.length_m + fa.com_from_proximal_m)
    np.testing.assert_allclose(loads.shoulder_torque_g_nm[0], [lever * GRAVITY_MPS2, 0, 0], atol=1e-9)
    np.testing.assert_allclose(loads.elbow_torque_g_nm[0], [m_f * fa.com_from_proximal_m * GRAVITY_MPS2, 0, 0],
                               atol=1e-9)


@pytest.fixture(scope="module")
def throw():
    rng = np.random.default_rng(7)
    script, plans, _, _ = build_script(1, rng)
    athlete = random_athlete(rng, "right")
    t = np.arange(plans[0].start_s, plans[0].end_s, 1e-4)
    k = arm_kinematics(script, t, athlete)
    ua, fa = athlete.upper_arm, athlete.forearm
    p_eb, a_eb = point_kinematics(k.R_g_um, k.omega_um_g, k.alpha_um_g, k.p_shoulder_g, k.a_shoulder_g,
                                  ua.r_distal_seg)
    p_cu, a_cu = point_kinematics(k.R_g_um, k.omega_um_g, k.alpha_um_g, k.p_shoulder_g, k.a_shoulder_g,
                                  ua.r_com_seg)
    p_cf, a_cf = point_kinematics(k.R_g_fm, k.omega_fm_g, k.alpha_fm_g, p_eb, a_eb, fa.r_com_seg)
    motion = ArmMotion(k.R_g_um, k.R_g_fm, k.omega_um_g, k.omega_fm_g, k.alpha_um_g, k.alpha_fm_g, a_cu, a_cf)
    ua0, fa0 = replace(ua, sensor_position_m=ua.r_com_seg), replace(fa, sensor_position_m=fa.r_com_seg)
    return dict(t=t, k=k, ua=ua0, fa=fa0, motion=motion, p_eb=p_eb, p_cu=p_cu, p_cf=p_cf,
                loads=joint_loads(motion, ua0, fa0, g_mps2=GRAVITY_MPS2))


def _energy(t, p_c, R, omega, seg):
    v = np.gradient(p_c, t, axis=0)
    I_g = R @ np.diag(seg.inertia_com_kgm2) @ np.swapaxes(R, 1, 2)
    e = 0.5 * seg.mass_kg * np.sum(v * v, axis=1) + 0.5 * np.einsum("ni,nij,nj->n", omega, I_g, omega)
    return e + seg.mass_kg * GRAVITY_MPS2 * p_c[:, 2]


def test_work_energy_theorem_for_each_segment(throw):
    t, k, L = throw["t"], throw["k"], throw["loads"]
    v_eb = np.gradient(throw["p_eb"], t, axis=0)
    v_sh = np.gradient(k.p_shoulder_g, t, axis=0)
    p_elbow_in = np.einsum("ij,ij->i", L.elbow_force_g_n, v_eb) + np.einsum("ij,ij->i", L.elbow_torque_g_nm,
                                                                            k.omega_fm_g)
    dE_f = np.gradient(_energy(t, throw["p_cf"], k.R_g_fm, k.omega_fm_g, throw["fa"]), t)
    scale = np.abs(p_elbow_in).max()
    assert scale > 500  # W: a real throw
    assert np.abs(dE_f - p_elbow_in)[10:-10].max() < 5e-3 * scale
    p_sh_in = np.einsum("ij,ij->i", L.shoulder_force_g_n, v_sh) + np.einsum("ij,ij->i", L.shoulder_torque_g_nm,
                                                                             k.omega_um_g)
    p_to_forearm = np.einsum("ij,ij->i", L.elbow_force_g_n, v_eb) + np.einsum("ij,ij->i", L.elbow_torque_g_nm,
                                                                              k.omega_um_g)
    dE_u = np.gradient(_energy(t, throw["p_cu"], k.R_g_um, k.omega_um_g, throw["ua"]), t)
    assert np.abs(dE_u - (p_sh_in - p_to_forearm))[10:-10].max() < 5e-3 * np.abs(p_sh_in).max()


def test_the_seeds_simplified_torques_differ_from_newton_euler_on_a_throw(throw):
    """The reason for the correction (ERRATA eqs 66, 68): ignoring the joints' own acceleration. On this
    throw the seed's elbow torque is off by up to 12 % of its peak, the shoulder torque by 6 %, the varus and
    internal-rotation components by 18 % and 22 % — well beyond the 5 % the pipeline must hold."""
    full = throw["loads"]
    seed = joint_loads(throw["motion"], throw["ua"], throw["fa"], seed_simplified=True, g_mps2=GRAVITY_MPS2)
    for attr, bound in (("elbow_torque_g_nm", 0.08), ("shoulder_torque_g_nm", 0.04),
                        ("elbow_varus_torque_nm", 0.10), ("shoulder_internal_rotation_torque_nm", 0.10)):
        a, b = getattr(full, attr), getattr(seed, attr)
        diff = np.linalg.norm(np.reshape(a - b, (a.shape[0], -1)), axis=1)
        peak = np.linalg.norm(np.reshape(a, (a.shape[0], -1)), axis=1).max()
        assert diff.max() > bound * peak, attr
    # ... yet both agree when the joints do not accelerate (a static arm)
    Rx90 = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]])
    st = _static(Rx90, Rx90)
    np.testing.assert_allclose(joint_loads(st, throw["ua"], throw["fa"], seed_simplified=True).shoulder_torque_g_nm,
                               joint_loads(st, throw["ua"], throw["fa"]).shoulder_torque_g_nm, atol=1e-9)


def test_a_ball_adds_its_inertial_load_while_held(throw):
    fa = throw["fa"]
    n = throw["t"].size
    held = np.zeros(n, dtype=bool)
    held[: n // 2] = True
    ball = Ball(0.145, np.array([0, 0, -(fa.length_m + 0.08)]), held)
    with_ball = joint_loads(throw["motion"], throw["ua"], fa, ball, g_mps2=GRAVITY_MPS2)
    base = throw["loads"]
    np.testing.assert_allclose(with_ball.elbow_force_g_n[n // 2:], base.elbow_force_g_n[n // 2:])
    extra = np.linalg.norm(with_ball.elbow_force_g_n[: n // 2] - base.elbow_force_g_n[: n // 2], axis=1)
    assert extra.min() >= 0.145 * GRAVITY_MPS2 * 0.2 and extra.max() > 10.0
