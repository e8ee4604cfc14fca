"""Bundles whose two files differ in rows: independent drops, a late start, an early stop — put on one clock
by motion/clock.py — and the files that cannot be, refused by file and line.

Accuracy bounds (as tests/motion/test_session_accuracy.py and test_kinetics_accuracy.py for a clean session):
rotation-rate nRMSE ≤ 1 %, rate peaks ≤ 2 %, chain timing ≤ 5 ms at 1 kHz, elbow and wrist paths ≤ 5 cm,
load peaks ≤ 5 %.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from throwlab.evaluation import score_session
from throwlab.formats import InputError, format_xio_csv, load_bundle, write_bundle
from throwlab.formats.results_json import session_to_dict
from throwlab.motion.pipeline import analyze_session
from throwlab.motion.recording import ImuRecording
from throwlab.motion.simulate import SimulationSettings, simulate_session


@pytest.fixture(scope="module")
def sim():
    return simulate_session(SimulationSettings(fs_hz=1000.0, n_throws=2, seed=23, independent_drops=True,
                                               drop_bursts=30))


def write_files(folder, upper: ImuRecording, forearm: ImuRecording) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "upper_arm.csv").write_text(format_xio_csv(upper))
    (folder / "forearm.csv").write_text(format_xio_csv(forearm))


def err(path) -> InputError:
    with pytest.raises(InputError) as ei:
        load_bundle(path)
    return ei.value


def test_independent_drops_read_back_as_the_instants_both_sensors_hold(sim, tmp_path):
    files, common = tmp_path / "files.zip", tmp_path / "common.zip"
    write_bundle(files, sim.files, sim.athlete)           # each sensor's own file: different rows
    write_bundle(common, sim.recording, sim.athlete)      # the instants both hold, written directly
    got, ref = load_bundle(files), load_bundle(common)
    assert sim.files["upper_arm"].n_samples != sim.files["forearm"].n_samples
    for a, b in ((got.recording.upper_arm, ref.recording.upper_arm), (got.recording.forearm, ref.recording.forearm)):
        for attr in ("t_s", "gyr_rps", "acc_mps2", "mag_ut"):
            np.testing.assert_array_equal(getattr(a, attr), getattr(b, attr))
    assert any("lost samples at different instants" in w for w in got.warnings) and not ref.warnings

    # the same analysis as the simulator's common recording (written with %.9g, so to ~1e-6)
    res = analyze_session(got.recording, got.athlete)
    direct = analyze_session(sim.recording, sim.athlete)
    assert len(res.throws) == len(direct.throws) == 2
    for th, dt in zip(res.throws, direct.throws):
        np.testing.assert_array_equal(th.t_s, dt.t_s)
        for key, peak in dt.peaks.items():
            assert th.peaks[key].value == pytest.approx(peak.value, rel=1e-4, abs=1e-6), key
        assert th.quality.dropped_samples == dt.quality.dropped_samples > 0

    # and as accurate against the exact truth as a clean session
    found, expected, scores = score_session(session_to_dict(res), sim.truth)
    assert found == expected == 2 and len(scores) == 2
    for sc in scores:
        assert sc.coverage > 0.95
        assert max(sc.nrmse.values()) <= 0.01, sc.nrmse
        assert max(abs(v) for v in sc.peak_error.values()) <= 0.02, sc.peak_error
        assert max(abs(v["peak"]) for v in sc.timing_error_s.values()) <= 0.005, sc.timing_error_s
        assert max(sc.path_rmse_m["elbow"], sc.path_rmse_m["wrist"]) <= 0.05, sc.path_rmse_m
        assert max(abs(v) for v in sc.load_peak_error.values()) <= 0.05, sc.load_peak_error


def test_a_late_start_and_an_early_stop_are_trimmed_with_warnings(sim, tmp_path):
    ua, fa = sim.recording.upper_arm, sim.recording.forearm
    n = ua.n_samples
    write_files(tmp_path / "s", ua.slice(0, n - 1500), fa.slice(800, n))
    b = load_bundle(tmp_path / "s")
    assert b.recording.t_s[0] == fa.t_s[800] and b.recording.t_s[-1] == ua.t_s[n - 1501]
    ws = " | ".join(b.warnings)
    assert "forearm.csv starts 0.8 s after upper_arm.csv: the first 0.8 s of upper_arm.csv (800 samples) left out" \
        in ws
    cut = fa.t_s[-1] - ua.t_s[n - 1501]                      # 1500 samples, a little more than 1.5 s (drops)
    assert f"upper_arm.csv stops {cut:.2f} s before forearm.csv: the last {cut:.2f} s of forearm.csv (1500 " \
           "samples) left out" in ws


def _short(imu: ImuRecording, t0: float, t1: float) -> ImuRecording:
    m = (imu.t_s >= t0) & (imu.t_s <= t1)
    return ImuRecording(imu.t_s[m], imu.gyr_rps[m], imu.acc_mps2[m], imu.mag_ut[m])


def test_a_sensor_that_stopped_mid_session_is_refused_naming_the_file_and_its_last_line(sim, tmp_path):
    ua = sim.recording.upper_arm
    fa = _short(sim.recording.forearm, 0.0, 12.5)
    write_files(tmp_path / "s", ua, fa)
    e = err(tmp_path / "s")
    assert (e.file, e.line, e.field) == ("forearm.csv", fa.n_samples + 1, "Time (s)")
    m = re.match(r"stops at 12.5 s but upper_arm.csv goes on to ([0-9.]+) s: ", e.reason)
    assert m and float(m.group(1)) == pytest.approx(ua.t_s[-1], abs=5e-4), e.reason
    assert "stopped mid-session" in e.reason


def test_files_that_do_not_overlap_or_differ_in_rate_are_refused(sim, tmp_path):
    ua, fa = sim.recording.upper_arm, sim.recording.forearm
    write_files(tmp_path / "a", _short(ua, 0, 5), _short(fa, 6, 11))
    e = err(tmp_path / "a")
    assert (e.file, e.line) == ("forearm.csv", 2) and "do not overlap" in e.reason
    half = ImuRecording(fa.t_s[::2], fa.gyr_rps[::2], fa.acc_mps2[::2], fa.mag_ut[::2])
    write_files(tmp_path / "b", ua, half)
    e = err(tmp_path / "b")
    assert (e.file, e.line, e.field) == ("forearm.csv", None, "Time (s)")
    assert "samples at 500 Hz but upper_arm.csv at 1000 Hz" in e.reason


def test_time_running_backwards_is_caught_by_the_reader(sim, tmp_path):
    write_files(tmp_path / "s", sim.recording.upper_arm.slice(0, 3000), sim.recording.forearm.slice(0, 3000))
    lines = (tmp_path / "s" / "forearm.csv").read_text().splitlines(keepends=True)
    lines[1201], lines[1202] = lines[1202], lines[1201]      # file lines 1202 and 1203 swapped
    (tmp_path / "s" / "forearm.csv").write_text("".join(lines))
    e = err(tmp_path / "s")
    assert (e.file, e.line) == ("forearm.csv", 1203) and "time goes backwards" in e.reason


def test_write_bundle_wants_both_sensors(sim, tmp_path):
    with pytest.raises(ValueError, match='"upper_arm" and "forearm"'):
        write_bundle(tmp_path / "x.zip", {"upper_arm": sim.files["upper_arm"]})
