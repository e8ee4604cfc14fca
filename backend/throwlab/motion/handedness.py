"""Left-handed throwers: mirror the data, not the signs (CONVENTIONS.md).

A left arm's motion is the mirror image, across the sagittal plane x = 0, of a right arm's. Reflecting a
left-handed recording turns it into a right-handed one, which the core analyses unchanged; anatomical rates
keep their meaning (internal rotation, extension, pronation positive); positions are reflected back.

With the reflection ``M = diag(−1, 1, 1)`` applied to the world and to each IMU's x axis (so that the
mirrored IMU frame stays right-handed), polar vectors map as ``(x, y, z) → (−x, y, z)`` and axial vectors
(angular velocity) as ``(x, y, z) → (x, −y, −z)``. The magnetometer is treated as a polar vector: the mirrored
world then has a fixed, mirrored field, which is all the heading reference needs.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .anthropometry import Athlete
from .recording import ArmRecording, ImuRecording

MIRROR = np.diag([-1.0, 1.0, 1.0])
_POLAR = np.array([-1.0, 1.0, 1.0])
_AXIAL = np.array([1.0, -1.0, -1.0])
_MIRROR_SIGNS = np.outer(_POLAR, _POLAR)  # M R M flips the signs of R's first row and column


def mirror_imu(rec: ImuRecording) -> ImuRecording:
    """The mirrored recording (new arrays; the input is not modified)."""
    return ImuRecording(rec.t_s, rec.gyr_rps * _AXIAL, rec.acc_mps2 * _POLAR,
                        None if rec.mag_ut is None else rec.mag_ut * _POLAR)


def mirror_arm(rec: ArmRecording) -> ArmRecording:
    return ArmRecording(mirror_imu(rec.upper_arm), mirror_imu(rec.forearm))


def mirror_points(p: np.ndarray) -> np.ndarray:
    """(…, 3) positions reflected across x = 0."""
    return p * _POLAR


def mirror_rotation(R: np.ndarray) -> np.ndarray:
    """(…, 3, 3) rotation between mirrored frames, ``M R M`` (as sign flips: exact, and no batched matmul)."""
    return R * _MIRROR_SIGNS


def mirror_athlete(athlete: Athlete) -> Athlete:
    """The athlete's segments seen in the mirrored (right-arm) data: sensor positions reflected. Principal
    inertias about the segment axes are unchanged by the reflection."""
    return replace(athlete,
                   upper_arm=replace(athlete.upper_arm, sensor_position_m=mirror_points(athlete.upper_arm.sensor_position_m)),
                   forearm=replace(athlete.forearm, sensor_position_m=mirror_points(athlete.forearm.sensor_position_m)))
