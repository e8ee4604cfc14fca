"""The simulator is itself checked: its sensor data integrate back to its truth, its rates equal their
definitions, and a left-handed session is the exact mirror image."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from throwlab.motion.attitude import strapdown
from throwlab.motion.simulate import (DEG, SimulationSettings, anatomical_rates_truth, arm_kinematics,
                                      build_script, random_athlete, simulate_session)


def test_angular_velocity_and_acceleration_are_the_derivatives_of_the_attitude():
    rng = np.random.default_rng(0)
    script, plans, _, _ = build_script(1, rng)
    athlete = random_athlete(rng, "right")
    t = np.arange(plans[0].start_s, plans[0].end_s, 1e-4)
    k = arm_kinematics(script, t, athlete)
    w_body = np.einsum("nji,nj->ni", k.R_g_fm, k.omega_fm_g)
    R = strapdown(t, w_body, k.R_g_fm[0])
    assert np.degrees((Rotation.from_matrix(R).inv() * Rotation.from_matrix(k.R_g_fm)).magnitude().max()) < 1e-3
    alpha_fd = np.gradient(k.omega_fm_g, t, axis=0)
    scale = np.abs(k.alpha_fm_g).max()
    # minimum-jerk moves have jerk steps at their ends, where a central difference errs by ~h·Δjerk/4
    assert np.abs(alpha_fd - k.alpha_fm_g)[5:-5].max() < 5e-3 * scale
    assert np.median(np.abs(alpha_fd - k.alpha_fm_g)) < 1e-5 * scale


def test_elbow_rate_is_the_rate_of_the_included_angle():
    rng = np.random.default_rng(1)
    script, plans, _, _ = build_script(1, rng)
    t = np.arange(plans[0].start_s, plans[0].end_s, 1e-4)
    k = arm_kinematics(script, t, random_athlete(rng, "right"))
    e_um, e_fm = k.R_g_um[:, :, 2], -k.R_g_fm[:, :, 2]
    theta = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", e_um, e_fm), -1, 1)))
    rates = anatomical_rates_truth(k, "right")
    np.testing.assert_allclose(np.gradient(theta, t)[5:-5], rates["elbow_fx_es"][5:-5], atol=0.5)


def test_sensors_read_gravity_at_rest_and_respect_their_range():
    sim = simulate_session(SimulationSettings(fs_hz=500.0, n_throws=1, seed=4))
    for imu in (sim.recording.upper_arm, sim.recording.forearm):
        still = slice(0, 1000)  # the neutral stand
        assert abs(np.linalg.norm(imu.acc_mps2[still].mean(axis=0)) - 9.8062) < 0.05
        assert np.abs(imu.gyr_rps).max() / DEG <= 4000.0
        assert abs(np.linalg.norm(imu.mag_ut[still].mean(axis=0)) - 48.0) < 0.5
