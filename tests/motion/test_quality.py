"""Data quality: drops and clipping are found where the simulator put them, nothing is flagged on clean
data, and a throw whose acceleration phase is broken says so (never a confident number from broken data)."""

from __future__ import annotations

import numpy as np
import pytest

from throwlab.motion.pipeline import analyze_session
from throwlab.motion.clipping import clipped_mask
from throwlab.motion.simulate import SensorSpec, SimulationSettings, simulate_session


@pytest.mark.parametrize("fs", [250.0, 1000.0, 2000.0])
def test_clean_sessions_are_ok(fs):
    sim = simulate_session(SimulationSettings(fs_hz=fs, n_throws=2, seed=51))
    res = analyze_session(sim.recording, sim.athlete)
    assert [th.quality.verdict for th in res.throws] == ["ok", "ok"]
    assert all(not th.quality.clipped_runs_s and th.quality.dropped_samples == 0 for th in res.throws)


def test_drops_are_found_where_the_simulator_put_them():
    sim = simulate_session(SimulationSettings(fs_hz=1000.0, n_throws=2, seed=52, drop_bursts=10))
    res = analyze_session(sim.recording, sim.athlete)
    for th, tr in zip(res.throws, sim.truth["throws"]):
        truth_drops = np.asarray(tr["quality"]["dropped_s"])
        found = [(a, d) for a, d in th.quality.gaps_s]
        # every dropped sample of the truth window lies inside a found gap
        for t in truth_drops:
            assert any(a < t < a + d for a, d in found), t
        inside = [(a, d) for a, d in found if tr["start_s"] <= a <= tr["end_s"]]
        assert sum(round(d * 1000) - 1 for _, d in inside) == len(truth_drops)


@pytest.mark.parametrize("fs, verdict", [(1000.0, "warn"), (250.0, "bad")])
def test_drops_in_the_acceleration_phase(fs, verdict):
    """3 lost samples in the acceleration phase: bridged at 1 kHz (4 ms, peaks within 1 %), not at 250 Hz
    (16 ms: the elbow varus peak is off by ~15 %), where the throw is marked bad."""
    sim = simulate_session(SimulationSettings(fs_hz=fs, n_throws=1, seed=53, drop_in_acceleration=True))
    th = analyze_session(sim.recording, sim.athlete).throws[0]
    assert th.quality.dropped_in_acceleration
    assert th.quality.verdict == verdict
    assert any("missing" in r for r in th.quality.reasons)


def test_clipping_is_found_where_the_simulator_clipped():
    gyro = SensorSpec(range=2500.0, noise_density=0.005, bias_sd=0.5, bias_walk=0.002)
    sim = simulate_session(SimulationSettings(fs_hz=1000.0, n_throws=1, seed=54, gyro=gyro))
    th = analyze_session(sim.recording, sim.athlete).throws[0]
    truth = np.asarray(sim.truth["throws"][0]["quality"]["clipped_s"])
    assert truth.size > 0
    runs = [r for rs in th.quality.clipped_runs_s.values() for r in rs]
    # never "ok": recovered runs warn (with the recovered peak), unrecoverable ones in the acceleration phase are bad
    assert th.quality.verdict in ("warn", "bad") and any("range" in r for r in th.quality.reasons)
    if th.quality.verdict == "warn":
        assert any("recovered" in r for r in th.quality.reasons) and not th.quality.unreliable
    # the found runs cover the truth's clipped samples, to within a sample at each end
    covered = [any(a - 1.5e-3 <= t <= b + 1.5e-3 for a, b in runs) for t in truth]
    assert np.mean(covered) > 0.95


def test_a_quantised_smooth_peak_is_not_clipping():
    t = np.linspace(-1, 1, 2001)
    x = np.round(np.stack([3000 * np.exp(-t**2 / 0.01), 0 * t, 0 * t], axis=1) / 0.122) * 0.122
    x[1000:1003, 0] = x[1000, 0]  # the top value repeated 3 times by quantisation
    assert not clipped_mask(x, None, "gyroscope").any()
    x[990:1011, 0] = x[990, 0]   # cut flat: clipped
    assert clipped_mask(x, None, "gyroscope")[995]
