"""Shared fixtures: simulated sessions (made once per test run) and scoring helpers."""

from __future__ import annotations

import numpy as np
import pytest

from throwlab.motion.pipeline import analyze_session
from throwlab.motion.simulate import SimulationSettings, simulate_session


def nrmse(estimate: np.ndarray, truth: np.ndarray) -> float:
    """Normalised RMSE: RMS error over the truth's range (seed eq. 54 with its missing 1/n, ERRATA)."""
    return float(np.sqrt(np.mean((estimate - truth) ** 2)) / (truth.max() - truth.min()))


def peak_error(estimate: np.ndarray, truth: np.ndarray) -> float:
    """Relative error of the maximum (seed eq. 55)."""
    return float((estimate.max() - truth.max()) / truth.max())


def on_common_times(t_est: np.ndarray, t_truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices into both arrays of the samples they share (same clock: times equal to 1 µs)."""
    _, ia, ib = np.intersect1d(np.round(t_est, 6), np.round(t_truth, 6), return_indices=True)
    return ia, ib


CASES = {
    "1kHz": SimulationSettings(fs_hz=1000.0, n_throws=3, seed=11),
    "250Hz": SimulationSettings(fs_hz=250.0, n_throws=3, seed=12),
    "left_1kHz": SimulationSettings(fs_hz=1000.0, n_throws=2, seed=13, handedness="left"),
    "nomag_1kHz": SimulationSettings(fs_hz=1000.0, n_throws=2, seed=14, with_mag=False),
}


@pytest.fixture(scope="session")
def analysed():
    """Per case name: (SimulatedSession, SessionResult); computed lazily, once."""
    cache: dict = {}

    def get(name: str):
        if name not in cache:
            sim = simulate_session(CASES[name])
            cache[name] = (sim, analyze_session(sim.recording, sim.athlete))
        return cache[name]

    return get
