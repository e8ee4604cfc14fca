"""A later recording of the same setup without its own alignment trial reuses the earlier alignment (issue #4's
sensor setups of the day): it finds the same throws with the same numbers; without a magnetometer it is
refused with a message that says why."""

from __future__ import annotations

import numpy as np
import pytest

from throwlab.motion.errors import AnalysisError
from throwlab.motion.pipeline import PriorAlignment, analyze_session
from throwlab.motion.recording import ArmRecording, ImuRecording
from throwlab.motion.simulate import SimulationSettings, simulate_session


def _after_alignment(sim, cut_s: float) -> ArmRecording:
    def cut(r: ImuRecording) -> ImuRecording:
        i = int(np.searchsorted(r.t_s, cut_s))
        return ImuRecording(r.t_s[i:], r.gyr_rps[i:], r.acc_mps2[i:], None if r.mag_ut is None else r.mag_ut[i:])
    return ArmRecording(cut(sim.recording.upper_arm), cut(sim.recording.forearm))


@pytest.mark.parametrize("handedness", ["right", "left"])
def test_a_recording_without_the_trial_reuses_the_setups_alignment(handedness):
    sim = simulate_session(SimulationSettings(fs_hz=500.0, n_throws=2, seed=91, handedness=handedness))
    first = analyze_session(sim.recording, sim.athlete)
    assert first.alignment_source == "alignment trial"
    later = _after_alignment(sim, first.throws[0].start_s - 1.0)  # starts in the first throw's set position
    with pytest.raises(AnalysisError, match="alignment"):
        analyze_session(later, sim.athlete)
    reused = analyze_session(later, sim.athlete, prior=PriorAlignment.of(first))
    assert reused.alignment_source == "reused"
    assert any("reused" in w for w in reused.warnings)
    assert len(reused.throws) == len(first.throws)
    for a, b in zip(first.throws, reused.throws):
        for key in ("elbow_varus_torque_nm", "upper_arm_internal_rotation_dps", "elbow_extension_dps"):
            assert b.peaks[key].value == pytest.approx(a.peaks[key].value, rel=0.01), key
        assert b.quality.heading_source == "magnetometer"


def test_reuse_needs_a_magnetometer():
    sim = simulate_session(SimulationSettings(fs_hz=500.0, n_throws=1, seed=92, with_mag=False))
    first = analyze_session(sim.recording, sim.athlete)
    later = _after_alignment(sim, first.throws[0].start_s - 1.0)
    with pytest.raises(AnalysisError, match="magnetometer"):
        analyze_session(later, sim.athlete, prior=PriorAlignment.of(first))
