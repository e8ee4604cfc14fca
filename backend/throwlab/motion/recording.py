"""The core's input: IMU recordings in SI units on one clock.

Readers (``throwlab.formats``) convert file units (deg/s, g, uT) into these; the core never sees files.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Standard gravity (m/s²); the unit "g" of accelerometer files (x-io uses it).
STANDARD_GRAVITY_MPS2 = 9.80665


@dataclass(frozen=True)
class ImuRecording:
    """One IMU's samples, time-first, in the sensor's own frame ``imu``.

    Attributes:
        t_s: (N,) sample times in seconds, strictly increasing (gaps allowed: dropped samples).
        gyr_rps: (N, 3) angular velocity of the sensor in its own frame, rad/s.
        acc_mps2: (N, 3) specific force (acceleration minus gravity) in the sensor frame, m/s²;
            at rest it points up with magnitude g.
        mag_ut: (N, 3) magnetic field in the sensor frame, µT, or None when the file has no magnetometer.
    """

    t_s: np.ndarray
    gyr_rps: np.ndarray
    acc_mps2: np.ndarray
    mag_ut: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = self.t_s.shape[0]
        if self.t_s.ndim != 1:
            raise ValueError("t_s must have shape (N,)")
        for name in ("gyr_rps", "acc_mps2", "mag_ut"):
            a = getattr(self, name)
            if a is not None and a.shape != (n, 3):
                raise ValueError(f"{name} must have shape ({n}, 3), got {a.shape}")

    @property
    def n_samples(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def has_mag(self) -> bool:
        return self.mag_ut is not None

    @property
    def fs_hz(self) -> float:
        """Nominal sample rate: 1 / median sample interval (robust to dropped samples)."""
        return float(1.0 / np.median(np.diff(self.t_s)))

    def slice(self, i0: int, i1: int) -> "ImuRecording":
        """Samples ``i0:i1`` (views; never modified by the core)."""
        return ImuRecording(
            self.t_s[i0:i1],
            self.gyr_rps[i0:i1],
            self.acc_mps2[i0:i1],
            None if self.mag_ut is None else self.mag_ut[i0:i1],
        )


@dataclass(frozen=True)
class ArmRecording:
    """The two IMUs of one throwing arm, sharing one clock (same ``t_s``)."""

    upper_arm: ImuRecording
    forearm: ImuRecording

    def __post_init__(self) -> None:
        if self.upper_arm.n_samples != self.forearm.n_samples:
            raise ValueError("upper_arm and forearm must have the same number of samples")

    @property
    def t_s(self) -> np.ndarray:
        return self.upper_arm.t_s

    @property
    def has_mag(self) -> bool:
        return self.upper_arm.has_mag and self.forearm.has_mag
