"""Zero-phase low-pass and the switchable cut-off filter (seed §6): Table 10's coefficients, analytic gain and
phase, no step at a switch, the ordering of Tables 11–12 on a simulated throw, an adaptive threshold,
invariants (hypothesis).

Print the Tables 11–12-style comparison with ``python tests/motion/test_filters.py``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings as hyp_settings, strategies as st
from hypothesis.extra.numpy import arrays
from scipy.signal import filtfilt

from throwlab.motion.filters import (
    SwitchableFilterSettings,
    butter_coefficients,
    lowpass,
    min_samples,
    switchable_lowpass,
)

FS_HZ = 250.0          # the seed's IMU rate
T0_S = 4.0             # time of the throw's peak angular rate
SEEDS = range(5)


# --------------------------------------------------------------------------------------------------------------
# A simulated throw: one axis of angular rate (any unit; think °/s or gyro digits)
# --------------------------------------------------------------------------------------------------------------

def throw_signal(noise: float, seed: int = 0, peak: float = 800.0, width_s: float = 0.025,
                 vibration: float = 0.0, vibration_phase: float = 0.0):
    """8 s at 250 Hz: a quiet baseline (±20 sway at 0.2 Hz, a slow −150 cocking dip 0.35 s before the throw)
    and a short fast burst (a Gaussian peak of ``peak`` with σ = ``width_s``, a deceleration trough of −peak/3,
    a follow-through bump of +peak/9), plus white Gaussian noise of σ ``noise`` and an optional sinusoidal
    vibration at 0.2 Nyquist (0.1 cycles/sample).

    Returns t_s (N,), the noiseless signal (N,), the noisy one (N,) and the (N,) bool dynamic period of the
    truth, [T0 − 4·width, T0 + 12·width].
    """
    t = np.arange(int(8.0 * FS_HZ)) / FS_HZ

    def bump(tc: float, s: float) -> np.ndarray:
        return np.exp(-0.5 * ((t - tc) / s) ** 2)

    w = width_s
    slow = 20.0 * np.sin(2 * np.pi * 0.2 * t) - 150.0 * bump(T0_S - 0.35, 0.12)
    fast = peak * (bump(T0_S, w) - bump(T0_S + 3.5 * w, 1.25 * w) / 3.0 + bump(T0_S + 7 * w, 1.75 * w) / 9.0)
    truth = slow + fast + vibration * np.sin(2 * np.pi * 0.1 * np.arange(t.size) + vibration_phase)
    noisy = truth + noise * np.random.default_rng(seed).standard_normal(t.size)
    dynamic = (t >= T0_S - 4 * w) & (t <= T0_S + 12 * w)
    return t, truth, noisy, dynamic


def _rmse(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(e**2)))


def _big_extrema(v: np.ndarray, where: np.ndarray, frac: float = 0.25) -> np.ndarray:
    """Indices of the local extrema of |v| inside ``where`` at least ``frac`` of the largest one (the spikes)."""
    idx = np.flatnonzero(where)
    m = np.abs(v[idx])
    loc = idx[1:-1][(m[1:-1] >= m[:-2]) & (m[1:-1] >= m[2:])]
    return loc[np.abs(v[loc]) >= frac * np.abs(v[loc]).max()]


def _peak_errors_pct(y: np.ndarray, truth: np.ndarray, loc: np.ndarray, win: int = 2) -> np.ndarray:
    """Seed eq. 72 per spike: |p_f − p_b| / |p_b| · 100, p_f the filtered extremum of the same sign within ±win
    samples of the true spike."""
    seg = np.stack([y[i - win:i + win + 1] for i in loc]) * np.sign(truth[loc])[:, None]
    return np.abs(seg.max(axis=1) - np.abs(truth[loc])) / np.abs(truth[loc]) * 100.0


def compare_filters(noise: float = 10.0, seed: int = 0) -> dict:
    """Tables 11–12 on one simulated throw: for SLP (switchable, defaults), LP (0.1 Nyquist) and none, the RMSE
    against the noiseless signal in the quiet and dynamic periods and the peak errors (eq. 72), both for the
    angular rate itself and for its derivative (angular acceleration, central differences, unit/s — the
    seed's Tables 11–12 are on the derivative)."""
    t, truth, x, dyn = throw_signal(noise, seed)
    ys = {"SLP": switchable_lowpass(x, FS_HZ).filtered, "LP": lowpass(x, 0.1), "none": x}
    acc_truth = np.gradient(truth, 1.0 / FS_HZ)
    loc_rate, loc_acc = _big_extrema(truth, dyn), _big_extrema(acc_truth, dyn)
    out = {}
    for name, y in ys.items():
        acc = np.gradient(y, 1.0 / FS_HZ)
        out[name] = {
            "rate_quiet": _rmse((y - truth)[~dyn]), "rate_dynamic": _rmse((y - truth)[dyn]),
            "acc_quiet": _rmse((acc - acc_truth)[~dyn]), "acc_dynamic": _rmse((acc - acc_truth)[dyn]),
            "rate_peaks_pct": _peak_errors_pct(y, truth, loc_rate),
            "acc_peaks_pct": _peak_errors_pct(acc, acc_truth, loc_acc),
        }
    return out


# --------------------------------------------------------------------------------------------------------------
# 4. Against the seed's Table 10 and scipy
# --------------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("cutoff, a_seed, b_seed", [
    (0.1, [1, -2.3741, 1.9294, -0.5321], [0.0029, 0.0087, 0.0087, 0.0029]),
    (0.3, [1, -1.1619, 0.6959, -0.1378], [0.0495, 0.1486, 0.1486, 0.0495]),
])
def test_butter_coefficients_are_the_seeds_table_10(cutoff, a_seed, b_seed):
    """Order 3, cut-off as a fraction of Nyquist: equal to Table 10 to its 4 decimals (|Δ| ≤ 5e-5)."""
    b, a = butter_coefficients(3, cutoff)
    np.testing.assert_allclose(a, a_seed, rtol=0, atol=5e-5)
    np.testing.assert_allclose(b, b_seed, rtol=0, atol=5e-5)


@pytest.mark.parametrize("cutoff", [0.1, 0.3])
def test_lowpass_is_filtfilt_of_the_table_10_filter(cutoff):
    """The second-order-section filter equals scipy's filtfilt with Table 10's (b, a) and the same padding
    (12 samples, odd extension) to 1e-9 of the signal's scale."""
    x = np.random.default_rng(3).standard_normal((500, 2)) * [1.0, 300.0]
    b, a = butter_coefficients(3, cutoff)
    ref = filtfilt(b, a, x, axis=0, padtype="odd", padlen=12)
    np.testing.assert_allclose(lowpass(x, cutoff), ref, rtol=0, atol=1e-9 * 300.0)


@pytest.mark.parametrize("order", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("cutoff", [0.05, 0.2, 0.5, 0.9])
def test_lowpass_is_scipys_sosfiltfilt(order, cutoff):
    """The cached-design fast path is scipy's sosfiltfilt (same padding), for 1-D and 2-D input."""
    from scipy.signal import butter, sosfiltfilt

    x = np.random.default_rng(order).standard_normal((400, 3)) * [1.0, 50.0, 1e-3]
    sos = butter(order, cutoff, output="sos")
    pad = 3 * (order + 1)
    np.testing.assert_allclose(lowpass(x, cutoff, order=order), sosfiltfilt(sos, x, axis=0, padlen=pad),
                               rtol=1e-12, atol=1e-12 * 50.0)
    np.testing.assert_allclose(lowpass(x[:, 1], cutoff, order=order), sosfiltfilt(sos, x[:, 1], padlen=pad),
                               rtol=1e-12, atol=1e-12 * 50.0)


# --------------------------------------------------------------------------------------------------------------
# 1. Analytically known responses
# --------------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("cutoff", [0.1, 0.3])
@pytest.mark.parametrize("f_over_cutoff, gain_lo, gain_hi", [(0.25, 0.999, 1.0 + 1e-9), (1.0, 0.4995, 0.5005),
                                                             (2.0, 0.0, 0.02)])
def test_sinusoid_gain_is_H_squared_with_zero_phase(cutoff, f_over_cutoff, gain_lo, gain_hi):
    """A sinusoid comes out in phase (quadrature part < 1e-3 of its amplitude) with the forward–backward gain
    |H|²: 1 well below the cut-off (≥ 0.999), exactly 0.5 at the cut-off (±5e-4), ≤ 0.02 at twice the cut-off
    (order 3). Measured by least squares on the middle half of a 4000-sample record (away from the padding)."""
    n = np.arange(4000)
    phase = 2 * np.pi * (cutoff * f_over_cutoff / 2.0) * n + 0.7
    y = lowpass(3.0 * np.cos(phase), cutoff)
    mid = slice(1000, 3000)
    basis = np.stack([np.cos(phase[mid]), np.sin(phase[mid])], axis=1)
    (c, s), *_ = np.linalg.lstsq(basis, y[mid], rcond=None)
    assert gain_lo <= c / 3.0 <= gain_hi
    assert abs(s) < 1e-3 * 3.0


@pytest.mark.parametrize("cutoff", [0.1, 0.3])
def test_zero_phase_symmetric_pulse_stays_centred(cutoff):
    """A symmetric pulse stays symmetric about its centre (|y[c−k] − y[c+k]| < 1e-9 · peak) and peaks at it;
    a one-pass filter of this order would move the peak by its group delay (several samples)."""
    n = np.arange(1001)
    x = 500.0 * np.exp(-0.5 * ((n - 500) / 4.0) ** 2)
    y = lowpass(x, cutoff)
    assert int(np.argmax(y)) == 500
    np.testing.assert_allclose(y[500 - 400:500], y[501:901][::-1], rtol=0, atol=1e-9 * 500.0)


def test_switchable_filter_is_zero_phase():
    """A mirror-symmetric noisy record (pulse + noise mirrored about the centre between samples 1000 and 1001)
    gives a mirror-symmetric stage mask (db1 pairs map onto pairs) and output (|Δ| < 1e-6 · peak away from the
    first and last 100 samples, where the forward–backward order of the passes breaks the mirror), whose peak
    is at the two central samples: the switch does not shift the burst."""
    n = 2002
    c = (n - 1) / 2.0
    i = np.arange(n)
    half = np.random.default_rng(5).standard_normal(n // 2) * 10.0
    noise = np.concatenate([half, half[::-1]])
    x = 800.0 * np.exp(-0.5 * ((i - c) / 6.0) ** 2) + noise
    r = switchable_lowpass(x, FS_HZ)
    assert r.dynamic[1000] and not r.dynamic[:600].any()
    np.testing.assert_array_equal(r.dynamic, r.dynamic[::-1])
    np.testing.assert_allclose(r.filtered[100:-100], r.filtered[::-1][100:-100], rtol=0, atol=1e-6 * 800.0)
    assert int(np.argmax(r.filtered)) in (1000, 1001)


# --------------------------------------------------------------------------------------------------------------
# No step at the switch
# --------------------------------------------------------------------------------------------------------------

def _stage_edges(weight: np.ndarray) -> np.ndarray:
    """Indices where the weight leaves 0 or reaches 1 (the ends of each cross-fade ramp)."""
    leave0 = np.flatnonzero(np.diff((weight > 0).view(np.int8)) != 0)
    reach1 = np.flatnonzero(np.diff((weight >= 1).view(np.int8)) != 0)
    return np.concatenate([leave0, reach1])


def _max_jump(v: np.ndarray, e: int, half: int = 15) -> float:
    return float(np.abs(np.diff(v[e - half:e + half + 1])).max())


@pytest.mark.parametrize("seed", SEEDS)
def test_no_step_at_the_switch_on_a_noisy_throw(seed):
    """Within ±15 samples of each end of each cross-fade, the output's largest sample-to-sample change is no
    larger than the noisy input's own there; the weight is in [0, 1], 1 on the dynamic stage, and changes by at
    most 2/n_fade per sample (n_fade = crossfade_s · fs = 10), where a hard switch changes it by 1."""
    _, _, x, _ = throw_signal(10.0, seed)
    r = switchable_lowpass(x, FS_HZ)
    edges = _stage_edges(r.weight)
    assert edges.size == 4                       # one dynamic stretch: in-ramp start/end, out-ramp start/end
    for e in edges:
        assert _max_jump(r.filtered, e) <= _max_jump(x, e)
    assert r.weight.min() >= 0.0 and r.weight.max() <= 1.0 and np.all(r.weight[r.dynamic] == 1.0)
    assert np.abs(np.diff(r.weight)).max() <= 2.0 / 10


@pytest.mark.parametrize("phase", np.linspace(0, 2 * np.pi, 8, endpoint=False))
def test_no_step_at_the_switch_with_a_vibration_only_the_dynamic_filter_keeps(phase):
    """Noiseless throw plus a 15-unit vibration at 0.2 Nyquist (kept by the 0.3 filter, removed by the 0.1 one,
    so the two filtered signals differ by up to ±15 at a switch): with the cross-fade the output's largest
    jump within ±15 samples of each switch is no larger than the input's own there, for every phase."""
    _, _, x, _ = throw_signal(0.0, vibration=15.0, vibration_phase=phase)
    r = switchable_lowpass(x, FS_HZ)
    edges = _stage_edges(r.weight)
    assert edges.size == 4
    for e in edges:
        assert _max_jump(r.filtered, e) <= _max_jump(x, e)


def test_a_hard_switch_would_fail_the_step_criterion():
    """The criterion above has teeth: the seed's hard switch (crossfade_s = 0) on the same signals puts a step
    larger than the input's own largest jump near at least one switch for some phase."""
    hard = SwitchableFilterSettings(crossfade_s=0.0)
    worst = 0.0
    for phase in np.linspace(0, 2 * np.pi, 8, endpoint=False):
        _, _, x, _ = throw_signal(0.0, vibration=15.0, vibration_phase=phase)
        r = switchable_lowpass(x, FS_HZ, hard)
        edges = np.flatnonzero(np.diff(r.dynamic.view(np.int8)) != 0)
        worst = max(worst, max(_max_jump(r.filtered, e) / _max_jump(x, e) for e in edges))
    assert worst > 1.1


# --------------------------------------------------------------------------------------------------------------
# 2. The seed's Tables 11–12 ordering on a simulated throw
# --------------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", range(20))
def test_switchable_beats_lowpass_and_no_filter_like_tables_11_12(seed):
    """Throw peak 800, noise σ 10, 20 noise draws; the spikes are the rate's main peak (≈ 774) and
    trough (≈ −271).
    Angular rate: SLP's dynamic-period RMSE is at most half LP's (measured over 200 draws: 4.5 vs 18.1 on
    average) and below no filtering's (≈ 10); SLP's worst spike error is below LP's worst and under 7 %
    (200 draws: ≤ 5.3 %), and on the main peak SLP's error is below LP's (LP flattens it by 6–8 %); in the quiet
    period SLP stays within 1.25× of LP and at most half of no filtering. Angular acceleration (the seed's
    domain): dynamic RMSE SLP < LP < none, Table 11's ordering (200 draws: 495 < 1398 < 1756 on average)."""
    m = compare_filters(10.0, seed)
    slp, lp, none = m["SLP"], m["LP"], m["none"]
    assert slp["rate_dynamic"] * 2.0 <= lp["rate_dynamic"]
    assert slp["rate_dynamic"] < none["rate_dynamic"]
    assert slp["rate_peaks_pct"].max() < lp["rate_peaks_pct"].max()
    assert slp["rate_peaks_pct"][0] < lp["rate_peaks_pct"][0]
    assert slp["rate_peaks_pct"].max() < 7.0
    assert slp["rate_quiet"] <= 1.25 * lp["rate_quiet"] and slp["rate_quiet"] <= 0.5 * none["rate_quiet"]
    assert slp["acc_dynamic"] < lp["acc_dynamic"] < none["acc_dynamic"]


# --------------------------------------------------------------------------------------------------------------
# The threshold adapts
# --------------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("peak, noise", [(800.0, 1.0), (800.0, 10.0), (3000.0, 0.1), (3000.0, 5.0)])
def test_threshold_adapts_to_the_noise(peak, noise):
    """The same defaults at noise σ 1 and 10 (a ×10 step) on an 800-unit throw, and at 0.1 and 5 °/s on a
    3000 °/s one: the burst core (|t − T0| ≤ 2·width) is dynamic, the baseline more than 0.8 s before or 0.5 s
    after it is quiet, and the threshold is 3–6× the noise σ (universal threshold √(2 ln 1000) = 3.7, raised a
    little by the sway's own detail at the lowest noise)."""
    t, _, x, _ = throw_signal(noise, peak=peak)
    r = switchable_lowpass(x, FS_HZ)
    assert r.dynamic[np.abs(t - T0_S) <= 0.05].all()
    assert not r.dynamic[(t < T0_S - 0.8) | (t > T0_S + 0.5)].any()
    assert 3.0 * noise <= float(r.threshold) <= 6.0 * noise


def test_a_fixed_threshold_does_not_adapt():
    """Teeth for the test above: a seed-style fixed threshold tuned on noise σ 1 (5 units) calls much of the
    baseline dynamic when the noise is ×10."""
    t, _, x, _ = throw_signal(10.0)
    r = switchable_lowpass(x, FS_HZ, SwitchableFilterSettings(threshold_override=5.0))
    assert r.dynamic[(t < T0_S - 0.8) | (t > T0_S + 0.5)].mean() > 0.5


def test_the_unit_does_not_matter():
    """The signal ×100 (e.g. another unit) gives exactly the same stages and weights, and threshold, σ and
    output ×100 (relative 1e-12)."""
    _, _, x, _ = throw_signal(10.0)
    r1, r100 = switchable_lowpass(x, FS_HZ), switchable_lowpass(100.0 * x, FS_HZ)
    np.testing.assert_array_equal(r1.dynamic, r100.dynamic)
    np.testing.assert_array_equal(r1.weight, r100.weight)
    np.testing.assert_allclose(r100.threshold, 100.0 * r1.threshold, rtol=1e-12)
    np.testing.assert_allclose(r100.noise_sigma, 100.0 * r1.noise_sigma, rtol=1e-12)
    np.testing.assert_allclose(r100.filtered, 100.0 * r1.filtered, rtol=1e-12, atol=1e-10 * 80000)


def test_pure_noise_stays_quiet():
    """200 records of 2000 samples of pure white noise: at most 2 % get any dynamic sample with the default
    two-exceedance rule (≈ 0.2 % expected), while single exceedances of the universal threshold alone
    (min_exceedances = 1) flag 8–30 % of them (≈ 1/√(π ln 1000) ≈ 21 % expected)."""
    one = SwitchableFilterSettings(min_exceedances=1)
    flagged_default = flagged_one = 0
    for seed in range(200):
        x = np.random.default_rng(1000 + seed).standard_normal(2000)
        flagged_default += switchable_lowpass(x, FS_HZ).dynamic.any()
        flagged_one += switchable_lowpass(x, FS_HZ, one).dynamic.any()
    assert flagged_default <= 4
    assert 16 <= flagged_one <= 60


def test_a_quantised_sensor_below_one_lsb_stays_quiet():
    """Integer readings with 0.25-LSB noise (median |detail| = 0): the quantisation floor on σ keeps the record
    quiet; with a throw of 800 LSB added, the burst core is dynamic."""
    rng = np.random.default_rng(8)
    quiet = np.round(0.25 * rng.standard_normal(2000))
    assert np.median(np.abs(quiet[0::2] - quiet[1::2])) == 0.0
    assert not switchable_lowpass(quiet, FS_HZ).dynamic.any()
    t, truth, _, _ = throw_signal(0.0)
    r = switchable_lowpass(np.round(truth + 0.25 * rng.standard_normal(truth.size)), FS_HZ)
    assert r.dynamic[np.abs(t - T0_S) <= 0.05].all()


# --------------------------------------------------------------------------------------------------------------
# Multi-axis input, limits, refusals
# --------------------------------------------------------------------------------------------------------------

def test_multi_axis_input_gets_one_common_mask_independent_of_each_columns_unit():
    """(N, 2): a throw on column 0, pure noise on column 1 in a unit 1000× larger. The common mask covers the
    burst core and not the baseline; scaling column 1 by another 1000 changes nothing in the mask; each column
    is filtered with the same weight. An (N, 1) input gives the (N,) result as a column."""
    t, _, x, _ = throw_signal(10.0)
    other = 1000.0 * np.random.default_rng(9).standard_normal(x.size)
    r = switchable_lowpass(np.stack([x, other], axis=1), FS_HZ)
    assert r.filtered.shape == (x.size, 2) and r.threshold.shape == (2,) and r.noise_sigma.shape == (2,)
    assert r.dynamic[np.abs(t - T0_S) <= 0.05].all()
    assert not r.dynamic[(t < T0_S - 0.8) | (t > T0_S + 0.5)].any()
    r_scaled = switchable_lowpass(np.stack([x, 1000.0 * other], axis=1), FS_HZ)
    np.testing.assert_array_equal(r.dynamic, r_scaled.dynamic)
    w = r.weight
    expect1 = (1 - w) * lowpass(other, 0.1) + w * lowpass(other, 0.3)
    np.testing.assert_allclose(r.filtered[:, 1], expect1, rtol=1e-12, atol=1e-9)
    r1, rk = switchable_lowpass(x, FS_HZ), switchable_lowpass(x[:, None], FS_HZ)
    assert r1.threshold.shape == () and rk.threshold.shape == (1,)
    np.testing.assert_array_equal(rk.filtered[:, 0], r1.filtered)
    np.testing.assert_array_equal(rk.dynamic, r1.dynamic)


def test_the_limits_are_the_two_plain_filters():
    """A huge threshold leaves everything quiet: exactly the 0.1 low-pass; threshold 0 on a noisy signal makes
    everything dynamic: exactly the 0.3 low-pass."""
    _, _, x, _ = throw_signal(10.0)
    r_q = switchable_lowpass(x, FS_HZ, SwitchableFilterSettings(threshold_scale=1e9))
    r_d = switchable_lowpass(x, FS_HZ, SwitchableFilterSettings(threshold_scale=0.0))
    assert not r_q.dynamic.any() and r_d.dynamic.all()
    np.testing.assert_array_equal(r_q.filtered, lowpass(x, 0.1))
    np.testing.assert_array_equal(r_d.filtered, lowpass(x, 0.3))


def test_short_signals_are_refused_with_the_minimum_length():
    """Order 3 pads 12 samples at each end: 12 samples are refused with a message giving 13; 13 are filtered."""
    assert min_samples(3) == 13
    with pytest.raises(ValueError, match="at least 13"):
        lowpass(np.zeros(12), 0.1)
    with pytest.raises(ValueError, match="at least 13"):
        switchable_lowpass(np.zeros((12, 3)), FS_HZ)
    assert lowpass(np.ones(13), 0.1).shape == (13,)
    assert switchable_lowpass(np.arange(13.0), FS_HZ).filtered.shape == (13,)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_samples_are_refused(bad):
    x = np.zeros((100, 2))
    x[40, 1] = bad
    with pytest.raises(ValueError, match="NaN or infinite"):
        lowpass(x, 0.1)
    with pytest.raises(ValueError, match="NaN or infinite"):
        switchable_lowpass(x, FS_HZ)


@pytest.mark.parametrize("call", [
    lambda: lowpass(np.zeros((100, 2, 2)), 0.1),
    lambda: lowpass(np.zeros(100), 1.0),
    lambda: lowpass(np.zeros(100), 0.1, order=0),
    lambda: butter_coefficients(3, 0.0),
    lambda: switchable_lowpass(np.zeros(100), 0.0),
    lambda: switchable_lowpass(np.zeros(100), FS_HZ, SwitchableFilterSettings(dynamic_cutoff_nyquist=1.2)),
    lambda: switchable_lowpass(np.zeros(100), FS_HZ, SwitchableFilterSettings(guard_s=-1.0)),
    lambda: switchable_lowpass(np.zeros(100), FS_HZ, SwitchableFilterSettings(min_exceedances=0)),
])
def test_bad_shapes_and_settings_are_refused(call):
    with pytest.raises(ValueError):
        call()


# --------------------------------------------------------------------------------------------------------------
# 3. Invariants (hypothesis)
# --------------------------------------------------------------------------------------------------------------

_shapes = st.one_of(st.tuples(st.integers(13, 300)),
                    st.tuples(st.integers(13, 300), st.integers(1, 3)))
_values = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


@hyp_settings(max_examples=60, deadline=None)
@given(x=arrays(np.float64, _shapes, elements=_values), fs=st.sampled_from([100.0, 250.0, 1000.0]))
def test_input_is_never_modified_and_shape_is_kept(x, fs):
    """Any finite (N,) or (N, k) input, N ≥ 13: the caller's array is bit-identical afterwards (also when it is
    read-only), outputs have its shape, are finite, and the (N,) mask/weight match N."""
    before = x.copy()
    x.setflags(write=False)
    y = lowpass(x, 0.1)
    r = switchable_lowpass(x, fs)
    np.testing.assert_array_equal(x, before)
    assert y.shape == x.shape and r.filtered.shape == x.shape
    assert r.dynamic.shape == (x.shape[0],) and r.weight.shape == (x.shape[0],)
    assert r.threshold.shape == x.shape[1:]
    assert np.isfinite(y).all() and np.isfinite(r.filtered).all()
    assert not r.filtered.flags.writeable


@hyp_settings(max_examples=60, deadline=None)
@given(c=_values, n=st.integers(13, 500), k=st.sampled_from([None, 1, 3]))
def test_constant_signals_pass_unchanged(c, n, k):
    """A constant comes out as itself (|Δ| ≤ 1e-10 · max(1, |c|)) from both filters, all quiet."""
    x = np.full(n if k is None else (n, k), c)
    tol = 1e-10 * max(1.0, abs(c))
    np.testing.assert_allclose(lowpass(x, 0.1), x, rtol=0, atol=tol)
    r = switchable_lowpass(x, FS_HZ)
    np.testing.assert_allclose(r.filtered, x, rtol=0, atol=tol)
    assert not r.dynamic.any()


def _print_table(title: str, m: dict) -> None:
    print(title)
    print(f"  {'':5} {'rate quiet':>11} {'rate dyn':>9} {'acc quiet':>10} {'acc dyn':>8}   "
          f"{'rate peak err % (peak, trough)':>30}   {'acc peak err % (3 spikes)':>26}")
    for name, v in m.items():
        print(f"  {name:5} {v['rate_quiet']:11.2f} {v['rate_dynamic']:9.2f} {v['acc_quiet']:10.0f} "
              f"{v['acc_dynamic']:8.0f}   {np.array2string(v['rate_peaks_pct'], precision=1):>30}   "
              f"{np.array2string(v['acc_peaks_pct'], precision=1):>26}")


if __name__ == "__main__":
    print(f"Simulated throw: peak 800 units, white noise σ 10, fs {FS_HZ:g} Hz, 8 s; dynamic period "
          f"[T0 − 0.1 s, T0 + 0.3 s]; rate in units, acceleration in units/s")
    for seed in SEEDS:
        _print_table(f"noise draw {seed}", compare_filters(10.0, seed))
    runs = [compare_filters(10.0, seed) for seed in range(200)]
    mean = {name: {k: np.mean([r[name][k] for r in runs], axis=0) for k in runs[0][name]} for name in runs[0]}
    _print_table("mean over 200 noise draws", mean)
