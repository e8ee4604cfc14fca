"""Which way is forward, without trusting the athlete's first repetition (issue 11, part 2).

The seed takes the sign of the flexion axis from the first excursion over 30°; an athlete who swings the
arm back first then flips X and Y: before this change the varus peak was 24–41 % off and the paths 1.6 m
(and the verdict only "warn"). Forward is now the larger excursion. Bounds: a backward first swing gives
load peaks within 2 % and paths within 5 cm of the truth, as a forward one does [< 1 %, ≤ 1.7 cm]."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from throwlab.evaluation import LOADS, match_throws, score_throw
from throwlab.formats.results_json import session_to_dict
from throwlab.motion.alignment import align_imu
from throwlab.motion import pipeline
from throwlab.motion.pipeline import analyze_session
from throwlab.motion.simulate import SimulationSettings, simulate_session


@pytest.mark.parametrize("handedness", ["right", "left"])
def test_a_backward_first_swing_gives_the_same_result_as_a_forward_one(handedness):
    for back in (False, True):
        sim = simulate_session(SimulationSettings(n_throws=2, seed=70, handedness=handedness,
                                                  first_rep_backward=back))
        res = analyze_session(sim.recording, sim.athlete)
        assert all(a.first_excursion_backward == back for a in res.alignment.values())
        assert all(a.direction_ratio < (0.6 if back else 0.05) for a in res.alignment.values())
        assert not any("backward as forward" in w for w in res.warnings)
        pairs = match_throws(session_to_dict(res)["throws"], sim.truth["throws"])
        assert len(pairs) == 2
        for est, tr in pairs:
            s = score_throw(est, tr)
            assert max(abs(s.load_peak_error[k]) for k in LOADS) < 0.02, (back, s.load_peak_error)
            assert max(s.path_rmse_m.values()) < 0.05
            # varus stays varus: the reported peak is the positive (varus) extreme
            assert est["kinetics"]["peaks"]["elbow_varus_torque_nm"]["value"] > 0


def _trial(forward_deg: float, backward_deg: float, backward_first: bool):
    """A synthetic alignment trial about the IMU's y axis: one swing each way at 1 kHz."""
    t = np.arange(0.0, 4.0, 0.001)
    amp = np.where(t < 2.0, -backward_deg if backward_first else forward_deg,
                   forward_deg if backward_first else -backward_deg)
    rate = np.radians(amp) * np.pi * np.sin(2 * np.pi * (t % 2.0) / 2.0) / 2.0   # out and back in 2 s
    gyr = np.zeros((t.size, 3))
    gyr[:, 1] = rate
    return t, gyr


def test_forward_is_the_larger_excursion_and_a_tie_is_reported():
    acc = np.tile([0.0, 0.0, 9.81], (100, 1))
    a = align_imu(acc, *_trial(90.0, 40.0, backward_first=True))
    b = align_imu(acc, *_trial(90.0, 40.0, backward_first=False))
    np.testing.assert_allclose(a.R_seg_imu, b.R_seg_imu, atol=1e-9)
    assert a.first_excursion_backward and not b.first_excursion_backward
    assert a.direction_ratio == pytest.approx(40.0 / 90.0, rel=0.02)
    tie = align_imu(acc, *_trial(70.0, 65.0, backward_first=True))
    assert tie.direction_ratio > 0.9


@pytest.mark.parametrize("handedness", ["right", "left"])
def test_the_throws_direction_flags_a_reversed_alignment(handedness, monkeypatch):
    """Evidence the athlete cannot reverse: before release the hand moves toward the target. An alignment
    whose forward is backward (both sensors' X and Y flipped, as the old first-excursion rule made of a backward
    first swing) sends every throw's hand away from the target: the session warns and no throw stays "ok";
    the correct alignment gives no such warning (the first test above, and here without the patch)."""
    sim = simulate_session(SimulationSettings(n_throws=2, seed=71, handedness=handedness, fs_hz=500.0))
    res = analyze_session(sim.recording, sim.athlete)
    assert not any("moved away from the target" in w for w in res.warnings)
    assert all(th.quality.verdict == "ok" for th in res.throws)
    flip = np.diag([-1.0, -1.0, 1.0])   # a half turn about the segment's long axis
    real = pipeline.align_imu
    monkeypatch.setattr(pipeline, "align_imu",
                        lambda *a, **k: replace(real(*a, **k), R_seg_imu=flip @ real(*a, **k).R_seg_imu))
    flipped = analyze_session(sim.recording, sim.athlete)
    assert any("in 2 of 2 throws the hand moved away from the target" in w for w in flipped.warnings)
    assert all(th.quality.verdict != "ok" and any("forward disagrees" in r for r in th.quality.reasons)
               for th in flipped.throws)
