"""Layer 4 for the pipeline's per-session shortcuts: the still means computed once per session (one
``np.add.reduceat`` per series) are the per-window ``still_mean`` numbers, and the gyro-propagated attitudes
built on them are unchanged."""

from __future__ import annotations

import numpy as np

from throwlab.motion.pipeline import _still_means, gyro_attitudes_at_stills, still_mean
from throwlab.motion.recording import ImuRecording
from throwlab.motion.segmentation import Window


def _imu(n: int = 3000, seed: int = 0) -> ImuRecording:
    rng = np.random.default_rng(seed)
    t = 7.0 + np.cumsum(rng.uniform(3.5e-3, 4.5e-3, n))
    return ImuRecording(t, rng.standard_normal((n, 3)) * 0.3 + 0.01, rng.standard_normal((n, 3)) + [0, 0, 9.8],
                        rng.standard_normal((n, 3)) * 5 + [20.0, 0.0, -40.0])


def test_still_means_equal_still_mean_per_window():
    imu = _imu()
    # ordered, disjoint windows; one reaching the last sample, one shorter than four trims
    stills = (Window(0, 400), Window(401, 520), Window(900, 1000), Window(1400, 1410), Window(2500, 3000))
    means = _still_means(imu, stills, trim=25)
    for w in stills + (Window(1500, 1700),):  # the last one is not in the table: averaged on the spot
        for series in ("t_s", "gyr_rps", "acc_mps2", "mag_ut"):
            np.testing.assert_allclose(means.of(series, w), still_mean(getattr(imu, series), w, 25), rtol=1e-13)


def test_gyro_attitudes_at_stills_from_the_table_equal_the_plain_computation():
    from throwlab.motion.attitude import strapdown, triad
    from throwlab.motion.pipeline import UP, _horizontal_pair

    imu, trim = _imu(seed=3), 25
    stills = (Window(0, 400), Window(700, 1000), Window(1500, 1900), Window(2600, 3000))
    out = [np.eye(3)]
    for a, b in zip(stills[:-1], stills[1:]):  # the straightforward spelling, one still_mean at a time
        i0, i1 = a.i1 - 1, b.i0 + 1
        ba, bb = still_mean(imu.gyr_rps, a, trim), still_mean(imu.gyr_rps, b, trim)
        ta, tb = still_mean(imu.t_s, a, trim), still_mean(imu.t_s, b, trim)
        bias = ba + np.clip((imu.t_s[i0:i1] - ta) / (tb - ta), 0.0, 1.0)[:, None] * (bb - ba)
        R_pred = strapdown(imu.t_s[i0:i1], imu.gyr_rps[i0:i1] - bias, out[-1])[-1]
        up = still_mean(imu.acc_mps2, b, trim)
        h_imu, h_g = _horizontal_pair(R_pred, up)
        out.append(triad(up, h_imu, UP, h_g))
    got = gyro_attitudes_at_stills(imu, stills, np.eye(3), trim)
    np.testing.assert_allclose(np.stack(got), np.stack(out), rtol=0, atol=1e-12)


def test_series_times_vector_and_constant_equal_einsum_and_matmul():
    """The (N, 3, 3) · (3,) and series · constant products as one BLAS call over all rows."""
    from scipy.spatial.transform import Rotation

    from throwlab.motion.dynamics import _rot as rot_dynamics
    from throwlab.motion.frames import FrameGraph
    from throwlab.motion.trajectory import _rot as rot_trajectory

    R = Rotation.random(2 * 301, random_state=4).as_matrix().reshape(301, 2, 3, 3)
    v = np.array([0.01, -0.02, -0.3])
    for series in (R[:, 0], np.ascontiguousarray(R[:, 1])):  # a strided view (strapdown's) and a copy
        for rot in (rot_dynamics, rot_trajectory):
            np.testing.assert_allclose(rot(series, v), np.einsum("nij,j->ni", series, v), rtol=0, atol=1e-15)
    C = Rotation.random(random_state=5).as_matrix()
    g = FrameGraph()
    g.add_transform("g", "imu", R[:, 0])
    g.add_transform("seg", "imu", C)
    np.testing.assert_allclose(g.rotation("g", "seg"), R[:, 0] @ C.T, rtol=0, atol=1e-15)
    np.testing.assert_allclose(g.rotation("seg", "g"), C @ np.swapaxes(R[:, 0], 1, 2), rtol=0, atol=1e-15)


def test_gyro_attitudes_of_two_imus_in_one_pass_equal_each_on_its_own():
    """Without a magnetometer both IMUs are propagated together (one strapdown per gap): as on their own."""
    from scipy.spatial.transform import Rotation

    from throwlab.motion.pipeline import _gyro_attitudes_at_stills

    imus, trim = (_imu(seed=5), _imu(seed=6)), 25
    imus = (imus[0], ImuRecording(imus[0].t_s, imus[1].gyr_rps, imus[1].acc_mps2))  # one clock
    stills = (Window(0, 400), Window(700, 1000), Window(1500, 1900), Window(2600, 3000))
    R_first = tuple(Rotation.random(2, random_state=7).as_matrix())
    both = _gyro_attitudes_at_stills(tuple(_still_means(i, stills, trim) for i in imus), stills, R_first)
    for k, imu in enumerate(imus):
        np.testing.assert_allclose(np.stack(both[k]), np.stack(gyro_attitudes_at_stills(imu, stills, R_first[k], trim)),
                                   rtol=0, atol=1e-13)
