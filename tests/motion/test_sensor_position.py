"""Sensor positions from the data (motion/sensor_position.py): the elbow both sensors share, exactly on exact
data, then against the simulator's truth — sensors anywhere around and along the segments, a forearm sensor
at the wrist, a left arm, 1 kHz and 250 Hz — and the loads analysed with the estimate against the truth.

The broad evaluation behind the numbers in the module docstring and the issue's note:

    .venv/bin/python tests/motion/test_sensor_position.py --seeds 8
"""

from __future__ import annotations

import functools
import sys
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from throwlab.evaluation import LOADS, match_throws, score_throw
from throwlab.formats.results_json import session_to_dict
from throwlab.motion._rows import skew
from throwlab.motion.pipeline import AnalysisSettings, analyze_session
from throwlab.motion.sensor_position import (SensorPositionSettings, elbow_from_sensors, rate_derivative,
                                             sensor_positions)
from throwlab.motion.simulate import SimulationSettings, simulate_session

IMUS = ("upper_arm", "forearm")
ESTIMATED = AnalysisSettings(sensor_position=SensorPositionSettings(use="estimated"))
DECLARED = AnalysisSettings(sensor_position=SensorPositionSettings(use="declared"))


# ------------------------------------------------------------------------------------------ exact data
def test_the_elbows_position_from_both_accelerometers_is_exact_on_exact_data():
    """f_um + K_um o_um = R_um←fm (f_fm + K_fm o_fm), K = [α×] + [ω×]²: readings made to satisfy it for known
    offsets (rates linear in time, so the derivative the estimate takes is exact) give the offsets back."""
    rng = np.random.default_rng(9)
    t = np.arange(400) * 1e-3
    w = rng.normal(0.0, 20.0, (1, 2, 3)) + rng.normal(0.0, 400.0, (1, 2, 3)) * t[:, None, None]
    alpha = np.gradient(w, t, axis=0)
    R12 = Rotation.random(400, random_state=10).as_matrix()
    o = np.array([[-0.045, -0.01, -0.13], [0.0, -0.035, 0.17]])
    K = [skew(alpha[:, j]) + skew(w[:, j]) @ skew(w[:, j]) for j in range(2)]
    f_fm = rng.normal(0.0, 30.0, (400, 3))
    f_um = np.einsum("nij,nj->ni", R12, f_fm + K[1] @ o[1]) - K[0] @ o[0]
    est, cov = elbow_from_sensors(t, w, np.stack([f_um, f_fm], axis=1), R12, np.ones(400, dtype=bool))
    np.testing.assert_allclose(est, o, atol=1e-9)
    assert np.all(np.abs(cov) < 1e-12)


def test_a_motion_without_rotation_does_not_determine_the_elbow():
    t = np.arange(100) * 1e-3
    est, cov = elbow_from_sensors(t, np.zeros((100, 2, 3)), np.ones((100, 2, 3)), np.tile(np.eye(3), (100, 1, 1)),
                                  np.ones(100, dtype=bool))
    assert np.isnan(est).all() and np.isnan(cov).all()


def test_the_rate_derivative_is_exact_on_a_sixth_degree_polynomial_and_flat_where_throws_have_content():
    """Degree 6 over ≥ 7 samples: exact on polynomials up to degree 6; at 0.15 × the sample rate (15 Hz at
    100 Hz: a throw's content) a sinusoid's derivative within 1 % — a central difference loses 14 % there
    (sin x / x at x = 0.3π)."""
    t = np.arange(200) / 250.0
    x = 3.0 * t**6 - 2.0 * t**3 + t
    np.testing.assert_allclose(rate_derivative(t, x), 18.0 * t**5 - 6.0 * t**2 + 1.0, atol=1e-8)
    fs = 100.0
    t = np.arange(400) / fs
    f = 0.15 * fs
    d = rate_derivative(t, np.sin(2 * np.pi * f * t))[20:-20]
    true = 2 * np.pi * f * np.cos(2 * np.pi * f * t)[20:-20]
    assert np.max(np.abs(d)) == pytest.approx(np.max(np.abs(true)), rel=0.01)
    central = np.gradient(np.sin(2 * np.pi * f * t), t)[20:-20]
    assert np.max(np.abs(central)) < 0.87 * np.max(np.abs(true))


def test_the_rate_derivative_falls_back_to_a_central_difference_on_a_non_uniform_clock():
    t = np.cumsum(np.r_[0.0, np.full(50, 1e-3), [3e-3], np.full(50, 1e-3)])
    x = np.sin(7 * t)
    np.testing.assert_array_equal(rate_derivative(t, x), np.gradient(x, t))


# ------------------------------------------------------------------------------------------------ pooling
def _synthetic(o_true: np.ndarray, n: int, noise_m: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    o = o_true[None] + rng.normal(0.0, noise_m, (n, 2, 3))
    cov = np.tile((noise_m**2 * np.eye(3))[None, None], (n, 2, 1, 1))
    return o, cov


O_TRUE = np.array([[-0.04, 0.01, -0.12], [0.005, -0.03, 0.15]])
A = {"upper_arm": Rotation.from_rotvec([0.3, -1.0, 0.2]).as_matrix(), "forearm": Rotation.from_rotvec([2.0, 0.1, 0.0]).as_matrix()}
L = {"upper_arm": 0.3, "forearm": 0.26}
DEFAULT = {"upper_arm": np.array([0.0, 0.0, -0.165]), "forearm": np.array([0.0, 0.0, -0.182])}


def _truth_positions() -> dict[str, np.ndarray]:
    return {"upper_arm": np.array([0.0, 0.0, -0.3]) - A["upper_arm"] @ O_TRUE[0], "forearm": -A["forearm"] @ O_TRUE[1]}


def test_pooled_positions_follow_the_mount_into_the_segment_frame_and_ignore_an_outlier():
    o, cov = _synthetic(O_TRUE, 12, 0.001)
    o[3, 1] += 0.2                 # one throw's estimate far off (a sensor bumped mid-throw)
    out = sensor_positions(o, cov, A, L, {"upper_arm": None, "forearm": None}, DEFAULT)
    truth = _truth_positions()
    for imu in IMUS:
        p = out[imu]
        assert p.source == "estimated"
        np.testing.assert_allclose(p.position_m, truth[imu], atol=0.0015)
        assert p.n_throws == (11 if imu == "forearm" else 12)
        assert np.all(p.se_m < 0.001) and np.all(p.se_m > 0.0)
        # a throw with another mount (re-aligned after a slip) gets the pooled o through its own mount
        R = Rotation.from_rotvec([0.0, 0.0, 0.3]).as_matrix() @ A[imu]
        np.testing.assert_allclose(p.in_segment(R, L[imu], imu),
                                   Rotation.from_rotvec([0.0, 0.0, 0.3]).as_matrix() @ (truth[imu] - (
                                       np.array([0, 0, -0.3]) if imu == "upper_arm" else 0)) +
                                   (np.array([0, 0, -0.3]) if imu == "upper_arm" else 0), atol=0.002)


def test_declared_positions_are_used_and_compared_with_the_estimate():
    o, cov = _synthetic(O_TRUE, 8, 0.001)
    truth = _truth_positions()
    declared = {"upper_arm": truth["upper_arm"] + [0.005, 0.0, 0.0],      # 5 mm off: within the tolerance
                "forearm": truth["forearm"] + [0.04, 0.0, 0.0]}           # 4 cm off (declared on the axis)
    out = sensor_positions(o, cov, A, L, declared, DEFAULT)
    assert [out[i].source for i in IMUS] == ["declared", "declared"]
    np.testing.assert_array_equal(out["forearm"].position_m, declared["forearm"])
    assert not out["upper_arm"].disagrees and out["forearm"].disagrees
    assert out["forearm"].difference_m == pytest.approx(0.04, abs=0.002)
    est = sensor_positions(o, cov, A, L, declared, DEFAULT, SensorPositionSettings(use="estimated"))
    assert [est[i].source for i in IMUS] == ["estimated", "estimated"]
    np.testing.assert_allclose(est["forearm"].position_m, truth["forearm"], atol=0.0015)


def test_no_usable_throw_gives_the_declared_or_the_default_position():
    nan = np.full((3, 2, 3), np.nan), np.full((3, 2, 3, 3), np.nan)
    out = sensor_positions(*nan, A, L, {"upper_arm": np.array([0.04, 0.0, -0.15]), "forearm": None}, DEFAULT)
    assert out["upper_arm"].source == "declared" and out["forearm"].source == "default"
    np.testing.assert_array_equal(out["forearm"].position_m, DEFAULT["forearm"])
    assert out["forearm"].estimate_m is None and out["forearm"].n_throws == 0
    # too uncertain an estimate (a centimetre of scatter per throw, two throws) is not used either
    o, cov = _synthetic(O_TRUE, 2, 0.03)
    assert sensor_positions(o, cov, A, L, {"upper_arm": None, "forearm": None}, DEFAULT)["forearm"].source == "default"


def test_throws_with_clipped_samples_are_a_fallback_only():
    o, cov = _synthetic(O_TRUE, 4, 0.001)
    clipped, ccov = _synthetic(O_TRUE + 0.01, 4, 0.001, seed=1)
    out = sensor_positions(o, cov, A, L, {"upper_arm": None, "forearm": None}, DEFAULT,
                           elbow_clipped_imu_m=clipped, elbow_clipped_cov_m2=ccov)
    assert not out["forearm"].from_clipped
    np.testing.assert_allclose(out["forearm"].elbow_imu_m, O_TRUE[1], atol=0.0015)
    none = np.full_like(o, np.nan), np.full_like(cov, np.nan)
    out = sensor_positions(*none, A, L, {"upper_arm": None, "forearm": None}, DEFAULT,
                           elbow_clipped_imu_m=clipped, elbow_clipped_cov_m2=ccov)
    assert out["forearm"].from_clipped and out["forearm"].source == "estimated"


# ------------------------------------------------------------------------------------------ the simulator
@functools.lru_cache(maxsize=None)
def _session(fs_hz: float, seed: int, placement: str, handedness: str = "right"):
    return simulate_session(SimulationSettings(fs_hz=fs_hz, n_throws=3, seed=seed, sensor_placement=placement,
                                               handedness=handedness))


def _on_axis(athlete):
    """The athlete with both sensors declared at the population defaults (on the segment axes)."""
    ua, fa = athlete.upper_arm, athlete.forearm
    return replace(athlete, upper_arm=replace(ua, sensor_position_m=np.array([0.0, 0.0, -0.55 * ua.length_m])),
                   forearm=replace(fa, sensor_position_m=np.array([0.0, 0.0, -0.70 * fa.length_m])))


def _load_errors(result, sim) -> dict[str, float]:
    d = session_to_dict(result)
    scores = [score_throw(e, t) for e, t in match_throws(d["throws"], sim.truth["throws"])]
    assert len(scores) == len(sim.truth["throws"])
    return {k: max(abs(s.load_peak_error[k]) for s in scores) for k in LOADS}


# (fs, seed, placement, handedness, position bound m)
CASES = [(1000.0, 101, "random", "right", 0.002), (1000.0, 102, "random", "right", 0.002),
         (1000.0, 103, "wrist", "right", 0.002), (1000.0, 104, "random", "left", 0.002),
         (250.0, 105, "random", "right", 0.002)]


@pytest.mark.parametrize("fs,seed,placement,handedness,bound_m", CASES)
def test_positions_estimated_from_the_throws_match_the_truth_and_fix_the_loads(fs, seed, placement, handedness,
                                                                                bound_m):
    """Sensors anywhere on the skin (or the forearm's at the wrist), declared on the segment axes at the
    defaults: analysed with the estimate, every position within 2 mm per component and the load peaks within
    5 % of what the truth's positions give (at 1 kHz, the truth; 250 Hz: the same filter error); analysed
    with the wrong declaration they are off by much more, and the throws say so."""
    sim = _session(fs, seed, placement, handedness)
    res = analyze_session(sim.recording, _on_axis(sim.athlete), ESTIMATED)
    for imu in IMUS:
        p = res.sensor_positions[imu]
        true = getattr(sim.athlete, imu).sensor_position_m
        assert p.source == "estimated" and p.n_throws == 3
        np.testing.assert_allclose(p.estimate_m, true, atol=bound_m)
        assert p.disagrees                                   # the on-axis declaration is centimetres off
    est = _load_errors(res, sim)
    ref = _load_errors(analyze_session(sim.recording, sim.athlete), sim)
    for k in LOADS:
        assert est[k] <= ref[k] + 0.05, (k, est, ref)
    if fs == 1000.0:
        assert max(est.values()) < 0.05
    assert all(th.quality.verdict == "ok" for th in res.throws), [th.quality.reasons for th in res.throws]
    assert all(any("measured from the throws" in i for i in th.quality.info) for th in res.throws)
    wrong = analyze_session(sim.recording, _on_axis(sim.athlete), DECLARED)
    assert max(_load_errors(wrong, sim).values()) > 0.15
    assert all(th.quality.verdict != "ok" and any("declared position" in r for r in th.quality.reasons)
               for th in wrong.throws)
    assert any("declared position" in w and "declared one is used" in w for w in wrong.warnings)


def test_true_declared_positions_agree_with_the_estimate_no_warning():
    sim = _session(1000.0, 101, "random")
    res = analyze_session(sim.recording, sim.athlete)
    for imu in IMUS:
        p = res.sensor_positions[imu]
        assert p.source == "declared" and not p.disagrees and p.difference_m < 0.002
    assert not any("position" in w for w in res.warnings)
    assert all(th.quality.verdict == "ok" for th in res.throws)


def test_without_the_mount_pass_the_declared_position_is_used_and_a_default_is_warned_about():
    sim = _session(1000.0, 101, "random")
    res = analyze_session(sim.recording, sim.athlete, replace(ESTIMATED, check_mount=False))
    assert {p.source for p in res.sensor_positions.values()} == {"declared"}
    assert all(p.estimate_m is None for p in res.sensor_positions.values())


def main() -> None:
    import argparse
    ap = argparse.ArgumentParser(description="sensor positions from the data against the simulator's truth")
    ap.add_argument("--seeds", type=int, default=4)
    args = ap.parse_args()
    print(f"{'fs':>6} {'placement':<8} {'pos err mm':>10} {'max load err % (est)':>21} {'(truth pos)':>12} "
          f"{'(defaults)':>11}")
    for fs in (1000.0, 250.0, 100.0):
        for placement in ("random", "wrist"):
            pos, est, ref, dflt = [], [], [], []
            for seed in range(args.seeds):
                sim = simulate_session(SimulationSettings(fs_hz=fs, n_throws=4, seed=500 + seed,
                                                          sensor_placement=placement))
                res = analyze_session(sim.recording, _on_axis(sim.athlete), ESTIMATED)
                pos.append(max(float(np.max(np.abs(res.sensor_positions[i].estimate_m -
                                                   getattr(sim.athlete, i).sensor_position_m))) for i in IMUS))
                est.append(max(_load_errors(res, sim).values()))
                ref.append(max(_load_errors(analyze_session(sim.recording, sim.athlete), sim).values()))
                dflt.append(max(_load_errors(analyze_session(sim.recording, _on_axis(sim.athlete), DECLARED),
                                             sim).values()))
            print(f"{fs:6.0f} {placement:<8} {1000 * max(pos):10.2f} {100 * max(est):21.1f} {100 * max(ref):12.1f} "
                  f"{100 * max(dflt):11.1f}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
