"""Layer 1: the seed's single-axis rotation rig (§4.2.3, Table 7), analytically.

An IMU is fixed at an arbitrary attitude on a shaft. The alignment trial (still with the shaft vertical, five
±60° swings about the shaft's X axis) gives R_seg_imu; then the shaft turns about its long axis Z through two
clockwise/counter-clockwise cycles, ω(t) = A sin(2πt/T). The long-axis rate reconstructed through alignment,
strapdown and the frames graph must match ω(t): normalised RMSE < 1 %, peak error < 2 %, every zero crossing
within one sample (the seed's rig: 0.6–0.8 %, 0.7–1.9 %, −1..−2 ms).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from throwlab.evaluation import nrmse, peak_error
from throwlab.motion.alignment import align_imu
from throwlab.motion.attitude import strapdown
from throwlab.motion.frames import FrameGraph
from throwlab.motion.rotations import rotation_rates

G = 9.81
DEG = np.pi / 180


def _crossings(t, x):
    i = np.flatnonzero(np.sign(x[:-1]) * np.sign(x[1:]) < 0)
    return t[i] + (t[i + 1] - t[i]) * x[i] / (x[i] - x[i + 1])


@pytest.mark.parametrize("fs, seed", [(1000.0, 1), (250.0, 2), (500.0, 3)])
def test_long_axis_rotation_of_an_arbitrarily_mounted_imu(fs, seed):
    rng = np.random.default_rng(seed)
    R_seg_imu = Rotation.random(random_state=rng).as_matrix()
    R_imu_seg = R_seg_imu.T
    bias = rng.normal(0, 1.0, 3) * DEG
    noise = 0.2 * DEG
    # alignment trial: 3 s still, 5 swings about X, 2 s still (the shaft returns to vertical)
    t_still = np.arange(0, 3, 1 / fs)
    t_rep = np.arange(0, 10, 1 / fs)
    phi_rate = 60 * DEG * (np.pi / 2) * np.sin(np.pi * t_rep)  # rises first (+X), returns each 2 s
    acc_still = np.tile(R_imu_seg @ [0, 0, G], (t_still.size, 1)) + rng.normal(0, 0.02, (t_still.size, 3))
    gyr_rep = (R_imu_seg @ np.stack([phi_rate, 0 * t_rep, 0 * t_rep])).T + bias + rng.normal(0, noise, (t_rep.size, 3))
    gyr_still = bias + rng.normal(0, noise, (t_still.size, 3))
    b_est = gyr_still.mean(axis=0)
    al = align_imu(acc_still, t_rep, gyr_rep - b_est)
    # the rig trial: two cycles of ω(t) = A sin(2πt/T) about the shaft's Z, A = 900 °/s, T = 1 s
    t = np.arange(0, 2.0 + 1 / fs / 2, 1 / fs)
    w_true_dps = 900.0 * np.sin(2 * np.pi * t / 1.0)
    gyr = (R_imu_seg @ np.stack([0 * t, 0 * t, w_true_dps * DEG])).T + bias + rng.normal(0, noise, (t.size, 3))
    # the shaft starts vertical (neutral): R_g_imu(0) = R_g_seg(0) R_seg_imu = R_seg_imu
    gyr_c = gyr - b_est
    graph = FrameGraph()
    graph.add_transform("g", "imu", strapdown(t, gyr_c, al.R_seg_imu))
    graph.add_transform("shaft", "imu", al.R_seg_imu)
    R_g_shaft = graph.rotation("g", "shaft")
    omega_g = np.einsum("nij,nj->ni", graph.rotation("g", "imu"), gyr_c)
    rate = rotation_rates(R_g_shaft, R_g_shaft, omega_g, omega_g).upper_arm_in_ex_dps
    assert nrmse(rate, w_true_dps) < 0.01
    assert abs(peak_error(rate, w_true_dps)) < 0.02
    ce, ct = _crossings(t, rate), _crossings(t, w_true_dps)
    assert ce.size == ct.size == 3
    assert np.max(np.abs(ce - ct)) <= 1 / fs
