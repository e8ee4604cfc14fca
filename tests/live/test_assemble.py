"""The stream assembler: both sensors on one time base whatever the chunking, lost lines dropped and counted,
clock restarts bridged with a gap."""

from __future__ import annotations

import numpy as np
import pytest

from throwlab.live.assemble import StreamAssembler, assemble
from throwlab.live.protocol import LineParser, recording_to_lines
from throwlab.motion.recording import ArmRecording
from throwlab.motion.simulate import SimulationSettings, simulate_session


@pytest.fixture(scope="module")
def rec() -> ArmRecording:
    return simulate_session(SimulationSettings(fs_hz=250.0, n_throws=0, seed=2)).recording


def lines_of(rec: ArmRecording, i0: int = 0, i1: int | None = None, **kw) -> list[bytes]:
    i1 = rec.upper_arm.n_samples if i1 is None else i1
    return list(recording_to_lines(rec.upper_arm.slice(i0, i1), rec.forearm.slice(i0, i1), **kw))


def batches(data: bytes, chunk: int) -> list:
    p = LineParser()
    out = [p.feed(data[i:i + chunk]) for i in range(0, len(data), chunk)]
    return out + [p.flush()]


@pytest.mark.parametrize("chunk", [37, 4096, 10**9])
def test_chunking_does_not_change_the_recording(rec, chunk):
    data = b"".join(lines_of(rec))
    got, stats = assemble(batches(data, chunk))
    assert stats.paired == rec.upper_arm.n_samples and stats.unpaired == {"upper_arm": 0, "forearm": 0}
    assert np.array_equal(got.t_s, rec.t_s)
    assert got.upper_arm.mag_ut is not None
    for a, b in ((got.upper_arm, rec.upper_arm), (got.forearm, rec.forearm)):
        assert np.allclose(a.gyr_rps, b.gyr_rps, rtol=1e-6, atol=1e-5)   # %.7g on the wire
        assert np.allclose(a.acc_mps2, b.acc_mps2, rtol=1e-6, atol=1e-5)


def test_a_sample_whose_partner_is_lost_is_dropped_and_counted(rec):
    lines = lines_of(rec, 0, 500)
    fa_lines = [i for i, ln in enumerate(lines) if ln.startswith(b"forearm")]
    lines[fa_lines[200]] = b"forearm,garbage\n"   # one corrupted
    del lines[fa_lines[100]]                      # one lost in transmission
    got, stats = assemble(batches(b"".join(lines), 999))
    assert stats.paired == 498 and stats.unpaired == {"upper_arm": 2, "forearm": 0}
    assert np.all(np.diff(got.t_s) > 0)
    assert not np.isin(rec.t_s[[100, 200]], got.t_s).any()


def test_a_clock_restart_continues_after_a_gap(rec):
    """The device restarts (replugged): its clock and counters start again; session time goes on."""
    a, b = lines_of(rec, 0, 400), lines_of(rec, 0, 300)
    p = LineParser()
    asm = StreamAssembler(restart_gap_s=1.0)
    asm.add(p.feed(b"".join(a)))
    asm.add(p.flush())
    asm.add(p.feed(b"".join(b)))   # the parser accepts the first line after a flush as a restart
    t = asm.t_s()
    assert asm.n_samples == 700 and asm.stats.restarts == 1
    assert np.all(np.diff(t) > 0)
    jump = t[400] - t[399]
    assert 1.0 <= jump < 2.1 and t[400] == np.ceil(t[400])   # the next whole second at least 1 s later
    assert np.allclose(np.diff(t[400:]), np.diff(rec.t_s[:300]))
    assert p.stats.clock_restarts == {"upper_arm": 1, "forearm": 1}


def test_magnetometer_only_when_both_sensors_send_it(rec):
    u = recording_to_lines(rec.upper_arm.slice(0, 50), rec.forearm.slice(0, 50))
    no_mag_fa = [ln if ln.startswith(b"upper") else b",".join(ln.rstrip(b"\n").split(b",")[:9]) + b"\n" for ln in u]
    got, _ = assemble(batches(b"".join(no_mag_fa), 512))
    assert got.upper_arm.n_samples == 50 and got.upper_arm.mag_ut is None and got.forearm.mag_ut is None


def test_sensors_on_separate_clocks_are_interpolated_onto_one_time_base():
    """A gateway stamping each sensor on its own clock: the forearm's samples fall between the upper arm's.
    The forearm is interpolated onto the upper arm's times and the throws come out as with one clock."""
    from throwlab.motion.pipeline import analyze_session
    from throwlab.motion.recording import ImuRecording

    sim = simulate_session(SimulationSettings(fs_hz=2000.0, n_throws=1, seed=8))
    r = sim.recording

    def take(imu: ImuRecording, k: int) -> ImuRecording:
        return ImuRecording(imu.t_s[k::2], imu.gyr_rps[k::2], imu.acc_mps2[k::2], imu.mag_ut[k::2])

    one_clock = ArmRecording(take(r.upper_arm, 0), take(r.forearm, 0))           # 1 kHz, shared times
    ua, fa = take(r.upper_arm, 0), take(r.forearm, 1)                             # forearm 0.5 ms later
    data = b"".join(recording_to_lines(ua, fa))
    asm = StreamAssembler()
    p = LineParser()
    for i in range(0, len(data), 5000):
        asm.add(p.feed(data[i:i + 5000]))
    assert asm.mode == "interpolated"
    got = asm.recording()
    # the upper arm's first sample is before the forearm's first: nothing to interpolate from, dropped
    assert np.array_equal(got.t_s, ua.t_s[1:1 + got.t_s.size]) and got.t_s.size >= ua.t_s.size - 2
    ref, res = analyze_session(one_clock, sim.athlete), analyze_session(got, sim.athlete)
    assert len(ref.throws) == len(res.throws) == 1
    for key, peak in ref.throws[0].peaks.items():
        assert res.throws[0].peaks[key].value == pytest.approx(peak.value, rel=0.02), key


def test_a_forearm_gap_is_not_bridged_by_interpolation(rec):
    t_fa = rec.forearm.t_s + 0.4 / 250
    keep = np.ones(t_fa.size, bool)
    keep[300:310] = False                                  # 10 forearm samples lost
    from throwlab.motion.recording import ImuRecording

    fa = ImuRecording(t_fa[keep], rec.forearm.gyr_rps[keep], rec.forearm.acc_mps2[keep], rec.forearm.mag_ut[keep])
    got, stats = assemble(batches(b"".join(recording_to_lines(rec.upper_arm, fa)), 4096))
    dt = np.diff(got.t_s)
    assert dt.max() > 9 / 250 and stats.unpaired["upper_arm"] >= 10
