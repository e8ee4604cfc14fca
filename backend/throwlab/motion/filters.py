"""Zero-phase low-pass filtering of motion signals, and the seed's switchable cut-off filter (seed §6).

The plain filter is a Butterworth low-pass run forward and backward (``scipy.signal.sosfiltfilt``): zero phase,
magnitude response ``|H(f)|²`` (−6 dB at the cut-off, since each pass is −3 dB there). Cut-offs are fractions of
the Nyquist frequency, as in the seed's Table 10 (``0.1`` at 250 Hz is 12.5 Hz).

The switchable filter (SLP, seed §6.2, Figs. 49–53) runs two of them, a low cut-off for the quiet stages
(default 0.1) and a higher one for the dynamic stages (default 0.3), and uses each where it belongs:

1. **Stage detection.** One level of a ``db1`` (Haar) discrete wavelet transform (PyWavelets) gives the detail
   ``d_i = (x[2i] − x[2i+1]) / √2`` of each sample pair. For white noise of standard deviation σ the detail is
   noise of the same σ; a smooth quiet motion adds almost nothing; a fast event adds a lot.
2. **Adaptive threshold** (replaces the seed's hand-tuned ±100 digits). The detail's noise is estimated robustly
   by Donoho–Johnstone, ``σ = median(|d|) / 0.6745``, which ignores the fast event as long as it covers less
   than half of the record. A pair is dynamic when ``|d| > λ``, with the *universal threshold*
   ``λ = threshold_scale · σ · √(2 ln n)`` (n = number of detail coefficients). The universal threshold is the
   level pure noise of n coefficients stays below with a probability that goes to one as n grows, so a quiet
   record stays quiet whatever its length; a fixed ``k · σ`` would flag more false bursts in longer records.
   Because λ is proportional to σ, the rule does not depend on the signal's unit or its noise level:
   multiplying the signal by any c > 0 gives exactly the same stages. σ is never taken below the quantisation
   noise ``Δ/√12`` of the signal's smallest non-zero sample-to-sample change Δ, so a quantised sensor at rest
   whose noise is below one LSB (median |d| = 0) does not call every 1-LSB flicker dynamic. (With noise of
   0.3–0.5 LSB the floor underestimates σ and some quiet stretches get the dynamic cut-off; the cost is small,
   since such a signal has almost no noise to suppress.)
   A low-noise sensor therefore also calls ordinary moderate motions (a cocking phase) dynamic when their
   change per sample pair stands out of its noise: the criterion is "fast content above the noise", which is
   what decides whether the higher cut-off costs anything.
   Detection limit: a fast event is found when its change over one sample pair exceeds about √2·λ, i.e. about
   5σ per sample for records of a few thousand samples.
3. **Stage mask.** An exceedance counts only if at least ``min_exceedances`` (default 2) detail coefficients
   exceed λ within ±``guard_s`` of it: a fast event exceeds λ on many pairs, while pure noise exceeds the
   universal threshold on one isolated pair with a probability of ≈ 1/√(π ln n) (≈ 20 % per 1000
   coefficients), and on two within a guard window almost never (≈ 0.2 %, measured on 2000-sample records).
   Each pair's state goes to both its samples; dynamic stretches are widened by ``guard_s`` on each side (the
   detail exceeds λ only at the steepest parts of a throw; the guard makes the dynamic stage cover the whole
   fast event, and should be about the quiet filter's impulse-response half-length, 28 samples to 1 % at 0.1
   Nyquist, so the quiet filter's smear of the burst is hardly used: the default 0.1 s is 25 samples at
   250 Hz, and the cross-fade ramps down over 10 more). Quiet gaps shorter than ``min_quiet_s``
   are then filled, so one throw is one dynamic stretch and the cut-off does not flicker.
4. **Cross-fade, no step.** The output is ``(1 − w)·y_quiet + w·y_dynamic``. The weight ``w`` is 1 on the dynamic
   stretches, 0 on the quiet ones, and between them rises smoothly (a box convolved with a Hann window, so ``w``
   and its slope are continuous) over ``crossfade_s`` *on the quiet side* of each boundary: the dynamic stage
   keeps the dynamic filter all the way to its edges. The seed switched hard (``crossfade_s = 0`` here), which
   puts a step of ``y_dynamic − y_quiet`` into the output at every switch.

Multi-axis input ``(N, k)`` gets one common stage mask: each column's detail is divided by its own σ, and a pair
is dynamic when the largest normalised magnitude over the columns exceeds ``threshold_scale · √(2 ln(n·k))``
(the universal threshold over all n·k coefficients), so columns in different units or with different noise
count equally. The per-column thresholds ``λ_j = σ_j · threshold_scale · √(2 ln(n·k))`` are reported.

Short signals: a zero-phase filter of order m pads each end with ``3·(m + 1)`` samples (12 for order 3, the
``filtfilt`` default), so it needs at least ``3·(m + 1) + 1`` samples; shorter input is refused with a
``ValueError`` that says so (no silent fallback to a shorter padding, whose edge transients would not be
comparable). NaN or infinite samples are refused with a ``ValueError`` too. The caller's arrays are never
modified; output arrays are float64 and read-only.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import pywt
from scipy.ndimage import convolve1d, maximum_filter1d
from scipy.signal import butter, sosfilt, sosfilt_zi

_MAD_TO_SIGMA = 0.6745  # median(|N(0, 1)|)


@dataclass(frozen=True)
class SwitchableFilterSettings:
    """Settings of :func:`switchable_lowpass`; the defaults are the seed's filters with an adaptive threshold.

    quiet_cutoff_nyquist, dynamic_cutoff_nyquist: Butterworth cut-offs as fractions of Nyquist, in (0, 1)
        (seed Table 10: 0.1 and 0.3).
    order: Butterworth order of each pass (seed: 3).
    threshold_scale: multiple of the universal threshold σ·√(2 ln n) on the db1 detail (1.0 = Donoho–Johnstone).
    threshold_override: absolute detail threshold in the signal's unit (the seed used 100 digits), or None for
        the adaptive threshold. Applied to every column of (N, k) input.
    min_exceedances: a dynamic stretch needs at least this many detail coefficients above the threshold within
        ±guard_s of each other (1 = every single exceedance counts, as in the seed).
    guard_s: s, dynamic stretches are widened by this on each side.
    min_quiet_s: s, quiet gaps shorter than this (after the guard) become dynamic.
    crossfade_s: s, length of the smooth weight ramp on the quiet side of each stage boundary (0 = hard switch,
        as in the seed).
    """

    quiet_cutoff_nyquist: float = 0.1
    dynamic_cutoff_nyquist: float = 0.3
    order: int = 3
    threshold_scale: float = 1.0
    threshold_override: float | None = None
    min_exceedances: int = 2
    guard_s: float = 0.1
    min_quiet_s: float = 0.2
    crossfade_s: float = 0.04


@dataclass(frozen=True)
class SwitchableResult:
    """Output of :func:`switchable_lowpass` (all arrays float64/bool, read-only).

    filtered: same shape as the input, (N,) or (N, k), in the input's unit.
    dynamic: (N,) bool, the stage mask (True = dynamic) after guard widening and gap filling.
    weight: (N,) in [0, 1], the dynamic filter's share of each output sample (1 on ``dynamic``).
    threshold: shape ``x.shape[1:]`` (() or (k,)), the detail threshold λ used, in the input's unit.
    noise_sigma: shape ``x.shape[1:]``, the robust noise estimate σ of the db1 detail, in the input's unit.
    """

    filtered: np.ndarray
    dynamic: np.ndarray
    weight: np.ndarray
    threshold: np.ndarray
    noise_sigma: np.ndarray


def _padlen(order: int) -> int:
    """Samples of odd-extension padding at each end (``filtfilt``'s default for an order-``order`` filter)."""
    return 3 * (order + 1)


def min_samples(order: int = 3) -> int:
    """Fewest samples a zero-phase low-pass of this order accepts: ``3·(order + 1) + 1`` (13 for order 3)."""
    return _padlen(order) + 1


def _check_design(order: int, cutoff_nyquist: float) -> None:
    if not (isinstance(order, (int, np.integer)) and order >= 1):
        raise ValueError(f"filter order must be an integer ≥ 1, got {order!r}")
    if not (0.0 < cutoff_nyquist < 1.0):
        raise ValueError(f"cut-off must be a fraction of Nyquist in (0, 1), got {cutoff_nyquist!r}")


def _signal(x: np.ndarray, order: int) -> np.ndarray:
    """Validated float64 copy-free view of (N,) or (N, k) ``x``; raises ValueError for bad input."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim not in (1, 2):
        raise ValueError(f"signal must be (N,) or (N, k) time-first, got shape {a.shape}")
    n_min = min_samples(order)
    if a.shape[0] < n_min:
        raise ValueError(f"signal has {a.shape[0]} samples; a zero-phase order-{order} low-pass needs at "
                         f"least {n_min} (it pads {_padlen(order)} samples at each end)")
    if a.ndim == 2 and a.shape[1] == 0:
        raise ValueError("signal has no columns")
    if not np.isfinite(a).all():
        raise ValueError("signal contains NaN or infinite samples; bridge or drop them before filtering")
    return a


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def butter_coefficients(order: int, cutoff_nyquist: float) -> tuple[np.ndarray, np.ndarray]:
    """Transfer-function coefficients ``(b, a)`` of a digital Butterworth low-pass (seed eq. 71, Table 10).

    order: ≥ 1; cutoff_nyquist: cut-off as a fraction of Nyquist in (0, 1). Returns two (order + 1,) arrays,
    ``a[0] = 1``. For reporting and comparison; the filters here use the same design in second-order sections.
    """
    _check_design(order, cutoff_nyquist)
    b, a = butter(order, cutoff_nyquist, btype="low", output="ba")
    return _readonly(np.asarray(b, dtype=np.float64)), _readonly(np.asarray(a, dtype=np.float64))


@functools.lru_cache(maxsize=64)
def _design(order: int, cutoff_nyquist: float) -> tuple[np.ndarray, np.ndarray]:
    """The design in second-order sections and its steady-state initial conditions for a unit step
    (``sosfilt_zi``, (sections, 2)), made once per (order, cut-off): the pipeline filters every throw with
    the same two."""
    sos = butter(order, cutoff_nyquist, btype="low", output="sos")
    return sos, sosfilt_zi(sos)  # callers only read them


def _lowpass(a: np.ndarray, cutoff_nyquist: float, order: int) -> np.ndarray:
    """``sosfiltfilt(sos, a, axis=0, padtype="odd", padlen=_padlen(order))`` step by step, with the same
    result (bitwise): odd extension, forward pass, backward pass, each started in the steady state of its
    first sample. Written out so that the initial conditions come from the cached design; ``sosfiltfilt``
    derives them again on every call, which was half its time on a throw's few hundred samples."""
    sos, zi = _design(order, float(cutoff_nyquist))
    zi = zi.reshape(zi.shape + (1,) * (a.ndim - 1))     # broadcast over the columns of (N, k) input
    n = _padlen(order)
    ext = np.concatenate([2 * a[:1] - a[n:0:-1], a, 2 * a[-1:] - a[-2:-n - 2:-1]])
    y, _ = sosfilt(sos, ext, axis=0, zi=zi * ext[0])
    y, _ = sosfilt(sos, y[::-1], axis=0, zi=zi * y[-1])
    return y[::-1][n:-n]


def lowpass(x: np.ndarray, cutoff_nyquist: float, *, order: int = 3) -> np.ndarray:
    """Zero-phase Butterworth low-pass (forward–backward, odd-extension padding of ``3·(order + 1)`` samples).

    x: (N,) or (N, k) time-first, any unit, N ≥ ``min_samples(order)`` (13 for order 3), finite.
    cutoff_nyquist: cut-off as a fraction of Nyquist in (0, 1) (Hz = cutoff_nyquist · fs_hz / 2); the
        forward–backward response is ``|H(f)|²``: gain 0.5 at the cut-off, 1 at DC, zero phase everywhere.
    Returns a new read-only float64 array of x's shape, in x's unit. Raises ValueError for short, non-finite
    or wrongly shaped input and for a bad design.
    """
    _check_design(order, cutoff_nyquist)
    a = _signal(x, order)
    return _readonly(_lowpass(a, cutoff_nyquist, order))


def _detail(a: np.ndarray) -> np.ndarray:
    """(N // 2, k) level-1 db1 detail of (N, k) ``a`` (only whole sample pairs)."""
    m = 2 * (a.shape[0] // 2)
    _, d = pywt.dwt(a[:m], "db1", axis=0)
    return d


def _noise_sigma(a: np.ndarray, d: np.ndarray) -> np.ndarray:
    """(k,) Donoho–Johnstone σ of each column's detail, floored at the quantisation noise Δ/√12."""
    sigma = np.median(np.abs(d), axis=0) / _MAD_TO_SIGMA
    steps = np.abs(np.diff(a, axis=0))
    steps = np.where(steps > 0.0, steps, np.inf)
    quantum = steps.min(axis=0)
    floor = np.where(np.isfinite(quantum), quantum, 0.0) / np.sqrt(12.0)
    return np.maximum(sigma, floor)


def _fill_short_quiet(dynamic: np.ndarray, n_min: int) -> np.ndarray:
    """Quiet runs shorter than ``n_min`` samples become dynamic (only if anything is dynamic)."""
    if n_min <= 1 or not dynamic.any() or dynamic.all():
        return dynamic
    n = dynamic.shape[0]
    change = np.flatnonzero(dynamic[1:] != dynamic[:-1]) + 1
    starts = np.concatenate([[0], change])
    lengths = np.diff(np.concatenate([starts, [n]]))
    state = dynamic[starts] | (lengths < n_min)
    return np.repeat(state, lengths)


def _crossfade_weight(dynamic: np.ndarray, n_fade: int) -> np.ndarray:
    """(N,) weight: 1 on ``dynamic``, 0 far from it, a smooth Hann-integrated ramp of ``n_fade`` samples on the
    quiet side of each boundary (hard 0/1 switch when ``n_fade`` < 2)."""
    if n_fade < 2 or not dynamic.any() or dynamic.all():
        return dynamic.astype(np.float64)
    half = n_fade // 2
    length = 2 * half + 1
    box = maximum_filter1d(dynamic.view(np.uint8), size=length, mode="constant", cval=0).astype(np.float64)
    kernel = np.hanning(length + 2)[1:-1]
    w = convolve1d(box, kernel / kernel.sum(), mode="nearest")
    w = np.clip(w, 0.0, 1.0)
    w[w < 1e-12] = 0.0
    w[w > 1.0 - 1e-12] = 1.0
    w[dynamic] = 1.0
    return w


def _check_settings(s: SwitchableFilterSettings, fs_hz: float) -> None:
    if not (np.isfinite(fs_hz) and fs_hz > 0.0):
        raise ValueError(f"sampling rate must be a positive number of Hz, got {fs_hz!r}")
    _check_design(s.order, s.quiet_cutoff_nyquist)
    _check_design(s.order, s.dynamic_cutoff_nyquist)
    for name in ("threshold_scale", "guard_s", "min_quiet_s", "crossfade_s"):
        v = getattr(s, name)
        if not (np.isfinite(v) and v >= 0.0):
            raise ValueError(f"{name} must be a finite number ≥ 0, got {v!r}")
    if not (isinstance(s.min_exceedances, (int, np.integer)) and s.min_exceedances >= 1):
        raise ValueError(f"min_exceedances must be an integer ≥ 1, got {s.min_exceedances!r}")
    if s.threshold_override is not None and not (np.isfinite(s.threshold_override) and s.threshold_override >= 0):
        raise ValueError(f"threshold_override must be None or a finite number ≥ 0, got {s.threshold_override!r}")


def switchable_lowpass(x: np.ndarray, fs_hz: float,
                       settings: SwitchableFilterSettings = SwitchableFilterSettings()) -> SwitchableResult:
    """Switchable cut-off zero-phase low-pass (seed §6.2) with an adaptive stage threshold (module docstring).

    x: (N,) or (N, k) time-first, any unit, N ≥ ``min_samples(settings.order)`` (13 for order 3), finite;
        for (N, k) one common stage mask is used for all columns.
    fs_hz: Hz, sampling rate (used only to turn ``guard_s``, ``min_quiet_s`` and ``crossfade_s`` into samples).
    Returns a :class:`SwitchableResult`: ``filtered`` of x's shape in x's unit, the (N,) stage mask and
    cross-fade weight, and the threshold and noise σ used (shape ``x.shape[1:]``, x's unit).
    Raises ValueError for short, non-finite or wrongly shaped input and for bad settings.
    """
    _check_settings(settings, fs_hz)
    a = _signal(x, settings.order)
    cols = a.reshape(a.shape[0], -1)
    n_samples, n_cols = cols.shape

    d = _detail(cols)                                   # (n, k)
    sigma = _noise_sigma(cols, d)                        # (k,)
    if settings.threshold_override is not None:
        threshold = np.full(n_cols, float(settings.threshold_override))
        pair_dynamic = (np.abs(d) > threshold).any(axis=1)
    else:
        lam = settings.threshold_scale * np.sqrt(2.0 * np.log(max(d.size, 2)))
        threshold = lam * sigma
        mag = np.abs(d)
        with np.errstate(over="ignore"):              # a subnormal σ: the ratio is inf, still dynamic
            z = np.divide(mag, sigma, out=np.where(mag > 0.0, np.inf, 0.0), where=sigma > 0.0)
        pair_dynamic = (z > lam).any(axis=1)

    guard = int(round(settings.guard_s * fs_hz))
    if settings.min_exceedances > 1 and pair_dynamic.any():
        reach = (guard + 1) // 2                         # guard in sample pairs
        counts = convolve1d(pair_dynamic.astype(np.int64), np.ones(2 * reach + 1, dtype=np.int64),
                            mode="constant", cval=0)
        pair_dynamic = pair_dynamic & (counts >= settings.min_exceedances)

    dynamic = np.zeros(n_samples, dtype=bool)
    dynamic[: 2 * pair_dynamic.size] = np.repeat(pair_dynamic, 2)
    if n_samples % 2:                                    # the unpaired last sample follows the last pair
        dynamic[-1] = pair_dynamic[-1]
    if guard > 0 and dynamic.any():
        dynamic = maximum_filter1d(dynamic.view(np.uint8), size=2 * guard + 1, mode="constant", cval=0) > 0
    dynamic = _fill_short_quiet(dynamic, int(round(settings.min_quiet_s * fs_hz)))
    weight = _crossfade_weight(dynamic, int(round(settings.crossfade_s * fs_hz)))

    y_quiet = _lowpass(cols, settings.quiet_cutoff_nyquist, settings.order)
    if weight.any():
        y_dynamic = _lowpass(cols, settings.dynamic_cutoff_nyquist, settings.order)
        w = weight[:, None]
        y = (1.0 - w) * y_quiet + w * y_dynamic
    else:
        y = y_quiet

    shape = a.shape[1:]
    return SwitchableResult(
        filtered=_readonly(y.reshape(a.shape)),
        dynamic=_readonly(dynamic),
        weight=_readonly(weight),
        threshold=_readonly(threshold.reshape(shape)),
        noise_sigma=_readonly(sigma.reshape(shape)),
    )
