"""Layer 2: whole simulated sessions against the simulator's exact truth (issue #2's bounds).

Bounds: per throw, rotation-rate normalised RMSE ≤ 1 % and peak error ≤ 2 %; chain onset and peak times
within 5 ms at 1 kHz (within 2 samples, 8 ms, at 250 Hz); elbow and wrist path RMSE ≤ 5 cm; exactly the
simulated throws found; alignment within 0.5°.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import CASES
from throwlab.evaluation import common_samples as on_common_times
from throwlab.evaluation import nrmse, peak_error

ROT = {"upper_arm_in_ex": "upper_arm_in_ex_dps", "elbow_fx_es": "elbow_fx_es_dps",
       "forearm_pn_sn": "forearm_pn_sn_dps"}


@pytest.mark.parametrize("case", list(CASES))
def test_exactly_the_simulated_throws_are_found(analysed, case):
    sim, res = analysed(case)
    assert len(res.throws) == len(sim.truth["throws"])
    for th, tr in zip(res.throws, sim.truth["throws"]):
        # the window covers the whole motion, from the set position's end to the rest posture's start
        assert th.start_s <= tr["motion_start_s"] and th.end_s >= tr["motion_end_s"]


@pytest.mark.parametrize("case", list(CASES))
def test_alignment_recovers_the_mounting(analysed, case):
    sim, res = analysed(case)
    for seg in ("upper_arm", "forearm"):
        R_true = np.array(sim.truth["alignment"][seg]["R_seg_imu"])
        R_est = res.alignment[seg].R_seg_imu
        angle = np.degrees(np.arccos(np.clip((np.trace(R_true.T @ R_est) - 1) / 2, -1, 1)))
        assert angle < 0.5, (seg, angle)


@pytest.mark.parametrize("case", list(CASES))
def test_rotation_rates_match_truth(analysed, case):
    sim, res = analysed(case)
    for th, tr in zip(res.throws, sim.truth["throws"]):
        ia, ib = on_common_times(th.t_s, np.array(tr["time_s"]))
        assert ia.size > 0.9 * len(tr["time_s"])
        for key, attr in ROT.items():
            est, truth = getattr(th.rates, attr)[ia], np.array(tr["rotations_dps"][key])[ib]
            assert nrmse(est, truth) <= 0.01, (key, nrmse(est, truth))
            assert abs(peak_error(est, truth)) <= 0.02, (key, peak_error(est, truth))


@pytest.mark.parametrize("case", list(CASES))
def test_chain_timing_matches_truth(analysed, case):
    sim, res = analysed(case)
    tol_s = 0.005 if sim.truth["sample_rate_hz"] >= 1000 else 2.0 / sim.truth["sample_rate_hz"]
    for th, tr in zip(res.throws, sim.truth["throws"]):
        for key, lobe in th.timing.items():
            truth = tr["timing"][key]
            assert lobe is not None, key
            assert abs(lobe.start_s - truth["start_s"]) <= tol_s, (key, lobe.start_s - truth["start_s"])
            assert abs(lobe.peak_s - truth["peak_s"]) <= tol_s, (key, lobe.peak_s - truth["peak_s"])
            assert abs(lobe.peak_dps - truth["peak_dps"]) / truth["peak_dps"] <= 0.02
        # the simulated chain: elbow extension, then internal rotation, then pronation
        starts = [th.timing[k].start_s for k in ("elbow_extension", "upper_arm_internal_rotation",
                                                  "forearm_pronation")]
        assert starts == sorted(starts)


@pytest.mark.parametrize("case", list(CASES))
def test_paths_match_truth(analysed, case):
    sim, res = analysed(case)
    for th, tr in zip(res.throws, sim.truth["throws"]):
        ia, ib = on_common_times(th.t_s, np.array(tr["time_s"]))
        truth_origin = np.array(tr["trajectory_m"]["shoulder"])[ib[0]]
        est_origin = th.path.p_shoulder_g[ia[0]]
        # the estimate's origin is the shoulder at its window start, still in the set position
        assert np.linalg.norm(est_origin) < 1e-9
        for joint in ("elbow", "wrist"):
            est = getattr(th.path, f"p_{joint}_g")[ia] - est_origin
            truth = np.array(tr["trajectory_m"][joint])[ib] - truth_origin
            rmse = np.sqrt(np.mean(np.sum((est - truth) ** 2, axis=1)))
            assert rmse <= 0.05, (joint, rmse)


def test_left_handed_session_is_the_mirror_of_a_right_handed_one():
    """Same seed, mirrored: identical rates and timing, positions mirrored in x."""
    from throwlab.motion.pipeline import analyze_session
    from throwlab.motion.simulate import SimulationSettings, simulate_session

    base = SimulationSettings(fs_hz=500.0, n_throws=1, seed=21)
    right = simulate_session(base)
    left = simulate_session(SimulationSettings(fs_hz=500.0, n_throws=1, seed=21, handedness="left"))
    tr_r, tr_l = right.truth["throws"][0], left.truth["throws"][0]
    np.testing.assert_allclose(tr_l["rotations_dps"]["upper_arm_in_ex"], tr_r["rotations_dps"]["upper_arm_in_ex"],
                               atol=1e-6)
    wr, wl = np.array(tr_r["trajectory_m"]["wrist"]), np.array(tr_l["trajectory_m"]["wrist"])
    np.testing.assert_allclose(wl, wr * [-1, 1, 1], atol=1e-9)
    res_l = analyze_session(left.recording, left.athlete)
    th = res_l.throws[0]
    # a left-hander's wrist goes to the left (−x) of the shoulder when the arm is cocked
    assert np.array(tr_l["trajectory_m"]["wrist"])[:, 0].min() < -0.3
    assert th.path.p_wrist_g[:, 0].min() < -0.3
    assert th.timing["upper_arm_internal_rotation"].peak_dps > 1000
