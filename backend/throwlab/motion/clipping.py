"""Sensor clipping: where an axis sat at full scale, and the gyroscope samples the physics lets us get back.

A MEMS sensor at its range saturates: the ADC repeats its full-scale code, ``±2^(bits−1)`` steps. At
professional intensity a ±2000 °/s gyroscope clips for 10–55 ms in every throw (internal-rotation peaks are
2700–5400 °/s), and everything integrated through the run — attitude, paths, rates, loads — inherits the
missing rotation (up to 50° per run on the simulator's upper arm). This module finds the runs, per axis,
and reconstructs the clipped gyroscope samples where the data constrain them, each with its uncertainty;
where they do not, it says so and why.

Detection (:func:`clipped_axes`, :func:`clipped_mask`, :func:`infer_full_scale`)
    With a declared range, a sample is clipped where ``|x| ≥ clip_fraction × range``. Without one, the full
    scale is inferred from the data, from evidence an ordinary peak cannot produce. For each axis and sign,
    the samples at the extreme value (within half a quantisation step; the step is the axis's smallest
    non-zero sample-to-sample change) form plateau runs; a run is evidence of clipping when it is

    - a *cut shape*: a parabola through up to 3 samples on each side (the run excluded) peaks inside their
      span and above the plateau by more than ``max(5 steps, 0.2 %)`` and 3 standard errors of that vertex
      (from the axis's noise: the MAD of its second differences) — a genuine peak, quantised, may repeat
      its top value, but its neighbours bend down to it, and a slow noisy one gives an uncertain vertex;
      when the neighbours are not concave (a long cut on the lower flanks), each side's line must reach
      that high at the run's centre; and
    - at a *plausible full scale*, at least ``min_run`` (2) samples long: within ``level_steps`` (4) steps
      of ``2^(bits−1)`` steps, or within ``range_tolerance`` (1 %) of a standard range of real sensors —
      gyroscopes ±125/250/500/1000/2000/4000 °/s (:data:`GYRO_RANGES_DPS`; Bosch BMI, ST LSM6/ISM, TDK
      ICM, Analog Devices ADIS), accelerometers ±2/4/8/16/24/32/64/100/200/400 g (:data:`ACC_RANGES_G`;
      the same parts, and high-g parts such as ADXL37x and H3LIS); the table catches data rescaled or
      re-quantised after the ADC;
    - or, at a level that is no known full scale (a device that clips after on-board scaling), at least
      ``min_run_any_level`` (5) samples exactly flat: five equal samples at the record's extreme with
      flanks pointing above them do not occur in a smooth, noisy signal.

    Two equal quantised maxima of a smooth 2.2 g peak on a ±24 g sensor satisfy none of these (the false
    "bad" of issue 10: the old rule flagged 149 of 300 such noisy peaks). Once a full scale is established
    on one axis and sign, every axis and sign whose extreme lies within ``level_steps`` of it is clipped
    wherever it sits at that extreme, one-sample touches included.

    Detection must see the sensor's own codes: a calibration with cross-axis terms (eq. 73) applied before
    it mixes a clipped axis into the others and leaves no plateau flat. Run it on raw data (``invert`` the
    calibration) and calibrate the recovered signal afterwards.

Recovery of clipped gyroscope runs (:func:`recover_gyro`). Three sources of redundancy were weighed:

1. *The lobe's shape* ("shape"). A fast rotation's rate is a bell. Its top, around the run, is fitted on
   the unclipped flanks on either side (the samples between ``flank_fraction`` (½) of full scale and full
   scale, 2–8 per side, stopping where the signal turns up again: another lobe) by a concave quadratic in
   time of ``y^(1/p)``: p = 1 a parabola (the flattest top), p = 2 the minimum-jerk bell ``A (1 − τ²)²`` of
   a smooth point-to-point move, p → ∞ (log) a Gaussian (the sharpest). The estimate is p = 2; σ combines
   the bracket from the parabola to the Gaussian (its far end taken as 2σ: a Gaussian lobe 1.2–1.6 × full
   scale is recovered 4–11 % low, inside ±2σ), the change when only the nearer half of the flanks is fitted (a flank that
   belongs to a neighbouring lobe moves it), the fit's residual and the noise. The fitted lobe must exceed
   full scale across the run (else the flanks describe no single lobe through it), and the run may last at
   most ``max_run_ratio`` (55 %) of the fitted lobe's width (the p = 2 bell's support) — beyond that the
   missing top (≈ 2 × full scale for a minimum-jerk bell) is more than its flanks pin down.
2. *The unclipped axes of the same IMU* ("axes"). During the lobe the sensor turns mostly about one axis
   fixed in it (the upper arm spins about its long axis), so ``ω(t) ≈ r(t) u(t)`` with a slowly turning
   unit ``u``: ``u`` is measured just before and just after the clipped episode (where no axis clips) and
   interpolated linearly; ``r = Σ_U ω_j u_j / Σ_U u_j²`` from the unclipped axes U; ``ω_k = r u_k``. Its
   error is ``≈ |ω| δ / √(Σ_U u_j²)``, δ the direction's unknown deviation, ``√(δ0² + (κ·turn)²)`` with
   ``turn`` the angle between the two measured directions (δ0 = 0.01 rad, κ = 0.35: on the simulator the
   deviation from the interpolation stayed below 0.3 × turn). Where the unclipped axes carry less than
   ``min_axis_share`` of u — all three clipped at once, as on a sensor mounted with the long axis on its
   diagonal — r itself is a bell, fitted as in 1 on the known r around those samples: the direction from
   the flanks is the redundancy left. It fails on the forearm (and says so by a large σ): its rate is the
   sum of three lobes (elbow extension, internal rotation, pronation) about axes that move against each
   other, turning ω by 20–30° across the episode, which clips two or three axes at once.
3. *The other IMU*. The rigid chain ``ω_fm = ω_um + ė n + ṗ z_fm`` ties the two sensors, but only
   through the sensor-to-segment alignments and the elbow and pronation angles through the run, which are
   themselves integrated from the clipped rates; its one scalar constraint per sample (no relative rate
   about ``n × z_fm``) belongs to a smoother in the pipeline, after the attitude. Not used here.

Both estimates, when valid, are combined sample by sample by inverse variance (where 2 carried r across
fully clipped samples it shares its flanks with 1, and the less uncertain one is taken instead); if they
disagree by more than ``consistency`` (3) σ the run is refused. A run is also refused when it touches the
record's edge, when neither estimate is valid, and when its recovered peak's σ exceeds ``max_rel_sigma``
(7.5 %) of it. A refused run keeps the plateau values (a lower bound of the magnitude) and is marked
``unrecoverable``; its σ is NaN.

Measured on the simulator's pro-intensity sessions (±2000 °/s, intensity 1.4; truth: the same seed on a
±8000 °/s sensor; ``tests/motion/test_clipping.py``, 12 seeds): upper arm 89–100 % of runs recovered at
1 kHz and 250 Hz, peak within 6 % (median ≈ 1 %; the plateau was 29–42 % low), the missing rotation per run
from up to 50° down to < 6°, every true peak within ±2σ; forearm 40–58 % of runs at 1 kHz and 15–29 % at
250 Hz, peak within 12 %, ≥ 95 % within ±2σ. Every other run is refused and flagged.

The accelerometer: detection only. Its clipped runs at the hand (``ω² r`` ≈ 100 g at 80 rad/s and 15 cm)
could be predicted from the recovered gyroscope and the lever arm, but that needs the sensor's position
and the joint's acceleration — the trajectory's job, not a per-sensor module's.

Units: whatever the caller's (SI in the core: rad/s, m/s²); arrays time-first, ``(N,)`` and ``(N, 3)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .recording import STANDARD_GRAVITY_MPS2

DEG = np.pi / 180.0
#: Standard full-scale ranges of real gyroscopes, °/s (see the module docstring).
GYRO_RANGES_DPS = (125.0, 250.0, 500.0, 1000.0, 2000.0, 4000.0)
#: Standard full-scale ranges of real accelerometers, g.
ACC_RANGES_G = (2.0, 4.0, 8.0, 16.0, 24.0, 32.0, 64.0, 100.0, 200.0, 400.0)
SENSORS = ("gyroscope", "accelerometer")


@dataclass(frozen=True)
class ClipSettings:
    """Detection and recovery settings (recovery defaults measured on the simulator: module docstring).

    Detection:
        min_run: samples a plateau at a plausible full scale must last to count as evidence (2).
        min_run_any_level: samples a plateau at any other level must last (5).
        clip_fraction: with a declared range, ``|x| ≥ clip_fraction × range`` is clipped (0.995).
        adc_bits: the ADC's width; full scale = ``2^(adc_bits − 1)`` quantisation steps (16).
        level_steps: a plateau within this many steps of that full scale is at it; once a full scale is
            known, samples within this many steps of it are clipped (4).
        range_tolerance: a plateau within this fraction of a standard range is at it (1 %).
        gyro_ranges_dps, acc_ranges_g: the standard ranges, °/s and g (:data:`GYRO_RANGES_DPS`,
            :data:`ACC_RANGES_G`).
    Recovery (shape):
        flank_fraction: flank samples above this fraction of full scale are fitted (0.5).
        max_flank: at most this many flank samples per side (8).
        min_flank: at least this many per side (2; with one, nothing checks the model's adequacy and the
            simulator's 250 Hz forearm runs fell outside ±2σ 3 times in 10).
        max_run_ratio: refuse when the run lasts more than this fraction of the fitted lobe's width (the
            p = 2 bell's support, where it returns to zero) (0.55; for a minimum-jerk bell the top is then
            at most ≈ 2 × full scale).
        edge_dip: the fitted lobe may dip this fraction below full scale at the run's end samples (5 %).
    Recovery (axes):
        direction_floor_rad, direction_turn_factor: δ0 and κ of the direction's error (0.01 rad, 0.35).
        min_axis_share: ``Σ_U u_j²`` must reach this at every sample (2 %).
    Both:
        consistency: the two estimates must agree within this many combined σ (3).
        max_rel_sigma: refuse a run whose recovered peak has σ above this fraction of it (7.5 %: the
            recovered peak is then within ±15 % at 2σ).
    """

    min_run: int = 2
    min_run_any_level: int = 5
    clip_fraction: float = 0.995
    adc_bits: int = 16
    level_steps: float = 4.0
    range_tolerance: float = 0.01
    gyro_ranges_dps: tuple[float, ...] = GYRO_RANGES_DPS
    acc_ranges_g: tuple[float, ...] = ACC_RANGES_G
    flank_fraction: float = 0.5
    max_flank: int = 8
    min_flank: int = 2
    max_run_ratio: float = 0.55
    edge_dip: float = 0.05
    direction_floor_rad: float = 0.01
    direction_turn_factor: float = 0.35
    min_axis_share: float = 0.02
    consistency: float = 3.0
    max_rel_sigma: float = 0.075


@dataclass(frozen=True)
class ClipRun:
    """One clipped run of one gyroscope axis.

    Attributes:
        axis: 0, 1 or 2 (the sensor frame's x, y, z).
        start_s, end_s: times of its first and last clipped sample, s.
        n: number of clipped samples.
        level_rps: the plateau (signed), rad/s — a lower bound of the true magnitude.
        recovered: True when its samples were reconstructed.
        peak_rps: the recovered peak (signed, rad/s); NaN when not recovered.
        sigma_rps: one standard deviation of ``peak_rps``, rad/s; NaN when not recovered.
        method: "shape", "axes", "shape+axes", or "" when not recovered.
        reason: why it was not recovered ("" when it was).
    """

    axis: int
    start_s: float
    end_s: float
    n: int
    level_rps: float
    recovered: bool
    peak_rps: float
    sigma_rps: float
    method: str
    reason: str


@dataclass(frozen=True)
class GyroRecovery:
    """A gyroscope signal with its clipped runs reconstructed where possible.

    Attributes:
        gyr_rps: (N, 3) rad/s: the input with recovered samples replaced (unrecoverable ones keep the
            plateau value).
        sigma_rps: (N, 3) rad/s: one standard deviation of each recovered sample, 0 where measured, NaN
            where clipped and not recovered.
        recovered: (N,) True where clipping occurred and every clipped axis was reconstructed.
        unrecoverable: (N,) True where some axis is clipped and was not reconstructed.
        runs: every clipped run, in time order.
    """

    gyr_rps: np.ndarray
    sigma_rps: np.ndarray
    recovered: np.ndarray
    unrecoverable: np.ndarray
    runs: tuple[ClipRun, ...]


# ------------------------------------------------------------------------------------------------- detection
def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Starts and ends (exclusive) of the True runs of a (N,) bool mask."""
    d = np.diff(np.concatenate([[0], mask.view(np.int8), [0]]))
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1)


def _lsb(col: np.ndarray) -> float:
    """The quantisation step of one axis (N,): its smallest non-zero sample-to-sample change."""
    d = np.abs(np.diff(col))
    d = d[d > 0]
    return float(d.min()) if d.size else 0.0


def _noise(col: np.ndarray) -> float:
    """Robust white-noise SD of one axis (N,) from its second differences (MAD; the still parts dominate)."""
    if col.size < 3:
        return 0.0
    d2 = col[2:] - 2.0 * col[1:-1] + col[:-2]
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / np.sqrt(6.0))


def _extrapolate(x: np.ndarray, y: np.ndarray, deg: int, sd: float) -> tuple[float, float] | None:
    """The top (deg 2: the vertex, None unless concave) or the value at x = 0 (deg 1) of a polynomial
    fit to (x, y) (n,), and its standard error for samples with white noise ``sd``."""
    A = np.vander(x, deg + 1)
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    cov = sd * sd * np.linalg.pinv(A.T @ A)
    if deg == 1:
        return float(coef[1]), float(np.sqrt(max(cov[1, 1], 0.0)))
    c2, c1, c0 = coef
    if c2 >= 0 or not x[0] <= -c1 / (2 * c2) <= x[-1]:
        return None
    g = np.array([c1 * c1 / (4 * c2 * c2), -c1 / (2 * c2), 1.0])
    return float(c0 - c1 * c1 / (4 * c2)), float(np.sqrt(max(g @ cov @ g, 0.0)))


def _cut_shape(y: np.ndarray, s: int, e: int, plateau: float, margin: float, sd: float) -> bool:
    """Is the run y[s:e] (signed so the plateau is a maximum) a cut-off top? Its neighbours (up to 3 a
    side, the run excluded) must point above it: a parabola through them peaks inside their span and
    above the plateau by more than ``margin`` and 3 standard errors (``sd``: the samples' noise); when
    they are not concave (a long cut on the lower flanks), each side's line must reach that high at the
    run's centre. A genuine peak, quantised, may repeat its top value, but its neighbours bend down to
    it; a noisy slow one gives a vertex with a large standard error."""
    left, right = np.arange(max(0, s - 3), s), np.arange(e, min(y.size, e + 3))
    if left.size < 2 or right.size < 2:
        return False   # at the record's edge: nothing to judge by
    idx = np.concatenate([left, right])
    if np.any(y[idx] >= plateau):
        return False
    x = idx - 0.5 * (s + e - 1)
    top = _extrapolate(x, y[idx], 2, sd)
    if top is not None:
        return bool(top[0] - plateau > max(margin, 3.0 * top[1]))
    for side in (slice(0, left.size), slice(left.size, idx.size)):
        v, se = _extrapolate(x[side], y[idx][side], 1, sd)
        if v - plateau <= max(margin, 3.0 * se):
            return False
    return True


def _standard_ranges(sensor: str, settings: ClipSettings) -> np.ndarray:
    if sensor == "gyroscope":
        return np.asarray(settings.gyro_ranges_dps) * DEG
    if sensor == "accelerometer":
        return np.asarray(settings.acc_ranges_g) * STANDARD_GRAVITY_MPS2
    raise ValueError(f"sensor must be one of {SENSORS}, got {sensor!r}")


def _plateau_evidence(x: np.ndarray, sensor: str, settings: ClipSettings) -> list[tuple[int, float, float, bool]]:
    """[(axis, signed level, step, plausible)] of every axis-sign whose extreme is a cut plateau."""
    ranges = _standard_ranges(sensor, settings)
    full_codes = 2.0 ** (settings.adc_bits - 1)
    found = []
    for k in range(x.shape[1]):   # three axes, two signs, a few runs: not samples
        col = np.ascontiguousarray(x[:, k], dtype=float)
        lsb, noise = _lsb(col), None      # the noise (a median over the column) only once a plateau is there
        for sign in (1.0, -1.0):
            y = sign * col
            top = float(y.max())
            if top <= 0.0:
                continue
            at = y >= top - (0.5 * lsb if lsb > 0 else 1e-12 * top)
            if at.sum() < settings.min_run:
                continue
            plausible = bool(
                (lsb > 0 and min(abs(top - full_codes * lsb), abs(top - (full_codes - 1) * lsb))
                 <= settings.level_steps * lsb)
                or np.any(np.abs(top - ranges) <= settings.range_tolerance * ranges))
            need = settings.min_run if plausible else settings.min_run_any_level
            margin = max(5.0 * lsb, 2e-3 * top)
            noise = _noise(col) if noise is None else noise
            sd = np.hypot(noise, lsb / np.sqrt(12.0))
            for s, e in zip(*_runs(at)):
                if e - s >= need and _cut_shape(y, s, e, top, margin, sd):
                    found.append((k, sign * top, lsb, plausible))
                    break
    return found


def infer_full_scale(x: np.ndarray, sensor: str, settings: ClipSettings = ClipSettings()) -> float | None:
    """The full scale a sensor's data show it clipped at, or None when nothing clipped (or it cannot tell).

    Args:
        x: (N, 3) raw samples of one sensor, any unit (SI in the core).
        sensor: "gyroscope" or "accelerometer" (which table of standard ranges applies; x's unit must then
            be rad/s or m/s²).
        settings: see :class:`ClipSettings`.

    Returns:
        The magnitude of the largest plausible clip plateau found (x's unit), or None. A plateau at a level
        that is no known full scale (the ``min_run_any_level`` route) does not define the sensor's range
        and is not returned (:func:`clipped_axes` still marks its runs).
    """
    levels = [abs(lv) for _, lv, _, plausible in _plateau_evidence(x, sensor, settings) if plausible]
    return max(levels) if levels else None


def clipped_axes(x: np.ndarray, full_scale: float | None, sensor: str,
                 settings: ClipSettings = ClipSettings()) -> np.ndarray:
    """(N, 3) bool: True where an axis of ``x`` sat at its full scale.

    Args:
        x: (N, 3) raw samples of one sensor (rad/s or m/s² in the core; see :func:`infer_full_scale`).
        full_scale: the declared range in x's unit, or None to infer it from the data (module docstring).
        sensor: "gyroscope" or "accelerometer".
        settings: see :class:`ClipSettings`.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"x must have shape (N, 3), got {x.shape}")
    if sensor not in SENSORS:
        raise ValueError(f"sensor must be one of {SENSORS}, got {sensor!r}")
    out = np.zeros(x.shape, dtype=bool)
    if full_scale is not None:
        for k in range(3):
            out[:, k] = np.abs(x[:, k]) >= settings.clip_fraction * full_scale
        return out
    evidence = _plateau_evidence(x, sensor, settings)
    plausible = [(abs(lv), step) for _, lv, step, ok in evidence if ok]
    if plausible:
        # the sensor's full scale, found on one axis and sign, applies to all: each axis and sign whose
        # extreme lies within ``level_steps`` of it sat at it wherever it is at that extreme (the + and −
        # codes differ by a step; a one-sample touch counts)
        fs, step = max(plausible)
        tol = settings.level_steps * step if step > 0 else 1e-9 * fs
        for k in range(x.shape[1]):
            col = np.ascontiguousarray(x[:, k], dtype=float)
            lsb = _lsb(col)
            for sign in (1.0, -1.0):
                y = sign * col
                top = float(y.max())
                if abs(top - fs) <= tol:
                    out[:, k] |= y >= top - (0.5 * lsb if lsb > 0 else 1e-12 * top)
    for k, level, step, ok in evidence:    # plateaus at other levels: their own axis and sign only
        if not ok:
            y = np.sign(level) * x[:, k]
            out[:, k] |= y >= abs(level) - (0.5 * step if step > 0 else 1e-12 * abs(level))
    return out


def clipped_mask(x: np.ndarray, full_scale: float | None, sensor: str,
                 settings: ClipSettings = ClipSettings()) -> np.ndarray:
    """(N,) bool: True where any axis of ``x`` (N, 3) is clipped (:func:`clipped_axes`)."""
    c = clipped_axes(x, full_scale, sensor, settings)
    return c[:, 0] | c[:, 1] | c[:, 2]


# -------------------------------------------------------------------------------------------------- recovery
def _flank(y: np.ndarray, free: np.ndarray, s: int, e: int, level: float, settings: ClipSettings,
           tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the left and right flank samples of the run y[s:e] (y signed so the run is a maximum):
    contiguous, unclipped (``free``), between ``flank_fraction × level`` and ``level``, and not rising
    (beyond ``tol``) going away from the run."""
    m = settings.max_flank
    out = []
    for idx in (np.arange(s - 1, max(-1, s - 1 - m), -1), np.arange(e, min(y.size, e + m))):
        if idx.size == 0:
            out.append(idx)
            continue
        v = y[idx]
        prev = np.concatenate([[level], v[:-1]])
        ok = free[idx] & (v > settings.flank_fraction * level) & (v < level) & (v <= prev + tol)
        n = int(np.argmin(ok)) if not ok.all() else ok.size
        out.append(idx[:n])
    return out[0][::-1], out[1]


def _bell_fit(tau: np.ndarray, v: np.ndarray, tau_run: np.ndarray, p: float
              ) -> tuple[np.ndarray, np.ndarray, float] | None:
    """Concave quadratic in τ of ``v^(1/p)`` (p = inf: log v) on the flank samples (tau, v) (n,), evaluated
    at tau_run (L,). Returns (the model in v's unit (L,), the fit's σ there from its residual (L,), the
    half-width in τ of the fitted z's support, where z = 0: the bell's for p = 2) or None when the fit is
    not a concave top."""
    z = np.log(v) if np.isinf(p) else v ** (1.0 / p)
    A = np.stack([np.ones_like(tau), tau, tau * tau], axis=1)
    coef, *_ = np.linalg.lstsq(A, z, rcond=None)
    c0, c1, c2 = coef
    if c2 >= 0:
        return None
    zr = c0 + c1 * tau_run + c2 * tau_run * tau_run
    if np.isinf(p):
        yr, dy_dz = np.exp(zr), np.exp(zr)
    else:
        zr = np.maximum(zr, 0.0)
        yr, dy_dz = zr ** p, p * zr ** (p - 1.0)
    n = tau.size
    if n > 3:
        res = z - A @ coef
        s2 = float(res @ res) / (n - 3)
        Ar = np.stack([np.ones_like(tau_run), tau_run, tau_run * tau_run], axis=1)
        cov = s2 * np.linalg.pinv(A.T @ A)
        sz = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", Ar, cov, Ar), 0.0))
    else:
        sz = np.zeros_like(tau_run)
    z_vertex = c0 - c1 * c1 / (4 * c2)
    return yr, dy_dz * sz, float(np.sqrt(max(z_vertex, 0.0) / -c2))


def _bell(t_left: np.ndarray, v_left: np.ndarray, t_right: np.ndarray, v_right: np.ndarray, t_gap: np.ndarray,
          level: float, noise: float, settings: ClipSettings) -> tuple[np.ndarray, np.ndarray] | str:
    """The top of a lobe over the gap (times t_gap (L,)) from its flanks: (t_left, v_left) and (t_right,
    v_right) (n,), in time order, positive values. Returns (L,) values (at least ``level``) and (L,) σ, or
    the reason it is refused (module docstring, "the lobe's shape")."""
    if min(t_left.size, t_right.size) < settings.min_flank:
        return f"fewer than {settings.min_flank} unclipped flank samples on a side"
    tc = 0.5 * (t_gap[0] + t_gap[-1])
    scale = max(0.5 * (t_right[0] - t_left[-1]), 1e-9)
    t_fit, v = np.concatenate([t_left, t_right]), np.concatenate([v_left, v_right])
    tau, tau_gap = (t_fit - tc) / scale, (t_gap - tc) / scale
    fits = {p: _bell_fit(tau, v, tau_gap, p) for p in (1.0, 2.0, np.inf)}
    if fits[2.0] is None:
        return "its flanks do not rise into it (no single lobe)"
    est, s_fit, half_width = fits[2.0]
    if est.max() <= level or est.min() < level * (1.0 - settings.edge_dip) - 2.0 * noise:
        return "its flanks do not rise above full scale inside it (no single lobe)"
    gap_s = 0.5 * (t_gap[-1] + t_right[0]) - 0.5 * (t_gap[0] + t_left[-1])   # mid-points to the flanks
    lobe_s = 2.0 * half_width * scale
    if gap_s > settings.max_run_ratio * lobe_s:
        return (f"it lasts {gap_s * 1e3:.0f} ms, more than {settings.max_run_ratio:.0%} of its lobe "
                f"({lobe_s * 1e3:.0f} ms): too much of the top is missing")
    lo = fits[1.0][0] if fits[1.0] is not None else est
    hi = fits[np.inf][0] if fits[np.inf] is not None else est
    s_model = np.maximum(hi - est, est - lo) / 2.0   # the parabola–Gaussian bracket's far end at 2σ
    nl, nr = (t_left.size + 1) // 2, (t_right.size + 1) // 2
    s_window = np.zeros_like(est)
    if nl + nr >= 3 and nl + nr < t_fit.size:   # the nearer half of the flanks alone
        near = np.concatenate([np.arange(t_left.size - nl, t_left.size), t_left.size + np.arange(nr)])
        f = _bell_fit(tau[near], v[near], tau_gap, 2.0)
        s_window = np.abs(f[0] - est) if f is not None else np.abs(hi - lo) / 2.0
    sigma = np.sqrt(s_model ** 2 + s_window ** 2 + s_fit ** 2 + noise ** 2)
    return np.maximum(est, level), sigma


def _shape_estimate(t: np.ndarray, y: np.ndarray, free: np.ndarray, s: int, e: int, level: float,
                    noise: float, settings: ClipSettings) -> tuple[np.ndarray, np.ndarray] | str:
    """The lobe-shape estimate of one axis's run y[s:e] (y (N,) signed so the run is positive, free (N,)
    its unclipped samples): (L,) values and (L,) σ, or the reason it is refused."""
    left, right = _flank(y, free, s, e, level, settings, 3.0 * noise)
    return _bell(t[left], y[left], t[right], y[right], t[s:e], level, noise, settings)


def _direction(t: np.ndarray, w: np.ndarray, idx: np.ndarray, ok: np.ndarray) -> tuple[np.ndarray, float] | None:
    """Unit rotation axis (3,) of the samples w[idx][ok] (their sum's direction, |ω|-weighted) and their
    mean time, or None when none is usable."""
    if not ok.any():
        return None
    d = w[idx[ok]].sum(axis=0)
    return d / np.linalg.norm(d), float(t[idx[ok]].mean())


def _axes_estimate(t: np.ndarray, w: np.ndarray, clipped: np.ndarray, S: int, E: int, level: float,
                   noise: np.ndarray, settings: ClipSettings
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | str:
    """The rotation-axis estimate over the clipped episode w[S:E] (module docstring, "the unclipped axes"):
    (L, 3) values, (L, 3) σ (meaningful on the clipped axes) and (L,) True where they come from unclipped
    axes (independent of an axis's own lobe shape), or the reason it is refused.

    ``ω = r u``: u interpolated between the directions measured just outside the episode; r from the
    unclipped axes where they carry at least ``min_axis_share`` of u; across samples where they do not
    (all three clipped), r from the lobe of r itself (:func:`_bell` on the known r around them)."""
    n = w.shape[0]
    fast = lambda v: np.sqrt(v[:, 0] ** 2 + v[:, 1] ** 2 + v[:, 2] ** 2) > settings.flank_fraction * level  # noqa: E731
    sides = []
    for idx in (np.arange(max(0, S - 3), S), np.arange(E, min(n, E + 3))):
        ok = ~(clipped[idx, 0] | clipped[idx, 1] | clipped[idx, 2]) & fast(w[idx])
        d = _direction(t, w, idx, ok)
        if d is None:
            return "no fast unclipped samples next to it to take the rotation axis from"
        sides.append(d)
    (u_b, t_b), (u_a, t_a) = sides
    turn = float(np.arccos(np.clip(u_b @ u_a, -1.0, 1.0)))
    delta = float(np.hypot(settings.direction_floor_rad, settings.direction_turn_factor * turn))
    # u over the episode and a few samples either side (the r-lobe's flanks)
    m = settings.max_flank
    i0, i1 = max(0, S - m), min(n, E + m)
    x = np.clip((t[i0:i1] - t_b) / max(t_a - t_b, 1e-12), 0.0, 1.0)[:, None]
    u = (1.0 - x) * u_b + x * u_a
    u /= np.sqrt(u[:, 0] ** 2 + u[:, 1] ** 2 + u[:, 2] ** 2)[:, None]
    free = ~clipped[i0:i1]
    share = (u * u * free).sum(axis=1)
    known = share >= settings.min_axis_share
    r = np.where(known, (w[i0:i1] * u * free).sum(axis=1) / np.maximum(share, 1e-12), np.nan)
    n_r = np.sqrt((noise ** 2 * u * u * free).sum(axis=1)) / np.maximum(share, 1e-12)
    sig_r = np.hypot(np.abs(r) * delta / np.sqrt(np.maximum(share, 1e-12)), n_r)   # σ of r u_k, per sample
    out_v = r[:, None] * u
    out_s = sig_r[:, None] * np.ones((1, 3))
    starts, ends = _runs(~known)
    for gs, ge in zip(starts, ends):                       # samples with no usable unclipped axis
        if gs == 0 or ge == known.size:
            return "the rotation axis cannot be followed to its edges"
        c_gap = clipped[i0 + gs:i0 + ge]
        with np.errstate(divide="ignore"):
            bound = np.where(c_gap, level / np.abs(u[gs:ge]), 0.0).max(axis=1)   # r ≥ FS / |u_k|, k clipped
        sides = []
        for idx in (np.arange(gs - 1, -1, -1)[:m], np.arange(ge, known.size)[:m]):
            ok = known[idx] & (r[idx] > settings.flank_fraction * bound.min())
            ok &= np.r_[True, r[idx][1:] <= r[idx][:-1] + 3.0 * sig_r[idx][:-1]]   # not rising away
            k_ok = int(np.argmin(ok)) if not ok.all() else ok.size
            sides.append(idx[:k_ok])
        left, right = sides[0][::-1], sides[1]
        fill = _bell(t[i0 + left], r[left], t[i0 + right], r[right], t[i0 + gs:i0 + ge], float(bound.min()),
                     float(np.median(sig_r[np.concatenate([left, right])])) if left.size + right.size else 0.0,
                     settings)
        if isinstance(fill, str):
            return f"all three axes clipped at once and the rotation rate's lobe: {fill}"
        r_gap, s_gap = fill
        if np.any(r_gap < bound * (1.0 - settings.edge_dip)):
            return "all three axes clipped at once and the rotation axis does not fit their plateaus"
        out_v[gs:ge] = r_gap[:, None] * u[gs:ge]
        out_s[gs:ge] = np.hypot(s_gap[:, None] * np.abs(u[gs:ge]), r_gap[:, None] * delta)
    return out_v[S - i0:E - i0], out_s[S - i0:E - i0], known[S - i0:E - i0]


def _combine(est: list[tuple], settings: ClipSettings, reasons: list[str]
             ) -> tuple[np.ndarray, np.ndarray, str] | None:
    """One run's estimates [("shape", v, σ)] and/or [("axes", v, σ, independent)] (L,) → (value, σ, method),
    or None (with the reason appended) when they disagree or there is none."""
    if len(est) == 1:
        return est[0][1], est[0][2], est[0][0]
    if not est:
        return None
    (_, v1, s1), (_, v2, s2, independent) = est
    gap = np.abs(v1 - v2) / np.hypot(s1, s2)
    if gap.max() > settings.consistency:
        reasons.append(f"the lobe shape and the other axes disagree ({gap.max():.1f} σ)")
        return None
    # inverse variance where the other axes are independent data; where they only carried the rotation
    # rate's own lobe across fully clipped samples, the two share their flanks: the less uncertain one
    w1, w2 = 1.0 / s1 ** 2, 1.0 / s2 ** 2
    pick = s1 <= s2
    value = np.where(independent, (w1 * v1 + w2 * v2) / (w1 + w2), np.where(pick, v1, v2))
    sd = np.where(independent, 1.0 / np.sqrt(w1 + w2), np.minimum(s1, s2))
    i = int(np.argmax(value))
    return value, sd, "shape+axes" if independent.any() else "shape" if pick[i] else "axes"


def _recover_run(t: np.ndarray, gyr: np.ndarray, clipped: np.ndarray, k: int, s: int, e: int, S: int,
                 axes: tuple | str, full_scale: float | None, noise: float, edge: bool,
                 settings: ClipSettings) -> tuple[ClipRun, np.ndarray | None, np.ndarray | None]:
    """One run gyr[s:e, k] inside the episode starting at S: its ClipRun and, when recovered, its (L,)
    signed values and σ."""
    col = gyr[s:e, k]
    sign = 1.0 if col.sum() >= 0 else -1.0
    plateau = float(np.abs(col).min())         # what the sensor read: a lower bound of the truth
    level = plateau if full_scale is None else min(float(full_scale), plateau)
    reasons: list[str] = []
    est: list[tuple] = []
    if edge:
        reasons.append("it touches the record's edge")
    else:
        shape = _shape_estimate(t, sign * gyr[:, k], ~clipped[:, k], s, e, level, noise, settings)
        if isinstance(shape, str):
            reasons.append(f"lobe shape: {shape}")
        else:
            est.append(("shape",) + shape)
        if isinstance(axes, str):
            reasons.append(f"other axes: {axes}")
        else:
            va, sa = sign * axes[0][s - S:e - S, k], axes[1][s - S:e - S, k]
            if va.min() < level - 2.0 * sa[np.argmin(va)]:
                reasons.append("other axes: they do not predict a value above full scale")
            else:
                est.append(("axes", np.maximum(va, level), sa, axes[2][s - S:e - S]))
    got = _combine(est, settings, reasons)
    if got is not None:
        value, sd, method = got
        i = int(np.argmax(value))
        if sd[i] <= settings.max_rel_sigma * value[i]:
            return (ClipRun(k, float(t[s]), float(t[e - 1]), e - s, sign * level, True, float(sign * value[i]),
                            float(sd[i]), method, ""), sign * value, sd)
        reasons.append(f"too uncertain ({method}: ±{sd[i] / value[i]:.0%})")
    return (ClipRun(k, float(t[s]), float(t[e - 1]), e - s, sign * level, False, float("nan"), float("nan"), "",
                    "; ".join(reasons)), None, None)


def recover_gyro(t_s: np.ndarray, gyr_rps: np.ndarray, clipped: np.ndarray, full_scale_rps: float | None,
                 settings: ClipSettings = ClipSettings()) -> GyroRecovery:
    """Reconstruct the clipped runs of one gyroscope where the physics allows (module docstring).

    Args:
        t_s: (N,) sample times, s (gaps allowed).
        gyr_rps: (N, 3) angular velocity in the sensor frame, rad/s, raw (before a cross-axis calibration).
        clipped: (N, 3) bool, the clipped samples per axis (:func:`clipped_axes`).
        full_scale_rps: the range, rad/s, or None. Each run's level (the value its flanks must stay below
            and the recovered samples above) is its plateau, or the range if that is lower.
        settings: see :class:`ClipSettings`.

    Returns:
        :class:`GyroRecovery`; the inputs are not modified.
    """
    t = np.asarray(t_s, dtype=float)
    gyr = np.asarray(gyr_rps, dtype=float)
    clipped = np.asarray(clipped, dtype=bool)
    if gyr.ndim != 2 or gyr.shape[1] != 3 or clipped.shape != gyr.shape or t.shape != gyr.shape[:1]:
        raise ValueError("t_s must be (N,), gyr_rps and clipped (N, 3)")
    n = gyr.shape[0]
    out = gyr.copy()
    sigma = np.zeros_like(out)
    done = np.zeros(clipped.shape, dtype=bool)
    noise = np.array([_noise(np.ascontiguousarray(gyr[:, k])) for k in range(3)])
    runs: list[ClipRun] = []
    any_clip = clipped[:, 0] | clipped[:, 1] | clipped[:, 2]
    for S, E in zip(*_runs(any_clip)):      # clipped episodes, then each axis's runs in them
        S, E = int(S), int(E)
        edge = S == 0 or E == n
        level = float(np.abs(gyr[S:E][clipped[S:E]]).min())
        level = level if full_scale_rps is None else min(level, float(full_scale_rps))
        axes = "it touches the record's edge" if edge else _axes_estimate(t, gyr, clipped, S, E, level, noise,
                                                                          settings)
        for k in range(3):
            for s, e in zip(*_runs(clipped[S:E, k])):
                s, e = int(s) + S, int(e) + S
                run, value, sd = _recover_run(t, gyr, clipped, k, s, e, S, axes, full_scale_rps, noise[k], edge,
                                              settings)
                runs.append(run)
                if value is None:
                    sigma[s:e, k] = np.nan
                else:
                    out[s:e, k], sigma[s:e, k], done[s:e, k] = value, sd, True
    bad = clipped & ~done
    unrecoverable = bad[:, 0] | bad[:, 1] | bad[:, 2]
    runs.sort(key=lambda r: (r.start_s, r.axis))
    return GyroRecovery(out, sigma, any_clip & ~unrecoverable, unrecoverable, tuple(runs))
