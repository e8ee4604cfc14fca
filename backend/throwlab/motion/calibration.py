"""Sensor calibration: the measurement model and its fits from calibration recordings (seed appendix A.2).

Measurement model (seed eq. 73, noise left out, full matrix): per sensor type

    calibrated = M · (raw − offset)          raw, offset, calibrated: (3,) in SI; M: (3, 3), dimensionless

in rad/s (gyroscope), m/s² (accelerometer) and µT (magnetometer). ``raw`` is what the reader delivers (the
file's units converted to SI), so M is a correction of the vendor's scale (≈ identity), not the seed's
"digit" sensitivity.

Fits (each returns a frozen result: the calibration and its residuals):

* :func:`fit_gyroscope` — bias from still periods (eq. 74), per-axis scale from rotations through a known
  angle (eq. 75). Instead of eq. 75's one-axis ratio, the three scales solve ``‖diag(s) θ_i‖ = E`` for the
  integrated raw rotation vectors ``θ_i`` (linear in s²): a rotation axis tilted off the sensor axis no longer
  biases the scale by cos(tilt). M stays diagonal: the field-free rotation angles cannot determine the
  cross-axis terms (they are known only through the unknown mounting).
* :func:`fit_accelerometer` — six-orientation min–max (eqs. 76–77), then (default) a least-squares refinement
  of the same six parameters on ``‖diag(s)(ā_w − b)‖ = g`` over every still window, which absorbs the small
  tilt of each orientation that min–max reads as a scale error.
* :func:`fit_magnetometer` — the seed's diagonal fit (eqs. 78–82, started from min–max, eqs. 81–82) as the
  initial guess of the full 9-parameter ellipsoid fit: symmetric soft-iron matrix (6) + hard-iron offset (3).
  Field norms determine only MᵀM; the symmetric (polar) factor is the one closest to the sensor's axes.

Coverage rule of the magnetometer (see :class:`MagFitSettings`): the smallest eigenvalue of the covariance of
the unit field directions must be at least 0.1, both after the min–max correction (eqs. 81–82) and after the
fit (a full sphere gives 1/3, a hemisphere 1/12, a band ±33° about a great circle 0.1, a rotation about one
axis 0).

Pure: arrays in, frozen results out; refusals are :class:`CalibrationError` (an AnalysisError) naming the
recording by index and saying what to do.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.integrate import trapezoid
from scipy.ndimage import uniform_filter1d
from scipy.optimize import least_squares

from .errors import AnalysisError
from .recording import STANDARD_GRAVITY_MPS2, ImuRecording

DEG = np.pi / 180.0
AXES = "XYZ"
SENSORS = ("gyroscope", "accelerometer", "magnetometer")


class CalibrationError(AnalysisError):
    """A calibration recording cannot determine the parameters.

    Attributes:
        recording: index (into the recordings passed to the fit) of the recording concerned, or None when
            the problem is the set as a whole.
    """

    def __init__(self, message: str, recording: int | None = None) -> None:
        super().__init__(message)
        self.recording = recording

    def __reduce__(self):
        return (type(self), (self.args[0], self.recording))


# ------------------------------------------------------------------------------------------ measurement model
@dataclass(frozen=True, eq=False)
class SensorCalibration:
    """``calibrated = matrix · (raw − offset)`` for one 3-axis sensor (eq. 73).

    Attributes:
        offset: (3,) bias in the sensor's SI unit (rad/s, m/s² or µT).
        matrix: (3, 3) dimensionless scale/cross-axis (soft-iron) matrix, non-singular.
    """

    offset: np.ndarray
    matrix: np.ndarray

    def __post_init__(self) -> None:
        if np.shape(self.offset) != (3,) or np.shape(self.matrix) != (3, 3):
            raise ValueError("offset must have shape (3,) and matrix (3, 3)")
        if not (np.isfinite(self.offset).all() and np.isfinite(self.matrix).all()):
            raise ValueError("offset and matrix must be finite")

    @staticmethod
    def identity() -> "SensorCalibration":
        """No correction: zero offset, identity matrix."""
        return SensorCalibration(np.zeros(3), np.eye(3))

    def apply(self, raw: np.ndarray) -> np.ndarray:
        """(N, 3) or (3,) raw values → calibrated values, same shape and unit (new array)."""
        return (np.asarray(raw, dtype=float) - self.offset) @ self.matrix.T

    def invert(self, calibrated: np.ndarray) -> np.ndarray:
        """The raw values a sensor with this error would read: ``M⁻¹ · calibrated + offset``; same shape."""
        return np.asarray(calibrated, dtype=float) @ np.linalg.inv(self.matrix).T + self.offset


@dataclass(frozen=True, eq=False)
class ImuCalibration:
    """The calibration of one physical IMU; a sensor left None is not corrected."""

    gyroscope: SensorCalibration | None = None
    accelerometer: SensorCalibration | None = None
    magnetometer: SensorCalibration | None = None


def apply_calibration(rec: ImuRecording, cal: ImuCalibration) -> ImuRecording:
    """Calibrate every sensor of a recording (vectorised; new arrays, ``rec`` untouched).

    Args:
        rec: raw recording, SI units (``t_s`` (N,) s, ``gyr_rps``/``acc_mps2``/``mag_ut`` (N, 3)).
        cal: the IMU's calibration; a section that is None leaves its sensor as it is, a magnetometer
            calibration is ignored for a recording without magnetometer.

    Returns:
        ImuRecording with the same times and calibrated (N, 3) rad/s, m/s², µT.
    """
    return map_sensors(rec, cal, "apply")


def map_sensors(rec: ImuRecording, cal: ImuCalibration, how: str) -> ImuRecording:
    """Each sensor of ``rec`` through its section of ``cal``: ``how`` = "apply" (raw → calibrated) or
    "invert" (calibrated → raw); new arrays, a missing section or sensor passes through unchanged."""
    def one(x: np.ndarray | None, c: SensorCalibration | None) -> np.ndarray | None:
        if x is None:
            return None
        return np.array(x, dtype=float) if c is None else getattr(c, how)(x)

    return ImuRecording(np.array(rec.t_s, dtype=float), one(rec.gyr_rps, cal.gyroscope),
                        one(rec.acc_mps2, cal.accelerometer), one(rec.mag_ut, cal.magnetometer))


# ------------------------------------------------------------------------------------------- still detection
@dataclass(frozen=True)
class CalibrationStillSettings:
    """Still detection for one IMU on a bench or rig.

    A sample is *quiet* when, over a centred window of ``window_s``, the gyro's and accelerometer's moving
    deviations (root of the summed per-axis variances) are below ``max(floor, noise_factor × the recording's
    noise_percentile-th percentile)``. It is *still* when quiet and its window-mean rate lies within
    ``rate_tol_dps`` of the resting bias (median of the quiet samples slowest in raw rate): a turntable
    spinning steadily is quiet but not still. Still runs shorter than ``min_still_s`` are dropped; half a
    window is trimmed from each end of a run before its samples are averaged.
    """

    window_s: float = 0.25
    gyro_floor_dps: float = 1.0
    acc_floor_g: float = 0.01
    noise_factor: float = 5.0
    noise_percentile: float = 5.0
    rate_tol_dps: float = 3.0
    min_still_s: float = 1.0


@dataclass(frozen=True)
class StillWindow:
    """Samples ``i0:i1`` (half-open, edges trimmed) of one recording, from ``t0_s`` to ``t1_s``."""

    i0: int
    i1: int
    t0_s: float
    t1_s: float


def _moving_dev(x: np.ndarray, w: int) -> np.ndarray:
    m = uniform_filter1d(x, w, axis=0, mode="nearest")
    m2 = uniform_filter1d(x * x, w, axis=0, mode="nearest")
    return np.sqrt(np.maximum(m2 - m * m, 0.0).sum(axis=1))


def find_still_windows(rec: ImuRecording, s: CalibrationStillSettings = CalibrationStillSettings()
                       ) -> tuple[StillWindow, ...]:
    """Still windows of one IMU, in time order (see :class:`CalibrationStillSettings`).

    Args:
        rec: the recording (raw or calibrated; SI units).
        s: detection settings.

    Returns:
        The windows (sample indices and times in s); empty when nothing is still.
    """
    n = rec.n_samples
    if n < 3:
        return ()
    fs = rec.fs_hz
    w = max(5, int(round(s.window_s * fs)))
    gdev = _moving_dev(rec.gyr_rps, w) / DEG
    adev = _moving_dev(rec.acc_mps2, w) / STANDARD_GRAVITY_MPS2
    g_thr = max(s.gyro_floor_dps, s.noise_factor * np.percentile(gdev, s.noise_percentile))
    a_thr = max(s.acc_floor_g, s.noise_factor * np.percentile(adev, s.noise_percentile))
    quiet = (gdev < g_thr) & (adev < a_thr)
    if not quiet.any():
        return ()
    rate = uniform_filter1d(rec.gyr_rps, w, axis=0, mode="nearest") / DEG
    speed = np.linalg.norm(rate, axis=1)
    slowest = quiet & (speed <= speed[quiet].min() + s.rate_tol_dps)
    bias = np.median(rate[slowest], axis=0)
    still = quiet & (np.linalg.norm(rate - bias, axis=1) < s.rate_tol_dps)
    d = np.diff(np.concatenate([[0], still.view(np.int8), [0]]))
    trim = w // 2
    n_min = int(round(s.min_still_s * fs))
    out = []
    for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
        a, b = int(a) + trim, int(b) - trim
        if b - a >= max(n_min, 2):
            out.append(StillWindow(a, b, float(rec.t_s[a]), float(rec.t_s[b - 1])))
    return tuple(out)


def _only(recordings: Sequence[ImuRecording]) -> int | None:
    """The recording to name in a message about the set as a whole: the only one, or None."""
    return 0 if len(recordings) == 1 else None


# ------------------------------------------------------------------------------------------------ gyroscope
@dataclass(frozen=True)
class GyroFitSettings:
    """Gyroscope fit.

    max_off_axis_deg: a rotation whose integrated axis is further than this from its dominant sensor axis
        is refused (the IMU was not mounted with one axis along the rotation axis).
    angle_tolerance: the raw rotation angle may differ from the given angle by this fraction at most (scale
        errors are a few %; more means a wrong angle or count of revolutions).
    min_rotation_share: motions between still windows smaller than this share of the given angle are
        handling (remounting the IMU) and are ignored.
    """

    still: CalibrationStillSettings = CalibrationStillSettings()
    max_off_axis_deg: float = 10.0
    angle_tolerance: float = 0.2
    min_rotation_share: float = 0.25


@dataclass(frozen=True)
class GyroRotation:
    """One rotation between two still windows.

    Attributes:
        recording: index of its recording; t0_s, t1_s: from the middle of the still before to the middle of
            the still after (s).
        axis: 0, 1, 2 = the sensor's X, Y, Z axis it turned about; sign: +1 or −1 (right-hand rule).
        theta_raw_rad: (3,) bias-corrected integral of the raw rate (rad).
        off_axis_deg: angle between ``theta_raw_rad`` and the axis (°).
        bias_change_dps: (3,) still bias after minus before (°/s); the interpolation assumes linear drift.
        angle_error_deg: ‖calibrated rotation‖ − given angle (°); zero by construction when each axis has
            exactly one rotation.
    """

    recording: int
    t0_s: float
    t1_s: float
    axis: int
    sign: int
    theta_raw_rad: np.ndarray
    off_axis_deg: float
    bias_change_dps: np.ndarray
    angle_error_deg: float


@dataclass(frozen=True)
class GyroFit:
    """Result of :func:`fit_gyroscope`.

    Attributes:
        calibration: offset (3,) rad/s = time-weighted mean of all still biases; matrix = diag(scale).
        scale: (3,) per-axis scale (dimensionless); scale_eq75: the seed's one-axis ratio (eq. 75), for
            comparison.
        rotations: every rotation used; n_ignored_moves: handling moves left out.
        noise_dps: (3,) standard deviation of the raw rate in the still windows (°/s).
        angle_rms_error_deg: RMS of the rotations' ``angle_error_deg``.
    """

    calibration: SensorCalibration
    scale: np.ndarray
    scale_eq75: np.ndarray
    rotations: tuple[GyroRotation, ...]
    n_ignored_moves: int
    noise_dps: np.ndarray
    angle_rms_error_deg: float


def fit_gyroscope(recordings: Sequence[ImuRecording], angle_rad: float,
                  settings: GyroFitSettings = GyroFitSettings()) -> GyroFit:
    """Gyroscope bias (eq. 74) and per-axis scale (eq. 75) from still → rotation → still recordings.

    Args:
        recordings: one recording per axis, or recordings holding several rotations each separated by still
            periods; every sensor axis must be rotated about at least once.
        angle_rad: the known total angle of every rotation (rad), e.g. 20 revolutions = 40π.
        settings: fit settings.

    Returns:
        GyroFit. Bias per rotation is interpolated linearly in time between the adjacent still windows.

    Raises:
        CalibrationError: a recording with fewer than two still windows, a rotation not about one sensor
            axis or of the wrong angle, no rotation at all, or an axis never rotated about.
    """
    E = float(angle_rad)
    if not np.isfinite(E) or E <= 0:
        raise CalibrationError("the rotation angle must be a positive number of degrees")
    rotations: list[GyroRotation] = []
    ignored = 0
    bias_sum, noise_sum, n_still = np.zeros(3), np.zeros(3), 0
    for k, rec in enumerate(recordings):
        stills = find_still_windows(rec, settings.still)
        if len(stills) < 2:
            raise CalibrationError(
                f"found {len(stills)} still period(s); a gyroscope calibration needs the IMU still for at "
                f"least {settings.still.min_still_s:g} s before and after each rotation", k)
        means = [rec.gyr_rps[w.i0:w.i1].mean(axis=0) for w in stills]
        for w, m in zip(stills, means):
            bias_sum += m * (w.i1 - w.i0)
            noise_sum += rec.gyr_rps[w.i0:w.i1].var(axis=0) * (w.i1 - w.i0)
            n_still += w.i1 - w.i0
        for a, b, ma, mb in zip(stills[:-1], stills[1:], means[:-1], means[1:]):
            i0, i1 = (a.i0 + a.i1) // 2, (b.i0 + b.i1) // 2
            t = rec.t_s[i0:i1 + 1]
            u = ((t - t[0]) / (t[-1] - t[0]))[:, None]
            theta = trapezoid(rec.gyr_rps[i0:i1 + 1] - (ma + (mb - ma) * u), t, axis=0)
            norm = float(np.linalg.norm(theta))
            if norm < settings.min_rotation_share * E:
                ignored += 1
                continue
            axis = int(np.argmax(np.abs(theta)))
            off = float(np.degrees(np.arctan2(np.linalg.norm(np.delete(theta, axis)), abs(theta[axis]))))
            when = f"the rotation from {t[0]:.1f} s to {t[-1]:.1f} s"
            if off > settings.max_off_axis_deg:
                raise CalibrationError(
                    f"{when} is not about one sensor axis: its axis is {off:.1f}° away from the sensor's "
                    f"{AXES[axis]} axis (at most {settings.max_off_axis_deg:g}°); mount the IMU with one "
                    f"sensor axis along the rotation axis", k)
            if abs(norm / E - 1.0) > settings.angle_tolerance:
                raise CalibrationError(
                    f"{when} turned {np.degrees(norm):.0f}°, but the given angle is {np.degrees(E):.0f}° "
                    f"(more than {100 * settings.angle_tolerance:g} % apart); check the number of "
                    f"revolutions, and hold still between rotations and handling", k)
            rotations.append(GyroRotation(k, float(t[0]), float(t[-1]), axis, int(np.sign(theta[axis])),
                                          theta, off, (mb - ma) / DEG, 0.0))
    if not rotations:
        raise CalibrationError(
            f"no rotation found: each recording must hold the IMU still, rotate it about one sensor axis "
            f"through the given angle ({np.degrees(E):.0f}°), and hold it still again",
            _only(recordings))
    found = {r.axis for r in rotations}
    missing = [AXES[i] for i in range(3) if i not in found]
    if missing:
        raise CalibrationError(
            f"no rotation about the sensor's {' and '.join(missing)} axis{'es' if len(missing) > 1 else ''}; "
            f"found rotations about "
            f"{', '.join(AXES[i] for i in sorted(found))}: record one rotation about each of X, Y and Z",
            _only(recordings))
    theta = np.array([r.theta_raw_rad for r in rotations])          # (R, 3)
    q, *_ = np.linalg.lstsq(theta**2, np.full(len(rotations), E**2), rcond=None)
    if not (q > 0).all():
        raise CalibrationError("the rotations do not determine the three scales: rotate about each sensor "
                               "axis in turn", _only(recordings))
    scale = np.sqrt(q)
    eq75 = np.array([np.mean([E / abs(r.theta_raw_rad[i]) for r in rotations if r.axis == i]) for i in range(3)])
    out = []
    for r in rotations:
        err = float(np.degrees(np.linalg.norm(scale * r.theta_raw_rad) - E))
        out.append(GyroRotation(r.recording, r.t0_s, r.t1_s, r.axis, r.sign, r.theta_raw_rad, r.off_axis_deg,
                                r.bias_change_dps, err))
    errs = np.array([r.angle_error_deg for r in out])
    return GyroFit(SensorCalibration(bias_sum / n_still, np.diag(scale)), scale, eq75, tuple(out), ignored,
                   np.sqrt(noise_sum / n_still) / DEG, float(np.sqrt(np.mean(errs**2))))


# -------------------------------------------------------------------------------------------- accelerometer
ORIENTATIONS = ("+X", "-X", "+Y", "-Y", "+Z", "-Z")


@dataclass(frozen=True)
class AccelFitSettings:
    """Accelerometer fit.

    gravity_mps2: the magnitude the calibrated accelerometer reads at rest (standard gravity by default; the
        local value is up to 0.3 % different).
    max_tilt_deg: each of the six orientations must be this close to axis-aligned (after the min–max step).
    magnitude_tolerance: still windows whose raw magnitude is off g by more than this fraction are left out.
    refine: after min–max, fit the six parameters to ``‖diag(s)(ā_w − b)‖ = g`` over every still window.
    """

    still: CalibrationStillSettings = CalibrationStillSettings()
    gravity_mps2: float = STANDARD_GRAVITY_MPS2
    max_tilt_deg: float = 10.0
    magnitude_tolerance: float = 0.3
    refine: bool = True


@dataclass(frozen=True)
class AccelWindow:
    """One still window of the accelerometer fit.

    Attributes:
        recording, t0_s, t1_s: where it is. mean_raw_mps2: (3,) mean raw specific force (m/s²).
        orientation: the sensor axis pointing up, "+X" … "-Z" (dominant component).
        used_for_minmax: it is the most aligned window of its orientation, used in eqs. 76–77.
        tilt_deg: angle of the calibrated mean from its axis (°). residual_mg: ‖calibrated mean‖ − g (mg).
    """

    recording: int
    t0_s: float
    t1_s: float
    mean_raw_mps2: np.ndarray
    orientation: str
    used_for_minmax: bool
    tilt_deg: float
    residual_mg: float


@dataclass(frozen=True)
class AccelFit:
    """Result of :func:`fit_accelerometer`.

    Attributes:
        calibration: offset (3,) m/s², matrix = diag(scale).
        windows: every still window used. n_ignored_windows: still windows left out (magnitude off g).
        residual_rms_mg: RMS over the windows' samples of ‖calibrated‖ − g (mg; includes noise).
        residual_window_max_mg: largest |‖calibrated window mean‖ − g| (mg).
        residual_minmax_mg: the same for the plain min–max calibration (eqs. 76–77), for comparison.
    """

    calibration: SensorCalibration
    windows: tuple[AccelWindow, ...]
    n_ignored_windows: int
    residual_rms_mg: float
    residual_window_max_mg: float
    residual_minmax_mg: float


def _tilt_deg(v: np.ndarray, axis: int) -> float:
    return float(np.degrees(np.arctan2(np.linalg.norm(np.delete(v, axis)), abs(v[axis]))))


def fit_accelerometer(recordings: Sequence[ImuRecording],
                      settings: AccelFitSettings = AccelFitSettings()) -> AccelFit:
    """Accelerometer bias and per-axis scale from the six-orientation procedure (eqs. 76–77).

    Args:
        recordings: one or several recordings which together hold the IMU still with each sensor axis in turn
            pointing up and down (≥ ``min_still_s`` each), in any order.
        settings: fit settings.

    Returns:
        AccelFit (calibrated values in m/s²; residuals in mg = 1e-3 standard gravity).

    Raises:
        CalibrationError: an orientation missing, or one not close to axis-aligned.
    """
    g = float(settings.gravity_mps2)
    wins: list[tuple[int, StillWindow, np.ndarray]] = []
    ignored = 0
    for k, rec in enumerate(recordings):
        for w in find_still_windows(rec, settings.still):
            m = rec.acc_mps2[w.i0:w.i1].mean(axis=0)
            if abs(np.linalg.norm(m) / g - 1.0) > settings.magnitude_tolerance:
                ignored += 1
            else:
                wins.append((k, w, m))
    labels, shares = [], []
    best: dict[str, int] = {}        # orientation → its most aligned window (largest dominant share)
    for j, (_, _, m) in enumerate(wins):
        ax = int(np.argmax(np.abs(m)))
        labels.append(("+" if m[ax] > 0 else "-") + AXES[ax])
        shares.append(abs(m[ax]) / np.linalg.norm(m))
        if labels[j] not in best or shares[j] > shares[best[labels[j]]]:
            best[labels[j]] = j
    missing = [o for o in ORIENTATIONS if o not in best]
    if missing:
        found = ", ".join(o for o in ORIENTATIONS if o in best) or "none"
        raise CalibrationError(
            f"no still window with the sensor's {', '.join(missing)} axis pointing up (found: {found}); hold "
            f"the IMU still for at least {settings.still.min_still_s:g} s with each axis in turn pointing up and "
            f"down (6 orientations)", _only(recordings))
    a_plus = np.array([wins[best["+" + a]][2][i] for i, a in enumerate(AXES)])
    a_minus = np.array([wins[best["-" + a]][2][i] for i, a in enumerate(AXES)])
    bias = (a_plus + a_minus) / 2.0                                   # eq. 76
    scale = 2.0 * g / (a_plus - a_minus)                              # eq. 77, in m/s² per raw m/s²
    for lab, j in best.items():
        k, w, m = wins[j]
        tilt = _tilt_deg(scale * (m - bias), AXES.index(lab[1]))
        if tilt > settings.max_tilt_deg:
            raise CalibrationError(
                f"the {lab} orientation (still from {w.t0_s:.1f} s to {w.t1_s:.1f} s) is {tilt:.1f}° away from "
                f"axis-aligned (at most {settings.max_tilt_deg:g}°); rest the IMU on a square edge or face so "
                f"that one axis points straight up", k)
    means = np.array([m for _, _, m in wins])
    minmax_res = np.linalg.norm(scale * (means - bias), axis=1) - g
    if settings.refine:
        x0 = np.concatenate([scale, bias / g])
        sol = least_squares(lambda x: np.linalg.norm(x[:3] * (means / g - x[3:]), axis=1) - 1.0, x0,
                            method="lm")  # ≥ 6 windows (one per orientation) for 6 parameters
        if not sol.success:
            raise CalibrationError("the accelerometer fit does not converge: hold each orientation still and "
                                   "axis-aligned", _only(recordings))
        scale, bias = sol.x[:3], sol.x[3:] * g
    cal = SensorCalibration(bias, np.diag(scale))
    res = np.linalg.norm(cal.apply(means), axis=1) - g
    out, sq, n = [], 0.0, 0
    chosen = set(best.values())
    for j, ((k, w, m), lab) in enumerate(zip(wins, labels)):
        out.append(AccelWindow(k, w.t0_s, w.t1_s, m, lab, j in chosen, _tilt_deg(cal.apply(m), AXES.index(lab[1])),
                               float(res[j] / STANDARD_GRAVITY_MPS2 * 1e3)))
        r = np.linalg.norm(cal.apply(recordings[k].acc_mps2[w.i0:w.i1]), axis=1) - g
        sq += float(r @ r)
        n += r.size
    mg = 1e3 / STANDARD_GRAVITY_MPS2
    return AccelFit(cal, tuple(out), ignored, float(np.sqrt(sq / n) * mg), float(np.abs(res).max() * mg),
                    float(np.abs(minmax_res).max() * mg))


# --------------------------------------------------------------------------------------------- magnetometer
@dataclass(frozen=True)
class MagFitSettings:
    """Magnetometer fit.

    min_coverage: the coverage rule. The smallest eigenvalue of the 3×3 covariance of the unit field
        directions (:func:`direction_coverage`) must be at least this, twice: for the directions after the
        min–max correction (eqs. 81–82), ``d = s₀ ⊙ (m − b₀)``, before the fit, and for the calibrated
        directions after it. Reference values for directions spread evenly over: the full sphere 1/3, a
        hemisphere 1/12 (refused), a band ±β about a great circle sin²β/3 (0.1 at β ≈ 33°), a cap of
        half-angle 60° 0.021, one circle (a rotation about one axis) 0. Directions near a plane leave the
        offset and scale along its normal undetermined (the first test); directions on a small part of the
        fitted sphere mean a sphere of almost any size fits (the second test: the vendor's sample recording,
        not a calibration, passes the first with 0.11 and fails the second with 1e-7).
    field_strength_ut: normalise the calibrated field to this strength (µT, e.g. the local value from a
        geomagnetic model); None: to the raw sensor's own mean strength, the geometric mean of the fitted
        ellipsoid's semi-axes (det M = 1, the overall scale is left as the vendor set it).
    max_samples: the fit uses at most this many samples, evenly spaced.
    min_samples: fewer samples are refused.
    max_residual_pct: a larger field-norm residual after the fit gives a warning (disturbed field, or the
        IMU moved about in space).
    """

    min_coverage: float = 0.1
    field_strength_ut: float | None = None
    max_samples: int = 20000
    min_samples: int = 100
    max_residual_pct: float = 2.0


@dataclass(frozen=True)
class MagFit:
    """Result of :func:`fit_magnetometer`.

    Attributes:
        calibration: offset (3,) µT (hard iron), matrix (3, 3) symmetric positive definite (soft iron).
        field_strength_ut: the calibrated field's strength (µT).
        residual_pct: RMS of (‖calibrated‖ − strength) / strength over the samples used, %.
        residual_minmax_pct, residual_diagonal_pct: the same for the min–max guess (eqs. 81–82) and the
            seed's diagonal fit (eqs. 78–80), for comparison.
        coverage: smallest covariance eigenvalue of the min–max-corrected directions; coverage_calibrated: the
            same for the calibrated directions (the rule requires both ≥ ``min_coverage``).
        sphere_bins_visited: of 24 sphere bins (each cube face in 2×2), how many the calibrated directions visit.
        offset_sd_ut: (3,) standard errors of the offset (µT) from the fit's Jacobian.
        n_samples: samples used. warnings: plain-language warnings (empty when all is well).
    """

    calibration: SensorCalibration
    field_strength_ut: float
    residual_pct: float
    residual_minmax_pct: float
    residual_diagonal_pct: float
    coverage: float
    coverage_calibrated: float
    sphere_bins_visited: int
    offset_sd_ut: np.ndarray
    n_samples: int
    warnings: tuple[str, ...]


def direction_coverage(d: np.ndarray) -> float:
    """Smallest eigenvalue of the covariance of the unit directions of (N, 3) vectors ``d`` (0 … 1/3)."""
    u = d / np.linalg.norm(d, axis=1, keepdims=True)
    return float(max(np.linalg.eigvalsh(np.cov(u.T, bias=True))[0], 0.0))


def _sphere_bins(d: np.ndarray) -> int:
    u = d / np.linalg.norm(d, axis=1, keepdims=True)
    face = np.argmax(np.abs(u), axis=1)
    sign = np.take_along_axis(u, face[:, None], axis=1)[:, 0] > 0
    other = np.array([[1, 2], [0, 2], [0, 1]])[face]
    q = np.take_along_axis(u, other, axis=1) > 0
    return int(np.unique(face * 8 + sign * 4 + q[:, 0] * 2 + q[:, 1]).size)


#: Iteration cap of the ellipsoid fits: a determined fit converges in < 10; a degenerate one wanders.
_MAX_NFEV = 100


def _sym(p: np.ndarray) -> np.ndarray:
    return np.array([[p[0], p[3], p[4]], [p[3], p[1], p[5]], [p[4], p[5], p[2]]])


def fit_magnetometer(recordings: Sequence[ImuRecording],
                     settings: MagFitSettings = MagFitSettings()) -> MagFit:
    """Hard- and soft-iron calibration from a recording rotated through many orientations (eqs. 78–82).

    Args:
        recordings: one or several recordings (taken at the same place) with ``mag_ut`` (N, 3) µT.
        settings: fit settings (coverage rule, normalisation).

    Returns:
        MagFit; ``calibration.apply(raw)`` gives µT with norm ≈ ``field_strength_ut``.

    Raises:
        CalibrationError: no magnetometer, too few samples, or directions that do not cover enough of the
            sphere (the coverage rule).
    """
    parts = []
    for k, rec in enumerate(recordings):
        if rec.mag_ut is None:
            raise CalibrationError("the recording has no magnetometer columns", k)
        parts.append(np.asarray(rec.mag_ut, dtype=float))
    m = np.concatenate(parts) if parts else np.zeros((0, 3))
    who = _only(recordings)
    if m.shape[0] < settings.min_samples:
        raise CalibrationError(f"only {m.shape[0]} magnetometer samples; at least {settings.min_samples} are "
                               f"needed", who)
    if m.shape[0] > settings.max_samples:
        m = m[np.linspace(0, m.shape[0] - 1, settings.max_samples).round().astype(int)]
    lo, hi = m.min(axis=0), m.max(axis=0)
    b0 = (hi + lo) / 2.0                                              # eq. 81
    half = hi - b0
    if not (half > 1e-9 * max(1.0, float(np.abs(m).max()))).all():
        raise CalibrationError("the magnetometer reads a constant value on some axis: rotate the IMU slowly "
                               "through as many orientations as possible", who)
    s0 = 1.0 / half                                                   # eq. 82 (unit sphere)
    coverage = direction_coverage(s0 * (m - b0))

    def refuse(value: float) -> CalibrationError:
        return CalibrationError(
            f"the IMU was not turned through enough orientations (coverage {value:.3f}, at least "
            f"{settings.min_coverage:g}: the field directions stay near one plane or one side of the sphere): "
            f"rotate it slowly so that each axis points up, down and sideways in turn, staying in one spot", who)

    def not_determined(what: str) -> CalibrationError:
        return CalibrationError(
            f"{what} does not converge: the recording does not determine the calibration; rotate the IMU "
            f"slowly so that each axis points up, down and sideways in turn, staying in one spot, away from "
            f"metal and electronics", who)

    if coverage < settings.min_coverage:
        raise refuse(coverage)
    L = float(np.mean(half))
    x = (m - b0) / L                                 # normalised units: ‖A (x − p)‖ = 1 on the data

    def norm_res(A: np.ndarray, p: np.ndarray) -> np.ndarray:
        return np.linalg.norm((x - p) @ A.T, axis=1) - 1.0

    r_minmax = norm_res(np.diag(s0 * L), np.zeros(3))
    # The seed's diagonal fit, eq. 79 with ‖P‖ = 1 (eq. 80): residual 1 − ‖diag(s)(x − p)‖².
    def diag_res(q: np.ndarray) -> np.ndarray:
        return 1.0 - (((x - q[3:]) * q[:3]) ** 2).sum(axis=1)

    def diag_jac(q: np.ndarray) -> np.ndarray:
        z = x - q[3:]
        return np.hstack([-2.0 * q[:3] * z**2, 2.0 * q[:3] ** 2 * z])

    diag = least_squares(diag_res, np.concatenate([s0 * L, np.zeros(3)]), jac=diag_jac, method="lm",
                         max_nfev=_MAX_NFEV)
    sd, pd = np.abs(diag.x[:3]), diag.x[3:]
    if not diag.success:
        raise not_determined("the diagonal fit (eqs. 78–80)")
    if direction_coverage((x - pd) * sd) < settings.min_coverage:
        raise refuse(direction_coverage((x - pd) * sd))
    r_diag = norm_res(np.diag(sd), pd)

    def full_res(q: np.ndarray) -> np.ndarray:
        return norm_res(_sym(q[:6]), q[6:])

    def full_jac(q: np.ndarray) -> np.ndarray:
        A, z = _sym(q[:6]), x - q[6:]
        y = z @ A
        n = np.linalg.norm(y, axis=1, keepdims=True)
        return np.hstack([y * z, y[:, [0]] * z[:, [1]] + y[:, [1]] * z[:, [0]],
                          y[:, [0]] * z[:, [2]] + y[:, [2]] * z[:, [0]],
                          y[:, [1]] * z[:, [2]] + y[:, [2]] * z[:, [1]], -(y @ A)]) / n

    full = least_squares(full_res, np.concatenate([sd, np.zeros(3), pd]), jac=full_jac, method="lm",
                         max_nfev=_MAX_NFEV)
    A, p = _sym(full.x[:6]), full.x[6:]
    if not full.success or not (np.linalg.eigvalsh(A) > 0).all():
        raise not_determined("the ellipsoid fit")
    coverage_cal = direction_coverage((x - p) @ A.T)
    if coverage_cal < settings.min_coverage:
        raise refuse(coverage_cal)
    r = full.fun
    dof = max(x.shape[0] - 9, 1)
    cov = float(r @ r) / dof * np.linalg.pinv(full.jac.T @ full.jac)
    offset = b0 + L * p
    strength = (settings.field_strength_ut if settings.field_strength_ut is not None
                else L / float(np.linalg.det(A)) ** (1.0 / 3.0))
    cal = SensorCalibration(offset, A * (strength / L))
    c = cal.apply(m)
    rms = lambda v: float(np.sqrt(np.mean(v**2)) * 100.0)  # noqa: E731
    res = np.linalg.norm(c, axis=1) / strength - 1.0
    warnings = []
    if rms(res) > settings.max_residual_pct:
        warnings.append(f"the field strength varies by {rms(res):.1f} % RMS after calibration (more than "
                        f"{settings.max_residual_pct:g} %): calibrate away from metal and electronics and "
                        f"keep the IMU in one spot")
    return MagFit(cal, float(strength), rms(res), rms(r_minmax), rms(r_diag), coverage, coverage_cal,
                  _sphere_bins(c), L * np.sqrt(np.diag(cov)[6:]), int(m.shape[0]), tuple(warnings))
