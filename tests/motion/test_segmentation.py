"""Protocol detection: throws found, everything else is not; a recording without the protocol is refused
with a message that says what is missing."""

from __future__ import annotations

import numpy as np
import pytest

from throwlab.motion.errors import AnalysisError
from throwlab.motion.pipeline import analyze_session
from throwlab.motion.recording import ArmRecording, ImuRecording
from throwlab.motion.segmentation import session_layout
from throwlab.motion.simulate import SimulationSettings, simulate_session


def _cut(rec: ArmRecording, i0: int, i1: int | None = None) -> ArmRecording:
    return ArmRecording(rec.upper_arm.slice(i0, i1 or rec.upper_arm.n_samples),
                        rec.forearm.slice(i0, i1 or rec.forearm.n_samples))


@pytest.fixture(scope="module")
def sim():
    return simulate_session(SimulationSettings(fs_hz=500.0, n_throws=2, seed=31))


def test_moves_between_postures_and_alignment_reps_are_not_throws(sim):
    layout = session_layout(sim.recording)
    assert len(layout.throws) == 2
    fs = 500.0
    for w, plan in zip(layout.throws, sim.plans):
        assert abs(w.i0 / fs - plan.start_s) < 0.2 and abs(w.i1 / fs - plan.end_s) < 0.2
    # the reps lie between the neutral stand and the first throw's set position
    assert layout.reps.i1 < layout.throws[0].i0


def test_a_session_without_the_neutral_stand_is_refused(sim):
    cut = _cut(sim.recording, int(4.6 * 500))  # starts in the middle of the alignment repetitions
    with pytest.raises(AnalysisError, match="no alignment"):
        analyze_session(cut, sim.athlete)


def test_a_session_without_the_repetitions_is_refused(sim):
    rec = sim.recording
    keep = np.r_[0:int(3.9 * 500), int(14.5 * 500):rec.upper_arm.n_samples]  # stand, then straight on
    def pick(imu: ImuRecording) -> ImuRecording:
        t = np.arange(keep.size) / 500.0
        return ImuRecording(t, imu.gyr_rps[keep], imu.acc_mps2[keep], imu.mag_ut[keep])
    with pytest.raises(AnalysisError, match="repetitions"):
        analyze_session(ArmRecording(pick(rec.upper_arm), pick(rec.forearm)), sim.athlete)


def test_alignment_only_session_has_no_throws_and_says_so():
    sim0 = simulate_session(SimulationSettings(fs_hz=250.0, n_throws=0, seed=5))
    res = analyze_session(sim0.recording, sim0.athlete)
    assert res.throws == ()
    assert any("no throws found" in w for w in res.warnings)


def test_too_low_a_sample_rate_is_refused(sim):
    rec = sim.recording
    slow = ArmRecording(*(ImuRecording(i.t_s[::20], i.gyr_rps[::20], i.acc_mps2[::20], i.mag_ut[::20])
                          for i in (rec.upper_arm, rec.forearm)))
    with pytest.raises(AnalysisError, match="sample rate"):
        analyze_session(slow, sim.athlete)


def test_the_input_arrays_are_not_modified(sim):
    before = sim.recording.forearm.gyr_rps.copy()
    analyze_session(sim.recording, sim.athlete)
    np.testing.assert_array_equal(sim.recording.forearm.gyr_rps, before)
