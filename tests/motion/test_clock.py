"""motion/clock.py: two IMU recordings with any rows on one clock — independent drops, late start, early stop,
separate clocks — and what cannot be put on one clock refused, naming the file and the sample."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from throwlab.motion.clock import (
    ClockError,
    ClockSettings,
    decide_clock,
    interpolate_onto,
    on_one_clock,
    pair_same_instants,
)
from throwlab.motion.errors import AnalysisError
from throwlab.motion.recording import ImuRecording
from throwlab.motion.simulate import SimulationSettings, simulate_session

FS = 1000.0


def smooth_imu(t_s: np.ndarray, mag: bool = True, phase: float = 0.0) -> ImuRecording:
    """Values that are known functions of time (so interpolation can be checked against them)."""
    w = 2 * np.pi * np.array([0.7, 1.3, 2.1])
    x = np.sin(np.outer(t_s, w) + phase)
    return ImuRecording(t_s, 3.0 * x, 9.8 + 2.0 * x, 40.0 * x if mag else None)


def grid(t0: float, t1: float, fs: float = FS) -> np.ndarray:
    return np.round(np.arange(round(t0 * fs), round(t1 * fs) + 1) / fs, 9)


def frozen(rec: ImuRecording) -> ImuRecording:
    for a in (rec.t_s, rec.gyr_rps, rec.acc_mps2, rec.mag_ut):
        if a is not None:
            a.flags.writeable = False     # the core must never write into its inputs
    return rec


@pytest.fixture(scope="module")
def sim():
    return simulate_session(SimulationSettings(fs_hz=FS, n_throws=1, seed=31, independent_drops=True,
                                               drop_bursts=40))


# ------------------------------------------------------------------------------------------- one clock


def test_independent_drops_keep_exactly_the_instants_both_sensors_hold(sim):
    ua, fa = frozen(sim.files["upper_arm"]), frozen(sim.files["forearm"])
    assert ua.n_samples != fa.n_samples                     # the files really differ in rows
    rec, rep = on_one_clock(ua, fa)
    ref = sim.recording
    assert rep.mode == "exact" and rep.n_samples == ref.upper_arm.n_samples
    np.testing.assert_array_equal(rec.t_s, ref.t_s)
    np.testing.assert_array_equal(rec.forearm.t_s, ref.t_s)   # one time base
    for a, b in ((rec.upper_arm, ref.upper_arm), (rec.forearm, ref.forearm)):
        np.testing.assert_array_equal(a.gyr_rps, b.gyr_rps)
        np.testing.assert_array_equal(a.acc_mps2, b.acc_mps2)
        np.testing.assert_array_equal(a.mag_ut, b.mag_ut)
    n_grid = int(round(ref.t_s[-1] * FS)) + 1                 # the simulator drops nothing at the ends
    for s, imu in ((rep.upper_arm, ua), (rep.forearm, fa)):
        assert (s.cut_start, s.cut_end, s.off_clock) == (0, 0, 0)
        assert s.lost == n_grid - imu.n_samples > 0          # its own gaps
        assert s.unpaired == imu.n_samples - rep.n_samples   # the other's gaps
        assert 1 <= s.gaps <= 40
    assert len(rep.warnings) == 1 and "lost samples at different instants" in rep.warnings[0]


def test_identical_clocks_are_passed_through_without_warnings():
    t = grid(0, 5)
    ua, fa = frozen(smooth_imu(t)), frozen(smooth_imu(t + 4e-7, phase=1.0))   # stamps within 1 µs
    rec, rep = on_one_clock(ua, fa)
    assert rep.mode == "exact" and rep.n_samples == t.size and rep.warnings == ()
    assert rec.forearm.t_s is rec.upper_arm.t_s or np.array_equal(rec.forearm.t_s, t)
    np.testing.assert_array_equal(rec.forearm.gyr_rps, fa.gyr_rps)


def test_a_few_stamps_off_the_clock_are_left_out_many_are_refused():
    t = grid(0, 20)
    tf = t.copy()
    tf[5000] += 4e-4                                         # one stamp between the upper arm's
    rec, rep = on_one_clock(smooth_imu(t), smooth_imu(tf))
    assert rep.n_samples == t.size - 1 and rep.forearm.off_clock == 1 and rep.upper_arm.off_clock == 1
    assert any("forearm.csv: 1 sample(s) off the common clock" in w for w in rep.warnings)
    tf[12000:] += 4e-4                                       # the forearm's clock jumps at sample 12000
    with pytest.raises(ClockError) as ei:
        on_one_clock(smooth_imu(t), smooth_imu(tf))
    e = ei.value
    assert isinstance(e, AnalysisError) and (e.file, e.sample) == ("forearm.csv", 5000)
    assert "does not match upper_arm.csv" in e.reason and "one clock" in e.reason


# ---------------------------------------------------------------------------------- ends of the session


def test_a_late_start_is_trimmed_with_a_warning():
    ua, fa = smooth_imu(grid(0, 30)), smooth_imu(grid(2.5, 30))
    rec, rep = on_one_clock(ua, fa)
    assert rec.t_s[0] == 2.5 and rec.t_s[-1] == 30.0 and rep.n_samples == fa.n_samples
    assert rep.upper_arm.cut_start == 2500 and rep.upper_arm.unpaired == 0 and rep.upper_arm.lost == 0
    assert rep.warnings == ("forearm.csv starts 2.5 s after upper_arm.csv: the first 2.5 s of upper_arm.csv "
                            "(2500 samples) left out",)


def test_an_early_stop_is_trimmed_with_a_warning():
    ua, fa = smooth_imu(grid(0, 30)), smooth_imu(grid(0, 26.8))
    rec, rep = on_one_clock(ua, fa, names=("UA.csv", "FA.csv"))
    assert rec.t_s[-1] == 26.8 and rep.upper_arm.cut_end == 3200
    assert rep.warnings == ("FA.csv stops 3.2 s before UA.csv: the last 3.2 s of UA.csv (3200 samples) left out",)


def test_a_sensor_that_stops_mid_session_is_refused_naming_it():
    ua, fa = smooth_imu(grid(0, 120)), smooth_imu(grid(0, 45.2))
    with pytest.raises(ClockError) as ei:
        on_one_clock(ua, fa)
    e = ei.value
    assert (e.file, e.sample) == ("forearm.csv", fa.n_samples - 1)
    assert e.reason.startswith("stops at 45.2 s but upper_arm.csv goes on to 120.0 s: the sensor stopped "
                               "mid-session")
    assert str(e).startswith("forearm.csv: stops at 45.2 s")
    # the other way round, and within the documented limit it is only trimmed
    with pytest.raises(ClockError, match="upper_arm.csv: stops at 45.2 s but forearm.csv goes on to 120.0 s"):
        on_one_clock(fa, ua)
    on_one_clock(ua, fa, settings=ClockSettings(max_unshared_s=80.0))


def test_a_sensor_that_starts_mid_session_is_refused():
    with pytest.raises(ClockError) as ei:
        on_one_clock(smooth_imu(grid(30, 90)), smooth_imu(grid(0, 90)))
    assert (ei.value.file, ei.value.sample) == ("upper_arm.csv", 0)
    assert "starts at 30.0 s but forearm.csv at 0.0 s" in ei.value.reason


def test_no_overlap_is_refused():
    with pytest.raises(ClockError) as ei:
        on_one_clock(smooth_imu(grid(0, 5)), smooth_imu(grid(6, 11)))
    assert (ei.value.file, ei.value.sample) == ("forearm.csv", 0)
    assert "starts at 6.0 s, after upper_arm.csv ends (5.0 s): the two files do not overlap" in ei.value.reason


def test_different_rates_are_refused():
    with pytest.raises(ClockError) as ei:
        on_one_clock(smooth_imu(grid(0, 5)), smooth_imu(grid(0, 5, fs=500.0)))
    assert ei.value.file == "forearm.csv" and ei.value.sample is None
    assert "samples at 500 Hz but upper_arm.csv at 1000 Hz" in ei.value.reason
    # a crystal a little off (0.5 %) on a separate clock is the same rate: interpolated
    t_f = np.arange(0, 4975) / 995.0 + 3e-4
    rec, rep = on_one_clock(smooth_imu(grid(0, 5)), smooth_imu(t_f))
    assert rep.mode == "interpolated" and rep.n_samples > 4900


def test_fewer_than_two_samples_are_refused():
    with pytest.raises(ClockError, match="only 1 sample"):
        on_one_clock(smooth_imu(grid(0, 5)), smooth_imu(np.array([0.0])))


# ---------------------------------------------------------------------------------------- separate clocks


def test_offset_clocks_are_interpolated_onto_the_upper_arms_times():
    t = grid(0, 10)
    tf = t + 0.4e-3                          # a gateway stamping the forearm 0.4 ms later
    keep = np.ones(tf.size, bool)
    keep[4000:4010] = False                  # 10 forearm samples lost: not bridged
    ua, fa = frozen(smooth_imu(t)), smooth_imu(tf)
    fa = frozen(ImuRecording(tf[keep], fa.gyr_rps[keep], fa.acc_mps2[keep], fa.mag_ut[keep]))
    rec, rep = on_one_clock(ua, fa)
    assert rep.mode == "interpolated"
    # the first upper-arm stamp is before the forearm's first; the ones inside the forearm's gap are left out
    inside_gap = (t > tf[3999]) & (t < tf[4010])
    expected = t[1:][~inside_gap[1:]]
    np.testing.assert_array_equal(rec.t_s, expected)
    assert rep.upper_arm.unpaired == int(inside_gap.sum()) == 11 and rep.upper_arm.cut_start == 1
    truth = smooth_imu(rec.t_s)                  # linear interpolation of a smooth signal at 1 kHz
    np.testing.assert_allclose(rec.forearm.gyr_rps, truth.gyr_rps, atol=3.0 * (2 * np.pi * 2.1e-3) ** 2 / 8)
    np.testing.assert_array_equal(rec.upper_arm.gyr_rps, ua.gyr_rps[np.isin(t, expected)])
    assert any("separate clocks" in w and "11 upper_arm.csv samples inside forearm.csv's gaps" in w
               for w in rep.warnings)


def test_interpolate_onto_never_bridges_a_gap_or_extrapolates():
    src_t = np.array([0.0, 1.0, 2.0, 5.0, 6.0])
    vals = np.column_stack([src_t, 2 * src_t])
    ok, out = interpolate_onto(np.array([-0.5, 0.0, 0.5, 1.5, 3.0, 5.5, 6.0, 6.5]), src_t, vals, 1.0)
    assert ok.tolist() == [False, True, True, True, False, True, True, False]
    np.testing.assert_allclose(out[ok, 0], [0.0, 0.5, 1.5, 5.5, 6.0])


def test_pairing_is_one_to_one_within_the_tolerance():
    ta = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    tb = np.array([0.5, 1.0000005, 3.0, 3.9999, 10.0])
    ia, ib = pair_same_instants(ta, tb, 1e-6)
    assert ia.tolist() == [1, 3] and ib.tolist() == [1, 2]


def test_the_decision_waits_for_enough_samples_after_the_later_start():
    t = grid(0, 1)
    assert decide_clock(t[:150], t[50:150], final=False) is None      # 100 forearm samples: wait
    d = decide_clock(t[:150], t[50:150], final=True)
    assert d.mode == "exact" and d.tolerance_s == pytest.approx(1e-6)
    late_shifted = decide_clock(t, t[300:] + 4e-4, final=False)      # a late start does not fool it
    assert late_shifted.mode == "interpolated"
    assert decide_clock(t, t[300:], final=False).mode == "exact"


def test_magnetometer_kept_only_when_both_have_one():
    t = grid(0, 2)
    rec, rep = on_one_clock(smooth_imu(t), smooth_imu(t, mag=False))
    assert not rec.has_mag and rec.upper_arm.mag_ut is None
    assert any("only upper_arm.csv has a magnetometer" in w for w in rep.warnings)


def test_the_report_and_the_error_are_frozen_and_pickle():
    import pickle

    _, rep = on_one_clock(smooth_imu(grid(0, 2)), smooth_imu(grid(0, 2)))
    with pytest.raises(dataclasses.FrozenInstanceError):
        rep.mode = "x"  # type: ignore[misc]
    e = pickle.loads(pickle.dumps(ClockError("forearm.csv", "stops early", sample=3)))
    assert (e.file, e.reason, e.sample, str(e)) == ("forearm.csv", "stops early", 3, "forearm.csv: stops early")
