"""Still windows and the session's structure: the alignment trial, then the throws (seed §3.3, §4.1.2).

Still detection adapts to the data: a sample is still when, over a centred window, each sensor's
per-axis standard deviation and the gyro's distance from the session's resting bias are below a threshold of
``max(absolute floor, noise_factor × noise floor)``, capped by an absolute ceiling; the noise floor is a low
percentile of the session's own moving deviations (every protocol session is still for a good part of its
time). Absolute floors (°/s, g) keep a perfectly quiet, quantised sensor from calling every tremor motion;
the ceilings keep a session with little still time from calling slow moves still. Both IMUs must be still.

A throw is a motion segment between two still windows, after the alignment trial, whose peak forearm angular
speed is at least ``max(throw_min_peak_dps, throw_relative_peak × the session's largest segment peak)``:
throws are an order of magnitude faster than the moves between postures.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import uniform_filter1d

from ._rows import row_norm, row_sum
from .errors import AnalysisError
from .recording import STANDARD_GRAVITY_MPS2, ArmRecording, ImuRecording

DEG = np.pi / 180.0


@dataclass(frozen=True)
class StillSettings:
    """Still detection. Thresholds: max(floor, noise_factor × the session's noise floor)."""

    window_s: float = 0.2
    gyro_floor_dps: float = 3.0
    acc_floor_g: float = 0.02
    gyro_ceiling_dps: float = 15.0    # never call faster than this still, however noisy the session
    acc_ceiling_g: float = 0.1
    noise_factor: float = 5.0
    noise_percentile: float = 5.0
    min_still_s: float = 0.4


@dataclass(frozen=True)
class SegmentationSettings:
    """The protocol's landmarks. Defaults follow the recording protocol with some tolerance."""

    still: StillSettings = StillSettings()
    neutral_min_s: float = 2.0            # protocol: ≥ 3 s; detection erodes the edges
    neutral_search_s: float = 30.0        # the neutral stand must start within this time
    neutral_return_deg: float = 15.0      # the still after the reps is back in the neutral posture
    reps_min_s: float = 3.0               # fallback when it is not: the first still after this much motion
    reps_axis_share: float = 0.8          # share of the reps' squared rate about one axis
    throw_min_peak_dps: float = 400.0
    throw_relative_peak: float = 0.15
    window_margin_s: float = 0.25         # a throw window reaches this far into its still windows


@dataclass(frozen=True)
class Window:
    """Samples ``i0:i1`` (half-open) of the session."""

    i0: int
    i1: int

    @property
    def n(self) -> int:
        return self.i1 - self.i0


@dataclass(frozen=True)
class SessionLayout:
    """Where the protocol's parts lie (sample indices)."""

    stills: tuple[Window, ...]
    neutral: Window | None            # the first still: neutral posture (None: no alignment trial)
    reps: Window | None               # the flexion/extension repetitions
    neutral_after: Window | None      # the still after them
    throws: tuple[Window, ...]        # motion of each throw (between its stills)
    before: tuple[Window, ...]        # the still window before each throw (set position)
    after: tuple[Window, ...]         # the still window after each throw
    peaks_dps: tuple[float, ...]      # each throw's peak forearm angular speed
    gyro_threshold_dps: float
    acc_threshold_g: float
    top_peak_dps: float = 0.0         # the largest segment peak after the alignment trial (sets the throw threshold)


def _moving_dev(x: np.ndarray, w: int) -> np.ndarray:
    """(N,) root of the summed per-axis moving variance of (N, 3) ``x`` over a centred window of ``w``."""
    m = uniform_filter1d(x, w, axis=0, mode="nearest")
    m2 = uniform_filter1d(x * x, w, axis=0, mode="nearest")
    return np.sqrt(row_sum(np.maximum(m2 - m * m, 0.0)))


def _runs(mask: np.ndarray) -> list[Window]:
    d = np.diff(np.concatenate([[0], mask.view(np.int8), [0]]))
    return [Window(int(a), int(b)) for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1))]


def still_mask(rec: ArmRecording, s: StillSettings, thresholds: tuple[float, float] | None = None
               ) -> tuple[np.ndarray, float, float]:
    """(N,) bool still mask for both IMUs, and the gyro (°/s) and accelerometer (g) thresholds used.

    thresholds: (gyro °/s, accelerometer g) to use instead of adapting them to this recording (a live
    session keeps the ones its first part gave, so later stretches are cut the same way)."""
    return _still_mask(rec, s, thresholds, rec.upper_arm.fs_hz)


def _still_mask(rec: ArmRecording, s: StillSettings, thresholds: tuple[float, float] | None, fs: float
                ) -> tuple[np.ndarray, float, float]:
    """:func:`still_mask` with the recording's sample rate ``fs`` (Hz) already known (a median over the
    whole clock: session_layout finds it once)."""
    w = max(5, int(round(s.window_s * fs)))
    imus: tuple[ImuRecording, ...] = (rec.upper_arm, rec.forearm)
    gdev = [_moving_dev(i.gyr_rps, w) / DEG for i in imus]
    adev = [_moving_dev(i.acc_mps2, w) / STANDARD_GRAVITY_MPS2 for i in imus]
    if thresholds is not None:
        g_thr, a_thr = thresholds
    else:
        g_noise = max(np.percentile(g, s.noise_percentile) for g in gdev)
        a_noise = max(np.percentile(a, s.noise_percentile) for a in adev)
        g_thr = min(s.gyro_ceiling_dps, max(s.gyro_floor_dps, s.noise_factor * g_noise))
        a_thr = min(s.acc_ceiling_g, max(s.acc_floor_g, s.noise_factor * a_noise))
    quiet = np.logical_and.reduce([g < g_thr for g in gdev] + [a < a_thr for a in adev])
    mask = quiet.copy()
    if quiet.any():  # a slow steady turn has little spread: also require the rate to be near the bias
        for imu in imus:
            bias = np.median(imu.gyr_rps[quiet], axis=0)
            rate = uniform_filter1d(row_norm(imu.gyr_rps - bias), w, mode="nearest") / DEG
            mask &= rate < g_thr
    return mask, float(g_thr), float(a_thr)


def still_windows(rec: ArmRecording, s: StillSettings, thresholds: tuple[float, float] | None = None
                  ) -> tuple[tuple[Window, ...], float, float]:
    """Still windows of at least ``min_still_s``, in order, and the thresholds used (see still_mask)."""
    return _still_windows(rec, s, thresholds, rec.upper_arm.fs_hz)


def _still_windows(rec: ArmRecording, s: StillSettings, thresholds: tuple[float, float] | None, fs: float
                   ) -> tuple[tuple[Window, ...], float, float]:
    """:func:`still_windows` with the sample rate ``fs`` (Hz) already known."""
    mask, g_thr, a_thr = _still_mask(rec, s, thresholds, fs)
    n_min = int(round(s.min_still_s * fs))
    return tuple(w for w in _runs(mask) if w.n >= n_min), g_thr, a_thr


def _unit_mean(x: np.ndarray) -> np.ndarray:
    m = x.mean(axis=0)
    return m / np.linalg.norm(m)


def _looks_like_reps(rec: ArmRecording, reps: Window, neutral: Window, settings: SegmentationSettings,
                     fs: float) -> bool:
    """Flexion/extension repetitions: both IMUs turn about one axis (the straight arm is one body), back and
    forth at least twice, through a real angle. fs: the sample rate, Hz."""
    if reps.n < 2 * fs:
        return False
    for imu in (rec.upper_arm, rec.forearm):
        w = imu.gyr_rps[reps.i0:reps.i1] - imu.gyr_rps[neutral.i0:neutral.i1].mean(axis=0)
        evals, evecs = np.linalg.eigh(w.T @ w)
        about = w @ evecs[:, -1]
        fast = about[np.abs(about) > 0.2 * np.abs(about).max()]
        reversals = int(np.count_nonzero(np.diff(np.sign(fast)) != 0))
        if evals[-1] < settings.reps_axis_share * evals.sum() or reversals < 3:
            return False
    return True


def _alignment_trial(rec: ArmRecording, stills: tuple[Window, ...], settings: SegmentationSettings, fs: float
                     ) -> tuple[Window, Window, int] | str:
    """(neutral, reps, index of the still after the reps), or what is missing, in a coach's words.
    fs: the sample rate, Hz."""
    t = rec.t_s
    if not stills or t[stills[0].i0] - t[0] > settings.neutral_search_s or \
            stills[0].n < settings.neutral_min_s * fs:
        return ("no alignment trial found: the session must start with at least 3 s standing still in the "
                "neutral posture (arm hanging, elbow straight, palm forward, facing the target)")
    neutral = stills[0]
    ref = [_unit_mean(i.acc_mps2[neutral.i0:neutral.i1]) for i in (rec.upper_arm, rec.forearm)]
    cos_tol = np.cos(np.radians(settings.neutral_return_deg))
    back = None
    for k, w in enumerate(stills[1:], start=1):
        dirs = [_unit_mean(i.acc_mps2[w.i0:w.i1]) for i in (rec.upper_arm, rec.forearm)]
        if all(float(d @ r) > cos_tol for d, r in zip(dirs, ref)):
            back = k
            break
    if back is None:  # the protocol's "then still again" in another posture: the first long-enough pause
        back = next((k for k, w in enumerate(stills[1:], start=1)
                     if w.i0 - neutral.i1 >= settings.reps_min_s * fs), None)
    if back is None or not _looks_like_reps(rec, Window(neutral.i1, stills[back].i0), neutral, settings, fs):
        return ("no alignment repetitions found: after the neutral stand, raise the straight arm forward and "
                "lower it 5 times in the sagittal plane, then stand still in the neutral posture again")
    return neutral, Window(neutral.i1, stills[back].i0), back


def session_layout(rec: ArmRecording, settings: SegmentationSettings = SegmentationSettings(),
                   alignment_optional: bool = False, *, find_alignment: bool = True,
                   thresholds: tuple[float, float] | None = None, top_peak_dps: float = 0.0) -> SessionLayout:
    """Find the neutral stand, the alignment repetitions and every throw. Raises AnalysisError when the
    recording does not follow the protocol, saying what is missing — unless ``alignment_optional`` (the
    alignment of an earlier session of the day is reused): then a recording without its own trial has
    ``neutral = reps = neutral_after = None`` and its throws are looked for from the first still on.

    For a stretch of a live session whose alignment is already known: ``find_alignment=False`` (no trial is
    looked for: throws from the first still on), ``thresholds`` (the still thresholds of the session so far,
    see still_mask) and ``top_peak_dps`` (the largest segment peak seen so far, for the relative throw
    threshold)."""
    fs = rec.upper_arm.fs_hz
    stills, g_thr, a_thr = _still_windows(rec, settings.still, thresholds, fs)
    trial = _alignment_trial(rec, stills, settings, fs) if find_alignment else "not looked for"
    if isinstance(trial, str):
        if not find_alignment:
            alignment_optional = True
        if not alignment_optional:
            raise AnalysisError(trial)
        if not stills:
            raise AnalysisError("no still periods found: each throw starts from at least 1 s standing still")
        neutral = reps = None
        back = 0
    else:
        neutral, reps, back = trial
    w_fa = rec.forearm.gyr_rps
    throws, before, after, peaks = [], [], [], []
    cands = []
    for a, b in zip(stills[back:-1], stills[back + 1:]):
        seg = slice(a.i1, b.i0)
        bias = w_fa[a.i0:a.i1].mean(axis=0)
        cands.append((a, b, float(row_norm(w_fa[seg] - bias).max() / DEG)))
    top = max([c[2] for c in cands] + [top_peak_dps])
    thr = max(settings.throw_min_peak_dps, settings.throw_relative_peak * top)
    for a, b, peak in cands:
        if peak >= thr:
            throws.append(Window(a.i1, b.i0))
            before.append(a)
            after.append(b)
            peaks.append(peak)
    return SessionLayout(stills, neutral, reps, stills[back] if neutral is not None else None, tuple(throws),
                         tuple(before), tuple(after), tuple(peaks), g_thr, a_thr, top)
