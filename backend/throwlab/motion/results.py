"""Frozen results of the analysis core; ``throwlab.formats.results_json`` writes them in the output contract."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .accel_bias import AccelBias
from .alignment import Alignment
from .chain_timing import Lobe
from .dynamics import JointLoads
from .rotations import RotationRates
from .sensor_position import SensorPosition
from .trajectory import ArmPath

TIMING_KEYS = ("upper_arm_internal_rotation", "elbow_extension", "forearm_pronation")


@dataclass(frozen=True)
class ThrowQuality:
    """Data-quality verdict of one throw: ``ok`` / ``warn`` / ``bad`` with reasons a coach can read (the
    ``bad`` ones first). Times in session seconds."""

    verdict: str
    reasons: tuple[str, ...]
    n_bad: int                   # reasons[:n_bad] make it bad, the rest are warnings
    info: tuple[str, ...]        # facts that cost no accuracy (a bridged gap in the still, a heading fallback)
    unreliable: tuple[str, ...]  # outputs not to be read as measured values: any of the TIMING_KEYS rotations
                                 # (their rates, peaks and timing), "loads", "paths"
    dropped_samples: int
    max_gap_s: float
    gaps_s: tuple[tuple[float, float], ...]          # (start, duration) of each gap in the time stamps
    dropped_in_acceleration: bool
    clipped_runs_s: dict[str, tuple[tuple[float, float], ...]]   # "forearm gyroscope" → (start, end) runs
    acceleration_phase_s: tuple[float, float] | None  # elbow extension start → pronation end
    elbow_mismatch_rms_m: float
    elbow_mismatch_max_m: float
    heading_source: str          # "magnetometer" when both IMUs' headings came from it, else "gyroscope"
    heading_sources: dict[str, str]      # per IMU: "magnetometer" or "gyroscope"
    elbow_acceleration_residual: float   # quality.ElbowResidual.relative (the elbow constraint's residual)


@dataclass(frozen=True)
class Peak:
    """A series' maximum and when it happened (session seconds)."""

    value: float
    time_s: float


@dataclass(frozen=True)
class ThrowResult:
    """One throw. Arrays are time-first on ``t_s`` (N,), session seconds; positions in metres with the
    origin at the shoulder at ``start_s``; rotations R_g_*: (N, 3, 3); angular velocities rad/s, global."""

    index: int
    start_s: float
    end_s: float
    t_s: np.ndarray
    rates: RotationRates
    timing: dict[str, Lobe | None]
    path: ArmPath
    R_g_um: np.ndarray
    R_g_fm: np.ndarray
    omega_um_g: np.ndarray
    omega_fm_g: np.ndarray
    peak_forearm_speed_dps: float
    loads: JointLoads            # global frame vectors (N, 3) + the signed varus / IR torque components
    peaks: dict[str, Peak]       # each kinetic series (load_series keys) and "<rotation>_dps"
    release_s: float | None      # ball release used by the dynamics (peak internal rotation)
    quality: ThrowQuality


@dataclass(frozen=True)
class SessionResult:
    """A whole session's analysis: alignment, still windows and every throw found."""

    sample_rate_hz: float
    handedness: str
    alignment: dict[str, Alignment]
    alignment_source: str                                    # "alignment trial" or "reused"
    magnetic_reference_g_ut: dict[str, np.ndarray | None]   # per IMU, global frame, read in the neutral posture
    still_windows_s: tuple[tuple[float, float], ...]
    throws: tuple[ThrowResult, ...]
    warnings: tuple[str, ...]
    sensor_positions: dict[str, SensorPosition] | None = None   # per IMU, physical frames (None: not computed)
    accel_bias: dict[str, AccelBias] | None = None   # per IMU, the field estimate (sensor frame; None: not computed)
