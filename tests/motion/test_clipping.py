"""Clipping: detection per axis that an ordinary peak cannot trigger, and recovery of clipped gyroscope runs
scored against exact truth.

The truth of a clipped ±2000 °/s session is the same session simulated with a ±8000 °/s gyroscope and the
same quantisation step: the same seed gives the same motion, bias and noise draws, so the two signals are
equal sample for sample wherever the first did not clip (checked), and the second is what the first would
have measured without its range.
"""

from __future__ import annotations

import numpy as np
import pytest

from throwlab.motion.clipping import (
    ClipSettings, clipped_axes, clipped_mask, infer_full_scale, recover_gyro,
)
from throwlab.motion.recording import STANDARD_GRAVITY_MPS2 as G
from throwlab.motion.simulate import SensorSpec, SimulationSettings, simulate_session

DEG = np.pi / 180.0
FS_RPS = 2000.0 * DEG


# ------------------------------------------------------------------------------------------ analytic lobes
def _lobe_signal(fs_hz: float, peak: float, width_s: float, u: np.ndarray, noise_rps: float = 0.002,
                 seed: int = 0, shape: str = "gaussian") -> tuple[np.ndarray, np.ndarray]:
    """(N,) times and (N, 3) rates of a lobe about the fixed unit axis u — "gaussian":
    ``peak · exp(−t²/2w²)``; "min_jerk": the minimum-jerk bell ``peak · (1 − (t/w)²)²`` on |t| < w — with
    white noise, quantised to the 16-bit step of ±2000 °/s (not yet clipped)."""
    t = np.arange(-0.5, 0.5, 1.0 / fs_hz)
    if shape == "gaussian":
        b = np.exp(-t**2 / (2 * width_s**2))
    else:
        b = np.clip(1.0 - (t / width_s) ** 2, 0.0, None) ** 2
    w = peak * b[:, None] * u
    w = w + np.random.default_rng(seed).normal(0.0, noise_rps, w.shape)
    lsb = 2 * FS_RPS / 65536
    return t, np.round(w / lsb) * lsb


def _clip(w: np.ndarray) -> np.ndarray:
    return np.clip(w, -FS_RPS, FS_RPS)


@pytest.mark.parametrize("fs_hz", [1000.0, 250.0])
@pytest.mark.parametrize("shape, peak_fs, width_s, max_err", [
    ("min_jerk", 1.4, 0.04, 0.01),   # the model family's centre (p = 2): exact up to noise
    ("gaussian", 1.3, 0.015, 0.08),  # its sharpest member (p → ∞): measured 5.5–6.5 % low, inside ±2σ
])
def test_a_lobe_cut_at_full_scale_is_recovered_from_its_shape(fs_hz, shape, peak_fs, width_s, max_err):
    """One axis only (the others are noise): the lobe's own shape is all there is."""
    t, w_true = _lobe_signal(fs_hz, peak_fs * FS_RPS, width_s, np.array([0.0, 0.0, 1.0]), shape=shape)
    w = _clip(w_true)
    c = clipped_axes(w, FS_RPS, "gyroscope")
    assert c[:, 2].sum() >= 3 and not c[:, :2].any()
    rec = recover_gyro(t, w, c, FS_RPS)
    (run,) = rec.runs
    true_peak = w_true[c[:, 2], 2].max()
    assert run.recovered and run.method == "shape"
    assert abs(run.peak_rps - true_peak) <= 2 * run.sigma_rps
    assert abs(run.peak_rps - true_peak) < max_err * true_peak
    assert rec.recovered[c[:, 2]].all() and not rec.unrecoverable.any()
    # every recovered sample is above full scale and closer to the truth than the plateau was
    inside = c[:, 2]
    assert (rec.gyr_rps[inside, 2] >= FS_RPS).all()
    assert np.abs(rec.gyr_rps[inside, 2] - w_true[inside, 2]).max() < np.abs(w[inside, 2] - w_true[inside, 2]).max()


def test_the_unclipped_axes_pin_a_lobe_about_a_fixed_axis():
    """A rotation about one axis fixed in the sensor: the two unclipped axes predict the third (their σ
    from the direction's 0.01 rad floor), consistent with the Gaussian's shape estimate (≈ 10 % low, ±6 %)
    and pulling it to within 2 %."""
    u = np.array([0.3, -0.2, 0.9327379])
    t, w_true = _lobe_signal(1000.0, 1.8 * FS_RPS / u[2], 0.015, u / np.linalg.norm(u))
    w = _clip(w_true)
    c = clipped_axes(w, FS_RPS, "gyroscope")
    rec = recover_gyro(t, w, c, FS_RPS)
    (run,) = rec.runs
    true_peak = w_true[c[:, 2], 2].max()
    assert run.recovered and run.method == "shape+axes"
    assert abs(run.peak_rps - true_peak) < 0.03 * true_peak
    assert abs(run.peak_rps - true_peak) <= 2 * run.sigma_rps


def test_a_run_too_long_for_its_flanks_is_refused_and_flagged():
    """A lobe 4 × full scale: the clipped top is most of the lobe; the flanks cannot pin its height."""
    t, w_true = _lobe_signal(1000.0, 4.0 * FS_RPS, 0.015, np.array([0.0, 0.0, 1.0]))
    w = _clip(w_true)
    c = clipped_axes(w, FS_RPS, "gyroscope")
    rec = recover_gyro(t, w, c, FS_RPS)
    (run,) = rec.runs
    assert not run.recovered and run.reason and np.isnan(run.peak_rps)
    assert rec.unrecoverable[c[:, 2]].all() and not rec.recovered.any()
    assert np.isnan(rec.sigma_rps[c[:, 2], 2]).all()
    np.testing.assert_array_equal(rec.gyr_rps, w)   # the plateau kept: a lower bound, not a value


@pytest.mark.parametrize("fs_hz", [1000.0, 250.0])
def test_all_three_axes_clipped_at_once(fs_hz):
    """A rotation axis on the sensor's diagonal: all three axes clip together, so no axis is left to
    measure the rate; the direction measured before and after and the lobe of the rate about it (or each
    axis's own lobe) still recover a minimum-jerk lobe 1.3 × full scale on its smallest axis — and the
    recovered vector keeps the rotation axis. At 1.6 × the top is refused, and flagged."""
    u = np.array([0.62, 0.55, 0.56])
    u /= np.linalg.norm(u)
    t, w_true = _lobe_signal(fs_hz, 1.3 * FS_RPS / u.min(), 0.04, u, shape="min_jerk")
    w = _clip(w_true)
    c = clipped_axes(w, FS_RPS, "gyroscope")
    assert c.all(axis=1).sum() >= 5
    rec = recover_gyro(t, w, c, FS_RPS)
    assert len(rec.runs) == 3 and all(r.recovered for r in rec.runs)
    for r in rec.runs:
        true_peak = w_true[c[:, r.axis], r.axis].max()
        assert abs(r.peak_rps - true_peak) < 0.01 * true_peak and abs(r.peak_rps - true_peak) <= 2 * r.sigma_rps
    full = c.all(axis=1)
    v = rec.gyr_rps[full] / np.linalg.norm(rec.gyr_rps[full], axis=1, keepdims=True)
    assert np.degrees(np.arccos(np.clip(v @ u, -1, 1))).max() < 0.5
    t, w_true = _lobe_signal(fs_hz, 1.6 * FS_RPS / u.min(), 0.04, u, shape="min_jerk")
    w = _clip(w_true)
    c = clipped_axes(w, FS_RPS, "gyroscope")
    rec = recover_gyro(t, w, c, FS_RPS)
    assert not any(r.recovered for r in rec.runs) and all(r.reason for r in rec.runs)
    assert rec.unrecoverable[c.any(axis=1)].all() and not rec.recovered.any()


def test_inputs_are_not_modified():
    t, w_true = _lobe_signal(1000.0, 1.5 * FS_RPS, 0.015, np.array([0.0, 0.6, 0.8]))
    w = _clip(w_true)
    c = clipped_axes(w, None, "gyroscope")
    w0, c0 = w.copy(), c.copy()
    recover_gyro(t, w, c, None)
    np.testing.assert_array_equal(w, w0)
    np.testing.assert_array_equal(c, c0)
    # nothing clipped: nothing changed, nothing flagged
    smooth = 0.5 * w_true   # (0.5 × the clipped signal would be a ±1000 °/s sensor clipping)
    quiet = recover_gyro(t, smooth, clipped_axes(smooth, None, "gyroscope"), None)
    np.testing.assert_array_equal(quiet.gyr_rps, smooth)
    assert not quiet.runs and not quiet.recovered.any() and not quiet.unrecoverable.any()
    assert not quiet.sigma_rps.any()


# -------------------------------------------------------------------------------------------------- detection
def test_a_quantised_smooth_peak_is_not_clipping_and_a_cut_one_is():
    """The quality module's case: a 3000-unit Gaussian quantised at 0.122 (its top repeated 3 times) is not
    clipped; cut flat over 21 samples at a level that is no full scale, it is (≥ 5 equal samples with
    flanks pointing above them)."""
    t = np.linspace(-1, 1, 2001)
    x = np.round(np.stack([3000 * np.exp(-t**2 / 0.01), 0 * t, 0 * t], axis=1) / 0.122) * 0.122
    x[1000:1003, 0] = x[1000, 0]
    assert not clipped_mask(x, None, "gyroscope").any()
    x[990:1011, 0] = x[990, 0]
    m = clipped_axes(x, None, "gyroscope")
    assert m[990:1011, 0].all() and m.sum() == 21
    assert infer_full_scale(x, "gyroscope") is None    # that level defines no sensor range


def test_equal_quantised_maxima_of_a_smooth_accelerometer_peak_are_not_clipping():
    """Issue 10: a false accelerometer-clipping "bad" at 2.2 g on a ±24 g sensor (two equal quantised
    maxima). 2.2 g is no full scale of that sensor (2^15 steps = 24 g) nor a standard range; at exactly
    2 g (a standard range) the neighbours bend down to the top. 200 noisy peaks of random widths each."""
    rng = np.random.default_rng(10)
    lsb_g = 48.0 / 65536.0
    t = np.arange(-1.0, 1.0, 1e-3)
    for peak_g in (2.2, 2.0):
        for _ in range(200):
            width = rng.uniform(0.03, 0.5)
            f = np.stack([peak_g * np.exp(-t**2 / (2 * width**2)), 0.3 * np.sin(3 * t), 1.0 + 0 * t], axis=1)
            q = np.round((f + rng.normal(0.0, 0.0034, f.shape)) / lsb_g) * lsb_g
            i = int(np.argmax(q[:, 0]))
            q[i + 1, 0] = q[i, 0]                       # two equal maxima
            assert not clipped_mask(q * G, None, "accelerometer").any(), (peak_g, width)


def test_accelerometer_clipping_at_its_range_is_found():
    """A ±16 g sensor cut at 2^15 steps on one axis, the other axes fine; found from the data and from the
    declared range."""
    lsb_g = 32.0 / 65536.0
    t = np.arange(-0.5, 0.5, 1e-3)
    f = np.stack([25.0 * np.exp(-t**2 / (2 * 0.02**2)), 5 * np.sin(9 * t), 1.0 + 0 * t], axis=1)
    f = f + np.random.default_rng(3).normal(0.0, 0.004, f.shape)
    q = np.clip(np.round(f / lsb_g), -32768, 32767) * lsb_g * G
    truth = np.abs(f[:, 0]) * G >= 32767 * lsb_g * G
    inferred = clipped_axes(q, None, "accelerometer")
    declared = clipped_axes(q, 16 * G, "accelerometer")
    np.testing.assert_array_equal(inferred[:, 0], truth)
    assert not inferred[:, 1:].any()
    assert declared[truth, 0].all()
    assert infer_full_scale(q, "accelerometer") == pytest.approx(16 * G, rel=1e-3)


# --------------------------------------------------------------------------------------------- the simulator
def test_clipping_is_found_where_the_simulator_clipped_at_a_nonstandard_range():
    """The quality module's session: ±2500 °/s is no standard range, but its plateau sits at 2^15 steps of
    its own quantisation; found from the data alone where the truth's rates exceed it (within a sample: the
    truth flags the noiseless rate)."""
    gyro = SensorSpec(range=2500.0, noise_density=0.005, bias_sd=0.5, bias_walk=0.002)
    sim = simulate_session(SimulationSettings(fs_hz=1000.0, n_throws=1, seed=54, gyro=gyro))
    truth = np.asarray(sim.truth["throws"][0]["quality"]["clipped_s"])
    assert truth.size > 0
    found = np.zeros(sim.recording.upper_arm.n_samples, dtype=bool)
    for imu in (sim.recording.upper_arm, sim.recording.forearm):
        found |= clipped_mask(imu.gyr_rps, None, "gyroscope")
        assert infer_full_scale(imu.gyr_rps, "gyroscope") in (None, pytest.approx(2500.0 * DEG, rel=1e-3))
        assert not clipped_mask(imu.acc_mps2, None, "accelerometer").any()
    t = sim.recording.upper_arm.t_s
    near = np.abs(t[found][None, :] - truth[:, None]).min(axis=1) <= 1.5e-3
    assert near.mean() > 0.95
    # and nothing outside the throw's clipped stretch
    assert np.abs(t[found][:, None] - truth[None, :]).min(axis=1).max() <= 1.5e-3


SEEDS = (21, 22, 23, 24)


def _pair(fs_hz: float, seed: int):
    """A pro-intensity session on a ±2000 °/s gyroscope and its truth: the same session at ±8000 °/s with
    the same 16-bit step of ±2000 °/s."""
    out = []
    for gyro in (SensorSpec(range=2000.0, noise_density=0.005, bias_sd=0.5, bias_walk=0.002),
                 SensorSpec(range=8000.0, noise_density=0.005, bias_sd=0.5, bias_walk=0.002,
                            lsb=4000.0 / 65536.0)):
        out.append(simulate_session(SimulationSettings(fs_hz=fs_hz, n_throws=2, seed=seed, gyro=gyro,
                                                       intensity=1.4)))
    return out


def score(fs_hz: float, seeds=SEEDS, settings: ClipSettings = ClipSettings()) -> dict:
    """Per IMU ("upper_arm", "forearm"): every clipped run's truth and recovery over ``seeds``, and the
    detection's mismatches with the truth's clipped samples."""
    out = {name: {"runs": [], "missed": 0, "extra": 0, "checked": 0} for name in ("upper_arm", "forearm")}
    for seed in seeds:
        sim, big = _pair(fs_hz, seed)
        for name in ("upper_arm", "forearm"):
            imu, ref = getattr(sim.recording, name), getattr(big.recording, name)
            w, w_true = imu.gyr_rps, ref.gyr_rps
            true_c = np.abs(w_true) >= FS_RPS
            # the premise: the same draws — equal wherever the ±2000 °/s sensor did not clip
            assert np.array_equal(w[~true_c], w_true[~true_c])
            c = clipped_axes(w, None, "gyroscope", settings)
            o = out[name]
            o["missed"] += int((true_c & ~c).sum())
            o["extra"] += int((c & ~true_c).sum())
            rec = recover_gyro(imu.t_s, w, c, None, settings)
            dt = 1.0 / fs_hz
            for r in rec.runs:
                s = int(np.searchsorted(imu.t_s, r.start_s))
                e = s + r.n
                k = r.axis
                true_peak = w_true[s:e, k][np.argmax(np.abs(w_true[s:e, k]))]
                o["checked"] += 1
                assert np.all(c[s:e, k])
                o["runs"].append({
                    "seed": seed, "axis": k, "n": r.n, "recovered": r.recovered, "reason": r.reason,
                    "true_peak": float(true_peak), "peak": r.peak_rps, "sigma": r.sigma_rps,
                    "plateau_err": abs(r.level_rps - true_peak) / abs(true_peak),
                    "flagged": bool(rec.unrecoverable[s:e].all()) if not r.recovered else True,
                    "angle_before_deg": abs(np.sum(w_true[s:e, k] - w[s:e, k])) * dt / DEG,
                    "angle_after_deg": abs(np.sum(w_true[s:e, k] - rec.gyr_rps[s:e, k])) * dt / DEG,
                })
    return out


def summary(out: dict) -> dict:
    """Recovered share, peak errors (relative), ±2σ coverage, and the missing rotation angle per run."""
    res = {}
    for name, o in out.items():
        runs = o["runs"]
        rec = [r for r in runs if r["recovered"]]
        err = np.array([abs(r["peak"] - r["true_peak"]) / abs(r["true_peak"]) for r in rec])
        cover = np.array([abs(r["peak"] - r["true_peak"]) <= 2 * r["sigma"] for r in rec])
        res[name] = {
            "runs": len(runs), "recovered": len(rec), "share": len(rec) / max(len(runs), 1),
            "err_median": float(np.median(err)) if rec else np.nan,
            "err_p90": float(np.percentile(err, 90)) if rec else np.nan,
            "err_max": float(err.max()) if rec else np.nan,
            "plateau_err_median": float(np.median([r["plateau_err"] for r in rec])) if rec else np.nan,
            "within_2sigma": float(cover.mean()) if rec else np.nan,
            "angle_before_max_deg": max((r["angle_before_deg"] for r in rec), default=np.nan),
            "angle_after_max_deg": max((r["angle_after_deg"] for r in rec), default=np.nan),
            "missed": o["missed"], "extra": o["extra"],
            "unflagged": sum(not r["flagged"] for r in runs),
        }
    return res


#: Stated bounds per rate and IMU: (least recovered share of the runs, largest relative peak error of a
#: recovered run, least share of recovered runs whose true peak lies within ±2σ). Measured on SEEDS:
#: upper arm 15/15 runs recovered at both rates, peak errors ≤ 1.3 % (1 kHz) and ≤ 2.3 % (250 Hz); forearm
#: 12/24 and 7/24, ≤ 5.0 % and ≤ 2.6 %; all true peaks within ±2σ. On seeds 1–8, not in the suite
#: (``score(fs_hz, seeds=range(1, 9))``, 1 min): upper arm 19/21 at both rates, ≤ 2.3 % and ≤ 3.7 %; forearm
#: 15/38 and 7/38, ≤ 5.5 % and ≤ 6.6 %; all within ±2σ. (With 3 throws per seed: upper arm ≥ 89 %, ≤ 5.9 %;
#: forearm 51 % and 15 %, ≤ 11.6 %, ≥ 95 % within ±2σ.) The forearm's refusals are physics, not tuning:
#: its rate is the sum of three lobes about axes that move against each other, and its main episode clips
#: two or three axes at once (module docstring).
BOUNDS = {
    (1000.0, "upper_arm"): (0.80, 0.08, 0.90),
    (1000.0, "forearm"): (0.30, 0.15, 0.90),
    (250.0, "upper_arm"): (0.80, 0.08, 0.90),
    (250.0, "forearm"): (0.15, 0.15, 0.90),
}


@pytest.mark.parametrize("fs_hz", [1000.0, 250.0])
def test_recovery_against_the_truth_of_pro_intensity_sessions(fs_hz):
    res = summary(score(fs_hz))
    for name, r in res.items():
        least_share, max_err, least_cover = BOUNDS[(fs_hz, name)]
        assert r["runs"] >= 6, (name, r)
        # detection: every sample the truth exceeded ±2000 °/s at, and nothing else
        assert r["missed"] == 0 and r["extra"] == 0, (name, r)
        # every run is either recovered or flagged unrecoverable over all its samples
        assert r["unflagged"] == 0, (name, r)
        assert r["share"] >= least_share, (name, r)
        if r["recovered"]:
            assert r["err_max"] <= max_err, (name, r)
            assert r["within_2sigma"] >= least_cover, (name, r)
            assert r["err_median"] < 0.25 * r["plateau_err_median"], (name, r)   # far better than the plateau
            assert r["angle_after_max_deg"] < 0.5 * r["angle_before_max_deg"], (name, r)
