"""IMU-to-segment alignment from the alignment trial (seed §3.3, eqs 9–13).

Step 1, the neutral stand: the mean specific force, normalised, is the segment's Z axis in IMU coordinates
(c3). Step 2, the sagittal flexion/extension repetitions: the gyro's dominant rotation axis is the lateral
axis X (c1ᵗ). Its sign: forward flexion is a positive rotation about +X, and forward is the direction of the
larger excursion — the arm is raised forward to about shoulder height (~90°) while the shoulder extends
backward by 50–60° at most, so an athlete whose first repetition goes backward (the seed's rule, "the
first excursion over 30°", then flips X and Y: varus becomes valgus, the paths point away from the
target) does not reverse it. When both directions reach similar excursions the evidence is weak and
``direction_ratio`` (the smaller excursion over the larger) says so. Then eqs 11–12 orthogonalise: c2 = c3 × c1ᵗ / ‖·‖, c1 = c2 × c3, and
``R_imu_seg = [c1 c2 c3]`` (eq. 10), so ``R_seg_imu`` is its transpose. The dominant axis comes from the
eigen-decomposition of Σ ω ωᵀ over the repetitions rather than from integrating one direction by hand: it
uses every sample of both directions and gives a quality figure (the share of rotation about that axis).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import cumulative_trapezoid

from .errors import AnalysisError


@dataclass(frozen=True)
class Alignment:
    """One IMU's alignment. R_seg_imu: (3, 3) maps IMU coordinates into the segment frame.

    axis_share: fraction of the repetitions' squared rate about the flexion axis (1 = pure planar);
    axis_tilt_deg: how far the flexion axis is from horizontal (0 in a perfect trial);
    amplitude_deg: the largest flexion angle reached;
    direction_ratio: the backward excursion over the forward one (0 in a clean trial; near 1 the forward
        direction is a guess); first_excursion_backward: the first excursion over ``min_amplitude_deg`` went
        backward (the direction was taken from the larger excursion all the same).
    """

    R_seg_imu: np.ndarray
    axis_share: float
    axis_tilt_deg: float
    amplitude_deg: float
    direction_ratio: float = float("nan")
    first_excursion_backward: bool = False


def align_imu(acc_neutral_mps2: np.ndarray, t_reps_s: np.ndarray, gyr_reps_rps: np.ndarray,
              name: str = "IMU", min_amplitude_deg: float = 30.0) -> Alignment:
    """Alignment of one IMU.

    acc_neutral_mps2: (M, 3) specific force during the neutral stand, IMU frame.
    t_reps_s: (K,) times of the repetitions; gyr_reps_rps: (K, 3) bias-corrected rates there, IMU frame.
    """
    c3 = acc_neutral_mps2.mean(axis=0)
    c3 = c3 / np.linalg.norm(c3)
    evals, evecs = np.linalg.eigh(gyr_reps_rps.T @ gyr_reps_rps)
    axis = evecs[:, -1]
    angle = cumulative_trapezoid(gyr_reps_rps @ axis, t_reps_s, initial=0.0)
    big = np.flatnonzero(np.abs(angle) > np.radians(min_amplitude_deg))
    if big.size == 0:
        raise AnalysisError(
            f"alignment trial: the {name} rotated less than {min_amplitude_deg:.0f}° during the flexion/"
            "extension repetitions; raise the straight arm forward to about shoulder height 5 times")
    forward, backward = float(angle.max()), float(-angle.min())
    if backward > forward:   # forward = the larger excursion (module docstring)
        axis, angle = -axis, -angle
        forward, backward = backward, forward
    first_backward = bool(angle[big[0]] < 0)
    c2 = np.cross(c3, axis)
    c2 /= np.linalg.norm(c2)
    c1 = np.cross(c2, c3)
    R_imu_seg = np.stack([c1, c2, c3], axis=1)
    return Alignment(
        R_seg_imu=R_imu_seg.T,
        axis_share=float(evals[-1] / max(evals.sum(), 1e-300)),
        axis_tilt_deg=float(np.degrees(np.arcsin(min(1.0, abs(float(axis @ c3)))))),
        amplitude_deg=float(np.degrees(np.abs(angle).max())),
        direction_ratio=float(backward / max(forward, 1e-12)),
        first_excursion_backward=first_backward,
    )
