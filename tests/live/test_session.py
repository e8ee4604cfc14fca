"""Online analysis: a simulated session streamed line by line (through the protocol parser, in chunks of about
20 ms of data, as a device delivers them) yields each throw once, as soon as its after-still is long enough,
with the numbers of the offline analysis; the work per check stays bounded by the tail; the live pose follows
the simulator's true arm."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from throwlab.live.protocol import LineParser, recording_to_lines
from throwlab.live.session import READY, WAITING, WAITING_OR_SETUP, LiveAnalyzer, LiveSettings
from throwlab.motion.pipeline import AnalysisSettings, PriorAlignment, analyze_session
from throwlab.motion.recording import ArmRecording
from throwlab.motion.sensor_position import SensorPositionSettings
from throwlab.motion.simulate import SimulationSettings, simulate_session

PEAK_KEYS = ("elbow_varus_torque_nm", "shoulder_internal_rotation_torque_nm", "upper_arm_internal_rotation_dps",
             "elbow_extension_dps", "forearm_pronation_dps", "shoulder_force_n")


def stream_of(rec: ArmRecording) -> bytes:
    return b"".join(recording_to_lines(rec.upper_arm, rec.forearm))


def feed_all(live: LiveAnalyzer, stream: bytes, seconds: float, per_chunk_s: float = 0.02, on_chunk=None):
    """Feed ``stream`` in chunks of about ``per_chunk_s`` of data; returns [(throw, data time when seen)]."""
    parser, seen = LineParser(), []
    chunk = max(256, int(len(stream) * per_chunk_s / seconds))
    for i in range(0, len(stream), chunk):
        for th in live.feed(parser.feed(stream[i:i + chunk])):
            seen.append((th, float(live.recording().t_s[-1])))
        if on_chunk is not None:
            on_chunk(live)
    assert parser.stats.n_malformed == 0
    return seen


def assert_same_throws(seen, offline, fs: float) -> None:
    assert [th.index for th, _ in seen] == [ref.index for ref in offline.throws] == list(range(len(offline.throws)))
    for (th, when), ref in zip(seen, offline.throws):
        # the still thresholds adapt to the data seen so far: window edges may move by a sample or two
        assert abs(th.start_s - ref.start_s) <= 2.01 / fs and abs(th.end_s - ref.end_s) <= 2.01 / fs
        for key in PEAK_KEYS:
            assert th.peaks[key].value == pytest.approx(ref.peaks[key].value, rel=0.01), key
            assert abs(th.peaks[key].time_s - ref.peaks[key].time_s) <= 2.01 / fs, key
        assert th.quality.verdict == ref.quality.verdict
        assert th.quality.heading_source == ref.quality.heading_source
        # reported within about a second of data after the throw's window ends (the after-still must be seen)
        assert when - th.end_s < 1.0


@pytest.mark.parametrize("fs,handedness,with_mag", [(250.0, "right", True), (250.0, "left", False),
                                                     (1000.0, "right", False)])
def test_streamed_session_gives_the_offline_throws(fs, handedness, with_mag):
    sim = simulate_session(SimulationSettings(fs_hz=fs, n_throws=3, seed=95, handedness=handedness,
                                              with_mag=with_mag))
    offline = analyze_session(sim.recording, sim.athlete)
    live = LiveAnalyzer(sim.athlete)
    tails = []
    seen = feed_all(live, stream_of(sim.recording), float(sim.recording.t_s[-1]),
                    on_chunk=lambda a: a.status == READY and tails.append(a.n_samples - a._tail0))
    assert len(offline.throws) == 3
    assert_same_throws(seen, offline, fs)
    assert live.status == READY and live.alignment is not None
    assert set(live.alignment) == {"upper_arm", "forearm"}
    # bounded work: the tail analysed never holds more than one throw cycle (the sim's cycles are < 15 s)
    assert max(tails) < 15 * fs


def test_the_throws_do_not_depend_on_how_the_stream_is_batched():
    """A server that falls behind hands the analyzer large batches: one may end a throw and already hold the
    next throw's fast motion (that throw was lost once — CI, two live sessions on two cores). Any batching, up
    to the whole session in one batch, gives the offline throws."""
    sim = simulate_session(SimulationSettings(fs_hz=250.0, n_throws=3, seed=41))
    offline = analyze_session(sim.recording, sim.athlete)
    stream, seconds = stream_of(sim.recording), float(sim.recording.t_s[-1])
    assert len(offline.throws) == 3
    for per_chunk_s in (0.5, 2.0, 5.0, 8.0, 11.0, 14.0, 17.0, 2 * seconds):
        seen = feed_all(LiveAnalyzer(sim.athlete), stream, seconds, per_chunk_s=per_chunk_s)
        assert [th.index for th, _ in seen] == [0, 1, 2], per_chunk_s
        for (th, _), ref in zip(seen, offline.throws):
            assert abs(th.start_s - ref.start_s) <= 2.01 / 250.0 and abs(th.end_s - ref.end_s) <= 2.01 / 250.0
            assert th.peaks["elbow_varus_torque_nm"].value == pytest.approx(
                ref.peaks["elbow_varus_torque_nm"].value, rel=0.01)


def test_live_pose_follows_the_true_arm():
    sim = simulate_session(SimulationSettings(fs_hz=500.0, n_throws=2, seed=7))
    live = LiveAnalyzer(sim.athlete)
    errors, poses = [], []

    def check(a: LiveAnalyzer) -> None:
        p = a.pose()
        if p is None:
            assert a.status == WAITING
            return
        poses.append(p)
        for tr in sim.truth["throws"]:
            ts = np.asarray(tr["time_s"])
            if ts[0] <= p.t_s <= ts[-1]:
                k = int(np.argmin(np.abs(ts - p.t_s)))
                traj = {j: np.asarray(tr["trajectory_m"][j])[k] for j in ("shoulder", "elbow", "wrist")}
                for true, est in ((traj["elbow"] - traj["shoulder"], p.p_elbow_g),
                                  (traj["wrist"] - traj["elbow"], p.p_wrist_g - p.p_elbow_g)):
                    cos = true @ est / np.linalg.norm(true) / np.linalg.norm(est)
                    errors.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))

    feed_all(live, stream_of(sim.recording), float(sim.recording.t_s[-1]), on_chunk=check)
    assert len(errors) > 50 and any(p.moving for p in poses) and not poses[-1].moving
    assert max(errors) < 2.0  # degrees, segment directions during the throws
    p = poses[-1]
    assert np.linalg.norm(p.p_elbow_g) == pytest.approx(sim.athlete.upper_arm.length_m)
    assert np.allclose(p.R_g_um @ p.R_g_um.T, np.eye(3), atol=1e-9)


def test_reused_alignment_without_a_trial():
    """A later session of the day (same setup) starts with throws: the earlier alignment is taken once a fast
    motion is seen, and the throws match the offline analysis with the same prior."""
    sim = simulate_session(SimulationSettings(fs_hz=250.0, n_throws=3, seed=21))
    first = analyze_session(sim.recording, sim.athlete)
    prior = PriorAlignment.of(first)
    rec = sim.recording
    i0 = int(np.searchsorted(rec.t_s, first.throws[0].start_s - 1.5))   # in the still before the first throw
    later = ArmRecording(rec.upper_arm.slice(i0, rec.upper_arm.n_samples), rec.forearm.slice(i0, rec.forearm.n_samples))
    offline = analyze_session(later, sim.athlete, prior=prior)
    live = LiveAnalyzer(sim.athlete, prior=prior)
    assert live.status == WAITING_OR_SETUP  # the first fast motion decides: a trial, or the setup's alignment
    seen = feed_all(live, stream_of(later), float(later.t_s[-1] - later.t_s[0]))
    assert len(offline.throws) == 3 and live.alignment["upper_arm"]["source"] == "reused"
    assert_same_throws(seen, offline, 250.0)


def test_a_long_pause_moves_the_tail_and_later_throws_are_still_found():
    """Past max_tail_s without a throw the tail is moved to its latest still; nothing is missed."""
    sim = simulate_session(SimulationSettings(fs_hz=250.0, n_throws=3, seed=95))
    offline = analyze_session(sim.recording, sim.athlete)
    live = LiveAnalyzer(sim.athlete, LiveSettings(max_tail_s=3.0))
    moved = []
    seen = feed_all(live, stream_of(sim.recording), float(sim.recording.t_s[-1]),
                    on_chunk=lambda a: moved.append(a._tail0))
    assert len(set(moved)) > 1 + len(offline.throws)  # moved between throws too, not only after each
    assert_same_throws(seen, offline, 250.0)


def test_no_alignment_trial_and_no_prior_waits_and_says_why():
    sim = simulate_session(SimulationSettings(fs_hz=250.0, n_throws=2, seed=3))
    rec = sim.recording
    first = analyze_session(rec, sim.athlete)
    i0 = int(np.searchsorted(rec.t_s, first.throws[0].start_s - 1.5))
    later = ArmRecording(rec.upper_arm.slice(i0, rec.upper_arm.n_samples), rec.forearm.slice(i0, rec.forearm.n_samples))
    live = LiveAnalyzer(sim.athlete)
    seen = feed_all(live, stream_of(later), float(later.t_s[-1] - later.t_s[0]))
    assert seen == [] and live.status == WAITING and live.pose() is None
    assert "alignment" in live.last_error


def test_a_calibration_is_applied_to_the_stream_as_to_the_stored_bundle(tmp_path):
    """Uncalibrated sensors with their calibration: the live throws equal the calibrated bundle's."""
    from throwlab.cli import uncalibrated
    from throwlab.formats.bundle import LIVE_STREAM_FILE, load_bundle
    from throwlab.formats.calibration_json import parse_bundle_calibration

    sim = simulate_session(SimulationSettings(fs_hz=250.0, n_throws=2, seed=17))
    raw, cal_text = uncalibrated(sim.recording, 3)
    (tmp_path / LIVE_STREAM_FILE).write_bytes(stream_of(raw))
    (tmp_path / "calibration.json").write_text(cal_text)
    bundle = load_bundle(tmp_path)
    assert bundle.calibrated == ("forearm", "upper_arm")
    offline = analyze_session(bundle.recording, sim.athlete)
    live = LiveAnalyzer(sim.athlete, calibration=parse_bundle_calibration(cal_text.encode()))
    seen = feed_all(live, stream_of(raw), float(raw.t_s[-1]))
    assert len(offline.throws) == 2
    assert_same_throws(seen, offline, 250.0)
    uncal = feed_all(LiveAnalyzer(sim.athlete), stream_of(raw), float(raw.t_s[-1]))
    assert any(abs(a.peaks["elbow_extension_dps"].value / b.peaks["elbow_extension_dps"].value - 1) > 0.01
               for (a, _), b in zip(uncal, offline.throws))  # without it the numbers differ


def test_live_throws_measure_the_sensor_positions_as_the_offline_analysis():
    """Sensors off the segment axes, declared on them: each live throw (its tail analysed with the trial's
    alignment and start attitudes) measures the positions from its own accelerations, as the offline analysis
    does from all throws — the same loads, the same verdicts."""
    sim = simulate_session(SimulationSettings(fs_hz=250.0, n_throws=2, seed=96, sensor_placement="random"))
    ua, fa = sim.athlete.upper_arm, sim.athlete.forearm
    wrong = replace(sim.athlete, upper_arm=replace(ua, sensor_position_m=np.array([0.0, 0.0, -0.55 * ua.length_m])),
                    forearm=replace(fa, sensor_position_m=np.array([0.0, 0.0, -0.7 * fa.length_m])))
    settings = AnalysisSettings(sensor_position=SensorPositionSettings(use="estimated"))
    offline = analyze_session(sim.recording, wrong, settings)
    assert {p.source for p in offline.sensor_positions.values()} == {"estimated"}
    seen = feed_all(LiveAnalyzer(wrong, LiveSettings(analysis=settings)), stream_of(sim.recording),
                    float(sim.recording.t_s[-1]))
    assert_same_throws(seen, offline, 250.0)
    for th, _ in seen:
        assert any("measured from the throws" in i for i in th.quality.info)
