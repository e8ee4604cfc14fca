"""A bundle holding a recorded live stream (``live_stream.txt``) instead of the two CSVs: read the way the
live analysis reads it, analysed like any bundle, bad lines reported as warnings, nothing usable → InputError."""

from __future__ import annotations

import json

import numpy as np
import pytest

from throwlab.formats.bundle import LIVE_STREAM_FILE, load_bundle, write_bundle
from throwlab.formats.errors import InputError
from throwlab.live.protocol import recording_to_lines
from throwlab.motion.pipeline import analyze_session
from throwlab.motion.simulate import SimulationSettings, simulate_session


@pytest.fixture(scope="module")
def sim():
    return simulate_session(SimulationSettings(fs_hz=250.0, n_throws=2, seed=44, handedness="left"))


def test_a_stream_bundle_analyses_like_the_csv_bundle(tmp_path, sim):
    csv_dir, live_dir = tmp_path / "csv", tmp_path / "live"
    write_bundle(csv_dir, sim.recording, sim.athlete)
    live_dir.mkdir()
    stream = b"# fw 1.0\n" + b"".join(recording_to_lines(sim.recording.upper_arm, sim.recording.forearm))
    (live_dir / LIVE_STREAM_FILE).write_bytes(stream)
    (live_dir / "session.json").write_bytes((csv_dir / "session.json").read_bytes())
    a, b = load_bundle(csv_dir), load_bundle(live_dir)
    assert b.raw_files[LIVE_STREAM_FILE] == stream and b.warnings == ()
    assert np.allclose(a.recording.t_s, b.recording.t_s, atol=1e-6)
    ra, rb = analyze_session(a.recording, a.athlete), analyze_session(b.recording, b.athlete)
    assert len(ra.throws) == len(rb.throws) == 2
    for x, y in zip(ra.throws, rb.throws):
        for key, p in x.peaks.items():
            assert y.peaks[key].value == pytest.approx(p.value, rel=1e-4), key


def test_bad_lines_become_warnings(tmp_path, sim):
    lines = list(recording_to_lines(sim.recording.upper_arm.slice(0, 300), sim.recording.forearm.slice(0, 300)))
    lines[10] = b"upper_arm,10,oops,1,2,3,4,5,6,7,8,9\n"
    lines[20] = b"\x00\x01 line noise\n"
    (tmp_path / LIVE_STREAM_FILE).write_bytes(b"".join(lines))
    b = load_bundle(tmp_path)
    assert b.recording.upper_arm.n_samples == 298
    text = " ".join(b.warnings)
    assert "2 malformed lines skipped" in text and "line 11" in text and "without the other sensor" in text


def test_a_stream_without_samples_is_refused(tmp_path):
    (tmp_path / LIVE_STREAM_FILE).write_bytes(b"# only a comment\nhello world\n")
    with pytest.raises(InputError) as e:
        load_bundle(tmp_path)
    assert e.value.file == LIVE_STREAM_FILE and "no usable samples" in str(e.value)


def test_csvs_win_over_a_stream(tmp_path, sim):
    write_bundle(tmp_path, sim.recording, sim.athlete)
    (tmp_path / LIVE_STREAM_FILE).write_bytes(b"garbage\n")
    b = load_bundle(tmp_path)
    assert b.recording.upper_arm.n_samples == sim.recording.upper_arm.n_samples and b.warnings == ()
    assert json.loads(b.raw_files["session.json"])["athlete"]["handedness"] == "left"


def test_a_device_restart_marked_in_the_stream_reads_as_a_restart(tmp_path, sim):
    """The live server marks where the device went away; a device that came back with its clock restarted
    continues the session after a gap (not read as time going backwards), a cut-off line is malformed."""
    from throwlab.live.protocol import DEVICE_MARKER

    up, fa = sim.recording.upper_arm, sim.recording.forearm
    a = b"".join(recording_to_lines(up.slice(0, 400), fa.slice(0, 400)))
    b = b"".join(recording_to_lines(up.slice(0, 300), fa.slice(0, 300)))
    (tmp_path / LIVE_STREAM_FILE).write_bytes(a + b"upper_arm,400,1.60" + DEVICE_MARKER + b)
    bundle = load_bundle(tmp_path)
    t = bundle.recording.t_s
    assert t.size == 700 and np.all(np.diff(t) > 0) and t[400] - t[399] >= 1.0
    text = " ".join(bundle.warnings)
    assert "1 malformed lines skipped" in text and "restarted 1 time" in text
