"""Shared fixtures: simulated sessions, made and analysed once per test run."""

from __future__ import annotations

import pytest

from throwlab.motion.pipeline import analyze_session
from throwlab.motion.simulate import SimulationSettings, simulate_session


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
