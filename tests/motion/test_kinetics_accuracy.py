"""Joint loads of whole simulated sessions against the simulator's exact Newton–Euler truth (issue #3):
each load series' peak within 5 % and its normalised RMSE ≤ 3 % at 1 kHz; with and without a ball; both sides.
The truth is the exact kinematics through the same equations, which tests/motion/test_dynamics.py checks
independently (statics, work–energy)."""

from __future__ import annotations

import numpy as np
import pytest

from throwlab.evaluation import common_samples, nrmse
from throwlab.formats.results_json import session_to_dict
from throwlab.motion.dynamics import KINETIC_SERIES
from throwlab.motion.pipeline import AnalysisSettings, analyze_session
from throwlab.motion.simulate import SimulationSettings, simulate_session

CASES = {
    "1kHz": (SimulationSettings(fs_hz=1000.0, n_throws=2, seed=41), AnalysisSettings()),
    "1kHz_ball": (SimulationSettings(fs_hz=1000.0, n_throws=2, seed=42, ball_mass_kg=0.145),
                  AnalysisSettings(ball_mass_kg=0.145)),
    "1kHz_left": (SimulationSettings(fs_hz=1000.0, n_throws=2, seed=43, handedness="left"), AnalysisSettings()),
}


@pytest.fixture(scope="module", params=list(CASES))
def case(request):
    sim_settings, settings = CASES[request.param]
    sim = simulate_session(sim_settings)
    return sim, session_to_dict(analyze_session(sim.recording, sim.athlete, settings))


def test_load_series_match_the_truth(case):
    sim, res = case
    assert len(res["throws"]) == len(sim.truth["throws"])
    for th, tr in zip(res["throws"], sim.truth["throws"]):
        ia, ib = common_samples(th["time_s"], tr["time_s"])
        for key in KINETIC_SERIES:
            est, truth = np.asarray(th["kinetics"][key])[ia], np.asarray(tr["kinetics"][key])[ib]
            assert abs(est.max() - truth.max()) / truth.max() <= 0.05, key
            assert nrmse(est, truth) <= 0.03, key
            peak = th["kinetics"]["peaks"][key]
            assert peak["value"] == pytest.approx(est.max(), rel=1e-3)
            assert abs(peak["time_s"] - tr["kinetics"]["peaks"][key]["time_s"]) <= 0.005, key


def test_realistic_magnitudes_and_peak_rates(case):
    sim, res = case
    for th, tr in zip(res["throws"], sim.truth["throws"]):
        peaks = th["kinetics"]["peaks"]
        assert 20 < peaks["elbow_varus_torque_nm"]["value"] < 150      # pitchers: ~40–120 N·m
        assert 200 < peaks["elbow_force_n"]["value"] < 1500
        for rate in ("upper_arm_internal_rotation_dps", "elbow_extension_dps", "forearm_pronation_dps"):
            assert peaks[rate]["value"] == pytest.approx(tr["kinetics"]["peaks"][rate]["value"], rel=0.02)


def test_a_held_ball_raises_the_elbow_load():
    sim = simulate_session(SimulationSettings(fs_hz=500.0, n_throws=1, seed=44, ball_mass_kg=0.145))
    with_ball = analyze_session(sim.recording, sim.athlete, AnalysisSettings(ball_mass_kg=0.145)).throws[0]
    without = analyze_session(sim.recording, sim.athlete).throws[0]
    assert with_ball.peaks["elbow_varus_torque_nm"].value > 1.05 * without.peaks["elbow_varus_torque_nm"].value
    assert with_ball.release_s == pytest.approx(with_ball.timing["upper_arm_internal_rotation"].peak_s)
