"""Calibration recordings with a known truth: a sensor error model and the three protocols of appendix A.2.

The truth is an :class:`~throwlab.motion.calibration.ImuCalibration` (what a perfect fit would return);
:func:`corrupt` turns clean SI readings into what such a sensor reads (the exact inverse of
``apply_calibration``), and the generators add noise, a drifting gyro bias and small mounting errors:

* :func:`simulate_gyro_calibration` — per sensor axis: still → a turntable rotation about the vertical through
  the given angle at varying speed → still, the axis mounted within ``max_tilt_deg`` of vertical; one
  recording per axis, or one recording with the IMU remounted (a handling move between stills) in between.
* :func:`simulate_accel_calibration` — still in six orientations (each axis up, then down), each within
  ``max_tilt_deg`` of axis-aligned, joined by minimum-jerk moves; any orientation may be left out.
* :func:`simulate_mag_calibration` — slow tumbling through many orientations in a uniform field, or (``flat``)
  a rotation about one axis only, which a fit must refuse.

Error magnitudes follow the seed's Table 14 in physical units (see :class:`SensorErrorModel`). Pure: arrays
and frozen settings in, recordings out.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from .calibration import AXES, ImuCalibration, SensorCalibration, map_sensors
from .recording import STANDARD_GRAVITY_MPS2, ImuRecording

DEG = np.pi / 180.0
UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class SensorErrorModel:
    """Sizes of the true sensor errors, each drawn uniformly in ±size (physical units).

    From Table 14: gyro sensitivities 0.0687–0.0725 against the spec's 0.07 °/s/digit (−2 … +4 %);
    accelerometer biases up to 255 digit × 7.4e-4 g = 0.19 g; magnetometer biases 15–95 digit × 0.0023 of the
    field (up to ≈ 10 µT at 48 µT) and sensitivities 0.0022–0.0024 (±5 %). The magnetometer also gets
    symmetric soft-iron cross terms and a small misalignment (a rotation the field norm cannot reveal).
    """

    gyro_scale: float = 0.03
    gyro_offset_dps: float = 3.0
    acc_scale: float = 0.03
    acc_offset_g: float = 0.2
    mag_scale: float = 0.05
    mag_cross: float = 0.03
    mag_misalignment_deg: float = 2.0
    mag_offset_ut: float = 15.0


def random_calibration_truth(seed: int = 0, model: SensorErrorModel = SensorErrorModel()) -> ImuCalibration:
    """A random true calibration (the one that undoes the sensor's errors).

    Returns:
        ImuCalibration: gyroscope and accelerometer diagonal (offsets rad/s, m/s²); magnetometer matrix
        ``R · P`` (R a rotation of at most ``mag_misalignment_deg``, P symmetric positive definite), offset µT.
    """
    rng = np.random.default_rng(seed)
    u = lambda size, n=3: rng.uniform(-size, size, n)  # noqa: E731
    gyro = SensorCalibration(u(model.gyro_offset_dps) * DEG, np.diag(1.0 + u(model.gyro_scale)))
    acc = SensorCalibration(u(model.acc_offset_g) * STANDARD_GRAVITY_MPS2, np.diag(1.0 + u(model.acc_scale)))
    c = u(model.mag_cross)
    P = np.diag(1.0 + u(model.mag_scale)) + np.array([[0, c[0], c[1]], [c[0], 0, c[2]], [c[1], c[2], 0]])
    axis = rng.normal(size=3)
    R = Rotation.from_rotvec(axis / np.linalg.norm(axis) * rng.uniform(0, model.mag_misalignment_deg) * DEG)
    mag = SensorCalibration(u(model.mag_offset_ut), R.as_matrix() @ P)
    return ImuCalibration(gyro, acc, mag)


def corrupt(rec: ImuRecording, truth: ImuCalibration) -> ImuRecording:
    """What a sensor with calibration ``truth`` reads for the clean readings ``rec`` (inverse of apply).

    Args:
        rec: clean readings, SI units ((N,) s, (N, 3) rad/s, m/s², µT).
        truth: the sensor's true calibration; a section that is None leaves its sensor unchanged.

    Returns:
        The raw recording (new arrays): ``raw = M⁻¹ · clean + offset`` per sensor, no noise.
    """
    return map_sensors(rec, truth, "invert")


@dataclass(frozen=True)
class CalibrationSimSettings:
    """The simulated bench: sample rate, durations, noise and environment.

    Noise is white, per axis and sample (standard deviations); the gyro bias also drifts linearly
    (``gyro_drift_dps_per_s``, random sign per axis) plus a random walk. The field has strength
    ``field_ut`` and inclination ``inclination_deg`` (down, toward magnetic north = global +Y).
    Mounting tilts are drawn in [½, 1] × ``max_tilt_deg`` about a random horizontal axis.
    """

    fs_hz: float = 200.0
    still_s: float = 5.0
    move_s: float = 2.5
    gyro_noise_dps: float = 0.07
    gyro_drift_dps_per_s: float = 0.002
    gyro_walk_dps_per_sqrt_s: float = 0.001
    acc_noise_g: float = 0.003
    mag_noise_ut: float = 0.15
    field_ut: float = 48.0
    inclination_deg: float = 60.0
    gravity_mps2: float = STANDARD_GRAVITY_MPS2
    max_tilt_deg: float = 1.0


# ------------------------------------------------------------------------------------------------- motion
def _profile(kind: str, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Angle fraction θ(τ)/A and its τ-derivative on τ ∈ [0, 1): 0 → 1, at rest at both ends."""
    mj = tau**3 * (10 - 15 * tau + 6 * tau**2)
    dmj = 30 * tau**2 * (1 - tau) ** 2
    if kind == "minjerk":
        return mj, dmj
    # "varying": minimum jerk with a ±20 % speed ripple, g(τ) = sin²(πτ) sin(2πmτ) / (2πm); g = 0 at 0 and 1.
    m, a = 5, 0.4
    g = np.sin(np.pi * tau) ** 2 * np.sin(2 * np.pi * m * tau) / (2 * np.pi * m)
    dg = (np.pi * np.sin(2 * np.pi * tau) * np.sin(2 * np.pi * m * tau) / (2 * np.pi * m)
          + np.sin(np.pi * tau) ** 2 * np.cos(2 * np.pi * m * tau))
    return mj + a * g, dmj + a * dg


@dataclass(frozen=True)
class _Piece:
    duration_s: float
    axis_imu: np.ndarray    # (3,) unit axis in the IMU frame (constant during the piece)
    angle_rad: float
    kind: str = "minjerk"


def _render(R0_g_imu: Rotation, pieces: Sequence[_Piece], fs_hz: float) -> tuple[np.ndarray, Rotation, np.ndarray]:
    """Times (N,) s, attitudes R_g_imu (N), body rates (N, 3) rad/s of pieces played one after another."""
    Rs, ws = [], []
    R = R0_g_imu
    for p in pieces:
        n = int(round(p.duration_s * fs_hz))
        tau = np.arange(n) / n
        th, dth = _profile(p.kind, tau)
        Rs.append(R * Rotation.from_rotvec(np.outer(th * p.angle_rad, p.axis_imu)))
        ws.append(np.outer(dth * p.angle_rad / p.duration_s, p.axis_imu))
        R = R * Rotation.from_rotvec(p.axis_imu * p.angle_rad)
    R_all = Rotation.concatenate(Rs)
    return np.arange(len(R_all)) / fs_hz, R_all, np.concatenate(ws)


def _still(s: CalibrationSimSettings, duration_s: float | None = None) -> _Piece:
    return _Piece(s.still_s if duration_s is None else duration_s, UP, 0.0)


def _move(R_from: Rotation, R_to: Rotation, duration_s: float) -> _Piece:
    rv = (R_from.inv() * R_to).as_rotvec()
    ang = float(np.linalg.norm(rv))
    return _Piece(duration_s, rv / ang if ang > 0 else UP, ang)


def _end(R0: Rotation, pieces: Sequence[_Piece]) -> Rotation:
    R = R0
    for p in pieces:
        R = R * Rotation.from_rotvec(p.axis_imu * p.angle_rad)
    return R


def _mount(axis: int, sign: int, s: CalibrationSimSettings, rng: np.random.Generator) -> Rotation:
    """R_g_imu with the sensor axis ``sign · e_axis`` tilted within ``max_tilt_deg`` of vertical, random yaw."""
    base = [Rotation.from_euler("y", -90, degrees=True), Rotation.from_euler("x", 90, degrees=True),
            Rotation.identity()][axis]
    if sign < 0:
        base = Rotation.from_euler("x", 180, degrees=True) * base
    phi = rng.uniform(0, 2 * np.pi)
    tilt_rad = np.radians(s.max_tilt_deg) * rng.uniform(0.5, 1.0)
    tilt = Rotation.from_rotvec(np.array([np.cos(phi), np.sin(phi), 0.0]) * tilt_rad)
    return Rotation.from_euler("z", rng.uniform(0, 360), degrees=True) * tilt * base


def _readings(t_s: np.ndarray, R_g_imu: Rotation, omega_imu: np.ndarray, truth: ImuCalibration,
              s: CalibrationSimSettings, rng: np.random.Generator) -> ImuRecording:
    """Clean readings of a sensor rotating about its centre → corrupted by ``truth`` → noise and drift."""
    inc = np.radians(s.inclination_deg)
    B_g = s.field_ut * np.array([0.0, np.cos(inc), -np.sin(inc)])
    clean = ImuRecording(t_s, omega_imu, R_g_imu.inv().apply(s.gravity_mps2 * UP), R_g_imu.inv().apply(B_g))
    raw = corrupt(clean, truth)
    n = t_s.shape[0]
    drift = np.outer(t_s - t_s.mean(), rng.choice([-1.0, 1.0], 3) * s.gyro_drift_dps_per_s)
    walk = np.cumsum(rng.normal(0, s.gyro_walk_dps_per_sqrt_s / np.sqrt(s.fs_hz), (n, 3)), axis=0)
    gyr = raw.gyr_rps + (drift + walk + rng.normal(0, s.gyro_noise_dps, (n, 3))) * DEG
    acc = raw.acc_mps2 + rng.normal(0, s.acc_noise_g * STANDARD_GRAVITY_MPS2, (n, 3))
    mag = raw.mag_ut + rng.normal(0, s.mag_noise_ut, (n, 3))
    return ImuRecording(t_s, gyr, acc, mag)


# ---------------------------------------------------------------------------------------------- protocols
def simulate_gyro_calibration(truth: ImuCalibration, angle_deg: float = 7200.0, rotation_s: float = 20.0,
                              one_recording: bool = False, axes: str = AXES,
                              settings: CalibrationSimSettings = CalibrationSimSettings(),
                              seed: int = 0) -> tuple[ImuRecording, ...]:
    """The gyroscope protocol (A.2.1): per axis still → rotation through ``angle_deg`` → still.

    Args:
        truth: the sensor's true calibration.
        angle_deg: total angle of each rotation (°), turned at varying speed over ``rotation_s`` seconds, in a
            random direction, about the vertical (the rotated sensor axis within ``max_tilt_deg`` of it).
        one_recording: one recording with the IMU remounted (a handling move between stills) between axes,
            instead of one recording per axis.
        axes: which sensor axes to calibrate, in order ("XYZ"; leave one out to test a refusal).
        settings, seed: the bench and the random draw.

    Returns:
        The raw recordings: one per axis, or one.
    """
    s = settings
    rng = np.random.default_rng(seed)
    chunks: list[list[_Piece]] = []
    starts: list[Rotation] = []
    for name in axes:
        R0 = _mount(AXES.index(name), int(rng.choice([-1, 1])), s, rng)
        turn_axis = R0.inv().apply(UP)
        direction = float(rng.choice([-1.0, 1.0]))
        chunks.append([_still(s), _Piece(rotation_s, turn_axis, direction * angle_deg * DEG, "varying"),
                       _still(s)])
        starts.append(R0)
    if not one_recording:
        return tuple(_readings(*_render(R0, p, s.fs_hz), truth, s, rng) for R0, p in zip(starts, chunks))
    pieces = list(chunks[0])
    for R_next, chunk in zip(starts[1:], chunks[1:]):
        pieces.append(_move(_end(starts[0], pieces), R_next, s.move_s))
        pieces.extend(chunk)
    return (_readings(*_render(starts[0], pieces, s.fs_hz), truth, s, rng),)


def simulate_accel_calibration(truth: ImuCalibration, orientations: Sequence[str] = ("+Z", "-Z", "+X", "-X",
                                                                                       "+Y", "-Y"),
                               settings: CalibrationSimSettings = CalibrationSimSettings(),
                               seed: int = 0) -> ImuRecording:
    """The accelerometer protocol (A.2.2): still in each orientation (the named axis up), moves between.

    Args:
        truth: the sensor's true calibration.
        orientations: the sensor axis pointing up in each still period, in order ("+X" … "-Z").
        settings, seed: the bench and the random draw.

    Returns:
        The raw recording.
    """
    s = settings
    rng = np.random.default_rng(seed)
    targets = [_mount(AXES.index(o[1]), 1 if o[0] == "+" else -1, s, rng) for o in orientations]
    pieces = [_still(s)]
    for a, b in zip(targets[:-1], targets[1:]):
        pieces += [_move(a, b, s.move_s), _still(s)]
    return _readings(*_render(targets[0], pieces, s.fs_hz), truth, s, rng)


def simulate_mag_calibration(truth: ImuCalibration, duration_s: float = 60.0, flat: bool = False,
                             settings: CalibrationSimSettings = CalibrationSimSettings(),
                             seed: int = 0) -> ImuRecording:
    """The magnetometer protocol (A.2.3): slow rotation through many orientations in one spot.

    Args:
        truth: the sensor's true calibration.
        duration_s: length of the recording (s).
        flat: rotate about one (random) axis only — the field then traces a circle and the fit must refuse.
        settings, seed: the bench and the random draw.

    Returns:
        The raw recording (gyro rates from the attitude's finite differences).
    """
    s = settings
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration_s * s.fs_hz))) / s.fs_hz
    R0 = Rotation.random(random_state=rng)
    rates = 2 * np.pi / np.array([17.0, 23.0, 11.0]) * rng.uniform(0.8, 1.2, 3)
    if flat:
        R = Rotation.from_euler("z", rates[0] * t[:, None]) * R0
    else:
        R = Rotation.from_euler("ZXZ", np.outer(t, rates)) * R0
    dR = (R[:-1].inv() * R[1:]).as_rotvec() * s.fs_hz
    omega = np.vstack([dR, dR[-1:]])
    return _readings(t, R, omega, truth, s, rng)
