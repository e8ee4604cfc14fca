"""Live and upload give the same recording for the same samples: the stream's assembler
(live/assemble.py, fed in chunks) and the two-file reader (formats/bundle.py → motion/clock.py) share the
clock decision, the pairing and the interpolation. The samples: each sensor's own, as the line protocol
carries them (µs times, %.7g values), parsed once; the upload writes exactly those into upper_arm.csv and
forearm.csv, the live path reads the lines."""

from __future__ import annotations

import numpy as np
import pytest

from throwlab.formats import load_bundle, write_bundle
from throwlab.live.assemble import StreamAssembler
from throwlab.live.protocol import LineParser, recording_to_lines
from throwlab.motion.clock import on_one_clock
from throwlab.motion.recording import ArmRecording, ImuRecording
from throwlab.motion.simulate import SimulationSettings, simulate_session


@pytest.fixture(scope="module")
def sim():
    return simulate_session(SimulationSettings(fs_hz=500.0, n_throws=1, seed=17, independent_drops=True,
                                               drop_bursts=40))


def _cut(imu: ImuRecording, m: np.ndarray, dt_s: float = 0.0) -> ImuRecording:
    return ImuRecording(np.round(imu.t_s[m] + dt_s, 6), imu.gyr_rps[m], imu.acc_mps2[m], imu.mag_ut[m])


def _cases(sim) -> dict[str, tuple[ImuRecording, ImuRecording]]:
    ua, fa = sim.files["upper_arm"], sim.files["forearm"]
    every = lambda imu: np.ones(imu.n_samples, bool)  # noqa: E731
    late_fa = fa.t_s >= 1.3                 # the forearm starts 1.3 s late ...
    early_ua = ua.t_s <= ua.t_s[-1] - 2.1   # ... and the upper arm stops 2.1 s early
    return {
        "independent drops": (ua, fa),
        "late start, early stop": (_cut(ua, early_ua), _cut(fa, late_fa)),
        "separate clocks (forearm 0.7 ms later)": (ua, _cut(fa, every(fa), 0.0007)),
    }


def _as_stream(upper: ImuRecording, forearm: ImuRecording) -> tuple[bytes, ImuRecording, ImuRecording]:
    """The protocol lines of both sensors, and each sensor's samples as the parser reads them back."""
    data = b"".join(recording_to_lines(upper, forearm))
    p = LineParser()
    batches = [p.feed(data), p.flush()]
    parsed = []
    for name in ("upper_arm", "forearm"):
        ss = [getattr(b, name) for b in batches if getattr(b, name).n_samples]
        parsed.append(ImuRecording(*(np.concatenate([getattr(s, a) for s in ss])
                                     for a in ("t_s", "gyr_rps", "acc_mps2", "mag_ut"))))
    return data, parsed[0], parsed[1]


def _live(data: bytes, chunk: int) -> tuple[ArmRecording, str]:
    asm, p = StreamAssembler(), LineParser()
    for i in range(0, len(data), chunk):
        asm.add(p.feed(data[i:i + chunk]))
    asm.add(p.flush())
    asm.finish()
    return asm.recording(), asm.mode


def _assert_same(a: ArmRecording, b: ArmRecording) -> None:
    np.testing.assert_array_equal(a.t_s, b.t_s)
    for x, y in ((a.upper_arm, b.upper_arm), (a.forearm, b.forearm)):
        for attr in ("t_s", "gyr_rps", "acc_mps2", "mag_ut"):
            np.testing.assert_array_equal(getattr(x, attr), getattr(y, attr), err_msg=attr)


@pytest.mark.parametrize("case", ["independent drops", "late start, early stop",
                                  "separate clocks (forearm 0.7 ms later)"])
def test_live_and_upload_give_the_same_recording(sim, tmp_path, case):
    upper, forearm = _cases(sim)[case]
    data, ua, fa = _as_stream(upper, forearm)
    assert ua.n_samples != fa.n_samples
    core, report = on_one_clock(ua, fa)
    assert report.mode == ("interpolated" if "separate" in case else "exact")
    for chunk in (997, 65536):   # however the stream arrives
        live, mode = _live(data, chunk)
        assert mode == report.mode
        _assert_same(live, core)
    # the upload: the same samples as two x-io files, read by the bundle reader
    write_bundle(tmp_path / "upload.zip", {"upper_arm": ua, "forearm": fa})
    _assert_same(load_bundle(tmp_path / "upload.zip").recording, core)
    # and the stored live stream, re-analysed after the session, reads the same
    (tmp_path / "stream").mkdir()
    (tmp_path / "stream" / "live_stream.txt").write_bytes(data)
    _assert_same(load_bundle(tmp_path / "stream").recording, core)
