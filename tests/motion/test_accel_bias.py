"""Accelerometer bias from the session's stills (motion/accel_bias.py): exact on exact stills, held at 0 where
the stills cannot see it, refused when |a − b| = g does not hold; and on the simulator, a 15 mg bias no longer
moves chain timing (the start of pronation was up to 28 ms off at 1 kHz, now within 5 ms on every throw).

The broad evaluation behind the note's figures (1 kHz, 250 Hz, 100 Hz; many seeds):

    .venv/bin/python tests/motion/test_accel_bias.py --seeds 10
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from throwlab.evaluation import TIMINGS, match_throws, score_throw
from throwlab.formats.results_json import session_to_dict
from throwlab.motion.accel_bias import MG, AccelBiasSettings, estimate_accel_bias
from throwlab.motion.pipeline import AnalysisSettings, analyze_session
from throwlab.motion.simulate import SensorSpec, SimulationSettings, simulate_session

G = 9.8062


def _stills(R: np.ndarray, bias: np.ndarray, g: float = G, scale: np.ndarray | None = None) -> np.ndarray:
    """(W, 3) still readings of a sensor at attitudes R_g_imu (W, 3, 3): gravity's reaction up, plus bias."""
    up = np.einsum("nji,j->ni", R, np.array([0.0, 0.0, g]))
    return up * (np.ones(3) if scale is None else scale) + bias


def test_the_bias_is_recovered_exactly_from_stills_at_spread_orientations():
    R = Rotation.random(8, random_state=1).as_matrix()
    bias = np.array([12.0, -7.0, 15.0]) * MG
    est = estimate_accel_bias(_stills(R, bias), np.ones(8))
    assert est.applied and est.reason == ""
    np.testing.assert_allclose(est.bias_mps2, bias, atol=0.2 * MG)     # the prior pulls by a fraction of a mg
    assert est.g_mps2 == pytest.approx(G, abs=0.002)
    assert est.rms_residual_mps2 < 0.1 * MG
    assert np.all(est.se_mps2 < 3 * MG)


def test_a_direction_the_stills_do_not_spread_in_keeps_its_bias_near_zero():
    """Stills that all turn about the sensor's x axis see gravity only in its y–z plane: the x bias is not
    observable (to first order), so it stays at the prior's 0 with the prior's uncertainty, while y and z are
    found."""
    R = Rotation.from_rotvec(np.outer(np.linspace(-1.2, 1.2, 6), [1.0, 0.0, 0.0])).as_matrix()
    bias = np.array([15.0, 10.0, -8.0]) * MG
    est = estimate_accel_bias(_stills(R, bias), np.ones(6))
    assert est.applied
    assert abs(est.bias_mps2[0]) < 1 * MG and est.se_mps2[0] > 15 * MG
    np.testing.assert_allclose(est.bias_mps2[1:], bias[1:], atol=1 * MG)


def test_stills_that_do_not_agree_on_gravity_are_not_used():
    """A 2 % scale error on one axis breaks |a − b| = g by up to 20 mg between orientations: refused, with a
    reason a user can act on; too few stills: nothing estimated."""
    R = Rotation.random(8, random_state=2).as_matrix()
    est = estimate_accel_bias(_stills(R, np.zeros(3), scale=np.array([1.0, 1.02, 1.0])), np.ones(8))
    assert not est.applied and "calibrate" in est.reason
    few = estimate_accel_bias(_stills(R[:2], np.zeros(3)), np.ones(2))
    assert not few.applied and "2 still" in few.reason
    off = estimate_accel_bias(_stills(R, np.zeros(3)), np.ones(8), AccelBiasSettings(enabled=False))
    assert not off.applied and np.all(off.bias_mps2 == 0)


def test_one_long_still_does_not_decide_the_fit():
    """A 10-minute rest against seven 1.5 s stills counts as one of them (a still's mean is limited by sway)."""
    R = Rotation.random(8, random_state=3).as_matrix()
    bias = np.array([-10.0, 5.0, 12.0]) * MG
    d = np.r_[600.0, np.full(7, 1.5)]
    est = estimate_accel_bias(_stills(R, bias), d)
    np.testing.assert_allclose(est.bias_mps2, bias, atol=0.5 * MG)


BIASED = SensorSpec(range=100.0, noise_density=150e-6, bias_sd=0.015)


def _timing_errors(fs: float, seed: int, settings: AnalysisSettings = AnalysisSettings()) -> list[float]:
    sim = simulate_session(SimulationSettings(fs_hz=fs, n_throws=4, seed=seed, acc=BIASED,
                                              sensor_placement="random"))
    d = session_to_dict(analyze_session(sim.recording, sim.athlete, settings))
    pairs = match_throws(d["throws"], sim.truth["throws"])
    assert len(pairs) == 4
    out = []
    for e, t in pairs:
        s = score_throw(e, t)
        out.append(max(abs(s.timing_error_s[k][w]) for k in TIMINGS for w in ("start", "peak")))
    return out


@pytest.mark.parametrize("seed", [704, 711, 715])
def test_chain_timing_within_5_ms_on_every_throw_with_a_15_mg_accelerometer_bias(seed):
    """Seeds whose 15 mg biases moved the start of pronation by 19–45 ms without the correction."""
    assert max(_timing_errors(1000.0, seed)) <= 0.005
    off = replace_bias_off()
    assert max(_timing_errors(1000.0, seed, off)) > 0.008          # what the correction removes


def replace_bias_off() -> AnalysisSettings:
    return AnalysisSettings(accel_bias=AccelBiasSettings(enabled=False))


def test_the_session_reports_each_accelerometers_bias():
    sim = simulate_session(SimulationSettings(fs_hz=500.0, n_throws=2, seed=704, acc=BIASED))
    d = session_to_dict(analyze_session(sim.recording, sim.athlete))
    for imu in ("upper_arm", "forearm"):
        b = d["accelerometer_bias"][imu]
        assert b["applied"] and b["stills_used"] >= 5 and b["rms_residual_mps2"] < 0.004 * 9.8
        assert 0.0 < np.linalg.norm(b["bias_mps2"]) < 0.1 * 9.8


def main() -> None:
    import argparse
    ap = argparse.ArgumentParser(description="chain timing with a 15 mg accelerometer bias, against the truth")
    ap.add_argument("--seeds", type=int, default=6)
    args = ap.parse_args()
    for fs in (1000.0, 250.0, 100.0):
        for label, st in (("corrected", AnalysisSettings()), ("not corrected", replace_bias_off())):
            e = np.concatenate([_timing_errors(fs, 700 + s, st) for s in range(args.seeds)])
            print(f"{fs:6.0f} Hz {label:<14} throws {e.size:3d}  chain timing error (worst of onset/peak per "
                  f"throw): median {1000 * np.median(e):5.1f} ms, worst {1000 * e.max():5.1f} ms, "
                  f"> 5 ms: {int(np.sum(e > 0.005))}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
