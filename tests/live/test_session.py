"""Online analysis: a simulated session streamed line by line (through the protocol parser, in chunks) yields
each throw once, as soon as its after-still is long enough, with the numbers of the offline analysis."""

from __future__ import annotations

import pytest

from throwlab.live.protocol import LineParser, recording_to_lines
from throwlab.live.session import LiveAnalyzer
from throwlab.motion.pipeline import analyze_session
from throwlab.motion.simulate import SimulationSettings, simulate_session


@pytest.mark.parametrize("handedness", ["right", "left"])
def test_streamed_session_gives_the_offline_throws(handedness):
    sim = simulate_session(SimulationSettings(fs_hz=250.0, n_throws=3, seed=95, handedness=handedness))
    offline = analyze_session(sim.recording, sim.athlete)
    parser, live = LineParser(), LiveAnalyzer(sim.athlete)
    stream = b"".join(recording_to_lines(sim.recording.upper_arm, sim.recording.forearm))
    seen_at = []
    for i in range(0, len(stream), 8192):  # ~40 samples of both sensors per chunk
        for th in live.feed(parser.feed(stream[i:i + 8192])):
            seen_at.append((th, live.recording().t_s[-1]))
    assert parser.stats.n_malformed == 0
    assert len(live.throws) == len(offline.throws) == 3
    for (th, when), ref in zip(seen_at, offline.throws):
        # the still thresholds adapt to the data seen so far: window edges may move by a sample or two
        assert abs(th.start_s - ref.start_s) <= 2 / 250 and abs(th.end_s - ref.end_s) <= 2 / 250
        for key in ("elbow_varus_torque_nm", "upper_arm_internal_rotation_dps", "shoulder_force_n"):
            assert th.peaks[key].value == pytest.approx(ref.peaks[key].value, rel=0.01), key
        # reported within about a second of data after the throw's window ends (the after-still must be seen)
        assert when - th.end_s < 1.0
