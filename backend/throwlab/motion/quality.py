"""Data quality of one throw (seed §4.1.3 Note 2, §2.3.4): dropped samples, clipping, the elbow self-check.

- Dropped samples: gaps in the time stamps (an interval longer than ``gap_factor`` × the nominal one). Short
  gaps are bridged by the core itself — the strapdown's cubic spline and the unequal-interval Simpson
  integration run on the true time stamps — up to ``max_bridge_s``; longer gaps, or any gap longer than
  ``max_gap_in_acceleration_s`` inside the acceleration phase (elbow extension start → pronation end, seed
  §4.2.4), make the throw ``bad``: the seed had to discard such trials.
- Clipping (module :mod:`clipping`: detection per axis from the declared range or the data's own full
  scale, and recovery of clipped gyroscope runs where the physics allows): an unrecoverable run inside the
  acceleration phase (elbow extension start → pronation end) makes the throw ``bad`` and its rates, loads
  and paths ``unreliable``; a recovered run warns with the recovered peak and its uncertainty; clipping
  elsewhere warns.
- The elbow constraint on accelerations (:func:`elbow_acceleration_residual`): both IMUs see the same elbow,
  so the elbow's acceleration carried from each must agree. Its relative residual is a self-check of what
  the loads are made of (attitude and heading of each IMU, rates, sensor positions). A throw warns above
  ``elbow_residual_warn`` and is bad above ``elbow_residual_bad``. The elbow *position* mismatch of eq. 38 is still reported but is no verdict: it is
  two double integrations over a ~4 s window and measures the accelerometers' bias drift, not the result
  (20–40 cm on clean sessions with 15 mg of bias while the paths were within 5 cm).

docs/quality.md states every rule, its tolerance and what it was measured against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._rows import row_norm
from .anthropometry import SegmentParams
from .dynamics import ArmMotion, _rot, point_acceleration
from .filters import lowpass, min_samples


@dataclass(frozen=True)
class QualitySettings:
    gap_factor: float = 1.5
    max_bridge_s: float = 0.05
    max_gap_in_acceleration_s: float = 0.005
    gyro_range_dps: float | None = None      # the declared range; None: found from the data (clipping.py)
    acc_range_g: float | None = None
    elbow_residual_warn: float = 0.12
    elbow_residual_bad: float = 0.40
    elbow_residual_band_hz: float = 20.0


@dataclass(frozen=True)
class Gap:
    start_s: float
    duration_s: float
    missing: int


def find_gaps(t_s: np.ndarray, dt_nominal_s: float, gap_factor: float) -> tuple[Gap, ...]:
    """Gaps in the time stamps (N,): intervals longer than ``gap_factor × dt_nominal_s``."""
    dt = np.diff(t_s)
    idx = np.flatnonzero(dt > gap_factor * dt_nominal_s)
    return tuple(Gap(float(t_s[i]), float(dt[i]), int(round(dt[i] / dt_nominal_s)) - 1) for i in idx)


def runs_s(t_s: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """[(start_s, end_s)] of the True runs of ``mask`` on ``t_s``."""
    d = np.diff(np.concatenate([[0], mask.view(np.int8), [0]]))
    return [(float(t_s[s]), float(t_s[e - 1])) for s, e in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1))]


@dataclass(frozen=True)
class ElbowResidual:
    """The elbow constraint on accelerations: the elbow's acceleration computed from each IMU (its own
    acceleration carried to the joint centre by rigid-body kinematics, eqs 56–60) must agree.

    residual_mps2: (N,) |a_elbow(upper-arm IMU) − a_elbow(forearm IMU)|; relative: RMS of the residual over
    the throw window / RMS of the elbow's acceleration (the mean of both estimates), dimensionless."""

    residual_mps2: np.ndarray
    relative: float


def elbow_acceleration_residual(motion: ArmMotion, upper_arm: SegmentParams, forearm: SegmentParams,
                                fs_hz: float, band_hz: float = 20.0) -> ElbowResidual:
    """:class:`ElbowResidual` of one throw, both estimates low-passed at ``band_hz`` (zero phase) first.

    Unlike the positions' mismatch it involves no integration, so it does not grow with the window, and an
    accelerometer bias of a few mg is small against a throw's elbow accelerations (hundreds of m/s²). It
    grows with what the loads depend on: a wrong attitude or heading of one IMU (its acceleration points the
    wrong way), wrong angular rates (clipping), a sensor that moved on its segment or wrong sensor positions
    (the lever arms). The band keeps it about the motion, not the angular acceleration's high-frequency
    estimation noise, so that its clean level barely depends on the sample rate (≈ 1–3 % at 1 kHz, 5–7 % at
    250 Hz on the simulator; at 100 Hz the throw's content reaches the Nyquist frequency and it is 60–80 %:
    such throws are not "ok", and their loads are indeed 5–9 % off)."""
    a_um = point_acceleration(motion.a_imu_um_g, motion.omega_um_g, motion.alpha_um_g,
                              _rot(motion.R_g_um, upper_arm.r_distal_seg - upper_arm.sensor_position_m))
    a_fm = point_acceleration(motion.a_imu_fm_g, motion.omega_fm_g, motion.alpha_fm_g,
                              _rot(motion.R_g_fm, -forearm.sensor_position_m))
    if a_um.shape[0] >= min_samples():
        both = lowpass(np.concatenate([a_um, a_fm], axis=1), min(band_hz / (0.5 * fs_hz), 0.9))
        a_um, a_fm = both[:, :3], both[:, 3:]
    r = row_norm(a_um - a_fm)
    scale = float(np.sqrt(np.mean(row_norm(0.5 * (a_um + a_fm)) ** 2)))
    return ElbowResidual(r, float(np.sqrt(np.mean(r ** 2)) / max(scale, 1e-9)))
